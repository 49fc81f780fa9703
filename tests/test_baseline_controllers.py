"""The non-adaptive baselines (coop_drake.systems.baseline_controllers, coop_drake.law.baseline_laws):
ports and sizes, a short closed loop per baseline holding the load, the scenario key, the experiment."""

import json

import numpy as np
import pytest

from coop_drake.app.experiments import run_experiment
from coop_drake.app.simulation import build_simulation, run_simulation
from coop_drake.config.scenario import load_scenario
from coop_drake.errors import GainError, ScenarioError
from coop_drake.geometry.rotation import rotation_exp
from coop_drake.law import baseline_laws as bl
from coop_drake.law.baseline_laws import CONTROLLER_KINDS
from coop_drake.systems.baseline_controllers import (
    CartesianImpedanceController,
    ComputedTorqueIntegralController,
    JointPdGravityController,
)
from coop_drake.systems.controller import AdaptiveCooperativeController

BASELINES = {
    "pd_gravity": JointPdGravityController,
    "computed_torque_integral": ComputedTorqueIntegralController,
    "cartesian_impedance": CartesianImpedanceController,
}
OUTPUTS = ("actuation", "load_pose_error", "reference_velocity", "velocity_error", "load_velocity_error",
           "parameter_estimates", "internal_force_integral", "internal_force_error", "null_space_residual",
           "jacobian_condition", "load_pose_disagreement", "singularity_damping", "weight")


def _hold(kind):
    sc = load_scenario("two_iiwa_box")
    sc.trajectory.kind = "hold"
    sc.trajectory.start_delay = 0.0
    sc.controller.kind = kind
    return sc


@pytest.fixture(scope="module", params=list(BASELINES))
def hold_run(request):
    sim = build_simulation(_hold(request.param))
    return request.param, sim, run_simulation(sim, 1.0)


def test_ports_and_sizes_match_the_adaptive_controller(hold_run):
    kind, sim, _ = hold_run
    ctl = sim.controller
    assert type(ctl) is BASELINES[kind] and isinstance(ctl, AdaptiveCooperativeController)
    n, k = sim.handle.n, sim.handle.k
    assert ctl.get_arm_state_input_port().size() == 2 * n
    assert ctl.get_desired_load_state_input_port().size() == 19
    assert ctl.get_measured_wrenches_input_port().size() == 6 * k
    assert ctl.get_actuation_output_port().size() == n
    assert ctl.get_actuation_output_port().get_name() == "actuation"
    names = [ctl.get_output_port(i).get_name() for i in range(ctl.num_output_ports())]
    assert names == list(OUTPUTS) + ["logged_signals"]  # every output but actuation again, for loggers
    for name in OUTPUTS:
        port = getattr(ctl, f"get_{name}_output_port")()
        assert port.get_name() == name
    own = {"pd_gravity": n, "computed_torque_integral": 6, "cartesian_impedance": 0}[kind]
    assert ctl.num_continuous_states() == ctl.num_robot_parameters + 7 + 6 * k + own


def test_short_closed_loop_holds_the_load(hold_run):
    kind, sim, log = hold_run
    assert log.status == "completed", log.status
    e = log["load_pose_error"].values
    ep = np.linalg.norm(e[:, :3], axis=1)
    assert ep[-1] < 1e-2  # m, after 1 s with the wrong nominal model (arms ±30 %, load mass −50 %)
    if kind == "computed_torque_integral":
        assert ep[-1] < 0.8 * ep.max()  # the integral of e is pulling the sag back
    else:
        assert ep[-1] < 5e-3
    assert np.linalg.norm(e[-1, 3:]) < np.radians(1.0)
    P = log["parameter_estimates"].values
    np.testing.assert_array_equal(P[-1], P[0])  # nothing adapts
    tau = log["actuation"].values
    assert np.all(np.isfinite(tau)) and np.abs(tau).max() < 200.0
    assert set(log.signals) >= {"actuation", "load_pose_error", "internal_force_error", "weight"}


def test_scenario_kind_is_validated_with_a_clear_error():
    sc = load_scenario("two_iiwa_box")
    sc.controller.kind = "lqr"
    with pytest.raises(ScenarioError, match="controller.kind must be one of adaptive, pd_gravity"):
        sc.validate()
    with pytest.raises(GainError, match="got 'lqr'"):
        build_simulation(sc)
    sc.controller.kind = "cartesian_impedance"
    sc.controller.baseline.cartesian_stiffness = [1000.0]
    with pytest.raises(ScenarioError, match="controller.baseline.cartesian_stiffness must be 2 finite values"):
        sc.validate()
    sc.controller.baseline.cartesian_stiffness = [1000.0, 50.0]
    sc.controller.baseline.joint_frequency = -1.0
    with pytest.raises(ScenarioError, match="controller.baseline.joint_frequency must be a finite number > 0"):
        sc.validate()
    assert load_scenario("two_iiwa_box").controller.kind == "adaptive"
    assert CONTROLLER_KINDS[0] == "adaptive"


def test_computed_torque_integral_freezes_the_estimates_and_integrates_e():
    sim = build_simulation(_hold("computed_torque_integral"))
    ctl = sim.controller
    assert not np.any(ctl.gains.adaptation_r) and not np.any(ctl.gains.adaptation_o)
    assert ctl.integral_gain == load_scenario("two_iiwa_box").controller.baseline.integral_gain
    from coop_drake.plant.cooperative_plant import arm_controller_plant

    x0 = ctl.estimator_state(ctl.CreateDefaultContext())
    slices = ctl.state_slices()
    adaptive_gains = build_simulation(load_scenario("two_iiwa_box")).controller.gains
    with pytest.raises(ValueError, match="zero adaptation gains"):
        ComputedTorqueIntegralController(
            [arm_controller_plant(sim.scenario, i) for i in range(sim.handle.k)], list(sim.handle.X_LoadTool),
            x0[slices["P_r"]], x0[slices["P_o"]], adaptive_gains, integral_gain=1.0)


def test_baseline_law_math():
    # The integral term enters v_o = ẋ_d − γe − K_I z and its derivative −K_I e; the pose is unchanged.
    d = np.zeros(19)
    d[3] = 1.0
    z, e = np.arange(6.0), np.arange(6.0) + 10
    out = bl.integral_augmented_desired(d, z, e, 0.5)
    np.testing.assert_array_equal(out[:7], d[:7])
    np.testing.assert_allclose(out[7:13], -0.5 * z)
    np.testing.assert_allclose(out[13:19], -0.5 * e)
    # The grasp twist map: v_t = v + ω × r.
    r, V = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, 3.0, 0.4, -0.5, 0.6])
    np.testing.assert_allclose(bl.grasp_twist_map(r) @ V, np.concatenate((V[:3] + np.cross(V[3:], r), V[3:])))
    # The load weight is shared: Σ f_i = −m g, and the wrenches sum to zero moment about the COM.
    from coop_drake.geometry.grasp import grasp_matrix, grasp_pinv
    G = grasp_matrix(np.array([[-0.15, 0, 0], [0.15, 0, 0]]))
    F = bl.load_weight_wrenches(grasp_pinv(G), 5.0, np.array([0, 0, -9.81]))
    np.testing.assert_allclose(G @ F, [0, 0, 5.0 * 9.81, 0, 0, 0], atol=1e-12)
    # Null-space torques exert no tool wrench.
    J = np.random.default_rng(0).normal(size=(6, 7))
    np.testing.assert_allclose(J @ bl.null_space_torque(J, np.ones(7)), 0.0, atol=1e-12)
    # Pose error and the desired tool poses.
    R = rotation_exp(np.array([0.0, 0.0, 0.1]))
    np.testing.assert_allclose(bl.pose_error(np.ones(3), R, np.zeros(3), np.eye(3)), [1, 1, 1, 0, 0, 0.1], atol=1e-12)
    d[0:3] = [1.0, 0.0, 0.0]
    d[10:13] = [0.0, 0.0, 1.0]
    p, Rt, Vt = bl.desired_tool_poses(d, np.array([[0.0, 0.5, 0.0]]), np.eye(3)[None])
    np.testing.assert_allclose(p, [[1.0, 0.5, 0.0]])
    np.testing.assert_allclose(Vt, [[-0.5, 0.0, 0.0, 0.0, 0.0, 1.0]])
    np.testing.assert_allclose(Rt[0], np.eye(3))


def test_baselines_experiment_short(tmp_path):
    res = run_experiment("baselines", tmp_path, duration=0.3, scenarios=["two_iiwa_box"])
    assert len(res["rows"]) == len(CONTROLLER_KINDS) * 2
    assert {r["controller"] for r in res["rows"]} == set(CONTROLLER_KINDS)
    assert all(r["status"] == "completed" for r in res["rows"])
    assert all(r["peak_position_error_after_change_mm"] is not None for r in res["rows"]
               if r["condition"] == "payload_change")
    assert (tmp_path / "baselines.png").exists() and (tmp_path / "baselines.md").exists()
    assert json.loads((tmp_path / "results.json").read_text())["experiment"] == "baselines"
    with pytest.raises(Exception, match="unknown controller"):
        run_experiment("baselines", tmp_path, duration=0.3, scenarios=["two_iiwa_box"], controllers=["nope"])


@pytest.mark.slow
def test_baselines_experiment_full(tmp_path):
    res = run_experiment("baselines", tmp_path)
    assert len(res["rows"]) == len(CONTROLLER_KINDS) * 2 * 2
    assert all(r["status"] == "completed" for r in res["rows"])


def test_default_kind_builds_the_adaptive_controller_and_baselines_check_their_inputs(hold_run):
    sim = build_simulation(load_scenario("two_iiwa_box"))
    assert type(sim.controller) is AdaptiveCooperativeController
    kind, bsim, _ = hold_run
    ctl = bsim.controller
    context = ctl.CreateDefaultContext()
    x = np.zeros(2 * bsim.handle.n)
    x[3] = np.nan
    ctl.get_arm_state_input_port().FixValue(context, x)
    d = np.zeros(19)
    d[3] = 1.0
    ctl.get_desired_load_state_input_port().FixValue(context, d)
    ctl.get_measured_wrenches_input_port().FixValue(context, np.zeros(6 * bsim.handle.k))
    from coop_drake.errors import InputError

    with pytest.raises(InputError, match=f"{type(ctl).__name__}: input port 'arm_state' has NaN/Inf"):
        ctl.get_actuation_output_port().Eval(context)
