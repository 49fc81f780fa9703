"""The list of hostile cases as a whole (issue 25, item 1): at least 100, each id once over
every ``tests/test_hostile_*.py``, and every command the issue names among them.

Replay them all with ``python -m pytest tests -k hostile -m "slow or not slow"``; one
area with ``python -m pytest tests/test_hostile_sweep.py``; one case by its id, e.g.
``python -m pytest "tests/test_hostile_files.py::test_hostile[scenario-alias-bomb]"``.
"""

from __future__ import annotations

import importlib
import pathlib

from hostile import Case, check_ids

MODULES = sorted(p.stem for p in pathlib.Path(__file__).parent.glob("test_hostile_*.py")
                 if p.stem != "test_hostile_inventory")

#: The commands issue 25 names; each must be the command of some case.
COMMANDS = ("sweep", "tune", "plot", "control", "hardware-sim", "simulate", "check", "experiment", "faults",
            "bench")


def all_cases() -> list[Case]:
    return [case for name in MODULES for case in importlib.import_module(name).CASES]


def test_at_least_a_hundred_cases_each_named_once():
    cases = all_cases()
    assert len(cases) >= 100, f"{len(cases)} hostile cases in {MODULES}"
    check_ids(cases)


def test_every_command_of_the_issue_has_cases():
    used = {case.argv[0] for case in all_cases() if case.argv}
    missing = [c for c in COMMANDS if c not in used]
    assert not missing, f"no hostile case runs {missing}"
