"""Each kernel of the compiled law has exactly one specialisation, the one it declares and
compiles at import (coop_drake.law.compiled_law.KERNEL_SIGNATURES), and on a fresh cache
the kernels named as background ones are compiled by a child process into the shared
cache (coop_drake.numerics.kernel_cache.compile_kernels)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

from coop_drake.numerics.kernel_cache import CACHE_ENV_VAR, CHILD_CHOICE_ENV_VAR, CHILD_ENV_VAR


def test_a_closed_loop_uses_only_the_declared_signature_of_each_law_kernel():
    from coop_drake.app.simulation import build_simulation, run_simulation
    from coop_drake.config.scenario import load_scenario
    from coop_drake.law.compiled_law import KERNEL_SIGNATURES

    sim = build_simulation(load_scenario("two_iiwa_box"))
    log = run_simulation(sim, 0.01)
    assert log.status == "completed" and log.end_time >= 0.01 - 1e-12
    for name, (dispatcher, signature) in KERNEL_SIGNATURES.items():
        assert dispatcher.signatures == [tuple(signature)], name  # no second specialisation compiled lazily


_FAKE_KERNELS = textwrap.dedent("""
    import os
    import numba
    from coop_drake.numerics.kernel_cache import CHILD_ENV_VAR, compile_kernels

    @numba.njit(cache=True)
    def add_one(x):
        return x + 1.0

    @numba.njit(cache=True)
    def twice(x):
        return 2.0 * x

    SIGNATURES = {"add_one": (add_one, (numba.float64,)), "twice": (twice, (numba.float64,))}
    compile_kernels(__name__, SIGNATURES, background=("twice",))
    if CHILD_ENV_VAR not in os.environ:
        for d in (add_one, twice):
            print(d.__name__, len(d.signatures), sum(d.stats.cache_hits.values()), d(3.0))
""")


def test_background_kernels_are_compiled_by_a_child_into_the_cache(tmp_path):
    (tmp_path / "fake_kernels.py").write_text(_FAKE_KERNELS)
    env = {**os.environ, CACHE_ENV_VAR: str(tmp_path / "cache"), CHILD_CHOICE_ENV_VAR: "1",
           "PYTHONPATH": os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH")) if p)}
    env.pop(CHILD_ENV_VAR, None)

    def run():
        out = subprocess.run([sys.executable, "-c", "import fake_kernels"], env=env, cwd=tmp_path,
                             capture_output=True, text=True, timeout=300, check=True).stdout
        return {line.split()[0]: line.split()[1:] for line in out.splitlines()}

    first = run()
    # add_one compiled here (no cache hit); twice loaded from the cache the child filled
    assert first == {"add_one": ["1", "0", "4.0"], "twice": ["1", "1", "6.0"]}
    stamps = list((tmp_path / "cache").glob("kernels-*/fake_kernels.compiled"))
    assert len(stamps) == 1
    second = run()  # stamped: no child, both from the cache
    assert second == {"add_one": ["1", "1", "4.0"], "twice": ["1", "1", "6.0"]}


def test_without_a_child_every_kernel_is_compiled_here(tmp_path):
    (tmp_path / "fake_kernels.py").write_text(_FAKE_KERNELS)
    env = {**os.environ, CACHE_ENV_VAR: str(tmp_path / "cache"), CHILD_CHOICE_ENV_VAR: "0",
           "PYTHONPATH": os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH")) if p)}
    env.pop(CHILD_ENV_VAR, None)
    out = subprocess.run([sys.executable, "-c", "import fake_kernels"], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=300, check=True).stdout
    assert sorted(out.splitlines()) == ["add_one 1 0 4.0", "twice 1 0 6.0"]  # no cache hit: nobody else compiled


def test_idle_cores_is_a_count_of_this_machine():
    from coop_drake.numerics.kernel_cache import idle_cores

    assert 0.0 <= idle_cores(0.05) <= (os.cpu_count() or 1) + 1e-9


def test_with_numba_jit_disabled_the_law_module_still_imports(tmp_path):
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", CACHE_ENV_VAR: str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", "import coop_drake.law.compiled_law as m; "
                          "print(callable(m._law_kernel) and not hasattr(m._law_kernel, 'compile'))"],
                         env=env, capture_output=True, text=True, timeout=300, check=True).stdout
    assert out.strip() == "True"
