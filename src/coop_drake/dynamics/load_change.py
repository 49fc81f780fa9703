"""A change of the load's mass within a record (a payload picked up or dropped), found and
re-identified by batch fits (issue 26 item 4; the fits of
:mod:`coop_drake.dynamics.load_identification`). Plain numpy."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from coop_drake.dynamics.load_identification import LoadIdentification, filtered_regression, identify_load
from coop_drake.numerics.array_types import ArrayLike, FloatArray, IntArray

__all__ = ["CHANGE_SIGMAS", "CHANGE_FRACTION", "MassChange", "mass_change"]

#: Known wrench terms (h_k, e_k) (see :func:`~coop_drake.dynamics.load_identification.filtered_regression`).
Known = tuple[FloatArray, FloatArray] | None


#: A mass change is reported when the two segments' masses differ by more than this many
#: of their combined standard errors (see :func:`mass_change`).
CHANGE_SIGMAS = 10.0
#: ... and by more than this fraction of the first segment's mass.
CHANGE_FRACTION = 0.02


@dataclasses.dataclass
class MassChange:
    """The result of :func:`mass_change`.

    Attributes:
        detected: True if the best split is significant (:data:`CHANGE_SIGMAS`,
            :data:`CHANGE_FRACTION`).
        time: the split's time (s): the first sample of the second segment.
        before, after: :class:`LoadIdentification` of each segment (each filtered from its
            own start).
        separation: |m_after − m_before| over their combined standard errors.
        settle_time: seconds after ``time`` from which the mass estimate of the growing
            window [time, t] stays within ``tolerance`` of ``reference`` (the after
            segment's mass unless given); inf if it never does.
        growing_times, growing_mass: that growing window's end times and mass estimates.
    """

    detected: bool
    time: float
    before: LoadIdentification
    after: LoadIdentification
    separation: float
    settle_time: float
    growing_times: FloatArray
    growing_mass: FloatArray


def _mass_rows(t: FloatArray, R: FloatArray, omega: FloatArray, v: FloatArray, wrench: FloatArray,
               gravity: ArrayLike, lam: float, known: Known = None) -> tuple[FloatArray, FloatArray]:
    """The force rows of (M3) (only the mass enters them): x (N, 3) and y (N, 3) with y = x m."""
    W, y = filtered_regression(t, R, omega, v, wrench, gravity, lam, known=known)
    return W[:, :3, 0], y[:, :3]


def mass_change(times: ArrayLike, R: ArrayLike, omega: ArrayLike, v: ArrayLike, wrench: ArrayLike,
                gravity: ArrayLike, lam: float = 20.0, *, min_segment: float = 1.0, tolerance: float = 0.05,
                reference: float | None = None, bias: bool | ArrayLike = False,
                bias_names: tuple[str, ...] | None = None,
                known: tuple[ArrayLike, ArrayLike] | None = None) -> MassChange:
    """The single change of the load's mass that best splits the record (a payload picked up
    or dropped), each segment identified afresh, and how fast the new mass is re-identified.

    The split: the force rows of (M3) hold the mass alone (y_f = x_f m), so for every
    candidate sample k (segments ≥ ``min_segment`` s) the two segments' weighted residual
    sums of squares follow from cumulative sums (O(N)); the best k minimises their total.
    The axes are weighted by the whole record's residual spread first, then (a second
    pass) by the segments' (the unsplit fit's spread is inflated by the change itself).
    Each segment is then fitted by :func:`identify_load` with the filter restarted at its
    start (a mass that jumps at τ obeys (M1) on either side). The change is ``detected``
    when the masses differ by more than :data:`CHANGE_SIGMAS` combined standard errors and
    :data:`CHANGE_FRACTION` of the first. Re-identification: the batch mass of the growing
    window [τ, t] (the same filtered force rows, restarted at τ) against time.

    Args:
        times, R, omega, v, wrench, gravity, lam, bias, bias_names, known: as
            :func:`~coop_drake.dynamics.load_identification.identify_load` (the bias for the
            segment fits only).
        min_segment: the shortest segment (s).
        tolerance: the relative band of ``settle_time``.
        reference: the new mass ``settle_time`` is measured against (default: the after
            segment's estimate).
    """
    t = np.asarray(times, float)
    Rm, w_, v_, F = (np.asarray(a, float) for a in (R, omega, v, wrench))
    kn: Known = None if known is None else (np.asarray(known[0], float), np.asarray(known[1], float))
    x, y = _mass_rows(t, Rm, w_, v_, F, gravity, lam, kn)
    m_all = float(np.sum(x * y) / np.sum(x * x))
    spread = np.sqrt(np.mean((y - x * m_all) ** 2, axis=0))
    candidates = np.flatnonzero((t - t[0] >= min_segment) & (t[-1] - t >= min_segment))
    if candidates.size == 0:
        raise ValueError(f"the record ({t[-1] - t[0]:.3g} s) is too short for two segments of {min_segment:g} s")
    for _ in range(2):  # weighted by the whole record's residual spread, then by the segments'
        wgt = 1.0 / np.where(spread > 0, spread, max(float(spread.max()), 1e-300)) ** 2
        split = _best_split(x, y, wgt, candidates)
        before = identify_load(t[:split], Rm[:split], w_[:split], v_[:split], F[:split], gravity, lam,
                               bias=_rows(bias, 0, split), bias_names=bias_names, known=_known(kn, 0, split))
        after = identify_load(t[split:], Rm[split:], w_[split:], v_[split:], F[split:], gravity, lam,
                              bias=_rows(bias, split, t.size), bias_names=bias_names,
                              known=_known(kn, split, t.size))
        spread = np.sqrt(0.5 * (before.noise_std[:3] ** 2 + after.noise_std[:3] ** 2))
    dm = float(after.estimate[0] - before.estimate[0])
    se = math.hypot(float(before.standard_errors[0]), float(after.standard_errors[0]))
    separation = abs(dm) / se if se > 0 else math.inf
    detected = separation > CHANGE_SIGMAS and abs(dm) > CHANGE_FRACTION * abs(float(before.estimate[0]))
    xs, ys = _mass_rows(t[split:], Rm[split:], w_[split:], v_[split:], F[split:], gravity, lam,
                        _known(kn, split, t.size))
    wgt = 1.0 / np.maximum(after.noise_std[:3], 1e-300) ** 2  # the new segment's own spread
    grow = np.cumsum(np.sum(wgt * xs * ys, axis=1)) / np.maximum(np.cumsum(np.sum(wgt * xs * xs, axis=1)), 1e-300)
    ref = float(after.estimate[0]) if reference is None else float(reference)
    outside = np.flatnonzero(np.abs(grow / ref - 1.0) > tolerance)
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == grow.size - 1:
        settle = math.inf
    else:
        settle = float(t[split + outside[-1] + 1] - t[split])
    return MassChange(detected=detected, time=float(t[split]), before=before, after=after, separation=separation,
                      settle_time=settle, growing_times=t[split:], growing_mass=grow)


def _best_split(x: FloatArray, y: FloatArray, wgt: FloatArray, candidates: IntArray) -> int:
    """The sample k among ``candidates`` that minimises the two segments' weighted residual sum of
    squares of y = x m (one mass each), from cumulative sums."""
    a = np.cumsum(np.sum(wgt * x * y, axis=1))
    b = np.cumsum(np.sum(wgt * x * x, axis=1))
    c = np.cumsum(np.sum(wgt * y * y, axis=1))
    k = candidates  # the second segment starts at sample k
    a1, b1, c1 = a[k - 1], b[k - 1], c[k - 1]
    a2, b2, c2 = a[-1] - a1, b[-1] - b1, c[-1] - c1
    sse = (c1 - a1 ** 2 / np.maximum(b1, 1e-300)) + (c2 - a2 ** 2 / np.maximum(b2, 1e-300))
    return int(k[np.argmin(sse)])


def _known(known: Known, first: int, last: int) -> Known:
    """The rows [first, last) of known wrench terms (None passes through)."""
    return None if known is None else (known[0][first:last], known[1][first:last])


def _rows(bias: bool | ArrayLike, first: int, last: int) -> bool | FloatArray:
    """The rows [first, last) of a bias regressor (a bool passes through)."""
    if isinstance(bias, bool):
        return bias
    out: FloatArray = np.asarray(bias, float)[first:last]
    return out
