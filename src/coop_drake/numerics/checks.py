"""Argument checks shared by the pure-math modules: clear errors naming the argument."""

import numpy as np

from coop_drake.numerics.array_types import ArrayLike, FloatArray


def check_finite(name: str, a: ArrayLike) -> None:
    """Raises ValueError naming ``name`` if ``a`` has a NaN or infinite entry."""
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or infinite entries")


def finite_vector(name: str, x: ArrayLike, size: int) -> FloatArray:
    """``x`` as a float vector of length ``size`` with finite entries, or a ValueError."""
    v: FloatArray = np.asarray(x, dtype=np.float64)
    if v.shape != (size,):
        raise ValueError(f"{name} must be a vector of size {size}, got shape {v.shape}")
    check_finite(name, v)
    return v


def positive_seconds(name: str, value: object) -> float:
    """``value`` as a finite number of seconds > 0 (a duration, a period, a step), or a ValueError
    naming ``name``: ``duration must be a finite number of seconds > 0, got -1.0``."""
    try:
        x = float(value)  # type: ignore[arg-type]  # any value: float() decides, its TypeError becomes ours
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number of seconds > 0, got {value!r}") from None
    if not (np.isfinite(x) and x > 0.0):
        raise ValueError(f"{name} must be a finite number of seconds > 0, got {value!r}")
    return x
