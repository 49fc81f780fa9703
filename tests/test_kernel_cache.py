"""numba's cache of the package's kernels is dropped when any kernel source changes
(coop_drake.numerics.kernel_cache): a kernel inlining another module's kernel must not
keep the old callee."""

from __future__ import annotations

import pathlib

from coop_drake.numerics import kernel_cache
from coop_drake.numerics.kernel_cache import KERNEL_FOLDERS, STAMP_NAME, ensure_fresh_kernel_cache


def _fake_package(root: pathlib.Path) -> pathlib.Path:
    for folder in KERNEL_FOLDERS:
        (root / folder / "__pycache__").mkdir(parents=True)
        (root / folder / "mod.py").write_text(f"# {folder}\n")
        (root / folder / "__pycache__" / "mod.kernel-1.py311.nbi").write_bytes(b"index")
        (root / folder / "__pycache__" / "mod.kernel-1.py311.1.nbc").write_bytes(b"code")
        (root / folder / "__pycache__" / "mod.cpython-311.pyc").write_bytes(b"pyc")
    (root / "app").mkdir()
    (root / "app" / "cli.py").write_text("# not a kernel folder\n")
    return root


def test_stale_kernel_caches_are_removed_once_and_only_numba_files(tmp_path):
    pkg = _fake_package(tmp_path / "pkg")
    removed = ensure_fresh_kernel_cache(pkg)
    assert len(removed) == 2 * len(KERNEL_FOLDERS)  # no stamp yet: sources unknown
    for folder in KERNEL_FOLDERS:
        cache = pkg / folder / "__pycache__"
        assert (cache / STAMP_NAME).read_text().strip() == kernel_cache.kernel_source_digest(pkg)
        assert (cache / "mod.cpython-311.pyc").exists()  # Python's own cache is untouched
    (pkg / "law" / "__pycache__" / "mod.kernel-1.py311.nbi").write_bytes(b"index")  # numba caches again
    assert ensure_fresh_kernel_cache(pkg) == []  # same sources: the cache is kept
    (pkg / "app" / "cli.py").write_text("# edited\n")
    assert ensure_fresh_kernel_cache(pkg) == []  # not a kernel folder
    (pkg / "numerics" / "mod.py").write_text("# edited callee\n")
    removed = ensure_fresh_kernel_cache(pkg)
    assert removed == [pkg / "law" / "__pycache__" / "mod.kernel-1.py311.nbi"]  # the caller's cache goes too


def test_a_new_cache_folder_is_stamped_before_numba_writes(tmp_path):
    pkg = tmp_path / "pkg"
    for folder in KERNEL_FOLDERS:
        (pkg / folder).mkdir(parents=True)
        (pkg / folder / "mod.py").write_text("x = 1\n")
    assert ensure_fresh_kernel_cache(pkg) == []
    (pkg / "dynamics" / "__pycache__" / "mod.kernel-1.py311.nbi").write_bytes(b"index")
    assert ensure_fresh_kernel_cache(pkg) == []  # written after the stamp: current


def test_the_installed_package_is_stamped_with_its_sources():
    package = pathlib.Path(kernel_cache.__file__).resolve().parents[1]
    digest = kernel_cache.kernel_source_digest(package)
    for folder in KERNEL_FOLDERS:
        stamp = package / folder / "__pycache__" / STAMP_NAME
        if stamp.exists():  # absent only where the package folder is read-only
            assert stamp.read_text().strip() == digest
