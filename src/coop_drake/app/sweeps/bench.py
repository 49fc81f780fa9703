"""Sweep throughput: trials per minute with 1 and 2 local workers, and the per-trial overhead.

:func:`sweep_throughput` runs the same sweep (``trials`` distinct values of γ on
``two_iiwa_box``, ``duration`` s each) on a fresh local cluster of each size in
``workers``, side by side in one process, and reports for each: the time to start the
cluster and warm its workers (once per sweep, not per trial), the wall time of the
trials themselves, trials per minute, and where the time of a trial goes:

* ``simulation_s``: the run itself (``run_simulation``'s wall time, summary.json's
  ``wall_time_s``), mean over the trials;
* ``in_runner_overhead_s``: the rest of the trial in its runner process (parse and
  validate the scenario, build the diagram, summarise), mean;
* ``engine_overhead_s``: what the engine adds per trial beyond the runner's time
  (Dask scheduling, the pipe to the runner, writing summary.json and the two tables):
  the sweep's wall time per trial on one worker minus the mean trial time.

The ratio of the 2-worker to the 1-worker throughput is the speed-up (2 cores: at best
2; on a machine shared with other work it is lower, and ``load_average`` says how busy
the machine was).
"""

from __future__ import annotations

import os
import tempfile
import time
import typing

import numpy as np

from coop_drake.app.sweeps.engine import TrialEngine, dask_client
from coop_drake.app.sweeps.spec import load_spec

__all__ = ["sweep_throughput", "bench_spec_text"]


def bench_spec_text(trials: int, duration: float) -> str:
    """The benchmark's spec: ``trials`` values of γ in [1, 4] on two_iiwa_box."""
    gammas = ", ".join(repr(float(g)) for g in np.linspace(1.0, 4.0, trials))
    return (f"scenario: two_iiwa_box\nduration: {duration!r}\ntimeout_s: {max(600.0, 20 * duration)!r}\n"
            f"axes:\n  controller.gamma: [{gammas}]\n")


def _one(spec_file: str, workers: int) -> dict:
    spec = load_spec(spec_file)
    trials = spec.trials()
    with tempfile.TemporaryDirectory(prefix="coop-drake-bench-sweep-") as out:
        t0 = time.perf_counter()
        with dask_client(workers=workers) as client:
            engine = TrialEngine(client, out, spec.timeout_s)
            engine.warm(trials[0])
            t1 = time.perf_counter()
            rows = engine.run(trials, progress=False)
            t2 = time.perf_counter()
    wall = t2 - t1
    simulation = float(np.mean([r["wall_time_s"] for r in rows]))
    trial = float(np.mean([r["trial_wall_s"] for r in rows]))
    return {
        "workers": workers,
        "trials": len(rows),
        "completed": sum(r["status"] == "completed" for r in rows),
        "start_and_warm_s": t1 - t0,
        "trials_wall_s": wall,
        "trials_per_minute": 60.0 * len(rows) / wall,
        "simulation_s": simulation,
        "in_runner_overhead_s": trial - simulation,
        "engine_overhead_s": wall * workers / len(rows) - trial,
    }


def sweep_throughput(trials: int = 16, duration: float = 3.0, workers=(1, 2), rounds: int = 3) -> dict:
    """Runs the benchmark sweep on local clusters of each size in ``workers``, alternated
    ``rounds`` times (the load of a shared machine changes over minutes: each size's
    fastest round is compared); returns one JSON-serialisable dict (see the module docstring)."""
    with tempfile.TemporaryDirectory(prefix="coop-drake-bench-spec-") as folder:
        spec_file = os.path.join(folder, "bench.yaml")
        with open(spec_file, "w", encoding="utf-8") as f:
            f.write(bench_spec_text(trials, duration))
        runs = [dict(_one(spec_file, n), round=r) for r in range(rounds) for n in workers]
    best: dict[int, dict[str, typing.Any]] = {}
    for run in runs:
        if run["workers"] not in best or run["trials_per_minute"] > best[run["workers"]]["trials_per_minute"]:
            best[run["workers"]] = run
    out = {"cores": os.cpu_count(), "load_average_1_5_15min": list(os.getloadavg()), "trial_duration_s": duration,
           "runs": runs, "best_trials_per_minute": {str(n): r["trials_per_minute"] for n, r in best.items()}}
    if 1 in best and 2 in best:
        out["speedup_2_over_1"] = best[2]["trials_per_minute"] / best[1]["trials_per_minute"]
        one = best[1]
        out["per_trial_overhead_beyond_simulation_s"] = one["trials_wall_s"] / one["trials"] - one["simulation_s"]
    return out
