"""Every maximum of a run counts from the first sample that holds a measured wrist wrench
(issue 23): the sample at t = 0 is logged before the plant's first step, so its F_e has no
grasp force and e_f = −F_I,d there (10 N on two_iiwa_box in every run)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coop_drake.app.output.reporting import measured_maximum, summarize
from coop_drake.app.simulation import build_simulation, load_log, run_simulation


@pytest.fixture(scope="module")
def box_run(box_scenario):
    return run_simulation(build_simulation(box_scenario), 0.2)


def _force_error_norms(log) -> np.ndarray:
    """(N,) the largest ‖force part of e_f,i‖ over the arms, per sample (N)."""
    ef = log["internal_force_error"].values
    k = ef.shape[1] // 6
    return np.linalg.norm(ef.reshape(-1, k, 6)[:, :, :3], axis=2).max(axis=1)


def test_the_start_sample_holds_no_measured_wrench(box_run, box_scenario):
    times = box_run["measured_wrenches"].times
    assert times[0] == 0.0 and box_run.first_measured_sample() == 1 and times[1] > 0
    F = box_run["measured_wrenches"].values.reshape(-1, len(box_run.arm_names), 6)
    # at t = 0 only the tool's weight (a few N, straight down); after the first step the grasp force
    assert np.abs(F[0, :, :2]).max() == 0.0 and np.all(F[0, :, 2] < 0)
    assert np.linalg.norm(F[1, :, :3], axis=1).min() > 5 * np.linalg.norm(F[0, :, :3], axis=1).max()
    # so ‖e_f(0)‖ is about ‖F_I,d‖, the configured 10 N squeeze (the tool weights are not internal)
    squeeze = max(np.linalg.norm(np.asarray(f[:3])) for f in box_scenario.controller.internal_force)
    assert squeeze == 10.0 and _force_error_norms(box_run)[0] == pytest.approx(squeeze, rel=1e-6)


def test_summary_maxima_start_at_the_first_measured_sample(box_run, tmp_path):
    s = summarize(box_run)
    ef = _force_error_norms(box_run)
    assert s["first_measured_sample_time_s"] == pytest.approx(0.005)
    assert s["max_internal_force_error_N"] == float(ef[1:].max())
    assert s["max_internal_force_error_N"] < 10.0 and ef[0] > s["max_internal_force_error_N"]
    tau = box_run["actuation"].values
    assert s["max_abs_torque"] == float(np.abs(tau[1:]).max())
    assert s["max_torque_jump"] == float(np.abs(np.diff(tau[1:], axis=0)).max())
    e = box_run["load_pose_error"].values
    assert s["max_position_error_m"] == float(np.linalg.norm(e[1:, :3], axis=1).max())
    # read back from log.npz: the same numbers
    box_run.save_npz(tmp_path / "log.npz")
    again = summarize(load_log(tmp_path / "log.npz"))
    assert {k: again[k] for k in s if k.startswith("max_")} == {k: s[k] for k in s if k.startswith("max_")}


def test_a_log_measured_from_its_start_counts_every_sample(box_run, tmp_path):
    """A hardware log (the loop starts on a complete set of wrist messages) counts from sample 0,
    also after a round trip through log.npz."""
    hardware = dataclasses.replace(box_run, wrench_measured_at_start=True)
    assert hardware.first_measured_sample() == 0
    assert summarize(hardware)["max_internal_force_error_N"] == pytest.approx(10.0, rel=1e-6)
    hardware.save_npz(tmp_path / "hw.npz")
    assert load_log(tmp_path / "hw.npz").first_measured_sample() == 0


def test_a_log_without_a_measured_sample_has_no_maxima(box_run):
    start = dataclasses.replace(box_run, signals={name: dataclasses.replace(s, times=s.times[:1], values=s.values[:1])
                                                  for name, s in box_run.signals.items()})
    assert start.first_measured_sample() == start.num_samples == 1
    assert np.isnan(measured_maximum(start, _force_error_norms(start)))
    s = summarize(start)
    assert np.isnan(s["max_internal_force_error_N"]) and np.isnan(s["first_measured_sample_time_s"])
    assert s["final_internal_force_error_N"] == pytest.approx(10.0, rel=1e-6)


def test_a_tune_constraint_on_the_force_error_is_judged_from_measured_samples(box_scenario):
    """A sweep trial's row (run_trial: summarize, flattened as the sweep table stores it) meets
    ``below: {max_internal_force_error_N: 8}`` on two_iiwa_box (measured 5.97 N, in the first
    0.1 s); counted from t = 0 every trial had 10 N and no trial could."""
    from coop_drake.app.sweeps.spec import TuneSettings, scenario_yaml
    from coop_drake.app.sweeps.trial import flat_metrics, run_trial
    from coop_drake.app.sweeps.tune import constraint_values

    trial = run_trial({"scenario_yaml": scenario_yaml(box_scenario), "duration": 0.1, "label": "box"})
    row = {"status": trial["status"], **flat_metrics(trial["summary"])}
    assert row["status"] == "completed" and row["first_measured_sample_time_s"] == pytest.approx(0.005)
    assert 0 < row["max_internal_force_error_N"] < 8.0
    settings = TuneSettings(metric="rms_position_error_m", direction="minimize", parameters=[],
                            below={"max_internal_force_error_N": 8.0})
    assert constraint_values(settings, row) == [0.0, row["max_internal_force_error_N"] - 8.0]
    assert all(v <= 0 for v in constraint_values(settings, row))
