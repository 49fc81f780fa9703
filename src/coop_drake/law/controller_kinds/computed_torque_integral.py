"""``computed_torque_integral``: the law (33)–(45) without adaptation, plus an integral of the load pose error."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from coop_drake.law import baseline_laws as bl
from coop_drake.law.controller_kinds.base import BaselineGains, ControllerLaw, LawEngine, LawOutput, LawSetup, Meas
from coop_drake.numerics.array_types import FloatArray

if TYPE_CHECKING:
    from coop_drake.law.gains import ControllerGains


class ComputedTorqueIntegralLaw(ControllerLaw):
    """The adaptive law with Γ_r⁻¹ = Γ_o⁻¹ = 0 (P̂ stays at its nominal initial value, so
    eq. 44 is a computed-torque law with the nominal model), and v_o = ẋ_d − γe − K_I ∫e in
    place of eq. (34) (:func:`~coop_drake.law.baseline_laws.integral_augmented_desired`);
    ∫e is its own state. Each evaluation runs the engine twice: once for e, once with the
    augmented desired state.

    Args:
        integral_gain: K_I (1/s²); K_I = γ²/4 makes ė = −γe − K_I∫e critically damped.
    """

    kind = "computed_torque_integral"
    label = "computed torque, nominal, + ∫e"
    zero_adaptation_gains = True

    def __init__(self, *, integral_gain: float) -> None:
        self.integral_gain = float(integral_gain)

    @classmethod
    def from_scenario(cls, baseline: BaselineGains, *, gains: ControllerGains, mass_matrices: Sequence[FloatArray],
                      initial_posture: FloatArray) -> ComputedTorqueIntegralLaw:
        """K_I = ``baseline.integral_gain``."""
        return cls(integral_gain=baseline.integral_gain)

    def bind(self, setup: LawSetup) -> None:
        """Raises ValueError unless the gains have zero adaptation (Γ⁻¹ = 0)."""
        if np.any(setup.gains.adaptation_r) or np.any(setup.gains.adaptation_o):
            raise ValueError("ComputedTorqueIntegralLaw needs zero adaptation gains (Γ⁻¹ = 0)")
        super().bind(setup)

    def initial_own_state(self) -> FloatArray:
        """∫e(0) = 0."""
        return np.zeros(6)

    def evaluate(self, engine: LawEngine[Meas], meas: Meas, t: float, desired: FloatArray, xc: FloatArray,
                 joint_state: Callable[[], tuple[FloatArray, FloatArray]]) -> LawOutput:
        setup = self.setup
        P_r, P_o, int_e_f = xc[setup.P_r], xc[setup.P_o], xc[setup.int_e_f]
        e: FloatArray = np.array(engine.evaluate(meas, t, desired, P_r, P_o, int_e_f, validate=False).e)
        augmented = bl.integral_augmented_desired(desired, xc[setup.own_state], e, self.integral_gain)
        return engine.evaluate(meas, t, augmented, P_r, P_o, int_e_f, validate=False)

    def own_state_rate(self, output: LawOutput) -> FloatArray:
        """d/dt ∫e = e."""
        return output.e
