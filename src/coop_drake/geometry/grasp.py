"""Grasp matrix, its right pseudo-inverse and the internal-force decomposition.

Paper equations (Zribi, Ahmad & Luo 1996):

* (9)  ``G = [T_1 ... T_k]``, ``T_i = [[I3, 0], [Omega(r_i), I3]]``, ``Omega(r) = [r]x``;
  ``r_i`` is the world-frame vector from the load centre of mass to contact ``i``.
* (13) ``F_o = G F_e`` (wrenches force first, ``[f; eta]``).
* (14)/(15) ``G^T xdot = v_c`` (twists linear first, ``[v; w]``).
* (16) ``F_e = G^+ F_o + F_I``, ``G^+ = G^T (G G^T)^{-1}``, ``G G^+ = I6``, ``G F_I = 0``.

Structure exploited: ``G G^T = sum_i T_i T_i^T =
[[k I, -[c]x], [[c]x, k I + sum_i (|r_i|^2 I - r_i r_i^T)]]`` with ``c = sum r_i``.
Its Schur complement is ``S = k I + sum_i (|rho_i|^2 I - rho_i rho_i^T)`` with
``rho_i = r_i - c/k`` (a "point inertia" about the contact centroid), which is
``>= k I``: ``G`` always has full row rank for finite ``r_i`` and any ``k >= 1``.
``grasp_pinv_from_offsets`` uses this closed form (it needs only a 3 x 3
inverse and is the better-conditioned route for widely spread contacts);
``grasp_pinv`` works for any full-row-rank ``G`` passed explicitly and, with
``validate=False``, is the cheaper one in numpy for k = 2-4 (one ``6 x 6``
solve; per-call overhead dominates, ~10 us vs ~30-50 us on the dev machine).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from coop_drake.geometry.rotation import hat, rotation_from_unit_quaternion_kernel
from coop_drake.numerics.array_types import ArrayLike, FloatArray
from coop_drake.numerics.checks import check_finite
from coop_drake.numerics.dense import cholesky_inverse_kernel, solve
from coop_drake.numerics.kernel_cache import compile_kernels
from coop_drake.numerics.kernel_types import F1, F2, KernelDecorator

_jit: KernelDecorator = numba.njit(cache=True, nogil=True)
_jit_gil: KernelDecorator = numba.njit(cache=True)

__all__ = [
    "decompose_wrenches_kernel",
    "QUATERNION_OK",
    "QUATERNION_NOT_FINITE",
    "QUATERNION_ZERO",
    "grasp_matrix_and_pinv_kernel",
    "internal_force_kernel",
    "wrenches_to_world_kernel",
    "skew",
    "grasp_block",
    "grasp_blocks",
    "grasp_matrix",
    "grasp_gram",
    "grasp_pinv",
    "grasp_pinv_from_offsets",
    "internal_force_projector",
    "decompose_wrenches",
    "project_internal_force",
    "is_internal",
]


def _as_offsets(r: ArrayLike) -> FloatArray:
    r = np.asarray(r, dtype=float)
    if r.ndim == 1:
        r = r[None, :]
    if r.ndim != 2 or r.shape[1] != 3 or r.shape[0] < 1:
        raise ValueError(f"r must be a (3,) vector, a list of (3,) vectors or a (k, 3) "
                         f"array with k >= 1; got shape {r.shape}")
    check_finite("r", r)
    return r


def _check_G(G: ArrayLike) -> FloatArray:
    G = np.asarray(G, dtype=float)
    if G.ndim != 2 or G.shape[0] != 6 or G.shape[1] < 6 or G.shape[1] % 6 != 0:
        raise ValueError(f"G must have shape (6, 6k) with k >= 1; got {G.shape}")
    check_finite("G", G)
    return G


def _stacked_wrenches(name: str, F: ArrayLike, G: FloatArray) -> FloatArray:
    """F as a finite float (6k,) array matching the columns of G; else a ValueError naming ``name``."""
    F = np.asarray(F, dtype=float)
    if F.shape != (G.shape[1],):
        raise ValueError(f"{name} must have shape ({G.shape[1]},); got {F.shape}")
    check_finite(name, F)
    return F


def skew(r: ArrayLike) -> FloatArray:
    """``Omega(r)`` of eq. (9): the cross-product matrix, ``Omega(r) f = r x f``.

    Args:
        r: ``(..., 3)`` vector(s).

    Returns:
        ``(..., 3, 3)`` skew-symmetric matrix / matrices.
    """
    r = np.asarray(r, dtype=float)
    if r.shape[-1:] != (3,):
        raise ValueError(f"r must have shape (..., 3); got {r.shape}")
    return hat(r)  # eq. (9): Omega_i


def grasp_blocks(r: ArrayLike) -> FloatArray:
    """Batched ``T_i`` of eq. (9): ``(k, 6, 6)`` from ``(k, 3)`` offsets."""
    r = _as_offsets(r)
    k = r.shape[0]
    T = np.zeros((k, 6, 6))
    T[:, [0, 1, 2, 3, 4, 5], [0, 1, 2, 3, 4, 5]] = 1.0  # eq. (9): identity blocks
    T[:, 3:, :3] = skew(r)  # eq. (9): Omega_i(r_i)
    return T


def grasp_block(r: ArrayLike) -> FloatArray:
    """``T_i = [[I3, 0], [Omega(r_i), I3]]`` of eq. (9) for one contact.

    Args:
        r: ``(3,)`` load-CoM-to-contact vector, world frame.

    Returns:
        ``(6, 6)`` matrix mapping the contact wrench ``[f; eta]`` to the wrench
        about the load CoM.
    """
    r = np.asarray(r, dtype=float)
    if r.shape != (3,):
        raise ValueError(f"r must have shape (3,); got {r.shape}")
    T: FloatArray = grasp_blocks(r)[0]
    return T


_G_TEMPLATES: dict[int, tuple[FloatArray, FloatArray]] = {}


def _g_template(k: int) -> tuple[FloatArray, FloatArray]:
    """Identity blocks of ``G`` (flat, ``(36 k,)``) and the ``(3 k, 36 k)`` 0/+-1 tensor
    with ``r.ravel() @ T`` = the ``Omega(r_i)`` blocks of eq. (9), flattened."""
    t = _G_TEMPLATES.get(k)
    if t is None:
        base = np.tile(np.eye(6), k)  # eq. (9): identity blocks of every T_i
        T = np.zeros((3 * k, 6, 6 * k))
        for i in range(k):
            for row, col, comp, sign in ((0, 1, 2, -1.0), (0, 2, 1, 1.0), (1, 0, 2, 1.0),
                                         (1, 2, 0, -1.0), (2, 0, 1, -1.0), (2, 1, 0, 1.0)):
                T[3 * i + comp, 3 + row, 6 * i + col] = sign  # Omega(r_i) f = r_i x f
        t = _G_TEMPLATES[k] = (base.reshape(-1), T.reshape(3 * k, 36 * k))
    return t


def grasp_matrix(r: ArrayLike, *, validate: bool = True) -> FloatArray:
    """Grasp matrix ``G = [T_1 ... T_k]`` of eq. (9).

    Built as ``template + r.ravel() @ T`` with constant 0/+-1 tensors (exact: every
    entry is one signed ``r`` component or a template entry).

    Args:
        r: list of ``k`` ``(3,)`` offsets or a ``(k, 3)`` array, world frame.
        validate: check shape/finiteness (set False in the hot loop with a
            ``(k, 3)`` float array).

    Returns:
        ``(6, 6k)`` grasp matrix.

    Raises:
        ValueError: (``validate``) ``r`` not ``(3,)`` / ``(k, 3)`` with ``k >= 1``, or
            not finite.
    """
    r = np.asarray(r, dtype=float)
    if validate:
        if r.ndim == 2 and r.shape[1] == 3 and r.shape[0] >= 1:
            # sum of finite entries is finite unless it overflows (then the full check)
            if not math.isfinite(sum(r.ravel().tolist())):
                check_finite("r", r)
        else:
            r = _as_offsets(r)
    elif r.ndim == 1:
        r = r[None, :]
    k = r.shape[0]
    base, T = _g_template(k)
    G = r.reshape(3 * k) @ T  # eq. (9): Omega_i(r_i) blocks
    G += base  # eq. (9): identity blocks
    return G.reshape(6, 6 * k)


def grasp_gram(r: ArrayLike) -> FloatArray:
    """``G G^T = sum_i T_i T_i^T`` in closed form from the offsets (``(6, 6)``)."""
    r = _as_offsets(r)
    k = r.shape[0]
    c = r.sum(axis=0)
    A = np.empty((6, 6))
    A[:3, :3] = k * np.eye(3)
    A[3:, :3] = skew(c)  # sum Omega_i
    A[:3, 3:] = -A[3:, :3]  # sum Omega_i^T
    A[3:, 3:] = (k + np.sum(r * r)) * np.eye(3) - r.T @ r  # k I - sum Omega_i^2
    return A


def grasp_pinv(G: FloatArray, *, validate: bool = True, rcond: float = 1e-10) -> FloatArray:
    """``G^+ = G^T (G G^T)^{-1}`` of eq. (16) for an explicit ``G``.

    Args:
        G: ``(6, 6k)`` grasp matrix, full row rank.
        validate: check shape, finiteness and rank (via ``cond(G G^T)``).
        rcond: minimum allowed ``1 / cond(G G^T)`` when validating.

    Returns:
        ``(6k, 6)`` right inverse, ``G G^+ = I6``.

    Raises:
        ValueError: wrong shape, NaN/Inf, or ``G`` (numerically) rank deficient.
    """
    if validate:
        G = _check_G(G)
    A = G @ G.T
    if validate:
        ev = np.linalg.eigvalsh(A)
        if ev[0] <= rcond * ev[-1]:
            raise ValueError(f"G is rank deficient (eigenvalues of G G^T in "
                             f"[{ev[0]:.3g}, {ev[-1]:.3g}]); G G^T is not positive definite")
    elif G.dtype != np.float64:
        G = np.asarray(G, dtype=float)
        A = G @ G.T
    return solve(A, G).T  # eq. (16): G^T (G G^T)^{-1}  (A symmetric)


def grasp_pinv_from_offsets(r: ArrayLike) -> FloatArray:
    """``G^+`` of eq. (16) from the offsets, using the block structure of ``G G^T``.

    With ``cbar = mean r_i``, ``rho_i = r_i - cbar``: ``G = T(cbar) G_rho`` and
    ``G_rho G_rho^T = diag(k I, S)``, ``S = k I + sum (|rho_i|^2 I - rho_i rho_i^T)``,
    so ``G^+ = G_rho^T diag(I/k, S^{-1}) T(-cbar)``. Block ``i`` (``6 x 6``) is
    ``[[I/k + [rho_i]x S^{-1} [cbar]x, -[rho_i]x S^{-1}], [-S^{-1}[cbar]x, S^{-1}]]``.

    Args:
        r: ``(k, 3)`` offsets (or a list of ``(3,)``), ``k >= 1``.

    Returns:
        ``(6k, 6)`` right inverse of ``grasp_matrix(r)``.
    """
    r = _as_offsets(r)
    k = r.shape[0]
    cbar = r.mean(axis=0)
    rho = r - cbar
    S = (k + np.sum(rho * rho)) * np.eye(3) - rho.T @ rho  # Schur complement of G G^T
    Sinv = np.linalg.inv(S)
    Cx = skew(cbar)
    Rx = skew(rho)  # (k, 3, 3)
    SinvC = Sinv @ Cx
    out = np.empty((k, 6, 6))
    RS = Rx @ Sinv  # (k, 3, 3)
    out[:, :3, :3] = np.eye(3) / k + RS @ Cx
    out[:, :3, 3:] = -RS
    out[:, 3:, :3] = -SinvC
    out[:, 3:, 3:] = Sinv
    return out.reshape(6 * k, 6)


def internal_force_projector(G: FloatArray, G_pinv: FloatArray | None = None, *,
                             validate: bool = True) -> FloatArray:
    """``I - G^+ G`` (``6k x 6k``): orthogonal projector onto ``ker G`` (eq. 16).

    Args:
        G: ``(6, 6k)`` grasp matrix.
        G_pinv: optional precomputed ``G^+``.
        validate: validate ``G`` (only used when computing ``G^+``).
    """
    if G_pinv is None:
        G_pinv = grasp_pinv(G, validate=validate)
    n = G_pinv.shape[0]
    return np.eye(n) - G_pinv @ G  # eq. (16): F_I = (I - G^+ G) F_e


def decompose_wrenches(G: FloatArray, F_e: FloatArray, G_pinv: FloatArray | None = None, *,
                       validate: bool = True) -> tuple[FloatArray, FloatArray]:
    """Split stacked contact wrenches into the load wrench and internal forces.

    Args:
        G: ``(6, 6k)`` grasp matrix.
        F_e: ``(6k,)`` stacked contact wrenches ``[f_1; eta_1; ...]``.
        G_pinv: optional precomputed ``G^+``.
        validate: validate shapes/finiteness.

    Returns:
        ``(F_o, F_I)``: ``F_o = G F_e`` (eq. 13), ``(6,)``, and
        ``F_I = F_e - G^+ F_o = (I - G^+ G) F_e`` (eq. 16), ``(6k,)``.
    """
    if validate:
        G = _check_G(G)
        F_e = _stacked_wrenches("F_e", F_e, G)
    if G_pinv is None:
        G_pinv = grasp_pinv(G, validate=validate)
    F_o = G @ F_e  # eq. (13)
    F_I = F_e - G_pinv @ F_o  # eq. (16)
    return F_o, F_I


def project_internal_force(G: FloatArray, F_Id: FloatArray, G_pinv: FloatArray | None = None,
                           *, validate: bool = True) -> FloatArray:
    """Closest (least-squares) internal force to a user's ``F_Id``: ``(I - G^+ G) F_Id``.

    The paper requires ``G F_{I,d} = 0`` (Section 2.3); this enforces it.

    Args:
        G: ``(6, 6k)`` grasp matrix.
        F_Id: ``(6k,)`` desired internal force (any).
        G_pinv: optional precomputed ``G^+``.
        validate: validate shapes/finiteness.

    Returns:
        ``(6k,)`` vector in ``ker G``.
    """
    if validate:
        G = _check_G(G)
        F_Id = _stacked_wrenches("F_Id", F_Id, G)
    if G_pinv is None:
        G_pinv = grasp_pinv(G, validate=validate)
    return F_Id - G_pinv @ (G @ F_Id)  # eq. (16): F_I in ker G


def is_internal(G: FloatArray, F_Id: FloatArray, tol: float = 1e-9) -> bool:
    """True if ``G F_Id = 0`` within ``tol`` (Section 2.3: ``G F_{I,d} = 0``).

    The test is ``|G F_Id|_inf <= tol * max(1, |F_Id|_inf)`` (relative for large
    forces, absolute for small ones).

    Raises:
        ValueError: bad shapes, NaN/Inf, or negative ``tol``.
    """
    G = _check_G(G)
    F_Id = np.asarray(F_Id, dtype=float)
    if F_Id.shape != (G.shape[1],):
        raise ValueError(f"F_Id must have shape ({G.shape[1]},); got {F_Id.shape}")
    check_finite("F_Id", F_Id)
    if not tol >= 0:
        raise ValueError(f"tol must be >= 0; got {tol}")
    scale = max(1.0, float(np.max(np.abs(F_Id))))
    return bool(np.max(np.abs(G @ F_Id)) <= tol * scale)


# --------------------------------------------------------------------------------------
# Compiled kernels (no validation; used by coop_drake.law.compiled_law and
# coop_drake.systems.internal_force, tested against the functions above).
# --------------------------------------------------------------------------------------
@_jit
def grasp_matrix_and_pinv_kernel(r: FloatArray, G: FloatArray, G_pinv: FloatArray) -> bool:
    """Writes G = [T_1 … T_k], T_i = [[I, 0], [Ω(r_i), I]] (eq. 9) and G⁺ = Gᵀ(GGᵀ)⁻¹
    (eq. 16) for offsets r (k, 3) into G (6, 6k) and G_pinv (6k, 6); returns False if
    G Gᵀ is not positive definite (only for non-finite r: G Gᵀ ≥ k I)."""
    k = r.shape[0]
    G[:, :] = 0.0
    for i in range(k):
        for a in range(6):
            G[a, 6 * i + a] = 1.0
        r0, r1, r2 = r[i, 0], r[i, 1], r[i, 2]
        G[3, 6 * i + 1] = -r2
        G[3, 6 * i + 2] = r1
        G[4, 6 * i + 0] = r2
        G[4, 6 * i + 2] = -r0
        G[5, 6 * i + 0] = -r1
        G[5, 6 * i + 1] = r0
    GG = np.zeros((6, 6))
    for a in range(6):
        for c in range(6):
            x = 0.0
            for j in range(6 * k):
                x += G[a, j] * G[c, j]
            GG[a, c] = x
    GGinv = np.empty((6, 6))
    if not cholesky_inverse_kernel(GG, GGinv):
        return False
    for j in range(6 * k):
        for c in range(6):
            x = 0.0
            for a in range(6):
                x += G[a, j] * GGinv[a, c]
            G_pinv[j, c] = x
    return True


@_jit
def wrenches_to_world_kernel(R: FloatArray, F_load: FloatArray, out: FloatArray) -> None:
    """out (6k,) = per-arm wrenches [f; η] (k, 6) rotated from the load frame by R
    (the compiled twin of :func:`coop_drake.law.reference_law.internal_force_world`)."""
    for i in range(F_load.shape[0]):
        for h in range(2):
            for a in range(3):
                out[6 * i + 3 * h + a] = R[a, 0] * F_load[i, 3 * h] + R[a, 1] * F_load[i, 3 * h + 1] \
                    + R[a, 2] * F_load[i, 3 * h + 2]


@_jit
def internal_force_kernel(G: FloatArray, G_pinv: FloatArray, F_e: FloatArray, F_Id: FloatArray,
                          F_o: FloatArray, F_I: FloatArray, e_f: FloatArray) -> None:
    """F_o = G F_e (eq. 13), F_I = F_e − G⁺F_o (eq. 16) and e_f = F_I − F_I,d (F_Id in
    the world), written into F_o (6,), F_I and e_f (6k,)."""
    n = F_e.shape[0]
    for a in range(6):
        x = 0.0
        for j in range(n):
            x += G[a, j] * F_e[j]
        F_o[a] = x
    for j in range(n):
        x = F_e[j]
        for a in range(6):
            x -= G_pinv[j, a] * F_o[a]
        F_I[j] = x
        e_f[j] = x - F_Id[j]


#: The statuses :func:`decompose_wrenches_kernel` returns.
QUATERNION_OK, QUATERNION_NOT_FINITE, QUATERNION_ZERO = 0, 1, 2


@_jit_gil
def decompose_wrenches_kernel(F_e: FloatArray, x: FloatArray, r_load: FloatArray,
                              F_Id_load: FloatArray, F_I: FloatArray, F_o: FloatArray,
                              e_f: FloatArray) -> int:
    """F_o = G F_e (13), F_I = (I − G⁺G) F_e (16), e_f = F_I − R F_I,d.

    G (eq. 9) has the offsets r_i = R r_i,load rotated with the load, R from the
    normalised quaternion x[0:4]. Writes F_I, F_o, e_f and returns a QUATERNION_*
    status (the outputs are not written unless it is QUATERNION_OK).
    """
    w, qx, qy, qz = x[0], x[1], x[2], x[3]
    if not (math.isfinite(w) and math.isfinite(qx) and math.isfinite(qy) and math.isfinite(qz)):
        return QUATERNION_NOT_FINITE
    n = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
    if n < 1e-12:
        return QUATERNION_ZERO
    R = np.empty((3, 3))
    rotation_from_unit_quaternion_kernel(w / n, qx / n, qy / n, qz / n, R)
    k = r_load.shape[0]
    r = np.empty((k, 3))
    for i in range(k):
        for a in range(3):
            r[i, a] = R[a, 0] * r_load[i, 0] + R[a, 1] * r_load[i, 1] + R[a, 2] * r_load[i, 2]
    G = np.empty((6, 6 * k))
    G_pinv = np.empty((6 * k, 6))
    grasp_matrix_and_pinv_kernel(r, G, G_pinv)  # G G^T >= k I: positive definite for finite r
    F_Id = np.empty(6 * k)
    wrenches_to_world_kernel(R, F_Id_load, F_Id)
    internal_force_kernel(G, G_pinv, F_e, F_Id, F_o, F_I, e_f)
    return QUATERNION_OK


compile_kernels(__name__, {"decompose_wrenches_kernel": (decompose_wrenches_kernel, (F1, F1, F2, F2, F1, F1, F1))})
