"""Dotted paths over the fields of a :class:`~coop_drake.config.scenario.Scenario`.

A path names one field of the scenario dataclasses, ``.`` between fields and ``[i]``
for an entry of a list: ``controller.gamma``, ``controller.joint_damping[2]``,
``faults.wrench_noise_std[0]``, ``arms[1].grasp_pose.xyz[0]``. An entry of a list of
arms may also be named by the arm's name: ``arms[left].base_pose.xyz[1]``.

:func:`parse_path` checks a path against the dataclasses' type hints (an unknown field
is refused with the nearest valid names, from :mod:`difflib`); :func:`set_path` writes a
value into a scenario after checking its type against the field's and, for a list
entry, the index against the list in that scenario. A path into an optional section
that the scenario leaves out (``faults:``) creates that section with its defaults.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing

from coop_drake.config.scenario import Scenario
from coop_drake.errors import SweepError

__all__ = ["FieldPath", "parse_path", "set_path", "get_path", "check_value", "short_repr"]

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[[^\[\]]+\])*)$")
_INDEX = re.compile(r"\[([^\[\]]+)\]")
#: Scenario fields that a sweep may not change (set by the loader, or the trial's identity).
_FIXED_FIELDS = ("base_dir",)


@dataclasses.dataclass(frozen=True)
class FieldPath:
    """A checked path: ``steps`` are ``("field", name)`` or ``("index", int | arm name)``;
    ``leaf`` is the type hint of the field or entry it names."""

    text: str
    steps: tuple
    leaf: typing.Any

    def __str__(self) -> str:
        return self.text


def _unwrap_optional(hint: typing.Any) -> tuple[typing.Any, bool]:
    """``Optional[X]`` or ``X | None`` -> ``(X, True)``; anything else -> ``(hint, False)``."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return hint, False


_FIELDS: dict = {}


def _fields(cls) -> dict:
    """A dataclass's field names -> type hints (cached: ``get_type_hints`` is slow, and a
    spec may hold thousands of paths)."""
    if cls not in _FIELDS:
        hints = typing.get_type_hints(cls)
        _FIELDS[cls] = {f.name: hints[f.name] for f in dataclasses.fields(cls)}
    return _FIELDS[cls]


def _describe(hint) -> str:
    hint, _ = _unwrap_optional(hint)
    if dataclasses.is_dataclass(hint):
        return f"a section ({typing.cast(type, hint).__name__}) with the fields {', '.join(_fields(hint))}"
    if typing.get_origin(hint) is list:
        return f"a list of {_describe(typing.get_args(hint)[0])}"
    return {float: "a number", int: "an integer", str: "a string", bool: "a boolean"}.get(hint, str(hint))


def parse_path(text: str, where: str = "") -> FieldPath:
    """Checks a dotted path against the Scenario dataclasses and returns it parsed.

    Raises:
        SweepError: a segment names no field (the nearest valid names are given), an
            index follows a field that is not a list, or the path is malformed.
    """
    label = f"{where}: " if where else ""
    if not isinstance(text, str) or not text:
        raise SweepError(f"{label}an axis path must be a non-empty string like 'controller.gamma', got {text!r}")
    hint, steps, walked = Scenario, [], ""
    for segment in text.split("."):
        m = _SEGMENT.match(segment)
        if m is None:
            raise SweepError(f"{label}path {text!r}: {segment!r} is not a field name with optional [index] parts")
        name, indices = m.group(1), _INDEX.findall(m.group(2))
        cls, _ = _unwrap_optional(hint)
        if not dataclasses.is_dataclass(cls):
            raise SweepError(f"{label}path {text!r}: {walked or 'the scenario'} is {_describe(hint)}, it has no "
                             f"field {name!r}")
        fields = _fields(cls)
        if name not in fields or (cls is Scenario and name in _FIXED_FIELDS):
            valid = [f for f in fields if not (cls is Scenario and f in _FIXED_FIELDS)]
            close = difflib.get_close_matches(name, valid, n=3, cutoff=0.5)
            hint_text = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
            raise SweepError(f"{label}path {text!r}: {walked or 'the scenario'} has no field {name!r}{hint_text} "
                             f"(its fields: {', '.join(valid)})")
        hint = fields[name]
        steps.append(("field", name))
        walked = f"{walked}.{name}" if walked else name
        for index in indices:
            if typing.get_origin(hint) is not list:
                raise SweepError(f"{label}path {text!r}: {walked} is {_describe(hint)}, not a list; it takes no "
                                 f"[{index}]")
            (item,) = typing.get_args(hint)
            index = index.strip()
            if re.fullmatch(r"-?\d+", index):
                number = int(index)
                if number < 0:
                    raise SweepError(f"{label}path {text!r}: index [{index}] must be >= 0")
                key: int | str = number
            elif dataclasses.is_dataclass(item) and "name" in _fields(item):
                key = index
            else:
                raise SweepError(f"{label}path {text!r}: [{index}] of {walked} must be an integer index")
            steps.append(("index", key))
            walked = f"{walked}[{index}]"
            hint = item
    return FieldPath(text, tuple(steps), hint)


def check_value(path: FieldPath, value, where: str = ""):
    """Returns ``value`` converted to the field's type (an int for a number field becomes a float).

    Raises:
        SweepError: the value has the wrong type for the field (both are named), or is a
            number that is not finite (NaN, an infinity, an integer too large for a float).
    """
    def convert(hint, v):
        hint, optional = _unwrap_optional(hint)
        if v is None and optional:
            return None
        if hint is float:
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                try:
                    number = float(v)
                except OverflowError:
                    number = math.inf
                if not math.isfinite(number):
                    raise SweepError(f"{where}{path}: the value {short_repr(v)} is not a finite number (NaN and "
                                     "infinities are refused)")
                return number
        elif hint is int:
            if isinstance(v, int) and not isinstance(v, bool):
                return v
        elif hint is str:
            if isinstance(v, str):
                return v
        elif typing.get_origin(hint) is list:
            if isinstance(v, (list, tuple)):
                (item,) = typing.get_args(hint)
                return [convert(item, x) for x in v]
        elif dataclasses.is_dataclass(hint):
            raise SweepError(f"{where}{path}: names {_describe(hint)}; give a path to one of its fields")
        raise TypeError

    try:
        return convert(path.leaf, value)
    except TypeError:
        raise SweepError(f"{where}{path}: the value {short_repr(value)} ({type(value).__name__}) is not "
                         f"{_describe(path.leaf)}") from None


def short_repr(value) -> str:
    """``repr(value)``, cut to 60 characters."""
    shown = repr(value)
    return shown if len(shown) <= 60 else shown[:57] + "..."


def _render(steps) -> str:
    """The text of a sequence of steps (``controller.joint_damping[2]``)."""
    text = ""
    for kind, key in steps:
        text = (f"{text}.{key}" if text else key) if kind == "field" else f"{text}[{key}]"
    return text


def _list_index(items: list, key, path: FieldPath, walked: str) -> int:
    """The position in ``items`` of an integer index or an entry's name (checked)."""
    if isinstance(key, str):
        names = [getattr(x, "name", None) for x in items]
        if key not in names:
            raise SweepError(f"{path}: {walked} has no entry named {key!r} (names: {', '.join(map(str, names))})")
        return names.index(key)
    if key >= len(items):
        raise SweepError(f"{path}: {walked} has {len(items)} entries in this scenario, so [{key}] does not exist")
    return key


def _walk(scenario: Scenario, path: FieldPath, create: bool):
    """The object that holds the path's last step (None inside an absent optional section
    unless ``create``, which makes that section with its defaults)."""
    obj: typing.Any = scenario  # then each step's section, list or list entry
    for i, (kind, key) in enumerate(path.steps[:-1]):
        if kind == "index":
            obj = obj[_list_index(obj, key, path, _render(path.steps[:i]))]
            continue
        child = getattr(obj, key)
        if child is None and create:
            hint, _ = _unwrap_optional(_fields(type(obj))[key])
            child = hint()
            setattr(obj, key, child)
        if child is None:
            return None
        obj = child
    return obj


def get_path(scenario: Scenario, path: FieldPath):
    """The value at ``path`` in ``scenario`` (None inside an absent optional section).

    Raises:
        SweepError: a list index that this scenario's list does not have.
    """
    obj = _walk(scenario, path, create=False)
    if obj is None:
        return None
    kind, key = path.steps[-1]
    if kind == "field":
        return getattr(obj, key)
    return obj[_list_index(obj, key, path, _render(path.steps[:-1]))]


def set_path(scenario: Scenario, path: FieldPath, value, where: str = "") -> None:
    """Writes ``value`` (checked with :func:`check_value`) at ``path`` in ``scenario`` (in place).

    Raises:
        SweepError: a wrong type, or a list index that this scenario's list does not have.
    """
    value = check_value(path, value, where)
    obj = _walk(scenario, path, create=True)
    kind, key = path.steps[-1]
    if kind == "field":
        setattr(obj, key, value)
    else:
        obj[_list_index(obj, key, path, f"{where}{_render(path.steps[:-1])}")] = value
