"""The ``experiment``, ``faults`` and ``bench`` subcommands of ``coop-drake``."""

from __future__ import annotations

import sys

from coop_drake.app import exit_codes
from coop_drake.app.cli import DEFAULT_SCENARIO
from coop_drake.app.commands import bad_seconds


def add_parsers(subparsers) -> None:
    """Adds ``experiment``, ``faults`` and ``bench`` to ``subparsers``, each with its handler."""
    from coop_drake.app.experiments import EXPERIMENTS

    p = subparsers.add_parser("experiment",
                              help="reproduce one of the paper's guarantees; write figures and results.json")
    p.add_argument("name", choices=EXPERIMENTS, help="the experiment")
    p.add_argument("--output", default=None, help="output folder (default: out/experiments/NAME)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time of each run in s (default: the experiment's)")
    p.add_argument("--scenario", default=None, help="scenario name or YAML path (default: the experiment's)")
    p.set_defaults(func=_cmd_experiment)

    p = subparsers.add_parser("faults", help="run the fault study (sensor noise, saturation, payload, grasp error)")
    p.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help=f"scenario (default {DEFAULT_SCENARIO})")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time of each run in s (default: the study's, robustness.FAULT_STUDY_DURATION)")
    p.add_argument("--output", default="out/faults", help="output folder (default: out/faults)")
    p.set_defaults(func=_cmd_faults)

    p = subparsers.add_parser("bench", help="benchmark the controller and the closed loop; print one JSON object")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time of the closed-loop runs in s (default: benchmark.BENCHMARK_DURATION)")
    p.add_argument("--repeats", type=int, default=300, help="repetitions of each timed call")
    p.add_argument("--loop-repeats", type=int, default=3,
                   help="closed-loop and plant-only runs, alternated (the fastest of each is compared)")
    p.add_argument("--lcm", action="store_true",
                   help="also run hardware-sim and control on loopback LCM and report the loop's timing")
    p.add_argument("--skip-first-run", action="store_true",
                   help="skip the two `simulate` runs with a fresh kernel cache (first-run compile overhead)")
    p.set_defaults(func=_cmd_bench)


def _run_in_output_folder(command: str, args, run, bad_input: tuple):
    """The frame of a command that writes into ``args.output``: ``--duration`` checked
    (exit 1), the folder checked and locked (an OutputError: exit 3, see :func:`main`),
    then ``run()``, whose ``bad_input`` exceptions are reported in one line (exit 1).

    Returns:
        ``(exit status, run()'s result or None)``.
    """
    from coop_drake.app.output.files import prepare_output_folder

    bad = bad_seconds("--duration", args.duration)
    if bad:
        print(f"coop-drake {command}: {bad}", file=sys.stderr)
        return exit_codes.BAD_INPUT, None
    with prepare_output_folder(args.output):
        try:
            return exit_codes.COMPLETED, run()
        except bad_input as e:
            print(f"coop-drake {command}: {e}", file=sys.stderr)
            return exit_codes.BAD_INPUT, None


def _cmd_experiment(args) -> int:
    from coop_drake.app.experiments import ExperimentError, run_experiment
    from coop_drake.config.scenario import ScenarioError

    status, results = _run_in_output_folder(
        "experiment", args,
        lambda: run_experiment(args.name, args.output, duration=args.duration, scenario=args.scenario),
        (ExperimentError, ScenarioError, FileNotFoundError, ValueError))
    if results is None:
        return status
    table = results.get("table_markdown")
    if table:
        print(table)
    print(f"wrote results.json and {len(results.get('figures', []))} figure(s) in {args.output}")
    return exit_codes.COMPLETED


def _cmd_faults(args) -> int:
    import json

    from coop_drake.app.robustness import run_fault_study

    status, result = _run_in_output_folder(
        "faults", args, lambda: run_fault_study(args.scenario, duration=args.duration, output=args.output),
        (FileNotFoundError, ValueError))
    if result is None:
        return status
    print(json.dumps(result, indent=1, default=str))
    return exit_codes.COMPLETED


def _cmd_bench(args) -> int:
    import json

    from coop_drake.app.benchmark import MAX_LOOP_REPEATS, MAX_REPEATS, run_benchmark

    bad = bad_seconds("--duration", args.duration)
    for option, value, most in (("--repeats", args.repeats, MAX_REPEATS),
                                ("--loop-repeats", args.loop_repeats, MAX_LOOP_REPEATS)):
        if not bad and not 0 < value <= most:
            bad = f"{option} must be from 1 to {most}, got {value}"
    if bad:
        print(f"coop-drake bench: {bad}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    try:
        result = run_benchmark(duration=args.duration, repeats=args.repeats, loop_repeats=args.loop_repeats,
                               compile_overhead=not args.skip_first_run, lcm=args.lcm)
    except ValueError as e:  # a --duration whose logs would not fit in memory
        print(f"coop-drake bench: {e}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    print(json.dumps(result, indent=1))
    return exit_codes.COMPLETED
