"""The cost H_i of the redundancy resolution (eq. 88) and its gradient (eq. 92), whose null-space
projection the reference velocity v_r of eq. (33) follows (:mod:`coop_drake.dynamics.redundancy`)."""

from __future__ import annotations

import numpy as np

from coop_drake.numerics.array_types import FloatArray

__all__ = ["quadratic_cost", "quadratic_cost_gradient"]


def quadratic_cost(q: FloatArray, q_c: FloatArray, M_h: FloatArray) -> FloatArray:
    """``H(q) = 1/2 (q - q_c)^T M_h (q - q_c)`` of eq. (88) (batched over a leading axis).

    Args:
        q, q_c: ``(n,)`` or ``(k, n)``.
        M_h: ``(n, n)`` or ``(k, n, n)`` constant symmetric weight.
    """
    e = np.asarray(q, dtype=float) - q_c
    H: FloatArray = 0.5 * np.einsum("...i,...ij,...j->...", e, M_h, e)  # eq. (88)
    return H


def quadratic_cost_gradient(q: FloatArray, q_c: FloatArray, M_h: FloatArray) -> FloatArray:
    """``grad H = M_h (q - q_c)`` of eq. (88) for symmetric ``M_h`` (batched).

    Its time derivative is ``M_h qdot``.
    """
    e = np.asarray(q, dtype=float) - q_c
    grad: FloatArray = (M_h @ e[..., None])[..., 0]  # eq. (92): M_h (q - q_c)
    return grad
