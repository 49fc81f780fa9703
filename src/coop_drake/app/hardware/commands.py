"""The ``hardware-sim`` and ``control`` subcommands of ``coop-drake``."""

from __future__ import annotations

import math
import sys

from coop_drake.app import exit_codes
from coop_drake.errors import ConfigurationError


def _common(p) -> None:
    p.add_argument("scenario", help="scenario name or YAML path")
    p.add_argument("--lcm-url", default=None,
                   help="LCM URL (default: the scenario's hardware.lcm_url, else LCM's default)")
    p.add_argument("--channel-prefix", default=None, help="put in front of every channel (default: the scenario's)")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many seconds of (simulated / control) time (default: run until SIGINT)")


def add_parsers(sub) -> None:
    """Adds ``hardware-sim`` and ``control`` to the subparsers ``sub``."""
    p = sub.add_parser("hardware-sim", help="simulate the arms in real time behind their LCM drivers "
                                            "(iiwa / Panda torque mode, wrist F/T); run until SIGINT")
    _common(p)
    p.add_argument("--realtime-rate", type=float, default=1.0,
                   help="simulated seconds per wall-clock second (default 1: real time; < 1 on a loaded machine)")
    p.add_argument("--command-timeout", type=float, default=None,
                   help="brakes after this many wall-clock seconds without a command (default: the scenario's)")
    p.set_defaults(func=_cmd_hardware_sim)
    p = sub.add_parser("control", help="run the adaptive controller against the arms' LCM drivers "
                                       "(real or `hardware-sim`); print its timing")
    _common(p)
    p.add_argument("--output", default=None, help="folder for log.npz and timing.json (default: none written)")
    p.add_argument("--status-timeout", type=float, default=None,
                   help="stop commanding after this many wall-clock seconds without new status (default: the "
                        "scenario's)")
    p.add_argument("--realtime-priority", type=int, default=0, metavar="N",
                   help="run the loop with SCHED_FIFO priority N (1-99) where permitted (default 0: normal scheduling)")
    p.add_argument("--busy-wait", action="store_true",
                   help="poll LCM without blocking between cycles (keeps one core busy; lower, steadier latency; "
                        "with --realtime-priority it can starve other processes on its core)")
    p.set_defaults(func=_cmd_control)


def _bad_options(args, *timeouts: str) -> str | None:
    """Why the command's options are unusable (checked before the scenario is loaded): a bad
    --duration or timeout option, an --lcm-url LCM would not deliver on; None if they are fine."""
    from coop_drake.app.commands import bad_seconds
    from coop_drake.app.hardware.wire import check_lcm_url
    from coop_drake.errors import ConfigurationError

    for option in ("--duration", *timeouts):
        bad = bad_seconds(option, getattr(args, option[2:].replace("-", "_")))
        if bad:
            return bad
    if args.lcm_url is not None:
        if not args.lcm_url:
            return "--lcm-url is empty; give a URL, or leave the option out for the scenario's or LCM's default"
        try:
            check_lcm_url(args.lcm_url, "--lcm-url")
        except ConfigurationError as e:
            return str(e)
    return None


def _build(args, build, **options):
    """``build(scenario, lcm_url=…, channel_prefix=…, **options)`` for the command's scenario, or
    None after printing why (a bad scenario, or a scenario field that makes the options unusable)."""
    from coop_drake.config.scenario import load_scenario

    try:
        return build(load_scenario(args.scenario), lcm_url=args.lcm_url, channel_prefix=args.channel_prefix,
                     **options)
    except (FileNotFoundError, ConfigurationError) as e:
        print(f"coop-drake {args.command}: {e}", file=sys.stderr)
        return None


def _cmd_hardware_sim(args) -> int:
    from coop_drake.app.hardware.hardware_sim import build_hardware_sim, run_hardware_sim

    if not (math.isfinite(args.realtime_rate) and args.realtime_rate > 0):
        print(f"coop-drake hardware-sim: --realtime-rate must be finite and > 0, got {args.realtime_rate}",
              file=sys.stderr)
        return exit_codes.BAD_INPUT
    bad = _bad_options(args, "--command-timeout")
    if bad:
        print(f"coop-drake hardware-sim: {bad}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    hw = _build(args, build_hardware_sim, command_timeout=args.command_timeout)
    if hw is None:
        return exit_codes.BAD_INPUT
    return run_hardware_sim(hw, args.duration, realtime_rate=args.realtime_rate)


def _cmd_control(args) -> int:
    import contextlib

    bad = _bad_options(args, "--status-timeout")
    if bad is None and args.output is not None and not args.output.strip():
        bad = "--output is empty; give a folder, or leave the option out to write nothing"
    if bad is None and not 0 <= args.realtime_priority <= 99:
        bad = (f"--realtime-priority must be 1-99 (a SCHED_FIFO priority) or 0 for normal scheduling, "
               f"got {args.realtime_priority}")
    if bad:
        print(f"coop-drake control: {bad}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    from coop_drake.app.hardware.control import build_control, prepare_control_output, run_control

    # The output location is checked and locked before anything is built or commanded (OutputError: exit 3).
    folder = prepare_control_output(args.output) if args.output is not None else None
    with folder or contextlib.nullcontext():
        loop = _build(args, build_control, status_timeout=args.status_timeout)
        if loop is None:
            return exit_codes.BAD_INPUT
        return run_control(loop, args.duration, output=folder, realtime_priority=args.realtime_priority,
                           busy_wait=args.busy_wait)
