"""A run's log as one tidy table: a pandas DataFrame or a CSV file.

One row per sample of one component of one signal, with the columns
:data:`TIDY_COLUMNS` = ``time`` (s), ``signal`` (e.g. ``actuation``), ``component``
(the signal's column label, e.g. ``left/tau3``), ``value`` and ``unit`` (the
component's own unit, e.g. ``m`` for ``load_state/x`` and ``m/s`` for
``load_state/vx``; :func:`component_units`).

:func:`log_to_pandas` (also :meth:`SimulationLog.to_pandas
<coop_drake.app.simulation.SimulationLog.to_pandas>`) needs pandas, an optional
dependency (``pip install "coop_drake[data]"``), imported only when called.
:func:`write_csv` writes the same table with the standard library only, block by
block (a streamed log is never read into memory whole); values are written with
Python's shortest round-trip ``repr``, so reading the file back gives the logged
floats exactly.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from coop_drake.app.output.files import atomic_write

#: The columns of the tidy table, in order.
TIDY_COLUMNS = ("time", "signal", "component", "value", "unit")

#: Column counts of the " | "-separated parts of a signal's unit, for signals whose
#: parts are not simply a repeated pattern (see :func:`component_units`).
_UNIT_PART_WIDTHS = {
    "load_state": (4, 3, 3, 3),
    "desired_load_state": (3, 4, 3, 3, 3, 3),
}
#: Units of the parameter entries, from the last part of their label (``….m``, ``….hx``, …).
_PARAMETER_UNITS = {"m": "kg", "hx": "kg·m", "hy": "kg·m", "hz": "kg·m", "armature": "kg·m²",
                    "friction": "N·m·s"}


def component_units(name: str, signal) -> list[str]:
    """The unit of each column of a logged signal.

    A signal's ``unit`` lists the units of consecutive groups of columns separated
    by ``" | "`` (``"m | rad"``: 3 positions then 3 angles). The groups are: the
    widths in :data:`_UNIT_PART_WIDTHS` for the load states; two halves for
    ``[q; q̇]`` (``rad | rad/s``); otherwise equal groups repeated along the columns
    (``N | N·m`` of a 6k wrench vector: 3 forces, 3 moments, per arm). The
    parameter estimates' units come from each entry's label (kg, kg·m, kg·m²,
    armature kg·m², friction N·m·s; the units of revolute joints). A single-part
    unit applies to every column.
    """
    width = signal.values.shape[1] if signal.values.ndim == 2 else 1
    if name == "parameter_estimates":
        return [_PARAMETER_UNITS.get(label.rsplit(".", 1)[-1].rsplit("/", 1)[-1], "kg·m²")
                for label in signal.labels]
    parts = [p.strip() for p in signal.unit.split(" | ")]
    if len(parts) == 1:
        return [signal.unit] * width
    widths = _UNIT_PART_WIDTHS.get(name)
    if widths is not None and sum(widths) == width:
        return [unit for unit, w in zip(parts, widths) for _ in range(w)]
    if name.endswith("arm_state") and len(parts) == 2 and width % 2 == 0:
        return [parts[0]] * (width // 2) + [parts[1]] * (width // 2)
    group = 3 if width % (3 * len(parts)) == 0 else 1
    if width % (group * len(parts)) == 0:
        return [parts[(c // group) % len(parts)] for c in range(width)]
    return [signal.unit] * width


def _selected(log, signals) -> list[str]:
    names = list(log.signals) if signals is None else list(signals)
    unknown = [n for n in names if n not in log.signals]
    if unknown:
        raise KeyError(f"the log has no signal(s) {unknown}; it has {sorted(log.signals)}")
    return names


def _tidy_blocks(log, signals=None):
    """Yields, per block of m rows of each selected signal of width w, ``(times, name,
    labels, values, units)``: ``times`` and ``values`` (m·w,) in row-major order (each
    sample's components together), ``labels`` and ``units`` the signal's w column
    labels and units (the row r of the block is component ``r % w``)."""
    for name in _selected(log, signals):
        s = log[name]
        labels = list(s.labels)
        units = component_units(name, s)
        for times, block in s.blocks():
            block = np.asarray(block, dtype=float).reshape(block.shape[0], -1)
            yield np.repeat(np.asarray(times, dtype=float), block.shape[1]), name, labels, block.ravel(), units


def log_to_pandas(log, signals=None):
    """The log as a tidy ``pandas.DataFrame`` with the columns :data:`TIDY_COLUMNS`.

    Rows are ordered by signal, then time, then component; ``signal``,
    ``component`` and ``unit`` are categoricals. ``signals`` picks some signals
    (default all).

    Raises:
        ModuleNotFoundError: pandas is not installed (``pip install "coop_drake[data]"``).
        KeyError: an unknown signal name.
    """
    try:
        import pandas as pd
    except ModuleNotFoundError as e:
        raise ModuleNotFoundError(
            'SimulationLog.to_pandas needs pandas: pip install "coop_drake[data]" (or pip install pandas)',
            name=e.name) from None
    times, names, components, values, units = [], [], [], [], []
    for t, name, labels, v, unit in _tidy_blocks(log, signals):
        w = len(labels)
        m = v.size // w if w else 0
        times.append(t)
        values.append(v)
        names.append(np.full(v.size, name, dtype=object))
        components.append(np.tile(np.asarray(labels, dtype=object), m))
        units.append(np.tile(np.asarray(unit, dtype=object), m))

    def joined(parts, dtype=None):
        return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype or object)

    return pd.DataFrame({
        "time": joined(times, float),
        "signal": pd.Categorical(joined(names)),
        "component": pd.Categorical(joined(components)),
        "value": joined(values, float),
        "unit": pd.Categorical(joined(units)),
    }, columns=list(TIDY_COLUMNS))


def write_csv(log, path, signals=None) -> Path:
    """Writes the tidy table of :func:`log_to_pandas` as CSV (header :data:`TIDY_COLUMNS`),
    atomically (after a failure the previous file is intact), block by block.

    Returns:
        The path written.

    Raises:
        OutputError: the file could not be written.
        KeyError: an unknown signal name.
    """
    path = Path(path)
    with atomic_write(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(TIDY_COLUMNS)
        for t, name, labels, v, units in _tidy_blocks(log, signals):
            w = len(labels)
            writer.writerows((repr(float(t[r])), name, labels[r % w], repr(float(v[r])), units[r % w])
                             for r in range(v.size))
    return path
