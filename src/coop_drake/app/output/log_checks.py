"""What a log read back must be before anything uses it: every check of
:func:`~coop_drake.app.output.log.load_log` (a ``log.npz`` archive, a streamed log's
files, the signals and metadata of both), each failure a :class:`LogError` naming the
file, the member or signal, and what is wrong.

A log of the project (``simulate``'s, ``control``'s, a sweep trial's, a streamed one,
finished, interrupted or killed) passes; anything else is refused by name: an empty,
damaged or half-written file, another program's ``.npz``, a log of a newer format,
arrays that disagree in length, times that are not finite or go back, metadata that
do not fit the signals (:class:`~coop_drake.errors.LogError`, re-exported here).
"""

from __future__ import annotations

import json
import os
import re
import stat
from pathlib import Path

import numpy as np

from coop_drake.config.yaml_loading import not_utf8
from coop_drake.errors import LogError

__all__ = ["NPZ_FORMAT", "LogError", "check_format", "check_npz_members", "check_signal_arrays", "check_times",
           "check_same_samples", "check_dimensions", "describe_read_error", "meta_value", "read_json", "regular_file"]

#: The ``meta/format`` entry of a ``log.npz`` this version writes (a log without one was
#: written before the entry existed: it is read as this format).
NPZ_FORMAT = "coop_drake.log/1"
#: The metadata every ``log.npz`` of the project holds (an ``.npz`` without any of them is
#: another program's).
_NPZ_MARKERS = ("meta/format", "meta/scenario", "meta/status")


def format_version(tag: str, family: str) -> int | None:
    """The version number of a format tag ``"<family>/<n>"`` (None for another family)."""
    match = re.fullmatch(re.escape(family) + r"/(\d+)", tag)
    return int(match.group(1)) if match else None


def check_format(where, tag, expected: str) -> None:
    """Refuses a format tag other than ``expected`` (a newer version of it: says to upgrade)."""
    if tag == expected:
        return
    family, _, version = expected.rpartition("/")
    found = format_version(str(tag), family) if isinstance(tag, str) else None
    if found is not None and found > int(version):
        raise LogError(f"{where}: written in format {tag}, newer than this coop_drake reads ({expected}); "
                       "read it with the newer coop_drake that wrote it, or upgrade")
    if found is not None:
        raise LogError(f"{where}: written in format {tag}, older than this coop_drake reads ({expected}); "
                       "read it with the coop_drake that wrote it")
    raise LogError(f"{where}: format {tag!r} is not a coop_drake log's (expected {expected!r})")


def describe_read_error(err: OSError) -> str:
    """Why a file could not be read, in a few words."""
    if isinstance(err, PermissionError):
        return "permission denied"
    if isinstance(err, IsADirectoryError):
        return "a folder, not a file"
    return err.strerror or str(err)


def regular_file(path: Path, what: str = "log file") -> int:
    """The size of ``path``, which must be a readable regular file (not a folder, a FIFO, a
    device: reading one could block forever)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise LogError(f"{path}: no such {what}") from None
    except OSError as err:
        raise LogError(f"{path}: cannot be read: {describe_read_error(err)}") from None
    if stat.S_ISDIR(st.st_mode):
        raise LogError(f"{path}: a folder, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise LogError(f"{path}: not a regular file (a FIFO, socket or device), not a {what}")
    if not os.access(path, os.R_OK):
        raise LogError(f"{path}: cannot be read: permission denied")
    return int(st.st_size)


#: The largest stream header or status read (bytes): a header of 30 signals of 200 columns is ~100 kB.
MAX_JSON_BYTES = 16 * 2**20


def read_json(path: Path, what: str) -> dict:
    """The JSON object in ``path`` (a stream's header or status), or a LogError naming the file."""
    size = regular_file(path, what)
    if size > MAX_JSON_BYTES:
        raise LogError(f"{path}: {size} bytes, more than the {MAX_JSON_BYTES} of any {what}: the file is damaged "
                       "or not one")
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as err:
        raise LogError(f"{path}: cannot be read: {describe_read_error(err)}") from None
    except UnicodeDecodeError as err:
        raise LogError(f"{path}: {not_utf8(err)}: the {what} is damaged") from None
    if not text.strip():
        raise LogError(f"{path}: the file is empty: the {what} is damaged")
    try:
        data = json.loads(text)
    except ValueError as err:
        line = f"line {err.lineno} column {err.colno}: " if isinstance(err, json.JSONDecodeError) else ""
        raise LogError(f"{path}: not valid JSON ({line}{getattr(err, 'msg', err)}): the {what} is damaged") from None
    if not isinstance(data, dict):
        raise LogError(f"{path}: holds a JSON {type(data).__name__}, not an object: the {what} is damaged")
    return data


def check_npz_members(path: Path, names: list[str]) -> None:
    """Refuses an ``.npz`` that is not a coop_drake log (none of its metadata; its format tag is
    :func:`check_format`'s)."""
    if not any(marker in names for marker in _NPZ_MARKERS):
        shown = ", ".join(repr(n) for n in names[:4]) + (", …" if len(names) > 4 else "")
        raise LogError(f"{path}: a numpy archive of {len(names)} array(s) ({shown or 'none'}) but not a coop_drake "
                       f"log (it has no {', '.join(_NPZ_MARKERS[1:])}): give a log.npz written by coop-drake")


def check_signal_arrays(where, name: str, times, values, unit, labels) -> None:
    """One signal's arrays: times (N,) and values (N, width) of real numbers, a unit, one label per column."""
    times, values = np.asarray(times), np.asarray(values)
    if times.ndim != 1 or times.dtype.kind not in "fiu":
        raise LogError(f"{where}: signal {name!r}: its times are a {times.dtype} array of shape {times.shape}, "
                       "not a vector of numbers")
    if values.ndim != 2 or values.dtype.kind not in "fiub":
        raise LogError(f"{where}: signal {name!r}: its values are a {values.dtype} array of shape {values.shape}, "
                       "not a (samples, columns) array of numbers")
    if values.shape[1] == 0:
        raise LogError(f"{where}: signal {name!r} has no columns")
    if values.shape[0] != times.shape[0]:
        raise LogError(f"{where}: signal {name!r} has {values.shape[0]} rows of values for {times.shape[0]} times: "
                       "its arrays disagree in length (a damaged log)")
    if len(labels) != values.shape[1]:
        raise LogError(f"{where}: signal {name!r} has {len(labels)} labels for {values.shape[1]} columns")
    if not isinstance(unit, str):
        raise LogError(f"{where}: signal {name!r}: its unit is not a text")


def check_times(where, what: str, times) -> None:
    """Sample times (of ``what``: a signal, or a stream's times file) that are finite and never go back."""
    t = np.asarray(times, dtype=float)
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise LogError(f"{where}: {what}: sample {int(bad[0])} has time {t[bad[0]]} (the times must be finite): "
                       "a damaged log")
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        k = int(back[0])
        raise LogError(f"{where}: {what}: the time goes back from {t[k]:g} s (sample {k}) to {t[k + 1]:g} s: "
                       "a damaged log")


def check_same_samples(where, signals: dict) -> None:
    """Every signal has the same sample times (the log's readers assume it)."""
    first = None
    for name, s in signals.items():
        if first is None:
            first = (name, s.times)
            continue
        if s.times.shape != first[1].shape:
            raise LogError(f"{where}: signal {name!r} has {s.times.shape[0]} samples, {first[0]!r} "
                           f"{first[1].shape[0]}: the arrays disagree in length (a damaged log)")
        if s.times is not first[1] and not np.array_equal(s.times, first[1]):
            raise LogError(f"{where}: signals {name!r} and {first[0]!r} have different sample times (a damaged log)")


def check_dimensions(where, log) -> None:
    """The metadata fit each other and the signals: one dof count per arm, one joint name and
    limit per joint, and every signal of the signal table as wide as the arms make it."""
    from coop_drake.law.signals import SIGNALS, SignalDimensions

    k, n = len(log.arm_names), int(sum(log.dofs))
    if len(log.dofs) != k:
        raise LogError(f"{where}: meta/dofs has {len(log.dofs)} entries for {k} arm(s) in meta/arm_names")
    if any(d < 0 for d in log.dofs):
        raise LogError(f"{where}: meta/dofs {list(log.dofs)} holds a negative joint count")
    per_joint = {"meta/joint_names": log.joint_names, "meta/effort_limits": log.effort_limits,
                 "meta/velocity_limits": log.velocity_limits}
    for field, value in per_joint.items():
        if value is not None and len(value) != n:
            raise LogError(f"{where}: {field} has {len(value)} entries for the {n} joints of meta/dofs")
    if not k:
        return
    dims = SignalDimensions(tuple(log.arm_names), tuple(int(d) for d in log.dofs),
                            ("",) * int(np.size(log.true_robot_parameters)))
    for spec in SIGNALS:
        s = log.signals.get(spec.name)
        if s is not None and s.values.shape[1] != spec.size(dims):
            raise LogError(f"{where}: signal {spec.name!r} has {s.values.shape[1]} columns; the log's {k} arm(s) "
                           f"with {n} joints and {dims.s_r} robot parameters make it {spec.size(dims)} "
                           f"({spec.size}): its metadata and signals disagree")


def meta_value(where, meta: dict, key: str, convert, default):
    """``convert(meta[key])`` (``default`` when absent), or a LogError naming the field."""
    if meta.get(key) is None:
        return default
    try:
        return convert(meta[key])
    except (TypeError, ValueError, OverflowError):
        raise LogError(f"{where}: meta/{key} = {str(meta[key])[:80]!r} is not what a log holds there") from None

