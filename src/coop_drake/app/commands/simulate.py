"""The ``simulate`` and ``plot`` subcommands of ``coop-drake``: a scenario's closed loop run into an
output folder, and its figures redrawn from a saved log."""

from __future__ import annotations

import sys
from typing import Any

from coop_drake.app import exit_codes
from coop_drake.app.cli import DEFAULT_SCENARIO
from coop_drake.app.commands import bad_seconds, refuse_overwriting_scenario


def add_parsers(subparsers) -> None:
    """Adds ``simulate`` and ``plot`` to ``subparsers``, each with its handler."""
    p = subparsers.add_parser(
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

    p = subparsers.add_parser("plot", help="redraw every standard figure from a saved run's log (finished, interrupted "
                       "or still streaming)")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a simulate output folder, a log.npz or a log.stream folder")
    p.add_argument("--output", default=None, help="folder for the figures (default: the run's folder)")
    p.add_argument("--csv", action="store_true", help="also write log.csv (the tidy table)")
    p.set_defaults(func=_cmd_plot)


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

    from coop_drake.app.interrupts import hold_stop_signals, resume_stop_signals
    from coop_drake.app.output.figures import FIGURES  # the plots' file names (no matplotlib imported)
    from coop_drake.app.output.files import check_free_space, check_output_file, prepare_output_folder
    from coop_drake.app.output.log_stream import STREAM_FOLDER_NAME
    from coop_drake.errors import OutputError

    bad = bad_seconds("--duration", args.duration)
    if bad:
        print(f"coop-drake simulate: {bad}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    out = Path(args.output)
    # The output location is checked (and locked) before anything is built or run.
    folder = prepare_output_folder(out, files=SIMULATE_FILES + tuple(FIGURES), folders=(STREAM_FOLDER_NAME,))
    with folder:
        if args.html:
            check_output_file(args.html, "--html file")
            refuse_overwriting_scenario(args.html, args.scenario, "--html file")
        _load_plotting_library()
        from coop_drake.app.output.figures import write_plots
        from coop_drake.app.output.reporting import write_summary
        from coop_drake.app.preflight import preflight_entries, require_preflight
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
        duration = scenario.run_duration(args.duration)

        preflight = preflight_entries(reason="--no-check")
        joint_limits: list = []  # the built simulation's (for the limits the run reached)
        run_started: list = []  # one entry once the run starts

        def before_run(s) -> None:
            """Refuses the run when its pre-flight replay exceeds a joint limit (PreflightRefused) or
            its outputs would not fit; removes the previous run's outputs."""
            joint_limits[:] = s.joint_limits
            csv_bytes = CSV_BYTES_PER_VALUE * estimated_log_bytes(s, duration) // 8 if args.csv else 0
            check_free_space(out, 2 * estimated_log_bytes(s, duration) + PLOTS_BYTES + csv_bytes)
            if not args.no_check:
                report, seconds = require_preflight(s, duration)
                preflight.update(preflight_entries(report, seconds))
                for message in report.warnings:  # only σ_min warnings are left: a limit refuses the run
                    print(f"coop-drake simulate: pre-flight warning: {message}", file=sys.stderr)
            for name in SIMULATE_FILES + tuple(FIGURES):
                (out / name).unlink(missing_ok=True)
            run_started.append(True)  # the run (and its stream) starts right after this

        print(f"simulating {scenario.name} for {duration:g} s (k = {scenario.num_arms} arms)")
        progress = None if args.quiet else _ProgressBar()
        run_options: dict[str, Any] = {"stream": stream}  # run_simulation's (or record_replay's) keywords
        if args.stop_at_speed_limit:
            run_options["max_speed_ratio"] = 1.0
        saved = False  # log.npz written (it comes first: a second Ctrl-C during the plots leaves it readable)
        try:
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
                    assert sim is not None  # built above when not replaying
                    before_run(sim)
                    log = run_simulation(sim, duration, progress=progress, **run_options)
            except PreflightRefused as e:
                print(f"coop-drake simulate: {e} (--no-check runs it anyway)", file=sys.stderr)
                return exit_codes.REFUSED
            finally:
                if progress is not None:
                    progress.end_line()
                report_compile_time()  # the kernels' compile, if any: one line, apart from the run's time
        except KeyboardInterrupt as e:  # a second stop signal as the run ended, before it returned its log
            if not run_started:
                raise
            return _interrupted_at_run_end(e, stream)
        try:  # a stop signal from the end of the run on is deferred, and checked between the files
            _stop_if_signalled()
            log.save_npz(out / "log.npz")
            saved = True
            _stop_if_signalled()
            at_limit = joints_at_position_limit(log, joint_limits)
            summary = write_summary(log, out / "summary.json", {**preflight, "joints_at_position_limit": at_limit})
            _stop_if_signalled()
            plots = write_plots(log, out, lam=scenario.controller.weighting.lam)
            _stop_if_signalled()
            if args.csv:  # the tidy table (coop_drake.app.output.log_table)
                from coop_drake.app.output.log_table import write_csv

                write_csv(log, out / "log.csv")
                _stop_if_signalled()
        except OutputError as e:
            raise OutputError(f"{e}; the run's streamed log {stream} is kept (coop_drake.load_log reads it)") from e
        except KeyboardInterrupt as e:  # a (second) stop signal while the outputs were written
            hold_stop_signals()  # a third one may not replace the line below
            first = (log.interrupt_signal if log.interrupted else None) or str(e) or "SIGINT"
            where = (f"the log up to t = {log.last_sample_time:.4f} s is in {out / 'log.npz'} (coop-drake plot {out} "
                     "redraws the figures)" if saved else f"the run's streamed log up to t = {log.last_sample_time:.4f}"
                     f" s is kept in {stream} (coop_drake.load_log and coop-drake plot read it)")
            print(f"{_fresh_line()}coop-drake simulate: interrupted ({str(e) or 'SIGINT'}) while writing the outputs; "
                  f"{where}", file=sys.stderr)
            return exit_codes.interrupted(_signal_number(first))
        if log.interrupted:
            hold_stop_signals()  # the outputs are written: a late signal may not replace the last line
        shutil.rmtree(stream, ignore_errors=True)  # log.npz holds it all now
        if log.interrupted:
            print(f"coop-drake simulate: run {log.status}; the log up to then is in {out / 'log.npz'} "
                  f"(summary.json and {len(plots)} plots beside it)", file=sys.stderr)
            return exit_codes.interrupted(_signal_number(log.interrupt_signal))
        print(json.dumps({k: summary[k] for k in summary if not isinstance(summary[k], (dict, list))}, indent=1))
        reached = limits_reached(summary, joint_limits)
        if reached:
            why = "the pre-flight replay was skipped: --no-check" if args.no_check else "the pre-flight replay passed"
            print(f"coop-drake simulate: warning: the run reached joint limits ({why}): {reached}; see summary.json",
                  file=sys.stderr)
        print(f"wrote {out / 'log.npz'}, {out / 'summary.json'} and {len(plots)} plots in {out}")
        if replay and args.meshcat:
            resume_stop_signals()  # Ctrl-C at the prompt ends the command
            try:
                input(f"Meshcat replay at {meshcat.web_url()} — press Enter to quit ")
            except EOFError:
                pass
        if log.status != "completed":
            print(f"coop-drake simulate: run {log.status}", file=sys.stderr)
            return exit_codes.STOPPED
        return exit_codes.COMPLETED


#: How close (rad or m) a joint comes to a position limit to count as at it (the plant's limits are
#: soft constraints: a joint driven into one stops at it, or slightly beyond).
POSITION_LIMIT_TOLERANCE = 1e-3


def joints_at_position_limit(log, joint_limits) -> list[str]:
    """The joints (``arm/joint``) whose logged position came within :data:`POSITION_LIMIT_TOLERANCE`
    of a position limit of their model (the log's ``arm_state`` is [q; q̇], stacked)."""
    import numpy as np

    n = len(joint_limits)
    if not n or "arm_state" not in log.signals or log["arm_state"].values.shape[1] != 2 * n:
        return []
    lower = np.array([lim.position_lower for lim in joint_limits]) + POSITION_LIMIT_TOLERANCE
    upper = np.array([lim.position_upper for lim in joint_limits]) - POSITION_LIMIT_TOLERANCE
    hit = np.zeros(n, dtype=bool)
    for _, values in log["arm_state"].blocks():
        q = values[:, :n]
        hit |= ((q <= lower) | (q >= upper)).any(axis=0)
    return [lim.name for lim, h in zip(joint_limits, hit) if h]


def limits_reached(summary: dict, joint_limits) -> str:
    """One phrase naming the joint limits a run reached (summary.json's entries), '' if none:
    position limits, velocity limits (the peak ratio), effort limits (the commands saturated)."""
    parts = []
    if summary.get("joints_at_position_limit"):
        parts.append(f"position limit of {', '.join(summary['joints_at_position_limit'])}")
    if summary.get("joints_over_velocity_limit"):
        parts.append(f"velocity limit of {', '.join(summary['joints_over_velocity_limit'])} (peak "
                     f"{summary.get('max_joint_speed_ratio', float('nan')):.3g} × the limit, "
                     f"{summary.get('max_joint_speed_ratio_joint', '?')})")
    saturated = [lim.name for lim, f in zip(joint_limits, summary.get("torque_saturation_fraction_per_joint", []))
                 if f > 0]
    if saturated:
        parts.append(f"effort limit of {', '.join(saturated)} (commands saturated in "
                     f"{100 * summary.get('torque_saturation_fraction', 0.0):.3g} % of the samples)")
    return "; ".join(parts)


def _stop_if_signalled() -> None:
    """Raises KeyboardInterrupt if a stop signal came (deferred) since the run ended."""
    from coop_drake.app.interrupts import pending_stop_signal

    name = pending_stop_signal()
    if name is not None:
        raise KeyboardInterrupt(name)


def _interrupted_at_run_end(error: KeyboardInterrupt, stream) -> int:
    """A stop signal that ended the command as its run ended (the run's log not returned yet): one line
    naming the streamed log, if the run had started one; else the signal as any other (raised again)."""
    from coop_drake.app.interrupts import hold_stop_signals
    from coop_drake.app.output.log import load_log

    hold_stop_signals()  # a third signal may not replace the line below
    try:
        log = load_log(stream)
    except Exception:  # no stream (the run had not started) or none readable: reported as any interruption
        raise error from None
    signal_name = (log.interrupt_signal if log.interrupted else None) or str(error) or "SIGINT"
    print(f"{_fresh_line()}coop-drake simulate: interrupted ({str(error) or 'SIGINT'}) as the run ended; the run's "
          f"streamed log up to t = {log.last_sample_time:.4f} s is kept in {stream} (coop_drake.load_log and "
          "coop-drake plot read it)", file=sys.stderr)
    return exit_codes.interrupted(_signal_number(signal_name))


def _signal_number(name: str) -> int:
    import signal

    return int(signal.Signals[name]) if name in signal.Signals.__members__ else int(signal.SIGINT)


def _fresh_line() -> str:
    """A newline on a terminal (a progress bar may be on the current line), else nothing."""
    return "\n" if getattr(sys.stderr, "isatty", lambda: False)() else ""


def _cmd_plot(args) -> int:
    from coop_drake.app.output.figures import missing_figures
    from coop_drake.app.output.log_checks import LogError
    from coop_drake.app.output.redraw import redraw_plots

    try:
        log, paths = redraw_plots(args.run_dir, args.output, csv=args.csv)
    except (FileNotFoundError, LogError) as e:
        print(f"coop-drake plot: {e}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    if not log.num_samples:
        print(f"coop-drake plot: {args.run_dir}: the log of {log.scenario_name!r} holds no sample yet ({log.status}): "
              "no figure drawn", file=sys.stderr)
        return exit_codes.COMPLETED
    skipped = missing_figures(log)
    not_drawn = "".join(f"; not drawn: {name} (the log has no {', '.join(signals)})"
                        for name, signals in skipped.items())
    print(f"{log.scenario_name}: {log.num_samples} samples to t = {log.last_sample_time:.4f} s ({log.status}); "
          f"wrote {len(paths)} file(s) in {paths[0].parent if paths else args.output or args.run_dir}{not_drawn}")
    return exit_codes.COMPLETED
