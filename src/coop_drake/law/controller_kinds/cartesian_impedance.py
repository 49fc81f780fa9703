"""``cartesian_impedance``: a spring-damper on each tool's pose, nominal gravity compensation, feed-forward squeeze."""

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


class CartesianImpedanceLaw(NominalModelLaw):
    """τ_i = J_eiᵀ (−K_x e_t,i − D_x (V_t,i − V_t,d,i) + F_w,i + F_I,d,i) + g_i(q; P̂_r(0))
    + (I − J_ei⁺J_ei)(−K_n (q_i − q_c,i) − D_n q̇_i).

    e_t,i is the tool's pose error toward its desired pose (from the desired load pose and
    the grasp), F_w,i = G⁺[−m̂g; 0]_i the nominal weight share, F_I,d,i the desired internal
    force in the world, and a null-space posture spring-damper (q_c: the law's redundancy
    centre). No own state.

    Args:
        stiffness: (6,) K_x diagonal [N/m ×3, N·m/rad ×3], each arm.
        damping: (6,) D_x diagonal [N·s/m ×3, N·m·s/rad ×3].
        null_stiffness: (n,) K_n diagonal (N·m/rad).
        null_damping: (n,) D_n diagonal (N·m·s/rad).
    """

    kind = "cartesian_impedance"
    label = "Cartesian impedance + squeeze"

    def __init__(self, *, stiffness: ArrayLike, damping: ArrayLike, null_stiffness: ArrayLike,
                 null_damping: ArrayLike) -> None:
        self.stiffness: FloatArray = np.asarray(stiffness, float).reshape(6)
        self.damping: FloatArray = np.asarray(damping, float).reshape(6)
        self.null_stiffness: FloatArray = np.asarray(null_stiffness, float).reshape(-1)
        self.null_damping: FloatArray = np.asarray(null_damping, float).reshape(-1)

    @classmethod
    def from_scenario(cls, baseline: BaselineGains, *, gains: ControllerGains, mass_matrices: Sequence[FloatArray],
                      initial_posture: FloatArray) -> CartesianImpedanceLaw:
        """K_x, D_x from ``baseline.cartesian_stiffness`` / ``cartesian_damping``, K_n =
        ``baseline.null_stiffness`` on every joint, D_n the diagonal of K_r (the law's damping)."""
        K_x, D_x = baseline.cartesian_gains()
        return cls(stiffness=K_x, damping=D_x, null_stiffness=np.full(gains.q_c.size, baseline.null_stiffness),
                   null_damping=np.diag(gains.K_r))

    def bind(self, setup: LawSetup) -> None:
        super().bind(setup)
        for name in ("null_stiffness", "null_damping"):
            if getattr(self, name).shape != (self.n,):
                raise ValueError(f"{type(self).__name__}: {name} needs {self.n} values (one per joint), got "
                                 f"{getattr(self, name).size}")

    def evaluate(self, engine: LawEngine[Meas], meas: Meas, t: float, desired: FloatArray, xc: FloatArray,
                 joint_state: Callable[[], tuple[FloatArray, FloatArray]]) -> LawOutput:
        q, qdot = joint_state()
        setup = self.setup
        R_d = bl.desired_rotation(desired)
        p_t_d, _, V_t_d = bl.desired_tool_poses(desired, setup.grasp_offsets_load, self._R_load_tool)
        F = self.feedforward_wrenches(meas, with_squeeze=True)
        tau = self.nominal_gravity(q)
        v_r = np.empty(self.n)
        q_c = setup.gains.q_c
        for i, (sl, J_e) in enumerate(zip(setup.arm_set.dof_slices, self.tool_jacobians(meas))):
            p_t = meas.p_load_arms[i] + meas.R_load_arms[i] @ setup.grasp_offsets_load[i]
            e_t = np.concatenate((p_t - p_t_d[i], bl.pose_error(p_t, meas.R_load_arms[i], p_t, R_d)[3:]))
            wrench = bl.impedance_wrench(e_t, J_e @ qdot[sl] - V_t_d[i], self.stiffness, self.damping)
            tau[sl] += J_e.T @ (wrench + F[6 * i:6 * i + 6])
            tau[sl] += bl.null_space_torque(
                J_e, -self.null_stiffness[sl] * (q[sl] - q_c[sl]) - self.null_damping[sl] * qdot[sl])
            v_r[sl] = np.linalg.pinv(J_e) @ V_t_d[i]
        xdot_d = bl.desired_load_twist(desired)
        return bl.BaselineLawOutput(
            tau=tau, e=bl.pose_error(meas.p_load, meas.R_load, desired[POSITION], R_d), v_r=v_r,
            s_r=qdot - v_r, s_o=meas.xdot - xdot_d, parameter_rates=self._zero_rates, state_rate=np.zeros(0))
