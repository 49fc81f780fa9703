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
from coop_drake.law.signals import component_units as table_component_units

#: The columns of the tidy table, in order.
TIDY_COLUMNS = ("time", "signal", "component", "value", "unit")

def component_units(name: str, signal) -> list[str]:
    """The unit of each column of a logged signal: from the signal table
    (:func:`coop_drake.law.signals.component_units`: each signal's units per component,
    the parameter estimates' from their labels); a signal the table does not know (a
    log of another version) gets its one ``unit`` for every column."""
    units = table_component_units(name, signal.labels)
    if units is None:
        width = signal.values.shape[1] if signal.values.ndim == 2 else 1
        return [signal.unit] * width
    return units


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
