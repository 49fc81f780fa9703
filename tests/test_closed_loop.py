"""Closed-loop runs of the shipped scenarios: the paper's claims, measured.

Each scenario is simulated once per module (its default 6 s: a motion, then a
hold) with the adaptive law, and the two-arm one also with frozen estimates.
"""

import copy
import math

import numpy as np
import pytest
from conftest import law_engines

from coop_drake.app.output.reporting import summarize
from coop_drake.app.simulation import build_simulation, run_simulation
from coop_drake.config.scenario import load_scenario
from coop_drake.geometry.grasp import grasp_matrix
from coop_drake.geometry.rotation import quaternion_to_rotation_matrix

# the paper's claims measured on closed loops: run again on generic-CPU kernels by .ci/run
pytestmark = pytest.mark.numerics


def _run(name, frozen=False):
    sc = load_scenario(name)
    cfg = copy.deepcopy(sc.controller)
    if frozen:  # Γ⁻¹ = 0: the same law with the wrong initial estimates held fixed
        cfg.robot_adaptation = [0.0, 0.0, 0.0]
        cfg.load_adaptation = [0.0, 0.0]
    sim = build_simulation(sc, controller_config=cfg)
    return sc, sim, run_simulation(sim)


@pytest.fixture(scope="module")
def two_arm():
    return _run("two_iiwa_box")


@pytest.fixture(scope="module")
def two_arm_frozen():
    return _run("two_iiwa_box", frozen=True)


@pytest.fixture(scope="module")
def three_arm():
    return _run("three_iiwa_plate")


#: The module's runs, each a fixture the parametrized tests get by name; the tests of one run
#: share a parallel worker (the group the conftest gives the fixture's direct users), so it
#: is simulated once.
RUNS = [pytest.param(run, marks=pytest.mark.xdist_group(f"{__name__}::{run}")) for run in ("two_arm", "three_arm")]


def test_adaptive_tracking_beats_frozen_estimates(two_arm, two_arm_frozen):
    _, _, log = two_arm
    _, _, frozen = two_arm_frozen
    s, f = summarize(log), summarize(frozen)
    assert log.status == "completed" and frozen.status == "completed"
    # End of the hold of the default trajectory: < 1 mm and < 0.1 degree.
    assert s["final_position_error_m"] < 1e-3
    assert s["final_orientation_error_deg"] < 0.1
    # The same gains without adaptation keep a steady error from the wrong masses.
    assert f["final_position_error_m"] > 1e-3
    assert f["final_position_error_m"] > 20 * s["final_position_error_m"]
    assert f["rms_position_error_m"] > 1.5 * s["rms_position_error_m"]


@pytest.mark.parametrize("run", RUNS)
def test_final_tracking(run, request):
    _, _, log = request.getfixturevalue(run)
    s = summarize(log)
    assert s["final_position_error_m"] < 1e-3
    assert s["final_orientation_error_deg"] < 0.1


@pytest.mark.parametrize("run", RUNS)
def test_corollary_1_exponential_envelope(run, request):
    """‖q̇ − v_r‖ and ‖ẋ − v_o‖ stay under C·e^{−λ(t − t_p)} while w_t = e^{λt}.

    t_p is the time of the peak (the arms start at rest on the reference; the
    error is created by the wrong estimates and peaks within ~0.1 s). The
    envelope has the paper's rate λ and a constant C ≤ 1.5 times the peak.
    """
    sc, _, log = request.getfixturevalue(run)
    lam = sc.controller.weighting.lam
    t_end = sc.controller.weighting.cap_time  # w_t = e^{λt} up to here
    for name in ("velocity_error", "load_velocity_error"):
        sig = log[name]
        m = sig.times <= t_end
        t, x = sig.times[m], np.linalg.norm(sig.values[m], axis=1)
        p = int(np.argmax(x))
        assert t[p] < 0.5
        envelope_constant = np.max(x[p:] * np.exp(lam * (t[p:] - t[p]))) / x[p]
        assert envelope_constant <= 1.5, f"{name}: ‖s‖ e^(λ(t - t_p)) grew to {envelope_constant:.2f} × its peak"
        assert x[-1] < np.exp(-lam * (t[-1] - t[p])) * 1.5 * x[p]


@pytest.mark.parametrize("run", RUNS)
def test_theorem_1_parameter_error_never_grows(run, request):
    """V of eq. (54) is non-increasing, so P̃ᵀΓP̃ never exceeds 2V(0) (≈ its initial value,
    since the arms start at rest on the reference, ρ(0) ≈ 0): P̂ stays bounded."""
    _, sim, log = request.getfixturevalue(run)
    g = sim.controller.gains
    P = log["parameter_estimates"].values
    assert np.isfinite(P).all()
    s_r = log.true_robot_parameters.size
    err = P - np.concatenate((log.true_robot_parameters, log.true_load_parameters))
    Gr, Go = np.linalg.inv(g.adaptation_r), np.linalg.inv(g.adaptation_o)
    W = (np.einsum("ti,ij,tj->t", err[:, :s_r], Gr, err[:, :s_r])
         + np.einsum("ti,ij,tj->t", err[:, s_r:], Go, err[:, s_r:]))
    rho0 = np.linalg.norm(log["velocity_error"].values[0])
    assert rho0 < 1e-4
    assert W.max() <= W[0] * (1 + 1e-6) + 1e-6


@pytest.mark.parametrize("run", RUNS)
def test_theorem_2_internal_forces_bounded_and_internal(run, request):
    sc, sim, log = request.getfixturevalue(run)
    FI = log["internal_force"]
    Fe = log["measured_wrenches"].values
    ls = log["load_state"]
    k = sim.handle.k
    r_load = np.array([X.translation() for X in sim.handle.X_LoadTool])
    worst = 0.0
    for j in range(0, FI.times.size, 10):
        R = quaternion_to_rotation_matrix(ls.values[j, :4], normalize=True)
        G = grasp_matrix(r_load @ R.T)
        worst = max(worst, np.linalg.norm(G @ FI.values[j]) / max(1.0, np.linalg.norm(Fe[j])))
    assert worst < 1e-9  # G F_I = 0 (eq. 16) to round-off
    ef = log["internal_force_error"].values
    assert np.isfinite(ef).all()
    F_Id = np.linalg.norm(np.asarray(sc.controller.internal_force).reshape(k, 6)[:, :3], axis=1).max()
    # e_f + K_f ∫e_f stays bounded (Theorem 2): here e_f never exceeds the initial squeeze error.
    assert np.linalg.norm(ef.reshape(-1, k, 6)[:, :, :3], axis=2).max() <= F_Id + 1.0
    # and after the motion the internal force is close to the desired one.
    assert np.linalg.norm(ef[-1].reshape(k, 6)[:, :3], axis=1).max() < 0.5


@pytest.mark.parametrize("run", RUNS)
def test_proposition_5_null_space_residual_vanishes_in_the_hold(run, request):
    sc, _, log = request.getfixturevalue(run)
    nsr = log["null_space_residual"]
    t_hold = sc.trajectory.motion_time()
    m = nsr.times >= t_hold
    start, end = nsr.values[m][0], nsr.values[-1]
    assert np.all(end < 1e-3)
    assert np.all(end < 0.2 * np.maximum(start, 1e-3))


def test_near_singular_posture_is_survived_by_the_damped_fallback():
    """Lifting the box 0.22 m stretches the arms towards a singular posture (A4 fails):
    with the plain J⁺ the torques explode and the run stops; with the documented
    damped-least-squares fallback the torques stay finite and the run goes on (with the
    torque stop off it completes, and the summary reports the singularity). The posture
    still asks more of the wrist than it has: joint 6 is commanded up to ~10 × its 40 N·m
    effort limit (measured 9.9 ×, saturated ~40 % of the run), so the default per-joint
    torque stop ends the damped run too, later than the plain one, naming the joint."""
    sc = load_scenario("two_iiwa_box")
    sc.trajectory.displacement = [0.0, 0.0, 0.22]
    sc.trajectory.rotation_deg = [0.0, 0.0, 0.0]
    sc.trajectory.move_time = 2.0
    plain = copy.deepcopy(sc.controller)
    plain.singularity_threshold = 0.0
    plain_log = run_simulation(build_simulation(sc, controller_config=plain), 3.0)
    assert plain_log.status.startswith("stopped: torque")
    sim = build_simulation(sc)
    stopped = run_simulation(sim, 3.0)
    assert stopped.status.startswith("stopped: torque") and "joint 'iiwa_joint_6'" in stopped.status
    assert "(5 × its effort limit 40 N·m)" in stopped.status and "saturated" in stopped.status
    assert stopped.end_time > plain_log.end_time
    log = run_simulation(sim, 3.0, max_torque=math.inf)
    s = summarize(log)
    assert log.status == "completed"
    assert s["singularity_fallback_active_fraction"] > 0.05
    assert s["max_jacobian_condition"] > 50
    assert np.isfinite(log["actuation"].values).all()


def test_compiled_and_numpy_controllers_give_the_same_closed_loop():
    """The same scenario with the compiled law and with the numpy reference: the logged
    trajectories agree to rounding over 0.5 s of motion (relative to each signal's
    largest value; the stiff weld constraints amplify rounding in the forces)."""
    sc = load_scenario("two_iiwa_box")
    logs = {}
    for backend, engine in law_engines().items():
        sim = build_simulation(sc)
        sim.controller.law = sim.controller.make_engine(engine)  # the engine injected by the test
        logs[backend] = run_simulation(sim, 0.5)
        assert logs[backend].status == "completed"
    a, b = logs["compiled"], logs["numpy"]
    # measured here: ~4e-13 (state, torques, pose error), 3e-15 (estimates), 1e-10 (the
    # internal forces, through the stiff welds)
    for name, rtol in (("arm_state", 1e-10), ("actuation", 1e-10), ("load_pose_error", 1e-10),
                       ("parameter_estimates", 1e-10), ("internal_force_error", 1e-8)):
        x, y = a[name].values, b[name].values
        np.testing.assert_array_equal(a[name].times, b[name].times)
        assert np.abs(x - y).max() <= rtol * np.abs(y).max(), name
