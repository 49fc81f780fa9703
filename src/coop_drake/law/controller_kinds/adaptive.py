"""``adaptive``: the law of Theorem 1, eqs. (29)–(47) (the default kind)."""

from __future__ import annotations

import numpy as np

from coop_drake.law.controller_kinds.base import ControllerLaw


class AdaptiveLaw(ControllerLaw):
    """The adaptive law: torque (44) with the force term (45), the update laws (46)–(47).

    The engine computes it all; its state is [P̂_r; P̂_o; ∫e_f] with derivatives (46),
    (47) and e_f. The engine is the controller's implementation of the law (its
    ``engine``: the compiled kernels, or in tests the numpy reference).
    """

    kind = "adaptive"
    label = "adaptive law (44)–(47)"
    uses_baseline_gains = False
    system_name = "adaptive_cooperative_controller"

    def evaluate(self, engine, meas, t, desired, xc, joint_state):
        setup = self.setup
        return engine.evaluate(meas, t, desired, xc[setup.P_r], xc[setup.P_o], xc[setup.int_e_f], validate=False)

    def state_rate(self, output, e_f: np.ndarray) -> np.ndarray:
        """[(46); (47); e_f]."""
        return np.concatenate((output.parameter_rates, e_f))
