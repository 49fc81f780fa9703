"""Figures of a sweep's results table: a heat map of a metric over two axes and a scatter
of the metric against one axis (``coop-drake sweep --plot``, notebooks/sweeps.ipynb)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coop_drake.app.output.figures import figure, save_figure
from coop_drake.errors import SweepError

__all__ = ["DEFAULT_METRIC", "plot_choice", "heatmap_figure", "scatter_figure", "write_sweep_plots"]

#: The metric plotted when a spec names none.
DEFAULT_METRIC = "rms_position_error_m"


def plot_choice(frame, axes: list[str], plot: dict | None = None) -> tuple[str, str, str | None]:
    """``(metric, x axis, y axis or None)`` from a spec's ``plot:`` (defaults: the first two
    axes and :data:`DEFAULT_METRIC`), each checked against the table's columns.

    Raises:
        SweepError: a named column is not in the table (the columns are listed).
    """
    plot = plot or {}
    metric = plot.get("metric", DEFAULT_METRIC)
    x = plot.get("x", axes[0] if axes else None)
    y = plot.get("y", axes[1] if len(axes) > 1 else None)
    for what, name in (("metric", metric), ("x", x), ("y", y)):
        if name is not None and name not in frame.columns:
            raise SweepError(f"plot {what} {name!r} is not a column of the results; columns: "
                             f"{', '.join(map(str, frame.columns))}")
    if x is None:
        raise SweepError("the sweep has no axis to plot against")
    return metric, x, y


def _numeric(frame, column):
    import pandas as pd

    return pd.to_numeric(frame[column], errors="coerce")


def heatmap_figure(frame, metric: str, x: str, y: str):
    """A heat map of the mean of ``metric`` over the (x, y) grid (means over the other axes
    and the seeds; cells whose trials did not complete are blank)."""
    done = frame[frame["status"] == "completed"].copy()
    done[metric] = _numeric(done, metric)
    grid = done.pivot_table(index=y, columns=x, values=metric, aggfunc="mean")
    xs = sorted(frame[x].unique())
    ys = sorted(frame[y].unique())
    grid = grid.reindex(index=ys, columns=xs)
    fig, ax = figure(figsize=(6.4, 4.8))
    image = ax.imshow(grid.to_numpy(dtype=float), origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(xs)), [f"{v:.3g}" if isinstance(v, float) else str(v) for v in xs], rotation=45)
    ax.set_yticks(range(len(ys)), [f"{v:.3g}" if isinstance(v, float) else str(v) for v in ys])
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    fig.colorbar(image, ax=ax, label=metric)
    ax.set_title(f"{metric} (mean over seeds; blank: not completed)")
    fig.tight_layout()
    return fig


def scatter_figure(frame, metric: str, x: str):
    """``metric`` of every trial against axis ``x``, coloured by status."""
    fig, ax = figure(figsize=(6.4, 4.0))
    kinds = frame["status"].astype(str).str.split(":").str[0]
    for kind in sorted(kinds.unique()):
        part = frame[kinds == kind]
        ax.scatter(_numeric(part, x), _numeric(part, metric), label=f"{kind} ({len(part)})", alpha=0.8)
    ax.set_xlabel(x)
    ax.set_ylabel(metric)
    values = _numeric(frame, metric).to_numpy(dtype=float)
    positive = values[np.isfinite(values)]
    if positive.size and positive.min() > 0 and positive.max() / positive.min() > 100:
        ax.set_yscale("log")
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def write_sweep_plots(frame, axes: list[str], folder, plot: dict | None = None) -> list[Path]:
    """Writes ``sweep_heatmap.png`` (with two axes) and ``sweep_scatter.png`` into ``folder``.

    Raises:
        SweepError: a plotted column is missing (:func:`plot_choice`).
    """
    metric, x, y = plot_choice(frame, axes, plot)
    figures = [("sweep_scatter.png", scatter_figure(frame, metric, x))]
    if y is not None:
        figures.insert(0, ("sweep_heatmap.png", heatmap_figure(frame, metric, x, y)))
    written = []
    for name, fig in figures:
        written.append(save_figure(fig, Path(folder) / name))
    return written
