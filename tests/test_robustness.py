"""The fault study on a short horizon, stopped runs (drift bound, w_t overflow) and the 60 s run."""

import copy
import json
import re

import numpy as np
import pytest

from coop_drake.app.output.reporting import summarize
from coop_drake.app.robustness import BOUNDS, run_fault_study, true_errors
from coop_drake.app.simulation import build_simulation, run_simulation
from coop_drake.config.scenario import load_scenario
from coop_drake.plant.initial_configuration import grasp_mismatch


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("fault_study")
    return run_fault_study("two_iiwa_box", duration=1.0, output=out), out


def test_fault_study_writes_json_and_figure(study):
    result, out = study
    data = json.loads((out / "fault_study.json").read_text())
    assert set(data["runs"]) == {"fault_free", "wrench_noise_bias", "joint_velocity_noise", "torque_saturation",
                                 "payload_plus_50pct", "grasp_offset_plus_20pct"}
    assert (out / "fault_study.png").stat().st_size > 10_000
    assert data["bounds"] == BOUNDS


def test_every_fault_stays_bounded(study):
    runs = study[0]["runs"]
    for name, r in runs.items():
        assert r["status"] == "completed", name
        assert r["finite"] and r["bounded"], (name, r["errors"])
    free = runs["fault_free"]["errors"]
    assert free["position_m"]["max"] < 0.01 and free["orientation_deg"]["max"] < 0.2


def test_fault_growth_against_the_fault_free_run(study):
    runs = study[0]["runs"]
    # Sensor noise (zero-mean, held per step) and a wrench bias barely change the tracking.
    for name in ("wrench_noise_bias", "joint_velocity_noise"):
        g = runs[name]["growth"]
        assert g["position_m"]["rms_ratio"] < 1.2, name
        assert g["orientation_deg"]["rms_ratio"] < 1.5, name
        assert g["internal_force_N"]["rms_ratio"] < 1.3, name
    # Saturation: the wrist joint sits at its reduced limit, the others never reach theirs.
    sat = runs["torque_saturation"]
    assert sat["torque_saturation_fraction"] > 0.5
    assert all(r["torque_saturation_fraction"] == 0.0 for n, r in runs.items() if n != "torque_saturation")
    assert sat["errors"]["orientation_deg"]["max"] < BOUNDS["orientation_deg"]
    # +50 % payload: the error grows (the controller re-adapts) but less than 3x.
    g = runs["payload_plus_50pct"]["growth"]["position_m"]
    assert 1.1 < g["max_ratio"] < 3.0
    assert runs["payload_plus_50pct"]["events"] and "x1.5" in runs["payload_plus_50pct"]["events"][0]
    # 20 % grasp offset error: the true load is displaced by about 0.2 x 0.15 m, bounded.
    e = runs["grasp_offset_plus_20pct"]["errors"]["position_m"]
    assert 0.01 < e["max"] < 0.04


@pytest.fixture(scope="module")
def box():
    return load_scenario("two_iiwa_box")


def test_closed_chain_drift_bound_stops_the_run(box, tmp_path):
    """The drift is checked at every plant step: the run stops at the first step whose
    tool/grasp mismatch exceeds the bound, naming the arm, with the drift of that step."""
    sim = build_simulation(box)
    log = run_simulation(sim, 0.3, max_grasp_drift=1e-7)  # the SAP welds drift by ~2e-6 m under load
    m = re.fullmatch(r"stopped: closed-chain drift (\S+) m of arm '(left|right)' exceeds 1e-07 m at t = (\S+) s",
                     log.status)
    assert m, log.status
    t_stop = float(m.group(3))
    assert log.end_time == pytest.approx(t_stop, abs=1e-12) and t_stop < 0.1  # before the first 0.1 s chunk ends
    # An independent run to the same step, measured with grasp_mismatch: the same drift on the same arm,
    # and no earlier step over the bound.
    reference = build_simulation(box)
    simulator = reference.create_simulator()
    plant_context = reference.handle.plant.GetMyContextFromRoot(simulator.get_context())
    simulator.Initialize()
    step = box.time_step
    for k in range(1, int(round(t_stop / step)) + 1):
        simulator.AdvanceTo(k * step)
        drift = grasp_mismatch(reference.handle, plant_context)[0]
        assert (drift.max() > 1e-7) == (k * step >= t_stop - 1e-12), (k, drift)
    arm = reference.handle.arm_names.index(m.group(2))
    assert float(m.group(1)) == pytest.approx(drift[arm], rel=5e-3) and drift[arm] == drift.max()
    # the log holds every 5 ms sample up to the stop and one sample at the stop time
    assert log["load_pose_error"].times[-1] == pytest.approx(t_stop, abs=1e-12)
    assert log["load_pose_error"].values.shape[0] == int(t_stop // 0.005) + 1 + (t_stop % 0.005 > 1e-9)
    log.save_npz(tmp_path / "log.npz")
    assert str(np.load(tmp_path / "log.npz")["meta/status"]).startswith("stopped: closed-chain drift")


def test_exponential_weighting_overflow_stops_the_run(box):
    cfg = copy.deepcopy(box.controller)
    cfg.weighting.kind = "exponential"
    cfg.weighting.lam = 2000.0  # λt crosses LOG_W_LIMIT = 353.9 at t = 0.177 s
    cfg.robot_adaptation = [0.0, 0.0, 0.0]  # frozen: Γ⁻¹w² would blow P̂ up before the overflow
    cfg.load_adaptation = [0.0, 0.0]
    log = run_simulation(build_simulation(box, controller_config=cfg), 0.3)
    assert log.status.startswith("stopped: WeightOverflowError at t = 0.17")
    assert "use kind='capped'" in log.status
    assert 0.17 <= log["weight"].times[-1] <= 0.18
    assert np.isfinite(log["actuation"].values).all()


@pytest.mark.slow
def test_sixty_second_run_with_the_capped_weighting(box):
    """60 s of the default scenario: no NaN, no growth of P̂, P̃ᵀΓP̃ non-increasing, no torque spikes."""
    sim = build_simulation(box)
    log = run_simulation(sim, 60.0)
    assert log.status == "completed"
    s = summarize(log)
    for name, sig in log.signals.items():
        assert np.isfinite(sig.values).all(), name
    growth = s["parameter_estimate_growth"]
    assert growth["reference_time_s"] == pytest.approx(10.0)
    assert abs(growth["relative_change"]) < 0.02
    g = sim.controller.gains
    P = log["parameter_estimates"].values
    s_r = log.true_robot_parameters.size
    err = P - np.concatenate((log.true_robot_parameters, log.true_load_parameters))
    Gr, Go = np.linalg.inv(g.adaptation_r), np.linalg.inv(g.adaptation_o)
    W = np.einsum("ti,ij,tj->t", err[:, :s_r], Gr, err[:, :s_r]) + np.einsum("ti,ij,tj->t", err[:, s_r:], Go,
                                                                             err[:, s_r:])
    assert np.all(np.diff(W) <= 1e-9 * W[0] + 1e-9)  # Theorem 1, sample to sample
    assert s["max_torque_jump"] < 2.0  # N·m between 5 ms samples (the fault-free 1 s run: ~0.5)
    err = true_errors(log)
    assert err["position"][-1] < 1e-3 and np.degrees(err["orientation"][-1]) < 0.1
