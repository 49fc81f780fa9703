"""``coop-drake identify`` on logs with known truth: synthetic logs of an analytic motion
(fast) and a closed-loop two_iiwa_box run with the shipped multisine (slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hostile import run_command
from identify_logs import BOX, write_log

from coop_drake.app import exit_codes
from coop_drake.dynamics.load_identification import principal_moments


def _identify(*argv):
    out = run_command(["identify", *map(str, argv)])
    assert out.status == exit_codes.COMPLETED, out.stderr
    return out


def test_json_of_an_exact_log_gives_the_true_load(tmp_path):
    write_log(tmp_path / "log.npz")
    d = json.loads(_identify(tmp_path, "--json").stdout)
    est = np.array([d["parameters"][n]["estimate"] for n in ("m", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")])
    # the first-order hold's error on 5 ms samples (measured: mass 2e-7, moments 1.6e-4)
    assert abs(est[0] / BOX[0] - 1) < 1e-5
    np.testing.assert_allclose(principal_moments(est), principal_moments(BOX), rtol=1e-3)
    assert d["wrench"] == "measured_wrenches" and d["physically_consistent"] and d["not_excited"] == []
    assert d["errors_against_log_truth"]["mass_relative"] == pytest.approx(est[0] / BOX[0] - 1)
    plot = tmp_path / "identification.png"
    assert d["residual_plot"] == str(plot) and plot.stat().st_size > 0
    assert all(d["parameters"][n]["standard_error"] is not None for n in d["parameters"])


def test_table_and_the_object_wrench(tmp_path):
    write_log(tmp_path / "log.npz")
    table = _identify(tmp_path / "log.npz", "--wrench", "object", "--no-plot").stdout
    assert "wrench from object_wrench" in table and "physically consistent: yes" in table
    assert "every parameter combination excited" in table
    assert not (tmp_path / "identification.png").exists()
    assert "m (kg)" in table and "against the log's true load: mass" in table


def test_noise_and_bias_on_one_wrist(tmp_path):
    """The faults study's sensor fault on arm 0 (noise 1 N / 0.1 N·m, bias [2, 0, −2] N,
    [0.1, 0, 0] N·m): without --bias the mass is off by the bias's weight (measured −4.0 %),
    with it (a bias per wrist sensor) every estimate is within 3 standard errors (measured:
    ≤ 0.91; mass +0.51 %, principal moments ≤ 2.5 %), and the arms' opposite torque biases,
    which cancel in F_o, are named as not identifiable."""
    write_log(tmp_path / "log.npz", noise=(1.0, 0.1), bias=[2.0, 0.0, -2.0, 0.1, 0.0, 0.0], seed=3)
    plain = json.loads(_identify(tmp_path, "--json", "--no-plot").stdout)
    assert plain["errors_against_log_truth"]["mass_relative"] < -0.03  # −2 N read as 0.2 kg
    d = json.loads(_identify(tmp_path, "--json", "--no-plot", "--bias").stdout)
    for name, p in d["parameters"].items():
        assert abs(p["least_squares"] - p["true"]) < 3 * p["standard_error"], name
    fz = d["bias"]["left/fz"]
    assert fz["estimate"] == pytest.approx(-2.0, abs=3 * fz["standard_error"])
    combos = set()
    for c in d["bias_not_identifiable"]:  # "0.71 left/tx - 0.71 right/tx", either overall sign
        a, n1, b, n2 = c.replace("- ", "-").replace("+ ", "").split()
        combos.add((n1, n2, float(a) * float(b) < 0, abs(float(a))))
    assert combos == {(f"left/{a}", f"right/{a}", True, 0.71) for a in ("tx", "ty", "tz")}, d["bias_not_identifiable"]
    assert d["physically_consistent"]


def test_a_motion_without_rotation_names_the_inertia(tmp_path):
    write_log(tmp_path / "log.npz", rotate=False)
    out = _identify(tmp_path, "--no-plot").stdout
    assert "not excited by the motion" in out
    for name in ("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz"):
        assert f"1.00 {name}" in out
    d = json.loads(_identify(tmp_path, "--no-plot", "--json").stdout)
    assert d["parameters"]["Ixx"]["standard_error"] is None and d["condition_number"] is None


def test_a_time_window(tmp_path):
    write_log(tmp_path / "log.npz")
    d = json.loads(_identify(tmp_path, "--json", "--no-plot", "--start", "2", "--end", "4").stdout)
    assert d["time_span_s"][0] >= 2.0 and d["time_span_s"][1] <= 4.0 and d["samples"] == 401


def test_a_payload_change_is_detected_and_reidentified(tmp_path):
    """+50 % at t = 4 s (mass and inertia), noise 1 N / 0.1 N·m: the split lands 40 ms after the
    change (the filter's lag, 1/λ = 50 ms), the new mass is within 5 % of 7.5 kg by 0.1 s after
    the change (measured 0.045 s), each segment's mass within 3 standard errors of its truth."""
    write_log(tmp_path / "log.npz", change=(4.0, 1.5), noise=(1.0, 0.1), seed=4)
    d = json.loads(_identify(tmp_path, "--json", "--no-plot", "--change").stdout)
    c = d["change"]
    assert c["detected"] and 4.0 <= c["time_s"] <= 4.1 and c["true"]["time_s"] == 4.0
    assert c["true"]["time_to_within_5_percent_s"] < 0.1
    for name, segment, mass in (("before", c["before"], BOX[0]), ("after", c["after"], 1.5 * BOX[0])):
        assert abs(segment["mass"] - mass) < 3 * segment["mass_standard_error"], (name, segment)
        assert segment["physically_consistent"]
    table = _identify(tmp_path, "--no-plot", "--change").stdout
    assert "payload change: detected at t = 4.0" in table and "the log's change: t = 4 s, x1.5 -> 7.5 kg" in table


def test_no_payload_change_is_reported_as_none(tmp_path):
    """Without a change the best split is ≤ 3 standard errors (measured: 2.69 here, at most 2.93
    on the closed-loop logs of docs/identification.md) of the 10 needed."""
    write_log(tmp_path / "log.npz", noise=(1.0, 0.1), seed=5)
    d = json.loads(_identify(tmp_path, "--json", "--no-plot", "--change").stdout)
    assert not d["change"]["detected"] and d["change"]["separation_standard_errors"] < 10
    assert "payload change: none significant" in _identify(tmp_path, "--no-plot", "--change").stdout


def test_a_streamed_log_still_going(tmp_path):
    """A run's ``log.stream/`` that has not finished (no status 'finished'): read as it is."""
    from coop_drake.app.output.log import load_log
    from coop_drake.app.output.log_stream import STREAM_FOLDER_NAME, LogStreamWriter

    write_log(tmp_path / "whole.npz")
    log = load_log(tmp_path / "whole.npz")
    names = ("load_state", "measured_wrenches", "object_wrench")
    columns, start = {}, 0
    for n in names:
        width = log[n].values.shape[1]
        columns[n] = (start, width, log[n].unit, log[n].labels)
        start += width
    meta = {k: v for k, v in log.metadata().items()}
    writer = LogStreamWriter(tmp_path / "run" / STREAM_FOLDER_NAME, columns, meta)
    half = log.num_samples // 2
    writer.append(log["load_state"].times[:half], np.concatenate([log[n].values[:half] for n in names], axis=1))
    writer.close()
    d = json.loads(_identify(tmp_path / "run", "--json", "--no-plot").stdout)
    assert d["samples"] == half - 1  # a simulation's first sample holds no measured wrench
    assert abs(d["errors_against_log_truth"]["mass_relative"]) < 1e-5  # as the whole log (measured 2e-7)


@pytest.mark.slow
def test_closed_loop_multisine_with_and_without_the_faults_study_sensor_fault(tmp_path):
    """two_iiwa_box under the paper's law with the shipped multisine (2 periods of 4 s), 8 s:
    identify on its log. Without a fault (measured at 12 s: mass 0.000 %, moments ≤ 0.03 %);
    with the faults study's fault on arm 0's wrist (noise 1 N / 0.1 N·m, bias [2, 0, −2] N,
    [0.1, 0, 0] N·m) and --bias, each estimate within 3 of its standard errors. The clean run's
    log cut to the signals ``coop-drake control`` logs gives the same estimates."""
    import copy

    from coop_drake.app.experiments.common import simulate
    from coop_drake.config.fault_config import FaultConfig
    from coop_drake.config.scenario import load_scenario

    base = load_scenario("two_iiwa_box")
    base.trajectory.kind = "multisine"
    for name, faults, extra in (
            ("clean", None, ()),
            ("fault", FaultConfig(wrench_noise_std=[1.0, 0.1], wrench_bias=[2.0, 0.0, -2.0, 0.1, 0.0, 0.0],
                                  faulty_arms=[0], seed=1), ("--bias",))):
        sc = copy.deepcopy(base)
        sc.faults = faults
        _, log = simulate(sc, 8.0)
        log.save_npz(tmp_path / f"{name}.npz")
        d = json.loads(_identify(tmp_path / f"{name}.npz", "--json", "--no-plot", *extra).stdout)
        e = d["errors_against_log_truth"]
        if faults is None:
            assert abs(e["mass_relative"]) < 1e-3 and max(map(abs, e["principal_moments_relative"])) < 1e-2, e
            # the signals coop-drake control logs: the load's motion from the arms (measured at 12 s:
            # mass 0.000 %, moments within 0.02 %, as from load_state)
            control = ("arm_state", "actuation", "load_pose_error", "measured_wrenches")
            log.signals = {k: log.signals[k] for k in control}
            log.save_npz(tmp_path / "control.npz")
            c = json.loads(_identify(tmp_path / "control.npz", "--json", "--no-plot").stdout)
            assert c["motion"].startswith("arm_state")
            ce = c["errors_against_log_truth"]
            assert abs(ce["mass_relative"]) < 1e-3 and max(map(abs, ce["principal_moments_relative"])) < 1e-2, ce
        else:
            for pname, p in d["parameters"].items():
                assert abs(p["least_squares"] - p["true"]) < 3 * p["standard_error"], (pname, p)
        assert d["physically_consistent"]


@pytest.mark.slow
def test_closed_loop_payload_change_at_30_s(tmp_path):
    """The payload-change fault (+50 % at 30 s) on two_iiwa_box with the multisine repeated
    (10 periods of 4 s), 40 s: the change is found at 30.045 s and the new mass is within 5 %
    of 7.5 kg 0.05 s after the change (measured), both segments consistent."""
    import copy

    from coop_drake.app.experiments.common import simulate
    from coop_drake.config.fault_config import FaultConfig
    from coop_drake.config.scenario import load_scenario

    sc = copy.deepcopy(load_scenario("two_iiwa_box"))
    sc.trajectory.kind = "multisine"
    sc.trajectory.cycles = 10.0
    sc.faults = FaultConfig(payload_change_time=30.0, payload_mass_factor=1.5)
    _, log = simulate(sc, 40.0)
    log.save_npz(tmp_path / "log.npz")
    c = json.loads(_identify(tmp_path, "--json", "--no-plot", "--change").stdout)["change"]
    assert c["detected"] and 30.0 <= c["time_s"] <= 30.1
    assert c["true"]["time_to_within_5_percent_s"] < 0.1
    assert abs(c["true"]["mass_after_relative_error"]) < 1e-3  # measured 0.000 %
    assert c["before"]["physically_consistent"] and c["after"]["physically_consistent"]


def test_a_user_scenarios_log_with_the_object_wrench_and_gravity(tmp_path):
    """A log of a scenario identify cannot look up: --wrench object with --gravity needs none."""
    write_log(tmp_path / "log.npz", scenario="my_cell")
    d = json.loads(_identify(tmp_path, "--json", "--no-plot", "--wrench", "object", "--gravity", "0", "0",
                             "-9.81").stdout)
    assert d["wrench"] == "object_wrench" and abs(d["errors_against_log_truth"]["mass_relative"]) < 1e-5


def test_a_control_log_gives_the_load_motion_through_the_arms(tmp_path):
    """``coop-drake control``'s log has no load_state: the load's pose and twist come from the
    arms' forward kinematics (here the arms held still at two_iiwa_box's nominal posture, the
    wrenches those of the box held there): the mass is exact, the inertia named not excited.
    (The closed-loop version is in the slow test below: the same estimates as from load_state.)"""
    from coop_drake.app.load_kinematics import load_state_from_arm_state
    from coop_drake.config.scenario import load_scenario
    from coop_drake.geometry.rotation import quaternion_to_rotation_matrix

    sc = load_scenario("two_iiwa_box")
    q = np.concatenate([a.nominal_q for a in sc.arms])
    row = np.concatenate((q, np.zeros(q.size)))
    state = load_state_from_arm_state(sc, row[None, :])[0]
    write_log(tmp_path / "log.npz", arm_state=row, signals=("arm_state", "measured_wrenches"), hardware=True,
              load_pose=(quaternion_to_rotation_matrix(state[:4], normalize=True), state[4:7]))
    d = json.loads(_identify(tmp_path, "--json", "--no-plot").stdout)
    assert d["motion"].startswith("arm_state") and abs(d["errors_against_log_truth"]["mass_relative"]) < 1e-6
    assert {w["combination"] for w in d["not_excited"]} == {f"1.00 {n}" for n in ("Ixx", "Iyy", "Izz", "Ixy", "Ixz",
                                                                                    "Iyz")}


def test_the_tools_inertial_forces_are_removed_exactly():
    """Wrist wrenches that keep two tools' M·A (point masses 0.3 kg at ±0.135 m on x, plus a
    rotational inertia; their ω × Iω removed, as a converter does): with the tools' terms
    (tool_wrench_terms, the momentum form) the box comes back to the first-order hold's
    error (measured: mass 2e-7, moments 1.6e-4); without, the moments read the tools' too:
    +0.8 %, +24.2 %, +20.9 % — what a coop-drake control log gives (docs/identification.md)."""
    from identify_logs import GRAVITY, analytic_motion, exact_wrench

    from coop_drake.app.load_kinematics import tool_wrench_terms
    from coop_drake.dynamics.load_identification import identify_load

    t = np.arange(0.0, 8.0, 0.005)
    m = analytic_motion(t)
    masses = np.array([0.3, 0.3])
    com = np.array([[-0.135, 0.0, 0.0], [0.135, 0.0, 0.0]])
    inertia = np.array([np.diag([1e-4, 2e-4, 2e-4])] * 2)
    F = exact_wrench(m, BOX)
    for i in range(2):  # each tool's m a_c at ρ = R c and I_W α, from the analytic accelerations
        rho = np.einsum("nij,j->ni", m["R"], com[i])
        a_c = m["a"] + np.cross(m["alpha"], rho) + np.cross(m["w"], np.cross(m["w"], rho))
        I_W = np.einsum("nij,jk,nlk->nil", m["R"], inertia[i], m["R"])
        F[:, :3] += masses[i] * a_c
        F[:, 3:] += np.cross(rho, masses[i] * a_c) + np.einsum("nij,nj->ni", I_W, m["alpha"])
    known = tool_wrench_terms(m["R"], m["w"], m["v"], masses, com, inertia)
    fixed = identify_load(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0, known=known)
    raw = identify_load(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0)
    assert abs(fixed.estimate[0] / BOX[0] - 1) < 1e-5
    np.testing.assert_allclose(principal_moments(fixed.estimate), principal_moments(BOX), rtol=1e-3)
    raw_err = principal_moments(raw.estimate) / principal_moments(BOX) - 1
    assert raw_err[1] > 0.15 and raw_err[2] > 0.15
