"""Hostile input to ``experiment``, ``faults``, ``bench`` and ``list`` (issue 25): cases
replayed by :mod:`hostile`. A duration whose in-memory log would not fit in this machine's
memory is refused before the first run (``check_log_fits_in_memory``): 1e9 s of logging at
5 ms is some 10^6 GiB, beyond any machine these tests run on."""

from __future__ import annotations

import pytest
from hostile import Case, check_ids, replay

from coop_drake.app import exit_codes

BAD = exit_codes.BAD_INPUT
NOT_UTF8 = b"load: \x9f\n"
UNKNOWN_KEY = "scenario_name: oops\nload: {model: box.sdf}\n"
NO_SCENARIO = r"no shipped scenario named 'nope'"
MEMORY = r"duration 1e\+09 s: its log, held in memory, would need about .* GiB .* available"
DURATION = r"--duration must be a finite number of seconds > 0, got "

CASES = [
    # experiment
    Case("experiment-unknown-name", ("experiment", "nope"), BAD, r"invalid choice: 'nope'"),
    Case("experiment-unknown-scenario", ("experiment", "claims", "--scenario", "nope", "--output", "{dir}/e"),
         BAD, NO_SCENARIO),
    Case("experiment-scenario-not-utf8", ("experiment", "claims", "--scenario", "{dir}/s.yaml", "--output", "{dir}/e"),
         BAD, r"s\.yaml: not UTF-8 text \(byte 0x9f at offset 6\)", files={"s.yaml": NOT_UTF8}),
    Case("experiment-scenario-unknown-key",
         ("experiment", "claims", "--scenario", "{dir}/s.yaml", "--output", "{dir}/e"),
         BAD, r"s\.yaml: unknown key 'scenario_name'", files={"s.yaml": UNKNOWN_KEY}),
    Case("experiment-scenario-is-a-folder",
         ("experiment", "claims", "--scenario", "{dir}/s.yaml", "--output", "{dir}/e"),
         BAD, r"s\.yaml.* is a folder", files={"s.yaml/inside": "x"}),
    Case("experiment-duration-nan", ("experiment", "claims", "--duration", "nan", "--output", "{dir}/e"),
         BAD, DURATION + "nan"),
    Case("experiment-duration-negative", ("experiment", "claims", "--duration", "-1", "--output", "{dir}/e"),
         BAD, DURATION + "-1"),
    Case("experiment-duration-zero", ("experiment", "claims", "--duration", "0", "--output", "{dir}/e"),
         BAD, DURATION + "0"),
    Case("experiment-duration-not-a-number", ("experiment", "claims", "--duration", "soon"),
         BAD, r"argument --duration: invalid float value: 'soon'"),
    Case("experiment-duration-beyond-memory", ("experiment", "claims", "--duration", "1e9", "--output", "{dir}/e"),
         BAD, MEMORY),
    Case("experiment-output-is-a-file", ("experiment", "claims", "--output", "{dir}/taken"),
         exit_codes.OUTPUT_ERROR, r"output folder .*taken exists and is a file", files={"taken": "mine"},
         unchanged=("taken",)),
    # faults
    Case("faults-unknown-scenario", ("faults", "nope", "--output", "{dir}/f"), BAD, NO_SCENARIO),
    Case("faults-scenario-not-utf8", ("faults", "{dir}/s.yaml", "--output", "{dir}/f"),
         BAD, r"s\.yaml: not UTF-8 text", files={"s.yaml": NOT_UTF8}),
    Case("faults-scenario-alias-bomb", ("faults", "{dir}/s.yaml", "--output", "{dir}/f"),
         BAD, r"s\.yaml: line \d+: its aliases \(\*name\) expand to more than",
         files={"s.yaml": "a0: &a0 [x, x, x, x, x, x, x, x, x]\n" + "".join(
             f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 10))}),
    Case("faults-duration-inf", ("faults", "--duration", "inf", "--output", "{dir}/f"), BAD, DURATION + "inf"),
    Case("faults-duration-beyond-memory", ("faults", "--duration", "1e9", "--output", "{dir}/f"), BAD, MEMORY),
    Case("faults-output-is-a-file", ("faults", "--output", "{dir}/taken"), exit_codes.OUTPUT_ERROR,
         r"output folder .*taken exists and is a file", files={"taken": "mine"}, unchanged=("taken",)),
    # bench
    Case("bench-repeats-zero", ("bench", "--repeats", "0"), BAD, r"--repeats must be from 1 to 100000, got 0"),
    Case("bench-repeats-huge", ("bench", "--repeats", "1000000000000"), BAD,
         r"--repeats must be from 1 to 100000, got 1000000000000"),
    Case("bench-repeats-not-an-integer", ("bench", "--repeats", "1.5"), BAD,
         r"argument --repeats: invalid int value: '1.5'"),
    Case("bench-loop-repeats-huge", ("bench", "--loop-repeats", "1000"), BAD,
         r"--loop-repeats must be from 1 to 100, got 1000"),
    Case("bench-duration-nan", ("bench", "--duration", "nan"), BAD, DURATION + "nan"),
    Case("bench-duration-beyond-memory", ("bench", "--duration", "1e9", "--skip-first-run"), BAD,
         r"duration 1e\+09 s: its log, held in memory, would need about .* \(one sample every 0\.001 s\)"),
    # list
    Case("list-unknown-option", ("list", "--all"), BAD, r"unrecognized arguments: --all"),
    Case("no-command", (), BAD, r"the following arguments are required: COMMAND"),
    Case("unknown-command", ("simulat",), BAD, r"invalid choice: 'simulat'"),
]


def test_case_ids_are_unique():
    check_ids(CASES)


@pytest.mark.parametrize("case", [c.param() for c in CASES])
def test_hostile(case, tmp_path):
    replay(case, tmp_path)
