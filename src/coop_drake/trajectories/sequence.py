"""Load trajectories played back to back: :class:`Sequence` of
:class:`~coop_drake.trajectories.load_trajectory.LoadTrajectory` segments."""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable

import numpy as np

from coop_drake.numerics.array_types import FloatArray
from coop_drake.trajectories.load_state_layout import QUATERNION
from coop_drake.trajectories.load_trajectory import LoadTrajectory

__all__ = ["Sequence"]


class Sequence(LoadTrajectory):
    """Segments played back to back (segment ``i`` runs in its local time from 0).

    All segments but the last must have finite duration, and each must start
    where the previous one ends (position within ``tol``, rotation within
    ``tol`` rad); since every segment starts and ends at rest, the sequence is
    continuous in pose and velocity. Quaternion signs are aligned across
    segments so the output quaternion is continuous.

    Args:
        segments: list of :class:`LoadTrajectory`.
        tol: junction tolerance.
    """

    def __init__(self, segments: Iterable[LoadTrajectory], tol: float = 1e-6) -> None:
        segments = list(segments)
        if not segments or not all(isinstance(s, LoadTrajectory) for s in segments):
            raise ValueError("segments must be a non-empty list of LoadTrajectory")
        starts: list[float] = []
        signs: list[float] = []
        t = 0.0
        for i, seg in enumerate(segments):
            if i < len(segments) - 1 and not math.isfinite(seg.duration):
                raise ValueError(f"segments[{i}] has infinite duration but is not last")
            p0, q0 = seg.initial_pose()
            sign = 1.0
            if i > 0:
                pp, qp = segments[i - 1].final_pose()
                qp = qp * signs[-1]
                if np.linalg.norm(p0 - pp) > tol:
                    raise ValueError(f"segments[{i}] starts at {p0}, but segments[{i - 1}] ends "
                                     f"at {pp}")
                if 2 * math.acos(min(1.0, abs(float(q0 @ qp)))) > tol:
                    raise ValueError(f"segments[{i}] starts at a different rotation than "
                                     f"segments[{i - 1}] ends")
                sign = -1.0 if float(q0 @ qp) < 0 else 1.0
            starts.append(t)
            signs.append(sign)
            t += seg.duration
        self.segments = segments
        self._starts = starts
        self._signs = signs
        self.duration = t

    def _fill(self, t: float, out: FloatArray) -> None:
        i = max(0, bisect.bisect_right(self._starts, t) - 1)
        self.segments[i]._fill(t - self._starts[i], out)
        if self._signs[i] < 0:
            out[QUATERNION] *= -1.0


