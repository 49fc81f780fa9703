"""The pre-flight as a gate: ``coop-drake check`` on every shipped scenario (derived damping
gains included), ``simulate`` and sweep trials refusing a scenario whose replay exceeds a
joint limit (exit 4, ``--no-check``), the per-joint torque stop, stop messages that name
their cause (and the explicit-step hint only where the closed chain breaks its bound)."""

import copy
import dataclasses
import json
import math
import re

import numpy as np
import pytest
import yaml

from coop_drake.app.cli import main
from coop_drake.app.exit_codes import REFUSED
from coop_drake.app.preflight import PreflightReport, require_preflight
from coop_drake.app.simulation import build_simulation, run_simulation, scenario_gains
from coop_drake.app.step_checks import TORQUE_STOP_FACTOR, TorqueBound
from coop_drake.config.model_files import list_scenarios, model_path, scenario_path
from coop_drake.config.scenario import load_scenario
from coop_drake.errors import PreflightRefused
from coop_drake.law.gain_design import closed_chain_step_ratio, explicit_step_ratio

SHIPPED = list_scenarios()
#: The replayed time of the check on every shipped scenario: the first part of each move
#: (the full 6 s replay is test_preflight's, on the iiwa scenarios).
SHORT_REPLAY_S = 0.3


def _needs_drake_models(name: str) -> bool:
    return "package://drake_models" in open(scenario_path(name), encoding="utf-8").read()


@pytest.fixture
def shipped(request):
    """A shipped scenario's name; Drake's models put on the package path where it needs them
    (skipped, with the reason, where ../shared/drake_models is absent)."""
    name = request.param
    if _needs_drake_models(name):
        request.getfixturevalue("drake_models")
    return name


def _plant_and_gains(scenario):
    from pydrake.systems.framework import DiagramBuilder

    from coop_drake.plant.cooperative_plant import AddCooperativePlant

    handle = AddCooperativePlant(DiagramBuilder(), scenario)
    return handle, scenario_gains(scenario, handle)


def test_every_shipped_scenario_is_covered():
    """The parametrized tests below run on list_scenarios(): the seven shipped files, four of
    which leave the damping gains to be derived (those text-checked here: no model needed)."""
    assert set(SHIPPED) == {"two_iiwa_box", "three_iiwa_plate", "four_iiwa_plate", "two_iiwa_bar",
                            "three_panda_plate", "two_drake_iiwa_bar", "iiwa_panda_mixed"}
    derived = {n for n in SHIPPED
               if "joint_damping" not in yaml.safe_load(open(scenario_path(n), encoding="utf-8"))["controller"]}
    assert derived == {"two_iiwa_bar", "three_panda_plate", "two_drake_iiwa_bar", "iiwa_panda_mixed"}


@pytest.mark.parametrize("shipped", SHIPPED, indirect=True)
def test_check_works_on_every_shipped_scenario(shipped, capsys, tmp_path):
    """Exit 0 and a full table, also where the scenario leaves K_r, K_o to be derived (the
    pre-flight builds the gains with the simulation's own scenario_gains)."""
    assert main(["check", shipped, "--duration", str(SHORT_REPLAY_S), "--json", str(tmp_path / "r.json")]) == 0
    captured = capsys.readouterr()
    assert "no limit violated" in captured.out and "WARNING" not in captured.out, captured.out
    assert captured.err == ""
    report = PreflightReport.read_json(tmp_path / "r.json")
    scenario = load_scenario(shipped)
    assert report.duration == SHORT_REPLAY_S and len(report.arms) == scenario.num_arms and report.ok


@pytest.mark.parametrize("shipped", SHIPPED, indirect=True)
def test_the_preflight_replays_with_the_simulations_gains(shipped):
    """scenario_gains is the one code path: the gains the pre-flight derives for a scenario are
    the simulation's, entry by entry (derived K_r, K_o included)."""
    scenario = load_scenario(shipped)
    _, design = _plant_and_gains(scenario)
    sim = build_simulation(scenario)
    for name in ("K_r", "K_o", "gamma", "mu", "singularity_threshold"):
        np.testing.assert_array_equal(getattr(design.gains, name), getattr(sim.controller.gains, name))
    np.testing.assert_array_equal(design.gains.q_c, sim.controller.gains.q_c)


@pytest.mark.parametrize("shipped", SHIPPED, indirect=True)
def test_every_shipped_scenario_meets_its_closed_chain_step_bound(shipped):
    """h·λ_max(M⁻¹K) < 2 on the closed chain (the arms holding the load) with the gains in use,
    so no shipped scenario's stop message carries the damping hint."""
    scenario = load_scenario(shipped)
    _, design = _plant_and_gains(scenario)
    ratio, _, _ = design.inertia.closed_chain_step_ratio(design.gains.K_r, design.gains.K_o)
    assert ratio < 1.0
    assert design.inertia.step_bound_hints(design.gains.K_r, design.gains.K_o) == []


def test_two_iiwa_box_breaks_the_arm_alone_bound_but_not_the_closed_chains():
    """two_iiwa_box's fixed K_r puts the arm alone at 2.02 (joint 7, I_eff = 0.001 kg·m²), but
    the box's 0.026 kg·m² about the tool axis moves with joint 7 once grasped: the closed chain
    is at 0.825, which is what governs (the run is stable, the golden test)."""
    scenario = load_scenario("two_iiwa_box")
    _, design = _plant_and_gains(scenario)
    ni, K_r, K_o = design.inertia, design.gains.K_r, design.gains.K_o
    alone, joint, _ = explicit_step_ratio(ni.mass_matrices[0], K_r[:7, :7], scenario.time_step)
    assert alone == pytest.approx(2.02, abs=0.005) and joint == 6
    ratio, qdot, twist = ni.closed_chain_step_ratio(K_r, K_o)
    assert ratio == pytest.approx(0.825, abs=0.005)
    # the per-part check (no closed chain given) still reports the arms alone
    per_part = dataclasses.replace(ni, closed_chain=None).step_bound_hints(K_r, K_o)
    assert per_part and per_part[0].startswith("arm 'left' joint 7 (iiwa_joint_7): h·λ_max(M⁻¹K_r) = 2.02")


def test_the_closed_chain_bound_of_one_arm_is_the_arm_with_the_load():
    """With one arm there is no constraint: the closed chain is the arm carrying the load's
    inertia (M + JᵀM_oJ) and damping (K_r + JᵀK_oJ)."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(7, 7))
    M = A @ A.T + 0.1 * np.eye(7)
    J = rng.normal(size=(6, 7))
    M_o = np.diag([5, 5, 5, 0.03, 0.05, 0.06])
    K_r, K_o = rng.uniform(1, 5, 7), rng.uniform(1, 50, 6)
    ratio, qdot, twist = closed_chain_step_ratio([M], [J], M_o, K_r, K_o, 0.001)
    expected, _, _ = explicit_step_ratio(M + J.T @ M_o @ J, np.diag(K_r) + J.T @ np.diag(K_o) @ J, 0.001)
    assert ratio == pytest.approx(expected, rel=1e-10)
    assert np.abs(qdot).max() == 1.0 and np.allclose(twist, J @ qdot)


def test_the_closed_chain_mode_keeps_the_grasp():
    """Two arms: the mode's joint velocities move the load the same way through both arms."""
    scenario = load_scenario("two_iiwa_bar")
    _, design = _plant_and_gains(scenario)
    c = design.inertia.closed_chain
    _, qdot, twist = design.inertia.closed_chain_step_ratio(design.gains.K_r, design.gains.K_o)
    np.testing.assert_allclose(c.load_jacobians[0] @ qdot[:7], twist, atol=1e-9)
    np.testing.assert_allclose(c.load_jacobians[1] @ qdot[7:], twist, atol=1e-9)


def test_the_torque_bound_is_per_joint():
    bound = TorqueBound.per_joint([320.0, 40.0, math.inf])
    assert TORQUE_STOP_FACTOR == 5.0
    np.testing.assert_array_equal(bound.values, [1600.0, 200.0, 1600.0])  # no limit: 5 × the largest
    assert bound.describe(1) == "the bound 200.0 (5 × its effort limit 40 N·m)"
    assert bound.describe(2) == "the bound 1600.0 (5 × the largest effort limit of all joints; this joint has none)"
    assert TorqueBound.uniform(1.0, 3).describe(0) == "the bound 1.0"
    assert np.all(np.isinf(TorqueBound.per_joint([math.inf, math.inf]).values))


def test_a_given_torque_bound_replaces_the_per_joint_default():
    """TorqueBound.of: the one choice run_simulation(max_torque=...) and the LCM loop's
    hardware.max_torque make between a given bound and the per-joint default."""
    limits = [320.0, 40.0, math.inf]
    np.testing.assert_array_equal(TorqueBound.of(limits).values, TorqueBound.per_joint(limits).values)
    given = TorqueBound.of(limits, 7.5)
    np.testing.assert_array_equal(given.values, [7.5, 7.5, 7.5])
    assert given.factor is None and given.describe(1) == "the bound 7.5"


def _two_iiwa_box(tmp_path, name, *, gravity=None, load_mass=None, duration=0.5):
    """two_iiwa_box made hostile: gravity scaled, or a load of another mass (its inertia scaled alike)."""
    data = yaml.safe_load(open(scenario_path("two_iiwa_box"), encoding="utf-8"))
    data["name"], data["duration"] = name, duration
    if gravity is not None:
        data["gravity"] = gravity
    if load_mass is not None:
        text = open(model_path("box_load.sdf"), encoding="utf-8").read()
        factor = load_mass / 5.0
        for tag in ("mass", "ixx", "iyy", "izz"):
            text = re.sub(rf"<{tag}>([^<]*)</{tag}>", lambda m, t=tag: f"<{t}>{float(m.group(1)) * factor!r}</{t}>",
                          text)
        (tmp_path / "heavy_box.sdf").write_text(text, encoding="utf-8")
        data["load"]["model"] = str(tmp_path / "heavy_box.sdf")
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return load_scenario(path), path


def _one_newton_metre(tmp_path):
    from coop_drake.app.robustness import scenario_with_effort_limit

    scenario = copy.deepcopy(load_scenario("two_iiwa_box"))
    scenario.duration = 0.5
    return scenario_with_effort_limit(scenario, 0, "iiwa_joint_2", 1.0, tmp_path)


HOSTILE = {
    "gravity_x1000": lambda tmp: _two_iiwa_box(tmp, "gravity_x1000", gravity=[0.0, 0.0, -9810.0])[0],
    "load_5000kg": lambda tmp: _two_iiwa_box(tmp, "load_5000kg", load_mass=5000.0)[0],
    "effort_limit_1Nm": _one_newton_metre,
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_two_iiwa_box_stops_name_their_cause_and_no_wrong_hint(case, tmp_path):
    """Gravity ×1000, a 5000 kg load, a 1 N·m effort limit: the pre-flight refuses each for an
    effort limit (arm, joint, limit, time); run anyway, each stops at a joint's own torque bound,
    saying it was saturated, with no explicit-step hint (two_iiwa_box meets its closed-chain bound)."""
    scenario = HOSTILE[case](tmp_path)
    sim = build_simulation(scenario)
    assert sim.gain_hints == []
    with pytest.raises(PreflightRefused) as refused:
        require_preflight(sim, 0.3)
    message = str(refused.value)
    assert re.search(r"arm '(left|right)', joint 'iiwa_joint_\d': torque estimate [\d.e+]+ N·m at t = \d\.\d{3} s "
                     r"exceeds the effort limit [\d.]+ N·m", message), message
    assert "velocity limit" not in message and "position limit" not in message
    log = run_simulation(sim, 0.3)
    status = log.status
    m = re.match(r"stopped: torque -?[\d.]+ on arm '(\w+)', joint '(iiwa_joint_\d)' exceeds the bound ([\d.]+) "
                 r"\(5 × its effort limit ([\d.]+) N·m\) at t = [\d.]+ s; its command had been at or beyond its effort "
                 r"limit [\d.]+ N·m \(saturated: the plant applies at most that\) since t = [\d.]+ s", status)
    assert m, status
    j = log.joint_names.index(f"{m.group(1)}/{m.group(2)}")
    assert float(m.group(4)) == pytest.approx(log.effort_limits[j], rel=1e-3)
    assert float(m.group(3)) == pytest.approx(5 * log.effort_limits[j], abs=0.05)
    assert "explicit-step" not in status and "damping" not in status
    if case == "effort_limit_1Nm":
        assert (m.group(1), m.group(2)) == ("left", "iiwa_joint_2")


def _fast_path(tmp_path, move_time=0.4):
    data = yaml.safe_load(open(scenario_path("two_iiwa_box"), encoding="utf-8"))
    data.update(name="two_iiwa_box_fast", duration=1.0)
    data["trajectory"]["move_time"] = move_time
    path = tmp_path / "fast.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def test_simulate_refuses_a_scenario_past_a_speed_limit_and_no_check_runs_it(tmp_path, capsys):
    path = _fast_path(tmp_path)
    out = tmp_path / "refused"
    assert main(["simulate", str(path), "--output", str(out), "--quiet"]) == REFUSED == 4
    err = capsys.readouterr().err
    assert "the run was not started" in err and "(--no-check runs it anyway)" in err
    assert re.search(r"arm 'left', joint 'iiwa_joint_4': speed [\d.]+ rad/s at t = \d\.\d{3} s exceeds the velocity "
                     r"limit 1\.309 rad/s", err), err
    assert not (out / "summary.json").exists() and not (out / "log.npz").exists()
    ran = tmp_path / "ran"
    assert main(["simulate", str(path), "--no-check", "--duration", "0.05", "--output", str(ran), "--quiet"]) == 0
    summary = json.loads((ran / "summary.json").read_text())
    assert summary["preflight"] == {"ran": False, "reason": "--no-check"} and summary["preflight_cost_s"] == 0.0


def test_simulate_records_the_preflight_it_ran(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", "--duration", "0.1", "--output", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    pre = summary["preflight"]
    assert pre["ran"] and pre["ok"] and not pre["refused"] and pre["limit_violations"] == []
    assert pre["duration_s"] == 0.1 and pre["step_s"] == 0.005 and summary["preflight_cost_s"] > 0


def test_a_sweep_trial_refused_by_the_preflight_is_a_result_naming_the_trial(tmp_path):
    from coop_drake.app.sweeps.trial import REFUSED as TRIAL_REFUSED
    from coop_drake.app.sweeps.trial import run_trial

    answer = run_trial({"scenario_yaml": _fast_path(tmp_path).read_text(), "label": "trial 7", "duration": 0.5})
    assert answer["status"].startswith(f"{TRIAL_REFUSED}: trial 7: the kinematic replay of the desired load motion")
    assert "arm 'left', joint 'iiwa_joint_4': speed" in answer["status"]
    pre = answer["summary"]["preflight"]
    assert pre["ran"] and pre["refused"] and pre["limit_violations"]
    assert answer["summary"]["status"] == answer["status"] and answer["files"] == {}
    # the warm-up run of a trial process skips it (it must compile the kernels whatever the scenario)
    warm = run_trial({"scenario_yaml": _fast_path(tmp_path).read_text(), "label": "warm-up", "duration": 0.01,
                      "preflight": False})
    assert warm["status"] == "completed" and warm["summary"]["preflight"]["ran"] is False


def test_check_rejects_a_bad_duration(capsys):
    assert main(["check", "--duration", "-1"]) == 1
    assert "--duration must be a finite number of seconds > 0" in capsys.readouterr().err


def test_a_long_run_replays_its_motion_and_one_second_of_hold():
    """A run's pre-flight covers the desired motion plus PREFLIGHT_HOLD_S of the final hold
    (after it the desired load is still), so a 600 s run costs no more to check than its motion."""
    from coop_drake.app.preflight import PREFLIGHT_HOLD_S, preflight_span

    scenario = load_scenario("two_iiwa_box")  # move_time 2.5 s
    assert PREFLIGHT_HOLD_S == 1.0
    assert preflight_span(scenario, 600.0) == 3.5 and preflight_span(scenario, 0.3) == 0.3
    assert preflight_span(scenario) == 3.5  # the scenario's own 6 s


def test_a_sweep_records_a_refused_trial_in_its_results(tmp_path):
    """End to end: a sweep over move_time whose fast trial the pre-flight refuses exits 0 with
    that trial's row saying so (naming the trial and the joint), the other trial completed."""
    import subprocess
    import sys

    from coop_drake.app.sweeps.commands import missing_sweep_modules

    if missing_sweep_modules():
        pytest.skip(f"needs the extra coop_drake[sweep] (missing: {missing_sweep_modules()})")
    import pandas as pd

    spec = tmp_path / "speeds.yaml"
    spec.write_text("scenario: two_iiwa_box\nduration: 0.3\naxes:\n  trajectory.move_time: [2.5, 0.4]\n"
                    "timeout_s: 300\n", encoding="utf-8")
    out = tmp_path / "sweep"
    run = subprocess.run([sys.executable, "-m", "coop_drake.app.cli", "sweep", str(spec), "--workers", "1",
                          "--output", str(out), "--quiet"], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "2 trials recorded (1 completed, 1 refused by the pre-flight)" in run.stdout, run.stdout
    table = pd.read_csv(out / "results.csv").set_index("trajectory.move_time")
    assert table.loc[2.5, "status"] == "completed"
    refused = table.loc[0.4, "status"]
    assert refused.startswith("refused by the pre-flight: trial 1: ") and "joint 'iiwa_joint_4': speed" in refused
