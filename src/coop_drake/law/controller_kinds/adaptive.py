"""``adaptive``: the law of Theorem 1, eqs. (29)–(47) (the default kind)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from coop_drake.law.controller_kinds.base import ControllerLaw, LawEngine, LawOutput, Meas
from coop_drake.numerics.array_types import FloatArray


class AdaptiveLaw(ControllerLaw):
    """The adaptive law: torque (44) with the force term (45), the update laws (46)–(47).

    The engine computes it all; its state is [P̂_r; P̂_o; ∫e_f] with derivatives (46),
    (47) and e_f (with ``controller.composite`` on, (47) gains the term (47c) and the state
    the filter states of :mod:`coop_drake.law.composite_adaptation`, whose derivative the
    controller system adds). The engine is the controller's implementation of the law (its
    ``engine``: the compiled kernels, or in tests the numpy reference).
    """

    kind = "adaptive"
    label = "adaptive law (44)–(47)"
    uses_baseline_gains = False
    system_name = "adaptive_cooperative_controller"

    def evaluate(self, engine: LawEngine[Meas], meas: Meas, t: float, desired: FloatArray, xc: FloatArray,
                 joint_state: Callable[[], tuple[FloatArray, FloatArray]]) -> LawOutput:
        setup = self.setup
        filter_state = xc[setup.composite_filter] if setup.gains.composite.enabled else None  # eq. (47c)
        return engine.evaluate(meas, t, desired, xc[setup.P_r], xc[setup.P_o], xc[setup.int_e_f], validate=False,
                               filter_state=filter_state)

    def state_rate(self, output: LawOutput, e_f: FloatArray) -> FloatArray:
        """[(46); (47); e_f]."""
        return np.concatenate((output.parameter_rates, e_f))
