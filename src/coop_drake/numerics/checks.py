"""Argument checks shared by the pure-math modules: clear errors naming the argument."""

import numbers

import numpy as np

from coop_drake.errors import ArgumentTypeError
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


def describe_type(value: object) -> str:
    """``"'2' (a str)"``: a value and its type, for the messages."""
    text = repr(value)
    kind = type(value).__name__
    return f"{text if len(text) <= 80 else text[:77] + '...'} ({'an' if kind[0] in 'aeiouAEIOU' else 'a'} {kind})"


def require_type(name: str, value: object, types: type | tuple[type, ...], what: str) -> None:
    """Raises :class:`ArgumentTypeError` naming ``name`` unless ``value`` is an instance of ``types``
    (``what`` says what it must be: ``"a Scenario (from load_scenario)"``)."""
    if not isinstance(value, types):
        raise ArgumentTypeError(f"{name} must be {what}, got {describe_type(value)}")


def real_number(name: str, value: object) -> float:
    """``value`` as a float if it is a real number (not a bool, a string or an array), else an
    :class:`ArgumentTypeError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ArgumentTypeError(f"{name} must be a number, got {describe_type(value)}")
    return float(value)


def positive_seconds(name: str, value: object) -> float:
    """``value`` as a finite number of seconds > 0 (a duration, a period, a step), or a ValueError
    naming ``name``: ``duration must be a finite number of seconds > 0, got -1.0`` (an
    :class:`ArgumentTypeError`, also a TypeError, for a value that is not a number: ``'2'``, True)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ArgumentTypeError(f"{name} must be a finite number of seconds > 0, got {value!r}")
    x = float(value)
    if not (np.isfinite(x) and x > 0.0):
        raise ValueError(f"{name} must be a finite number of seconds > 0, got {value!r}")
    return x
