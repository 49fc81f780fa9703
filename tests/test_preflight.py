"""The pre-flight check (``coop-drake check``): the kinematic replay of the desired load
motion with the controller's redundancy resolution (eq. 33), the per-joint margins,
speeds and torque estimates against the model's limits, the warnings and exit codes,
the JSON report; and joint-speed monitoring of a closed-loop run."""

import json
import math

import numpy as np
import pytest
import yaml

from coop_drake.app.cli import main
from coop_drake.app.output.reporting import summarize
from coop_drake.app.preflight import (
    PREFLIGHT_VIOLATION_EXIT_CODE,
    PreflightReport,
    _arm_inverse_dynamics,
    preflight_check,
    sigma_min_threshold,
)
from coop_drake.app.simulation import build_simulation, run_simulation
from coop_drake.config.model_files import scenario_path
from coop_drake.config.scenario import load_scenario
from coop_drake.dynamics.arm_chain import ArmSet
from coop_drake.plant.arm_model import arm_chain_of
from coop_drake.plant.cooperative_plant import arm_controller_plant
from coop_drake.plant.joint_limits import arm_joint_limits, describe_stacked_joint

SHIPPED = ("two_iiwa_box", "three_iiwa_plate", "four_iiwa_plate")


def _fast_scenario(tmp_path, move_time=0.4, duration=1.0):
    """The default scenario with its move squeezed into ``move_time`` (joint speeds ~6x)."""
    data = yaml.safe_load(open(scenario_path("two_iiwa_box"), encoding="utf-8"))
    data["name"] = "two_iiwa_box_fast"
    data["duration"] = duration
    data["trajectory"]["move_time"] = move_time
    path = tmp_path / "fast.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_pass_the_check(name, capsys, tmp_path):
    """Every joint of every shipped scenario keeps a margin to its limits: exit 0, no warning."""
    assert main(["check", name, "--json", str(tmp_path / "report.json")]) == 0
    out = capsys.readouterr().out
    assert "closed-chain grasp check" in out and "OK" in out
    assert "limit margin" in out and "peak |qdot| / limit" in out and "sigma_min(J)" in out
    assert "WARNING" not in out and "no limit violated" in out
    report = PreflightReport.read_json(tmp_path / "report.json")
    scenario = load_scenario(name)
    assert len(report.joints) == 7 * scenario.num_arms and len(report.arms) == scenario.num_arms
    for arm in scenario.arms:
        for j in range(1, 8):
            assert f"{arm.name}/iiwa_joint_{j}" in out  # every joint named arm/joint in the table
    assert report.ok and report.warnings == []
    assert min(j.min_margin for j in report.joints) > 0.5  # rad
    assert max(j.speed_ratio for j in report.joints) < 0.6
    assert max(j.torque_ratio for j in report.joints) < 0.5
    assert min(a.sigma_min for a in report.arms) > 2 * report.sigma_threshold
    # The replay follows the desired load path through every arm (−γe feedback, eq. 34).
    assert max(a.max_position_error for a in report.arms) < 1e-3
    assert max(a.max_orientation_error for a in report.arms) < 2e-3


def test_a_too_fast_move_warns_naming_the_joint_and_exits_4(tmp_path, capsys):
    path = _fast_scenario(tmp_path)
    # 4: refused by the pre-flight (coop_drake.app.exit_codes.REFUSED), as simulate refuses the run
    assert main(["check", str(path), "--json", str(tmp_path / "fast.json")]) == PREFLIGHT_VIOLATION_EXIT_CODE == 4
    out = capsys.readouterr().out
    warnings = [line for line in out.splitlines() if line.startswith("WARNING:")]
    assert warnings and all("exceeds the velocity limit" in w for w in warnings)
    assert "WARNING: arm 'left', joint 'iiwa_joint_4': speed" in out  # 1.309 rad/s limit
    report = PreflightReport.read_json(tmp_path / "fast.json")
    over = [j for j in report.joints if j.peak_speed > j.velocity_limit]
    assert len(over) == len(warnings)
    left4 = report.joint("left/iiwa_joint_4")
    assert left4.velocity_limit == pytest.approx(1.309) and left4.speed_ratio > 1.05
    assert f"({100 * left4.speed_ratio:.0f} %)" in out
    assert json.loads((tmp_path / "fast.json").read_text())["ok"] is False


def test_limit_crossing_torque_and_singularity_warnings():
    """Each kind of violation gives one message naming the arm (and the joint)."""
    report = preflight_check(load_scenario("two_iiwa_box"), duration=0.5, step=0.01)
    assert report.ok
    j = report.joints[3]
    j.min_margin, j.margin_limit, j.margin_position = -0.05, "lower", j.position_lower - 0.05
    j.peak_torque = 2 * j.effort_limit
    report.arms[1].sigma_min = 0.5 * report.sigma_threshold
    w = report.warnings
    assert len(w) == 3 and not report.ok
    assert w[0].startswith("arm 'left', joint 'iiwa_joint_4': lower position limit crossed")
    assert w[1].startswith("arm 'left', joint 'iiwa_joint_4': torque estimate") and "(200 %)" in w[1]
    assert w[2].startswith("arm 'right': smallest singular value of J")
    assert sigma_min_threshold(0.0) == 0.02 and sigma_min_threshold(0.05) == 0.05


def test_json_report_round_trip(tmp_path):
    report = preflight_check(load_scenario(_fast_scenario(tmp_path, duration=0.6)))
    path = tmp_path / "r.json"
    report.write_json(path)
    again = PreflightReport.read_json(path)
    assert again == report  # every field, exactly (JSON floats round-trip)
    assert again.warnings == report.warnings and not again.ok
    data = json.loads(path.read_text())
    assert data["warnings"] == report.warnings
    assert [j["name"] for j in data["joints"]][:2] == ["left/iiwa_joint_1", "left/iiwa_joint_2"]
    assert data["joints"][3]["speed_ratio"] == report.joints[3].speed_ratio


def test_arm_torque_estimate_is_the_true_inverse_dynamics_with_gravity():
    """Drake's CalcInverseDynamics − τ_g equals Y_r P_r with the true parameters
    (eq. 17: M q̈ + C q̇ + g), so gravity is counted once and with the right sign."""
    plant = arm_controller_plant(load_scenario("two_iiwa_box"), 0)
    arm_set = ArmSet([arm_chain_of(plant, "tool")])
    rng = np.random.default_rng(7)
    step, qddot = 0.01, rng.uniform(-1, 1, 7)
    q = rng.uniform(-1, 1, (3, 7))
    qdot = rng.uniform(-1, 1, 7) + np.arange(3)[:, None] * step * qddot  # exact differences
    tau = _arm_inverse_dynamics([plant], {"q": q, "qdot": qdot}, step)
    for s in range(3):
        ref = arm_set.kinematics(q[s], qdot[s]).inverse_dynamics(qdot[s], qddot, arm_set.true_parameters())
        np.testing.assert_allclose(tau[s], ref, atol=1e-10 * np.abs(ref).max())


def test_joint_limits_come_from_the_model():
    scenario = load_scenario("two_iiwa_box")
    limits = arm_joint_limits(arm_controller_plant(scenario, 1), "right")
    assert [lim.name for lim in limits] == [f"right/iiwa_joint_{j}" for j in range(1, 8)]
    assert limits[5].describe() == "arm 'right', joint 'iiwa_joint_6'"
    assert (limits[3].position_lower, limits[3].velocity_limit, limits[3].effort_limit) == (-2.0944, 1.309, 176.0)
    assert describe_stacked_joint(limits, 6) == "arm 'right', joint 'iiwa_joint_7'"
    assert describe_stacked_joint([], 13) == "stacked joint 13"


def test_bad_replay_arguments_are_named():
    scenario = load_scenario("two_iiwa_box")
    with pytest.raises(ValueError, match=r"^pre-flight step must be a finite number of seconds > 0, got 0.0$"):
        preflight_check(scenario, step=0.0)
    with pytest.raises(ValueError, match=r"^pre-flight duration must be a finite number of seconds > 0, got nan$"):
        preflight_check(scenario, duration=math.nan)


def test_run_reports_joint_speeds_and_can_stop_at_the_speed_limit(tmp_path):
    """summary.json carries per-joint peak |q̇| and its ratio to the velocity limit; the
    run is stopped for a speed only when asked (max_speed_ratio), naming arm and joint."""
    sim = build_simulation(load_scenario(_fast_scenario(tmp_path)))
    assert [lim.name for lim in sim.joint_limits][7] == "right/iiwa_joint_1"
    log = run_simulation(sim, 0.3)
    assert log.status == "completed"  # speeds above the limits are reported, not stopped for
    summary = summarize(log)
    n = 14
    peak = np.abs(log["arm_state"].values[:, n:]).max(axis=0)
    figures = summary["joint_speed"]
    assert list(figures) == log.joint_names and log.joint_names[3] == "left/iiwa_joint_4"
    for j, name in enumerate(log.joint_names):
        assert figures[name]["peak_abs_velocity"] == peak[j]
        assert figures[name]["ratio"] == pytest.approx(peak[j] / figures[name]["velocity_limit"], rel=1e-15)
    assert summary["joints_over_velocity_limit"] == [nm for nm in log.joint_names
                                                     if figures[nm]["ratio"] > 1]
    assert summary["max_joint_speed_ratio"] == max(f["ratio"] for f in figures.values())
    log.save_npz(tmp_path / "log.npz")
    assert list(np.load(tmp_path / "log.npz")["meta/joint_names"]) == log.joint_names

    stopped = run_simulation(sim, 0.3, max_speed_ratio=0.05)
    assert stopped.status.startswith("stopped: speed ") and "(max_speed_ratio 0.05)" in stopped.status
    assert "of arm '" in stopped.status and "', joint 'iiwa_joint_" in stopped.status
    assert stopped.end_time < 0.3
    with pytest.raises(ValueError, match="max_speed_ratio must be finite and > 0"):
        run_simulation(sim, 0.1, max_speed_ratio=0.0)
