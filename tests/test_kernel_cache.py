"""numba's cache of the package's kernels (coop_drake.numerics.kernel_cache): kept in a
per-user folder keyed by the kernel sources (a kernel inlining another module's kernel
never keeps an old callee; nothing is written into the installed package), announced on
stderr while it compiles, and a user's own kernels are left to numba's defaults."""

from __future__ import annotations

import os
import pathlib
import re
import subprocess
import sys
import textwrap
import time

import pytest

from coop_drake.numerics import kernel_cache
from coop_drake.numerics.kernel_cache import (
    CACHE_ENV_VAR,
    KEEP_DAYS,
    KERNEL_FOLDERS,
    KERNEL_MODULES,
    PRECOMPILED_ENV_VAR,
    SHIPPED_FOLDER,
    kernel_cache_folder,
    kernel_cache_root,
    kernel_source_digest,
    precompile,
    seed_from_shipped,
    target_machine,
)

PACKAGE = pathlib.Path(kernel_cache.__file__).resolve().parents[1]


def _fake_package(root: pathlib.Path) -> pathlib.Path:
    for folder in KERNEL_FOLDERS:
        (root / folder).mkdir(parents=True)
        (root / folder / "mod.py").write_text(f"# {folder}\n")
    (root / "app").mkdir()
    (root / "app" / "cli.py").write_text("# not a kernel module\n")
    return root


def test_the_cache_folder_follows_every_kernel_source_and_nothing_else(tmp_path):
    pkg = _fake_package(tmp_path / "pkg")
    env = {CACHE_ENV_VAR: str(tmp_path / "cache")}
    first = kernel_cache_folder(pkg, env)
    assert first.parent == tmp_path / "cache" and first.name == f"kernels-{kernel_source_digest(pkg)[:20]}"
    assert first.is_dir()
    assert kernel_cache_folder(pkg, env) == first  # same sources: the same cache
    (pkg / "app" / "cli.py").write_text("# edited\n")
    assert kernel_cache_folder(pkg, env) == first  # not a kernel module
    (pkg / "numerics" / "mod.py").write_text("# edited callee\n")
    second = kernel_cache_folder(pkg, env)
    assert second != first  # every caller of the edited callee compiles afresh
    assert first.is_dir()  # recently used folders of other sources are kept (another install may use them)


def test_folders_of_other_sources_unused_for_long_are_deleted(tmp_path):
    pkg = _fake_package(tmp_path / "pkg")
    root = tmp_path / "cache"
    old, recent = root / "kernels-old", root / "kernels-recent"
    for folder in (old, recent):
        folder.mkdir(parents=True)
        (folder / "last_used").write_text("0\n")
    long_ago = time.time() - (KEEP_DAYS + 1) * 86400
    os.utime(old / "last_used", (long_ago, long_ago))
    current = kernel_cache_folder(pkg, {CACHE_ENV_VAR: str(root)})
    assert not old.exists() and recent.is_dir() and current.is_dir()


def test_the_cache_root_is_the_users_cache_folder(tmp_path):
    assert kernel_cache_root({CACHE_ENV_VAR: str(tmp_path / "x")}) == tmp_path / "x"
    assert kernel_cache_root({"XDG_CACHE_HOME": str(tmp_path)}) == tmp_path / "coop_drake"
    home = pathlib.Path(os.path.expanduser("~"))
    assert kernel_cache_root({}) == home / ".cache" / "coop_drake"
    # A location that cannot be written (here: below a file) falls back to the temporary directory.
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    folder = kernel_cache_folder(_fake_package(tmp_path / "pkg"), {CACHE_ENV_VAR: str(blocker / "cache")})
    assert folder is not None and folder.is_dir() and not str(folder).startswith(str(blocker))


def _python(code: str, env: dict, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env={**os.environ, **env}, cwd=cwd, timeout=300)


def test_a_fresh_cache_compiles_once_with_a_line_on_stderr_and_writes_nothing_into_the_package(tmp_path):
    cache = tmp_path / "cache"
    code = """
        import numpy as np
        from coop_drake.dynamics.compiled_chain import all_finite
        from coop_drake.numerics.kernel_cache import claim_compile_seconds, compile_seconds
        print(all_finite(np.zeros(3)), all_finite.stats.cache_path)
        compiled = compile_seconds()
        assert claim_compile_seconds() == compiled and claim_compile_seconds() == 0.0  # claimed once
        print("compiled" if compiled > 0.0 else "loaded")
    """
    before = {p: p.stat().st_mtime for p in PACKAGE.rglob("*.nb[ic]")}
    env = {CACHE_ENV_VAR: str(cache), PRECOMPILED_ENV_VAR: "0"}  # not the kernels compiled at install
    first = _python(code, env, tmp_path)
    assert first.returncode == 0, first.stderr
    assert "coop_drake: compiling the numba kernels" in first.stderr and str(cache) in first.stderr
    # at exit: one line with the measured compile time
    assert len(re.findall(r"coop_drake: compiled the numba kernels in \d+\.\d s ", first.stderr)) == 1
    value, path, how = first.stdout.split()
    assert how == "compiled"
    assert value == "True" and pathlib.Path(path).parent.parent == cache
    assert list(pathlib.Path(path).glob("compiled_chain.all_finite-*.nbi"))  # numba's cache, in the user folder
    second = _python(code, env, tmp_path)
    assert second.returncode == 0 and second.stdout == first.stdout.replace("compiled", "loaded")
    assert "compil" not in second.stderr  # loaded from the cache: no compile, no line, no compile time
    assert {p: p.stat().st_mtime for p in PACKAGE.rglob("*.nb[ic]")} == before  # nothing new in the package


def test_a_users_own_kernel_keeps_numbas_default_cache(tmp_path):
    (tmp_path / "user_kernel.py").write_text(textwrap.dedent("""
        import coop_drake.numerics  # installs the package's locator first
        import numba

        @numba.njit(cache=True)
        def twice(x):
            return 2 * x
    """))
    out = _python("import user_kernel; print(user_kernel.twice(2), user_kernel.twice.stats.cache_path)",
                  {CACHE_ENV_VAR: str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path)}, tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["4", str(tmp_path / "__pycache__")]
    assert "compiling the numba kernels" not in out.stderr  # not one of the package's kernels


def test_two_processes_on_an_empty_cache_compile_a_module_once(tmp_path):
    """Two processes (parallel test workers) importing a kernel module on the same empty cache
    at the same moment take turns on its compile lock: one compiles, the other loads what it
    compiled (numba counts one cache miss in all), and both get the same result."""
    (tmp_path / "lockdemo.py").write_text(textwrap.dedent("""
        import numba
        from coop_drake.numerics import kernel_cache

        @numba.njit(cache=True)
        def kernel(x):
            total = 0.0
            for i in range(x.shape[0]):
                total += x[i] * x[i]
            return total

        kernel_cache.compile_kernels(__name__, {"kernel": (kernel, (numba.types.float64[::1],))})
    """))
    go = tmp_path / "go"
    code = textwrap.dedent(f"""
        import os, pathlib, sys, time
        import numpy as np
        from coop_drake.numerics import kernel_cache
        kernel_cache.install()
        while not pathlib.Path({str(go)!r}).exists():
            time.sleep(0.001)
        import lockdemo
        print(lockdemo.kernel.stats.cache_misses.get((lockdemo.numba.types.float64[::1],), 0),
              lockdemo.kernel(np.arange(4.0)))
    """)
    env = {**os.environ, CACHE_ENV_VAR: str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path)}
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env, cwd=tmp_path) for _ in range(2)]
    time.sleep(3.0)  # both have imported numba and wait for the start
    go.write_text("")
    answers = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [err for _, err in answers]
    misses, values = zip(*(out.split() for out, _ in answers))
    assert values == ("14.0", "14.0")
    assert sorted(misses) == ["0", "1"], answers


def test_every_kernel_module_is_listed_and_in_a_math_layer_without_pydrake(tmp_path):
    """The modules that compile kernels at import are exactly KERNEL_MODULES, all in the kernel
    folders, and importing them all loads no pydrake (so setup.py can compile them at install,
    where Drake need not be installed yet)."""
    callers = sorted(
        ".".join(("coop_drake", *path.relative_to(PACKAGE).with_suffix("").parts))
        for path in PACKAGE.rglob("*.py")
        if "__pycache__" not in path.parts and path.name != "kernel_cache.py"
        and re.search(r"^compile_kernels\(", path.read_text(encoding="utf-8"), re.MULTILINE))
    assert callers == sorted(KERNEL_MODULES)
    assert all(m.split(".")[1] in KERNEL_FOLDERS for m in KERNEL_MODULES)
    code = f"""
        import importlib, sys
        for m in {KERNEL_MODULES!r}: importlib.import_module(m)
        print(sorted(m for m in sys.modules if m.split(".")[0] in ("pydrake", "matplotlib", "pandas")))
    """
    out = _python(code, {CACHE_ENV_VAR: str(tmp_path / "cache")}, tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def _shipped(root: pathlib.Path, target: str, name: str = "kernels-abc") -> pathlib.Path:
    folder = root / name
    (folder / "law").mkdir(parents=True)
    (folder / "law" / "kernel.nbi").write_text("index")
    (folder / "coop_drake.law.compiled_law.compiled").write_text("")
    (folder / "target").write_text(target)
    return folder


def test_kernels_compiled_at_install_seed_an_empty_cache_only_for_their_own_target(tmp_path):
    shipped = tmp_path / "shipped"
    _shipped(shipped, target_machine())
    user = tmp_path / "user" / "kernels-abc"
    user.mkdir(parents=True)
    assert seed_from_shipped(user, shipped, {PRECOMPILED_ENV_VAR: "0"}) == 0  # turned off
    assert not any(user.iterdir())
    assert seed_from_shipped(user, shipped, {}) == 2
    assert (user / "law" / "kernel.nbi").read_text() == "index" and not (user / "target").exists()
    (user / "law" / "kernel.nbi").write_text("recompiled here")
    assert seed_from_shipped(user, shipped, {}) == 0  # once: what the cache holds since is kept
    assert (user / "law" / "kernel.nbi").read_text() == "recompiled here"
    other = tmp_path / "other"
    _shipped(other, target_machine().replace("target", "target of another CPU"))
    fresh = tmp_path / "user2" / "kernels-abc"
    fresh.mkdir(parents=True)
    assert seed_from_shipped(fresh, other, {}) == 0 and not any(fresh.iterdir())  # of no use here
    assert seed_from_shipped(tmp_path / "user3" / "kernels-xyz", shipped, {}) == 0  # other sources


def test_kernels_precompiled_into_a_folder_load_in_a_fresh_process_without_compiling(tmp_path):
    """precompile() (what setup.py runs at install) in a fresh process, its folder copied into
    an empty cache elsewhere (as the first run does from the installed package): the kernel
    loads, nothing compiles, no compile line."""
    folder = precompile(tmp_path / "shipped", modules=("coop_drake.dynamics.compiled_chain",))
    assert folder.parent == tmp_path / "shipped" and (folder / "target").is_file()
    assert not list(folder.glob("*.lock")) and not (folder / "last_used").exists()
    code = f"""
        import pathlib
        import numpy as np
        from coop_drake.numerics import kernel_cache
        user = kernel_cache.install()
        print(kernel_cache.seed_from_shipped(user, pathlib.Path({str(tmp_path / "shipped")!r}), {{}}))
        from coop_drake.dynamics.compiled_chain import all_finite
        print(all_finite(np.zeros(3)), kernel_cache.compile_seconds())
    """
    out = _python(code, {CACHE_ENV_VAR: str(tmp_path / "user"), PRECOMPILED_ENV_VAR: "0"}, tmp_path)
    assert out.returncode == 0, out.stderr
    copied, result = out.stdout.strip().splitlines()
    assert int(copied) > 0 and result == "True 0.0"
    assert "compil" not in out.stderr


def test_the_installed_package_carries_its_kernels_compiled_at_install():
    """pip install (setup.py's build step) compiled the kernels for the machine it ran on into
    the package; skipped for a source tree or an editable install, which have none."""
    if "site-packages" not in PACKAGE.parts and "dist-packages" not in PACKAGE.parts:
        pytest.skip(f"coop_drake is not an installed package here ({PACKAGE})")
    folder = SHIPPED_FOLDER / f"kernels-{kernel_source_digest()[:20]}"
    assert (folder / "target").is_file(), f"no kernels compiled at install in {SHIPPED_FOLDER}"
    assert (folder / "target").read_text() == target_machine(), "compiled at install for another target"
    assert sorted(p.name for p in folder.glob("*.compiled")) == sorted(f"{m}.compiled" for m in KERNEL_MODULES)
