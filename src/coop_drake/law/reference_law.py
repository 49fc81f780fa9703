"""The adaptive cooperative control law of Sections 3–4 as plain numpy functions.

This module is the paper's block diagram without the Drake framework around it:

* :func:`measure_arms` — everything that depends only on the measured arm state
  [q; q̇]: the load pose and twist from arm 1 and its grasp (assumption A1), the
  load Jacobians J_i = T_i⁻ᵀ J_ei (eq. 21) and their time derivatives, J_i⁺, the
  null-space terms of v_r (eq. 33), the grasp matrix G (eq. 9) and its
  pseudo-inverse (eq. 16).
* :func:`evaluate_control_law` — everything that also depends on time, the
  desired load state and the controller state [P̂_r; P̂_o; ∫e_f]: e (29), v_o (34),
  v_r (33), a_r (42), a_o (43), ρ (36)–(37), τ (44)–(45) and the update laws
  (46)–(47).

The split is the controller's cache structure: Drake's simulator evaluates the
controller twice per plant step at the same measured state but two different
times (see :mod:`coop_drake.systems.controller`), so the first half is computed once.

These functions are the reference implementation (:class:`NumpyControlLaw`); the
controller runs by default their compiled twin, :mod:`coop_drake.law.compiled_law`,
which the tests hold to these results. To be an independent reference they are built
only from numpy functions, each tested on its own (:mod:`coop_drake.dynamics.arm_chain`,
:mod:`coop_drake.dynamics.redundancy`, :func:`coop_drake.dynamics.load_regressor.load_regressor_reference`,
:mod:`coop_drake.geometry.rotation`, :mod:`coop_drake.geometry.grasp`): nothing on their
call path runs compiled (numba) code (tests/test_compiled_law.py checks it).

Orientation. The paper writes e = x − x_d for a 6-vector x whose derivative is
ẋ = [ẋ_p; ω]; no such x exists for rotations. Here the orientation error is the
rotation vector φ = log(R R_dᵀ) (world frame) and the angular part of the load
reference velocity is v_o,ω = E ω_d − γφ with E = R R_dᵀ. Because
φ̇ = J_l(φ)⁻¹(ω − Eω_d) and J_l(φ)φ = φ, ω = v_o,ω gives φ̇ = −γφ exactly, the
rotational counterpart of ė = −γe (eq. 81); at e = 0, v_o = ẋ_d as in (34).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, cast

import numpy as np

from coop_drake.dynamics.load_regressor import load_regressor_reference
from coop_drake.dynamics.redundancy import jacobian_condition, null_space_term_and_rate, singularity_robust_pinv_and_dot
from coop_drake.geometry.grasp import grasp_matrix, grasp_pinv
from coop_drake.geometry.rotation import cross, orientation_error_rate, quaternion_to_rotation_matrix, rotation_log
from coop_drake.law.adaptation_modifications import AdaptationModifier, adaptation_modifier
from coop_drake.law.composite_adaptation import composite_term_numpy, filter_rate_numpy
from coop_drake.law.layout import (
    ARM_1_LOAD_POSE,
    ARM_MEASUREMENT_FIELDS,
    DESIRED_LOAD_STATE_SIZE,  # noqa: F401 (defined here before; kept importable)
    LAW_OUTPUT,
    MEASUREMENT,
    PARAMETER_RATE_FIELDS,
)
from coop_drake.numerics.array_types import ArrayLike, FloatArray, IntArray
from coop_drake.trajectories.load_state_layout import (
    ACCELERATION,
    ANGULAR_ACCELERATION,
    ANGULAR_VELOCITY,
    POSITION,
    QUATERNION,
    VELOCITY,
)

if TYPE_CHECKING:  # annotations only: the module's imports stay those of the numpy reference
    from coop_drake.dynamics.arm_chain import ArmSet
    from coop_drake.dynamics.arm_set_state import ArmSetState
    from coop_drake.law.gains import ControllerGains
    from coop_drake.numerics.buffer_layout import BufferLayout


class ArmLayout:
    """Maps stacked joint vectors (n = Σ n_i) to arrays padded per arm (k, m).

    m = max n_i; arm i's joints fill the first n_i slots of row i, the rest are
    zero. Padding lets the law run as a few batched numpy calls for all arms.

    Args:
        dofs: n_i of each arm.
        q_c: (n,) stacked centre of the redundancy cost (88).
        M_h: k matrices (n_i, n_i) of the cost (88).
    """

    def __init__(self, dofs: Sequence[int], q_c: FloatArray | None = None,
                 M_h: Sequence[ArrayLike] | None = None) -> None:
        self.dofs = tuple(int(d) for d in dofs)
        self.k = len(self.dofs)
        self.m = max(self.dofs)
        self.n = sum(self.dofs)
        self.index: IntArray = np.concatenate([i * self.m + np.arange(d) for i, d in enumerate(self.dofs)])
        self.q_c = self.pad(np.zeros(self.n) if q_c is None else q_c)
        self.M_h: FloatArray = np.zeros((self.k, self.m, self.m))
        for i, d in enumerate(self.dofs):
            self.M_h[i, :d, :d] = np.eye(d) if M_h is None else M_h[i]

    def pad(self, x: FloatArray) -> FloatArray:
        """(n,) stacked -> (k, m) padded with zeros."""
        out = np.zeros(self.k * self.m)
        out[self.index] = x
        return out.reshape(self.k, self.m)

    def unpad(self, x: FloatArray) -> FloatArray:
        """(k, m) padded -> (n,) stacked."""
        out: FloatArray = x.reshape(-1)[self.index]
        return out


def _attributes(layout: BufferLayout, names: Sequence[str]) -> str:
    """The ``Attributes:`` lines of a generated docstring for the fields ``names`` of ``layout``."""
    return "".join(f"    {name}: {layout.summary(name)}.\n" for name in names)


class _ArmMeasurementProperties:
    """What :class:`ArmMeasurement` computes from its fields."""

    __slots__ = ()

    if TYPE_CHECKING:
        def __getattr__(self, name: str) -> FloatArray:
            """For mypy: the array fields, generated from the layout (see :class:`ArmMeasurement`)."""

    @property
    def jacobian_condition(self) -> FloatArray:
        """(k,) condition number of each J_i (large: near a singular posture)."""
        return jacobian_condition(self.J, self.JJt)

    @property
    def load_pose_disagreement(self) -> FloatArray:
        """(2,) see :func:`load_pose_disagreement`."""
        return load_pose_disagreement(cast("ArmMeasurement", self))  # its one subclass


_ARM_MEASUREMENT_DOC = (
    """Quantities of the control law that depend only on the measured [q; q̇].

Its fields other than qdot, R_load, p_load and dynamics are those of
:data:`coop_drake.law.layout.MEASUREMENT` (:data:`~coop_drake.law.layout.ARM_MEASUREMENT_FIELDS`),
the compiled law's measurement buffer. Arrays with an ``m`` axis are padded per arm to
the largest n_i (padded joints have zero Jacobian columns and zero entries everywhere).

Attributes:
    qdot: (n,) stacked joint velocities.
    R_load, p_load: load orientation (3, 3) and centre-of-mass position (3,) from arm 1
        and its grasp (eq. 21, x = K_1(q_1)): arm 1's rows of R_load_arms, p_load_arms.
""" + _attributes(MEASUREMENT, ARM_MEASUREMENT_FIELDS) + """\
    dynamics: the arm-set kinematic state, for the regressor products (an
        ``ArmSetState``; the compiled law keeps its own kinematic arrays instead).
""")

# The class is made at run time from the layout; mypy reads the declaration in the else branch.
# (`if not TYPE_CHECKING`, not `if TYPE_CHECKING`: pdoc executes the bodies of `if TYPE_CHECKING:`
# blocks in the module, which would replace the class by its declaration.)
if not TYPE_CHECKING:
    ArmMeasurement = dataclasses.make_dataclass(
        "ArmMeasurement",
        [("qdot", np.ndarray)] + [(name, np.ndarray) for name in (*ARM_1_LOAD_POSE, *ARM_MEASUREMENT_FIELDS)]
        + [("dynamics", object)],
        bases=(_ArmMeasurementProperties,),
        namespace={"__module__": __name__, "__doc__": _ARM_MEASUREMENT_DOC},
    )
else:
    class ArmMeasurement(_ArmMeasurementProperties):
        """As mypy sees the class made above at run time: its array fields come from
        :data:`coop_drake.law.layout.MEASUREMENT`, so they are not written out again here (the
        inherited ``__getattr__`` gives each one the type FloatArray); ``dynamics`` is not an array."""

        dynamics: ArmSetState

        def __init__(self, **fields: FloatArray | ArmSetState) -> None: ...


def measure_arms(arm_set: ArmSet, layout: ArmLayout, q_stacked: FloatArray, qdot_stacked: FloatArray,
                 p_tool_load: FloatArray, R_tool_load: FloatArray, gains: ControllerGains) -> ArmMeasurement:
    """Evaluates the state-only half of the control law.

    Args:
        arm_set: a :class:`coop_drake.dynamics.arm_chain.ArmSet` of the k arms.
        layout: the :class:`ArmLayout` of the arms (with q_c and M_h of eq. 88).
        q_stacked, qdot_stacked: (n,) measured joint positions and velocities.
        p_tool_load: (k, 3) load centre of mass in each tool frame.
        R_tool_load: (k, 3, 3) load orientation in each tool frame.
        gains: the :class:`coop_drake.law.gains.ControllerGains`.

    Raises:
        ValueError: wrong sizes or NaN/Inf in q, q̇.
        SingularJacobianError: J_i J_iᵀ singular with no damping configured (naming the arm).
    """
    st = arm_set.kinematics(q_stacked, qdot_stacked)
    R_tool, p_tool = st.R_tool, st.p_tool
    # Rigid grasp (A1): each tool frame carries the load frame at a fixed offset.
    rp = (R_tool @ p_tool_load[..., None])[..., 0]
    p_load_i = p_tool + rp
    r = -rp  # grasp point minus load COM, world (eq. 6's r_i)
    # J_i = T_i^{-T} J_ei (eq. 21) is the Jacobian of the load COM point carried by
    # arm i's tool; J̇_i its exact time derivative (the point moves with the tool).
    J, J_dot = st.point_jacobian_and_dot(p_load_i)
    # J_i⁺ = J_iᵀ(J_iJ_iᵀ)⁻¹ and d/dt J_i⁺ (eqs. 22–26), damped near singularities.
    J_pinv, J_pinv_dot, JJt, damping = singularity_robust_pinv_and_dot(
        J, J_dot, gains.singularity_threshold, gains.singularity_damping
    )
    qdot = layout.pad(qdot_stacked)
    xdot = J[0] @ qdot[0]  # eq. (15): ẋ = J_1 q̇_1
    # Null-space term μ P_J ∇H (eqs. 33, 88) and its exact derivative, with
    # ∇H = M_h (q − q_c) and d(∇H)/dt = M_h q̇ (eq. 92); P_J is never formed.
    V = layout.M_h @ np.stack((layout.pad(q_stacked) - layout.q_c, qdot), axis=-1)  # [∇H, M_h q̇]
    P_gH, d_P_gH = null_space_term_and_rate(J, J_dot, J_pinv, J_pinv_dot, V[..., 0], V[..., 1])
    mu = gains.mu[:, None]
    G = grasp_matrix(r)
    R_load_i = R_tool @ R_tool_load
    return ArmMeasurement(
        qdot=qdot_stacked, R_load=R_load_i[0], p_load=p_load_i[0], R_load_arms=R_load_i, p_load_arms=p_load_i,
        xdot=xdot, r=r, J=J,
        J_pinv=J_pinv, J_pinv_dot=J_pinv_dot, null_velocity=mu * P_gH, null_velocity_dot=mu * d_P_gH,
        null_space_residual=np.sqrt((P_gH * P_gH).sum(axis=1)), G=G, G_pinv=grasp_pinv(G, validate=False),
        JJt=JJt, damping=damping, dynamics=st,
    )


class _ControlLawOutputProperties:
    """What :class:`ControlLawOutput` computes from its fields."""

    __slots__ = ()

    if TYPE_CHECKING:
        def __getattr__(self, name: str) -> FloatArray:
            """For mypy: the array fields, generated from the layout (see :class:`ControlLawOutput`)."""

        def __setattr__(self, name: str, value: FloatArray) -> None:
            """For mypy: the array fields may be replaced (the robustness modifications do)."""

    @property
    def parameter_rates(self) -> FloatArray:
        """[Ṗ_r; Ṗ_o], eqs. (46)–(47)."""
        rates: FloatArray = np.concatenate([getattr(self, name) for name in PARAMETER_RATE_FIELDS])
        return rates


_CONTROL_LAW_OUTPUT_DOC = (
    """Everything eqs. (29)–(47) produce at one instant.

Its array fields are those of :data:`coop_drake.law.layout.LAW_OUTPUT`, the compiled
law's output buffer (dimensions n joints, s_r robot parameters).

Attributes:
""" + _attributes(LAW_OUTPUT, LAW_OUTPUT.names) + """\
    w, rate: the weight w_t and λ_t = ẇ/w.
""")

# The class is made at run time from the layout; mypy reads the declaration in the else branch.
# (`if not TYPE_CHECKING`, not `if TYPE_CHECKING`: pdoc executes the bodies of `if TYPE_CHECKING:`
# blocks in the module, which would replace the class by its declaration.)
if not TYPE_CHECKING:
    ControlLawOutput = dataclasses.make_dataclass(
        "ControlLawOutput",
        [(name, np.ndarray) for name in LAW_OUTPUT.names] + [("w", float), ("rate", float)],
        bases=(_ControlLawOutputProperties,),
        namespace={"__module__": __name__, "__doc__": _CONTROL_LAW_OUTPUT_DOC},
    )
else:
    class ControlLawOutput(_ControlLawOutputProperties):
        """As mypy sees the class made above at run time: its array fields come from
        :data:`coop_drake.law.layout.LAW_OUTPUT`, so they are not written out again here (the
        inherited ``__getattr__`` and ``__setattr__`` type each one FloatArray); w and rate are floats."""

        w: float
        rate: float

        def __init__(self, **fields: FloatArray | float) -> None: ...


def load_reference(meas: ArmMeasurement, desired: FloatArray,
                   gamma: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """e (29), v_o (34) and v̇_o for the load, from the measurement and x_d.

    With E = R R_dᵀ, φ = log E and Ė = [ω − Eω_d]× E: φ̇ = J_l(φ)⁻¹(ω − Eω_d) and
    d/dt(Eω_d) = ω × Eω_d + E α_d (see the module docstring).

    Returns:
        (e, v_o, v_o_dot), each (6,).
    """
    R_d = quaternion_to_rotation_matrix(desired[QUATERNION], validate=False)
    E = meas.R_load @ R_d.T
    phi = rotation_log(E, validate=False)
    E_w_d, E_alpha_d = E @ desired[ANGULAR_VELOCITY], E @ desired[ANGULAR_ACCELERATION]
    v, w = meas.xdot[:3], meas.xdot[3:]
    phi_dot = orientation_error_rate(phi, w, E_w_d, validate=False)
    e = np.concatenate((meas.p_load - desired[POSITION], phi))  # eq. (29)
    v_o = np.concatenate((desired[VELOCITY], E_w_d)) - gamma * e  # eq. (34)
    v_o_dot = np.concatenate((desired[ACCELERATION], cross(w, E_w_d) + E_alpha_d)) - gamma * np.concatenate(
        (v - desired[VELOCITY], phi_dot))
    return e, v_o, v_o_dot


def evaluate_control_law(meas: ArmMeasurement, layout: ArmLayout, t: float, desired: FloatArray, P_r: FloatArray,
                         P_o: FloatArray, int_e_f: FloatArray, gains: ControllerGains) -> ControlLawOutput:
    """The time-dependent half of the law: eqs. (33)–(47) at one instant.

    Args:
        meas: :func:`measure_arms` at the current measured state.
        layout: the arm-set padding layout.
        t: time (s).
        desired: (19,) desired load state (layout
            :data:`coop_drake.trajectories.load_state_layout.DESIRED_LOAD_STATE`).
        P_r, P_o: current estimates P̂_r (s_r,), P̂_o (7,) (``LOAD_PARAMETER_COUNT``).
        int_e_f: (6k,) ∫e_f.
        gains: the validated gains.

    P̂_r follows ``meas.dynamics.arm_set.parameter_layout``
    (:mod:`coop_drake.dynamics.robot_parameters`): besides the bodies' inertial
    parameters it may hold armatures I_a,j and viscous frictions b_j, whose columns
    a_r,j and v_r,j of Y_r (17) put Î_a,j a_r,j + b̂_j v_r,j into τ (44) and whose rows of
    Y_rᵀρ_r give their updates (46). The friction column is the Slotine–Li form: with
    P̂ = P the closed-loop error equation gains the dissipative term B s (s = q̇ − v_r).
    """
    w, lam_t = gains.weighting.weight_and_rate(t)
    e, v_o, v_o_dot = load_reference(meas, desired, gains.gamma)
    # eq. (33): v_r = J⁺ v_o + μ P_J ∇H, and its exact derivative.
    Y = meas.J_pinv @ np.stack((v_o, v_o_dot), axis=1)  # (k, m, 2)
    v_r = layout.unpad(Y[..., 0] + meas.null_velocity)
    v_r_dot = layout.unpad(meas.J_pinv_dot @ v_o + Y[..., 1] + meas.null_velocity_dot)
    qdot, xdot = meas.qdot, meas.xdot
    s_r = qdot - v_r
    s_o = xdot - v_o
    a_r = v_r_dot - lam_t * s_r  # eq. (42): v̇_r + λ(v_r − q̇)
    a_o = v_o_dot - lam_t * s_o  # eq. (43)
    rho_r = w * s_r  # eq. (36)
    rho_o = w * s_o  # eq. (37)
    Y_r_P, Y_r_T_rho = meas.dynamics.dynamics_products(v_r, a_r, P_r, rho_r)  # eqs. (17), (19)
    Y_o = load_regressor_reference(meas.R_load, xdot[3:], v_o, a_o, meas.dynamics.arm_set.gravity)  # eq. (18)
    # eq. (45): τ_f = F_I,d − K_f ∫e_f, with F_I,d carried from the load frame.
    tau_f = internal_force_world(meas.R_load, gains.internal_force_load) - gains.K_f * int_e_f
    # eq. (44): J_eᵀ[G⁺(Y_oP̂_o − K_o s_o) + τ_f]. With J_ei = T_iᵀ J_i, J_eiᵀF = J_iᵀ(T_i F):
    # the wrench F = [f; η] at the grasp point shifted to the load COM, [f; η + r_i × f].
    F = (meas.G_pinv @ (Y_o @ P_o - gains.K_o @ s_o) + tau_f).reshape(-1, 6)
    F[:, 3:] += cross(meas.r, F[:, :3])  # Ω(r_i) f_i = r_i × f_i (eq. 9)
    tau_load = layout.unpad((np.swapaxes(meas.J, 1, 2) @ F[..., None])[..., 0])
    tau = Y_r_P - gains.K_r @ s_r + tau_load
    P_r_dot = (gains.adaptation_r @ Y_r_T_rho) * (-w)  # eq. (46)
    P_o_dot = (gains.adaptation_o @ (Y_o.T @ rho_o)) * (-w)  # eq. (47)
    return ControlLawOutput(
        tau=tau, P_r_dot=P_r_dot, P_o_dot=P_o_dot, e=e, v_o=v_o, a_o=a_o, v_r=v_r, a_r=a_r,
        s_r=s_r, rho_r=rho_r, s_o=s_o, w=w, rate=lam_t,
    )


def load_pose_disagreement(meas: ArmMeasurement) -> FloatArray:
    """[max_i ‖p_i − p_1‖ (m), max_i ∠(R_1ᵀR_i) (rad)]: how far the load poses that the
    arms' kinematics and grasps give (x = K_i(q_i), eq. 21) are from arm 1's. Zero
    for a rigid grasp (A1); a slipping grasp or a wrong grasp offset shows here."""
    dp = np.sqrt(((meas.p_load_arms - meas.p_load) ** 2).sum(axis=1)).max()
    A = meas.R_load.T @ meas.R_load_arms  # (k, 3, 3) relative rotations
    cos = (np.trace(A, axis1=1, axis2=2) - 1.0) * 0.5
    sin = 0.5 * np.sqrt(
        (A[:, 2, 1] - A[:, 1, 2]) ** 2 + (A[:, 0, 2] - A[:, 2, 0]) ** 2 + (A[:, 1, 0] - A[:, 0, 1]) ** 2
    )
    return np.array([dp, float(np.arctan2(sin, cos).max())])  # atan2: accurate near 0


def internal_force_world(R_load: FloatArray, F_load: FloatArray) -> FloatArray:
    """Rotates per-arm wrenches [f; η] (k, 6) from the load frame to the world (6k,)."""
    return (F_load.reshape(-1, 2, 3) @ R_load.T).reshape(-1)


def internal_force_error(meas: ArmMeasurement, F_e: FloatArray,
                         gains: ControllerGains) -> tuple[FloatArray, FloatArray]:
    """F_I = (I − G⁺G)F_e (eq. 16) and e_f = F_I − F_I,d, both (6k,)."""
    F_I = F_e - meas.G_pinv @ (meas.G @ F_e)
    return F_I, F_I - internal_force_world(meas.R_load, gains.internal_force_load)


class NumpyControlLaw:
    """:func:`measure_arms` and :func:`evaluate_control_law` bound to one arm set: the
    reference implementation of the law, with the interface of
    :class:`coop_drake.law.compiled_law.CompiledControlLaw` (same arguments).

    Args:
        arm_set: the :class:`coop_drake.dynamics.arm_chain.ArmSet` of the k arms.
        layout: their :class:`ArmLayout`.
        p_tool_load, R_tool_load: (k, 3), (k, 3, 3) load COM and orientation in each tool frame.
        gains: the validated :class:`coop_drake.law.gains.ControllerGains`.
        initial_estimates: (P̂_r(0), P̂_o(0)), needed when ``gains.modifications`` is on
            (:func:`adaptation_modifier`).
    """

    def __init__(self, arm_set: ArmSet, layout: ArmLayout, p_tool_load: ArrayLike, R_tool_load: ArrayLike,
                 gains: ControllerGains, initial_estimates: tuple[ArrayLike, ArrayLike] | None = None) -> None:
        self.arm_set, self.layout, self.gains = arm_set, layout, gains
        self.p_tool_load: FloatArray = np.asarray(p_tool_load, dtype=float)
        self.R_tool_load: FloatArray = np.asarray(R_tool_load, dtype=float)
        #: The bound robustness modifications of (46)–(47), or None (the paper's law).
        self.modifier: AdaptationModifier | None = adaptation_modifier(gains, arm_set.parameter_layout,
                                                                       initial_estimates)

    def measure(self, q: FloatArray, qdot: FloatArray, *, validate: bool = True) -> ArmMeasurement:
        """The state-only half at the measured (q, q̇) (stacked, (n,) each); this
        reference always validates its inputs (``validate`` is for interface parity)."""
        return measure_arms(self.arm_set, self.layout, q, qdot, self.p_tool_load, self.R_tool_load, self.gains)

    def evaluate(self, meas: ArmMeasurement, t: float, desired: FloatArray, P_r: FloatArray, P_o: FloatArray,
                 int_e_f: FloatArray, *, validate: bool = True,
                 filter_state: FloatArray | None = None) -> ControlLawOutput:
        """The time-dependent half at time t (see :func:`evaluate_control_law`), with the
        composite term (47c) of ``gains.composite`` added to Ṗ̂_o when it is on (its filter
        state ``filter_state``, layout :data:`coop_drake.law.layout.COMPOSITE_FILTER_STATE`),
        then the robustness modifications of ``gains.modifications`` applied to Ṗ̂ when they are on.

        Raises:
            ValueError: composite adaptation on and no ``filter_state``.
        """
        out = evaluate_control_law(meas, self.layout, t, desired, P_r, P_o, int_e_f, self.gains)
        composite = self.gains.composite
        if composite.enabled:  # beyond the paper (off by default): eq. (47c)
            if filter_state is None:
                raise ValueError("composite adaptation is on: evaluate needs its filter_state")
            out.P_o_dot = out.P_o_dot + composite_term_numpy(composite, self.gains.adaptation_o, meas.R_load,
                                                             meas.xdot, filter_state, P_o,
                                                             self.arm_set.gravity)
        if self.modifier is not None:
            rates = self.modifier.apply_numpy(np.concatenate((P_r, P_o)), out.parameter_rates, out.s_r, out.s_o, out.w)
            out.P_r_dot, out.P_o_dot = rates[:out.P_r_dot.size], rates[out.P_r_dot.size:]
        return out

    def internal_force_error(self, meas: ArmMeasurement, F_e: FloatArray, *,
                             validate: bool = True) -> tuple[FloatArray, FloatArray]:
        """(F_I, e_f) of the measured wrenches F_e (see :func:`internal_force_error`)."""
        return internal_force_error(meas, F_e, self.gains)

    def composite_filter_rate(self, meas: ArmMeasurement, F_e: FloatArray, filter_state: FloatArray, *,
                              validate: bool = True) -> FloatArray:
        """d/dt of composite adaptation's filter state: λ([Φ; 1; G F_e] − state)
        (:func:`coop_drake.law.composite_adaptation.filter_rate_numpy`)."""
        return filter_rate_numpy(self.gains.composite.filter_bandwidth, meas.R_load, meas.xdot, meas.G, F_e,
                                 filter_state)
