"""The math of the non-adaptive baseline controllers (no pydrake; the laws that use it are
controller kinds of :mod:`coop_drake.law.controller_kinds`, run by the controller system).

Three laws a practitioner would use instead of the adaptive law of Zribi, Ahmad & Luo
(1996), all with the NOMINAL parameters (the adaptive controller's initial estimate):

* ``pd_gravity`` — joint-space PD toward a resolved-rate IK of the desired load path,
  plus gravity compensation of the arms and of the load's weight;
* ``computed_torque_integral`` — the adaptive law (eqs. 33–45) with Γ⁻¹ = 0 and an
  integral of the load pose error in the load reference velocity:
  v_o = ẋ_d − γe − K_I ∫e (eq. 34 plus the integral term);
* ``cartesian_impedance`` — a spring-damper on each tool's pose error toward its
  desired pose, gravity compensation, and the feed-forward load weight share and
  squeeze F_I,d mapped through J_eᵀ.

Conventions as in the law: wrenches [f; η] are what an arm applies ON the load at its
grasp point, in the world frame; twists are [v; ω]; the pose error of a frame is
[p − p_d; log(R R_dᵀ)] (eq. 29's form).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from coop_drake.geometry.grasp import skew
from coop_drake.geometry.rotation import quaternion_to_rotation_matrix, rotation_log
from coop_drake.numerics.array_types import FloatArray
from coop_drake.trajectories.load_state_layout import (
    ACCELERATION,
    ANGULAR_ACCELERATION,
    ANGULAR_VELOCITY,
    POSITION,
    QUATERNION,
    VELOCITY,
)


@dataclasses.dataclass
class BaselineLawOutput:
    """One evaluation of a baseline law, with the fields the controller's outputs read.

    Attributes:
        tau: (n,) joint torques.
        e: (6,) load pose error [p − p_d; log(R R_dᵀ)] (arm 1's kinematics, eq. 29).
        v_r: (n,) the joint velocity the law tracks (PD: q̇_d of the IK; impedance:
            J_e⁺ of the desired tool twists).
        s_r: (n,) q̇ − v_r.
        s_o: (6,) ẋ − ẋ_d (the desired load twist).
        parameter_rates: (s_r + 7,) zeros (nothing adapts).
        state_rate: derivative of the baseline's own state (PD: q̇_d; empty otherwise).
        w, rate: the weight and its rate, 1 and 0 (no weighting).
        rho_r: (n,) w_t s_r, from the fields above (the ``weighted_velocity_error`` output).
    """

    tau: FloatArray
    e: FloatArray
    v_r: FloatArray
    s_r: FloatArray
    s_o: FloatArray
    parameter_rates: FloatArray
    state_rate: FloatArray
    w: float = 1.0
    rate: float = 0.0

    @property
    def rho_r(self) -> FloatArray:
        """(n,) ρ_r = w_t s_r (eq. 36's form; w_t = 1: the velocity error itself)."""
        return self.w * self.s_r


def desired_load_twist(desired: FloatArray) -> FloatArray:
    """(6,) ẋ_d = [v_d; ω_d] of a (19,) desired load state."""
    return np.concatenate((desired[VELOCITY], desired[ANGULAR_VELOCITY]))


def pose_error(p: FloatArray, R: FloatArray, p_d: FloatArray, R_d: FloatArray) -> FloatArray:
    """(6,) [p − p_d; log(R R_dᵀ)] of a frame (eq. 29's form)."""
    return np.concatenate((p - p_d, rotation_log(R @ R_d.T, validate=False)))


def desired_rotation(desired: FloatArray) -> FloatArray:
    """R_d (3, 3) of a (19,) desired load state (its quaternion must be a unit one)."""
    return quaternion_to_rotation_matrix(desired[QUATERNION], validate=False)


def grasp_twist_map(r: FloatArray) -> FloatArray:
    """(6, 6) T with [v_t; ω] = T [v_L; ω]: the twist of a point at r from the load's
    COM, from the load's twist (v_t = v_L + ω × r); J_e = T J for a load Jacobian J."""
    T = np.eye(6)
    T[:3, 3:] = -skew(r)
    return T


def load_weight_wrenches(G_pinv: FloatArray, mass: float, gravity: FloatArray) -> FloatArray:
    """(6k,) the grasp wrenches G⁺ [−m g; 0] that hold a load of mass m still (eq. 16
    with F_o the weight's opposite and no internal part)."""
    out: FloatArray = G_pinv @ np.concatenate((-mass * np.asarray(gravity, float), np.zeros(3)))
    return out


def internal_force_world(R_load: FloatArray, F_Id_load: FloatArray) -> FloatArray:
    """(6k,) F_I,d rotated from the load frame to the world ([R f; R η] per arm)."""
    F: FloatArray = np.asarray(F_Id_load, float).reshape(-1, 2, 3)
    out: FloatArray = (F @ R_load.T).reshape(-1)
    return out


def resolved_rate_velocity(J_pinv: FloatArray, xdot_d: FloatArray, e: FloatArray, ik_gain: float,
                           null_velocity: FloatArray) -> FloatArray:
    """q̇_d = J⁺ (ẋ_d − k_ik e) + null_velocity: one arm's resolved-rate IK step toward the
    desired load pose (e: the pose error of the load as the arm's posture q_d carries it;
    null_velocity: the null-space term μ P_J ∇H of eq. 33 at q_d, which keeps q_d near q_c)."""
    return J_pinv @ (xdot_d - ik_gain * e) + null_velocity


def joint_pd_torque(q: FloatArray, qdot: FloatArray, q_d: FloatArray, qdot_d: FloatArray, K_p: FloatArray,
                    K_d: FloatArray) -> FloatArray:
    """K_p (q_d − q) + K_d (q̇_d − q̇) with diagonal gains (arrays of the joints' size)."""
    out: FloatArray = K_p * (q_d - q) + K_d * (qdot_d - qdot)
    return out


def impedance_wrench(e_tool: FloatArray, twist_error: FloatArray, K_x: FloatArray, D_x: FloatArray) -> FloatArray:
    """(6,) −K_x e − D_x (V − V_d): the spring-damper wrench on a tool (diagonal K_x, D_x)."""
    return -K_x * e_tool - D_x * twist_error


def null_space_torque(J_e: FloatArray, tau0: FloatArray) -> FloatArray:
    """(I − J_e⁺ J_e) τ_0: the part of τ_0 that exerts no wrench at the tool."""
    return tau0 - np.linalg.pinv(J_e) @ (J_e @ tau0)


def integral_augmented_desired(desired: FloatArray, z: FloatArray, e: FloatArray, K_I: float) -> FloatArray:
    """The desired load state that puts an integral of the pose error into the law's v_o.

    With ẋ_d' = ẋ_d − K_I z and ẍ_d' = ẍ_d − K_I e (z = ∫e), eq. (34) becomes
    v_o = ẋ_d − γe − K_I ∫e and its derivative gains −K_I e: translation exactly;
    rotation to first order (the law's v_o uses E ω_d with E = R R_dᵀ, ≈ I near the
    desired pose). p_d and R_d are unchanged, so e (eq. 29) is too.
    """
    out = np.array(desired, dtype=float)
    out[VELOCITY] -= K_I * z[:3]
    out[ANGULAR_VELOCITY] -= K_I * z[3:]
    out[ACCELERATION] -= K_I * e[:3]
    out[ANGULAR_ACCELERATION] -= K_I * e[3:]
    return out


def desired_tool_poses(desired: FloatArray, grasp_offsets_load: FloatArray,
                       R_load_tool: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Each tool's desired position (k, 3), orientation (k, 3, 3) and twist (k, 6) from the
    desired load state and the grasps (r_i^L: tool origin in the load frame; R_LT_i: tool
    orientation in the load frame): p_t = p_d + R_d r^L, R_t = R_d R_LT, V_t = [v_d + ω_d × R_d r^L; ω_d]."""
    R_d = desired_rotation(desired)
    r = grasp_offsets_load @ R_d.T
    p = desired[POSITION] + r
    R = R_d @ R_load_tool
    w = desired[ANGULAR_VELOCITY]
    V = np.hstack((desired[VELOCITY] + np.cross(w, r), np.tile(w, (len(r), 1))))
    return p, R, V
