"""Argument checks shared by the pure-math modules: clear errors naming the argument."""

import numpy as np


def check_finite(name: str, a: np.ndarray) -> None:
    """Raises ValueError naming ``name`` if ``a`` has a NaN or infinite entry."""
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or infinite entries")


def finite_vector(name: str, x, size: int) -> np.ndarray:
    """``x`` as a float vector of length ``size`` with finite entries, or a ValueError."""
    x = np.asarray(x, dtype=float)
    if x.shape != (size,):
        raise ValueError(f"{name} must be a vector of size {size}, got shape {x.shape}")
    check_finite(name, x)
    return x
