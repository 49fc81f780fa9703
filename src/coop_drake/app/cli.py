"""Command line interface: ``coop-drake {list,check,...}``.

Subcommands are registered in :func:`build_parser`; each is a function
``_cmd_NAME(args) -> int`` (the exit status). To add one, add a subparser there
with ``set_defaults(func=...)``.

Every subcommand exits with the statuses of :mod:`coop_drake.app.exit_codes`:
0 completed, 1 bad input (a usage error too: :class:`ArgumentParser` replaces
argparse's 2), 2 stopped by a divergence check, 3 output error, 4 refused by the
pre-flight replay (``check``, ``simulate``), 128 + the signal
for SIGINT/SIGTERM/SIGHUP (130/143/129), each reported in one line without a
traceback (:func:`main`).
"""

from __future__ import annotations

import argparse
import math
import sys

from coop_drake.app import exit_codes
from coop_drake.config.model_files import list_scenarios

DEFAULT_SCENARIO = "two_iiwa_box"

__all__ = ["build_parser", "main", "DEFAULT_SCENARIO", "ArgumentParser"]


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with a usage error exiting 1 (bad input) instead of 2, which
    ``coop-drake`` keeps for a run stopped by a divergence check."""

    def error(self, message: str):
        self.print_usage(sys.stderr)
        self.exit(exit_codes.BAD_INPUT, f"{self.prog}: error: {message}\n")


def _bad_seconds(name: str, value) -> str | None:
    """A message if ``value`` (a parsed option) is not a finite number of seconds > 0, else None."""
    if value is None or (math.isfinite(value) and value > 0):
        return None
    return f"{name} must be a finite number of seconds > 0, got {value}"


def _cmd_list(args) -> int:
    """One line per shipped scenario; a scenario whose model package is not on this machine is marked
    NEEDS, and one closing line per such package says how to give it. Never downloads."""
    from coop_drake.config.model_files import drake_default_packages, how_to_provide_package, no_package_download
    from coop_drake.config.scenario import load_scenario
    from coop_drake.errors import MissingPackageError

    needed: dict[str, list[str]] = {}
    with no_package_download():
        for name in list_scenarios():
            try:
                s = load_scenario(name)
                detail = f"k={s.num_arms} arms, load {s.load.model}: {s.description}"
            except MissingPackageError as e:  # a valid scenario whose model package is not here
                if e.package:
                    needed.setdefault(e.package, []).append(name)
                    detail = f"NEEDS package {e.package!r}, which is not on this machine: {_description(name)}"
                else:
                    detail = f"UNAVAILABLE: {e}"
            except Exception as e:
                detail = f"INVALID: {e}"
            mark = " (default)" if name == DEFAULT_SCENARIO else ""
            print(f"{name}{mark}: {detail}")
    for package, names in needed.items():
        drakes = package in drake_default_packages()
        online = "; or, online, let Drake download it: the first check or simulate does" if drakes else ""
        print(f"{', '.join(names)}: to run, {how_to_provide_package(package)}{online}")
    return exit_codes.COMPLETED


def _description(name: str) -> str:
    """The ``description:`` of a shipped scenario's file, read without validating it."""
    from coop_drake.config.model_files import scenario_path
    from coop_drake.config.scenario import load_yaml_unique_keys

    with open(scenario_path(name), encoding="utf-8") as f:
        raw = load_yaml_unique_keys(f.read(), name)
    return str(raw.get("description", "")) if isinstance(raw, dict) else ""


def _cmd_check(args) -> int:
    from coop_drake.app.output import check_output_file

    bad = _bad_seconds("--duration", args.duration)
    if bad:
        print(f"coop-drake check: {bad}", file=sys.stderr)
        return exit_codes.BAD_INPUT

    if args.json:
        check_output_file(args.json, "--json file")  # an OutputError: exit 3 (main)
    from pydrake.systems.framework import DiagramBuilder

    from coop_drake.app.preflight import PREFLIGHT_VIOLATION_EXIT_CODE, preflight_check
    from coop_drake.config.scenario import load_scenario
    from coop_drake.plant.cooperative_plant import AddCooperativePlant, AddStackedArmPorts
    from coop_drake.plant.initial_configuration import (
        ORIENTATION_TOLERANCE,
        POSITION_TOLERANCE,
        grasp_mismatch,
        set_initial_configuration,
        solve_initial_configuration,
    )
    from coop_drake.systems.wrist_sensor import AddWristWrenchSensor

    try:
        scenario = load_scenario(args.scenario)
        builder = DiagramBuilder()
        handle = AddCooperativePlant(builder, scenario)
        AddStackedArmPorts(builder, handle)
        AddWristWrenchSensor(builder, handle)
        diagram = builder.Build()
        config = solve_initial_configuration(scenario)
    except (FileNotFoundError, ValueError, RuntimeError) as e:
        print(f"coop-drake check: {e}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    context = diagram.CreateDefaultContext()
    plant_context = handle.plant.GetMyMutableContextFromRoot(context)
    set_initial_configuration(handle, plant_context, config)
    ep, eo = grasp_mismatch(handle, plant_context)
    systems = diagram.GetSystems()
    n_in = sum(s.num_input_ports() for s in systems)
    n_out = sum(s.num_output_ports() for s in systems)
    print(f"scenario {scenario.name}: k={handle.k} arms {handle.arm_names}, n={handle.n} joints {handle.num_joints}")
    print(f"diagram: {len(systems)} systems, {n_in} input ports, {n_out} output ports")
    for i, name in enumerate(handle.arm_names):
        print(f"  {name}: q = {[round(float(x), 4) for x in config.q_arms[i]]}")
    ok = bool(ep.max() < POSITION_TOLERANCE and eo.max() < ORIENTATION_TOLERANCE)
    print(
        f"closed-chain grasp check: max position mismatch {ep.max():.3e} m, "
        f"max orientation mismatch {eo.max():.3e} rad -> {'OK' if ok else 'FAILED'}"
    )
    try:
        report = preflight_check(scenario, handle=handle, initial=config, duration=args.duration)
    except (ValueError, RuntimeError) as e:
        print(f"coop-drake check: pre-flight replay: {e}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    print(report.format_table())
    for message in report.warnings:
        print(f"WARNING: {message}")
    if args.json:
        report.write_json(args.json)
        print(f"wrote the pre-flight report {args.json}")
    if not ok:
        return exit_codes.BAD_INPUT
    return exit_codes.COMPLETED if report.ok else PREFLIGHT_VIOLATION_EXIT_CODE


class _ProgressBar:
    """A one-line text progress bar on stderr (simulated time and real-time factor)."""

    def __init__(self, stream=sys.stderr, width: int = 30):
        import time

        self._clock = time.perf_counter
        self._start = self._clock()
        self._stream = stream
        self._width = width
        self._tty = hasattr(stream, "isatty") and stream.isatty()
        self._last_percent = -10

    def __call__(self, t: float, duration: float) -> None:
        frac = min(1.0, t / duration) if duration > 0 else 1.0
        percent = int(round(100 * frac))
        wall = self._clock() - self._start
        rtf = t / wall if wall > 0 else float("nan")
        bar = "#" * int(self._width * frac)
        line = f"[{bar:<{self._width}}] {percent:3d}%  t = {t:6.2f} / {duration:.2f} s  real-time factor {rtf:5.2f}"
        if self._tty:
            self._stream.write("\r" + line)
            if frac >= 1.0:
                self._stream.write("\n")
        elif percent >= self._last_percent + 10 or frac >= 1.0:  # logs: one line per 10 %
            self._stream.write(line + "\n")
            self._last_percent = percent
        self._stream.flush()
        self._open_line = self._tty and frac < 1.0

    def end_line(self) -> None:
        """Ends the bar's line on a terminal (before a message after a run that ended early)."""
        if getattr(self, "_open_line", False):
            self._stream.write("\n")
            self._stream.flush()
            self._open_line = False


#: What ``coop-drake simulate`` writes into its output folder besides the plots.
SIMULATE_FILES = ("log.npz", "summary.json", "log.csv")  # log.csv with --csv only
#: The plots of :func:`coop_drake.app.reporting.write_plots` (:data:`coop_drake.app.plots.FIGURES`).
PLOT_FILES = ("tracking_error.png", "parameter_estimates.png", "internal_forces.png", "joint_torques.png")
#: Bytes reserved for the plots and summary when checking free space.
PLOTS_BYTES = 4 * 2**20
#: Bytes of log.csv per logged value (a row of the tidy table; measured ~71, with a margin).
CSV_BYTES_PER_VALUE = 90


def _load_plotting_library() -> None:
    """Imports matplotlib with its non-interactive Agg backend before a run starts.

    A missing or broken matplotlib then fails before a long simulation instead of
    after it, and the library's fixed resident memory (about 40 MB, measured) is
    part of start-up: what the run itself adds is its log, which is streamed to disk.

    Raises:
        OutputError: matplotlib cannot be imported (the plots could not be written).
    """
    from coop_drake.errors import OutputError

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot
    except ImportError as e:
        raise OutputError(f"the plots need matplotlib, which cannot be imported: {e}") from e


def _cmd_simulate(args) -> int:
    import json
    import shutil
    from pathlib import Path

    from coop_drake.app.log_stream import STREAM_FOLDER_NAME
    from coop_drake.app.output import check_free_space, check_output_file, prepare_output_folder
    from coop_drake.errors import OutputError

    bad = _bad_seconds("--duration", args.duration)
    if bad:
        print(f"coop-drake simulate: {bad}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    out = Path(args.output)
    # The output location is checked (and locked) before anything is built or run.
    folder = prepare_output_folder(out, files=SIMULATE_FILES + PLOT_FILES, folders=(STREAM_FOLDER_NAME,))
    with folder:
        if args.html:
            check_output_file(args.html, "--html file")
        _load_plotting_library()
        from coop_drake.app.preflight import preflight_entries, require_preflight
        from coop_drake.app.reporting import write_plots, write_summary
        from coop_drake.app.simulation import build_simulation, estimated_log_bytes, run_simulation
        from coop_drake.config.scenario import load_scenario
        from coop_drake.errors import PreflightRefused
        from coop_drake.numerics.kernel_cache import report_compile_time

        stream = out / STREAM_FOLDER_NAME
        try:
            scenario = load_scenario(args.scenario)
            replay = bool(getattr(args, "html", None) or getattr(args, "meshcat", False))
            sim = None if replay else build_simulation(scenario)
        except (FileNotFoundError, ValueError, RuntimeError) as e:
            print(f"coop-drake simulate: {e}", file=sys.stderr)
            return exit_codes.BAD_INPUT
        duration = scenario.duration if args.duration is None else args.duration

        preflight = preflight_entries(reason="--no-check")

        def before_run(s) -> None:
            """Refuses the run when its pre-flight replay exceeds a joint limit (PreflightRefused) or
            its outputs would not fit; removes the previous run's outputs."""
            csv_bytes = CSV_BYTES_PER_VALUE * estimated_log_bytes(s, duration) // 8 if args.csv else 0
            check_free_space(out, 2 * estimated_log_bytes(s, duration) + PLOTS_BYTES + csv_bytes)
            if not args.no_check:
                report, seconds = require_preflight(s, duration)
                preflight.update(preflight_entries(report, seconds))
                for message in report.warnings:  # only σ_min warnings are left: a limit refuses the run
                    print(f"coop-drake simulate: pre-flight warning: {message}", file=sys.stderr)
            for name in SIMULATE_FILES + PLOT_FILES:
                (out / name).unlink(missing_ok=True)

        print(f"simulating {scenario.name} for {duration:g} s (k = {scenario.num_arms} arms)")
        progress = None if args.quiet else _ProgressBar()
        run_options = {"stream": stream}
        if args.stop_at_speed_limit:
            run_options["max_speed_ratio"] = 1.0
        try:
            if replay:
                from coop_drake.app.replay import record_replay

                try:
                    log, meshcat = record_replay(scenario, duration=duration, html=args.html, live=args.meshcat,
                                                 progress=progress, before_run=before_run, **run_options)
                except RuntimeError as e:
                    print(f"coop-drake simulate: {e}", file=sys.stderr)
                    return exit_codes.BAD_INPUT
                if args.html:
                    print(f"wrote the 3-D replay {args.html}")
            else:
                before_run(sim)
                log = run_simulation(sim, duration, progress=progress, **run_options)
        except PreflightRefused as e:
            print(f"coop-drake simulate: {e} (--no-check runs it anyway)", file=sys.stderr)
            return exit_codes.REFUSED
        finally:
            if progress is not None:
                progress.end_line()
            report_compile_time()  # the kernels' compile, if any: one line, apart from the run's time
        try:
            summary = write_summary(log, out / "summary.json", preflight)
            plots = write_plots(log, out, lam=scenario.controller.weighting.lam)
            log.save_npz(out / "log.npz")
            if args.csv:  # the tidy table (coop_drake.app.log_table)
                from coop_drake.app.log_table import write_csv

                write_csv(log, out / "log.csv")
        except OutputError as e:
            raise OutputError(f"{e}; the run's streamed log {stream} is kept (coop_drake.load_log reads it)") from e
        shutil.rmtree(stream, ignore_errors=True)  # log.npz holds it all now
        if log.interrupted:
            print(f"coop-drake simulate: run {log.status}; the log up to then is in {out / 'log.npz'} "
                  f"(summary.json and {len(plots)} plots beside it)", file=sys.stderr)
            return exit_codes.interrupted(_signal_number(log.interrupt_signal))
        print(json.dumps({k: summary[k] for k in summary if not isinstance(summary[k], (dict, list))}, indent=1))
        print(f"wrote {out / 'log.npz'}, {out / 'summary.json'} and {len(plots)} plots in {out}")
        if replay and args.meshcat:
            try:
                input(f"Meshcat replay at {meshcat.web_url()} — press Enter to quit ")
            except EOFError:
                pass
        if log.status != "completed":
            print(f"coop-drake simulate: run {log.status}", file=sys.stderr)
            return exit_codes.STOPPED
        return exit_codes.COMPLETED


def _signal_number(name: str) -> int:
    import signal

    return int(signal.Signals[name])


def _run_in_output_folder(command: str, args, run, bad_input: tuple):
    """The frame of a command that writes into ``args.output``: ``--duration`` checked
    (exit 1), the folder checked and locked (an OutputError: exit 3, see :func:`main`),
    then ``run()``, whose ``bad_input`` exceptions are reported in one line (exit 1).

    Returns:
        ``(exit status, run()'s result or None)``.
    """
    from coop_drake.app.output import prepare_output_folder

    bad = _bad_seconds("--duration", args.duration)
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
        (ExperimentError, ScenarioError, FileNotFoundError))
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

    from coop_drake.app.benchmark import run_benchmark

    if _bad_seconds("--duration", args.duration) or not (args.repeats > 0 and args.loop_repeats > 0):
        print("coop-drake bench: --duration must be finite and > 0 s, --repeats and --loop-repeats > 0",
              file=sys.stderr)
        return exit_codes.BAD_INPUT
    print(json.dumps(run_benchmark(duration=args.duration, repeats=args.repeats, loop_repeats=args.loop_repeats,
                                   compile_overhead=not args.skip_first_run, lcm=args.lcm), indent=1))
    return exit_codes.COMPLETED


def _cmd_plot(args) -> int:
    from coop_drake.app.redraw import redraw_plots

    try:
        log, paths = redraw_plots(args.run_dir, args.output, csv=args.csv)
    except FileNotFoundError as e:
        print(f"coop-drake plot: {e}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    print(f"{log.scenario_name}: {log.num_samples} samples to t = {log.last_sample_time:.4f} s ({log.status}); "
          f"wrote {len(paths)} file(s) in {paths[0].parent if paths else args.output}")
    return exit_codes.COMPLETED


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

    p = sub.add_parser("list", help="list the shipped scenarios")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser(
        "check",
        help="build a scenario, solve its initial configuration, check the grasps, replay the load motion "
        "kinematically against the joint limits (exit 4 on a violation)",
    )
    p.add_argument(
        "scenario", nargs="?", default=DEFAULT_SCENARIO, help=f"scenario name or YAML path (default {DEFAULT_SCENARIO})"
    )
    p.add_argument("--json", default=None, metavar="FILE", help="also write the pre-flight report as JSON to FILE")
    p.add_argument("--duration", type=float, default=None, help="replayed time in s (default: the scenario's)")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser(
        "simulate",
        help="run the closed loop of a scenario; write log.npz, summary.json and PNG plots",
    )
    p.add_argument(
        "scenario", nargs="?", default=DEFAULT_SCENARIO, help=f"scenario name or YAML path (default {DEFAULT_SCENARIO})"
    )
    p.add_argument("--duration", type=float, default=None, help="simulated time in s (default: the scenario's)")
    p.add_argument("--output", default="out", help="output folder (default: out)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--html", default=None, metavar="PATH",
                   help="also record the run with Meshcat and write a self-contained HTML replay to PATH")
    p.add_argument("--meshcat", action="store_true", help="show the run live in Meshcat on localhost")
    p.add_argument("--stop-at-speed-limit", action="store_true",
                   help="stop the run (exit 2) when a joint exceeds its velocity limit (default: only report the "
                        "peak speeds in summary.json)")
    p.add_argument("--csv", action="store_true", help="also write log.csv: the log as one tidy table "
                   "(time, signal, component, value, unit)")
    p.add_argument("--no-check", action="store_true",
                   help="skip the pre-flight replay (by default a run whose desired load motion exceeds a joint's "
                        "position, speed or effort limit is refused, exit 4); summary.json records it")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("plot", help="redraw every standard figure from a saved run's log (finished, interrupted "
                       "or still streaming)")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a simulate output folder, a log.npz or a log.stream folder")
    p.add_argument("--output", default=None, help="folder for the figures (default: the run's folder)")
    p.add_argument("--csv", action="store_true", help="also write log.csv (the tidy table)")
    p.set_defaults(func=_cmd_plot)

    from coop_drake.app.experiments import EXPERIMENTS

    p = sub.add_parser("experiment", help="reproduce one of the paper's guarantees; write figures and results.json")
    p.add_argument("name", choices=EXPERIMENTS, help="the experiment")
    p.add_argument("--output", default=None, help="output folder (default: out/experiments/NAME)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time of each run in s (default: the experiment's)")
    p.add_argument("--scenario", default=None, help="scenario name or YAML path (default: the experiment's)")
    p.set_defaults(func=_cmd_experiment)

    p = sub.add_parser("faults", help="run the fault study (sensor noise, saturation, payload, grasp error)")
    p.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help=f"scenario (default {DEFAULT_SCENARIO})")
    p.add_argument("--duration", type=float, default=3.0, help="simulated time of each run in s")
    p.add_argument("--output", default="out/faults", help="output folder (default: out/faults)")
    p.set_defaults(func=_cmd_faults)

    p = sub.add_parser("bench", help="benchmark the controller and the closed loop; print one JSON object")
    p.add_argument("--duration", type=float, default=2.0, help="simulated time of the closed-loop runs in s")
    p.add_argument("--repeats", type=int, default=300, help="repetitions of each timed call")
    p.add_argument("--loop-repeats", type=int, default=3,
                   help="closed-loop and plant-only runs, alternated (the fastest of each is compared)")
    p.add_argument("--lcm", action="store_true",
                   help="also run hardware-sim and control on loopback LCM and report the loop's timing")
    p.add_argument("--skip-first-run", action="store_true",
                   help="skip the two `simulate` runs with a fresh kernel cache (first-run compile overhead)")
    p.set_defaults(func=_cmd_bench)

    from coop_drake.app.hardware.commands import add_hardware_parsers

    add_hardware_parsers(sub)  # hardware-sim, control: the controller on the robots' LCM wire

    from coop_drake.app.sweeps.commands import add_sweep_commands  # sweep, tune (extra coop_drake[sweep])

    add_sweep_commands(sub)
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
