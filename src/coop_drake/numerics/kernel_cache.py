"""Keeps numba's on-disk cache of the package's compiled kernels consistent with the source.

numba (``cache=True``) stores each kernel's machine code in the ``__pycache__`` folder
beside its module and decides whether it is stale from that one module file. A kernel
that inlines a kernel of ANOTHER module (the law calls the Cholesky inverse of
:mod:`coop_drake.numerics.dense`, the forward kinematics of
:mod:`coop_drake.dynamics.compiled_chain`, the generated layout views …) keeps the old
callee after that other file changes: silently wrong results after an edit or an
upgrade that leaves the cache folders behind.

:func:`ensure_fresh_kernel_cache` therefore stamps each kernel folder's ``__pycache__``
with a digest of the sources of all kernel folders and deletes numba's cache files
(``*.nbi``, ``*.nbc``) there when the digest differs, before any kernel is loaded (it
runs when :mod:`coop_drake.numerics` is imported, which every kernel module does
first). The price is one recompilation (about 20 s) after any change to those files.
Where the package folder is read-only numba keeps its cache elsewhere (its user-wide
cache folder or ``NUMBA_CACHE_DIR``); that location is not managed here.
"""

from __future__ import annotations

import hashlib
import pathlib

__all__ = ["KERNEL_FOLDERS", "STAMP_NAME", "kernel_source_digest", "ensure_fresh_kernel_cache"]

#: The package folders whose modules define or feed compiled kernels.
KERNEL_FOLDERS = ("numerics", "geometry", "dynamics", "trajectories", "law", "systems")
#: The stamp file written into each kernel folder's ``__pycache__``.
STAMP_NAME = "coop_drake_kernel_sources.sha256"

_PACKAGE = pathlib.Path(__file__).resolve().parents[1]


def kernel_source_digest(package: pathlib.Path = _PACKAGE) -> str:
    """SHA-256 over the relative paths and contents of every ``.py`` file in the kernel folders."""
    digest = hashlib.sha256()
    for folder in KERNEL_FOLDERS:
        for path in sorted((package / folder).rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            digest.update(path.relative_to(package).as_posix().encode())
            digest.update(b"\0")
            digest.update(path.read_bytes())
            digest.update(b"\0")
    return digest.hexdigest()


def ensure_fresh_kernel_cache(package: pathlib.Path = _PACKAGE) -> list[pathlib.Path]:
    """Deletes numba cache files compiled from other sources than the current ones.

    Returns the deleted files. Folders that cannot be written are left alone (numba
    does not cache there either).
    """
    digest = kernel_source_digest(package)
    removed = []
    for folder in KERNEL_FOLDERS:
        cache = package / folder / "__pycache__"
        stamp = cache / STAMP_NAME
        try:
            if stamp.read_text(encoding="ascii").strip() == digest:
                continue
        except (OSError, UnicodeDecodeError):
            pass
        try:
            cache.mkdir(exist_ok=True)  # stamped before numba writes anything into it
            for path in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
                path.unlink()
                removed.append(path)
            stamp.write_text(digest + "\n", encoding="ascii")
        except OSError:  # read-only install: numba caches elsewhere
            continue
    return removed
