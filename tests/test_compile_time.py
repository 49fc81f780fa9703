"""A kernel compiled while a run goes is the run's compile time, not its wall-clock time:
``SimulationLog.wall_time`` (``wall_time_s``, ``real_time_factor``) leaves it out and
``SimulationLog.compile_time`` (``compile_s`` in summary.json) holds it
(coop_drake.numerics.kernel_cache.compile_seconds, claim_compile_seconds)."""

from __future__ import annotations

import time

import numba
import numpy as np

from coop_drake.app.output.reporting import summarize
from coop_drake.app.simulation import build_simulation, run_simulation
from coop_drake.config.scenario import load_scenario
from coop_drake.dynamics.compiled_chain import all_finite
from coop_drake.numerics.kernel_cache import claim_compile_seconds, compile_seconds


def _compile_a_package_kernel(sim, context):
    """Compiles a new, uncached dispatcher of a package kernel's function (a numba compile
    event of the package, as a lazily compiled kernel would raise at its first call)."""
    assert numba.njit(all_finite.py_func)(np.zeros(3))


def test_a_kernel_compiled_during_a_run_is_compile_time_and_not_wall_time():
    sim = build_simulation(load_scenario("two_iiwa_box"))
    claim_compile_seconds()  # compiles earlier in this process are not this run's
    before = compile_seconds()
    start = time.perf_counter()
    log = run_simulation(sim, 0.01, actions=[(0.005, _compile_a_package_kernel)])
    elapsed = time.perf_counter() - start
    compiled = compile_seconds() - before
    assert log.status == "completed"
    assert compiled > 0.0
    assert log.compile_time == compiled  # the run claims exactly the compile it paid for
    assert 0.0 < log.wall_time <= elapsed - compiled
    summary = summarize(log)
    assert summary["compile_s"] == log.compile_time and summary["wall_time_s"] == log.wall_time
    again = run_simulation(sim, 0.005)  # nothing compiled since: nothing to claim
    assert again.compile_time == 0.0
