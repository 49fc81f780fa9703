"""The non-adaptive baselines (coop_drake.law.controller_kinds, coop_drake.law.baseline_laws,
coop_drake.systems.baseline_controllers): ports and sizes, a short closed loop per baseline holding
the load, the scenario key and the registry, the experiment."""

import json

import numpy as np
import pytest

from coop_drake.app.experiments import run_experiment
from coop_drake.app.simulation import build_simulation, run_simulation
from coop_drake.config.scenario import load_scenario
from coop_drake.errors import GainError, ScenarioError
from coop_drake.geometry.rotation import rotation_exp
from coop_drake.law import baseline_laws as bl
from coop_drake.law.controller_kinds import CONTROLLER_KINDS, AdaptiveLaw, ControllerLaw, controller_kind
from coop_drake.law.signals import controller_signals
from coop_drake.systems.baseline_controllers import ComputedTorqueIntegralController
from coop_drake.systems.controller import AdaptiveCooperativeController

BASELINES = [kind for kind in CONTROLLER_KINDS if kind != "adaptive"]
OUTPUTS = tuple(s.name for s in controller_signals())  # the adaptive controller's, from the signal table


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
    assert type(ctl) is AdaptiveCooperativeController and type(ctl.controller_law) is CONTROLLER_KINDS[kind]
    assert ctl.get_name() == f"{kind}_controller"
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
    assert list(CONTROLLER_KINDS)[0] == "adaptive"


def test_computed_torque_integral_freezes_the_estimates_and_integrates_e():
    sim = build_simulation(_hold("computed_torque_integral"))
    ctl = sim.controller
    assert not np.any(ctl.gains.adaptation_r) and not np.any(ctl.gains.adaptation_o)
    assert ctl.controller_law.integral_gain == load_scenario("two_iiwa_box").controller.baseline.integral_gain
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


def test_the_registry_maps_each_kind_to_its_law_and_names_the_registered_kinds_on_a_bad_one():
    """One registry: every entry is a ControllerLaw subclass under its own ``kind``; an unknown
    name is refused naming the field, the value and the registered kinds."""
    assert list(CONTROLLER_KINDS) == ["adaptive", "pd_gravity", "computed_torque_integral", "cartesian_impedance"]
    for kind, law in CONTROLLER_KINDS.items():
        assert issubclass(law, ControllerLaw) and law.kind == kind and law.label
        assert controller_kind(kind) is law
    with pytest.raises(GainError, match=r"^trial 3: controller\.kind must be one of adaptive, pd_gravity, "
                                        r"computed_torque_integral, cartesian_impedance; got 'lqr'$"):
        controller_kind("lqr", "trial 3: controller.kind")
    with pytest.raises(GainError, match=r"got \['adaptive'\]"):  # a list from YAML: not a name
        controller_kind(["adaptive"])


def test_the_adaptive_system_holds_the_adaptive_law_by_default():
    sim = build_simulation(load_scenario("two_iiwa_box"))
    assert type(sim.controller.controller_law) is AdaptiveLaw
    assert sim.controller.get_name() == "adaptive_cooperative_controller"


def test_a_new_kind_is_one_class_and_one_registry_entry(monkeypatch):
    """The design notes' example kind (docs/design.md, "Controller kinds"), executed as written and
    registered: the scenario accepts it, build_simulation builds the controller system holding it,
    and its torque is the law's τ = g(q; P̂_r(0)) − K_r q̇ at the state of the run's context."""
    import pathlib

    text = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "design.md").read_text()
    start = text.index("# src/coop_drake/law/controller_kinds/gravity_hold.py")
    namespace: dict = {}
    exec(compile(text[start:text.index("```", start)], "design.md", "exec"), namespace)
    law_class = namespace["GravityHoldLaw"]
    monkeypatch.setitem(CONTROLLER_KINDS, law_class.kind, law_class)
    sc = _hold("gravity_hold")
    sc.validate()
    sim = build_simulation(sc)
    ctl = sim.controller
    assert type(ctl.controller_law) is law_class and ctl.get_name() == "gravity_hold_controller"
    log = run_simulation(sim, 0.05)
    assert log.status == "completed"
    context = ctl.GetMyContextFromRoot(sim.diagram.CreateDefaultContext())
    x = ctl.get_arm_state_input_port().Eval(context)
    q, qdot = x[:sim.handle.n], x[sim.handle.n:]
    tau = ctl.get_actuation_output_port().Eval(context)
    np.testing.assert_array_equal(tau, ctl.controller_law.nominal_gravity(q) - np.diag(ctl.gains.K_r) * qdot)
