"""Small dense linear algebra: the solves, inverses and eigen-decompositions of 6 x 6
(and smaller) symmetric matrices that the pseudo-inverses and the grasp matrix need.

Two kinds of function live here: numpy wrappers (:func:`solve`, :func:`inverse`,
:func:`eigvalsh`, :func:`positive_definite`) that call numpy's linear-algebra gufuncs
without the per-call wrapper cost, and compiled kernels (:func:`cholesky_inverse_kernel`,
:func:`jacobi_eigen`, :func:`min_eigenpair`) for use inside other kernels.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from coop_drake.numerics.array_types import ArrayLike, BoolArray, FloatArray
from coop_drake.numerics.kernel_types import KernelDecorator

__all__ = ["solve", "inverse", "eigvalsh", "positive_definite", "cholesky_inverse_kernel", "jacobi_eigen",
           "min_eigenpair"]

_jit: KernelDecorator = numba.njit(cache=True, nogil=True, error_model="numpy")

#: A Cholesky pivot at or below this fraction of the largest diagonal entry counts as
#: zero: the matrix is numerically singular (for J Jᵀ: σ_min(J) below about 1e-6 σ_max).
#: Without it, whether an exactly singular J Jᵀ (computed with rounding) is refused
#: depends on the sign of a rounding error, and the two implementations of the law
#: could disagree.
SINGULAR_PIVOT = 1e-12

_RAW_SOLVE: np.ufunc | None
_RAW_INV: np.ufunc | None
_RAW_EIGVALSH: np.ufunc | None
try:  # The gufuncs behind np.linalg.{solve, inv, eigvalsh}, without the wrapper overhead.
    from numpy.linalg import _umath_linalg as _ulinalg

    _RAW_SOLVE = _ulinalg.solve
    _RAW_INV = _ulinalg.inv
    _RAW_EIGVALSH = _ulinalg.eigvalsh_lo
except (ImportError, AttributeError):  # pragma: no cover - other numpy layouts
    _RAW_SOLVE = _RAW_INV = _RAW_EIGVALSH = None


def solve(A: FloatArray, B: FloatArray) -> FloatArray:
    """``np.linalg.solve(A, B)`` for float64 ``(..., m, m)``, ``(..., m, n)`` stacks."""
    if _RAW_SOLVE is not None and A.dtype == np.float64 and B.dtype == np.float64 \
            and B.ndim >= 2:
        X: FloatArray = _RAW_SOLVE(A, B, signature="dd->d")
        if math.isfinite(X.sum()):
            return X
    return np.linalg.solve(A, B)  # type: ignore[return-value]  # numpy's stubs: floating[Any], float64 here


def inverse(A: FloatArray) -> FloatArray:
    """``np.linalg.inv(A)`` for a float64 ``(..., m, m)`` stack."""
    if _RAW_INV is not None and A.dtype == np.float64:
        X: FloatArray = _RAW_INV(A, signature="d->d")
        if math.isfinite(X.sum()):
            return X
    return np.linalg.inv(A)  # type: ignore[return-value]  # numpy's stubs: floating[Any], float64 here


def eigvalsh(A: FloatArray) -> FloatArray:
    """``np.linalg.eigvalsh(A)`` (ascending, lower triangle) for a float64 stack."""
    if _RAW_EIGVALSH is not None and A.dtype == np.float64:
        ev: FloatArray = _RAW_EIGVALSH(A, signature="d->d")
        if math.isfinite(ev.sum()):
            return ev
    return np.linalg.eigvalsh(A)  # type: ignore[return-value]  # numpy's stubs: floating[Any], float64 here


def positive_definite(A: ArrayLike) -> BoolArray:
    """Whether each symmetric matrix of the stack ``A`` (..., m, m) is positive definite
    and not numerically singular: has a finite Cholesky factor (numpy's LAPACK one) whose
    squared pivots all exceed :data:`SINGULAR_PIVOT` times the matrix's largest diagonal
    entry — the criterion of :func:`cholesky_inverse_kernel`, so that both laws refuse the
    same postures. NaN or infinite entries give False. Returns a bool array of shape
    ``A.shape[:-2]``."""
    A = np.asarray(A, dtype=float)
    out = np.zeros(A.shape[:-2], dtype=bool)
    for index in np.ndindex(out.shape):
        try:
            L = np.linalg.cholesky(A[index])
        except np.linalg.LinAlgError:
            continue
        floor = SINGULAR_PIVOT * np.max(np.diagonal(A[index]))
        out[index] = bool(np.isfinite(L).all() and np.all(np.diagonal(L) ** 2 > floor))
    return out


@_jit
def cholesky_inverse_kernel(A: FloatArray, out: FloatArray) -> bool:
    """out = A⁻¹ for a symmetric positive definite A (n x n) by Cholesky; returns False
    (out undefined) if A is not positive definite, numerically singular (a pivot at or
    below :data:`SINGULAR_PIVOT` times the largest diagonal entry) or not finite. Compiled."""
    n = A.shape[0]
    scale = 0.0
    for j in range(n):
        scale = max(scale, A[j, j])
    floor = SINGULAR_PIVOT * scale
    L = np.zeros((n, n))
    for j in range(n):
        d = A[j, j]
        for c in range(j):
            d -= L[j, c] * L[j, c]
        if not d > floor:  # also catches NaN
            return False
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            x = A[i, j]
            for c in range(j):
                x -= L[i, c] * L[j, c]
            L[i, j] = x / d
    # L⁻¹ (lower triangular), then A⁻¹ = L⁻ᵀ L⁻¹.
    Li = np.zeros((n, n))
    for j in range(n):
        Li[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, n):
            x = 0.0
            for c in range(j, i):
                x -= L[i, c] * Li[c, j]
            Li[i, j] = x / L[i, i]
    for i in range(n):
        for j in range(i + 1):
            x = 0.0
            for c in range(i, n):
                x += Li[c, i] * Li[c, j]
            out[i, j] = x
            out[j, i] = x
    return True



@_jit
def min_eigenpair(A: FloatArray) -> tuple[float, FloatArray]:
    """Smallest eigenvalue and a unit eigenvector of a symmetric A."""
    ev, V = jacobi_eigen(A)
    best = 0
    for i in range(1, ev.shape[0]):
        if ev[i] < ev[best]:
            best = i
    return ev[best], V[:, best].copy()


@_jit
def jacobi_eigen(A: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eigenvalues (unsorted) and unit eigenvectors (columns) of a symmetric A, by
    cyclic Jacobi rotations to full precision."""
    n = A.shape[0]
    a = A.copy()
    V = np.zeros((n, n))  # the identity (np.eye would compile one more library overload)
    for i in range(n):
        V[i, i] = 1.0
    for _sweep in range(50):
        off = 0.0
        scale = 0.0
        for i in range(n):
            scale += a[i, i] * a[i, i]
            for j in range(i + 1, n):
                off += a[i, j] * a[i, j]
        if off <= 1e-34 * scale or off == 0.0:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for r in range(n):  # columns p, q
                    arp = a[r, p]
                    arq = a[r, q]
                    a[r, p] = c * arp - s * arq
                    a[r, q] = s * arp + c * arq
                for r in range(n):  # rows p, q
                    apr = a[p, r]
                    aqr = a[q, r]
                    a[p, r] = c * apr - s * aqr
                    a[q, r] = s * apr + c * aqr
                for r in range(n):
                    vrp = V[r, p]
                    vrq = V[r, q]
                    V[r, p] = c * vrp - s * vrq
                    V[r, q] = s * vrp + c * vrq
    ev = np.empty(n)
    for i in range(n):
        ev[i] = a[i, i]
    return ev, V

