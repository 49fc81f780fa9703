"""Desired 6-DoF load trajectories (world frame) with exact derivatives, and a Drake source.

Every trajectory evaluates, at time ``t``, the desired load state

    [p_d (3), quaternion (w, x, y, z) (4), v_d (3), omega_d (3), a_d (3), alpha_d (3)]

(19 numbers, all world frame; ``omega_d``/``alpha_d`` are the world angular
velocity/acceleration, ``dR_d/dt = [omega_d]x R_d``), described once by
:data:`coop_drake.trajectories.load_state_layout.DESIRED_LOAD_STATE`. These give ``x_d``,
``xdot_d = [v_d; omega_d]`` and ``xddot_d = [a_d; alpha_d]`` of eqs. (29)-(34).
Trajectories are defined for all ``t``: before ``0`` they hold the initial pose at
rest, after ``duration`` the final pose at rest. Derivatives are analytic and
mutually consistent (tested against finite differences).

Classes: :class:`Hold`, :class:`PointToPoint` (quintic / minimum-jerk; the geodesic
rotation between two orientations, or a given rotation vector of any angle),
:class:`Periodic` (circle or figure-eight with an orientation wobble,
smoothly ramped in and out), :class:`Multisine` (a sum of sines in all six load
coordinates, for persistent excitation) and :class:`Sequence` (back-to-back segments).
:class:`coop_drake.systems.trajectory_source.LoadTrajectorySource` wraps any of them as a
Drake ``LeafSystem``.
"""

from __future__ import annotations

import math
from collections import abc
from dataclasses import dataclass
from typing import Any

import numpy as np

from coop_drake.geometry.rotation import (
    quaternion_multiply,
    quaternion_to_rotation_matrix,
    rotation_exp,
    rotation_log,
    rotation_matrix_to_quaternion,
)
from coop_drake.numerics.array_types import ArrayLike, FloatArray
from coop_drake.trajectories.load_state_layout import (
    ACCELERATION,
    ANGULAR_ACCELERATION,
    ANGULAR_VELOCITY,
    DESIRED_LOAD_STATE,
    DESIRED_LOAD_STATE_SIZE,
    POSITION,
    QUATERNION,
    VELOCITY,
)

__all__ = [
    "STATE_SIZE",
    "LoadState",
    "LoadTrajectory",
    "Hold",
    "PointToPoint",
    "Periodic",
    "Multisine",
    "quintic",
]

#: Size of the ``desired_load_state`` vector (19; see ``load_state_layout``).
STATE_SIZE = DESIRED_LOAD_STATE_SIZE
#: A given rotation vector and the geodesic one between the same endpoints that differ
#: by at most this (rad) are the same turn (they differ by rounding only).
SAME_TURN_TOLERANCE = 1e-9
#: Largest angle (rad) between ``R_goal`` and ``exp(rotation_vector) R0`` accepted by
#: :class:`PointToPoint` when both are given.
GOAL_MISMATCH_TOLERANCE = 1e-6


def quintic(tau: float) -> tuple[float, float, float]:
    """Minimum-jerk time scaling on ``tau in [0, 1]`` (clamped outside).

    ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``; returns ``(s, ds/dtau, d2s/dtau2)``,
    with ``s, s', s''`` = ``(0, 0, 0)`` at 0 and ``(1, 0, 0)`` at 1.
    """
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    return (t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau)),
            30.0 * t2 * (1.0 - tau) * (1.0 - tau),
            60.0 * tau * (1.0 + tau * (-3.0 + 2.0 * tau)))


def _as_vec3(name: str, v: ArrayLike) -> FloatArray:
    a: FloatArray = np.asarray(v, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,); got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or Inf")
    return a.copy()


def _as_unit(name: str, v: ArrayLike) -> FloatArray:
    u = _as_vec3(name, v)
    n = np.linalg.norm(u)
    if n < 1e-12:
        raise ValueError(f"{name} must be non-zero")
    unit: FloatArray = u / n
    return unit


def _as_quaternion(name: str, rotation: ArrayLike) -> FloatArray:
    """Unit quaternion (w >= 0) from a (3, 3) rotation matrix or a (4,) quaternion."""
    rot: FloatArray = np.asarray(rotation, dtype=float)
    if not np.all(np.isfinite(rot)):
        raise ValueError(f"{name} contains NaN or Inf")
    if rot.shape == (3, 3):
        try:
            return rotation_matrix_to_quaternion(rot)
        except ValueError as e:
            raise ValueError(f"{name}: {e}") from None
    if rot.shape == (4,):
        n = np.linalg.norm(rot)
        if abs(n - 1.0) > 1e-6:
            raise ValueError(f"{name} is not a unit quaternion (norm {n})")
        q: FloatArray = rot / n
        return q if q[0] >= 0 else -q
    raise ValueError(f"{name} must be a (3, 3) rotation matrix or a (4,) quaternion "
                     f"(w, x, y, z); got shape {rot.shape}")


def _right_mult_columns(q0: FloatArray) -> FloatArray:
    """``M`` with ``M @ a = a * q0`` (Hamilton product) for any quaternion ``a``."""
    return quaternion_multiply(np.eye(4), q0).T


@dataclass(frozen=True)
class LoadState:
    """Desired load state at one instant (world frame).

    Attributes:
        p: ``(3,)`` position ``p_d``.
        R: ``(3, 3)`` rotation ``R_d``.
        quaternion: ``(4,)`` ``(w, x, y, z)`` of ``R_d``.
        v: ``(3,)`` linear velocity.
        omega: ``(3,)`` angular velocity.
        a: ``(3,)`` linear acceleration.
        alpha: ``(3,)`` angular acceleration.
    """

    p: FloatArray
    R: FloatArray
    quaternion: FloatArray
    v: FloatArray
    omega: FloatArray
    a: FloatArray
    alpha: FloatArray

    @property
    def twist(self) -> FloatArray:
        """``xdot_d = [v; omega]`` (6,)."""
        return np.concatenate([self.v, self.omega])

    @property
    def acceleration(self) -> FloatArray:
        """``xddot_d = [a; alpha]`` (6,)."""
        return np.concatenate([self.a, self.alpha])

    def to_vector(self) -> FloatArray:
        """The desired load state vector ``[p, quaternion, v, omega, a, alpha]`` (19,)."""
        return np.concatenate([getattr(self, _LOAD_STATE_ATTRIBUTE[name]) for name in DESIRED_LOAD_STATE.names])


#: The :class:`LoadState` attribute of each field of the desired load state vector.
_LOAD_STATE_ATTRIBUTE = {"position": "p", "quaternion": "quaternion", "velocity": "v", "angular_velocity": "omega",
                         "acceleration": "a", "angular_acceleration": "alpha"}


class LoadTrajectory:
    """Base class. Subclasses implement ``_fill(t, out)`` writing the desired load state (19,).

    Attributes:
        duration: time (from local 0) after which the final pose is held at rest
            (``inf`` for endless trajectories).
    """

    duration: float = math.inf

    def _fill(self, t: float, out: FloatArray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def initial_pose(self) -> tuple[FloatArray, FloatArray]:
        """``(p, quaternion)`` at ``t = 0``."""
        x = self.evaluate_vector(0.0)
        return x[POSITION].copy(), x[QUATERNION].copy()

    def final_pose(self) -> tuple[FloatArray, FloatArray]:
        """``(p, quaternion)`` at ``t = duration`` (raises for endless trajectories)."""
        if not math.isfinite(self.duration):
            raise ValueError("trajectory has infinite duration; no final pose")
        x = self.evaluate_vector(self.duration)
        return x[POSITION].copy(), x[QUATERNION].copy()

    def evaluate_vector(self, t: float, out: FloatArray | None = None) -> FloatArray:
        """The desired load state vector (19,) at ``t`` (written into ``out`` if given). Cheap: hot path."""
        if out is None:
            out = np.empty(STATE_SIZE)
        self._fill(float(t), out)
        return out

    def evaluate(self, t: float) -> LoadState:
        """The :class:`LoadState` at ``t``."""
        x = self.evaluate_vector(t)
        parts = {_LOAD_STATE_ATTRIBUTE[name]: view.copy() for name,
                 view in zip(DESIRED_LOAD_STATE.names, DESIRED_LOAD_STATE.views(x))}
        return LoadState(R=quaternion_to_rotation_matrix(parts["quaternion"], validate=False), **parts)

    __call__ = evaluate


class Hold(LoadTrajectory):
    """Constant pose at rest.

    Args:
        position: ``(3,)`` world position.
        rotation: ``(3, 3)`` rotation matrix or ``(4,)`` unit quaternion ``(w, x, y, z)``.
        duration: segment length (for :class:`Sequence`); ``inf`` by default.
    """

    def __init__(self, position: ArrayLike, rotation: ArrayLike, duration: float = math.inf) -> None:
        if not duration >= 0:
            raise ValueError(f"duration must be >= 0; got {duration}")
        self.duration = float(duration)
        self._x = np.zeros(STATE_SIZE)
        self._x[POSITION] = _as_vec3("position", position)
        self._x[QUATERNION] = _as_quaternion("rotation", rotation)

    def _fill(self, t: float, out: FloatArray) -> None:
        out[:] = self._x


class PointToPoint(LoadTrajectory):
    """Minimum-jerk move between two poses, then a hold at the goal.

    With ``s(t) = quintic(t / duration)``:

    * ``p(t) = p0 + s (p_goal - p0)``, ``v = sdot (p_goal - p0)``, ``a = sddot (p_goal - p0)``;
    * ``R(t) = exp(s phi) R0`` with a world-frame rotation vector ``phi``, so that
      ``dR/dt = sdot [phi]x R``: ``omega = sdot phi``, ``alpha = sddot phi`` exactly,
      for any angle ``|phi|``.

    Which ``phi``: without ``rotation_vector``, the geodesic
    ``phi = log(R_goal R0^T)`` (``|phi| <= pi``, the shortest turn). With
    ``rotation_vector`` the load turns by exactly that vector, whatever its angle
    (``[4 pi, 0, 0]``: two full turns about x; ``[1.5 pi, 0, 0]``: three quarters
    of a turn, not the quarter turn back): the geodesic's own arithmetic is kept
    when it is that same turn (the two differ by less than
    :data:`SAME_TURN_TOLERANCE`, i.e. by rounding: any angle below pi), and the
    given vector is used otherwise.

    Args:
        p0, p_goal: ``(3,)`` start and goal positions.
        R0, R_goal: start/goal rotations, ``(3, 3)`` or ``(4,)`` quaternions.
            ``R_goal`` may be None when ``rotation_vector`` is given
            (``exp(rotation_vector) R0``); when both are given they must agree
            to :data:`GOAL_MISMATCH_TOLERANCE`.
        duration: move time ``> 0``.
        rotation_vector: ``(3,)`` world-frame rotation vector (rad) to turn
            through; None: the shortest turn from ``R0`` to ``R_goal``.

    Raises:
        ValueError: a bad argument (named), neither ``R_goal`` nor
            ``rotation_vector``, or a ``R_goal`` that is not
            ``exp(rotation_vector) R0``.
    """

    def __init__(self, p0: ArrayLike, R0: ArrayLike, p_goal: ArrayLike, R_goal: ArrayLike | None, duration: float,
                 *, rotation_vector: ArrayLike | None = None) -> None:
        duration = float(duration)
        if not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be finite and > 0; got {duration}")
        self.duration = duration
        self._p0 = _as_vec3("p0", p0)
        self._dp = _as_vec3("p_goal", p_goal) - self._p0
        q0 = _as_quaternion("R0", R0)
        R0m = quaternion_to_rotation_matrix(q0)
        turn = None if rotation_vector is None else _as_vec3("rotation_vector", rotation_vector)
        if R_goal is None:
            if turn is None:
                raise ValueError("R_goal or rotation_vector is required")
            R_goal = rotation_exp(turn) @ R0m
        qg = _as_quaternion("R_goal", R_goal)
        Rg = quaternion_to_rotation_matrix(qg)
        self._phi = _turn_vector(rotation_log(Rg @ R0m.T), turn, R0m, Rg)
        theta = float(np.linalg.norm(self._phi))
        self._half_theta = 0.5 * theta
        axis = self._phi / theta if theta > 0 else np.zeros(3)
        M = _right_mult_columns(q0)
        # q(t) = [cos(s theta/2), sin(s theta/2) axis] * q0 = cos(.) m_c + sin(.) m_s
        self._m_c = M[:, 0].copy()
        self._m_s = M[:, 1:] @ axis
        # The same numbers as Python floats: _fill runs once per plant step, and scalar
        # arithmetic with one array assignment costs a fraction of six small numpy ops.
        self._scalars: tuple[Any, ...] = tuple(
            x.tolist() for x in (self._p0, self._dp, self._m_c, self._m_s, self._phi))

    @property
    def rotation_vector(self) -> FloatArray:
        """``(3,)`` the world-frame rotation vector ``phi`` the move turns through (rad)."""
        return self._phi.copy()

    def _fill(self, t: float, out: FloatArray) -> None:
        T = self.duration
        s, ds, dds = quintic(t / T)
        ds /= T
        dds /= T * T
        (p0, p1, p2), (d0, d1, d2), (c0, c1, c2, c3), (m0, m1, m2, m3), (f0, f1, f2) = self._scalars
        h = s * self._half_theta
        ch, sh = math.cos(h), math.sin(h)
        out[:] = (  # the fields of DESIRED_LOAD_STATE in order (checked below the class)
            p0 + s * d0, p1 + s * d1, p2 + s * d2,  # p = p0 + s (p_goal - p0)
            ch * c0 + sh * m0, ch * c1 + sh * m1, ch * c2 + sh * m2, ch * c3 + sh * m3,  # exp(s phi) R0
            ds * d0, ds * d1, ds * d2,
            ds * f0, ds * f1, ds * f2,  # omega = sdot phi
            dds * d0, dds * d1, dds * d2,
            dds * f0, dds * f1, dds * f2,  # alpha = sddot phi
        )


def _turn_vector(geodesic: FloatArray, turn: FloatArray | None, R0: FloatArray, R_goal: FloatArray) -> FloatArray:
    """The rotation vector ``phi`` of :class:`PointToPoint`'s path ``R(s) = exp(s phi) R0``.

    ``geodesic`` (``log(R_goal R0^T)``) when no ``turn`` is given or when it is
    the same turn to rounding (:data:`SAME_TURN_TOLERANCE`); otherwise ``turn``,
    after checking that it ends at ``R_goal``.
    """
    if turn is None or np.linalg.norm(geodesic - turn) <= SAME_TURN_TOLERANCE:
        return geodesic
    mismatch = float(np.linalg.norm(rotation_log(rotation_exp(turn) @ R0 @ R_goal.T)))
    if mismatch > GOAL_MISMATCH_TOLERANCE:
        raise ValueError(f"R_goal is not exp(rotation_vector) R0: they are {mismatch:.3g} rad apart")
    return turn


# PointToPoint._fill writes the whole vector in one assignment, so it relies on this order.
if DESIRED_LOAD_STATE.names != ("position", "quaternion", "velocity", "angular_velocity", "acceleration",
                                "angular_acceleration"):
    raise ImportError("PointToPoint._fill writes the desired load state in an order that is no longer "
                      f"DESIRED_LOAD_STATE's ({', '.join(DESIRED_LOAD_STATE.names)}); update it")


class Periodic(LoadTrajectory):
    """Circle or figure-eight about a centre with an orientation wobble, ramped in/out.

    Exact formula, with ``tau = t``, ``Om = 2 pi / period``, ``Om_w = 2 pi / wobble_period``
    and plane axes ``u1, u2`` (orthonormalised):

    * base path ``f(tau)``: circle ``A [cos(Om tau), sin(Om tau)]``; figure-eight
      (1:2 Lissajous) ``A [sin(Om tau), sin(2 Om tau) / 2]``;
    * ramp ``beta(tau)``: ``quintic(tau / T_r)`` on ``[0, T_r]``, 1 afterwards; with a
      finite ``duration`` D also ``quintic((D - tau) / T_r)`` on ``[D - T_r, D]``
      and 0 after ``D`` (requires ``D >= 2 T_r``); 0 before 0;
    * ``p = c + beta(tau) (f_1 u1 + f_2 u2)``, so ``v = beta' f + beta f'`` and
      ``a = beta'' f + 2 beta' f' + beta f''`` (mapped into the plane);
    * ``theta = beta(tau) A_w sin(Om_w tau)``, ``R = exp(theta axis) R0``,
      ``omega = thetadot axis``, ``alpha = thetaddot axis``.

    Hence the trajectory starts (and, for finite ``duration``, ends) at rest at
    ``(centre, R0)`` with zero acceleration; the circle spirals out to radius
    ``A`` during the first ``T_r``.

    Args:
        centre: ``(3,)`` centre, also the start pose's position.
        R0: nominal rotation, ``(3, 3)`` or ``(4,)``.
        amplitude: ``A >= 0`` (circle radius / figure-eight half-width).
        period: ``> 0``, time of one loop.
        shape: ``"circle"`` or ``"figure_eight"``.
        plane_axes: ``(u1, u2)`` spanning the plane (default world x, y).
        wobble_axis: world axis of the orientation wobble.
        wobble_amplitude: ``A_w`` in rad (default 0).
        wobble_period: ``T_w > 0`` (default ``period``).
        ramp_time: ``T_r > 0`` (default ``period``).
        duration: ``inf`` (default) or finite ``>= 2 T_r``: ramp out and hold.
    """

    def __init__(self, centre: ArrayLike, R0: ArrayLike, amplitude: float, period: float, shape: str = "circle", *,
                 plane_axes: abc.Sequence[ArrayLike] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
                 wobble_axis: ArrayLike = (0.0, 0.0, 1.0),
                 wobble_amplitude: float = 0.0, wobble_period: float | None = None,
                 ramp_time: float | None = None, duration: float = math.inf) -> None:
        if shape not in ("circle", "figure_eight"):
            raise ValueError(f"shape must be 'circle' or 'figure_eight'; got {shape!r}")
        for name, val in (("amplitude", amplitude), ("wobble_amplitude", wobble_amplitude)):
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"{name} must be finite and >= 0; got {val}")
        wobble_period = period if wobble_period is None else wobble_period
        ramp_time = period if ramp_time is None else ramp_time
        for name, val in (("period", period), ("wobble_period", wobble_period),
                          ("ramp_time", ramp_time)):
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be finite and > 0; got {val}")
        if not (duration == math.inf or (math.isfinite(duration) and duration >= 2 * ramp_time)):
            raise ValueError(f"duration must be inf or >= 2 * ramp_time = {2 * ramp_time}; "
                             f"got {duration}")
        self.shape = shape
        self.duration = float(duration)
        self._c = _as_vec3("centre", centre)
        u1 = _as_unit("plane_axes[0]", plane_axes[0])
        u2 = _as_vec3("plane_axes[1]", plane_axes[1])
        u2 = u2 - (u2 @ u1) * u1
        if np.linalg.norm(u2) < 1e-9:
            raise ValueError("plane_axes must not be parallel")
        u2 /= np.linalg.norm(u2)
        self._U = np.stack([u1, u2], axis=1)  # (3, 2)
        self._A = float(amplitude)
        self._Om = 2 * math.pi / period
        self._Aw = float(wobble_amplitude)
        self._Omw = 2 * math.pi / wobble_period
        self._Tr = float(ramp_time)
        self._axis = _as_unit("wobble_axis", wobble_axis)
        q0 = _as_quaternion("R0", R0)
        M = _right_mult_columns(q0)
        self._m_c = M[:, 0].copy()
        self._m_s = M[:, 1:] @ self._axis

    def _ramp(self, t: float) -> tuple[float, float, float]:
        return _ramp_in_out(t, self._Tr, self.duration)

    def _fill(self, t: float, out: FloatArray) -> None:
        b, db, ddb = self._ramp(t)
        A, Om = self._A, self._Om
        if self.shape == "circle":
            c, s = math.cos(Om * t), math.sin(Om * t)
            f = (A * c, A * s)
            df = (-A * Om * s, A * Om * c)
            ddf = (-A * Om * Om * c, -A * Om * Om * s)
        else:
            s1, c1 = math.sin(Om * t), math.cos(Om * t)
            s2, c2 = math.sin(2 * Om * t), math.cos(2 * Om * t)
            f = (A * s1, 0.5 * A * s2)
            df = (A * Om * c1, A * Om * c2)
            ddf = (-A * Om * Om * s1, -2 * A * Om * Om * s2)
        U = self._U
        C = np.array([[b * f[0], db * f[0] + b * df[0], ddb * f[0] + 2 * db * df[0] + b * ddf[0]],
                      [b * f[1], db * f[1] + b * df[1], ddb * f[1] + 2 * db * df[1] + b * ddf[1]]])
        PVA = U @ C  # columns: offset, velocity, acceleration
        out[POSITION] = self._c + PVA[:, 0]
        out[VELOCITY] = PVA[:, 1]
        out[ACCELERATION] = PVA[:, 2]
        Aw, Omw = self._Aw, self._Omw
        g, dg, ddg = (Aw * math.sin(Omw * t), Aw * Omw * math.cos(Omw * t),
                      -Aw * Omw * Omw * math.sin(Omw * t))
        th = b * g
        dth = db * g + b * dg
        ddth = ddb * g + 2 * db * dg + b * ddg
        out[QUATERNION] = math.cos(0.5 * th) * self._m_c + math.sin(0.5 * th) * self._m_s
        out[ANGULAR_VELOCITY] = dth * self._axis  # omega = thetadot axis
        out[ANGULAR_ACCELERATION] = ddth * self._axis  # alpha = thetaddot axis


def _ramp_in_out(t: float, ramp_time: float, duration: float) -> tuple[float, float, float]:
    """``beta, beta', beta''``: quintic up on [0, T_r], 1, quintic down on [D − T_r, D], 0 outside."""
    if t <= 0.0 or t >= duration:
        return 0.0, 0.0, 0.0
    if t < ramp_time:
        b, db, ddb = quintic(t / ramp_time)
        return b, db / ramp_time, ddb / (ramp_time * ramp_time)
    if t > duration - ramp_time:
        b, db, ddb = quintic((duration - t) / ramp_time)
        return b, -db / ramp_time, ddb / (ramp_time * ramp_time)
    return 1.0, 0.0, 0.0


class Multisine(LoadTrajectory):
    """A sum of sines in all six load coordinates, ramped in and out: a persistently exciting motion.

    Exact formula, with ``Om = 2 pi / period`` and for each coordinate ``j`` (x, y, z, then the
    rotations about world x, y, z) its harmonics ``h_jm`` (positive integers):

    * ``c_j(t) = A_j / M_j sum_m (h_j1 / h_jm) sin(h_jm Om t + pi m^2 / M_j)`` (amplitudes falling
      like ``1 / h`` so that the accelerations of the high harmonics stay moderate; Schroeder
      phases ``pi m^2 / M_j`` keep the peaks low); ``|c_j| <= A_j``;
    * ramp ``beta``: quintic up on ``[0, T_r]`` and down on ``[D - T_r, D]``, 0 outside;
      ``x_j = beta c_j`` with ``x_j' = beta' c_j + beta c_j'`` and
      ``x_j'' = beta'' c_j + 2 beta' c_j' + beta c_j''``;
    * ``p = p0 + x_{0:3}``; ``R = Rx(x_3) Ry(x_4) Rz(x_5) R0`` (rotations about the WORLD axes,
      composed left to right), so ``omega = x_3' e_x + x_4' Rx e_y + x_5' Rx Ry e_z`` and
      ``alpha = x_3'' e_x + x_4'' Rx e_y + x_4' (x_3' e_x) x Rx e_y + x_5'' Rx Ry e_z
      + x_5' (x_3' e_x + x_4' Rx e_y) x Rx Ry e_z``.

    Args:
        p0: ``(3,)`` start (and end) position.
        R0: start (and end) rotation, ``(3, 3)`` or ``(4,)``.
        position_amplitudes: ``A_0..A_2`` (m, ``>= 0``).
        rotation_amplitudes: ``A_3..A_5`` (rad, ``>= 0``).
        period: ``> 0``, the fundamental's period (s).
        harmonics: six lists of positive integers, one per coordinate.
        ramp_time: ``T_r > 0``.
        duration: ``D >= 2 T_r`` (finite).
    """

    def __init__(self, p0: ArrayLike, R0: ArrayLike, position_amplitudes: ArrayLike, rotation_amplitudes: ArrayLike,
                 period: float, harmonics: abc.Sequence[ArrayLike], *, ramp_time: float, duration: float) -> None:
        amplitudes = np.concatenate((_as_vec3("position_amplitudes", position_amplitudes),
                                     _as_vec3("rotation_amplitudes", rotation_amplitudes)))
        if np.any(amplitudes < 0):
            raise ValueError(f"multisine amplitudes must be >= 0; got {amplitudes.tolist()}")
        for name, val in (("period", period), ("ramp_time", ramp_time), ("duration", duration)):
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be finite and > 0; got {val}")
        if duration < 2 * ramp_time:
            raise ValueError(f"duration must be >= 2 * ramp_time = {2 * ramp_time}; got {duration}")
        if len(harmonics) != 6:
            raise ValueError(f"harmonics needs one list per coordinate (6); got {len(harmonics)}")
        # per coordinate: (amplitudes, angular frequencies, phases)
        self._terms: list[tuple[FloatArray, FloatArray, FloatArray]] = []
        Om = 2 * math.pi / period
        for j, h in enumerate(harmonics):
            h = np.asarray(h, dtype=float).reshape(-1)
            if h.size == 0 or np.any(h <= 0) or np.any(h != np.round(h)):
                raise ValueError(f"harmonics[{j}] must be a non-empty list of positive integers; got {h.tolist()}")
            M = h.size
            m = np.arange(1, M + 1)
            self._terms.append((amplitudes[j] / M * h[0] / h, h * Om, math.pi * m * m / M))
        self.duration = float(duration)
        self._Tr = float(ramp_time)
        self._p0 = _as_vec3("p0", p0)
        self._q0 = _as_quaternion("R0", R0)

    def _coordinates(self, t: float) -> FloatArray:
        """(6, 3): x_j, x_j', x_j'' of the six coordinates."""
        b, db, ddb = _ramp_in_out(t, self._Tr, self.duration)
        out = np.zeros((6, 3))
        if b == 0.0 and db == 0.0 and ddb == 0.0:
            return out
        for j, (a, w, phi) in enumerate(self._terms):
            s, c = np.sin(w * t + phi), np.cos(w * t + phi)
            f, df, ddf = float(a @ s), float((a * w) @ c), float(-(a * w * w) @ s)
            out[j] = (b * f, db * f + b * df, ddb * f + 2 * db * df + b * ddf)
        return out

    def _fill(self, t: float, out: FloatArray) -> None:
        x = self._coordinates(t)
        out[POSITION] = self._p0 + x[:3, 0]
        out[VELOCITY] = x[:3, 1]
        out[ACCELERATION] = x[:3, 2]
        th, dth, ddth = x[3:, 0], x[3:, 1], x[3:, 2]
        axes = np.eye(3)
        quats = [np.concatenate(([math.cos(0.5 * th[i])], math.sin(0.5 * th[i]) * axes[i])) for i in range(3)]
        q = quaternion_multiply(quaternion_multiply(quaternion_multiply(quats[0], quats[1]), quats[2]), self._q0)
        out[QUATERNION] = q
        Rx = rotation_exp(th[0] * axes[0])
        Rxy = Rx @ rotation_exp(th[1] * axes[1])
        u_y, u_z = Rx @ axes[1], Rxy @ axes[2]  # the second and third world rotation axes, as turned
        w_x = dth[0] * axes[0]
        w_xy = w_x + dth[1] * u_y
        out[ANGULAR_VELOCITY] = w_xy + dth[2] * u_z
        out[ANGULAR_ACCELERATION] = (ddth[0] * axes[0] + ddth[1] * u_y + dth[1] * np.cross(w_x, u_y)
                                     + ddth[2] * u_z + dth[2] * np.cross(w_xy, u_z))
