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

__all__ = ["add_parsers", "SWEEP_EXTRA_MODULES", "missing_sweep_modules"]

#: The modules of the optional extra ``coop_drake[sweep]``.
SWEEP_EXTRA_MODULES = ("dask", "distributed", "pandas", "pyarrow", "tqdm", "optuna")


def missing_sweep_modules() -> list[str]:
    """The modules of the ``sweep`` extra that are not installed."""
    return [m for m in SWEEP_EXTRA_MODULES if importlib.util.find_spec(m) is None]


def _fail(command: str, message: str) -> int:
    print(f"coop-drake {command}: {message}", file=sys.stderr)
    return exit_codes.BAD_INPUT


def _prepare(command: str, args):
    """(spec, trials or None, exit status or None): the spec and its trials valid (checked
    first: that needs no optional dependency), then the extra present."""
    from coop_drake.app.sweeps.spec import load_spec
    from coop_drake.errors import SweepError

    try:
        spec = load_spec(args.spec)
        trials = spec.trials() if command == "sweep" else None
    except (SweepError, FileNotFoundError) as e:
        return None, None, _fail(command, str(e))
    missing = missing_sweep_modules()
    if missing and not getattr(args, "dry_run", False):
        return None, None, _fail(command, f"needs the optional dependencies {', '.join(missing)}: "
                                          "pip install 'coop_drake[sweep]'")
    if args.workers is not None and args.workers < 1:
        return None, None, _fail(command, f"--workers must be >= 1, got {args.workers}")
    if args.output is None:
        args.output = str(Path("out") / ("sweeps" if command == "sweep" else "tune") / spec.name)
    return spec, trials, None


def _client(args):
    from coop_drake.app.sweeps.engine import dask_client

    return dask_client(args.scheduler, args.workers, connect_timeout=args.connect_timeout)


def _cmd_sweep(args) -> int:
    spec, trials, status = _prepare("sweep", args)
    if status is not None:
        return status
    from coop_drake.app.output.files import atomic_write_text, prepare_output_folder
    from coop_drake.app.sweeps.engine import ResultsTable, TrialEngine
    from coop_drake.errors import SweepError

    if args.dry_run:
        axes = ", ".join(str(a.path) for a in spec.axes) or "no axis"
        print(f"{spec.source}: {len(trials)} valid trials over {axes}")
        return exit_codes.COMPLETED
    out = Path(args.output)
    with prepare_output_folder(out):
        atomic_write_text(out / "spec.yaml", Path(spec.source).read_text(encoding="utf-8"))
        todo = sum(t.key not in ResultsTable(out).by_key for t in trials)
        where = args.scheduler or f"a local cluster of {args.workers or 'one worker per core'}"
        print(f"sweep {spec.name}: {len(trials)} trials, {len(trials) - todo} already recorded in {out}, "
              f"running {todo} on {where}")
        try:
            with _client(args) as client:
                engine = TrialEngine(client, out, spec.timeout_s, spec.outputs)
                rows = engine.run(trials, progress=not args.quiet)
        except SweepError as e:
            return _fail("sweep", str(e))
        counts = collections.Counter(str(r["status"]).split(":")[0] for r in rows)
        print(f"{len(rows)} trials recorded ({', '.join(f'{n} {k}' for k, n in sorted(counts.items()))}): "
              f"{out / 'results.parquet'}, {out / 'results.csv'}, per-trial files in {out / 'trials'}")
        if args.plot:
            from coop_drake.app.sweeps.plots import write_sweep_plots

            try:
                written = write_sweep_plots(engine.table.frame(), [str(a.path) for a in spec.axes], out, spec.plot)
            except SweepError as e:
                return _fail("sweep", f"--plot: {e}")
            print("wrote " + ", ".join(str(p) for p in written))
    return exit_codes.COMPLETED


def _cmd_tune(args) -> int:
    spec, _, status = _prepare("tune", args)
    if status is not None:
        return status
    if args.trials < 1:
        return _fail("tune", f"--trials must be >= 1, got {args.trials}")
    if spec.tune is None:
        return _fail("tune", f"{spec.source}: no 'tune:' section (metric, parameters, constraints)")
    from coop_drake.app.output.files import prepare_output_folder
    from coop_drake.app.sweeps.tune import run_tune
    from coop_drake.errors import SweepError

    out = Path(args.output)
    with prepare_output_folder(out):
        print(f"tune {spec.name}: {args.trials} trials, {spec.tune.direction} {spec.tune.metric}; study in {out}")
        try:
            with _client(args) as client:
                result = run_tune(spec, out, client, args.trials, progress=not args.quiet)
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
                   help="worker processes of the local cluster (default: the number of cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask scheduler (e.g. tcp://host:8786) instead of a local cluster")
    p.add_argument("--connect-timeout", type=float, default=5.0, metavar="S",
                   help="seconds to wait for --scheduler to answer (default 5)")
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
