"""Hostile scenario files, YAML and package URLs (issue 25): cases replayed by :mod:`hostile`."""

from __future__ import annotations

import pytest
from hostile import Case, check_ids, replay

from coop_drake.app import exit_codes

#: A YAML alias bomb: ten levels, each nine aliases of the one before (9^10 values expanded).
ALIAS_BOMB = "a0: &a0 [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 10))

CASES = [
    Case("scenario-not-utf8", ("check", "{dir}/bad.yaml"), exit_codes.BAD_INPUT,
         r"bad\.yaml.*not UTF-8.*byte 0x9f", files={"bad.yaml": b"a: \x9f\n"}),
    Case("scenario-is-a-folder", ("check", "{dir}/folder.yaml"), exit_codes.BAD_INPUT,
         r"folder\.yaml.*folder", files={"folder.yaml/x": "x"}),
    Case("scenario-missing", ("check", "{dir}/absent.yaml"), exit_codes.BAD_INPUT, r"absent\.yaml"),
    Case("scenario-alias-bomb", ("check", "{dir}/bomb.yaml"), exit_codes.BAD_INPUT,
         r"bomb\.yaml: line \d+: its aliases .* expand to more than", files={"bomb.yaml": ALIAS_BOMB}),
    Case("scenario-nested-20000", ("check", "{dir}/deep.yaml"), exit_codes.BAD_INPUT,
         r"deep\.yaml: line 1: nested more than 64 levels", files={"deep.yaml": "a: " + "[" * 20000 + "]" * 20000}),
    Case("scenario-too-large", ("check", "{dir}/big.yaml"), exit_codes.BAD_INPUT,
         r"big\.yaml: \d+ bytes, more than the 4194304", files={"big.yaml": "# " + "x" * (4 * 1024 * 1024) + "\n"}),
    Case("scenario-invalid-yaml", ("check", "{dir}/bad.yaml"), exit_codes.BAD_INPUT,
         r"bad\.yaml: not valid YAML", files={"bad.yaml": "a: [1, 2\n"}),
    Case("scenario-empty", ("check", "{dir}/empty.yaml"), exit_codes.BAD_INPUT,
         r"empty\.yaml: the file is empty", files={"empty.yaml": ""}),
    Case("scenario-duplicate-key", ("check", "{dir}/dup.yaml"), exit_codes.BAD_INPUT,
         r"dup\.yaml: line 2: duplicate key 'load'", files={"dup.yaml": "load: {}\nload: {}\n"}),
]


def test_case_ids_are_unique():
    check_ids(CASES)


@pytest.mark.parametrize("case", [c.param() for c in CASES])
def test_hostile(case, tmp_path):
    replay(case, tmp_path)
