"""Spatial algebra of the batched arm engine: Pluecker transforms, the spatial inertia
of one body and the constant tensors that turn the engine's vector products into single
matrix products.

Spatial vectors here are ANGULAR FIRST, ``[w; v]`` (Featherstone's Pluecker
convention), as inside :mod:`coop_drake.dynamics.arm_set_state`; the package convention
outside the engine is linear first. The functions are used at set-up time
(:class:`~coop_drake.dynamics.arm_chain.ArmSet`), the tensors at every evaluation
(:class:`~coop_drake.dynamics.arm_set_state.ArmSetState`).
"""

from __future__ import annotations

import numpy as np

from coop_drake.geometry.rotation import hat
from coop_drake.numerics.array_types import FloatArray

__all__ = [
    "motion_transform",
    "motion_cross_matrix",
    "spatial_inertia_matrix",
    "NEG_MOTION_CROSS_TENSOR",
    "POINT_SHIFT_CONSTANT",
    "POINT_SHIFT_TENSOR",
    "INV_TRANSPOSE_INDEX",
    "SKEW_VEE_INDEX",
    "BODY_REGRESSOR_TENSOR",
]


def motion_transform(T: FloatArray) -> FloatArray:
    """6x6 Pluecker motion transform [[R, 0], [[p]x R, R]] of a 4x4 pose."""
    R, p = T[:3, :3], T[:3, 3]
    X = np.zeros((6, 6))
    X[:3, :3] = R
    X[3:, 3:] = R
    X[3:, :3] = hat(p) @ R
    return X


def motion_cross_matrix(V: FloatArray) -> FloatArray:
    """Motion cross-product matrix crm(V): crm(V) m = V x m (angular first)."""
    X = np.zeros((6, 6))
    X[:3, :3] = hat(V[:3])
    X[3:, 3:] = hat(V[:3])
    X[3:, :3] = hat(V[3:])
    return X


def spatial_inertia_matrix(pi_b: FloatArray) -> FloatArray:
    """Angular-first 6x6 spatial inertia about the body origin, in the body frame.

    Args:
        pi_b: ``[m, hx, hy, hz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` with ``h = m c`` and
            the rotational inertia about the body origin (matrix entries, so
            ``Ixy`` is the (0, 1) entry of the inertia matrix, as in Drake and SDF).

    Returns:
        ``[[I_O, [h]x], [[h]x^T, m 1]]``.
    """
    pi_b = np.asarray(pi_b, dtype=float)
    if pi_b.shape != (10,):
        raise ValueError(f"body parameter vector must have 10 entries, got shape {pi_b.shape}")
    m, h = pi_b[0], pi_b[1:4]
    Ixx, Iyy, Izz, Ixy, Ixz, Iyz = pi_b[4:]
    M = np.zeros((6, 6))
    M[:3, :3] = [[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]]
    M[:3, 3:] = hat(h)
    M[3:, :3] = hat(h).T
    M[3:, 3:] = m * np.eye(3)
    return M


def _point_shift_tensors() -> tuple[FloatArray, FloatArray]:
    """``(T0, TP)``: ``p @ TP + T0`` is the 6x6 matrix (flattened) that shifts an
    angular-first motion vector to the point ``p`` and reorders it to linear first,
    ``[s_v + s_w x p; s_w]``."""
    t0 = np.zeros((6, 6))
    t0[:3, 3:] = np.eye(3)
    t0[3:, :3] = np.eye(3)
    tp = np.zeros((3, 36))
    for c in range(3):
        M = np.zeros((6, 6))
        M[:3, :3] = -hat(np.eye(3)[c])
        tp[c] = M.ravel()
    return t0.ravel(), tp


def _body_regressor_tensor() -> FloatArray:
    """(42, 60) tensor: [A, vec(U W^T)] @ T = vec(K), K = E(A) + sym. crf(U) E(W)."""
    E = np.stack([spatial_inertia_matrix(e) for e in np.eye(10)])  # (10, 6, 6)

    def EX(x: FloatArray) -> FloatArray:  # 6 x 10 matrix with columns E_p x
        M: FloatArray = np.einsum("pij,j->ip", E, x)
        return M

    T = np.zeros((42, 60))
    for a in range(6):
        T[a] = EX(np.eye(6)[a]).ravel()
        for b in range(6):
            ea, eb = np.eye(6)[a], np.eye(6)[b]
            crf_a, crf_b = -motion_cross_matrix(ea).T, -motion_cross_matrix(eb).T
            T[6 + 6 * a + b] = (0.5 * (crf_a @ EX(eb) + crf_b @ EX(ea))).ravel()
    return T


#: ``V @ NEG_MOTION_CROSS_TENSOR`` is ``-crm(V)`` flattened: the matrix of ``m -> m x V``.
NEG_MOTION_CROSS_TENSOR = -np.stack([motion_cross_matrix(e).ravel() for e in np.eye(6)])
#: See :func:`_point_shift_tensors`.
POINT_SHIFT_CONSTANT, POINT_SHIFT_TENSOR = _point_shift_tensors()
_ANGULAR_LINEAR_SWAP = np.array([3, 4, 5, 0, 1, 2])
#: Gathers ``X^-T`` from the 36 entries of a motion transform ``X``
#: (``X^-1 = P X^T P``, ``P`` swapping the angular and linear halves).
INV_TRANSPOSE_INDEX = np.array([[_ANGULAR_LINEAR_SWAP[i] * 6 + _ANGULAR_LINEAR_SWAP[j] for j in range(6)]
                                for i in range(6)]).ravel()
#: Entries (2,1), (0,2), (1,0) of a flattened 3x3 skew matrix: its vector.
SKEW_VEE_INDEX = np.array([7, 2, 3])
#: See :func:`_body_regressor_tensor`.
BODY_REGRESSOR_TENSOR = _body_regressor_tensor()
