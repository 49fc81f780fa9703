"""The closed loop reproduces recorded outputs: a guard for refactorings.

``tests/data/golden_closed_loop.npz`` holds every logged signal of a 0.3 s run of
each shipped scenario (default, compiled backend), recorded with the code as it was
before the package was reorganised into layers (issue 11), sampled every 30 ms.
A change that is meant to alter behaviour re-records it with
``python tests/test_golden_closed_loop.py --record`` and says why in its commit.

Tolerance: each column of each signal agrees to 1e-12 relative to the largest
magnitude of that column over the run (columns that stay exactly zero must stay
within 1e-12 of the signal's own largest magnitude).
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np
import pytest

GOLDEN = pathlib.Path(__file__).parent / "data" / "golden_closed_loop.npz"
SCENARIOS = ("two_iiwa_box", "three_iiwa_plate", "four_iiwa_plate")
DURATION = 0.3
SAMPLE_EVERY = 6  # log samples (5 ms) between stored samples
RELATIVE_TOLERANCE = 1e-12


def _run(name: str):
    from coop_drake import build_simulation, load_scenario, run_simulation

    log = run_simulation(build_simulation(load_scenario(name)), duration=DURATION)
    assert log.status == "completed", log.status
    return log


def _golden_signals(name: str) -> dict:
    data = np.load(GOLDEN)
    prefix = f"{name}/"
    out = {}
    for key in data.files:
        if key.startswith(prefix) and key.endswith("/values"):
            signal = key[len(prefix):-len("/values")]
            out[signal] = (data[f"{prefix}{signal}/t"], data[key])
    return out


@pytest.mark.parametrize("name", SCENARIOS)
def test_closed_loop_matches_recorded_outputs(name):
    golden = _golden_signals(name)
    assert golden, f"no recorded signals for {name} in {GOLDEN}"
    log = _run(name)
    assert set(log.signals) >= set(golden), f"signals missing: {sorted(set(golden) - set(log.signals))}"
    for signal, (t_ref, v_ref) in golden.items():
        s = log[signal]
        t = s.times[::SAMPLE_EVERY]
        np.testing.assert_array_equal(t, t_ref, err_msg=f"{name}/{signal}: sample times")
        v = s.values[::SAMPLE_EVERY]
        assert v.shape == v_ref.shape, f"{name}/{signal}: shape {v.shape} != recorded {v_ref.shape}"
        column_scale = np.abs(v_ref).max(axis=0)
        scale = np.maximum(column_scale, np.abs(v_ref).max())
        scale = np.where(column_scale > 0, column_scale, scale)
        err = np.abs(v - v_ref).max(axis=0)
        worst = int(np.argmax(err / np.where(scale > 0, scale, 1.0)))
        assert np.all(err <= RELATIVE_TOLERANCE * scale), (
            f"{name}/{signal}: column {worst} ({s.labels[worst] if worst < len(s.labels) else worst}) differs by "
            f"{err[worst]:.3e}, allowed {RELATIVE_TOLERANCE * scale[worst]:.3e}"
        )


def record() -> None:  # pragma: no cover - run by hand, see the module docstring
    out = {}
    for name in SCENARIOS:
        log = _run(name)
        for signal, s in log.signals.items():
            out[f"{name}/{signal}/t"] = s.times[::SAMPLE_EVERY]
            out[f"{name}/{signal}/values"] = s.values[::SAMPLE_EVERY]
    np.savez_compressed(GOLDEN, **out)
    print(f"wrote {GOLDEN}")


if __name__ == "__main__":  # pragma: no cover
    if sys.argv[1:] == ["--record"]:
        record()
    else:
        sys.exit("usage: python tests/test_golden_closed_loop.py --record")
