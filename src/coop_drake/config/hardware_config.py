"""The ``hardware:`` section of a scenario: the LCM wire of ``coop-drake hardware-sim``
and ``coop-drake control`` (channels, rates, timeouts, bounds, arm ↔ driver mapping).

Every field is optional; a scenario without the section gets the defaults below.
This module deliberately does not use ``from __future__ import annotations``:
``yaml_load_typed`` needs real type hints.

Default channels follow Drake's drivers: an iiwa arm (``drake-iiwa-driver``, FRI)
uses ``IIWA_COMMAND`` / ``IIWA_STATUS``, a Panda (``drake-franka-driver``) uses
``PANDA_COMMAND`` / ``PANDA_STATUS``; its wrist sensor publishes ``FORCE_TORQUE``.
With several arms every default channel gets the suffix ``_<arm name>``
(``IIWA_STATUS_left``). ``channel_prefix`` is put in front of every channel (e.g.
to keep two runs on one network apart).
"""

import dataclasses
import math
import os

from coop_drake.errors import ScenarioError

__all__ = ["ArmHardwareConfig", "HardwareConfig", "ArmChannels", "DRIVERS"]

#: The drivers the LCM interface speaks: their default channel stems and message types.
DRIVERS = {"iiwa": ("IIWA_COMMAND", "IIWA_STATUS"), "panda": ("PANDA_COMMAND", "PANDA_STATUS")}
FORCE_TORQUE_CHANNEL = "FORCE_TORQUE"


@dataclasses.dataclass
class ArmHardwareConfig:
    """One arm's driver and channels (each empty: the default, see the module docstring).

    Attributes:
        driver: ``"iiwa"`` (KUKA FRI, torque-only mode) or ``"panda"`` (Franka FCI,
            torque mode); empty: ``"panda"`` if the arm's model file name contains
            "panda", else ``"iiwa"``.
        command_channel, status_channel, force_torque_channel: the channels.
    """

    driver: str = ""
    command_channel: str = ""
    status_channel: str = ""
    force_torque_channel: str = ""


@dataclasses.dataclass(frozen=True)
class ArmChannels:
    """An arm's resolved driver and channels (:meth:`HardwareConfig.arm_channels`)."""

    arm: str
    driver: str
    command: str
    status: str
    force_torque: str


@dataclasses.dataclass
class HardwareConfig:
    """The LCM interface of a scenario (all optional).

    Attributes:
        lcm_url: the LCM URL both processes use; empty: LCM's default
            (``$LCM_DEFAULT_URL``, else ``udpm://239.255.76.67:7667?ttl=0``).
        channel_prefix: put in front of every channel name.
        status_period: period (s) at which the hardware publishes status and wrist
            wrenches; 0: the scenario's time step (1 kHz for 1 ms; Drake's iiwa driver
            defaults to 5 ms, set FRI to 1 ms for this controller).
        startup_timeout: wall-clock seconds ``control`` waits for a complete set of fresh
            status (every arm and wrist sensor) before it refuses to start.
        status_timeout: wall-clock seconds without a new status (advancing timestamp) on
            any channel after which ``control`` stops commanding.
        command_timeout: wall-clock seconds without a command on an arm after which the
            simulated hardware engages its brakes (stops stepping) until commands resume.
        command_window: wall-clock seconds the simulated hardware waits, past a step's
            real-time deadline, for the commands answering its last status (when the
            machine cannot keep real time); 0: none (a late command is applied a step later).
        max_torque: bound on any commanded |τ_j| (N·m); 0: 5 × each joint's own effort
            limit, as in simulation (:class:`coop_drake.app.step_checks.TorqueBound`).
        max_speed_ratio: ``control`` stops when a measured joint speed exceeds this
            multiple of the joint's velocity limit.
        arms: arm name -> :class:`ArmHardwareConfig` (arms not named get the defaults).
    """

    lcm_url: str = ""
    channel_prefix: str = ""
    status_period: float = 0.0
    startup_timeout: float = 10.0
    status_timeout: float = 0.25
    command_timeout: float = 0.25
    command_window: float = 0.2
    max_torque: float = 0.0
    max_speed_ratio: float = 1.0
    arms: dict[str, ArmHardwareConfig] = dataclasses.field(default_factory=dict)

    def validate(self, arm_names, time_step: float) -> "HardwareConfig":
        """Checks the fields (ScenarioError naming the field and arm). Returns self."""
        for name in ("startup_timeout", "status_timeout", "command_timeout", "max_speed_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ScenarioError(f"hardware.{name} must be finite and > 0, got {value}")
        for name in ("status_period", "max_torque", "command_window"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ScenarioError(f"hardware.{name} must be finite and >= 0 (0: the default), got {value}")
        if self.status_period and self.status_period < time_step * (1 - 1e-9):
            raise ScenarioError(f"hardware.status_period {self.status_period} s is shorter than the plant's time "
                                f"step {time_step} s")
        for name, arm in self.arms.items():
            if name not in arm_names:
                raise ScenarioError(f"hardware.arms: no arm named {name!r} in the scenario (arms: {list(arm_names)})")
            if arm.driver and arm.driver not in DRIVERS:
                raise ScenarioError(f"hardware.arms.{name}.driver must be one of {sorted(DRIVERS)}, got "
                                    f"{arm.driver!r}")
        return self

    def period(self, time_step: float) -> float:
        """The status period (s): ``status_period``, or the plant's time step."""
        return self.status_period or time_step

    def arm_channels(self, arm_names, arm_models) -> list[ArmChannels]:
        """Each arm's driver and channels, in the stacked arm order; ScenarioError when two
        arms share a channel."""
        single = len(arm_names) == 1
        out: list[ArmChannels] = []
        owner: dict[str, str] = {}
        for name, model in zip(arm_names, arm_models):
            given = self.arms.get(name, ArmHardwareConfig())
            driver = given.driver or ("panda" if "panda" in os.path.basename(str(model)).lower() else "iiwa")
            suffix = "" if single else f"_{name}"
            command, status = DRIVERS[driver]
            channels = ArmChannels(
                arm=name, driver=driver,
                command=self.channel_prefix + (given.command_channel or command + suffix),
                status=self.channel_prefix + (given.status_channel or status + suffix),
                force_torque=self.channel_prefix + (given.force_torque_channel or FORCE_TORQUE_CHANNEL + suffix),
            )
            for field in ("command", "status", "force_torque"):
                channel = getattr(channels, field)
                if channel in owner:
                    raise ScenarioError(f"hardware: channel {channel!r} is used twice ({owner[channel]} and arm "
                                        f"{name!r} {field})")
                owner[channel] = f"arm {name!r} {field}"
            out.append(channels)
        return out
