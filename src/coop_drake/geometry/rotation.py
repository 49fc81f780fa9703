"""SO(3) utilities: quaternions, exp/log, left Jacobian, orientation error.

Conventions (package-wide): quaternions are ``(w, x, y, z)``; rotation vectors
``phi`` are world-frame (``R = exp([phi]x)``); angular velocities are world frame.

The controller's orientation error is the world-frame rotation vector

    phi = log(E),   E = R R_d^T,

and, with ``dR/dt = [w]x R`` and ``dR_d/dt = [w_d]x R_d``,

    dE/dt = [w - E w_d]x E,    d(phi)/dt = J_l^{-1}(phi) (w - E w_d),

where ``J_l`` is the left Jacobian of SO(3) (``d exp(phi) exp(phi)^T =
[J_l(phi) dphi]x``). Note ``J_l(phi) phi = phi``.

All functions accept a single item (``(3,)``, ``(4,)``, ``(3, 3)``) or a batch
with leading axes (``(..., 3)``, ``(..., 4)``, ``(..., 3, 3)``), using a fixed
small number of numpy calls and no Python loops. Validation is done by the
public functions unless ``validate=False``; the ``*_unchecked`` style hot paths
are the same functions with ``validate=False``.

Two implementations, kept apart: the numpy functions (the reference, used by the
numpy control law :mod:`coop_drake.law.reference_law`; they call no compiled code)
and the compiled ``*_kernel`` functions at the end of the module (Shepperd
quaternion, log, ``J_l^{-1} u``, ``R(q)``) for the compiled law, tested against the
numpy ones.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from coop_drake.numerics.array_types import ArrayLike, FloatArray
from coop_drake.numerics.checks import check_finite
from coop_drake.numerics.kernel_types import KernelDecorator

_jit: KernelDecorator = numba.njit(cache=True, nogil=True)

__all__ = [
    "hat",
    "quaternion_to_rotation_matrix",
    "rotation_matrix_to_quaternion",
    "quaternion_multiply",
    "quaternion_normalize",
    "rotation_exp",
    "rotation_log",
    "left_jacobian",
    "left_jacobian_inverse",
    "orientation_error",
    "orientation_error_rate",
    "orientation_error_and_rate",
]

# Below this angle the closed forms lose accuracy (cancellation ~ eps/theta^2);
# Taylor series truncated after theta^6 are exact to ~1e-16 there.
_SMALL_ANGLE = 0.1
_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def _as_array(name: str, a: ArrayLike, last_shape: tuple[int, ...]) -> FloatArray:
    arr: FloatArray = np.asarray(a, dtype=float)
    n = len(last_shape)
    if arr.ndim < n or arr.shape[arr.ndim - n:] != last_shape:
        raise ValueError(
            f"{name} must have shape {last_shape} or (..., {', '.join(map(str, last_shape))}); "
            f"got {arr.shape}")
    return arr


def _check_rotation(name: str, R: FloatArray, tol: float) -> None:
    check_finite(name, R)
    RtR = np.swapaxes(R, -1, -2) @ R
    if np.max(np.abs(RtR - np.eye(3)), initial=0.0) > tol:
        raise ValueError(f"{name} is not orthonormal (|R^T R - I| > {tol})")
    if np.any(np.linalg.det(R) <= 0.0):
        raise ValueError(f"{name} has det <= 0 (not a proper rotation)")


# cross(a, b)_k = sum_ij eps_kij a_i b_j as one product of the flattened outer product.
_F64 = np.dtype(np.float64)
_EPS_CROSS = np.zeros((9, 3))
for _k, _i, _j, _s in ((0, 1, 2, 1.0), (0, 2, 1, -1.0), (1, 2, 0, 1.0), (1, 0, 2, -1.0),
                       (2, 0, 1, 1.0), (2, 1, 0, -1.0)):
    _EPS_CROSS[3 * _i + _j, _k] = _s


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product of 3-vectors along the last axis (batched, broadcasting).

    Several times faster than ``np.cross`` on the small arrays of the control loop:
    single vectors use scalar arithmetic, float batches one outer product and one
    matrix product with the Levi-Civita tensor (bit-identical for finite input, since
    the extra terms are exact zeros).
    """
    if type(a) is np.ndarray and type(b) is np.ndarray and a.dtype == _F64 and b.dtype == _F64:
        if a.shape == (3,) and b.shape == (3,):
            a0, a1, a2 = a.tolist()
            b0, b1, b2 = b.tolist()
            return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))
        if a.shape[-1:] == (3,) and b.shape[-1:] == (3,):
            o = a[..., :, None] * b[..., None, :]
            c = o.reshape(o.shape[:-2] + (9,)) @ _EPS_CROSS
            # Non-finite products make c non-finite (inf * 0); the sum of finite entries
            # is finite unless it overflows. Either way the reference below decides.
            if math.isfinite(c.sum()):
                return c
    return _cross_stack(a, b)


def _cross_stack(a: FloatArray, b: FloatArray) -> FloatArray:
    """Reference component-wise cross product (also used for non-float / non-finite input)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out: FloatArray = np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)
    return out


def hat(v: FloatArray) -> FloatArray:
    """Skew-symmetric matrix ``[v]x`` with ``[v]x u = v x u`` (batched).

    Args:
        v: ``(..., 3)`` vector(s).

    Returns:
        ``(..., 3, 3)`` skew matrices.
    """
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape[:-1] + (3, 3))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    S[..., 0, 1] = -z
    S[..., 0, 2] = y
    S[..., 1, 0] = z
    S[..., 1, 2] = -x
    S[..., 2, 0] = -y
    S[..., 2, 1] = x
    return S


def quaternion_normalize(q: FloatArray) -> FloatArray:
    """Return ``q / |q|`` (batched).

    Raises:
        ValueError: if ``q`` is not ``(..., 4)``, not finite, or has norm < 1e-12.
    """
    q = _as_array("q", q, (4,))
    check_finite("q", q)
    n: FloatArray = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError("q has (near) zero norm; cannot normalise")
    return q / n


def quaternion_to_rotation_matrix(q: FloatArray, *, normalize: bool = False,
                                  validate: bool = True, tol: float = 1e-6) -> FloatArray:
    """Rotation matrix of a quaternion ``(w, x, y, z)`` (batched).

    Args:
        q: ``(..., 4)`` quaternion(s), ``(w, x, y, z)``.
        normalize: if True, ``q`` is normalised first (any non-zero norm accepted).
        validate: if True (and not ``normalize``), require finite, unit ``q``.
        tol: allowed ``| |q| - 1 |`` when validating.

    Returns:
        ``(..., 3, 3)`` rotation matrices.

    Raises:
        ValueError: wrong shape, NaN/Inf, or non-unit quaternion.
    """
    if normalize:
        q = quaternion_normalize(q)
    else:
        q = _as_array("q", q, (4,)) if validate else np.asarray(q, dtype=float)
        if validate:
            check_finite("q", q)
            if np.any(np.abs(np.linalg.norm(q, axis=-1) - 1.0) > tol):
                raise ValueError(f"q is not a unit quaternion (| |q| - 1 | > {tol}); "
                                 "pass normalize=True to normalise")
    if q.shape == (4,):  # one quaternion: the same formula on Python floats, one numpy call
        return np.array(_rotation_entries(*q.tolist())).reshape(3, 3)
    return np.stack(_rotation_entries(q[..., 0], q[..., 1], q[..., 2], q[..., 3]), axis=-1).reshape(
        q.shape[:-1] + (3, 3))


def _rotation_entries(w: Any, x: Any, y: Any, z: Any) -> tuple[Any, ...]:
    """The 9 entries of R(q), row by row, for a unit quaternion (w, x, y, z) given as four
    floats or four arrays of one shape."""
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


def rotation_matrix_to_quaternion(R: FloatArray, *, validate: bool = True,
                                  tol: float = 1e-6) -> FloatArray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix (batched).

    Uses Shepperd's method (the largest of ``w, x, y, z`` is computed from a
    diagonal combination), so it is accurate for all rotations, including
    angles near pi. The result is normalised.

    Args:
        R: ``(..., 3, 3)`` rotation matrix / matrices.
        validate: if True, require finite, orthonormal, det +1 input.
        tol: tolerance on ``|R^T R - I|`` when validating.

    Returns:
        ``(..., 4)`` quaternions with non-negative ``w``.

    Raises:
        ValueError: wrong shape, NaN/Inf, or not a rotation.
    """
    R = _as_array("R", R, (3, 3))
    if validate:
        _check_rotation("R", R, tol)
    return _quat_batched(R)


# c = [t0, t1, t2, t3, d21, d02, d10, s21, s02, s10] = R.reshape(9) @ _SHEP + _SHEP0, where
# t_j = 4 * (w^2, x^2, y^2, z^2), d = differences, s = sums of off-diagonal pairs.
_SHEP = np.zeros((9, 10))
for _j, _signs in enumerate([(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)]):
    _SHEP[[0, 4, 8], _j] = _signs
for _col, (_a, _b, _sg) in enumerate([(7, 5, -1), (2, 6, -1), (3, 1, -1),
                                      (7, 5, 1), (2, 6, 1), (3, 1, 1)], start=4):
    _SHEP[_a, _col] = 1.0
    _SHEP[_b, _col] = _sg
_SHEP0 = np.array([1.0, 1, 1, 1, 0, 0, 0, 0, 0, 0])
# Candidate quaternion (times 4 q_pivot) for pivot w, x, y, z, as indices into c.
_SHEP_IDX = np.array([[0, 4, 5, 6], [4, 1, 9, 8], [5, 9, 2, 7], [6, 8, 7, 3]])


def _quat_batched(R: FloatArray) -> FloatArray:
    c = R.reshape(R.shape[:-2] + (9,)) @ _SHEP + _SHEP0
    cand = c[..., _SHEP_IDX]  # (..., 4 pivots, 4)
    idx = np.argmax(c[..., :4], axis=-1)
    q: FloatArray = np.take_along_axis(cand, idx[..., None, None], axis=-2)[..., 0, :]
    # normalise and make w >= 0 in one scale
    scale: FloatArray = np.where(q[..., :1] < 0.0, -1.0, 1.0) / np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    return q * scale


def quaternion_multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product ``a * b`` of ``(w, x, y, z)`` quaternions (batched).

    ``R(a * b) = R(a) R(b)``.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def _theta(phi: FloatArray) -> FloatArray:
    th: FloatArray = np.sqrt(np.sum(phi * phi, axis=-1))
    return th


def rotation_exp(phi: FloatArray, *, validate: bool = True) -> FloatArray:
    """Exponential map ``exp([phi]x)`` (Rodrigues), batched, series near 0.

    Args:
        phi: ``(..., 3)`` rotation vector(s) (angle * unit axis).
        validate: check shape and finiteness.

    Returns:
        ``(..., 3, 3)`` rotation matrices.
    """
    phi = _as_array("phi", phi, (3,)) if validate else np.asarray(phi, dtype=float)
    if validate:
        check_finite("phi", phi)
    th = _theta(phi)
    th2 = th * th
    small = th < _SMALL_ANGLE
    ths = np.where(small, 1.0, th)
    # sin(th)/th and (1 - cos th)/th^2 with Taylor series near 0.
    a = np.where(small, 1 - th2 / 6 * (1 - th2 / 20 * (1 - th2 / 42)), np.sin(ths) / ths)
    half = np.sin(0.5 * ths) / ths
    b = np.where(small, 0.5 - th2 / 24 * (1 - th2 / 30 * (1 - th2 / 56)), 2 * half * half)
    K = hat(phi)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def rotation_log(R: FloatArray, *, validate: bool = True, tol: float = 1e-6) -> FloatArray:
    """Logarithm map: rotation vector ``phi`` with ``exp([phi]x) = R``, ``|phi| <= pi``.

    Goes through a Shepperd quaternion and ``phi = 2 atan2(|v|, w) v/|v|``, which
    is accurate near angle 0 and near pi (where the axis is still well
    defined; at exactly pi the sign of ``phi`` is arbitrary).

    Args:
        R: ``(..., 3, 3)`` rotation matrix / matrices.
        validate: require finite, orthonormal, det +1 input.
        tol: orthonormality tolerance.

    Returns:
        ``(..., 3)`` rotation vectors.
    """
    R = _as_array("R", R, (3, 3))
    if validate:
        _check_rotation("R", R, tol)
    return _quaternion_log(_quat_batched(R))


def _quaternion_log(q: FloatArray) -> FloatArray:
    """Rotation vector of unit quaternion(s) with ``w >= 0``."""
    w = q[..., 0]
    v = q[..., 1:]
    s = np.sqrt(np.sum(v * v, axis=-1))
    tiny = s < 1e-12
    ss = np.where(tiny, 1.0, s)
    # 2 atan2(s, w)/s -> 2/w as s -> 0 (w ~ 1 there).
    f = np.where(tiny, 2.0 / np.maximum(w, 0.5), 2.0 * np.arctan2(s, w) / ss)
    return f[..., None] * v


def _jl_coefficients(th: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(1 - cos th)/th^2 and (th - sin th)/th^3, with series near 0."""
    th2 = th * th
    small = th < _SMALL_ANGLE
    ths = np.where(small, 1.0, th)
    half = np.sin(0.5 * ths) / ths
    a = np.where(small, 0.5 - th2 / 24 * (1 - th2 / 30 * (1 - th2 / 56)), 2 * half * half)
    b = np.where(small, 1.0 / 6 - th2 / 120 * (1 - th2 / 42 * (1 - th2 / 72)),
                 (ths - np.sin(ths)) / (ths * ths * ths))
    return a, b


def left_jacobian(phi: FloatArray, *, validate: bool = True) -> FloatArray:
    """Left Jacobian of SO(3), ``J_l(phi) = I + (1-cos)/th^2 K + (th-sin)/th^3 K^2``.

    ``d/dt exp(phi) exp(phi)^T = [J_l(phi) phi_dot]x``, ``K = [phi]x``.

    Args:
        phi: ``(..., 3)`` rotation vector(s).
        validate: check shape and finiteness.

    Returns:
        ``(..., 3, 3)``.
    """
    phi = _as_array("phi", phi, (3,)) if validate else np.asarray(phi, dtype=float)
    if validate:
        check_finite("phi", phi)
    a, b = _jl_coefficients(_theta(phi))
    K = hat(phi)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def _jl_inverse_coefficient(th: FloatArray) -> FloatArray:
    """c(th) = 1/th^2 - (1 + cos th)/(2 th sin th), series near 0."""
    th2 = th * th
    small = th < _SMALL_ANGLE
    ths = np.where(small, 1.0, th)
    closed = 1.0 / (ths * ths) - (1.0 + np.cos(ths)) / (2.0 * ths * np.sin(ths))
    series = 1.0 / 12 + th2 / 720 + th2 * th2 / 30240 + th2 * th2 * th2 / 1209600
    return np.where(small, series, closed)


def left_jacobian_inverse(phi: FloatArray, *, validate: bool = True) -> FloatArray:
    """Inverse left Jacobian ``J_l^{-1}(phi) = I - K/2 + c(th) K^2``.

    ``c(th) = 1/th^2 - (1 + cos th)/(2 th sin th)`` (series near 0). Singular at
    ``th = 2 pi``; ``rotation_log`` returns ``th <= pi`` so it is finite there.

    Args:
        phi: ``(..., 3)`` rotation vector(s), ``|phi| < 2 pi``.
        validate: check shape, finiteness and ``|phi| < 2 pi``.

    Returns:
        ``(..., 3, 3)``.
    """
    phi = _as_array("phi", phi, (3,)) if validate else np.asarray(phi, dtype=float)
    th = _theta(phi)
    if validate:
        check_finite("phi", phi)
        if np.any(th >= 2 * np.pi - 1e-9):
            raise ValueError("phi has norm >= 2*pi; J_l^{-1} is singular there")
    c = _jl_inverse_coefficient(th)
    K = hat(phi)
    return np.eye(3) - 0.5 * K + c[..., None, None] * (K @ K)


def orientation_error(R: FloatArray, R_d: FloatArray, *, validate: bool = True,
                      tol: float = 1e-6) -> FloatArray:
    """World-frame orientation error ``phi = log(R R_d^T)`` (batched).

    Args:
        R: ``(..., 3, 3)`` actual orientation(s).
        R_d: ``(..., 3, 3)`` desired orientation(s) (broadcastable with ``R``).
        validate: check both are rotations.
        tol: orthonormality tolerance.

    Returns:
        ``(..., 3)`` rotation vector, ``|phi| <= pi``.
    """
    if validate:
        R = _as_array("R", R, (3, 3))
        R_d = _as_array("R_d", R_d, (3, 3))
        _check_rotation("R", R, tol)
        _check_rotation("R_d", R_d, tol)
    E = R @ np.swapaxes(R_d, -1, -2)
    return rotation_log(E, validate=False)


def orientation_error_rate(phi: FloatArray, omega: FloatArray,
                           omega_d_rotated: FloatArray, *, validate: bool = True) -> FloatArray:
    """Time derivative of ``phi = log(R R_d^T)``: ``J_l^{-1}(phi) (omega - E omega_d)``.

    Args:
        phi: ``(..., 3)`` current error ``log(E)``, ``E = R R_d^T``.
        omega: ``(..., 3)`` world angular velocity of ``R``.
        omega_d_rotated: ``(..., 3)`` ``E @ omega_d``, the desired world angular
            velocity rotated by the error (``E omega_d = R R_d^T omega_d``).
        validate: check shapes/finiteness and ``|phi| < 2 pi``.

    Returns:
        ``(..., 3)`` ``d phi / dt``.
    """
    if validate:
        omega = _as_array("omega", omega, (3,))
        omega_d_rotated = _as_array("omega_d_rotated", omega_d_rotated, (3,))
        check_finite("omega", omega)
        check_finite("omega_d_rotated", omega_d_rotated)
    phi = np.asarray(phi, dtype=float)
    u: FloatArray = np.asarray(omega, dtype=float) - omega_d_rotated
    if validate:
        phi = _as_array("phi", phi, (3,))
        check_finite("phi", phi)
        if np.any(_theta(phi) >= 2 * np.pi - 1e-9):
            raise ValueError("phi has norm >= 2*pi; J_l^{-1} is singular there")
    # J_l^{-1} u = u - (phi x u)/2 + c (phi (phi . u) - th^2 u), batched.
    th2: FloatArray = np.sum(phi * phi, axis=-1, keepdims=True)
    c = _jl_inverse_coefficient(np.sqrt(th2[..., 0]))[..., None]
    pxu: FloatArray = phi[..., _I1] * u[..., _I2] - phi[..., _I2] * u[..., _I1]
    d: FloatArray = np.sum(phi * u, axis=-1, keepdims=True)
    return u - 0.5 * pxu + c * (phi * d - th2 * u)


def orientation_error_and_rate(R: FloatArray, R_d: FloatArray, omega: FloatArray,
                               omega_d: FloatArray, *, validate: bool = True
                               ) -> tuple[FloatArray, FloatArray]:
    """Convenience: ``(phi, phi_dot)`` from ``R, R_d, omega, omega_d`` (batched).

    Returns:
        ``phi = log(R R_d^T)`` and ``phi_dot = J_l^{-1}(phi)(omega - R R_d^T omega_d)``.
    """
    if validate:
        R = _as_array("R", R, (3, 3))
        R_d = _as_array("R_d", R_d, (3, 3))
        _check_rotation("R", R, 1e-6)
        _check_rotation("R_d", R_d, 1e-6)
        omega_d = _as_array("omega_d", omega_d, (3,))
        check_finite("omega_d", omega_d)
    R = np.asarray(R, dtype=float)
    R_d = np.asarray(R_d, dtype=float)
    omega = np.asarray(omega, dtype=float)
    omega_d = np.asarray(omega_d, dtype=float)
    if validate:
        omega = _as_array("omega", omega, (3,))
        check_finite("omega", omega)
    E = R @ np.swapaxes(R_d, -1, -2)
    phi = _quaternion_log(_quat_batched(E))
    Ewd = (E @ omega_d[..., None])[..., 0]
    return phi, orientation_error_rate(phi, omega, Ewd, validate=False)


# --------------------------------------------------------------------------------------
# Compiled kernels (scalar arithmetic, no validation) for the compiled control law
# (coop_drake.law.compiled_law) and the internal-force estimator; independent of the
# numpy functions above, which are the reference they are tested against.
# --------------------------------------------------------------------------------------
@_jit
def quaternion_from_rotation_kernel(R: FloatArray) -> tuple[float, float, float, float]:
    """Shepperd's method on one 3x3 rotation (array, no validation); returns (w, x, y, z)
    with w >= 0. Compiled: also called from the kernels of coop_drake.law.compiled_law."""
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    t0 = 1.0 + r00 + r11 + r22
    t1 = 1.0 + r00 - r11 - r22
    t2 = 1.0 - r00 + r11 - r22
    t3 = 1.0 - r00 - r11 + r22
    if t0 >= t1 and t0 >= t2 and t0 >= t3:
        q0, q1, q2, q3 = t0, r21 - r12, r02 - r20, r10 - r01
    elif t1 >= t2 and t1 >= t3:
        q0, q1, q2, q3 = r21 - r12, t1, r10 + r01, r02 + r20
    elif t2 >= t3:
        q0, q1, q2, q3 = r02 - r20, r10 + r01, t2, r21 + r12
    else:
        q0, q1, q2, q3 = r10 - r01, r02 + r20, r21 + r12, t3
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    if q0 < 0.0:
        n = -n
    return q0 / n, q1 / n, q2 / n, q3 / n


@_jit
def rotation_log_kernel(R: FloatArray) -> tuple[float, float, float]:
    """Rotation vector (x, y, z) of one 3x3 rotation (array, no validation), through its
    quaternion; compiled (see :func:`quaternion_from_rotation_kernel`)."""
    w, x, y, z = quaternion_from_rotation_kernel(R)
    s = math.sqrt(x * x + y * y + z * z)
    f = 2.0 / max(w, 0.5) if s < 1e-12 else 2.0 * math.atan2(s, w) / s
    return f * x, f * y, f * z


@_jit
def left_jacobian_inverse_apply_kernel(px: float, py: float, pz: float, ux: float, uy: float,
                                       uz: float) -> tuple[float, float, float]:
    """J_l^{-1}(phi) u = u - (phi x u)/2 + c(th) phi x (phi x u) for one rotation vector
    and one 3-vector given as scalars; returns 3 floats (compiled, no validation)."""
    th2 = px * px + py * py + pz * pz
    th = math.sqrt(th2)
    if th < _SMALL_ANGLE:
        c = 1.0 / 12 + th2 / 720 + th2 * th2 / 30240 + th2 * th2 * th2 / 1209600
    else:
        c = 1.0 / th2 - (1.0 + math.cos(th)) / (2.0 * th * math.sin(th))
    cx, cy, cz = py * uz - pz * uy, pz * ux - px * uz, px * uy - py * ux  # phi x u
    d = px * ux + py * uy + pz * uz
    # phi x (phi x u) = phi (phi . u) - th^2 u
    return (ux - 0.5 * cx + c * (px * d - th2 * ux),
            uy - 0.5 * cy + c * (py * d - th2 * uy),
            uz - 0.5 * cz + c * (pz * d - th2 * uz))


@_jit
def rotation_from_unit_quaternion_kernel(w: float, x: float, y: float, z: float,
                                         out: FloatArray) -> None:
    """Writes R(q) of a unit quaternion (w, x, y, z) into the 3x3 ``out`` (compiled,
    no validation or normalisation)."""
    out[0, 0] = 1 - 2 * (y * y + z * z)
    out[0, 1] = 2 * (x * y - w * z)
    out[0, 2] = 2 * (x * z + w * y)
    out[1, 0] = 2 * (x * y + w * z)
    out[1, 1] = 1 - 2 * (x * x + z * z)
    out[1, 2] = 2 * (y * z - w * x)
    out[2, 0] = 2 * (x * z - w * y)
    out[2, 1] = 2 * (y * z + w * x)
    out[2, 2] = 1 - 2 * (x * x + y * y)
