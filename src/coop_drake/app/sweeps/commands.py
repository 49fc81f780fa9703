"""The ``coop-drake sweep`` and ``coop-drake tune`` subcommands (registered by
:func:`add_parsers` from :func:`coop_drake.app.cli.build_parser`).

Exit statuses (:mod:`coop_drake.app.exit_codes`): 0 every trial recorded (whatever
its status: a stopped or timed-out trial is a result), 1 bad input (the spec, a
trial's scenario, an unreachable scheduler, the optional dependencies missing), 3 an
output error, 128 + the signal when interrupted (the trials finished until then are
in the table; the same command resumes).
"""

from __future__ import annotations

import collections
import importlib.util
import json
import sys
from pathlib import Path

from coop_drake.app import exit_codes
from coop_drake.app.sweeps.spec_checks import DEFAULT_MAX_TRIALS

__all__ = ["add_parsers", "SWEEP_EXTRA_MODULES", "missing_sweep_modules"]

#: The modules of the optional extra ``coop_drake[sweep]``.
SWEEP_EXTRA_MODULES = ("dask", "distributed", "pandas", "pyarrow", "tqdm", "optuna")


def missing_sweep_modules() -> list[str]:
    """The modules of the ``sweep`` extra that are not installed."""
    return [m for m in SWEEP_EXTRA_MODULES if importlib.util.find_spec(m) is None]


def _fail(command: str, message: str) -> int:
    print(f"coop-drake {command}: {message}", file=sys.stderr)
    return exit_codes.BAD_INPUT


def _scheduler_problem(address: str) -> str | None:
    """What is wrong with a ``--scheduler`` address (None: nothing seen before connecting)."""
    example = "an address like tcp://host:8786"
    if not address.strip():
        return f"--scheduler must be {example}, got an empty string"
    if "://" in address:
        scheme = address.split("://", 1)[0]
        try:
            from distributed.comm.registry import backends
        except ImportError:  # pragma: no cover - the extra missing: said later
            return None
        if scheme not in backends:
            return (f"--scheduler {address!r}: Dask has no protocol {scheme!r} (it has {', '.join(sorted(backends))}); "
                    f"give {example}")
    return None


def _check_options(command: str, args) -> str | None:
    """What is wrong with the engine options (None: nothing), before the spec is read."""
    from coop_drake.app.sweeps.engine import available_cores

    if args.max_trials < 1:
        return f"--max-trials must be >= 1, got {args.max_trials}"
    if args.scheduler is not None:
        problem = _scheduler_problem(args.scheduler)
        if problem is not None:
            return problem
    if args.workers is not None:
        cores = available_cores()
        if args.scheduler:
            return ("--workers sets the size of the local cluster; with --scheduler the cluster's own workers run "
                    "the trials (start them with `dask worker ADDRESS --nthreads 1`)")
        if args.workers < 1:
            return f"--workers must be >= 1, got {args.workers}"
        if args.workers > cores:
            return (f"--workers {args.workers}: this machine lets the command run on {cores} core"
                    f"{'s' if cores != 1 else ''}, and a trial keeps one busy; give at most {cores}")
    if not args.connect_timeout > 0 or args.connect_timeout > 3600:
        return f"--connect-timeout must be in (0, 3600] s, got {args.connect_timeout:g}"
    if command == "tune" and not 1 <= args.trials <= args.max_trials:
        return (f"--trials must be >= 1, got {args.trials}" if args.trials < 1 else
                f"--trials {args.trials:,} is more than --max-trials {args.max_trials:,}; raise --max-trials if the "
                "machine can run that many")
    return None


def _prepare(command: str, args):
    """(spec, trials or None, exit status or None): the options and the spec and its trials
    valid (checked first: that needs no optional dependency), then the extra present."""
    from coop_drake.app.sweeps.spec import load_spec
    from coop_drake.errors import SweepError

    problem = _check_options(command, args)
    if problem is not None:
        return None, None, _fail(command, problem)
    try:
        spec = load_spec(args.spec, max_trials=args.max_trials)
        if command == "sweep":
            trials = spec.trials(progress=not args.quiet)
        else:
            if spec.tune is None:
                raise SweepError(f"{spec.source}: no 'tune:' section (metric, parameters, constraints)")
            spec.check_tune()
            trials = None
    except (SweepError, FileNotFoundError) as e:
        return None, None, _fail(command, str(e))
    missing = missing_sweep_modules()
    if missing and not getattr(args, "dry_run", False):
        return None, None, _fail(command, f"needs the optional dependencies {', '.join(missing)}: "
                                          "pip install 'coop_drake[sweep]'")
    if args.output is None:
        args.output = str(Path("out") / ("sweeps" if command == "sweep" else "tune") / spec.name)
    return spec, trials, None


def _check_metrics(command: str, spec, names: dict) -> int | None:
    """Each of ``names`` (where -> metric name) is a numeric metric of a trial's summary
    (from a short run of the base scenario, :func:`~coop_drake.app.sweeps.trial.metric_names`);
    an exit status when one is not."""
    from coop_drake.app.sweeps.trial import check_metric_names
    from coop_drake.errors import SweepError

    try:
        check_metric_names(spec, names)
    except SweepError as e:
        return _fail(command, str(e))
    return None


def _say(command: str, notice: str | None) -> None:
    if notice:
        print(f"coop-drake {command}: {notice}", file=sys.stderr)


def _client(args, jobs: int):
    """The Dask client; a local cluster of no more workers than ``jobs`` (trials to run)."""
    from coop_drake.app.sweeps.engine import available_cores, dask_client

    workers = None if args.scheduler else max(1, min(args.workers or available_cores(), jobs))
    return dask_client(args.scheduler, workers, connect_timeout=args.connect_timeout)


def _where(args, jobs: int) -> str:
    from coop_drake.app.sweeps.engine import available_cores

    if args.scheduler:
        return args.scheduler
    n = max(1, min(args.workers or available_cores(), jobs))
    return f"a local cluster of {n} worker{'s' if n != 1 else ''}"


def _cmd_sweep(args) -> int:
    spec, trials, status = _prepare("sweep", args)
    if status is not None:
        return status
    from coop_drake.app.output.files import prepare_output_folder
    from coop_drake.app.sweeps import engine as eng
    from coop_drake.errors import SweepError

    if args.dry_run:
        axes = ", ".join(str(a.path) for a in spec.axes) or "no axis"
        print(f"{spec.source}: {len(trials)} valid trials over {axes}")
        return exit_codes.COMPLETED
    if args.plot:
        from coop_drake.app.sweeps.plots import DEFAULT_METRIC

        status = _check_metrics("sweep", spec, {f"{spec.source}: plot.metric": spec.plot.get("metric",
                                                                                             DEFAULT_METRIC)})
        if status is not None:
            return status
    out = Path(args.output)
    with prepare_output_folder(out, files=(eng.RESULTS_PARQUET, eng.RESULTS_CSV, eng.SPEC_COPY),
                               folders=(eng.TRIALS_FOLDER,)):
        try:
            eng.claim_output(out, "sweep", spec.source, _spec_text(spec))
        except SweepError as e:
            return _fail("sweep", str(e))
        table = eng.ResultsTable(out)
        _say("sweep", table.notice)
        todo = sum(t.key not in table.by_key for t in trials)
        print(f"sweep {spec.name}: {len(trials)} trials, {len(trials) - todo} already recorded in {out}, "
              f"running {todo}{f' on {_where(args, todo)}' if todo else ''}", flush=True)
        try:
            if todo:
                with _client(args, todo) as client:
                    engine = eng.TrialEngine(client, out, spec.timeout_s, spec.outputs, table=table)
                    rows = engine.run(trials, progress=not args.quiet)
            else:
                engine = eng.TrialEngine(None, out, spec.timeout_s, spec.outputs, table=table)
                rows = engine.run(trials, progress=False)
        except SweepError as e:
            return _fail("sweep", str(e))
        counts = collections.Counter(str(r["status"]).split(":")[0] for r in rows)
        parquet, csv = table.files
        print(f"{len(rows)} trials recorded ({', '.join(f'{n} {k}' for k, n in sorted(counts.items()))}): "
              f"{parquet}, {csv}, per-trial files in {out / eng.TRIALS_FOLDER}")
        if args.plot:
            from coop_drake.app.sweeps.plots import write_sweep_plots

            try:
                written = write_sweep_plots(engine.table.frame(), [str(a.path) for a in spec.axes], out, spec.plot)
            except SweepError as e:
                return _fail("sweep", f"--plot: {e}")
            print("wrote " + ", ".join(str(p) for p in written))
    return exit_codes.COMPLETED


def _spec_text(spec) -> str:
    """The spec file's text (it was read as UTF-8 when loaded)."""
    return Path(spec.source).read_text(encoding="utf-8")


def _cmd_tune(args) -> int:
    spec, _, status = _prepare("tune", args)
    if status is not None:
        return status
    from coop_drake.app.output.files import prepare_output_folder
    from coop_drake.app.sweeps import engine as eng
    from coop_drake.app.sweeps.tune import STUDY_FILE, open_study, run_tune
    from coop_drake.errors import SweepError

    where = f"{spec.source}: tune"
    names = {f"{where}.metric": spec.tune.metric}
    names.update({f"{where}.constraints.below": name for name in spec.tune.below})
    status = _check_metrics("tune", spec, names)
    if status is not None:
        return status
    out = Path(args.output)
    with prepare_output_folder(out, files=(eng.RESULTS_PARQUET, eng.RESULTS_CSV, eng.SPEC_COPY, STUDY_FILE),
                               folders=(eng.TRIALS_FOLDER,)):
        try:
            eng.claim_output(out, "tune", spec.source, _spec_text(spec))
        except SweepError as e:
            return _fail("tune", str(e))
        try:
            study, notice = open_study(spec, out)
        except SweepError as e:
            return _fail("tune", str(e))
        _say("tune", notice)
        table = eng.ResultsTable(out)
        _say("tune", table.notice)
        print(f"tune {spec.name}: {args.trials} trials, {spec.tune.direction} {spec.tune.metric}; study in {out}",
              flush=True)
        try:
            with _client(args, args.trials) as client:
                result = run_tune(spec, out, client, args.trials, progress=not args.quiet, table=table, study=study)
        except SweepError as e:
            return _fail("tune", str(e))
    print(json.dumps(result, indent=1))
    if result["best_scenario"]:
        print(f"best scenario: {result['best_scenario']}")
    else:
        print("coop-drake tune: no trial met the constraints; the study is kept for more trials", file=sys.stderr)
    return exit_codes.COMPLETED


def _engine_options(p) -> None:
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default and most: the cores the command may "
                        "run on; never more than the trials to run)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask scheduler (e.g. tcp://host:8786) instead of a local cluster")
    p.add_argument("--connect-timeout", type=float, default=5.0, metavar="S",
                   help="seconds to wait for --scheduler to answer (default 5)")
    p.add_argument("--max-trials", type=int, default=DEFAULT_MAX_TRIALS, metavar="N",
                   help=f"refuse a spec (or --trials) of more trials than N, counted before any is made "
                        f"(default {DEFAULT_MAX_TRIALS:,}: what a 2-core machine checks in minutes and runs in hours)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_parsers(sub) -> None:
    """Adds the ``sweep`` and ``tune`` subparsers to ``coop-drake``'s subparsers."""
    p = sub.add_parser("sweep", help="run a parameter sweep on Dask; results.parquet/.csv, resumable "
                                     "(needs the extra coop_drake[sweep])")
    p.add_argument("spec", help="sweep spec: a YAML path or a shipped spec name (gain_grid, robustness)")
    p.add_argument("--output", default=None, help="output folder (default: out/sweeps/SPEC)")
    p.add_argument("--plot", action="store_true", help="also write a heat map and a scatter of the results")
    p.add_argument("--dry-run", action="store_true", help="check the spec and every trial's scenario; run nothing")
    _engine_options(p)
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("tune", help="tune gains with Optuna (TPE, constraints) on Dask; resumable study, best "
                                    "scenario as YAML (needs the extra coop_drake[sweep])")
    p.add_argument("spec", help="spec with a 'tune:' section: a YAML path or a shipped spec name")
    p.add_argument("--trials", type=int, default=20, help="finished trials the study should have (default 20)")
    p.add_argument("--output", default=None, help="output folder (default: out/tune/SPEC)")
    _engine_options(p)
    p.set_defaults(func=_cmd_tune)
