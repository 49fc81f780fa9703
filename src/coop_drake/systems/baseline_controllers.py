"""Non-adaptive baseline controllers with the ports of the adaptive controller.

Each baseline is a subclass of
:class:`~coop_drake.systems.controller.AdaptiveCooperativeController`: the same input
ports (``arm_state``, ``desired_load_state``, ``measured_wrenches``), the same
output ports with the same typed getters (``get_actuation_output_port()`` …), the same
input checks, and the same state-only half of the law (Jacobians, pseudo-inverses,
grasp matrix: the compiled ``measure``). What differs is the torque (the math is in
:mod:`coop_drake.law.baseline_laws`) and what some outputs mean:

==========================  =====================================================
output                       in a baseline
==========================  =====================================================
actuation                    the baseline's τ
load_pose_error              e of eq. (29) (arm 1's kinematics), as in the law
reference_velocity           the joint velocity tracked (PD: q̇_d of the IK;
                             impedance: J_e⁺ of the desired tool twists;
                             computed torque: v_r of eq. 33)
velocity_error               q̇ − reference_velocity
weighted_velocity_error      w_t · velocity_error (eq. 36's ρ_r with weight)
load_velocity_error          ẋ − ẋ_d (computed torque: ẋ − v_o)
parameter_estimates          the nominal P̂ (constant: nothing adapts)
internal_force_integral      ∫e_f (integrated but used only by computed torque)
internal_force_error,        as in the adaptive controller (state-only half)
null_space_residual, …
weight                       [1, 0] (computed torque: the law's w_t)
==========================  =====================================================

The continuous state is the adaptive controller's [P̂_r; P̂_o; ∫e_f] (P̂ frozen: its
rate is zero) followed by the baseline's own: q_d (PD), ∫e (computed torque), nothing
(impedance).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import OutputPort

from coop_drake.law import baseline_laws as bl
from coop_drake.systems.controller import AdaptiveCooperativeController


class _NominalModelBaseline(AdaptiveCooperativeController):
    """Shared parts of the PD and impedance baselines: nominal gravity compensation
    g(q; P̂_r(0)) (the numpy engine's Y_r(q, 0, 0, 0) P̂_r), the nominal load weight
    share G⁺[−m̂g; 0] through J_eᵀ, and the per-arm tool Jacobians J_e = T(r) J_i."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        xc0 = self.estimator_state(self.CreateDefaultContext())
        self._P_r_nominal = xc0[self._slice_P_r].copy()
        self._m_load_nominal = float(xc0[self._slice_P_o][0])
        self._zero_rates = np.zeros(self._slice_P_o.stop)
        self._R_load_tool = np.array([R.T for R in self._R_tool_load])

    def nominal_gravity(self, q: np.ndarray) -> np.ndarray:
        """(n,) g(q) with the nominal parameters P̂_r(0) (τ that holds the arms still)."""
        z = np.zeros(self.n)
        return self.arm_set.kinematics(q, z).inverse_dynamics(z, z, self._P_r_nominal)

    def tool_jacobians(self, meas) -> list:
        """Each arm's (6, n_i) tool Jacobian J_e,i (world frame, at the grasp point)."""
        out = []
        for i, chain in enumerate(self.arm_set.chains):
            r = meas.R_load_arms[i] @ self.grasp_offsets_load[i]
            out.append(bl.grasp_twist_map(r) @ meas.J[i][:, :chain.n])
        return out

    def feedforward_wrenches(self, meas, with_squeeze: bool) -> np.ndarray:
        """(6k,) nominal load weight share G⁺[−m̂g; 0], plus F_I,d in the world if asked."""
        F = bl.load_weight_wrenches(meas.G_pinv, self._m_load_nominal, self.arm_set.gravity)
        if with_squeeze:
            F = F + bl.internal_force_world(meas.R_load, self.gains.internal_force_load)
        return F

    def state_derivative(self, context) -> np.ndarray:
        """[0 (P̂ frozen); e_f; the baseline's own state rate]."""
        e_f = self._force_cache.Eval(context)[1]
        return np.concatenate((self._law(context).parameter_rates, e_f, self._law(context).state_rate))

    def _joint_state(self, context):
        x = self._arm_state_port.Eval(context)
        return x[:self.n], x[self.n:]


class JointPdGravityController(_NominalModelBaseline):
    """Joint-space PD toward an IK of the desired load path, plus nominal gravity compensation.

    τ = K_p (q_d − q) + K_d (q̇_d − q̇) + g(q; P̂_r(0)) + Σ J_eiᵀ G⁺[−m̂g; 0]_i, where q_d
    (state, starts at the initial posture) follows the desired load pose by resolved-rate
    integration per arm: q̇_d,i = J_i⁺(q_d)(ẋ_d − k_ik e_i(q_d)) + μ P_J ∇H_i(q_d) (the
    law's own J_i⁺ and null-space term of eq. 33 at q_d; e_i the load pose error as arm i's
    posture q_d,i carries it). No force control: the internal force is whatever the joint
    position errors give.

    Args:
        (as :class:`AdaptiveCooperativeController`), and
        stiffness: (n,) K_p diagonal (N·m/rad).
        damping: (n,) K_d diagonal (N·m·s/rad).
        ik_gain: k_ik (1/s).
        initial_posture: (n,) q_d(0), the plant's initial arm posture.
    """

    def __init__(self, *args, stiffness, damping, ik_gain: float, initial_posture, **kwargs):
        super().__init__(*args, extra_state=np.asarray(initial_posture, float), **kwargs)
        self.stiffness = np.asarray(stiffness, float).reshape(self.n)
        self.damping = np.asarray(damping, float).reshape(self.n)
        self.ik_gain = float(ik_gain)
        self._slice_q_d = slice(self._slice_int.stop, self._slice_int.stop + self.n)

    def _calc_law(self, context, value) -> None:
        self.evaluation_counts["law"] += 1
        desired = self._checked_desired(context)
        q, qdot = self._joint_state(context)
        q_d = self.estimator_state(context)[self._slice_q_d]
        meas = self._meas(context)
        meas_d = self.law.measure(q_d, np.zeros(self.n), validate=False)
        R_d = bl.desired_rotation(desired)
        xdot_d = bl.desired_load_twist(desired)
        qdot_d = np.empty(self.n)
        for i, sl in enumerate(self.arm_set.dof_slices):
            n_i = sl.stop - sl.start
            e_i = bl.pose_error(meas_d.p_load_arms[i], meas_d.R_load_arms[i], desired[bl.POSITION], R_d)
            qdot_d[sl] = bl.resolved_rate_velocity(meas_d.J_pinv[i][:n_i], xdot_d, e_i, self.ik_gain,
                                                   meas_d.null_velocity[i][:n_i])
        F = self.feedforward_wrenches(meas, with_squeeze=False)
        tau = bl.joint_pd_torque(q, qdot, q_d, qdot_d, self.stiffness, self.damping) + self.nominal_gravity(q)
        for i, (sl, J_e) in enumerate(zip(self.arm_set.dof_slices, self.tool_jacobians(meas))):
            tau[sl] += J_e.T @ F[6 * i:6 * i + 6]
        value.set_value(bl.BaselineLawOutput(
            tau=tau, e=bl.pose_error(meas.p_load, meas.R_load, desired[bl.POSITION], R_d), v_r=qdot_d,
            s_r=qdot - qdot_d, s_o=meas.xdot - xdot_d, parameter_rates=self._zero_rates, state_rate=qdot_d))

    def get_actuation_output_port(self) -> OutputPort:
        """``actuation`` (n): the PD + gravity torques."""
        return self._actuation_port


class CartesianImpedanceController(_NominalModelBaseline):
    """Per-arm Cartesian impedance with nominal gravity compensation and a feed-forward squeeze.

    τ_i = J_eiᵀ (−K_x e_t,i − D_x (V_t,i − V_t,d,i) + F_w,i + F_I,d,i) + g_i(q; P̂_r(0))
    + (I − J_ei⁺J_ei)(−K_n (q_i − q_c,i) − D_n q̇_i): e_t,i the tool's pose error toward
    its desired pose (from the desired load pose and the grasp), F_w,i = G⁺[−m̂g; 0]_i
    the nominal weight share, F_I,d,i the desired internal force in the world, and a
    null-space posture spring-damper (q_c: the law's redundancy centre).

    Args:
        (as :class:`AdaptiveCooperativeController`), and
        stiffness: (6,) K_x diagonal [N/m ×3, N·m/rad ×3], each arm.
        damping: (6,) D_x diagonal [N·s/m ×3, N·m·s/rad ×3].
        null_stiffness: (n,) K_n diagonal (N·m/rad).
        null_damping: (n,) D_n diagonal (N·m·s/rad).
    """

    def __init__(self, *args, stiffness, damping, null_stiffness, null_damping, **kwargs):
        super().__init__(*args, **kwargs)
        self.stiffness = np.asarray(stiffness, float).reshape(6)
        self.damping = np.asarray(damping, float).reshape(6)
        self.null_stiffness = np.asarray(null_stiffness, float).reshape(self.n)
        self.null_damping = np.asarray(null_damping, float).reshape(self.n)

    def _calc_law(self, context, value) -> None:
        self.evaluation_counts["law"] += 1
        desired = self._checked_desired(context)
        q, qdot = self._joint_state(context)
        meas = self._meas(context)
        R_d = bl.desired_rotation(desired)
        p_t_d, _, V_t_d = bl.desired_tool_poses(desired, self.grasp_offsets_load, self._R_load_tool)
        F = self.feedforward_wrenches(meas, with_squeeze=True)
        tau = self.nominal_gravity(q)
        v_r = np.empty(self.n)
        q_c = self.gains.q_c
        for i, (sl, J_e) in enumerate(zip(self.arm_set.dof_slices, self.tool_jacobians(meas))):
            p_t = meas.p_load_arms[i] + meas.R_load_arms[i] @ self.grasp_offsets_load[i]
            e_t = np.concatenate((p_t - p_t_d[i], bl.pose_error(p_t, meas.R_load_arms[i], p_t, R_d)[3:]))
            wrench = bl.impedance_wrench(e_t, J_e @ qdot[sl] - V_t_d[i], self.stiffness, self.damping)
            tau[sl] += J_e.T @ (wrench + F[6 * i:6 * i + 6])
            tau[sl] += bl.null_space_torque(
                J_e, -self.null_stiffness[sl] * (q[sl] - q_c[sl]) - self.null_damping[sl] * qdot[sl])
            v_r[sl] = np.linalg.pinv(J_e) @ V_t_d[i]
        xdot_d = bl.desired_load_twist(desired)
        value.set_value(bl.BaselineLawOutput(
            tau=tau, e=bl.pose_error(meas.p_load, meas.R_load, desired[bl.POSITION], R_d), v_r=v_r,
            s_r=qdot - v_r, s_o=meas.xdot - xdot_d, parameter_rates=self._zero_rates, state_rate=np.zeros(0)))

    def get_actuation_output_port(self) -> OutputPort:
        """``actuation`` (n): the impedance torques."""
        return self._actuation_port


class ComputedTorqueIntegralController(AdaptiveCooperativeController):
    """The adaptive law (eqs. 33–45) without adaptation, plus an integral of the load pose error.

    Built with zero adaptation gains (Γ_r⁻¹ = Γ_o⁻¹ = 0: P̂ stays at its nominal
    initial value, so eq. 44 is a computed-torque law with the nominal model), and
    v_o = ẋ_d − γe − K_I ∫e in place of eq. (34)
    (:func:`~coop_drake.law.baseline_laws.integral_augmented_desired`); ∫e is state.
    Each evaluation runs the law twice: once for e, once with the augmented desired state.

    Args:
        (as :class:`AdaptiveCooperativeController`, gains with zero adaptation), and
        integral_gain: K_I (1/s²); K_I = γ²/4 makes ė = −γe − K_I∫e critically damped.
    """

    def __init__(self, *args, integral_gain: float, **kwargs):
        super().__init__(*args, extra_state=np.zeros(6), **kwargs)
        if np.any(self.gains.adaptation_r) or np.any(self.gains.adaptation_o):
            raise ValueError("ComputedTorqueIntegralController needs zero adaptation gains (Γ⁻¹ = 0)")
        self.integral_gain = float(integral_gain)
        self._slice_e_int = slice(self._slice_int.stop, self._slice_int.stop + 6)

    def _calc_law(self, context, value) -> None:
        self.evaluation_counts["law"] += 1
        desired = self._checked_desired(context)
        xc = self.estimator_state(context)
        meas, t = self._meas(context), context.get_time()
        P_r, P_o, int_e_f = xc[self._slice_P_r], xc[self._slice_P_o], xc[self._slice_int]
        e = np.array(self.law.evaluate(meas, t, desired, P_r, P_o, int_e_f, validate=False).e)
        augmented = bl.integral_augmented_desired(desired, xc[self._slice_e_int], e, self.integral_gain)
        value.set_value(self.law.evaluate(meas, t, augmented, P_r, P_o, int_e_f, validate=False))

    def state_derivative(self, context) -> np.ndarray:
        """[0 (Γ⁻¹ = 0); e_f; e]."""
        law = self._law(context)
        return np.concatenate((law.parameter_rates, self._force_cache.Eval(context)[1], law.e))

    def get_actuation_output_port(self) -> OutputPort:
        """``actuation`` (n): τ of eq. (44) with the frozen nominal P̂ and v_o with ∫e."""
        return self._actuation_port


def add_baseline_controller(builder, kind: str, baseline, controller_args, controller_kwargs, inertia,
                            initial_posture) -> AdaptiveCooperativeController:
    """Adds the baseline ``kind`` to ``builder`` and returns it (ports not connected).

    Args:
        builder: a DiagramBuilder.
        kind: ``pd_gravity``, ``computed_torque_integral`` or ``cartesian_impedance``.
        baseline: the :class:`~coop_drake.config.controller_config.BaselineConfig` gains.
        controller_args, controller_kwargs: what
            :class:`~coop_drake.systems.controller.AdaptiveCooperativeController` takes
            (arm plants, grasps, nominal P̂_r, P̂_o, gains; tool body, backend, …).
        inertia: the scenario's :class:`~coop_drake.plant.damping.NominalInertia` (PD gains).
        initial_posture: (n,) the plant's initial arm posture (q_d(0) of the PD's IK).
    """
    if kind == "pd_gravity":
        M_jj = np.concatenate([np.diag(M) for M in inertia.mass_matrices])
        w = baseline.joint_frequency
        system = JointPdGravityController(*controller_args, stiffness=w * w * M_jj, damping=2.0 * w * M_jj,
                                          ik_gain=baseline.ik_gain, initial_posture=initial_posture,
                                          **controller_kwargs)
    elif kind == "computed_torque_integral":
        system = ComputedTorqueIntegralController(*controller_args, integral_gain=baseline.integral_gain,
                                                  **controller_kwargs)
    elif kind == "cartesian_impedance":
        K_x, D_x = baseline.cartesian_gains()
        gains = controller_args[4]
        system = CartesianImpedanceController(*controller_args, stiffness=K_x, damping=D_x,
                                              null_stiffness=np.full(gains.q_c.size, baseline.null_stiffness),
                                              null_damping=np.diag(gains.K_r), **controller_kwargs)
    else:
        raise ValueError(f"unknown baseline controller kind {kind!r}")
    system = builder.AddSystem(system)
    system.set_name(f"{kind}_controller")
    return system
