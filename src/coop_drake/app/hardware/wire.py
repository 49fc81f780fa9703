"""What both LCM processes share: the scenario's channels, the LCM instance (on a checked
URL, :func:`check_lcm_url`), and a wait that handles messages until a deadline."""

from __future__ import annotations

import dataclasses
import ipaddress
import os
import time
from typing import Any
from urllib.parse import parse_qsl

from pydrake.lcm import DrakeLcm

from coop_drake.config.hardware_config import ArmChannels, HardwareConfig
from coop_drake.config.scenario import Scenario
from coop_drake.errors import ConfigurationError

#: The LCM URLs ``control`` and ``hardware-sim`` accept (the two are separate processes:
#: only LCM's UDP multicast carries messages between them).
ACCEPTED_LCM_URLS = ("udpm://GROUP:PORT?ttl=N (GROUP a multicast IPv4 address 224.0.0.0-239.255.255.255, "
                     "PORT 1-65535, options ttl=0-255 and recv_buf_size=BYTES), e.g. "
                     "udpm://239.255.76.67:7667?ttl=0; or none for LCM's default")
#: The longest channel name LCM carries (``LCM_MAX_CHANNEL_NAME_LENGTH``: a longer one is
#: dropped with an error printed, never delivered).
MAX_CHANNEL_LENGTH = 63
#: The options of a ``udpm://`` URL and their bounds.
_UDPM_OPTIONS = {"ttl": (0, 255), "recv_buf_size": (1, 2**31 - 1)}


def lcm_url_problem(url: str) -> str | None:
    """What is wrong with the LCM URL ``url`` for two processes on a network (None if it is a
    usable ``udpm://`` URL): an unknown or in-process provider, a group that is not multicast,
    a port or an option out of range. (LCM itself only prints an error for such a URL and
    then never delivers a message.)"""
    provider, sep, rest = url.partition("://")
    if not sep:
        return "not an LCM URL (no PROVIDER://)"
    if provider != "udpm":
        if provider in ("memq", "file", "tcpq"):
            return (f"LCM provider {provider!r} does not carry messages between the two processes "
                    "(control and hardware-sim / the robots' drivers)")
        return f"unknown LCM provider {provider!r}"
    network, _, query = rest.partition("?")
    if network:
        host, colon, port = network.rpartition(":")
        if not colon:
            host, port = network, "7667"
        try:
            group = ipaddress.IPv4Address(host)
        except ValueError:
            return f"{host!r} is not an IPv4 address"
        if not group.is_multicast:
            return f"{host} is not a multicast group (224.0.0.0-239.255.255.255)"
        if not (port.isdigit() and 1 <= int(port) <= 65535):
            return f"port {port!r} is not a number 1-65535"
    try:
        options = parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError:
        return f"options {query!r} are not NAME=VALUE&..."
    for name, value in options:
        if name not in _UDPM_OPTIONS:
            return f"unknown option {name!r} (udpm:// knows {', '.join(_UDPM_OPTIONS)})"
        low, high = _UDPM_OPTIONS[name]
        if not (value.isdigit() and low <= int(value) <= high):
            return f"option {name}={value!r} is not a whole number {low}-{high}"
    return None


def check_lcm_url(url: str, where: str) -> str:
    """``url`` if it is a usable LCM URL (:func:`lcm_url_problem`), else a ConfigurationError
    naming ``where`` (``--lcm-url``, ``hardware.lcm_url``, ``$LCM_DEFAULT_URL``), the URL
    and the accepted forms."""
    problem = lcm_url_problem(url)
    if problem is not None:
        raise ConfigurationError(f"{where} {url!r}: {problem}; accepted: {ACCEPTED_LCM_URLS}")
    return url


def scenario_channels(scenario: Scenario, channel_prefix: str | None = None,
                      **overrides: Any) -> tuple[HardwareConfig, list[ArmChannels]]:
    """The scenario's hardware section (``channel_prefix`` and the ``overrides`` that are not
    None replacing its own fields, validated again) and each arm's driver and channels, in
    the stacked order. A channel name longer than LCM carries (:data:`MAX_CHANNEL_LENGTH`) is
    a ConfigurationError naming it."""
    config = scenario.hardware_config()
    changes: dict[str, Any] = {k: v for k, v in dict(overrides, channel_prefix=channel_prefix).items() if v is not None}
    if changes:
        config = dataclasses.replace(config, **changes).validate([a.name for a in scenario.arms], scenario.time_step)
    channels = config.arm_channels([a.name for a in scenario.arms], [a.model for a in scenario.arms])
    for c in channels:
        for name in (c.command, c.status, c.force_torque):
            if len(name) > MAX_CHANNEL_LENGTH:
                where = "--channel-prefix" if channel_prefix is not None else "hardware.channel_prefix"
                raise ConfigurationError(
                    f"scenario {scenario.name!r}: LCM channel {name!r} has {len(name)} characters, more than LCM's "
                    f"{MAX_CHANNEL_LENGTH} (LCM would drop every message on it); shorten {where} "
                    f"{config.channel_prefix!r} or the arm's channel names")
    return config, channels


def make_lcm(config: HardwareConfig, lcm_url: str | None = None, scenario_name: str = "") -> DrakeLcm:
    """A DrakeLcm on ``lcm_url``, else the scenario's ``hardware.lcm_url``, else LCM's default
    (``$LCM_DEFAULT_URL`` if set); the URL checked first (:func:`check_lcm_url`: a
    ConfigurationError naming it and where it came from)."""
    if lcm_url:
        return DrakeLcm(check_lcm_url(lcm_url, "--lcm-url"))
    if config.lcm_url:
        where = f"scenario {scenario_name!r}: hardware.lcm_url" if scenario_name else "hardware.lcm_url"
        return DrakeLcm(check_lcm_url(config.lcm_url, where))
    default = os.environ.get("LCM_DEFAULT_URL", "")
    if default:
        check_lcm_url(default, "$LCM_DEFAULT_URL")
    return DrakeLcm()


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
