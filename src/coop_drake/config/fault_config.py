"""The ``faults:`` section of a scenario: sensor faults and model errors (data only;
the systems that apply them are in :mod:`coop_drake.systems.faults`).

This module deliberately does not use ``from __future__ import annotations``:
``yaml_load_typed`` needs real type hints.
"""

import dataclasses
import math

import numpy as np

from coop_drake.errors import FaultConfigError

__all__ = ["FaultConfig", "FaultConfigError"]



@dataclasses.dataclass
class FaultConfig:
    """Faults of one run. The defaults are "no fault"; every field is optional in YAML.

    Attributes:
        wrench_noise_std: [force (N), torque (N·m)] standard deviation of the white
            noise added to each component of the measured wrench of the faulty arms.
        wrench_bias: constant bias [f (3) N; η (3) N·m] added to the measured wrench
            of the faulty arms (world frame, like F_e).
        faulty_arms: indices of the arms whose wrist sensor is faulty; empty means
            all arms (when a wrench noise or bias is given).
        joint_velocity_noise_std: standard deviation (rad/s) of the white noise on
            every measured joint velocity q̇ (all arms).
        grasp_offset_error: relative error of the grasp offsets the controller is
            told: it is built with r_i scaled by (1 + grasp_offset_error) (the
            grasp poses' translations in the load frame; orientations unchanged)
            while the plant keeps the true grasps. Must be > -1.
        payload_change_time: time (s) at which the load's mass and inertia are
            scaled by ``payload_mass_factor`` (a run action); negative: never.
        payload_mass_factor: the factor (> 0); 1 means no change.
        seed: seed of the noise (each noise source derives its own stream).
    """

    wrench_noise_std: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    wrench_bias: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 6)
    faulty_arms: list[int] = dataclasses.field(default_factory=list)
    joint_velocity_noise_std: float = 0.0
    grasp_offset_error: float = 0.0
    payload_change_time: float = -1.0
    payload_mass_factor: float = 1.0
    seed: int = 0

    def validate(self, num_arms: int | None = None) -> "FaultConfig":
        """Checks the fields; raises :class:`FaultConfigError` naming the field. Returns self."""
        std = np.asarray(self.wrench_noise_std, dtype=float)
        if std.shape != (2,) or not np.all(np.isfinite(std)) or np.any(std < 0):
            raise FaultConfigError(
                f"faults.wrench_noise_std must be 2 finite values >= 0 [force N, torque N·m], "
                f"got {list(self.wrench_noise_std)}"
            )
        bias = np.asarray(self.wrench_bias, dtype=float)
        if bias.shape != (6,) or not np.all(np.isfinite(bias)):
            raise FaultConfigError(f"faults.wrench_bias must be 6 finite values [f; eta], got {list(self.wrench_bias)}")
        for i in self.faulty_arms:
            if isinstance(i, bool) or int(i) != i or i < 0 or (num_arms is not None and i >= num_arms):
                allowed = f"0 .. {num_arms - 1}" if num_arms is not None else ">= 0"
                raise FaultConfigError(f"faults.faulty_arms: arm index {i!r} is not allowed ({allowed})")
        if not (math.isfinite(self.joint_velocity_noise_std) and self.joint_velocity_noise_std >= 0):
            raise FaultConfigError(
                f"faults.joint_velocity_noise_std must be finite and >= 0 rad/s, got {self.joint_velocity_noise_std}"
            )
        if not (math.isfinite(self.grasp_offset_error) and self.grasp_offset_error > -1.0):
            raise FaultConfigError(f"faults.grasp_offset_error must be finite and > -1, got {self.grasp_offset_error}")
        if not (math.isfinite(self.payload_mass_factor) and self.payload_mass_factor > 0):
            raise FaultConfigError(f"faults.payload_mass_factor must be finite and > 0, got {self.payload_mass_factor}")
        if not math.isfinite(self.payload_change_time):
            raise FaultConfigError(f"faults.payload_change_time must be finite, got {self.payload_change_time}")
        if self.payload_change_time < 0 and self.payload_mass_factor != 1.0:
            raise FaultConfigError(
                f"faults.payload_mass_factor is {self.payload_mass_factor:g} but payload_change_time is "
                f"{self.payload_change_time:g} (< 0: no change), so the payload would never change; give the time "
                "of the change (s, >= 0), or leave payload_mass_factor at 1")
        return self

    @property
    def has_wrench_fault(self) -> bool:
        return bool(np.any(np.asarray(self.wrench_noise_std) > 0) or np.any(np.asarray(self.wrench_bias) != 0))

    @property
    def has_payload_change(self) -> bool:
        return self.payload_change_time >= 0 and self.payload_mass_factor != 1.0

    def arms(self, num_arms: int) -> list[int]:
        """The faulty arm indices (all arms when ``faulty_arms`` is empty)."""
        return sorted({int(i) for i in self.faulty_arms}) if self.faulty_arms else list(range(num_arms))

