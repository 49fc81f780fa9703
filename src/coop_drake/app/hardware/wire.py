"""What both LCM processes share: the scenario's channels, the LCM instance, and a
subscription that records each message's arrival time."""

from __future__ import annotations

import dataclasses
import time
from typing import Any

from pydrake.lcm import DrakeLcm

from coop_drake.config.hardware_config import ArmChannels, HardwareConfig
from coop_drake.config.scenario import Scenario


def scenario_channels(scenario: Scenario, channel_prefix: str | None = None,
                      **overrides: Any) -> tuple[HardwareConfig, list[ArmChannels]]:
    """The scenario's hardware section (``channel_prefix`` and the ``overrides`` that are not
    None replacing its own fields, validated again) and each arm's driver and channels, in
    the stacked order."""
    config = scenario.hardware_config()
    changes: dict[str, Any] = {k: v for k, v in dict(overrides, channel_prefix=channel_prefix).items() if v is not None}
    if changes:
        config = dataclasses.replace(config, **changes).validate([a.name for a in scenario.arms], scenario.time_step)
    channels = config.arm_channels([a.name for a in scenario.arms], [a.model for a in scenario.arms])
    return config, channels


def make_lcm(config: HardwareConfig, lcm_url: str | None = None) -> DrakeLcm:
    """A DrakeLcm on ``lcm_url``, else the scenario's ``hardware.lcm_url``, else LCM's default."""
    url = lcm_url if lcm_url else config.lcm_url
    return DrakeLcm(url) if url else DrakeLcm()


def describe_channels(channels: list[ArmChannels]) -> str:
    """One line per arm: ``left (iiwa): command IIWA_COMMAND_left, status …, F/T …``."""
    return "\n".join(f"  {c.arm} ({c.driver}): command {c.command}, status {c.status}, F/T {c.force_torque}"
                     for c in channels)


def wait_until(deadline: float, lcm: DrakeLcm) -> None:
    """Handles LCM messages until the wall clock (``time.perf_counter``) reaches ``deadline``."""
    while True:
        remaining = deadline - time.perf_counter()
        if remaining <= 0:
            return
        if remaining >= 1.2e-3:
            lcm.HandleSubscriptions(1)
        elif lcm.HandleSubscriptions(0) == 0:
            time.sleep(min(remaining, 1e-4))
