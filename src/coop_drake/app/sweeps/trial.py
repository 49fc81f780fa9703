"""One sweep trial: a pure function of its resolved scenario (and through it, its seed).

:func:`run_trial` parses the trial's scenario YAML with the library's own loader
(:func:`~coop_drake.config.scenario.scenario_from_yaml`), builds the closed loop
(:func:`~coop_drake.app.simulation.build_simulation`) in the process that calls it,
checks it with the pre-flight replay of ``coop-drake simulate``
(:func:`~coop_drake.app.preflight.require_preflight`: a trial whose desired load motion
exceeds a joint's position, speed or effort limit is not run; its status is
``refused by the pre-flight: trial N: …`` naming arm, joint, limit and time, and its
summary holds the ``preflight`` report), runs it (:func:`~coop_drake.app.simulation.run_simulation`, with its per-step
divergence checks) and summarises it (:func:`~coop_drake.app.output.reporting.summarize`).

The wall-clock budget is checked at every plant step by a simulator monitor
(:class:`WallClockBudget`): past it, the run ends at that step, keeps what it logged,
and the trial's status is ``timed out: ...``. A trial stuck inside one step (in C++)
is the business of the process that waits for it
(:class:`~coop_drake.app.sweeps.runner.TrialRunner` kills its runner process).
"""

from __future__ import annotations

import base64
import math
import tempfile
import time
from pathlib import Path

from coop_drake.errors import BudgetExceededError, PreflightRefused

__all__ = ["run_trial", "WallClockBudget", "TIMED_OUT", "COMPLETED", "REFUSED", "trial_status", "flat_metrics",
           "check_metric_names", "ROW_COLUMNS",
           "TIMING_METRICS"]

COMPLETED = "completed"
#: Start of the status of a trial that ran past its wall-clock budget.
TIMED_OUT = "timed out"
#: Start of the status of a trial the pre-flight refused (never run: a joint limit is exceeded).
REFUSED = "refused by the pre-flight"
#: The summary's timing figures: they differ from run to run, everything else is deterministic
#: (``compile_s``: the kernels' compile a run paid for, only after an install or upgrade).
TIMING_METRICS = ("wall_time_s", "real_time_factor", "compile_s", "preflight_cost_s")
_BUDGET_MESSAGE = "wall-clock budget"


class WallClockBudget:
    """A ``Simulator`` monitor that ends the run at the first step past ``deadline``
    (a ``time.perf_counter()`` value) by raising
    :class:`~coop_drake.errors.BudgetExceededError`, which
    :func:`~coop_drake.app.simulation.run_simulation` records as the run's stop (the log
    up to that step is kept). Not at ``Initialize()`` (t = 0), which runs outside the
    run's per-step error handling."""

    def __init__(self, budget_s: float, start: float | None = None):
        self.budget_s = float(budget_s)
        self.deadline = (time.perf_counter() if start is None else start) + self.budget_s

    def __call__(self, root_context):
        if time.perf_counter() > self.deadline and root_context.get_time() > 0:
            raise BudgetExceededError(f"{_BUDGET_MESSAGE} of {self.budget_s:g} s used up")
        return None


def trial_status(run_status: str) -> str:
    """The trial's status from the run's: ``completed``, ``stopped: <cause>`` or
    ``timed out: ...`` (the budget monitor's stop)."""
    prefix = f"stopped: {BudgetExceededError.__name__} "
    if run_status.startswith(prefix) and _BUDGET_MESSAGE in run_status:
        return f"{TIMED_OUT}: {run_status[len(prefix):]}"
    return run_status


def flat_metrics(summary: dict) -> dict:
    """The scalar metrics of a summary, nested keys joined with ``.`` (lists left out:
    they stay in the trial's summary.json)."""
    out = {}
    for key, value in summary.items():
        if isinstance(value, dict):
            out.update({f"{key}.{k}": v for k, v in flat_metrics(value).items()})
        elif isinstance(value, (bool, int, float)) and not isinstance(value, bool):
            out[key] = float(value)
    return out


def run_trial(request: dict) -> dict:
    """Runs one trial.

    Args:
        request: ``{"scenario_yaml": text, "timeout_s": budget, "outputs": [...],
            "label": for messages, "duration": optional, replaces the scenario's,
            "preflight": false skips the pre-flight (the warm-up run; default true)}``;
            ``outputs`` may hold ``log`` (log.npz) and ``plots`` (the PNGs of
            ``coop-drake simulate``).

    Returns:
        ``{"status", "summary" (summary.json's dict, None after an error before the run),
        "trial_wall_s" (build + run + summary), "files" ({name: base64 bytes})}``.
        ``status`` is ``completed``, ``stopped: <cause>``, ``timed out: ...``,
        ``refused by the pre-flight: ...`` or ``error: <message>`` (the scenario could not
        be built, e.g. an unreachable grasp).
    """
    from coop_drake.app.output.reporting import summarize
    from coop_drake.app.preflight import preflight_entries, require_preflight
    from coop_drake.app.simulation import build_simulation, run_simulation
    from coop_drake.config.scenario import scenario_from_yaml

    t0 = time.perf_counter()
    label = request.get("label", "trial")
    budget = float(request.get("timeout_s", math.inf))
    try:
        scenario = scenario_from_yaml(request["scenario_yaml"], label)
        sim = build_simulation(scenario)
    except (ValueError, RuntimeError, FileNotFoundError) as e:
        return {"status": f"error: {e}", "summary": None, "trial_wall_s": time.perf_counter() - t0, "files": {}}
    duration = float(request.get("duration", scenario.duration))
    preflight = preflight_entries(reason="not asked for (the warm-up run)")
    if request.get("preflight", True):
        try:
            preflight = preflight_entries(*require_preflight(sim, duration))
        except PreflightRefused as e:
            status = f"{REFUSED}: {label}: {str(e).removeprefix('pre-flight: ')}"
            summary = {"status": status, **(preflight_entries(e.report, e.seconds) if e.report is not None else
                                            {"preflight": {"ran": True, "refused": True, "error": str(e)}})}
            return {"status": status, "summary": summary, "trial_wall_s": time.perf_counter() - t0, "files": {}}
    simulator = sim.create_simulator()
    simulator.set_monitor(WallClockBudget(budget, start=t0))  # the budget counts the build too
    log = run_simulation(sim, duration, simulator=simulator, handle_signals=False)
    summary = summarize(log)
    summary["status"] = trial_status(log.status)
    summary.update(preflight)
    files = _trial_files(log, scenario, request.get("outputs", ()))
    return {"status": summary["status"], "summary": summary, "trial_wall_s": time.perf_counter() - t0,
            "files": files}


def _trial_files(log, scenario, outputs) -> dict:
    """The requested per-trial files as base64 text (they travel back to the sweep's process)."""
    if not outputs:
        return {}
    from coop_drake.app.output.figures import write_plots

    with tempfile.TemporaryDirectory(prefix="coop-drake-trial-") as folder:
        paths = []
        if "log" in outputs:
            log.save_npz(Path(folder) / "log.npz")
            paths.append(Path(folder) / "log.npz")
        if "plots" in outputs:
            paths += write_plots(log, folder, lam=scenario.controller.weighting.lam)
        return {p.name: base64.b64encode(p.read_bytes()).decode("ascii") for p in paths}


#: Columns of a results row besides the summary's metrics (``trial_wall_s`` is numeric).
ROW_COLUMNS = ("trial", "key", "seed", "status", "trial_wall_s", "optuna_trial")
#: Simulated time (s) of the run whose summary names the metrics (:func:`check_metric_names`).
PROBE_DURATION_S = 0.01


def _kinds(summary: dict, prefix: str = "") -> dict:
    """Every key of a summary (nested keys joined with ``.``) -> the kind of its value."""
    out = {}
    for key, value in summary.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_kinds(value, f"{name}."))
        elif isinstance(value, bool):
            out[name] = "a boolean"
        elif isinstance(value, (int, float)):
            out[name] = "a number"
        elif isinstance(value, str):
            out[name] = f"text, e.g. {value[:30]!r}"
        else:
            out[name] = "a list" if isinstance(value, list) else type(value).__name__
    return out


def check_metric_names(spec, names: dict) -> None:
    """Checks that each of ``names`` (where it is given -> a metric name) is a numeric metric
    of a trial's results row, before any trial runs: from the summary of a short run
    (:data:`PROBE_DURATION_S`, no pre-flight) of the spec's base scenario in this process.

    A base scenario that cannot be built checks nothing (each trial then says why).

    Raises:
        SweepError: a name that is not a metric (the nearest are given) or not a number.
    """
    import difflib

    from coop_drake.errors import SweepError

    text = spec.resolve({}, spec.seeds[0] if spec.seeds else None)
    answer = run_trial({"scenario_yaml": text, "duration": PROBE_DURATION_S, "preflight": False, "timeout_s": 300,
                        "label": "metric check"})
    if answer["summary"] is None:
        return
    kinds = _kinds(answer["summary"])
    kinds.update({"status": "text, e.g. 'completed'", "key": "text", "trial_wall_s": "a number",
                  "trial": "a number", "seed": "a number", "optuna_trial": "a number"})
    numeric = sorted(k for k, v in kinds.items() if v == "a number" and k not in ROW_COLUMNS)
    for where, name in names.items():
        kind = kinds.get(name)
        if kind == "a number" or (kind is None and str(name).startswith("preflight.")):
            continue
        if kind is not None:
            raise SweepError(f"{where}: {name!r} is {kind} in a trial's results, not a number; name a numeric "
                             "metric, e.g. rms_position_error_m")
        close = difflib.get_close_matches(str(name), numeric, n=3, cutoff=0.6)
        hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        top = [k for k in numeric if "." not in k]
        raise SweepError(f"{where}: {name!r} is not a metric of a trial's summary{hint} (metrics: "
                         f"{', '.join(top)}, and nested ones such as load_mass.final_estimate)")
