"""``pd_gravity``: joint-space PD toward an IK of the desired load path, plus nominal gravity compensation."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from coop_drake.law import baseline_laws as bl
from coop_drake.law.controller_kinds.base import BaselineGains, LawEngine, LawOutput, LawSetup, Meas
from coop_drake.law.controller_kinds.nominal_model import NominalModelLaw
from coop_drake.numerics.array_types import ArrayLike, FloatArray
from coop_drake.trajectories.load_state_layout import POSITION

if TYPE_CHECKING:
    from coop_drake.law.gains import ControllerGains


class JointPdGravityLaw(NominalModelLaw):
    """τ = K_p (q_d − q) + K_d (q̇_d − q̇) + g(q; P̂_r(0)) + Σ J_eiᵀ G⁺[−m̂g; 0]_i.

    q_d (own state, starts at the initial posture) follows the desired load pose by
    resolved-rate integration per arm: q̇_d,i = J_i⁺(q_d)(ẋ_d − k_ik e_i(q_d)) + μ P_J ∇H_i(q_d)
    (the law's own J_i⁺ and null-space term of eq. 33 at q_d; e_i the load pose error as arm
    i's posture q_d,i carries it). No force control: the internal force is whatever the
    joint position errors give.

    Args:
        stiffness: (n,) K_p diagonal (N·m/rad).
        damping: (n,) K_d diagonal (N·m·s/rad).
        ik_gain: k_ik (1/s).
        initial_posture: (n,) q_d(0), the plant's initial arm posture.
    """

    kind = "pd_gravity"
    label = "joint PD + nominal gravity (IK)"

    def __init__(self, *, stiffness: ArrayLike, damping: ArrayLike, ik_gain: float, initial_posture: ArrayLike) -> None:
        self.stiffness: FloatArray = np.asarray(stiffness, float).reshape(-1)
        self.damping: FloatArray = np.asarray(damping, float).reshape(-1)
        self.ik_gain = float(ik_gain)
        self.initial_posture: FloatArray = np.asarray(initial_posture, float).reshape(-1)

    @classmethod
    def from_scenario(cls, baseline: BaselineGains, *, gains: ControllerGains, mass_matrices: Sequence[FloatArray],
                      initial_posture: FloatArray) -> JointPdGravityLaw:
        """K_p = ω² M_jj and K_d = 2ω M_jj per joint (``baseline.joint_frequency`` ω, M_jj the
        diagonal of the arm's mass matrix at its nominal posture), k_ik = ``baseline.ik_gain``."""
        M_jj = np.concatenate([np.diag(M) for M in mass_matrices])
        w = baseline.joint_frequency
        return cls(stiffness=w * w * M_jj, damping=2.0 * w * M_jj, ik_gain=baseline.ik_gain,
                   initial_posture=initial_posture)

    def bind(self, setup: LawSetup) -> None:
        super().bind(setup)
        for name in ("stiffness", "damping", "initial_posture"):
            if getattr(self, name).shape != (self.n,):
                raise ValueError(f"{type(self).__name__}: {name} needs {self.n} values (one per joint), got "
                                 f"{getattr(self, name).size}")

    def initial_own_state(self) -> FloatArray:
        """q_d(0)."""
        return self.initial_posture

    def evaluate(self, engine: LawEngine[Meas], meas: Meas, t: float, desired: FloatArray, xc: FloatArray,
                 joint_state: Callable[[], tuple[FloatArray, FloatArray]]) -> LawOutput:
        q, qdot = joint_state()
        q_d = xc[self.setup.own_state]
        meas_d = engine.measure(q_d, np.zeros(self.n), validate=False)
        R_d = bl.desired_rotation(desired)
        xdot_d = bl.desired_load_twist(desired)
        qdot_d = np.empty(self.n)
        for i, sl in enumerate(self.setup.arm_set.dof_slices):
            n_i = sl.stop - sl.start
            e_i = bl.pose_error(meas_d.p_load_arms[i], meas_d.R_load_arms[i], desired[POSITION], R_d)
            qdot_d[sl] = bl.resolved_rate_velocity(meas_d.J_pinv[i][:n_i], xdot_d, e_i, self.ik_gain,
                                                   meas_d.null_velocity[i][:n_i])
        F = self.feedforward_wrenches(meas, with_squeeze=False)
        tau = bl.joint_pd_torque(q, qdot, q_d, qdot_d, self.stiffness, self.damping) + self.nominal_gravity(q)
        for i, (sl, J_e) in enumerate(zip(self.setup.arm_set.dof_slices, self.tool_jacobians(meas))):
            tau[sl] += J_e.T @ F[6 * i:6 * i + 6]
        return bl.BaselineLawOutput(
            tau=tau, e=bl.pose_error(meas.p_load, meas.R_load, desired[POSITION], R_d), v_r=qdot_d,
            s_r=qdot - qdot_d, s_o=meas.xdot - xdot_d, parameter_rates=self._zero_rates, state_rate=qdot_d)
