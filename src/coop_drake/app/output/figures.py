"""The standard figures of a run, as matplotlib ``Figure`` objects built from a
:class:`~coop_drake.app.simulation.SimulationLog` alone (a live run's or one read
back with :func:`~coop_drake.app.simulation.load_log`).

Each figure is made with :class:`matplotlib.figure.Figure` directly (no pyplot,
no backend switched), so it can be saved to a file, shown inline in a notebook
(``display(fig)``) or inspected by a test:

* :func:`tracking_error_figure` — load position and orientation errors (eq. 29)
  and the velocity errors q̇ − v_r, ẋ − v_o (eqs. 36–37 without w_t), on log
  axes that start at the first decade holding a nonzero sample, with the
  e^{−λt} envelope of Corollary 1.
* :func:`parameter_error_figure` — the relative error of the estimates P̂_r, P̂_o
  (eqs. 46–47) to the true parameters, grouped by kind (mass, first moment,
  rotational inertia, armature, friction): the arms' change since t = 0 in one
  panel (an arm per line style), the load's error from 0 in another, one legend.
* :func:`internal_wrench_figure` — internal forces and moments F_I = (I − G⁺G)F_e
  against the desired ones (eq. 16), one row per arm.
* :func:`joint_torque_figure` — the commanded torques (eq. 44), one panel per arm on
  an axis scaled to them, joints named in the legend with their peak |τ|/τ_max, an
  effort limit dashed once a joint comes within reach of it.

:data:`FIGURES` maps each PNG file name of ``coop-drake simulate`` to its figure (the function
drawing it and the signals it reads);
:func:`standard_figures` builds them all.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import numpy as np

from coop_drake.app.output.files import atomic_write
from coop_drake.law.signals import PARAMETER_KINDS, parameter_kind

#: A log axis spans at most this many decades below its largest sample.
MAX_LOG_DECADES = 6
#: Figure width (inches) of every standard figure.
FIGURE_WIDTH = 9.0
#: The resolution of every figure the package saves (dots per inch): ``coop-drake simulate``'s
#: figures (9 in wide: 900 pixels) have always been written at it.
FIGURE_DPI = 100
#: Plots of a longer log show every k-th sample (at most this many per curve).
MAX_PLOT_SAMPLES = 10_000


def figure(rows: int = 1, cols: int = 1, *, figsize=None, height_per_row: float = 2.4, **subplots):
    """A ``Figure`` (no pyplot, no backend switched) and its axes as ``plt.subplots(rows, cols,
    ...)`` returns them (squeezed unless ``squeeze=False``; ``subplots`` forwarded, e.g.
    ``sharex=True``): the one figure constructor of the package.

    Without ``figsize``: a figure of a run (:data:`FIGURES`), :data:`FIGURE_WIDTH` wide,
    ``height_per_row`` per row, laid out by matplotlib's constrained layout. With
    ``figsize`` (the experiments', the fault study's, the sweeps' own sizes): that size,
    laid out by its maker (``fig.tight_layout()``) before :func:`save_figure`.
    """
    from matplotlib.figure import Figure

    if figsize is None:
        fig = Figure(figsize=(FIGURE_WIDTH, max(3.0, height_per_row * rows + 0.8)), layout="constrained")
    else:
        fig = Figure(figsize=figsize)
    return fig, fig.subplots(rows, cols, **subplots)


def release_freed_memory() -> None:
    """Collects garbage (the Agg canvas of a saved figure is a reference cycle) and returns the
    memory freed to the operating system (glibc's ``malloc_trim``; nothing elsewhere), so that
    a long run's post-processing does not keep each figure's peak resident (~25 MB of Agg
    buffers that glibc would otherwise keep). :func:`save_figure` calls it after each figure."""
    import gc

    global _MALLOC_TRIM
    gc.collect()
    if _MALLOC_TRIM is None:
        import ctypes
        import ctypes.util

        try:
            _MALLOC_TRIM = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _MALLOC_TRIM = False
    if _MALLOC_TRIM:
        _MALLOC_TRIM(0)


_MALLOC_TRIM: Callable[[int], object] | Literal[False] | None = None  # None: not looked up yet; False: none


def save_figure(fig, path) -> Path:
    """Writes ``fig`` to ``path`` at :data:`FIGURE_DPI` (the format from the suffix, PNG without
    one), atomically (:func:`~coop_drake.app.output.files.atomic_write`: after a failure the
    previous file is intact), then closes it if pyplot made it and releases the memory its
    drawing took (:func:`release_freed_memory`): the one save function of the package.

    A figure made without pyplot (:func:`figure`) has nothing to close: pyplot is then not
    imported (no backend is switched, e.g. in a notebook).

    Raises:
        OutputError: the file could not be written.
    """
    path = Path(path)
    try:
        with atomic_write(path) as f:
            fig.savefig(f, format=path.suffix.lstrip(".") or "png", dpi=FIGURE_DPI)
    finally:
        if getattr(fig.canvas, "manager", None) is not None:  # a pyplot figure
            import matplotlib.pyplot as plt

            plt.close(fig)
        release_freed_memory()
    return path


def positive_or_nan(x: np.ndarray) -> np.ndarray:
    """``x`` with its non-positive samples replaced by NaN (not drawn on a log axis)."""
    x = np.asarray(x, dtype=float)
    return np.where(x > 0, x, np.nan)


def log_axis_floor(*series, max_decades: int = MAX_LOG_DECADES) -> float | None:
    """The lower limit of a log axis showing ``series``: the decade of their smallest
    positive finite sample, but at most ``max_decades`` decades below the decade of
    their largest one (an exact-zero start, e.g. the pose error at t = 0, is skipped;
    one tiny sample does not squeeze the rest). None if no sample is positive."""
    values = np.concatenate([np.ravel(np.asarray(s, dtype=float)) for s in series]) if series else np.zeros(0)
    values = values[np.isfinite(values) & (values > 0)]
    if values.size == 0:
        return None
    low = math.floor(math.log10(values.min()))
    high = math.floor(math.log10(values.max()))
    return 10.0 ** max(low, high - max_decades)


def finish_log_axis(ax, *series) -> None:
    """Starts a log axis at :func:`log_axis_floor` of the curves drawn on it; adds the grid."""
    floor = log_axis_floor(*series)
    if floor is not None:
        ax.set_ylim(bottom=floor)
    ax.grid(True, which="both", alpha=0.3)


def finish_log_axes(fig) -> None:
    """:func:`finish_log_axis` on every log-scaled y axis of ``fig``, from the curves drawn on it
    (not from a vertical marker, ``axvline``: its y runs over the axes' [0, 1], not over data)."""
    for ax in fig.axes:
        if ax.get_yscale() == "log":
            finish_log_axis(ax, *[line.get_ydata() for line in ax.get_lines()
                                  if line.get_transform().contains_branch_seperately(ax.transData)[1]])


def initial_weight_rate(log) -> float | None:
    """λ of the run's weighting (the logged λ_t at t = 0, eqs. 36, 42), None if not logged or 0."""
    if "weight" not in log.signals or log["weight"].values.shape[0] == 0:
        return None
    lam = float(log["weight"].values[0, 1])
    return lam if math.isfinite(lam) and lam > 0 else None


def tracking_error_figure(log, lam: float | None = None):
    """Tracking errors on log axes (eqs. 29, 36–37), three panels sharing t.

    Panels: ‖p − p_d‖ (m); ‖log(R R_dᵀ)‖ (rad); ‖q̇ − v_r‖ (rad/s) with the
    load's linear ‖v − v_o‖ (m/s) and angular ‖ω − ω_o‖ (rad/s) velocity errors
    and, when ``lam`` is given, the envelope ``peak · e^{−λ(t − t_peak)}`` of
    Corollary 1 from the peak of ‖q̇ − v_r‖. Exact zeros are not drawn; each axis
    starts at :func:`log_axis_floor` of its curves.
    """
    e = log["load_pose_error"]
    s, so = log.signals.get("velocity_error"), log.signals.get("load_velocity_error")
    velocities = s is not None or so is not None  # a log without them (control's): no velocity panel
    fig, ax = figure(3 if velocities else 2, sharex=True, squeeze=False)
    ax = ax[:, 0]
    ep = np.linalg.norm(e.values[:, :3], axis=1)
    eo = np.linalg.norm(e.values[:, 3:6], axis=1)
    ax[0].semilogy(e.times, positive_or_nan(ep), label="‖p − p_d‖")
    ax[0].set_ylabel("position error (m)")
    ax[1].semilogy(e.times, positive_or_nan(eo), color="C1", label="‖log(R R_dᵀ)‖")
    ax[1].set_ylabel("orientation error (rad)")
    curves: list[tuple] = [(ep,), (eo,)]
    if velocities:
        drawn = []
        if s is not None:
            ns = np.linalg.norm(s.values, axis=1)
            ax[2].semilogy(s.times, positive_or_nan(ns), label="‖q̇ − v_r‖ (rad/s)")
            drawn.append(ns)
        if so is not None:
            nv = np.linalg.norm(so.values[:, :3], axis=1)
            nw = np.linalg.norm(so.values[:, 3:6], axis=1)
            ax[2].semilogy(so.times, positive_or_nan(nv), label="‖v − v_o‖ (m/s)")
            ax[2].semilogy(so.times, positive_or_nan(nw), label="‖ω − ω_o‖ (rad/s)")
            drawn += [nv, nw]
        if s is not None and lam and ns.size and np.isfinite(ns).any() and np.nanmax(ns) > 0:  # Corollary 1
            p = int(np.nanargmax(ns))
            tp = s.times[p:]
            ax[2].semilogy(tp, ns[p] * np.exp(-lam * (tp - tp[0])), "k--", lw=1,
                           label=f"peak · e^(−λ (t − t_peak)), λ = {lam:g} 1/s")
        ax[2].set_ylabel("velocity errors (rad/s, m/s)")
        curves.append(tuple(drawn))
    ax[-1].set_xlabel("t (s)")
    for a, series in zip(ax, curves):
        finish_log_axis(a, *series)
        a.legend(loc="best", fontsize=8)
    fig.suptitle(f"{log.scenario_name}: tracking errors (eqs. 29, 36–37)")
    return fig




def parameter_groups(log) -> dict:
    """The entries of ``parameter_estimates`` grouped by owner and kind, from the
    signal's labels (``P_r/<arm>/<body>.<m|hx|…>``, ``P_r/<arm>/<joint>.armature``,
    ``P_o/<m|Ixx|…>``).

    Returns:
        ``{owner: {kind: column indices}}`` with owner an arm name or ``"load"``,
        kinds in the order of :data:`PARAMETER_KINDS` and the columns as int arrays.
    """
    labels = log["parameter_estimates"].labels
    groups: dict = {}
    for j, label in enumerate(labels):
        head, _, rest = label.partition("/")
        owner = "load" if head == "P_o" else rest.partition("/")[0]
        kind = parameter_kind(label)[0]
        groups.setdefault(owner, {}).setdefault(kind, []).append(j)
    return {owner: {kind: np.array(kinds[kind]) for kind in PARAMETER_KINDS if kind in kinds}
            for owner, kinds in groups.items()}


def parameter_relative_errors(log) -> dict:
    """Per group of :func:`parameter_groups`, ‖P̂_g(t) − P_g‖ / ‖P_g‖ (N,) in percent.

    A group whose true parameters are all zero has no relative error and is left out.

    Returns:
        ``{owner: {kind: (N,) array}}``.
    """
    P = log["parameter_estimates"].values
    true = np.concatenate((np.asarray(log.true_robot_parameters, float), np.asarray(log.true_load_parameters, float)))
    out: dict[str, dict[str, np.ndarray]] = {}
    for owner, kinds in parameter_groups(log).items():
        for kind, cols in kinds.items():
            scale = np.linalg.norm(true[cols])
            if scale > 0:
                out.setdefault(owner, {})[kind] = 100.0 * np.linalg.norm(P[:, cols] - true[cols], axis=1) / scale
    return out


#: Line style of arm i's curves in the figures that draw several arms in one panel.
ARM_STYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)))


def arm_style(i: int):
    """The line style of arm ``i`` (:data:`ARM_STYLES`, repeating after six arms)."""
    return ARM_STYLES[i % len(ARM_STYLES)]


def _percent(x: float) -> str:
    return f"{x:.3g} %"


def parameter_error_figure(log):
    """Relative error of the parameter estimates to the true values (eqs. 46–47), one legend.

    Two panels sharing t, each group in the colour of its kind (mass, first moment,
    rotational inertia, armature, friction):

    * the arms (P̂_r,i, eq. 46), every arm in one panel in its own line style: the
      change of each group's relative error since t = 0, in percentage points, on an
      axis scaled to the change (the arms' estimates start with the configured error,
      e.g. 30 %, and move by tenths of a point: on an axis from 0 they are flat lines);
      the errors at t = 0 are written in the panel;
    * the load (P̂_o, eq. 47: mass, rotational inertia about the COM): the relative
      error in %, on a linear axis from 0.
    """
    from matplotlib.lines import Line2D

    errors = parameter_relative_errors(log)
    arms = [a for a in log.arm_names if a in errors]
    P = log["parameter_estimates"]
    panels = (["arms"] if arms else []) + (["load"] if "load" in errors else [])
    fig, ax = figure(max(1, len(panels)), sharex=True, height_per_row=2.6, squeeze=False)
    ax = ax[:, 0]
    kinds_drawn = []
    for a, panel in zip(ax, panels):
        if panel == "arms":
            start = {}
            for i, arm in enumerate(log.arm_names):
                for kind, err in errors.get(arm, {}).items():
                    a.plot(P.times, err - err[0], color=f"C{PARAMETER_KINDS.index(kind)}", ls=arm_style(i), lw=1.2)
                    start.setdefault(kind, []).append(float(err[0]))
                    kinds_drawn.append(kind)
            a.axhline(0.0, color="0.6", lw=0.6)
            a.set_ylabel("arms: rel. error\nchange since t = 0 (pp)")
            at_start = "; ".join(f"{kind} {_percent(min(v))}" if _percent(min(v)) == _percent(max(v)) else
                                 f"{kind} {_percent(min(v))} … {_percent(max(v))}" for kind, v in start.items())
            a.set_title(f"arms' errors at t = 0: {at_start}", loc="left", fontsize=8)
        else:
            for kind, err in errors["load"].items():
                a.plot(P.times, err, color=f"C{PARAMETER_KINDS.index(kind)}", lw=1.6)
                kinds_drawn.append(kind)
            a.set_ylim(bottom=0.0, top=1.1 * _finite_max(errors["load"].values()) or 1.0)
            a.set_ylabel("load: rel. error (%)")
        a.grid(True, alpha=0.3)
    ax[-1].set_xlabel("t (s)")
    handles = [Line2D([], [], color=f"C{PARAMETER_KINDS.index(kind)}", lw=1.6, label=kind)
               for kind in PARAMETER_KINDS if kind in kinds_drawn]
    handles += [Line2D([], [], color="k", ls=arm_style(i), lw=1.2, label=arm) for i, arm in enumerate(log.arm_names)
                if arm in arms]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 6), fontsize=8)
    fig.suptitle("parameter estimates: ‖P̂_g − P_g‖ / ‖P_g‖ per group g (eqs. 46–47)")
    return fig


_AXES = ("x", "y", "z")


def _finite_max(series) -> float:
    """The largest finite sample of ``series`` (0 if none: NaN or inf, e.g. a diverging run's
    last samples, cannot bound an axis)."""
    finite = [x[np.isfinite(x)] for x in (np.asarray(s, dtype=float) for s in series)]
    return max((float(x.max()) for x in finite if x.size), default=0.0)


def internal_wrench_figure(log):
    """Internal forces (N) and moments (N·m) F_I = (I − G⁺G)F_e of each arm, solid,
    against the desired ones F_I,d = F_I − e_f, dashed in the same colour (eq. 16):
    one row per arm, forces on the left, moments on the right; one legend below
    (the x, y, z colours and the two line styles). The measured ones start at the first sample
    with a measured wrist wrench (:meth:`~coop_drake.app.simulation.SimulationLog.first_measured_sample`:
    at t = 0 the sensors have no grasp force yet, and F_I would jump from 0)."""
    from matplotlib.lines import Line2D

    FI, ef = log["internal_force"], log["internal_force_error"]
    k = FI.values.shape[1] // 6
    m = log.first_measured_sample()
    fig, ax = figure(k, 2, sharex=True, height_per_row=2.1, squeeze=False)
    for i in range(k):
        for col, (offset, name, unit) in enumerate(((0, "force", "N"), (3, "moment", "N·m"))):
            a = ax[i, col]
            for c in range(3):
                j = 6 * i + offset + c
                a.plot(FI.times[m:], FI.values[m:, j], lw=1, color=f"C{c}")
                a.plot(ef.times, FI.values[:, j] - ef.values[:, j], "--", lw=1, color=f"C{c}")
            a.set_ylabel(f"{log.arm_names[i]}: {name} ({unit})")
            a.grid(True, alpha=0.3)
    for col in range(2):
        ax[-1, col].set_xlabel("t (s)")
    handles = [Line2D([], [], color=f"C{c}", label=f"{axis} component") for c, axis in enumerate(_AXES)]
    handles += [Line2D([], [], color="k", lw=1, label="F_I (measured)"),
                Line2D([], [], color="k", lw=1, ls="--", label="F_I,d (desired)")]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8)
    fig.suptitle("internal forces (left) and moments (right): F_I = (I − G⁺G)F_e and desired F_I,d (eq. 16)")
    return fig


def _arm_columns(log) -> list[slice]:
    """The stacked joint columns of each arm (from ``log.dofs``)."""
    starts = np.concatenate(([0], np.cumsum(log.dofs)))
    return [slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:])]


#: A joint's effort limit is drawn (and the axis reaches it) once its peak |τ| reaches this
#: fraction of the limit; below it the limit would only squeeze the curves.
LIMIT_SHOWN_FROM = 0.5


def joint_torque_figure(log):
    """Commanded joint torques τ (eq. 44), one panel per arm, each joint in its own colour.

    The axis is scaled to the torques. Each joint's legend entry gives its peak
    |τ| / τ_max (from the first sample with a measured wrench, as every maximum of a run;
    τ_max is the model's effort limit, where the plant clamps τ); its limit is
    drawn dashed in its colour, on the side the torque approaches, only when the peak
    reaches :data:`LIMIT_SHOWN_FROM` of it (an iiwa's ±320 N·m would otherwise squeeze
    torques of ±40 N·m into an eighth of the axis).
    """
    tau = log["actuation"]
    names = list(log.joint_names) if log.joint_names is not None else list(tau.labels)
    limits = None if log.effort_limits is None else np.asarray(log.effort_limits, dtype=float)
    if limits is not None and limits.size != tau.values.shape[1]:
        limits = None
    columns = _arm_columns(log)
    fig, ax = figure(len(columns), sharex=True, height_per_row=2.3, squeeze=False)
    ax = ax[:, 0]
    values = tau.values
    measured = values[log.first_measured_sample():]  # the peaks, as every maximum of a run
    for a, arm, cols in zip(ax, log.arm_names, columns):
        shown = False
        for c, j in enumerate(range(cols.start, cols.stop)):
            color = f"C{c % 10}"
            label = names[j].split("/", 1)[-1]
            limit = limits[j] if limits is not None and math.isfinite(limits[j]) and limits[j] > 0 else None
            high, low = (float(np.nanmax(measured[:, j])),
                         float(np.nanmin(measured[:, j]))) if measured.shape[0] else (0.0, 0.0)
            if limit is not None:
                label += f" ({100 * max(abs(high), abs(low)) / limit:.0f} % of τ_max)"
                for side, extreme in ((1.0, high), (-1.0, low)):
                    if side * extreme >= LIMIT_SHOWN_FROM * limit:
                        a.axhline(side * limit, color=color, ls="--", lw=0.8)
                        shown = True
            a.plot(tau.times, values[:, j], lw=1, color=color, label=label)
        if shown:
            a.plot([], [], "k--", lw=0.8, label=f"effort limit τ_max (drawn from {LIMIT_SHOWN_FROM:.0%} of it)")
        a.set_ylabel(f"{arm}: τ (N·m)")
        a.grid(True, alpha=0.3)
        a.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    ax[-1].set_xlabel("t (s)")
    fig.suptitle(f"{log.scenario_name}: joint torques (eq. 44; N for prismatic joints)")
    return fig


@dataclasses.dataclass(frozen=True)
class StandardFigure:
    """One figure of a run: the function drawing it and the signals of the log it reads."""

    draw: Callable[..., Any]
    signals: tuple
    #: Signals it draws when the log has them (a figure without them is still drawn).
    optional: tuple = ()


#: PNG file name -> the figure of a run written under it (``lam`` is passed to the tracking
#: figure only): the one list of the figure files of ``coop-drake simulate`` and ``plot``.
FIGURES = {
    "tracking_error.png": StandardFigure(tracking_error_figure, ("load_pose_error",),
                                         optional=("velocity_error", "load_velocity_error")),
    "parameter_estimates.png": StandardFigure(parameter_error_figure, ("parameter_estimates",)),
    "internal_forces.png": StandardFigure(internal_wrench_figure, ("internal_force", "internal_force_error")),
    "joint_torques.png": StandardFigure(joint_torque_figure, ("actuation",)),
}
#: The signals the figures of :data:`FIGURES` read (in their order).
PLOTTED_SIGNALS = tuple(dict.fromkeys(name for f in FIGURES.values() for name in f.signals + f.optional))


def missing_figures(log) -> dict:
    """The figures of :data:`FIGURES` the log cannot draw: ``{file name: the signals it needs and
    the log lacks}`` (e.g. a ``control`` log has no parameter estimates nor internal forces)."""
    out = {}
    for name, entry in FIGURES.items():
        missing = [s for s in entry.signals if s not in log.signals]
        if missing:
            out[name] = missing
    return out


def _draw(entry: StandardFigure, log, lam: float | None):
    """The figure of ``entry``; NaN or inf in the log (a diverging run's last samples) are gaps in
    its curves, without numpy's warnings about them."""
    import warnings

    with warnings.catch_warnings(), np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        return entry.draw(log, lam) if entry.draw is tracking_error_figure else entry.draw(log)


def standard_figures(log, lam: float | None = None) -> dict:
    """Every figure of :data:`FIGURES` for ``log`` (empty for a log without samples) whose
    signals the log has (:func:`missing_figures`: the others are left out).

    Returns:
        ``{file name: matplotlib Figure}``.
    """
    if log.num_samples == 0:
        return {}
    skip = missing_figures(log)
    return {name: _draw(entry, log, lam) for name, entry in FIGURES.items() if name not in skip}


def write_plots(log, folder, lam: float | None = None) -> list[Path]:
    """Writes the figures of :data:`FIGURES` of ``log`` into ``folder`` and returns their paths.

    Plots: tracking errors on log axes (with the e^{−λt} envelope of Corollary 1 when
    ``lam`` is given), the parameter estimates' relative errors, internal forces and
    moments against the desired ones, joint torques per arm with their effort limits; a
    figure whose signals the log lacks is not drawn (:func:`missing_figures`). A
    log of more than :data:`MAX_PLOT_SAMPLES` samples is plotted from every k-th sample
    (:meth:`~coop_drake.app.output.log.SimulationLog.decimated`). The figures are drawn one
    at a time, each saved by :func:`save_figure` (atomically; the previous file is intact
    after a failure); no matplotlib backend is selected (pyplot is not used).

    Raises:
        OutputError: a file could not be written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    log = log.decimated(MAX_PLOT_SAMPLES, PLOTTED_SIGNALS)
    paths: list[Path] = []
    if log.num_samples == 0:
        return paths
    skip = missing_figures(log)
    for name, entry in FIGURES.items():
        if name not in skip:
            paths.append(save_figure(_draw(entry, log, lam), folder / name))
    return paths
