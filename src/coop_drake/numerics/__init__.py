"""Numerics: argument checks and small dense linear algebra (6 x 6 and below).

The lowest layer: imports numpy and numba only. Importing it first puts numba's cache
of the package's kernels in the per-user cache folder, keyed by their sources
(:mod:`.kernel_cache`), before any kernel is defined.
"""

from coop_drake.numerics.kernel_cache import install as _install_kernel_cache

_install_kernel_cache()
