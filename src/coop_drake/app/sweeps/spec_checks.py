"""Checks of a sweep spec made before any value or trial is (:func:`~coop_drake.app.sweeps.spec.load_spec`):
the number of trials, counted from the axes' sizes, fields given twice, and the spec's keys, numbers and seeds."""

from __future__ import annotations

import difflib
import math
import typing

from coop_drake.errors import SweepError

if typing.TYPE_CHECKING:  # this module stays light: commands.py reads DEFAULT_MAX_TRIALS when the CLI starts
    from coop_drake.app.sweeps.paths import FieldPath
    from coop_drake.config.scenario import Scenario

__all__ = ["check_count", "check_distinct", "trial_count", "DEFAULT_MAX_TRIALS", "unknown_keys", "mapping", "number",
           "seed", "pair"]

#: The most trials a spec may make unless ``--max-trials`` says otherwise. On the 2-core
#: machine the project is measured on, checking one trial's scenario takes ~55 ms and its
#: resolved YAML holds ~2.6 kB: 10,000 trials are checked in ~9 min, held in ~30 MB and run
#: (two at a time, a second or more each) in hours; ten times as many would be checked for
#: an hour and a half before the first one runs.
DEFAULT_MAX_TRIALS = 10_000


def trial_count(sizes: list[int], combine: str, seeds: int) -> int:
    """The trials of axes of ``sizes`` (their product, or one size for ``zip``) x ``seeds``."""
    if not sizes:
        return seeds
    return (math.prod(sizes) if combine == "product" else sizes[0]) * seeds


def check_count(source: str, axes: dict, combine: str, seeds: int, max_trials: int) -> None:
    """Refuses a spec of more than ``max_trials`` trials, counted from the axes' sizes (no
    value made, no trial built)."""
    count = trial_count(list(axes.values()), combine, seeds)
    if count <= max_trials:
        return
    sizes = [f"{n:,} ({t})" for t, n in axes.items()]
    how = (" x ".join(sizes) if combine == "product" else f"zip of {sizes[0]}") if sizes else "no axis"
    raise SweepError(f"{source}: {count:,} trials ({how}{f' x {seeds:,} seeds' if seeds != 1 else ''}), more than "
                     f"--max-trials {max_trials:,}; make the axes coarser, or raise --max-trials if the machine "
                     "can run that many")


def _step_key(steps: tuple, base: Scenario) -> tuple:
    """A path's steps with an arm named by its name written as its index in ``base``, so that
    two spellings of one field compare equal."""
    names = [arm.name for arm in base.arms]
    out = []
    for i, (kind, key) in enumerate(steps):
        if kind == "index" and isinstance(key, str) and steps[:i] == (("field", "arms"),) and key in names:
            key = names.index(key)
        out.append((kind, key))
    return tuple(out)


def check_distinct(source: str, named: list[tuple[str, FieldPath]], base: Scenario) -> None:
    """Refuses two entries (``set``, ``axes``, ``seed_path``, ``tune.parameters``) that name one
    field, or a field and a part of it (one would silently overwrite the other)."""
    # Sorted, a field comes right before the fields inside it: if two entries overlap, two
    # neighbours do (n log n, for a spec of many thousands of entries).
    keys = sorted(((_sortable(_step_key(path.steps, base)), i, where, path) for i, (where, path) in enumerate(named)),
                  key=lambda k: (k[0], k[1]))
    for (key_a, i, where_a, a), (key_b, j, where_b, b) in zip(keys, keys[1:]):
        if key_b[:len(key_a)] == key_a:
            if j < i:  # named in the order the spec gives them
                (where_a, a), (where_b, b) = (where_b, b), (where_a, a)
            what = "the same field" if key_a == key_b else "overlapping fields"
            raise SweepError(f"{source}: {where_a} {str(a)!r} and {where_b} {str(b)!r} name {what}; "
                             "give each field once")


def _sortable(steps: tuple) -> tuple:
    """Steps that sort whatever their keys (an index's int, an unknown arm name's str)."""
    return tuple((kind, isinstance(key, str), key if isinstance(key, str) else f"{key:020d}")
                 for kind, key in steps)


def _short(value) -> str:
    shown = repr(value)
    return shown if len(shown) <= 60 else shown[:57] + "..."


def unknown_keys(data: dict, known, where: str) -> None:
    for key in data:
        if key not in known:
            close = difflib.get_close_matches(str(key), list(known), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SweepError(f"{where}: unknown key {key!r}{hint}; known keys: {', '.join(known)}")


def mapping(data, known, where: str, what: str) -> dict:
    """``data`` checked to be a mapping (``what`` it should hold) with only ``known`` keys."""
    if not isinstance(data, dict):
        raise SweepError(f"{where} must be {what} with the keys {', '.join(known)}")
    unknown_keys(data, known, where)
    return data


def number(value, where: str, integer: bool = False):
    ok = isinstance(value, int) if integer else isinstance(value, (int, float))
    if ok and not integer and not isinstance(value, bool):
        try:
            ok = math.isfinite(value)
        except OverflowError:  # an integer beyond any float
            ok = False
    if isinstance(value, bool) or not ok:
        raise SweepError(f"{where} must be {'an integer' if integer else 'a finite number'}, got {_short(value)}")
    return value


def seed(value, where: str, bound: int = 2**63) -> int:
    """A seed: an integer in [0, ``bound``) (numpy's generators refuse negative ones)."""
    number(value, where, integer=True)
    if not 0 <= value < bound:
        raise SweepError(f"{where} must be an integer in [0, {bound:,}), got {_short(value)}")
    return value


def pair(value, where: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise SweepError(f"{where} must be [low, high], got {_short(value)}")
    lo, hi = (number(v, where) for v in value)
    if not lo <= hi:
        raise SweepError(f"{where}: low {lo} is above high {hi}")
    return float(lo), float(hi)
