"""Derived default damping in the closed loop: the shipped scenarios keep their explicit
gains, the bar scenario (no damping given) runs with the derived ones, and the old fixed
gains make it diverge with a stop message that names the gains."""

import copy

import numpy as np
import pytest

from coop_drake.app.output.reporting import summarize
from coop_drake.app.simulation import build_simulation, run_simulation
from coop_drake.config.scenario import load_scenario

pytestmark = pytest.mark.numerics  # closed loops with derived damping: run again on generic-CPU kernels by .ci/run

#: The damping every shipped scenario except two_iiwa_bar gives explicitly (the
#: ControllerConfig defaults before derived damping; tests/data/golden_closed_loop.npz
#: was recorded with them).
FIXED_JOINT_DAMPING = [40.0, 40.0, 20.0, 20.0, 8.0, 4.0, 2.0]
FIXED_LOAD_DAMPING = [60.0, 60.0, 60.0, 6.0, 6.0, 6.0]


@pytest.mark.parametrize("name, k", [("two_iiwa_box", 2), ("three_iiwa_plate", 3), ("four_iiwa_plate", 4)])
def test_shipped_scenarios_keep_their_explicit_damping(name, k):
    sc = load_scenario(name)
    assert sc.controller.joint_damping == FIXED_JOINT_DAMPING
    assert sc.controller.load_damping == FIXED_LOAD_DAMPING
    gains = build_simulation(sc).controller.gains
    np.testing.assert_array_equal(gains.K_r, np.diag(np.tile(FIXED_JOINT_DAMPING, k)))
    np.testing.assert_array_equal(gains.K_o, np.diag(FIXED_LOAD_DAMPING))


def test_bar_scenario_derives_its_damping():
    sc = load_scenario("two_iiwa_bar")
    assert sc.controller.joint_damping == [] and sc.controller.load_damping == []
    sim = build_simulation(sc)
    K_r = np.diag(sim.controller.gains.K_r)
    np.testing.assert_allclose(K_r[:7], [6.740, 160.0, 8.246, 34.91, 1.202, 1.490, 0.1023], rtol=2e-3)
    # K_o: 100/s times the bar's mass (4 kg) and smallest principal inertia (about its axis)
    np.testing.assert_allclose(np.diag(sim.controller.gains.K_o), [400, 400, 400] + [0.10666667] * 3, rtol=1e-6)
    assert sim.gain_hints == []


def test_bar_short_run_with_derived_damping_does_not_stop():
    log = run_simulation(build_simulation(load_scenario("two_iiwa_bar")), duration=1.0)
    assert log.status == "completed"
    assert np.abs(log["velocity_error"].values).max() < 0.2  # rad/s: no chatter (the old gains: > 0.5 by 0.1 s)
    assert np.abs(log["actuation"].values).max() < 100.0


def test_bar_with_the_old_fixed_damping_diverges_and_the_stop_names_the_gains():
    sc = copy.deepcopy(load_scenario("two_iiwa_bar"))
    sc.controller.joint_damping = FIXED_JOINT_DAMPING
    sc.controller.load_damping = FIXED_LOAD_DAMPING
    sim = build_simulation(sc)
    log = run_simulation(sim, duration=1.5)
    assert log.stopped and "exceeds the bound" in log.status
    # chatter from the first steps: the velocity error grows beyond 0.5 rad/s within 0.1 s
    s = log["velocity_error"]
    assert np.abs(s.values[s.times <= 0.1]).max() > 0.5
    assert "the damping may be the cause, beyond the explicit-step bound: " in log.status
    # the closed chain's bound (the bar's inertia about its axis, 0.001 kg·m², joins both
    # joints 7 in one mode): h·λ_max = 3.06 there, with both joints 7 named
    assert ("closed chain (the arms holding the load, at the initial configuration): h·λ_max(M⁻¹K) = 3.06 ≥ 2 "
            "in a mode mostly of arm 'left' joint 7 (iiwa_joint_7), arm 'right' joint 7 (iiwa_joint_7)") in log.status


@pytest.mark.slow
def test_bar_full_run_with_derived_damping_meets_the_tracking_goal():
    log = run_simulation(build_simulation(load_scenario("two_iiwa_bar")))
    s = summarize(log)
    assert log.status == "completed"
    assert s["final_position_error_m"] < 1e-3
    assert s["final_orientation_error_deg"] < 0.1
