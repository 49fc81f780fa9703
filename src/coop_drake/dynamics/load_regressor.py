"""Load (object) dynamics and its regressor, property P5, eqs. (5)-(8), (18).

The load is a rigid body with twist ``xdot = [xdot_p; omega]`` (world frame, linear
velocity of its centre of mass first). Its Newton-Euler equations (5), (6) are written
as (7)::

    M(R) xddot + N(R, omega) xdot + G_l = F_o,
    M = diag(m 1, I_W),  I_W = R I_B R^T,  G_l = [m g_l; 0],  g_l = -gravity,

with ``I_B`` the rotational inertia about the centre of mass in the load frame. ``N`` is
chosen so that ``N xdot = [0; omega x (I_W omega)]`` (eq. (8)) AND ``Mdot - 2 N`` is
skew symmetric (property P3)::

    N = diag(0, 1/2 ([omega]x I_W - I_W [omega]x - [I_W omega]x)).

Check: ``N_w omega = 1/2 (omega x I omega + omega x I omega) = omega x I omega`` and,
since ``d(I_W)/dt = [omega]x I_W - I_W [omega]x``, ``Mdot_w - 2 N_w = [I_W omega]x``.

The regressor ``Y_o(R, omega, v_o, a_o)`` (6 x 7) satisfies
``Y_o P_o = M a_o + N v_o + G_l`` (eq. (18)) with
``P_o = [m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` (``I_B`` entries; products are matrix
entries as in Drake/SDF).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from coop_drake.geometry.rotation import cross, hat
from coop_drake.numerics.array_types import ArrayLike, FloatArray
from coop_drake.numerics.checks import finite_vector
from coop_drake.numerics.kernel_types import KernelDecorator

_jit: KernelDecorator = numba.njit(cache=True, nogil=True)

__all__ = [
    "LOAD_PARAMETER_NAMES",
    "LOAD_PARAMETER_COUNT",
    "load_regressor",
    "load_regressor_kernel",
    "load_regressor_reference",
    "load_dynamics",
    "load_matrices",
    "load_parameters",
    "load_inertia_from_parameters",
]

_DEFAULT_GRAVITY = (0.0, 0.0, -9.81)

#: The load parameters P_o of eqs. (7), (18), in order: the mass m and the rotational
#: inertia about the centre of mass in the load frame (matrix entries, as in Drake/SDF).
LOAD_PARAMETER_NAMES = ("m", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
#: Their number, 7: the columns of Y_o.
LOAD_PARAMETER_COUNT = len(LOAD_PARAMETER_NAMES)


_skew = hat
_vec = finite_vector


def _rot(rotation: ArrayLike) -> FloatArray:
    R: FloatArray = np.asarray(rotation, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"R must be a 3x3 rotation matrix, got shape {R.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError("R contains NaN or infinite entries")
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) <= 0:
        raise ValueError("R is not a rotation matrix (R^T R != I or det(R) <= 0)")
    return R


def load_parameters(mass: float, I_body: ArrayLike) -> FloatArray:
    """Pack ``P_o = [m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` (inertia about the COM, load frame).

    Args:
        mass: Load mass (> 0).
        I_body: ``(3, 3)`` symmetric rotational inertia about the COM in the load frame.
    """
    I_body = np.asarray(I_body, dtype=float)
    if I_body.shape != (3, 3):
        raise ValueError(f"I_body must have shape (3, 3), got {I_body.shape}")
    if not np.all(np.isfinite(I_body)) or not np.isfinite(mass):
        raise ValueError("mass and I_body must be finite")
    if np.abs(I_body - I_body.T).max() > 1e-12 * max(1.0, np.abs(I_body).max()):
        raise ValueError("I_body must be symmetric")
    if mass <= 0:
        raise ValueError(f"mass must be positive, got {mass}")
    return np.array([mass, I_body[0, 0], I_body[1, 1], I_body[2, 2], I_body[0, 1],
                     I_body[0, 2], I_body[1, 2]])


def load_inertia_from_parameters(P_o: ArrayLike) -> tuple[float, FloatArray]:
    """Inverse of :func:`load_parameters`: returns ``(mass, I_body (3, 3))``."""
    P_o = _vec("P_o", P_o, LOAD_PARAMETER_COUNT)
    m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz = P_o
    return float(m), np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])


def load_matrices(R: ArrayLike, omega: ArrayLike, P_o: ArrayLike,
                  gravity: ArrayLike = _DEFAULT_GRAVITY) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(M, N, G_l)`` of eq. (7)-(8) in the world frame.

    Args:
        R: ``(3, 3)`` load orientation in the world.
        omega: ``(3,)`` angular velocity (world frame).
        P_o: ``(7,)`` load parameters.
        gravity: ``(3,)`` gravity vector.

    Returns:
        ``M`` (6, 6), ``N`` (6, 6), ``G_l`` (6,).
    """
    R = _rot(R)
    omega = _vec("omega", omega, 3)
    gravity = _vec("gravity", gravity, 3)
    m, I_B = load_inertia_from_parameters(P_o)
    I_W = R @ I_B @ R.T
    M = np.zeros((6, 6))
    M[:3, :3] = m * np.eye(3)
    M[3:, 3:] = I_W  # eq. (8)
    N = np.zeros((6, 6))
    W = _skew(omega)
    N[3:, 3:] = 0.5 * (W @ I_W - I_W @ W - _skew(I_W @ omega))  # N xdot = [0; w x I w], P3
    G_l = np.zeros(6)
    G_l[:3] = -m * gravity  # M1 g_l with g_l = -gravity, eqs. (5), (8)
    return M, N, G_l


def load_dynamics(R: ArrayLike, omega: ArrayLike, v_o: ArrayLike, a_o: ArrayLike, P_o: ArrayLike,
                  gravity: ArrayLike = _DEFAULT_GRAVITY) -> FloatArray:
    """Direct evaluation of ``M a_o + N v_o + G_l`` (left side of eq. (18))."""
    v_o = _vec("v_o", v_o, 6)
    a_o = _vec("a_o", a_o, 6)
    M, N, G_l = load_matrices(R, omega, P_o, gravity)
    out: FloatArray = M @ a_o + N @ v_o + G_l
    return out


def _L(x: FloatArray) -> FloatArray:
    """3 x 6 matrix with ``I x = L(x) [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``."""
    return np.array([[x[0], 0.0, 0.0, x[1], x[2], 0.0],
                     [0.0, x[1], 0.0, x[0], 0.0, x[2]],
                     [0.0, 0.0, x[2], 0.0, x[0], x[1]]])


def _vec_list(name: str, x: ArrayLike, size: int) -> list[float]:
    """Validated ``(size,)`` vector as a list of Python floats (same errors as :func:`_vec`)."""
    a: FloatArray = np.asarray(x, dtype=float)
    if a.shape != (size,):
        raise ValueError(f"{name} must be a vector of size {size}, got shape {a.shape}")
    xs: list[float] = a.tolist()
    # A sum of finite floats is finite unless it overflows; only then check entry-wise.
    if not math.isfinite(sum(xs)) and not all(map(math.isfinite, xs)):
        raise ValueError(f"{name} contains NaN or infinite entries")
    return xs


def _rot_list(rotation: ArrayLike) -> list[float]:
    """Validated rotation as a flat list of 9 Python floats (same checks as :func:`_rot`)."""
    R: FloatArray = np.asarray(rotation, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"R must be a 3x3 rotation matrix, got shape {R.shape}")
    r: list[float] = R.ravel().tolist()
    if not math.isfinite(sum(r)) and not all(map(math.isfinite, r)):
        raise ValueError("R contains NaN or infinite entries")
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    # |R^T R - I|_max (symmetric: 6 distinct entries) and det(R), in scalar arithmetic.
    dev = max(abs(r00 * r00 + r10 * r10 + r20 * r20 - 1.0),
              abs(r01 * r01 + r11 * r11 + r21 * r21 - 1.0),
              abs(r02 * r02 + r12 * r12 + r22 * r22 - 1.0),
              abs(r00 * r01 + r10 * r11 + r20 * r21),
              abs(r00 * r02 + r10 * r12 + r20 * r22),
              abs(r01 * r02 + r11 * r12 + r21 * r22))
    det = (r00 * (r11 * r22 - r12 * r21) - r01 * (r10 * r22 - r12 * r20)
           + r02 * (r10 * r21 - r11 * r20))
    if not dev <= 1e-6 or det <= 0:
        raise ValueError("R is not a rotation matrix (R^T R != I or det(R) <= 0)")
    return r


def load_regressor(R: ArrayLike, omega: ArrayLike, v_o: ArrayLike, a_o: ArrayLike,
                   gravity: ArrayLike = _DEFAULT_GRAVITY) -> FloatArray:
    """Load regressor ``Y_o`` (6 x 7) with ``Y_o P_o = M a_o + N v_o + G_l`` (eq. (18)).

    Validates its arguments and evaluates :func:`load_regressor_kernel` (compiled
    scalar arithmetic, also used by :mod:`coop_drake.law.compiled_law`);
    :func:`load_regressor_reference` is the matrix form it is tested against.

    Args:
        R: ``(3, 3)`` load orientation in the world.
        omega: ``(3,)`` load angular velocity (world frame).
        v_o: ``(6,)`` reference twist ``[v; w]`` of the load.
        a_o: ``(6,)`` reference acceleration of the load.
        gravity: ``(3,)`` gravity vector (default ``(0, 0, -9.81)``).

    Returns:
        ``(6, 7)`` regressor; columns match ``P_o = [m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``.

    Raises:
        ValueError: wrong shapes, NaN/Inf entries, or ``R`` not a rotation.
    """
    _rot_list(R)
    args: list[FloatArray] = [np.asarray(R, dtype=float)]
    for name, x, size in (("omega", omega, 3), ("v_o", v_o, 6), ("a_o", a_o, 6), ("gravity", gravity, 3)):
        args.append(np.asarray(_vec_list(name, x, size)))
    return load_regressor_kernel(*args)


@_jit
def load_regressor_kernel(R: FloatArray, omega: FloatArray, v_o: FloatArray, a_o: FloatArray,
                          gravity: FloatArray) -> FloatArray:
    """:func:`load_regressor` without validation (compiled; arrays of the documented shapes)."""
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    w0, w1, w2 = omega[0], omega[1], omega[2]
    u0, u1, u2 = v_o[3], v_o[4], v_o[5]
    # Angular rows: I_W alpha + 1/2 (w x I_W v - I_W (w x v) + v x I_W w), I_W = R I_B R^T,
    # i.e. R [L(alpha') + 1/2 [w']x L(v') + 1/2 [v']x L(w')] in load-frame coordinates,
    # with alpha' = R^T (alpha - 1/2 w x v) (eqs. (6), (8) with the P3-consistent N).
    c0 = a_o[3] - 0.5 * (w1 * u2 - w2 * u1)
    c1 = a_o[4] - 0.5 * (w2 * u0 - w0 * u2)
    c2 = a_o[5] - 0.5 * (w0 * u1 - w1 * u0)
    x0 = r00 * c0 + r10 * c1 + r20 * c2  # alpha' = R^T (alpha - 1/2 w x v)
    x1 = r01 * c0 + r11 * c1 + r21 * c2
    x2 = r02 * c0 + r12 * c1 + r22 * c2
    p0 = r00 * w0 + r10 * w1 + r20 * w2  # w' = R^T w
    p1 = r01 * w0 + r11 * w1 + r21 * w2
    p2 = r02 * w0 + r12 * w1 + r22 * w2
    q0 = r00 * u0 + r10 * u1 + r20 * u2  # v' = R^T v
    q1 = r01 * u0 + r11 * u1 + r21 * u2
    q2 = r02 * u0 + r12 * u1 + r22 * u2
    # Symmetrised products s_ij = (w'_i v'_j + w'_j v'_i) / 2.
    s00, s11, s22 = p0 * q0, p1 * q1, p2 * q2
    s01 = 0.5 * (p0 * q1 + p1 * q0)
    s02 = 0.5 * (p0 * q2 + p2 * q0)
    s12 = 0.5 * (p1 * q2 + p2 * q1)
    # Body-frame block B = L(alpha') + 1/2 ([w']x L(v') + [v']x L(w')) (3 x 6), columns
    # [Ixx, Iyy, Izz, Ixy, Ixz, Iyz].
    Bm = np.empty((3, 6))
    Bm[0, 0], Bm[0, 1], Bm[0, 2], Bm[0, 3], Bm[0, 4], Bm[0, 5] = x0, -s12, s12, x1 - s02, x2 + s01, s11 - s22
    Bm[1, 0], Bm[1, 1], Bm[1, 2], Bm[1, 3], Bm[1, 4], Bm[1, 5] = s02, x1, -s02, x0 + s12, s22 - s00, x2 - s01
    Bm[2, 0], Bm[2, 1], Bm[2, 2], Bm[2, 3], Bm[2, 4], Bm[2, 5] = -s01, s01, x2, s00 - s11, x0 - s12, x1 + s02
    Y = np.zeros((6, LOAD_PARAMETER_COUNT))
    for i in range(3):
        Y[i, 0] = a_o[i] - gravity[i]  # m (a + g_l), eq. (5)
        for c in range(6):  # R B, eq. (18)
            Y[3 + i, 1 + c] = R[i, 0] * Bm[0, c] + R[i, 1] * Bm[1, c] + R[i, 2] * Bm[2, c]
    return Y


def load_regressor_reference(R: ArrayLike, omega: ArrayLike, v_o: ArrayLike, a_o: ArrayLike,
                             gravity: ArrayLike = _DEFAULT_GRAVITY) -> FloatArray:
    """Matrix-form evaluation of :func:`load_regressor` in numpy (no compiled code): the
    numpy control law's ``Y_o`` (:mod:`coop_drake.law.reference_law`) and the reference
    the compiled :func:`load_regressor_kernel` is tested against.

    Same arguments, result and errors as :func:`load_regressor` (eq. (18)).
    """
    R = _rot(R)
    omega = _vec("omega", omega, 3)
    v_o = _vec("v_o", v_o, 6)
    a_o = _vec("a_o", a_o, 6)
    gravity = _vec("gravity", gravity, 3)
    Y = np.zeros((6, LOAD_PARAMETER_COUNT))
    Y[:3, 0] = a_o[:3] - gravity  # m (a + g_l), eq. (5)
    vw = v_o[3:]
    x1 = R.T @ (a_o[3:] - 0.5 * cross(omega, vw))
    wB = R.T @ omega
    vB = R.T @ vw
    Y[3:, 1:] = R @ (_L(x1) + 0.5 * _skew(wB) @ _L(vB) + 0.5 * _skew(vB) @ _L(wB))
    return Y
