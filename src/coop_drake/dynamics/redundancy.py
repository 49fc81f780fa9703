"""Redundancy resolution: right pseudo-inverse, null-space operators, reference velocity.

Paper equations (Zribi, Ahmad & Luo 1996), Section 3:

* ``J_i = T_i^{-T} J_{e_i}`` (6 x n_i, n_i >= 6, full row rank, (A4)); (21)
* ``J^+ = J^T (J J^T)^{-1}``, ``P_J = I - J^+ J``; ``J P_J = 0`` (22)
* ``N_J`` orthonormal basis of ``ker J`` (n_i x r_i, r_i = n_i - 6), with
  ``N_J^T J^+ = 0``, ``N_J^T N_J = I``, ``N_J N_J^T = P_J`` (23)-(24)
* ``[J; N_J^T]^{-1} = [J^+  N_J]`` (26)
* reference joint velocity ``v_r = J^+ v_o + mu P_J grad H`` (33), with the
  quadratic cost ``H = 1/2 (q - q_c)^T M_h (q - q_c)`` (88), i.e. (92).
  Eq. (91) shows the self-motion is stable for ``mu < 0`` (descent of H).

Its exact time derivative (needed by ``a_r`` of eq. 42) is

    dv_r/dt = dJ^+/dt v_o + J^+ dv_o/dt + mu (dP_J/dt grad H + P_J d(grad H)/dt),

    dJ^+/dt = Jdot^T A^{-1} - J^T A^{-1} (Jdot J^T + J Jdot^T) A^{-1},  A = J J^T,
    dP_J/dt = -(dJ^+/dt J + J^+ Jdot),   d(grad H)/dt = M_h qdot (quadratic H).

Batching: every function accepts ``J`` of shape ``(6, n)`` or ``(k, 6, n)``
(leading arm axis). Arms with fewer joints are zero-padded to a common ``n``;
zero columns of ``J`` give zero rows of ``J^+`` and ``dJ^+/dt`` automatically.
For ``P_J`` and ``N_J`` pass ``n_joints`` (the active column count per arm) so
that the padded rows/columns of ``P_J`` are zero too (otherwise ``P_J`` has ones
on the padded diagonal, which is harmless only if ``grad H`` is zero-padded).

Validation (shape, NaN/Inf, rank) is in :func:`check_jacobian`; the hot
functions take ``validate=False`` by default where noted.

Near-singular postures: the paper assumes (A4) (full rank everywhere). As a
documented fallback, :func:`pinv_damped` gives ``J^+_lam = J^T (J J^T + lam^2 I)^{-1}``
with exact derivative :func:`pinv_damped_dot`; note that with damping
``J J^+_lam != I`` so eq. (35) ``v_o = J v_r`` holds only approximately.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from coop_drake.errors import SingularJacobianError
from coop_drake.numerics.array_types import ArrayLike, FloatArray
from coop_drake.numerics.dense import eigvalsh, inverse, positive_definite, solve

__all__ = [
    "check_jacobian",
    "pinv_right",
    "pinv_right_dot",
    "pinv_right_and_dot",
    "nullspace_projector",
    "nullspace_projector_dot",
    "nullspace_basis",
    "pinv_damped",
    "pinv_damped_dot",
    "manipulability",
    "jacobian_condition",
    "null_space_term_and_rate",
    "reference_joint_velocity",
    "reference_joint_velocity_dot",
    "reference_joint_velocity_and_rate",
    "singularity_robust_pinv_and_dot",
]

_I6 = np.eye(6)


# --------------------------------------------------------------------------------------
# Low-overhead linear algebra for small float64 stacks (hot path).
#
# ``np.linalg.solve`` / ``inv`` / ``eigvalsh`` spend most of their time on a 6 x 6 in
# wrapper code (type checks, an errstate context). These call the same LAPACK gufuncs
# directly, so finite results are bit-identical. LAPACK failures (singular matrix, no
# convergence) and NaN/Inf input make the raw result non-finite; then the public
# function is called again, which returns or raises exactly as before.
# --------------------------------------------------------------------------------------


def _T(a: FloatArray) -> FloatArray:
    return np.swapaxes(a, -1, -2)


def check_jacobian(J: ArrayLike, name: str = "J", *, rcond: float = 1e-12) -> FloatArray:
    """Validate a (batched) task Jacobian and return it as a float array.

    Args:
        J: ``(6, n)`` or ``(k, 6, n)``, ``n >= 6``.
        name: argument name used in error messages.
        rcond: minimum allowed ``lambda_min / lambda_max`` of ``J J^T``.

    Raises:
        ValueError: wrong shape, NaN/Inf, or not full row rank.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim not in (2, 3) or J.shape[-2] != 6 or J.shape[-1] < 6:
        raise ValueError(f"{name} must have shape (6, n) or (k, 6, n) with n >= 6; got {J.shape}")
    if not np.all(np.isfinite(J)):
        raise ValueError(f"{name} contains NaN or Inf")
    ev = np.linalg.eigvalsh(J @ _T(J))
    if np.any(ev[..., 0] <= rcond * ev[..., -1]) or np.any(ev[..., -1] <= 0):
        raise ValueError(f"{name} is not full row rank (J J^T not positive definite)")
    return J


def _check_pair(J: FloatArray, Jdot: FloatArray, validate: bool) -> tuple[FloatArray, FloatArray]:
    if validate:
        J = check_jacobian(J)
        Jdot = np.asarray(Jdot, dtype=float)
        if Jdot.shape != J.shape:
            raise ValueError(f"Jdot must have the shape of J {J.shape}; got {Jdot.shape}")
        if not np.all(np.isfinite(Jdot)):
            raise ValueError("Jdot contains NaN or Inf")
    return J, Jdot


def _active_diag(n: int, n_joints: ArrayLike | None, batch_shape: tuple[int, ...]) -> FloatArray:
    """``(..., n)`` 0/1 mask of active columns."""
    if n_joints is None:
        return np.ones(batch_shape + (n,))
    nj = np.asarray(n_joints)
    if nj.shape not in ((), batch_shape) or np.any(nj < 6) or np.any(nj > n):
        raise ValueError(f"n_joints must be an int or shape {batch_shape} array with "
                         f"6 <= n_joints <= {n}; got {n_joints!r}")
    active: FloatArray = (np.arange(n) < nj[..., None]).astype(float) * np.ones(batch_shape + (n,))
    return active


def pinv_right(J: FloatArray, *, validate: bool = False) -> FloatArray:
    """``J^+ = J^T (J J^T)^{-1}`` (Section 3.1), batched.

    Args:
        J: ``(6, n)`` or ``(k, 6, n)``, full row rank.
        validate: run :func:`check_jacobian` first.

    Returns:
        ``(n, 6)`` or ``(k, n, 6)``; zero (padded) columns of ``J`` give zero rows.
    """
    J = check_jacobian(J) if validate else np.asarray(J, dtype=float)
    return _T(solve(J @ _T(J), J))  # J^T (J J^T)^{-1}, A symmetric


def pinv_right_dot(J: FloatArray, Jdot: FloatArray, Jpinv: FloatArray | None = None, *,
                   validate: bool = False) -> FloatArray:
    """Exact ``d/dt J^+ = Jdot^T A^{-1} - J^T A^{-1} (Jdot J^T + J Jdot^T) A^{-1}``, ``A = J J^T``.

    Uses ``J^T A^{-1} = J^+``: ``dJ^+/dt = (Jdot^T - J^+ (Jdot J^T + J Jdot^T)) A^{-1}``.
    When both ``J^+`` and ``dJ^+/dt`` are needed, :func:`pinv_right_and_dot` is cheaper.

    Args:
        J: ``(6, n)`` or ``(k, 6, n)``.
        Jdot: same shape, ``dJ/dt``.
        Jpinv: optional precomputed ``J^+``.
        validate: validate ``J`` and ``Jdot``.

    Returns:
        Same shape as ``J^+``.
    """
    J, Jdot = _check_pair(J, Jdot, validate)
    J = np.asarray(J, dtype=float)
    Jdot = np.asarray(Jdot, dtype=float)
    if Jpinv is None:
        return _pinv_and_dot_core(J, Jdot)[1]
    return _pinv_dot_core(J, Jdot, np.asarray(Jpinv, dtype=float), J @ _T(J))


def pinv_right_and_dot(J: FloatArray, Jdot: FloatArray, *, validate: bool = False,
                       with_condition: bool = False
                       ) -> tuple[FloatArray, FloatArray] | tuple[FloatArray, FloatArray, FloatArray]:
    """Fused ``(J^+, dJ^+/dt)`` of Section 3.1 with one inverse of ``A = J J^T``, batched.

    ``J^+ = J^T A^{-1}`` and ``dJ^+/dt = (Jdot^T - J^+ (Jdot J^T + J Jdot^T)) A^{-1}``
    (the formulas of :func:`pinv_right` and :func:`pinv_right_dot`, with ``A^{-1}``
    formed once and reused).

    Args:
        J: ``(6, n)`` or ``(k, 6, n)``, full row rank (zero-padded columns allowed).
        Jdot: same shape, ``dJ/dt``.
        validate: validate ``J`` and ``Jdot`` (:func:`check_jacobian`).
        with_condition: also return :func:`jacobian_condition` of ``J`` (from the
            same ``A``).

    Returns:
        ``(Jpinv, Jpinv_dot)``, each ``(n, 6)`` or ``(k, n, 6)``; with
        ``with_condition`` a third item, the condition number (float or ``(k,)``).
    """
    J, Jdot = _check_pair(J, Jdot, validate)
    J = np.asarray(J, dtype=float)
    Jdot = np.asarray(Jdot, dtype=float)
    Jpinv, Jpinv_dot, A = _pinv_and_dot_core(J, Jdot)
    if with_condition:
        return Jpinv, Jpinv_dot, jacobian_condition(J, A)
    return Jpinv, Jpinv_dot


def _pinv_and_dot_core(J: FloatArray, Jdot: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(J^+, dJ^+/dt, A)`` with a single ``A^{-1}``, ``A = J J^T`` (float arrays)."""
    Jt = _T(J)
    A = J @ Jt
    Ainv = inverse(A)
    Jpinv = Jt @ Ainv  # J^T (J J^T)^{-1}
    JdJt = Jdot @ Jt
    Jpinv_dot = (_T(Jdot) - Jpinv @ (JdJt + _T(JdJt))) @ Ainv
    return Jpinv, Jpinv_dot, A


def _pinv_dot_core(J: FloatArray, Jdot: FloatArray, Jpinv: FloatArray, A: FloatArray) -> FloatArray:
    JdJt = Jdot @ _T(J)
    X = _T(Jdot) - Jpinv @ (JdJt + _T(JdJt))  # Jdot^T - J^T A^-1 (Jdot J^T + J Jdot^T)
    return _T(solve(A, _T(X)))  # ... A^{-1}  (A symmetric)


def nullspace_projector(J: FloatArray, Jpinv: FloatArray | None = None, *,
                        n_joints: ArrayLike | None = None, validate: bool = False) -> FloatArray:
    """``P_J = I - J^+ J`` (Section 3.1, eq. 22), batched.

    Args:
        J: ``(6, n)`` or ``(k, 6, n)``.
        Jpinv: optional precomputed ``J^+``.
        n_joints: optional active column count(s); padded rows/columns of ``P_J``
            are then zero (``I`` is replaced by ``diag(active)``).
        validate: validate ``J``.

    Returns:
        ``(n, n)`` or ``(k, n, n)`` symmetric idempotent projector onto ``ker J``.
    """
    if validate:
        J = check_jacobian(J)
    if Jpinv is None:
        Jpinv = pinv_right(J)
    n = J.shape[-1]
    if n_joints is None:
        eye = np.eye(n)
    else:
        m = _active_diag(n, n_joints, J.shape[:-2])
        eye = m[..., :, None] * np.eye(n)
    return eye - Jpinv @ J  # eq. (22): P_J = I - J^+ J


def nullspace_projector_dot(J: FloatArray, Jdot: FloatArray, Jpinv: FloatArray | None = None,
                            Jpinv_dot: FloatArray | None = None, *,
                            validate: bool = False) -> FloatArray:
    """Exact ``dP_J/dt = -(dJ^+/dt J + J^+ Jdot)``, batched (padding-safe).

    Args:
        J, Jdot: ``(6, n)`` or ``(k, 6, n)``.
        Jpinv, Jpinv_dot: optional precomputed ``J^+`` and ``dJ^+/dt``.
        validate: validate ``J``, ``Jdot``.
    """
    J, Jdot = _check_pair(J, Jdot, validate)
    if Jpinv is None:
        Jpinv = pinv_right(J)
    if Jpinv_dot is None:
        Jpinv_dot = pinv_right_dot(J, Jdot, Jpinv)
    return -(Jpinv_dot @ J + Jpinv @ Jdot)


def nullspace_basis(J: FloatArray, *, n_joints: ArrayLike | None = None, validate: bool = True,
                    tol: float = 1e-10) -> FloatArray:
    """Orthonormal basis ``N_J`` of ``ker J`` from the SVD (eqs. 22-24).

    Unbatched ``(6, n)`` -> ``(n, n - 6)``. Batched ``(k, 6, n)`` -> ``(k, n, n - 6)``;
    with ``n_joints`` the padded directions are excluded: arm ``i`` gets
    ``r_i = n_joints[i] - 6`` orthonormal columns supported on its active joints,
    and its remaining ``n - n_joints[i]`` columns are zero (so ``N N^T = P_J``
    with padded ``P_J`` still holds, and ``N^T N = diag(I_{r_i}, 0)``).

    Args:
        J: ``(6, n)`` or ``(k, 6, n)``, full row rank.
        n_joints: optional active column count(s).
        validate: validate ``J``.
        tol: relative singular-value threshold for the null space.
    """
    if validate:
        J = check_jacobian(J)
    n = J.shape[-1]
    if n_joints is None:
        _, _, Vt = np.linalg.svd(J, full_matrices=True)
        return _T(Vt[..., 6:, :])  # rows 6.. of V^T span ker J (rank 6)
    pad = 1.0 - _active_diag(n, n_joints, J.shape[:-2])
    # Augment with rows e_j^T for padded j: ker [J; E] = ker J restricted to active joints.
    Jaug = np.concatenate([J, pad[..., :, None] * np.eye(n)], axis=-2)
    _, s, Vt = np.linalg.svd(Jaug, full_matrices=True)
    N = _T(Vt[..., 6:, :])  # candidates, last are null
    s_tail = s[..., 6:]
    keep = s_tail <= tol * s[..., :1]
    basis: FloatArray = N * keep[..., None, :]
    return basis


def pinv_damped(J: FloatArray, lam: float, *, validate: bool = False) -> FloatArray:
    """Damped least-squares inverse ``J^+_lam = J^T (J J^T + lam^2 I)^{-1}`` (batched).

    Fallback for near-singular postures (the paper's (A4) excludes them). For
    ``lam = 0`` it equals :func:`pinv_right`.

    Args:
        J: ``(6, n)`` or ``(k, 6, n)``.
        lam: damping ``>= 0`` (units of ``J``'s singular values).
        validate: check ``J`` shape/finiteness (rank not required if ``lam > 0``)
            and ``lam``.
    """
    if validate:
        J = _check_damped_args(J, lam)
    # cast: numpy's stubs give solve floating[Any]; float64 here
    return _T(cast(FloatArray, np.linalg.solve(J @ _T(J) + (lam * lam) * _I6, J)))


def pinv_damped_dot(J: FloatArray, Jdot: FloatArray, lam: float,
                    Jpinv_damped: FloatArray | None = None, *, validate: bool = False) -> FloatArray:
    """Exact derivative of :func:`pinv_damped` (constant ``lam``).

    ``B = J J^T + lam^2 I``: ``d/dt J^+_lam = Jdot^T B^{-1} - J^T B^{-1}(Jdot J^T + J Jdot^T) B^{-1}``.
    """
    if validate:
        J = _check_damped_args(J, lam)
        Jdot = np.asarray(Jdot, dtype=float)
        if Jdot.shape != J.shape or not np.all(np.isfinite(Jdot)):
            raise ValueError(f"Jdot must be finite with shape {J.shape}; got {Jdot.shape}")
    B = J @ _T(J) + (lam * lam) * _I6
    if Jpinv_damped is None:
        Jpinv_damped = _T(cast(FloatArray, np.linalg.solve(B, J)))  # float64 (see pinv_damped)
    return _pinv_dot_core(J, Jdot, Jpinv_damped, B)


def _check_damped_args(J: ArrayLike, lam: float) -> FloatArray:
    J = np.asarray(J, dtype=float)
    if J.ndim not in (2, 3) or J.shape[-2] != 6:
        raise ValueError(f"J must have shape (6, n) or (k, 6, n); got {J.shape}")
    if not np.all(np.isfinite(J)):
        raise ValueError("J contains NaN or Inf")
    if not (np.isfinite(lam) and lam >= 0):
        raise ValueError(f"lam must be finite and >= 0; got {lam}")
    if lam == 0:
        check_jacobian(J)
    return J


def manipulability(J: FloatArray) -> FloatArray:
    """Yoshikawa manipulability ``sqrt(det(J J^T))`` (batched; float or ``(k,)``)."""
    J = np.asarray(J, dtype=float)
    d = np.linalg.det(J @ _T(J))
    w: FloatArray = np.sqrt(np.maximum(d, 0.0))
    return w


def jacobian_condition(J: FloatArray, A: FloatArray | None = None) -> FloatArray:
    """Condition number of ``J`` = ``sqrt(cond(J J^T))`` (``inf`` if rank deficient).

    Args:
        J: ``(6, n)`` or ``(k, 6, n)``.
        A: optional precomputed ``J J^T`` (same leading shape), e.g. from
            :func:`pinv_right_and_dot`; then ``J`` is not used.

    Returns:
        float (unbatched) or ``(k,)``. Large values (e.g. > 1e4) signal a
        near-singular posture, where :func:`pinv_damped` is the fallback.
    """
    if A is None:
        J = np.asarray(J, dtype=float)
        A = J @ _T(J)
    else:
        A = np.asarray(A, dtype=float)
    ev = eigvalsh(A)
    lo = ev[..., 0]
    hi = ev[..., -1]
    if ev.ndim == 1:
        if lo > 0:
            return np.sqrt(hi / lo)
    elif min(lo.tolist(), default=1.0) > 0:
        return np.sqrt(hi / lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.sqrt(np.where(lo > 0, hi / np.where(lo > 0, lo, 1.0), np.inf))
    return c


def _mu_col(mu: ArrayLike) -> FloatArray:
    m: FloatArray = np.asarray(mu, dtype=float)
    return m[..., None] if m.ndim else m


def reference_joint_velocity(J: FloatArray | None, Jpinv: FloatArray | None,
                             P: FloatArray | None, v_o: FloatArray, mu: ArrayLike, grad_H: FloatArray
                             ) -> FloatArray:
    """Reference joint velocity ``v_r = J^+ v_o + mu P_J grad H`` (eqs. 33, 92), batched.

    Args:
        J: ``(6, n)`` / ``(k, 6, n)``; only used if ``Jpinv`` or ``P`` is None.
        Jpinv: ``J^+`` or None.
        P: ``P_J`` or None.
        v_o: ``(6,)`` load reference velocity ``xdot_d - gamma e`` (eq. 34),
            or ``(k, 6)``.
        mu: scalar or ``(k,)`` null-space gain (``mu < 0`` for descent, eq. 91).
        grad_H: ``(n,)`` / ``(k, n)`` gradient of ``H`` (eq. 88: ``M_h (q - q_c)``).

    Returns:
        ``(n,)`` or ``(k, n)``.
    """
    # J may be None only when Jpinv and P are both given (see Args)
    if Jpinv is None:
        Jpinv = pinv_right(cast(FloatArray, J))
    if P is None:
        P = nullspace_projector(cast(FloatArray, J), Jpinv)
    v_r: FloatArray = ((Jpinv @ np.asarray(v_o, dtype=float)[..., None])[..., 0]  # eq. (33): J^+ v_o
                       + _mu_col(mu) * (P @ np.asarray(grad_H, dtype=float)[..., None])[..., 0])  # + mu P grad H
    return v_r


def reference_joint_velocity_dot(Jpinv: FloatArray, Jpinv_dot: FloatArray, P: FloatArray,
                                 P_dot: FloatArray, v_o: FloatArray, v_o_dot: FloatArray, mu: ArrayLike,
                                 grad_H: FloatArray, grad_H_dot: FloatArray) -> FloatArray:
    """Exact ``dv_r/dt = dJ^+ v_o + J^+ dv_o + mu (dP grad H + P d(grad H))`` (from eq. 33).

    Args:
        Jpinv, Jpinv_dot: ``J^+`` and ``dJ^+/dt``.
        P, P_dot: ``P_J`` and ``dP_J/dt``.
        v_o, v_o_dot: load reference velocity and its derivative, ``(6,)``/``(k, 6)``.
        mu: scalar or ``(k,)``.
        grad_H, grad_H_dot: ``grad H`` and its time derivative (``M_h qdot`` for eq. 88).

    Returns:
        ``(n,)`` or ``(k, n)``, used in ``a_r`` of eq. (42).
    """
    v_o = np.asarray(v_o, dtype=float)[..., None]
    v_o_dot = np.asarray(v_o_dot, dtype=float)[..., None]
    g = np.asarray(grad_H, dtype=float)[..., None]
    gd = np.asarray(grad_H_dot, dtype=float)[..., None]
    lin: FloatArray = (Jpinv_dot @ v_o + Jpinv @ v_o_dot)[..., 0]
    null: FloatArray = (P_dot @ g + P @ gd)[..., 0]
    return lin + _mu_col(mu) * null


def null_space_term_and_rate(J: FloatArray, Jdot: FloatArray, Jpinv: FloatArray, Jpinv_dot: FloatArray,
                             grad_H: FloatArray, grad_H_dot: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The null-space part ``P_J grad H`` of ``v_r`` (eq. 33, without ``mu``) and its exact
    time derivative, batched, without forming ``P_J`` or ``dP_J/dt``.

    With ``g = grad H`` and ``gd = d(grad H)/dt`` (``M_h (q - q_c)`` and ``M_h qdot`` for
    the quadratic ``H`` of eq. 88), ``P_J = I - J^+ J`` (eq. 22) and
    ``dP_J/dt = -(dJ^+/dt J + J^+ Jdot)``:

        P_J g         = g - J^+ (J g)
        d/dt(P_J g)   = gd - J^+ (J gd) - dJ^+/dt (J g) - J^+ (Jdot g).

    Any right inverse and its exact derivative may be passed, e.g. the damped ones of
    :func:`singularity_robust_pinv_and_dot` (then ``P_J`` is ``I - J^+ J`` of that
    ``J^+``, as in the compiled law).

    Args:
        J, Jdot: ``(6, n)`` or ``(k, 6, n)`` (zero-padded columns allowed).
        Jpinv, Jpinv_dot: ``J^+`` and ``dJ^+/dt``, ``(n, 6)`` or ``(k, n, 6)``.
        grad_H, grad_H_dot: ``(n,)`` or ``(k, n)``.

    Returns:
        ``(P_J g, d/dt(P_J g))``, each ``(n,)`` or ``(k, n)``.
    """
    G = np.stack((np.asarray(grad_H, dtype=float), np.asarray(grad_H_dot, dtype=float)), axis=-1)  # [g, gd]
    JG = J @ G  # [J g, J gd]
    X = Jpinv @ np.concatenate((JG, Jdot @ G[..., :1]), axis=-1)  # J^+ [J g, J gd, Jdot g]
    P_g = G[..., 0] - X[..., 0]  # eq. (22): P_J g
    P_g_dot = G[..., 1] - X[..., 1] - (Jpinv_dot @ JG[..., :1])[..., 0] - X[..., 2]
    return P_g, P_g_dot


def reference_joint_velocity_and_rate(J: FloatArray, Jdot: FloatArray, v_o: FloatArray,
                                      v_o_dot: FloatArray, mu: ArrayLike, grad_H: FloatArray,
                                      grad_H_dot: FloatArray, *, n_joints: ArrayLike | None = None,
                                      validate: bool = False) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Fused hot-path evaluation of ``v_r`` (eq. 33/92) and ``dv_r/dt`` (for eq. 42).

    Never forms ``P_J`` or ``dP_J/dt``: with ``g = grad H``, ``gd = d(grad H)/dt`` and
    the null-space term of :func:`null_space_term_and_rate`,

        v_r     = J^+ v_o + mu P_J g                                          (eq. 33)
        dv_r/dt = dJ^+/dt v_o + J^+ dv_o/dt + mu d/dt(P_J g).

    One batched ``6 x 6`` inverse per call, no Python loops.

    Args:
        J, Jdot: ``(6, n)`` or ``(k, 6, n)`` (zero-padded allowed).
        v_o, v_o_dot: ``(6,)`` (shared by all arms) or ``(k, 6)``.
        mu: scalar or ``(k,)``.
        grad_H, grad_H_dot: ``(n,)`` / ``(k, n)``, e.g. ``M_h (q - q_c)`` and ``M_h qdot``.
        n_joints: optional active column counts; padded entries of ``grad_H`` and
            ``grad_H_dot`` are then ignored (``v_r`` is zero there).
        validate: validate ``J``/``Jdot``.

    Returns:
        ``(v_r, v_r_dot, Jpinv, Jpinv_dot)``.
    """
    J, Jdot = _check_pair(J, Jdot, validate)
    g = np.asarray(grad_H, dtype=float)
    gd = np.asarray(grad_H_dot, dtype=float)
    if n_joints is not None:
        m = _active_diag(J.shape[-1], n_joints, J.shape[:-2])
        g = g * m
        gd = gd * m
    J = np.asarray(J, dtype=float)
    Jdot = np.asarray(Jdot, dtype=float)
    Jpinv, Jpinv_dot, _ = _pinv_and_dot_core(J, Jdot)
    P_g, P_g_dot = null_space_term_and_rate(J, Jdot, Jpinv, Jpinv_dot, g, gd)
    mu_c = _mu_col(mu)
    v_o = np.asarray(v_o, dtype=float)[..., None]
    v_o_dot = np.asarray(v_o_dot, dtype=float)[..., None]
    v_r = (Jpinv @ v_o)[..., 0] + mu_c * P_g  # eq. (33)
    v_r_dot = (Jpinv_dot @ v_o + Jpinv @ v_o_dot)[..., 0] + mu_c * P_g_dot
    return v_r, v_r_dot, Jpinv, Jpinv_dot


def singularity_robust_pinv_and_dot(J: FloatArray, Jdot: FloatArray, sigma_threshold: float,
                                    max_damping: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``J^+`` and ``dJ^+/dt`` with damping switched on smoothly near singularities.

    The documented fallback for assumption (A4) failing. With ``A = J J^T`` and
    ``s = lambda_min(A) = sigma_min(J)^2``, the damping is

        ``d(s) = max_damping^2 (1 - s / s0)^2`` for ``s < s0 = sigma_threshold^2``, else 0,

    and ``J^+ = J^T (A + d I)^{-1}`` (damped least squares). ``d`` is C1 in ``s``,
    and the returned derivative is exact, including ``dd/dt = d'(s) u^T Adot u``
    (``u`` the unit eigenvector of ``s``, ``Adot = Jdot J^T + J Jdot^T``), so
    ``dv_r/dt`` in eq. (42) stays exact. Away from singularities (``s >= s0``)
    this is exactly :func:`pinv_right_and_dot`. When damping is active, ``J J^+ != I``:
    eq. (35) ``v_o = J v_r`` holds only approximately, by design.

    The eigen-decomposition is computed only for the arms that may be near the
    threshold: ``1 / trace(A^{-1}) <= s`` always, so arms with
    ``1 / trace(A^{-1}) >= s0`` skip it.

    An arm whose ``A`` is not positive definite (no Cholesky factor) and is not made so
    by the damping (none configured: ``sigma_threshold`` or ``max_damping`` zero) is an
    error, as in the compiled law.

    Args:
        J, Jdot: ``(k, 6, n)`` (zero-padded columns allowed).
        sigma_threshold: ``sigma_min(J)`` below which damping starts (>= 0; 0: never).
        max_damping: the damping factor reached at ``sigma_min = 0`` (>= 0).

    Returns:
        ``(Jpinv, Jpinv_dot, A, damping)``: ``(k, n, 6)``, ``(k, n, 6)``,
        ``(k, 6, 6)`` and the per-arm damping ``d`` (``(k,)``, 0 when off).

    Raises:
        SingularJacobianError: ``J_i J_i^T`` singular (not positive definite) with no
            damping to fall back on, naming arm ``i``.
    """
    Jt = _T(J)
    A = J @ Jt
    definite = positive_definite(A)
    if definite.all():
        Ainv = inverse(A)
    else:  # invert only the positive definite ones; the others are damped below or refused
        Ainv = np.full_like(A, np.nan)
        Ainv[definite] = inverse(A[definite])
    damping = np.zeros(J.shape[0])
    s0 = sigma_threshold * sigma_threshold
    JdJt = Jdot @ Jt
    Adot = JdJt + _T(JdJt)
    near = ~definite | (1.0 / np.trace(Ainv, axis1=-2, axis2=-1) < s0)
    if near.any():
        damping_rate = np.zeros(J.shape[0])
        for i in np.flatnonzero(near):
            ev, U = np.linalg.eigh(A[i])
            s = ev[0]
            if s0 > 0.0 and s < s0:  # s0 = 0: damping switched off
                u = U[:, 0]
                damping[i] = max_damping ** 2 * (1.0 - s / s0) ** 2
                damping_rate[i] = -2.0 * max_damping ** 2 * (1.0 - s / s0) / s0 * (u @ Adot[i] @ u)
                A_damped = A[i] + damping[i] * np.eye(A.shape[-1])
                if not positive_definite(A_damped):
                    raise SingularJacobianError.for_arm(int(i))
                Ainv[i] = np.linalg.inv(A_damped)
                Adot[i] = Adot[i] + damping_rate[i] * np.eye(A.shape[-1])
            elif not definite[i]:
                raise SingularJacobianError.for_arm(int(i))
    Jpinv = Jt @ Ainv
    Jpinv_dot = (_T(Jdot) - Jpinv @ Adot) @ Ainv
    return Jpinv, Jpinv_dot, A, damping
