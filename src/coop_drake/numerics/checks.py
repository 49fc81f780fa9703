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


def positive_seconds(name: str, value) -> float:
    """``value`` as a finite number of seconds > 0 (a duration, a period, a step), or a ValueError
    naming ``name``: ``duration must be a finite number of seconds > 0, got -1.0``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number of seconds > 0, got {value!r}") from None
    if not (np.isfinite(x) and x > 0.0):
        raise ValueError(f"{name} must be a finite number of seconds > 0, got {value!r}")
    return x
