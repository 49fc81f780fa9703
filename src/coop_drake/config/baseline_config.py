"""The scenario's ``controller.baseline``: the gains of the non-adaptive baselines (not the paper's)."""

import dataclasses
import math

import numpy as np

from coop_drake.errors import GainError
from coop_drake.numerics.array_types import FloatArray


@dataclasses.dataclass
class BaselineConfig:
    """Gains of the non-adaptive baselines (``controller.kind`` other than ``adaptive``;
    :mod:`coop_drake.law.controller_kinds`). All use the nominal parameters,
    i.e. ``initial_estimate``. How the defaults were tuned: docs/results.md, "Baselines".

    Attributes:
        joint_frequency: PD (``pd_gravity``): ω (rad/s); per joint
            K_p = ω² M_jj and K_d = 2ω M_jj with M_jj the diagonal of the arm's mass
            matrix at its nominal posture (critically damped joint by joint).
        ik_gain: PD: k_ik (1/s) of the resolved-rate IK that gives q_d.
        integral_gain: ``computed_torque_integral``: K_I (1/s²) of v_o = ẋ_d − γe − K_I ∫e.
        cartesian_stiffness: ``cartesian_impedance``: [N/m, N·m/rad] of each tool's spring.
        cartesian_damping: [N·s/m, N·m·s/rad] of each tool's damper.
        null_stiffness: impedance: the null-space posture spring (N·m/rad) toward q_c;
            its damper is ``joint_damping`` (K_r, the scenario's or derived).
    """

    joint_frequency: float = 30.0
    ik_gain: float = 20.0
    integral_gain: float = 4.0
    cartesian_stiffness: list[float] = dataclasses.field(default_factory=lambda: [24000.0, 1200.0])
    cartesian_damping: list[float] = dataclasses.field(default_factory=lambda: [700.0, 28.0])
    null_stiffness: float = 10.0

    def check(self) -> None:
        """Raises GainError naming the ``controller.baseline.<key>`` that is not finite and
        positive (or ≥ 0 where 0 is allowed) or has the wrong number of values."""
        for key in ("joint_frequency", "ik_gain"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise GainError(f"controller.baseline.{key} must be a finite number > 0, got {value!r}")
        for key in ("integral_gain", "null_stiffness"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise GainError(f"controller.baseline.{key} must be a finite number >= 0, got {value!r}")
        for key in ("cartesian_stiffness", "cartesian_damping"):
            v = np.asarray(getattr(self, key), dtype=float).reshape(-1)
            if v.shape != (2,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise GainError(f"controller.baseline.{key} must be 2 finite values > 0 [translation, rotation], "
                                f"got {getattr(self, key)!r}")

    def cartesian_gains(self) -> tuple[FloatArray, FloatArray]:
        """(K_x, D_x) diagonals (6,) each: [translation ×3, rotation ×3]."""
        K, D = (np.repeat(np.asarray(v, dtype=float), 3) for v in (self.cartesian_stiffness, self.cartesian_damping))
        return K, D

