"""The ``identify`` subcommand of ``coop-drake``: the load's mass and inertia estimated from a
run's log (:mod:`coop_drake.app.identify`; the math in
:mod:`coop_drake.dynamics.load_identification`)."""

from __future__ import annotations

import math
import sys

from coop_drake.app import exit_codes

#: The residual plot's file name, beside the log unless ``--plot`` says otherwise.
PLOT_NAME = "identification.png"


def add_parsers(subparsers) -> None:
    """Adds ``identify`` to ``subparsers`` with its handler."""
    p = subparsers.add_parser(
        "identify",
        help="estimate the load's mass and inertia from a run's log (filtered weighted least squares, "
             "standard errors, excitation, residual plot)")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a simulate output folder, a log.npz or a log.stream folder")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--scenario", default=None, metavar="NAME_OR_PATH",
                   help="the run's scenario, for its grasp offsets and gravity (default: the shipped scenario the "
                        "log names)")
    p.add_argument("--wrench", choices=("measured", "object"), default="measured",
                   help="measured: F_o = G F_e from the logged wrist wrenches (measured_wrenches, with any sensor "
                        "fault; default); object: the logged object_wrench (a simulation's: the true sensors')")
    p.add_argument("--gravity", type=float, nargs=3, default=None, metavar=("GX", "GY", "GZ"),
                   help="the gravity vector in m/s² (default: the scenario's)")
    p.add_argument("--lambda", dest="lam", type=float, default=None, metavar="PER_S",
                   help="bandwidth λ of the filter λ/(s + λ) both sides pass through, 1/s (default 20)")
    p.add_argument("--bias", action="store_true",
                   help="also estimate a constant bias of each wrist sensor (with --wrench object: a constant "
                        "offset of the wrench on the load)")
    p.add_argument("--change", action="store_true",
                   help="also look for one change of the load's mass (a payload picked up or dropped): its time, "
                        "each segment identified, the time the new mass took to be re-identified within 5 %%")
    p.add_argument("--tools-in-wrench", choices=("auto", "yes", "no"), default="auto",
                   help="whether the wrist wrenches keep the tools' inertial forces, which the fit then removes "
                        "(auto: yes for coop-drake control's log, whose converter cannot remove them; no for a "
                        "simulation's)")
    p.add_argument("--start", type=float, default=None, metavar="S", help="use the samples from t = S s on")
    p.add_argument("--end", type=float, default=None, metavar="S", help="use the samples up to t = S s")
    p.add_argument("--plot", default=None, metavar="PATH",
                   help=f"the residual plot (default: {PLOT_NAME} beside the log)")
    p.add_argument("--no-plot", action="store_true", help="write no residual plot")
    p.set_defaults(func=_cmd_identify)


def _bad(message: str) -> int:
    print(f"coop-drake identify: {message}", file=sys.stderr)
    return exit_codes.BAD_INPUT


def _default_plot(run_dir: str):
    from pathlib import Path

    from coop_drake.app.output.log_stream import STREAM_FOLDER_NAME

    p = Path(run_dir)
    folder = p if p.is_dir() and p.name != STREAM_FOLDER_NAME else p.parent
    return folder / PLOT_NAME


def _cmd_identify(args) -> int:
    for name, value in (("--start", args.start), ("--end", args.end)):
        if value is not None and not math.isfinite(value):
            return _bad(f"{name} must be a finite time in s, got {value}")
    if args.start is not None and args.end is not None and args.end <= args.start:
        return _bad(f"--end {args.end:g} s must be after --start {args.start:g} s")
    if args.lam is not None and not (math.isfinite(args.lam) and 0 < args.lam <= 1e4):
        return _bad(f"--lambda must be a finite bandwidth in (0, 1e4] 1/s, got {args.lam}")
    if args.gravity is not None and not all(math.isfinite(g) for g in args.gravity):
        return _bad(f"--gravity must be 3 finite numbers (m/s²), got {args.gravity}")
    if args.plot is not None and args.no_plot:
        return _bad("--plot and --no-plot exclude each other")
    from coop_drake.app.identify import (
        DEFAULT_LAMBDA,
        check_memory,
        detect_change,
        dumps,
        identify_log,
        read_identify_input,
        residual_figure,
        result_dict,
        result_table,
    )
    from coop_drake.errors import ConfigurationError

    lam = DEFAULT_LAMBDA if args.lam is None else args.lam
    try:
        data = read_identify_input(args.run_dir, scenario=args.scenario, wrench=args.wrench, gravity=args.gravity,
                                   start=args.start, end=args.end, tools_in_wrench=args.tools_in_wrench)
        dt = float(data.times[-1] - data.times[0]) / max(data.times.size - 1, 1)
        if lam * dt > 10.0:
            raise ConfigurationError(f"--lambda {lam:g} 1/s is too fast for samples {dt:g} s apart (λ·Δt > 10)")
        check_memory(data, bias=args.bias)
        result = identify_log(data, lam=lam, bias=args.bias)
        change = detect_change(data, lam=lam, bias=args.bias) if args.change else None
    except (ConfigurationError, ValueError) as e:
        return _bad(str(e))
    plot = None
    if not args.no_plot:
        from coop_drake.app.output.files import check_output_file

        path = check_output_file(args.plot or _default_plot(args.run_dir), "residual plot")
        plot = str(residual_figure(data, result, path, lam=lam, bias=args.bias))
    d = result_dict(data, result, lam=lam, plot=plot, change=change)
    print(dumps(d) if args.json else result_table(d))
    return exit_codes.COMPLETED
