"""Argument checks shared by the pure-math modules: clear errors naming the argument."""

import numpy as np

from coop_drake.numerics.array_types import ArrayLike, FloatArray


def check_finite(name: str, a: FloatArray) -> None:
    """Raises ValueError naming ``name`` if ``a`` has a NaN or infinite entry."""
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or infinite entries")


def finite_vector(name: str, x: ArrayLike, size: int) -> FloatArray:
    """``x`` as a float vector of length ``size`` with finite entries, or a ValueError."""
    v: FloatArray = np.asarray(x, dtype=float)
    if v.shape != (size,):
        raise ValueError(f"{name} must be a vector of size {size}, got shape {v.shape}")
    check_finite(name, v)
    return v
