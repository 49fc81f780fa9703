"""What the PD and impedance baselines share: the nominal model (P̂(0), nothing adapts)."""

from __future__ import annotations

from typing import cast

import numpy as np

from coop_drake.law import baseline_laws as bl
from coop_drake.law.controller_kinds.base import ControllerLaw, LawMeasurement, LawOutput, LawSetup
from coop_drake.numerics.array_types import FloatArray


class NominalModelLaw(ControllerLaw):
    """A baseline on the nominal parameters P̂(0): gravity compensation g(q; P̂_r(0)) (the
    engine's Y_r(q, 0, 0, 0) P̂_r), the nominal load weight share G⁺[−m̂g; 0] through J_eᵀ,
    and the per-arm tool Jacobians J_e = T(r) J_i. P̂ is frozen: its rate is zero."""

    def bind(self, setup: LawSetup) -> None:
        super().bind(setup)
        self.n: int = int(sum(c.n for c in setup.arm_set.chains))
        self._P_r_nominal: FloatArray = np.array(setup.initial_robot_parameters, dtype=float)
        self._m_load_nominal: float = float(setup.initial_load_parameters[0])
        self._zero_rates: FloatArray = np.zeros(setup.P_o.stop)
        self._R_load_tool: FloatArray = np.array([R.T for R in setup.R_tool_load])

    def nominal_gravity(self, q: FloatArray) -> FloatArray:
        """(n,) g(q) with the nominal parameters P̂_r(0) (τ that holds the arms still)."""
        z = np.zeros(self.n)
        return self.setup.arm_set.kinematics(q, z).inverse_dynamics(z, z, self._P_r_nominal)

    def tool_jacobians(self, meas: LawMeasurement) -> list[FloatArray]:
        """Each arm's (6, n_i) tool Jacobian J_e,i (world frame, at the grasp point)."""
        out: list[FloatArray] = []
        for i, chain in enumerate(self.setup.arm_set.chains):
            r = meas.R_load_arms[i] @ self.setup.grasp_offsets_load[i]
            out.append(bl.grasp_twist_map(r) @ meas.J[i][:, :chain.n])
        return out

    def feedforward_wrenches(self, meas: LawMeasurement, with_squeeze: bool) -> FloatArray:
        """(6k,) nominal load weight share G⁺[−m̂g; 0], plus F_I,d in the world if asked."""
        F = bl.load_weight_wrenches(meas.G_pinv, self._m_load_nominal, self.setup.arm_set.gravity)
        if with_squeeze:
            F = F + bl.internal_force_world(meas.R_load, self.setup.gains.internal_force_load)
        return F

    def own_state_rate(self, output: LawOutput) -> FloatArray:
        # the output of this kind's evaluate (its subclasses return a BaselineLawOutput)
        return cast(bl.BaselineLawOutput, output).state_rate
