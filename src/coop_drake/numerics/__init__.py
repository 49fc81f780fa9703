"""Numerics: argument checks and small dense linear algebra (6 x 6 and below).

The lowest layer: imports numpy and numba only. Importing it first makes sure numba's
cache of the package's kernels matches their sources (:mod:`.kernel_cache`).
"""

from coop_drake.numerics.kernel_cache import ensure_fresh_kernel_cache as _ensure_fresh_kernel_cache

_ensure_fresh_kernel_cache()
