"""The types of a configuration object built in Python, checked against its dataclass fields.

A scenario read from a file is typed by its schema as it is read; one built in Python
(``Scenario(time_step="0.001")``, ``dataclasses.replace(s, arms=3)``) is not, and a
wrong type would fail deep inside numpy or Drake. :func:`check_field_types` names the
field (``scenario.arms[0].nominal_q[2] must be a number, got '0' (a str)``).
"""

from __future__ import annotations

import dataclasses
import numbers
import os
import types
import typing
from collections.abc import Mapping

import numpy as np

from coop_drake.errors import ArgumentTypeError
from coop_drake.numerics.checks import describe_type

__all__ = ["check_field_types", "first_nan_field"]


_HINTS: dict[type, dict] = {}


def _hints(cls: type) -> dict:
    """The resolved annotations of a dataclass (cached per class)."""
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _check(value, hint, where: str, recurse: tuple) -> None:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:
            _check(value, options[0], where, recurse)
        return  # a union of several types: left to the object's own checks
    if hint is str:
        if not isinstance(value, (str, os.PathLike)):
            raise ArgumentTypeError(f"{where} must be a string, got {describe_type(value)}")
    elif hint is float or hint is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Real if hint is float else numbers.Integral):
            raise ArgumentTypeError(f"{where} must be {'a number' if hint is float else 'an integer'}, "
                                    f"got {describe_type(value)}")
    elif origin is list:
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (list, tuple, np.ndarray)) or (
                isinstance(value, np.ndarray) and value.ndim == 0):
            raise ArgumentTypeError(f"{where} must be a list, got {describe_type(value)}")
        for i, item in enumerate(value):
            _check(item, args[0] if args else typing.Any, f"{where}[{i}]", recurse)
    elif origin is dict:
        if not isinstance(value, Mapping):
            raise ArgumentTypeError(f"{where} must be a mapping, got {describe_type(value)}")
        for key, item in value.items():
            _check(key, args[0], f"{where} key", recurse)
            _check(item, args[1], f"{where}.{key}", recurse)
    elif isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if not isinstance(value, hint):
            raise ArgumentTypeError(f"{where} must be a {hint.__name__}, got {describe_type(value)}")
        if hint in recurse:
            check_field_types(value, where, recurse)


def check_field_types(obj, where: str, recurse: tuple = ()) -> None:
    """Checks each field of the dataclass ``obj`` against its annotation (str, float, int, lists,
    mappings, ``X | None``, and nested dataclasses: an instance of the class; the fields of those in
    ``recurse`` too). Other annotations are left to the object's own checks.

    Raises:
        ArgumentTypeError: (a TypeError and a ValueError) naming ``where.field`` and the value.
    """
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        hint = hints.get(f.name)
        if hint is not None:
            _check(getattr(obj, f.name), hint, f"{where}.{f.name}", recurse)


def first_nan_field(value, where: str) -> str | None:
    """The path (``where.controller.joint_damping[0]``) of the first NaN in ``value``: a number,
    a list / tuple / mapping of them or a dataclass, searched through; None when there is none.
    (No field of a scenario takes NaN: its value is never a choice, always a mistake.)"""
    if isinstance(value, float) or isinstance(value, np.floating):
        return where if value != value else None
    if isinstance(value, np.ndarray) and value.dtype.kind == "f":
        bad = np.argwhere(np.isnan(value))
        return f"{where}{list(bad[0])}" if bad.size else None
    if isinstance(value, (list, tuple)):
        items = enumerate(value)
        return next((p for i, v in items if (p := first_nan_field(v, f"{where}[{i}]")) is not None), None)
    if isinstance(value, Mapping):
        return next((p for k, v in value.items() if (p := first_nan_field(v, f"{where}.{k}")) is not None), None)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return next((p for f in dataclasses.fields(value)
                     if (p := first_nan_field(getattr(value, f.name), f"{where}.{f.name}")) is not None), None)
    return None
