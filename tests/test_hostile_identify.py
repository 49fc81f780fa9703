"""Hostile input to ``coop-drake identify`` (issue 26 item 3): cases replayed by :mod:`hostile`."""

from __future__ import annotations

import numpy as np
import pytest
from hostile import Case, check_ids, replay
from identify_logs import write_log

from coop_drake.app import exit_codes


def _log(**kwargs):
    return lambda path: write_log(path, **{"duration": 1.0, **kwargs})


def _nan_log(path):
    from coop_drake.app.output.log import load_log

    write_log(path, duration=1.0)
    log = load_log(path)
    values = np.array(log["load_state"].values)
    values[50, 11] = np.nan
    log.signals["load_state"].values = values
    log.save_npz(path)


def _short_log(path):
    write_log(path, duration=0.02)


CONTROL_SIGNALS = ("arm_state", "measured_wrenches")  # what coop-drake control logs besides actuation

CASES = [
    Case("identify-missing", ("identify", "{dir}/absent"), exit_codes.BAD_INPUT, r"absent: no such file or folder"),
    Case("identify-folder-without-log", ("identify", "{dir}/run"), exit_codes.BAD_INPUT,
         r"run: holds no log", files={"run/notes.txt": "x"}),
    Case("identify-not-a-log", ("identify", "{dir}/run"), exit_codes.BAD_INPUT,
         r"run/log\.npz: a truncated or damaged zip archive .*not a readable log\.npz",
         files={"run/log.npz": b"PK\x03\x04 broken"},
         unchanged=("run/log.npz",)),
    Case("identify-no-load-motion", ("identify", "{dir}/run"), exit_codes.BAD_INPUT,
         r"run: the log has no signal 'load_state' \(the load's quaternion, position and twist\) nor 'arm_state'",
         files={"run/log.npz": _log(signals=("measured_wrenches",))}, unchanged=("run/log.npz",)),
    Case("identify-arm-state-other-arms", ("identify", "{dir}/run"), exit_codes.BAD_INPUT,
         r"run/log\.npz: signal 'arm_state' has 20 columns; the log's 2 arm\(s\) with 14 joints",
         files={"run/log.npz": _log(signals=CONTROL_SIGNALS, arm_state=np.zeros(20))}),
    Case("identify-no-wrist-wrenches", ("identify", "{dir}/run"), exit_codes.BAD_INPUT,
         r"run: the log has no signal 'measured_wrenches'", files={"run/log.npz": _log(signals=("load_state",))}),
    Case("identify-no-object-wrench", ("identify", "{dir}/run", "--wrench", "object"), exit_codes.BAD_INPUT,
         r"run: the log has no signal 'object_wrench'",
         files={"run/log.npz": _log(signals=("load_state", "measured_wrenches"))}),
    Case("identify-nan-in-load-state", ("identify", "{dir}/run"), exit_codes.BAD_INPUT,
         r"run: signal 'load_state' is not finite at t = 0\.2500 s \(component s11: nan\)",
         files={"run/log.npz": _nan_log}, unchanged=("run/log.npz",)),
    Case("identify-too-short", ("identify", "{dir}/run"), exit_codes.BAD_INPUT,
         r"run: 4 samples with a measured wrench, fewer than the 10", files={"run/log.npz": _short_log}),
    Case("identify-window-empty", ("identify", "{dir}/run", "--start", "5", "--end", "6"), exit_codes.BAD_INPUT,
         r"run: 0 samples with a measured wrench in \[5\.0, 6\.0\] s", files={"run/log.npz": _log()}),
    Case("identify-window-reversed", ("identify", "{dir}/run", "--start", "0.8", "--end", "0.2"),
         exit_codes.BAD_INPUT, r"--end 0\.2 s must be after --start 0\.8 s", files={"run/log.npz": _log()}),
    Case("identify-user-scenario", ("identify", "{dir}/run"), exit_codes.BAD_INPUT,
         r"run: its scenario 'my_cell' is not a shipped one.*--scenario",
         files={"run/log.npz": _log(scenario="my_cell")}),
    Case("identify-scenario-arm-count", ("identify", "{dir}/run", "--scenario", "three_iiwa_plate"),
         exit_codes.BAD_INPUT, r"'measured_wrenches' has 12 columns, but scenario 'three_iiwa_plate' has 3 arms",
         files={"run/log.npz": _log()}),
    Case("identify-scenario-missing", ("identify", "{dir}/run", "--scenario", "{dir}/nope.yaml"),
         exit_codes.BAD_INPUT, r"--scenario .*nope\.yaml", files={"run/log.npz": _log()}),
    Case("identify-lambda-negative", ("identify", "{dir}/run", "--lambda", "-1"), exit_codes.BAD_INPUT,
         r"--lambda must be a finite bandwidth in \(0, 1e4\] 1/s, got -1", files={"run/log.npz": _log()}),
    Case("identify-lambda-nan", ("identify", "{dir}/run", "--lambda", "nan"), exit_codes.BAD_INPUT,
         r"--lambda must be a finite bandwidth", files={"run/log.npz": _log()}),
    Case("identify-lambda-too-fast", ("identify", "{dir}/run", "--lambda", "5000"), exit_codes.BAD_INPUT,
         r"--lambda 5000 1/s is too fast for samples 0\.005 s apart", files={"run/log.npz": _log()}),
    Case("identify-gravity-inf", ("identify", "{dir}/run", "--gravity", "0", "0", "inf"), exit_codes.BAD_INPUT,
         r"--gravity must be 3 finite numbers", files={"run/log.npz": _log()}),
    Case("identify-plot-below-a-file", ("identify", "{dir}/run", "--plot", "{dir}/run/log.npz/fit.png"),
         exit_codes.OUTPUT_ERROR, r"output error: residual plot .*fit\.png is below .*log\.npz, which is a file",
         files={"run/log.npz": _log()}, unchanged=("run/log.npz",)),
    Case("identify-change-too-short", ("identify", "{dir}/run", "--change", "--end", "1.5"), exit_codes.BAD_INPUT,
         r"the record \(1\.5 s\) is too short for two segments of 1 s", files={"run/log.npz": _log(duration=3.0)}),
    Case("identify-plot-and-no-plot", ("identify", "{dir}/run", "--plot", "{dir}/p.png", "--no-plot"),
         exit_codes.BAD_INPUT, r"--plot and --no-plot exclude each other", files={"run/log.npz": _log()}),
]


def test_case_ids_are_unique():
    check_ids(CASES)


@pytest.mark.parametrize("case", [c.param() for c in CASES])
def test_hostile(case, tmp_path):
    replay(case, tmp_path)


def test_a_record_too_large_for_the_memory_is_refused(tmp_path, monkeypatch):
    """The fit's peak (10 arrays of N × 6 × p floats) against the memory available: with 1 MiB
    available, 199 samples (10 × 199 × 6 × 7 × 8 = 0.67 MB) pass and 399 do not."""
    from hostile import run_command

    import coop_drake.app.output.files as output_files

    monkeypatch.setattr(output_files, "available_memory_bytes", lambda: 2 ** 20)
    write_log(tmp_path / "short.npz", duration=0.995)
    write_log(tmp_path / "long.npz", duration=1.995)
    assert run_command(["identify", str(tmp_path / "short.npz"), "--no-plot"]).status == exit_codes.COMPLETED
    out = run_command(["identify", str(tmp_path / "long.npz"), "--no-plot"])
    assert out.status == exit_codes.BAD_INPUT
    assert "fitting its 399 samples would need about 0.00125 GiB, more than the 0.000977 GiB available" in out.stderr
