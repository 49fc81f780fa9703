"""The controller alone, with fixed inputs, against a straightforward evaluation of (29)–(47).

The reference below uses Drake's own kinematics and dynamics on each arm plant,
numpy's pinv, the paper's T_i and G written out literally, and central finite
differences (in time and along q + t·q̇) for v̇_r and v̇_o — nothing from the
controller's fast path.
"""

import dataclasses

import numpy as np
import pytest
from conftest import law_engines
from pydrake.math import RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable, SpatialInertia, UnitInertia

from coop_drake.config.controller_config import ControllerConfig, make_gains
from coop_drake.config.scenario import load_scenario
from coop_drake.dynamics.arm_chain import parameters_to_inertias, true_parameters
from coop_drake.dynamics.load_regressor import load_dynamics, load_parameters
from coop_drake.errors import GainError, ParameterEstimateError, SingularJacobianError
from coop_drake.geometry.rotation import rotation_exp
from coop_drake.law.weighting import WeightingSchedule
from coop_drake.plant.arm_model import arm_chain_of
from coop_drake.plant.cooperative_plant import arm_controller_plant
from coop_drake.plant.drake_reference import autodiff_regressor, drake_dynamics
from coop_drake.plant.initial_configuration import solve_initial_configuration
from coop_drake.systems.controller import AdaptiveCooperativeController, InputError
from coop_drake.trajectories.load_trajectory import PointToPoint


def _omega(r):
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


@pytest.fixture(scope="module")
def setup():
    sc = load_scenario("two_iiwa_box")
    plants = [arm_controller_plant(sc, i) for i in range(sc.num_arms)]
    chains = [arm_chain_of(p) for p in plants]
    init = solve_initial_configuration(sc)
    X_LT = [a.grasp_pose.to_rigid_transform() for a in sc.arms]
    cfg = ControllerConfig()
    cfg.joint_damping = [40.0, 40.0, 20.0, 20.0, 8.0, 4.0, 2.0]
    cfg.load_damping = [60.0, 60.0, 60.0, 6.0, 6.0, 6.0]
    cfg.internal_force = [[12.0, 0, 0, 0, 0, 0], [-12.0, 0, 0, 0, 0, 0]]
    cfg.force_integral_gain = [0.7, 0.5, 0.3, 0.1, 0.2, 0.05]
    cfg.weighting.kind = "exponential"
    cfg.weighting.lam = 0.8
    gains = make_gains(
        cfg, dofs=[c.n for c in chains], bodies=[c.b for c in chains],
        grasp_offsets_load=np.array([X.translation() for X in X_LT]), nominal_q=init.q + 0.05,
    )
    rng = np.random.default_rng(7)
    true_r = [true_parameters(c) for c in chains]
    P_r = np.concatenate([(p.reshape(-1, 10) * rng.uniform(0.7, 1.3, (p.size // 10, 1))).reshape(-1) for p in true_r])
    P_o = load_parameters(3.1, np.diag([0.05, 0.08, 0.06]) + 0.004 * np.ones((3, 3)))
    ctl = AdaptiveCooperativeController(plants, X_LT, P_r, P_o, gains)
    return sc, plants, chains, init, X_LT, gains, ctl, P_r, P_o, rng


class Reference:
    """A literal, slow evaluation of the paper's law for the test's fixed inputs."""

    def __init__(self, plants, X_LT, gains, traj):
        self.plants = plants
        self.contexts = [p.CreateDefaultContext() for p in plants]
        self.X_TL = [X.inverse() for X in X_LT]
        self.gains = gains
        self.traj = traj
        self.dofs = [p.num_positions() for p in plants]
        self.cuts = np.cumsum([0] + self.dofs)

    def arm(self, i, q, v=None):
        p, c = self.plants[i], self.contexts[i]
        qi = q[self.cuts[i]: self.cuts[i + 1]]
        p.SetPositions(c, qi)
        if v is not None:
            p.SetVelocities(c, v[self.cuts[i]: self.cuts[i + 1]])
        tool = p.GetFrameByName("tool")
        X_WT = p.CalcRelativeTransform(c, p.world_frame(), tool)
        Jw = p.CalcJacobianSpatialVelocity(c, JacobianWrtVariable.kV, tool, [0, 0, 0], p.world_frame(), p.world_frame())
        J_e = np.vstack((Jw[3:], Jw[:3]))  # rows [linear; angular] (eq. 11)
        X_WL = X_WT @ self.X_TL[i]
        r = X_WT.translation() - X_WL.translation()
        T = np.block([[np.eye(3), np.zeros((3, 3))], [_omega(r), np.eye(3)]])  # eq. (9)
        J = np.linalg.inv(T.T) @ J_e  # eq. (21)
        return X_WL, r, J_e, J

    def v_r(self, t, q):
        """v_r (33) and v_o (34) at time t and joint positions q (velocity-free)."""
        X_WL, _, _, _ = self.arm(0, q)
        d = self.traj.evaluate(t)
        E = X_WL.rotation().matrix() @ d.R.T
        aa = RotationMatrix(E).ToAngleAxis()
        phi = aa.angle() * aa.axis()
        e = np.concatenate((X_WL.translation() - d.p, phi))
        v_o = np.concatenate((d.v - self.gains.gamma * e[:3], E @ d.omega - self.gains.gamma * phi))
        out = []
        for i in range(len(self.plants)):
            _, _, _, J = self.arm(i, q)
            Jp = np.linalg.pinv(J)
            P = np.eye(J.shape[1]) - Jp @ J
            qi = q[self.cuts[i]: self.cuts[i + 1]]
            gH = self.gains.M_h[i] @ (qi - self.gains.q_c[self.cuts[i]: self.cuts[i + 1]])
            out.append(Jp @ v_o + self.gains.mu[i] * P @ gH)
        return np.concatenate(out), v_o, e


@pytest.fixture(scope="module")
def mixed_setup(tmp_path_factory):
    """An iiwa14 and a 6-joint variant (joint 7 welded): arms of different n_i, so the
    law's per-arm padding is exercised (n = 13, m = 7)."""
    import copy

    from conftest import write_six_joint_iiwa

    sc = copy.deepcopy(load_scenario("two_iiwa_box"))
    path = write_six_joint_iiwa(tmp_path_factory.mktemp("models") / "iiwa6.sdf")
    sc.arms[1].model = str(path)
    sc.arms[1].nominal_q = sc.arms[1].nominal_q[:6]
    plants = [arm_controller_plant(sc, i) for i in range(2)]
    chains = [arm_chain_of(p) for p in plants]
    assert [c.n for c in chains] == [7, 6]
    X_LT = [a.grasp_pose.to_rigid_transform() for a in sc.arms]
    cfg = ControllerConfig()
    cfg.joint_damping = [5.0]
    cfg.load_damping = [60.0, 60.0, 60.0, 6.0, 6.0, 6.0]
    cfg.internal_force = [[12.0, 0, 0, 0, 0, 0], [-12.0, 0, 0, 0, 0, 0]]
    cfg.force_integral_gain = [0.7, 0.5, 0.3, 0.1, 0.2, 0.05]
    cfg.weighting.kind = "exponential"
    cfg.weighting.lam = 0.8
    init = solve_initial_configuration(load_scenario("two_iiwa_box"))
    q0 = np.concatenate((init.q_arms[0], init.q_arms[1][:6]))
    gains = make_gains(
        cfg, dofs=[7, 6], bodies=[c.b for c in chains],
        grasp_offsets_load=np.array([X.translation() for X in X_LT]), nominal_q=q0 + 0.05,
    )
    rng = np.random.default_rng(5)
    true_r = [true_parameters(c) for c in chains]
    P_r = np.concatenate([(p.reshape(-1, 10) * rng.uniform(0.7, 1.3, (p.size // 10, 1))).reshape(-1) for p in true_r])
    P_o = load_parameters(3.1, np.diag([0.05, 0.08, 0.06]) + 0.004 * np.ones((3, 3)))
    ctl = AdaptiveCooperativeController(plants, X_LT, P_r, P_o, gains)
    Init = type("Init", (), {"q": q0, "X_WLoad": init.X_WLoad})
    return sc, plants, chains, Init, X_LT, gains, ctl, P_r, P_o, rng


def _literal_weight(schedule, t):
    """w_t written out from its definition (eq. 36; the capped blend of law/weighting.py), not the schedule's code:
    e^{λt} until t1, then log w = λ(t1 + τ − τ²/(2 t_blend)) on the blend, then the constant λ(t1 + t_blend/2)."""
    lam, t1, tb = schedule.lam, schedule.t1, schedule.t_blend
    if t <= t1:
        return np.exp(lam * t)
    tau = min(t - t1, tb)
    return np.exp(lam * (t1 + tau - tau * tau / (2.0 * tb)))


def _literal_rate(schedule, t, h=1e-6):
    """λ_t = ẇ/w by a central difference of the literal w_t (replaces λ in eqs. 42–43)."""
    return ((_literal_weight(schedule, t + h) - _literal_weight(schedule, t - h))
            / (2 * h * _literal_weight(schedule, t)))


def _literal_law(ref, plants, chains, gains, P_r, P_o, t, q, qdot, F_e, int_e_f, w, lam_t):
    """The paper's law (29)–(47) evaluated literally with the weight w and the rate lam_t in a_r, a_o (42)–(43)."""
    k = len(plants)
    v_r, v_o, e = ref.v_r(t, q)
    # Exact derivatives by central differences along (t, q + t q̇).
    h = 1e-5
    vp, vop, _ = ref.v_r(t + h, q + h * qdot)
    vm, vom, _ = ref.v_r(t - h, q - h * qdot)
    v_r_dot = (vp - vm) / (2 * h)
    v_o_dot = (vop - vom) / (2 * h)
    X_WL, _, J_e0, J0 = ref.arm(0, q, qdot)
    xdot = J0 @ qdot[: ref.dofs[0]]  # eq. (15) from arm 1
    a_r = v_r_dot + lam_t * (v_r - qdot)  # eq. (42)
    a_o = v_o_dot + lam_t * (v_o - xdot)  # eq. (43)
    s = qdot - v_r
    s_o = xdot - v_o
    rho, rho_o = w * s, w * s_o  # eqs. (36), (37)

    YP, YT_rho, offset = [], [], 0
    for i, p in enumerate(plants):
        sl = slice(ref.cuts[i], ref.cuts[i + 1])
        c = p.CreateDefaultContext()
        b = chains[i].b
        Pi = P_r[offset: offset + 10 * b]
        for (m, com, I), name in zip(parameters_to_inertias(Pi), chains[i].body_names):
            G_com = UnitInertia(*(np.diag(I) / m), *(I[[0, 0, 1], [1, 2, 2]] / m))
            M = SpatialInertia(m, com, G_com.ShiftFromCenterOfMass(-com))
            p.GetBodyByName(name).SetSpatialInertiaInBodyFrame(c, M)
        YP.append(drake_dynamics(p, c, q[sl], qdot[sl], v_r[sl], a_r[sl]))  # Y_r P̂_r = D̂a + Ĉv + Ĝ (19)
        Y = autodiff_regressor(p, p.CreateDefaultContext(), q[sl], qdot[sl], v_r[sl], a_r[sl])
        YT_rho.append(Y.T @ rho[sl])
        offset += 10 * b
    YP, YT_rho = np.concatenate(YP), np.concatenate(YT_rho)
    R = X_WL.rotation().matrix()
    Y_o = np.column_stack([load_dynamics(R, xdot[3:], v_o, a_o, np.eye(7)[j]) for j in range(7)])  # (18)
    rs, Jes = [], []
    for i in range(k):
        _, r, J_e, _ = ref.arm(i, q)
        rs.append(r)
        Jes.append(J_e)
    G = np.hstack([np.block([[np.eye(3), np.zeros((3, 3))], [_omega(r), np.eye(3)]]) for r in rs])  # eq. (9)
    G_pinv = np.linalg.pinv(G)  # eq. (16)
    F_Id = np.concatenate([np.concatenate((R @ f[:3], R @ f[3:])) for f in gains.internal_force_load])
    tau_f = F_Id - gains.K_f * int_e_f  # eq. (45)
    F_arm = G_pinv @ (load_dynamics(R, xdot[3:], v_o, a_o, P_o) - gains.K_o @ s_o) + tau_f
    tau = YP - gains.K_r @ s + np.concatenate([Jes[i].T @ F_arm[6 * i: 6 * i + 6] for i in range(k)])  # (44)
    P_r_dot = -gains.adaptation_r @ YT_rho * w  # eq. (46)
    P_o_dot = -gains.adaptation_o @ (Y_o.T @ rho_o) * w  # eq. (47)
    e_f = F_e - G_pinv @ (G @ F_e) - F_Id
    return {"v_r": v_r, "e": e, "s": s, "s_o": s_o, "tau": tau, "P_r_dot": P_r_dot, "P_o_dot": P_o_dot, "e_f": e_f}


#: (weighting, t): the exact exponential; the capped weighting (t1 = 0.5 s, t_blend = 1 s) in its blend,
#: where λ_t = 0.8·(1 − 0.2) = 0.64 ≠ λ, and after the cap, where λ_t = 0 ≠ λ = 0.8.
LITERAL_CASES = {
    "exponential": (WeightingSchedule("exponential", 0.8), 0.7),
    "capped_blend": (WeightingSchedule("capped", 0.8, t1=0.5, t_blend=1.0), 0.7),
    "capped_after_cap": (WeightingSchedule("capped", 0.8, t1=0.5, t_blend=1.0), 1.9),
}


def _controller_and_reference(arms, backend, case, request):
    """The controller's outputs and the literal law (λ_t and constant λ) at one fixed input."""
    sc, plants, chains, init, X_LT, gains, _, P_r, P_o, _ = request.getfixturevalue(arms)
    schedule, t = LITERAL_CASES[case]
    gains = dataclasses.replace(gains, weighting=schedule)
    ctl = AdaptiveCooperativeController(plants, X_LT, P_r, P_o, gains, engine=law_engines()[backend])
    assert type(ctl.law) is law_engines()[backend]
    rng = np.random.default_rng(11)
    n, k = ctl.n, ctl.k
    R0 = init.X_WLoad.rotation().matrix()
    p0 = init.X_WLoad.translation()
    traj = PointToPoint(p0, R0, p0 + [0.05, -0.03, 0.04], rotation_exp(np.array([0.1, -0.2, 0.15])) @ R0, 2.0)
    q = init.q + rng.normal(0, 0.01, n)  # the closed chain need not hold for the law itself
    qdot = rng.normal(0, 0.2, n)
    F_e = rng.normal(0, 5.0, 6 * k)
    int_e_f = rng.normal(0, 1.0, 6 * k)

    context = ctl.CreateDefaultContext()
    context.SetTime(t)
    ctl.get_arm_state_input_port().FixValue(context, np.concatenate((q, qdot)))
    ctl.get_desired_load_state_input_port().FixValue(context, traj.evaluate_vector(t))
    ctl.get_measured_wrenches_input_port().FixValue(context, F_e)
    x = context.get_mutable_continuous_state_vector()
    x.SetFromVector(np.concatenate((P_r, P_o, int_e_f)))

    ref = Reference(plants, X_LT, gains, traj)
    w, lam_t = _literal_weight(schedule, t), _literal_rate(schedule, t)
    args = (ref, plants, chains, gains, P_r, P_o, t, q, qdot, F_e, int_e_f)
    literal = _literal_law(*args, w, lam_t)
    constant_lam = _literal_law(*args, w, schedule.lam) if case != "exponential" else None
    return ctl, context, ref, gains, q, P_r, P_o, w, lam_t, literal, constant_lam


def _assert_matches(ctl, context, out):
    """The controller's torque (44) and state derivative (46)–(47), (60) agree with ``out`` to the test tolerances."""
    s_r = ctl.robot_parameter_count()
    tau = ctl.get_actuation_output_port().Eval(context)
    deriv = ctl.EvalTimeDerivatives(context).get_vector().CopyToVector()
    np.testing.assert_allclose(tau, out["tau"], rtol=1e-6, atol=1e-6 * np.abs(out["tau"]).max())
    np.testing.assert_allclose(deriv[:s_r], out["P_r_dot"], rtol=1e-6, atol=1e-6 * np.abs(out["P_r_dot"]).max())
    np.testing.assert_allclose(deriv[s_r: s_r + 7], out["P_o_dot"], rtol=1e-6, atol=1e-6 * np.abs(out["P_o_dot"]).max())
    np.testing.assert_allclose(deriv[s_r + 7:], out["e_f"], atol=1e-9)


@pytest.mark.parametrize("case", list(LITERAL_CASES))
@pytest.mark.parametrize("backend", ["compiled", "numpy"])
@pytest.mark.parametrize("arms", ["setup", "mixed_setup"])
def test_torque_and_state_derivatives_match_the_paper(arms, backend, case, request):
    ctl, context, ref, gains, q, P_r, P_o, w, lam_t, literal, _ = _controller_and_reference(arms, backend, case,
                                                                                             request)
    k = ctl.k
    schedule, t = LITERAL_CASES[case]
    expected_rate = {"exponential": 0.8, "capped_blend": 0.64, "capped_after_cap": 0.0}[case]
    assert lam_t == pytest.approx(expected_rate, abs=1e-8)
    np.testing.assert_allclose(ctl.get_load_pose_error_output_port().Eval(context), literal["e"], atol=1e-12)
    np.testing.assert_allclose(ctl.get_reference_velocity_output_port().Eval(context), literal["v_r"], atol=1e-10)
    np.testing.assert_allclose(ctl.get_velocity_error_output_port().Eval(context), literal["s"], atol=1e-10)
    np.testing.assert_allclose(ctl.get_load_velocity_error_output_port().Eval(context), literal["s_o"], atol=1e-10)
    _assert_matches(ctl, context, literal)
    np.testing.assert_allclose(ctl.get_internal_force_error_output_port().Eval(context), literal["e_f"], atol=1e-9)
    np.testing.assert_allclose(ctl.get_weight_output_port().Eval(context), [w, expected_rate], rtol=1e-14)
    np.testing.assert_allclose(ctl.get_parameter_estimates_output_port().Eval(context), np.concatenate((P_r, P_o)))
    # Proposition 5's residual ‖P_J ∇H‖ per arm.
    for i in range(k):
        _, _, _, J = ref.arm(i, q)
        P = np.eye(J.shape[1]) - np.linalg.pinv(J) @ J
        sl = slice(ref.cuts[i], ref.cuts[i + 1])
        gH = gains.M_h[i] @ (q[sl] - gains.q_c[sl])
        residual = ctl.get_null_space_residual_output_port().Eval(context)[i]
        assert residual == pytest.approx(np.linalg.norm(P @ gH), rel=1e-9)


@pytest.mark.parametrize("case", ["capped_blend", "capped_after_cap"])
@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_literal_test_tells_the_rate_lambda_t_from_the_constant_lambda(backend, case, request):
    """The mutation check of the literal test, without editing the source: where λ_t ≠ λ, the law
    written with the constant λ in a_r, a_o (eqs. 42–43) differs from the controller by far more than
    the literal test's tolerance, while the λ_t = ẇ/w version agrees with it to that tolerance."""
    ctl, context, _, _, _, _, _, _, _, literal, constant_lam = _controller_and_reference("setup", backend, case,
                                                                                          request)
    _assert_matches(ctl, context, literal)
    s_r = ctl.robot_parameter_count()
    tau = ctl.get_actuation_output_port().Eval(context)
    deriv = ctl.EvalTimeDerivatives(context).get_vector().CopyToVector()
    with pytest.raises(AssertionError):
        _assert_matches(ctl, context, constant_lam)
    for got, key in ((tau, "tau"), (deriv[:s_r], "P_r_dot"), (deriv[s_r: s_r + 7], "P_o_dot")):
        tolerance = 1e-6 * np.abs(literal[key]).max()  # the atol of _assert_matches
        assert np.abs(got - constant_lam[key]).max() > 1e3 * tolerance, key


def test_actuation_has_no_feedthrough_from_the_wrench_sensor(setup):
    ctl = setup[6]
    act = ctl.get_actuation_output_port().get_index()
    assert not ctl.HasDirectFeedthrough(ctl.get_measured_wrenches_input_port().get_index(), act)
    assert ctl.HasDirectFeedthrough(ctl.get_arm_state_input_port().get_index(), act)


def _fixed_context(ctl, init, t=0.2):
    c = ctl.CreateDefaultContext()
    c.SetTime(t)
    ctl.get_arm_state_input_port().FixValue(c, np.concatenate((init.q, np.zeros(ctl.n))))
    d = np.zeros(19)
    d[0:3] = init.X_WLoad.translation()
    d[3:7] = init.X_WLoad.rotation().ToQuaternion().wxyz()
    ctl.get_desired_load_state_input_port().FixValue(c, d)
    ctl.get_measured_wrenches_input_port().FixValue(c, np.zeros(6 * ctl.k))
    return c, d


def test_nan_inputs_stop_with_the_port_name_and_time(setup):
    ctl, init = setup[6], setup[3]
    c, d = _fixed_context(ctl, init)
    d[1] = np.nan
    ctl.get_desired_load_state_input_port().FixValue(c, d)
    with pytest.raises(InputError, match=r"desired_load_state.*t = 0.2"):
        ctl.get_actuation_output_port().Eval(c)
    c, d = _fixed_context(ctl, init)
    ctl.get_measured_wrenches_input_port().FixValue(c, np.full(6 * ctl.k, np.inf))
    with pytest.raises(InputError, match="measured_wrenches"):
        ctl.EvalTimeDerivatives(c)
    c, d = _fixed_context(ctl, init)
    x = np.concatenate((init.q, np.zeros(ctl.n)))
    x[3] = np.nan
    x[7 + 5] = np.inf  # arm 'right', joint 6
    ctl.get_arm_state_input_port().FixValue(c, x)
    with pytest.raises(InputError, match="arm_state") as info:
        ctl.get_actuation_output_port().Eval(c)
    assert "q left/iiwa_joint_4, q right/iiwa_joint_6 (entries [3, 12])" in str(info.value)


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_singular_posture_error_names_the_arm(setup, backend):
    """The controller re-raises the law's SingularJacobianError with the arm's name."""
    sc, plants, chains, init, X_LT, gains, ctl, P_r, P_o, rng = setup
    undamped = dataclasses.replace(gains, singularity_threshold=0.0, singularity_damping=0.0)
    ctl0 = AdaptiveCooperativeController(plants, X_LT, P_r, P_o, undamped, engine=law_engines()[backend])
    c, _ = _fixed_context(ctl0, init)
    x = np.concatenate((init.q, np.zeros(ctl0.n)))
    x[0:7] = 0.0  # arm 'left' stretched out: joints 1, 3, 5, 7 and the load COM on one axis, rank J < 6
    ctl0.get_arm_state_input_port().FixValue(c, x)
    with pytest.raises(SingularJacobianError, match=r"^arm 0 \('left'\): J J\^T is singular") as info:
        ctl0.get_actuation_output_port().Eval(c)
    assert info.value.arm == 0


def test_desired_quaternion_is_normalised_or_rejected(setup):
    ctl, init = setup[6], setup[3]
    c, d = _fixed_context(ctl, init)
    tau = ctl.get_actuation_output_port().Eval(c).copy()
    d[3:7] *= 1.0 + 5e-4
    c2, _ = _fixed_context(ctl, init)
    ctl.get_desired_load_state_input_port().FixValue(c2, d)
    np.testing.assert_allclose(ctl.get_actuation_output_port().Eval(c2), tau, rtol=1e-12, atol=1e-9)
    d[3:7] *= 1.1
    ctl.get_desired_load_state_input_port().FixValue(c2, d)
    with pytest.raises(InputError, match="quaternion has norm"):
        ctl.get_actuation_output_port().Eval(c2)


def test_construction_errors(setup):
    sc, plants, chains, init, X_LT, gains, ctl, P_r, P_o, rng = setup
    with pytest.raises(ParameterEstimateError, match="initial_robot_parameters"):
        AdaptiveCooperativeController(plants, X_LT, P_r[:-1], P_o, gains)
    with pytest.raises(ParameterEstimateError, match="initial_load_parameters"):
        AdaptiveCooperativeController(plants, X_LT, P_r, P_o[:3], gains)
    with pytest.raises(ValueError, match="grasp poses"):
        AdaptiveCooperativeController(plants, X_LT[:1], P_r, P_o, gains)
    with pytest.raises(GainError, match="different number of arms"):
        AdaptiveCooperativeController(plants[:1], X_LT[:1], P_r[: P_r.size // 2], P_o, gains)
