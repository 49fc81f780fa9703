"""The scenario's ``trajectory:`` section: the desired 6-DoF load motion."""


import dataclasses
import math

import numpy as np

from coop_drake.errors import TrajectoryConfigError
from coop_drake.geometry.rotation import rotation_exp
from coop_drake.trajectories.load_trajectory import Hold, LoadTrajectory, Multisine, Periodic, PointToPoint
from coop_drake.trajectories.sequence import Sequence

TRAJECTORY_KINDS = ("point_to_point", "periodic", "hold", "multisine")



def _finite(name: str, value) -> None:
    """``trajectory.NAME`` is a finite number (TrajectoryConfigError naming it otherwise)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TrajectoryConfigError(f"trajectory.{name} must be a finite number, got {value!r}")


def _vector(name: str, values, size: int) -> None:
    """``trajectory.NAME`` is ``size`` finite numbers (TrajectoryConfigError naming it and the entry otherwise)."""
    if len(values) != size:
        raise TrajectoryConfigError(f"trajectory.{name} needs {size} values, got {len(values)}: {list(values)}")
    for i, value in enumerate(values):
        _finite(f"{name}[{i}]", value)


@dataclasses.dataclass
class TrajectoryConfig:
    """Desired load trajectory, relative to the load's initial pose.

    Every kind ends with a hold at its final pose that lasts until the end of the
    run (the scenario's ``duration``); :meth:`motion_time` says when it starts.

    Attributes:
        kind: ``"point_to_point"`` (minimum-jerk move, then a hold),
            ``"periodic"`` (circle or figure-eight with an orientation wobble,
            ramped in and out, then a hold), ``"hold"`` (stay at the start) or
            ``"multisine"`` (a sum of sines in all six load coordinates, ramped in and
            out over one ``period``, ``cycles`` periods long, then a hold: persistent
            excitation for the parameter estimates; see
            :class:`~coop_drake.trajectories.load_trajectory.Multisine`).
        start_delay: time held at the initial pose before the motion (s).
        displacement: point_to_point: goal position minus start position (m, world).
        rotation_deg: point_to_point: the turn of the load, a world-frame
            rotation vector (degrees): the goal orientation is exp(rv) R0 and the
            load gets there along R(s) = exp(s rv) R0, turning by exactly this
            vector whatever its angle ([720, 0, 0] is two full turns about x,
            [270, 0, 0] three quarters of a turn; see
            :class:`~coop_drake.trajectories.load_trajectory.PointToPoint`).
        move_time: point_to_point: duration of the move (s).
        shape: periodic: ``"circle"`` or ``"figure_eight"``.
        amplitude: periodic: radius / half-width (m).
        period: periodic: time of one loop (s).
        cycles: periodic: number of loops (including the ramps in and out).
        plane_axes: periodic: two world vectors spanning the plane of the path.
        wobble_deg: periodic: amplitude of the orientation wobble (degrees).
        wobble_axis: periodic: world axis of the wobble.
        wobble_period: periodic: period of the wobble (s); 0 means ``period``.
        excitation_amplitude: multisine: amplitude of x, y, z (m, world).
        excitation_rotation_deg: multisine: amplitude of the rotations about world x, y, z (degrees).
        excitation_harmonics: multisine: six lists of positive integers, the harmonics of
            1/``period`` in x, y, z and the three rotations.
    """

    kind: str = "point_to_point"
    start_delay: float = 0.0
    displacement: list[float] = dataclasses.field(default_factory=lambda: [0.08, 0.05, 0.06])
    rotation_deg: list[float] = dataclasses.field(default_factory=lambda: [8.0, -6.0, 10.0])
    move_time: float = 2.5
    shape: str = "figure_eight"
    amplitude: float = 0.06
    period: float = 4.0
    cycles: float = 2.0
    plane_axes: list[list[float]] = dataclasses.field(default_factory=lambda: [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    wobble_deg: float = 8.0
    wobble_axis: list[float] = dataclasses.field(default_factory=lambda: [1.0, 0.0, 0.0])
    wobble_period: float = 0.0
    excitation_amplitude: list[float] = dataclasses.field(default_factory=lambda: [0.03, 0.03, 0.03])
    excitation_rotation_deg: list[float] = dataclasses.field(default_factory=lambda: [6.0, 6.0, 6.0])
    excitation_harmonics: list[list[int]] = dataclasses.field(
        default_factory=lambda: [[1, 5], [2, 7], [3, 8], [1, 4], [2, 6], [3, 5]])

    def check(self) -> None:
        """Checks every field of the section, named as in a scenario file (``trajectory.displacement``).

        Raises:
            TrajectoryConfigError: an unknown kind or shape, a vector of the wrong size, a
                value that is not finite, a time that is not > 0 (``start_delay``: >= 0).
        """
        if self.kind not in TRAJECTORY_KINDS:
            raise TrajectoryConfigError(f"trajectory.kind must be one of {', '.join(TRAJECTORY_KINDS)}, "
                                        f"got {self.kind!r}")
        for name in ("start_delay", "move_time", "amplitude", "period", "cycles", "wobble_deg", "wobble_period"):
            _finite(name, getattr(self, name))
        for name in ("displacement", "rotation_deg", "wobble_axis", "excitation_amplitude", "excitation_rotation_deg"):
            _vector(name, getattr(self, name), 3)
        if len(self.plane_axes) != 2:
            raise TrajectoryConfigError(f"trajectory.plane_axes must be two 3-vectors, got {len(self.plane_axes)}")
        for i, axis in enumerate(self.plane_axes):
            _vector(f"plane_axes[{i}]", axis, 3)
        if self.start_delay < 0:
            raise TrajectoryConfigError(f"trajectory.start_delay must be >= 0 s, got {self.start_delay}")
        positive = {"point_to_point": ("move_time",), "periodic": ("period", "cycles"),
                    "multisine": ("period", "cycles")}.get(self.kind, ())
        for name in positive:
            if not getattr(self, name) > 0:
                raise TrajectoryConfigError(f"trajectory.{name} must be > 0 (kind {self.kind}), "
                                            f"got {getattr(self, name)}")
        if self.wobble_period < 0:
            raise TrajectoryConfigError(f"trajectory.wobble_period must be >= 0 s (0: the period), "
                                        f"got {self.wobble_period}")
        if self.kind == "periodic" and self.shape not in ("circle", "figure_eight"):
            raise TrajectoryConfigError(f"trajectory.shape must be circle or figure_eight, got {self.shape!r}")

    def motion_time(self) -> float:
        """Duration of the motion, from the start of the run to the final hold (s)."""
        if self.kind == "point_to_point":
            return self.start_delay + self.move_time
        if self.kind in ("periodic", "multisine"):
            return self.start_delay + self.cycles * self.period
        return self.start_delay

    def build(self, p0, R0) -> LoadTrajectory:
        """The :class:`LoadTrajectory` starting at the load's initial pose (p0, R0).

        Raises:
            TrajectoryConfigError: unknown kind, non-positive times, bad vectors.
        """
        p0 = np.asarray(p0, dtype=float)
        R0 = np.asarray(R0, dtype=float)
        if self.kind not in TRAJECTORY_KINDS:
            raise TrajectoryConfigError(f"trajectory.kind must be one of {TRAJECTORY_KINDS}, got {self.kind!r}")
        if not (math.isfinite(self.start_delay) and self.start_delay >= 0):
            raise TrajectoryConfigError(f"trajectory.start_delay must be >= 0, got {self.start_delay}")
        segments: list[LoadTrajectory] = []
        if self.start_delay > 0 or self.kind == "hold":
            segments.append(Hold(p0, R0, duration=self.start_delay if self.kind != "hold" else math.inf))
        try:
            if self.kind == "point_to_point":
                d = np.asarray(self.displacement, dtype=float)
                rv = np.deg2rad(np.asarray(self.rotation_deg, dtype=float))
                if d.shape != (3,) or rv.shape != (3,):
                    raise TrajectoryConfigError("trajectory.displacement and rotation_deg need 3 values each")
                if not self.move_time > 0:
                    raise TrajectoryConfigError(f"trajectory.move_time must be > 0, got {self.move_time}")
                R_goal = rotation_exp(rv) @ R0
                segments.append(PointToPoint(p0, R0, p0 + d, R_goal, self.move_time, rotation_vector=rv))
                segments.append(Hold(p0 + d, R_goal))
            elif self.kind == "periodic":
                if not (self.period > 0 and self.cycles > 0):
                    raise TrajectoryConfigError("trajectory.period and cycles must be > 0")
                axes = np.asarray(self.plane_axes, dtype=float)
                if axes.shape != (2, 3):
                    raise TrajectoryConfigError("trajectory.plane_axes must be two 3-vectors")
                wobble_period = self.wobble_period if self.wobble_period > 0 else self.period
                segments.append(
                    Periodic(
                        p0, R0, self.amplitude, self.period, self.shape,
                        plane_axes=tuple(map(tuple, axes)), wobble_axis=tuple(self.wobble_axis),
                        wobble_amplitude=math.radians(self.wobble_deg), wobble_period=wobble_period,
                        ramp_time=min(self.period, 0.5 * self.cycles * self.period),
                        duration=self.cycles * self.period,
                    )
                )
                segments.append(Hold(p0, R0))
            elif self.kind == "multisine":
                if not (self.period > 0 and self.cycles > 0):
                    raise TrajectoryConfigError("trajectory.period and cycles must be > 0")
                duration = self.cycles * self.period
                segments.append(Multisine(
                    p0, R0, self.excitation_amplitude,
                                          np.radians(np.asarray(self.excitation_rotation_deg, dtype=float)),
                    self.period, self.excitation_harmonics, ramp_time=min(self.period, 0.5 * duration),
                    duration=duration))
                segments.append(Hold(p0, R0))
        except TrajectoryConfigError:
            raise
        except ValueError as err:
            raise TrajectoryConfigError(f"trajectory: {err}") from None
        return segments[0] if len(segments) == 1 else Sequence(segments)
