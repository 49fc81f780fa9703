"""Gain tuning: Optuna's TPE sampler over a spec's ``tune.parameters``, trials on the sweep engine.

:func:`run_tune` minimises (or maximises) one summary.json metric subject to the
spec's constraints (Optuna's constrained TPE: a trial is feasible when every
constraint value is <= 0):

* ``completed``: 0 if the run completed, 1 if it stopped, timed out or failed;
* ``no_torque_saturation``: ``torque_saturation_fraction`` (0: never saturated);
* ``below: {metric: bound}``: ``metric - bound``.

As many trials as the engine has worker threads are in flight at once (ask and tell).
The study lives in the output folder (``study.journal``, Optuna's journal file: each
change appended, so a killed tune loses only the trials in flight); running the same
command again loads it and runs the trials still missing up to ``--trials`` (a trial
left running by a killed tune is marked failed). Every evaluated trial is also a row
of the results table (same key, so an already evaluated scenario is not run again).
The best feasible trial's scenario is written to ``best_scenario.yaml``.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

try:  # the extra coop_drake[sweep]; without it this module still imports (its API is documented)
    import distributed
    import optuna
    import optuna.storages.journal  # JournalFileBackend (imported by optuna.storages too)
except ImportError:  # pragma: no cover - exercised where the extra is not installed
    distributed = optuna = None  # type: ignore[assignment, unused-ignore]  # the optional extra's modules: None when absent (the ignore is unused where the extra is absent: its names are Any then)

from coop_drake.app.output.files import atomic_write, atomic_write_text
from coop_drake.app.sweeps.engine import Interrupts, ProgressBar, TrialEngine
from coop_drake.app.sweeps.spec import SweepSpec, TuneSettings
from coop_drake.errors import SweepError

__all__ = ["run_tune", "open_study", "constraint_values", "STUDY_FILE", "BEST_SCENARIO_FILE", "suggest"]

STUDY_FILE = "study.journal"
BEST_SCENARIO_FILE = "best_scenario.yaml"
_CONSTRAINTS_ATTR = "constraints"


def constraint_values(settings: TuneSettings, row: dict) -> list[float]:
    """The constraint values (<= 0: satisfied) of a finished trial's results row."""
    values = []
    if settings.completed:
        values.append(0.0 if row["status"] == "completed" else 1.0)
    if settings.no_torque_saturation:
        saturation = _number(row.get("torque_saturation_fraction", 1.0))
        values.append(saturation if math.isfinite(saturation) else 1.0)
    for metric, bound in settings.below.items():
        value = _number(row.get(metric))
        values.append(value - bound if math.isfinite(value) else 1.0)
    return values


def _constraints(trial) -> list[float]:
    return trial.user_attrs.get(_CONSTRAINTS_ATTR, [1.0])


def suggest(trial, settings: TuneSettings) -> dict:
    """Optuna's values for the spec's parameters (FieldPath -> value)."""
    values = {}
    for p in settings.parameters:
        name = str(p.path)
        if p.choices is not None:
            values[p.path] = trial.suggest_categorical(name, p.choices)
        elif p.path.leaf is int:
            values[p.path] = trial.suggest_int(name, int(p.low), int(p.high), log=p.log)
        else:
            values[p.path] = trial.suggest_float(name, p.low, p.high, log=p.log)
    return values


def _feasible(trial) -> bool:
    return trial.state == optuna.trial.TrialState.COMPLETE and all(c <= 0 for c in _constraints(trial))


def _number(value) -> float:
    """A results-row value as a float (NaN when it is none or not a number)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _cut_last_line(journal: Path) -> str | None:
    """Drops a last line that was cut short (a tune killed while Optuna appended it); says so."""
    data = journal.read_bytes() if journal.is_file() else b""
    if not data or data.endswith(b"\n"):
        return None
    with atomic_write(journal, "wb") as f:
        f.write(data[:data.rfind(b"\n") + 1])
    return f"{journal}: its last line was cut short (a tune killed while it was written): dropped"


def open_study(spec: SweepSpec, output):
    """``(study, notice)``: the study of ``spec`` in ``output/study.journal``, created or
    loaded (a trial left running by a killed tune is marked failed; a last line cut short
    is dropped, which ``notice`` says, else None).

    Raises:
        SweepError: the journal cannot be read (how to start again is said).
    """
    assert spec.tune is not None  # the caller checked it
    journal = Path(output) / STUDY_FILE
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        notice = _cut_last_line(journal)
        return _open_study(spec, spec.tune, journal), notice
    except Exception as e:  # Optuna's journal reader raises whatever its damaged input makes of it
        reason = str(e).splitlines()[0] if str(e) else ""
        raise SweepError(f"{journal}: not a readable Optuna journal ({type(e).__name__}: {reason}); move it away "
                         "to start a new study (scenarios already in results.parquet are not run again)") from None


def _open_study(spec: SweepSpec, settings: TuneSettings, journal: Path):
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(journal)))
    # A resumed study's sampler starts from another seed (the spec's + the trials so far):
    # with the same one it would draw its first random points again.
    previous = [s for s in optuna.get_all_study_summaries(storage) if s.study_name == spec.name]
    start = previous[0].n_trials if previous else 0
    with warnings.catch_warnings():
        # Optuna 5 deprecates constraints_func for Trial.set_constraint, which Optuna 4 (allowed
        # by the extra) does not have: the warning is about this call, not the user's input.
        warnings.filterwarnings("ignore", message=r".*constraints_func", category=FutureWarning)
        warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(seed=(settings.seed + start) % 2**32, constraints_func=_constraints)
    study = optuna.create_study(study_name=spec.name, storage=storage, sampler=sampler,
                                direction=settings.direction, load_if_exists=True)
    for stale in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(stale.number, state=optuna.trial.TrialState.FAIL)  # left by a killed tune
    return study


def run_tune(spec: SweepSpec, output, client, n_trials: int, progress: bool = True, table=None, study=None) -> dict:
    """Runs (or resumes) the study of ``spec`` until it has ``n_trials`` finished trials.

    Returns:
        ``{"trials": finished, "feasible": count, "best": {"trial", "value", "params"} or None,
        "best_scenario": path or None}``.

    Raises:
        SweepError: the spec has no ``tune:`` section, or its metric is not a scalar
            summary metric of a completed trial.
    """
    settings = spec.tune
    if settings is None:
        raise SweepError(f"{spec.source}: no 'tune:' section (metric, parameters, constraints)")
    output = Path(output)
    study = open_study(spec, output)[0] if study is None else study
    engine = TrialEngine(client, output, spec.timeout_s, spec.outputs, table=table)
    slots = max(1, sum(client.nthreads().values()))
    finished = len(study.get_trials(deepcopy=False))
    in_flight: dict = {}
    queue = distributed.as_completed(loop=client.loop)
    bar = ProgressBar(n_trials, finished, progress, "tune")

    def ask() -> None:
        nonlocal finished
        trial = study.ask()
        values = suggest(trial, settings)
        made, problem = spec.make_trial(trial.number, values, spec.seeds[0] if spec.seeds else None)
        if made is None:
            trial.set_user_attr("error", problem)
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
            finished += 1
            bar.update(f"trial {trial.number}: invalid")
            return
        trial.set_user_attr("key", made.key)
        if made.key in engine.table.by_key:  # evaluated before: no need to run it again
            tell(trial, made, engine.table.by_key[made.key])
            return
        future = engine.submit(made)
        in_flight[future] = (trial, made)
        queue.add(future)

    def tell(trial, made, row) -> None:
        nonlocal finished
        value = _number(row.get(settings.metric))
        trial.set_user_attr(_CONSTRAINTS_ATTR, constraint_values(settings, row))
        trial.set_user_attr("status", row["status"])
        if not math.isfinite(value):
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
        else:
            study.tell(trial, float(value))
        finished += 1
        bar.update(f"trial {trial.number}: {row['status']}")

    interrupts = Interrupts()
    try:
        interrupts.__enter__()
        while finished + len(in_flight) < n_trials and len(in_flight) < slots:
            ask()
        while in_flight:
            future = interrupts.next_finished(queue)
            trial, made = in_flight.pop(future)
            row = engine.record(made, engine.answer(future), {"optuna_trial": trial.number})
            tell(trial, made, row)
            while finished + len(in_flight) < n_trials and len(in_flight) < slots:
                ask()
    except BaseException:  # interrupted (KeyboardInterrupt from a signal): every recorded trial in the table
        engine.table.merge()
        engine.table.write()
        raise
    finally:
        interrupts.__exit__(None, None, None)
        bar.close()
    return _best(spec, study, output)


def _best(spec: SweepSpec, study, output: Path) -> dict:
    """The best feasible trial; its scenario written to :data:`BEST_SCENARIO_FILE`."""
    trials = study.get_trials(deepcopy=False)
    feasible = [t for t in trials if _feasible(t)]
    result: dict[str, Any] = {"trials": len(trials), "feasible": len(feasible), "best": None, "best_scenario": None}
    if not feasible:
        return result
    assert spec.tune is not None  # tune() checked it
    sign = 1.0 if spec.tune.direction == "minimize" else -1.0
    best = min(feasible, key=lambda t: (sign * t.value, t.number))
    values = {p.path: best.params[str(p.path)] for p in spec.tune.parameters}
    text = spec.resolve(values, spec.seeds[0] if spec.seeds else None)
    header = (f"# best trial {best.number} of the study {spec.name!r} ({spec.source}):\n"
              f"# {spec.tune.metric} = {best.value!r} ({spec.tune.direction}), parameters "
              f"{json.dumps(best.params)}\n")
    path = output / BEST_SCENARIO_FILE
    atomic_write_text(path, header + text)
    result.update(best={"trial": best.number, "value": best.value, "params": best.params}, best_scenario=str(path))
    return result
