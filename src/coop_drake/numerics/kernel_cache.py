"""Where numba keeps the package's compiled kernels, and how a stale cache is never used.

numba (``cache=True``) stores a kernel's machine code in the ``__pycache__`` folder beside
its module by default and decides whether it is stale from that one module file. Two
problems follow: a kernel that inlines a kernel of ANOTHER module (the law calls the
Cholesky inverse of :mod:`coop_drake.numerics.dense`, the forward kinematics of
:mod:`coop_drake.dynamics.compiled_chain`, the generated layout views …) keeps the old
callee after that other file changes; and the cache files are left inside
site-packages (``pip uninstall`` leaves them behind; a user who cannot write there
gets no cache at all).

So the package's kernels are cached in a per-user folder instead,
:func:`kernel_cache_folder`::

    $COOP_DRAKE_CACHE_DIR/kernels-<digest>      if COOP_DRAKE_CACHE_DIR is set
    $XDG_CACHE_HOME/coop_drake/kernels-<digest>  else, if XDG_CACHE_HOME is set
    ~/.cache/coop_drake/kernels-<digest>         else

where ``<digest>`` is a SHA-256 over the sources of every module that defines or
feeds a kernel (:func:`kernel_source_digest`): any edit or upgrade of those files
compiles into a new folder, so a stale cache is never loaded. Folders of other
digests not used for :data:`KEEP_DAYS` days are deleted (two installed versions can
share the user's cache). Where that location cannot be written, a folder in the
system's temporary directory is used (``coop_drake-<uid>``).

``pip install`` compiles the kernels once, for the machine it runs on: ``setup.py``'s
build step runs :func:`precompile` into the built package (:data:`SHIPPED_FOLDER`,
``coop_drake/_kernels/kernels-<digest>``, marked with the :func:`target_machine` it was
compiled for). :func:`install` then copies that folder into the user's empty cache folder
(:func:`seed_from_shipped`) if this process's target is the same, so that the first run
loads the kernels instead of compiling them; for another target (another CPU, another
``NUMBA_CPU_NAME``, another numba) they compile at first use, as without it. numba
checks each cached kernel against its source file's contents (the package's cache locator hashes the
file, not its modification time), so the installed copy of the same sources
finds them valid.

:func:`install` (run when :mod:`coop_drake.numerics` is imported, which every kernel
module does first) puts a cache locator for the package's own source files in front of
numba's (only this package's kernels are affected, not a user's) and prints one line on
stderr when a kernel of the package starts compiling (the first run after an install
or upgrade; numba emits no such event for a kernel loaded from the cache). It also clocks
every compile of the package's kernels (:func:`compile_seconds`: the top-level
``numba:compile`` events, a callee compiled inside a kernel counted once, in its caller,
plus the time spent waiting for a compile child), so that a run can keep its compile out
of its wall-clock time (:func:`claim_compile_seconds`) and the command line can report
it in one line (:func:`report_compile_time`).
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import hashlib
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator, Mapping
from types import ModuleType
from typing import Any, TextIO

fcntl: ModuleType | None
try:
    import fcntl
except ImportError:  # not POSIX: no compile lock
    fcntl = None

__all__ = ["CACHE_ENV_VAR", "KERNEL_FOLDERS", "KERNEL_FILES", "KERNEL_MODULES", "KEEP_DAYS", "SHIPPED_FOLDER",
           "PRECOMPILED_ENV_VAR",
           "target_machine", "seed_from_shipped", "precompile", "kernel_source_digest",
           "kernel_cache_root", "kernel_cache_folder", "install", "CHILD_ENV_VAR", "CHILD_CHOICE_ENV_VAR",
           "MIN_IDLE_CORES", "compile_kernels",
           "idle_cores", "compile_seconds", "claim_compile_seconds", "report_compile_time"]

#: The environment variable that overrides the cache location (a folder; created if needed).
CACHE_ENV_VAR = "COOP_DRAKE_CACHE_DIR"
#: The package folders whose modules define or feed compiled kernels (the math layers:
#: no pydrake, so the kernels can be compiled where Drake is not installed, e.g. at install).
KERNEL_FOLDERS = ("numerics", "geometry", "dynamics", "trajectories", "law")
#: Kernel modules outside those folders (none: a kernel belongs in a math layer).
KERNEL_FILES: tuple[str, ...] = ()
#: The modules that compile kernels at import (:func:`compile_kernels`): importing them all
#: compiles (or loads) every kernel the package runs (:func:`precompile`).
KERNEL_MODULES = ("coop_drake.dynamics.compiled_chain", "coop_drake.geometry.grasp", "coop_drake.dynamics.wrist_wrench",
                  "coop_drake.dynamics.step_violation", "coop_drake.law.compiled_law")
#: Cache folders of other sources than the current ones are deleted after this many days unused.
KEEP_DAYS = 30
_STAMP = "last_used"

_PACKAGE = pathlib.Path(__file__).resolve().parents[1]


def kernel_source_digest(package: pathlib.Path = _PACKAGE) -> str:
    """SHA-256 over the relative paths and contents of every ``.py`` file in the kernel
    folders and of the kernel files."""
    digest = hashlib.sha256()
    paths = [p for folder in KERNEL_FOLDERS for p in sorted((package / folder).rglob("*.py"))]
    paths += [package / f for f in KERNEL_FILES if (package / f).is_file()]
    for path in paths:
        if "__pycache__" in path.parts:
            continue
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def kernel_cache_root(environ: Mapping[str, str] | None = None) -> pathlib.Path:
    """The user's cache folder of the package (see the module docstring), not created."""
    environ = os.environ if environ is None else environ
    if environ.get(CACHE_ENV_VAR):
        return pathlib.Path(environ[CACHE_ENV_VAR]).expanduser()
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "coop_drake"


def _writable_folder(path: pathlib.Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
        return True
    except OSError:
        return False


def kernel_cache_folder(package: pathlib.Path = _PACKAGE, environ: Mapping[str, str] | None = None
                        ) -> pathlib.Path | None:
    """The folder the kernels of these sources are cached in (created), or None if neither
    the user's cache folder nor the temporary directory can be written (numba then
    uses its own default)."""
    name = f"kernels-{kernel_source_digest(package)[:20]}"
    uid = os.getuid() if hasattr(os, "getuid") else os.getpid()
    for root in (kernel_cache_root(environ), pathlib.Path(tempfile.gettempdir()) / f"coop_drake-{uid}"):
        folder = root / name
        if _writable_folder(folder):
            _mark_used_and_prune(folder)
            return folder
    return None


def _mark_used_and_prune(folder: pathlib.Path) -> None:
    """Stamps ``folder`` as used now and deletes its siblings of other sources unused for KEEP_DAYS."""
    try:
        (folder / _STAMP).write_text(f"{time.time():.0f}\n", encoding="ascii")
    except OSError:
        pass
    limit = time.time() - KEEP_DAYS * 86400.0
    for other in folder.parent.glob("kernels-*"):
        if other == folder or not other.is_dir():
            continue
        stamp = other / _STAMP
        try:
            used = stamp.stat().st_mtime if stamp.exists() else other.stat().st_mtime
        except OSError:
            continue
        if used < limit:
            shutil.rmtree(other, ignore_errors=True)


_installed: dict[str, Any] = {}


def install(package: pathlib.Path = _PACKAGE, environ: Mapping[str, str] | None = None) -> pathlib.Path | None:
    """Caches the package's kernels in :func:`kernel_cache_folder` and announces their
    compilation on stderr (once per process). Returns the folder (None: numba's default).
    Idempotent."""
    if "folder" in _installed:
        folder_: pathlib.Path | None = _installed["folder"]
        return folder_
    folder = kernel_cache_folder(package, environ)
    _installed["folder"] = folder
    if folder is not None:
        _installed["seeded"] = seed_from_shipped(folder, package / SHIPPED_FOLDER_NAME, environ)
    from numba.core import caching, event

    if folder is not None and hasattr(caching, "CacheImpl") and hasattr(caching, "_SourceFileBackedLocatorMixin"):
        caching.CacheImpl._locator_classes.insert(0, _package_locator(caching, package, folder))
    event.register("numba:compile", _compile_clock(event.Listener, package, folder))
    atexit.register(report_compile_time)
    return folder


def _package_locator(caching: Any, package: pathlib.Path, folder: pathlib.Path) -> type:
    """A numba cache locator for the source files under ``package``: their cache goes to
    ``folder/<subpackage>`` (numba's content hash of each file still guards its entries)."""
    package_str = str(package) + os.sep

    # numba's classes (numba has no type hints)
    class PackageCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):  # type: ignore[misc]
        def __init__(self, py_func: Any, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            relative = os.path.relpath(os.path.dirname(os.path.abspath(py_file)), package)
            self._cache_path = str(folder / relative.replace(os.sep, "."))

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self) -> str:
            # The file's contents, not its mtime (numba before 0.63 used (mtime, size)): kernels
            # compiled at install stay valid for the installed copy of the same sources.
            return _source_hash(self._py_file)

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if not os.path.abspath(py_file).startswith(package_str):
                return None  # not one of the package's kernels: numba's own locators
            return super().from_function(py_func, py_file)

    return PackageCacheLocator


@functools.cache
def _source_hash(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


#: Where a built package keeps the kernels compiled at install (:func:`precompile`, run by
#: ``setup.py``'s build step): ``<package>/_kernels/kernels-<digest>``.
SHIPPED_FOLDER_NAME = "_kernels"
SHIPPED_FOLDER = _PACKAGE / SHIPPED_FOLDER_NAME
#: ``0``: never copy the kernels compiled at install into the user's cache (they are then
#: compiled at first use, as without them).
PRECOMPILED_ENV_VAR = "COOP_DRAKE_PRECOMPILED"
_TARGET_FILE = "target"  # in a precompiled folder: the target_machine() it was compiled for
_SEEDED = "seeded"  # in a user's cache folder: the precompiled kernels were copied in


def target_machine() -> str:
    """What numba's machine code (and so its cache) depends on here: numba's version,
    Python's, and numba's target (triple, CPU name, CPU features: ``NUMBA_CPU_NAME``
    changes them). Kernels compiled under one description are of no use under another."""
    import numba
    from numba.core.registry import cpu_target

    magic = tuple(cpu_target.target_context.codegen().magic_tuple())
    return f"numba {numba.__version__}\npython {sys.version_info[0]}.{sys.version_info[1]}\ntarget {magic!r}\n"


def seed_from_shipped(folder: pathlib.Path, shipped_root: pathlib.Path = SHIPPED_FOLDER,
                      environ: Mapping[str, str] | None = None) -> int:
    """Copies the kernels compiled at install (``shipped_root/<folder's name>``) into the
    user's cache ``folder`` once, if they were compiled for this :func:`target_machine`
    and :data:`PRECOMPILED_ENV_VAR` is not ``0``; files already in ``folder`` are kept.
    Returns how many files were copied (0: nothing to seed, already seeded, another
    target, or turned off)."""
    environ = os.environ if environ is None else environ
    source = pathlib.Path(shipped_root) / folder.name
    if environ.get(PRECOMPILED_ENV_VAR) == "0" or (folder / _SEEDED).exists() or not (source / _TARGET_FILE).is_file():
        return 0
    try:
        if (source / _TARGET_FILE).read_text(encoding="utf-8") != target_machine():
            return 0
        copied = 0
        # numba's files first, the ``<module>.compiled`` stamps last: a process that sees a
        # stamp finds every kernel of its module in place
        for path in sorted(source.rglob("*"), key=lambda path: (path.parent == source, str(path))):
            if not path.is_file() or path.name == _TARGET_FILE:
                continue
            destination = folder / path.relative_to(source)
            if destination.exists():
                continue
            destination.parent.mkdir(parents=True, exist_ok=True)
            partial = destination.with_name(f".{destination.name}.{os.getpid()}.partial")
            shutil.copyfile(path, partial)
            os.replace(partial, destination)  # a reader sees the whole file or none
            copied += 1
        (folder / _SEEDED).write_text(f"{source}\n", encoding="utf-8")
        return copied
    except OSError:
        return 0  # the kernels then compile at first use


def precompile(root: str | os.PathLike[str], modules: Iterable[str] = KERNEL_MODULES) -> pathlib.Path:
    """Compiles every kernel of the package (imports ``modules``) in a fresh Python process
    into ``root/kernels-<digest>`` and marks that folder with the :func:`target_machine` it
    was compiled for: what ``setup.py``'s build step ships in the package
    (:data:`SHIPPED_FOLDER`), or an image builder's ``python -m coop_drake.numerics.precompile
    DIR``. Returns the folder. Raises RuntimeError (with the child's last lines) if it fails."""
    root = pathlib.Path(root).resolve()
    env = {k: v for k, v in os.environ.items() if k != CHILD_ENV_VAR}
    env.update({CACHE_ENV_VAR: str(root), PRECOMPILED_ENV_VAR: "0"})
    env["PYTHONPATH"] = os.pathsep.join(p for p in (_PACKAGE_PARENT, env.get("PYTHONPATH")) if p)
    code = ("import importlib, pathlib, sys\n"
            "from coop_drake.numerics import kernel_cache as k\n"
            "for m in sys.argv[1:]: importlib.import_module(m)\n"
            "folder = k.install()\n"
            "(folder / 'target').write_text(k.target_machine(), encoding='utf-8')\n"
            "print(folder)\n")
    run = subprocess.run([sys.executable, "-c", code, *modules], env=env, stdin=subprocess.DEVNULL,
                         capture_output=True, text=True, timeout=CHILD_TIMEOUT_S)
    lines = run.stdout.strip().splitlines()
    if run.returncode != 0 or not lines:
        tail = "\n".join((run.stderr or run.stdout).strip().splitlines()[-8:])
        raise RuntimeError(f"compiling the kernels into {root} failed (exit {run.returncode}):\n{tail}")
    folder = pathlib.Path(lines[-1])
    for leftover in [*folder.glob("*.lock"), folder / _STAMP]:
        leftover.unlink(missing_ok=True)
    return folder


class _Clock:
    """Seconds spent compiling the package's kernels in this process (:func:`compile_seconds`)."""

    total = 0.0  # compiled or waited for a compile child, in this process
    claimed = 0.0  # of total, charged to runs (claim_compile_seconds)
    reported = 0.0  # of total, reported on stderr (report_compile_time)
    where = "numba's default cache"


def _compile_clock(listener_base: Any, package: pathlib.Path, folder: pathlib.Path | None) -> Any:
    """A numba event listener: one line on stderr when the first of the package's kernels
    starts compiling (numba raises no compile event for a kernel loaded from its cache),
    and the clock of :func:`compile_seconds`: the duration of each outermost compile event
    of a package kernel (the callees it compiles are nested events, inside that time)."""
    package_str = str(package) + os.sep
    _Clock.where = f"cached in {folder}" if folder is not None else "numba's default cache"

    class CompileClock(listener_base):  # type: ignore[misc]  # numba's class (numba has no type hints)
        announced = False
        depth = 0  # nested compile events (a kernel's callees, numba's own overloads)
        started: float | None = None  # perf_counter of the outermost compile of a package kernel

        def on_start(self, ev: Any) -> None:
            self.depth += 1
            if self.depth != 1:
                return
            code = getattr(getattr(ev.data.get("dispatcher"), "py_func", None), "__code__", None)
            if code is None or not os.path.abspath(code.co_filename).startswith(package_str):
                return
            self.started = time.perf_counter()
            if not self.announced:
                self.announced = True
                print(f"coop_drake: compiling the numba kernels (once after an install or upgrade; {_Clock.where})",
                      file=sys.stderr, flush=True)

        def on_end(self, ev: Any) -> None:
            self.depth -= 1
            if self.depth == 0 and self.started is not None:
                _Clock.total += time.perf_counter() - self.started
                self.started = None

    return CompileClock()


def compile_seconds() -> float:
    """Wall-clock seconds this process has spent compiling the package's kernels so far
    (0.0 when every kernel came from the cache): the outermost numba compile events of
    the package's kernels, plus the time spent waiting for a child compiling kernels
    (:func:`compile_kernels`). Loading a kernel from the cache is not counted."""
    return _Clock.total


def claim_compile_seconds() -> float:
    """The compile seconds not yet claimed by an earlier call, now claimed: a run takes the
    compile it paid for (at import, at build, during its steps) exactly once."""
    unclaimed = _Clock.total - _Clock.claimed
    _Clock.claimed = _Clock.total
    return unclaimed


def report_compile_time(file: TextIO | None = None) -> float:
    """Prints ``coop_drake: compiled the numba kernels in <s> s (…)`` on stderr (or ``file``)
    if kernels compiled since the last report; returns those seconds (0.0: no line).
    Registered to run at exit too, so every command reports a compile once."""
    seconds = _Clock.total - _Clock.reported
    if seconds <= 0.0:
        return 0.0
    _Clock.reported = _Clock.total
    print(f"coop_drake: compiled the numba kernels in {seconds:.1f} s (once after an install or upgrade; "
          f"{_Clock.where}; not counted in a run's wall_time_s)", file=file or sys.stderr, flush=True)
    return seconds


#: Set in the child process :func:`compile_kernels` starts: ``"<module>:<kernel>,<kernel>"``,
#: the kernels that child compiles (nothing else is compiled at import there).
CHILD_ENV_VAR = "COOP_DRAKE_COMPILE_ONLY"
#: ``1``: always compile the background kernels in a child on a fresh cache, ``0``: never;
#: unset: when :data:`MIN_IDLE_CORES` cores are idle.
CHILD_CHOICE_ENV_VAR = "COOP_DRAKE_COMPILE_IN_CHILD"
#: A child compiles kernels only if at least this many cores are idle (else it would only
#: take turns with this process on a busy machine, and cost its start-up on top).
MIN_IDLE_CORES = 1.5
#: How long a module waits for its child compiling kernels before compiling them itself (s).
CHILD_TIMEOUT_S = 900.0
_PACKAGE_PARENT = str(_PACKAGE.parent)


def compile_kernels(module: str, signatures: dict[str, tuple[Any, Any]], background: tuple[str, ...] = ()) -> None:
    """Compiles (or loads from the cache) each kernel of ``module`` in ``signatures``
    (kernel name → (dispatcher, numba signature)), so each has exactly that one
    specialisation, made now rather than at its first call.

    On the first import after an install or upgrade (no ``<module>.compiled`` stamp in the
    cache folder yet), the kernels named in ``background`` are compiled in a child Python
    process that fills the shared cache while this one compiles the others; this process
    then waits for the child and loads them from the cache (on a 2-core machine the two
    largest kernels of the law compile side by side), provided :data:`MIN_IDLE_CORES`
    cores are idle (:func:`idle_cores`; :data:`CHILD_CHOICE_ENV_VAR` overrides). The machine code is the same either
    way: the same sources, signatures and compiler options. If the child fails, they are
    compiled here. In the child itself (:data:`CHILD_ENV_VAR` set), only the kernels it was
    started for are compiled."""
    signatures = {name: entry for name, entry in signatures.items() if hasattr(entry[0], "compile")}
    background = tuple(name for name in background if name in signatures)  # NUMBA_DISABLE_JIT: plain functions
    only = os.environ.get(CHILD_ENV_VAR)
    if only is not None:
        child_module, _, names = only.partition(":")
        if child_module == module:
            for name in names.split(","):
                dispatcher, signature = signatures[name]
                dispatcher.compile(signature)
        return
    folder = _installed.get("folder")
    stamp = None if folder is None else folder / f"{module}.compiled"
    with _compile_lock(folder, module, stamp):
        _compile_or_load(module, signatures, background, stamp)


def _compile_or_load(module: str, signatures: dict[str, tuple[Any, Any]], background: tuple[str, ...],
                     stamp: pathlib.Path | None) -> None:
    """:func:`compile_kernels` in the process that holds the module's compile lock."""
    fresh = bool(background) and stamp is not None and not stamp.exists()
    choice = os.environ.get(CHILD_CHOICE_ENV_VAR, "")
    wanted = choice == "1" or (choice != "0" and fresh and idle_cores() >= MIN_IDLE_CORES)
    child = _start_compile_child(module, background) if fresh and wanted else None
    try:
        for name, (dispatcher, signature) in signatures.items():
            if child is None or name not in background:
                dispatcher.compile(signature)
        if child is not None:
            waited = time.perf_counter()
            try:
                child.wait(timeout=CHILD_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
            child = None
            _Clock.total += time.perf_counter() - waited  # compile time too, in the child
            for name in background:  # loaded from the cache the child filled (compiled here if it failed)
                dispatcher, signature = signatures[name]
                dispatcher.compile(signature)
    finally:
        if child is not None:  # interrupted while the child compiles
            child.kill()
            child.wait()
    if stamp is not None:
        try:
            stamp.touch()
        except OSError:
            pass


@contextlib.contextmanager
def _compile_lock(folder: pathlib.Path | None, module: str, stamp: pathlib.Path | None) -> Iterator[None]:
    """Holds an exclusive lock (``<module>.lock`` in the cache folder) while this process
    compiles the module's kernels into a cache that has no ``<module>.compiled`` stamp yet:
    two processes starting on the same empty cache (parallel test workers, two runs of a
    sweep) take turns, so the second loads what the first compiled instead of compiling
    the same kernels beside it (and both writing numba's index of the same kernels at once).
    No lock once the stamp exists, or where the folder or ``fcntl`` is unavailable."""
    if stamp is None or stamp.exists() or fcntl is None:
        yield
        return
    assert folder is not None  # a stamp is only made for a folder (compile_kernels)
    try:
        handle = open(folder / f"{module}.lock", "a+b")
    except OSError:
        yield
        return
    with handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        except OSError:
            pass
        yield  # closing the file releases the lock


def _start_compile_child(module: str, names: Iterable[str]) -> subprocess.Popen[bytes] | None:
    """A child Python process importing ``module`` and compiling the kernels ``names`` into the
    cache, or None if it cannot be started."""
    env = {**os.environ, CHILD_ENV_VAR: f"{module}:{','.join(names)}"}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (_PACKAGE_PARENT, env.get("PYTHONPATH")) if p)
    try:
        return subprocess.Popen([sys.executable, "-c", f"import {module}"], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None


def idle_cores(window_s: float = 0.1) -> float:
    """How many cores were idle during the next ``window_s`` seconds (Linux ``/proc/stat``),
    else ``os.cpu_count()`` minus the 1-minute load average, else 0."""
    def sample() -> tuple[float, float]:
        with open("/proc/stat", encoding="ascii") as f:
            fields = [float(x) for x in f.readline().split()[1:]]
        return fields[3] + fields[4], sum(fields)  # idle + iowait, all

    cores = os.cpu_count() or 1
    try:
        idle0, total0 = sample()
        time.sleep(window_s)
        idle1, total1 = sample()
        if total1 > total0:
            return cores * (idle1 - idle0) / (total1 - total0)
    except (OSError, ValueError, IndexError):
        pass
    try:
        return max(0.0, cores - os.getloadavg()[0])
    except (OSError, AttributeError):
        return 0.0
