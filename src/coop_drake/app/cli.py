"""Command line interface: ``coop-drake {list,check,...}``.

Subcommands are registered in :func:`build_parser` from :data:`COMMAND_MODULES`: each
command module exposes ``add_parsers(subparsers)``, which adds its subcommands and sets
each one's handler ``handler(args) -> int`` (the exit status) with
``set_defaults(func=handler)`` (see :mod:`coop_drake.app.commands`).

Every subcommand exits with the statuses of :mod:`coop_drake.app.exit_codes`:
0 completed, 1 bad input (a usage error too: :class:`ArgumentParser` replaces
argparse's 2), 2 stopped by a divergence check, 3 output error, 4 refused by the
pre-flight replay (``check``, ``simulate``), 128 + the signal
for SIGINT/SIGTERM/SIGHUP (130/143/129), each reported in one line without a
traceback (:func:`main`).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from coop_drake.app import exit_codes
from coop_drake.config.model_files import DEFAULT_SCENARIO

#: The command modules, in the order of ``coop-drake --help``; each exposes ``add_parsers(subparsers)``.
COMMAND_MODULES = (
    "coop_drake.app.commands.scenarios",  # list, check
    "coop_drake.app.commands.simulate",  # simulate, plot
    "coop_drake.app.commands.studies",  # experiment, faults, bench
    "coop_drake.app.hardware.commands",  # hardware-sim, control: the controller on the robots' LCM wire
    "coop_drake.app.sweeps.commands",  # sweep, tune (extra coop_drake[sweep])
    "coop_drake.app.commands.identify",  # identify: the load's mass and inertia from a log
)

__all__ = ["build_parser", "main", "DEFAULT_SCENARIO", "ArgumentParser", "COMMAND_MODULES"]


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with a usage error exiting 1 (bad input) instead of 2, which
    ``coop-drake`` keeps for a run stopped by a divergence check."""

    def error(self, message: str):
        self.print_usage(sys.stderr)
        self.exit(exit_codes.BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """Returns the argument parser with one subparser per subcommand."""
    parser = ArgumentParser(
        prog="coop-drake",
        description="Adaptive control of redundant multiple robots in cooperative motion (Drake).",
    )
    from importlib.metadata import version  # the installed version: coop_drake.__version__ (pyproject)

    parser.add_argument("--version", action="version", version=f"%(prog)s {version('coop_drake')}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    for module in COMMAND_MODULES:
        importlib.import_module(module).add_parsers(sub)
    return parser


def _fresh_line() -> str:
    """A newline on a terminal (a progress bar may be on the current line), else nothing."""
    return "\n" if getattr(sys.stderr, "isatty", lambda: False)() else ""


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``coop-drake`` console script; returns the exit status.

    A usage error raises ``SystemExit(1)`` (argparse's ``--help``: ``SystemExit(0)``).
    While the subcommand runs, SIGINT, SIGTERM and SIGHUP are handled
    (:class:`~coop_drake.app.interrupts.CommandSignals`): a run in progress stops
    at its next step and ``simulate`` still writes its outputs; the command then
    prints one line and returns 128 + the signal number. An
    :class:`~coop_drake.errors.OutputError` (the output location is unusable, or
    a write failed) prints one line and returns 3.
    """
    import signal

    from coop_drake.app.interrupts import CommandSignals, signal_name
    from coop_drake.errors import OutputError

    args = build_parser().parse_args(argv)
    if getattr(args, "command", None) == "experiment" and args.output is None:
        args.output = f"out/experiments/{args.name}"
    name = f"coop-drake {args.command}"
    signals = CommandSignals(keep_run_logs=args.command == "simulate")
    try:
        with signals:
            status = int(args.func(args))
        if signals.received is not None and status != exit_codes.interrupted(signals.received):
            # a signal that came too late to stop a run (e.g. while it wrote its outputs)
            print(f"{name}: interrupted ({signals.received_name})", file=sys.stderr)
            return exit_codes.interrupted(signals.received)
        return status
    except KeyboardInterrupt:  # raised by the CommandSignals handler (or a Ctrl-C before it was installed)
        signum = signals.received if signals.received is not None else signal.SIGINT
        print(f"{_fresh_line()}{name}: interrupted ({signal_name(signum)})", file=sys.stderr)
        return exit_codes.interrupted(signum)
    except OutputError as e:
        kept = getattr(e, "log", None)
        where = (f"; the log streamed up to t = {kept.last_sample_time:.4f} s is kept"
                 if kept is not None and kept.num_samples else "")
        print(f"{name}: output error: {e}{where}", file=sys.stderr)
        return exit_codes.OUTPUT_ERROR
    except Exception:
        if signals.received is not None:  # a signal cut an operation short: report the signal, not the symptom
            print(f"{_fresh_line()}{name}: interrupted ({signals.received_name})", file=sys.stderr)
            return exit_codes.interrupted(signals.received)
        raise


if __name__ == "__main__":
    sys.exit(main())
