"""Robot regressor ``Y_r`` of property P4, eq. (17): ``D a + C v + G_r + B v = Y_r P_r``.

``P_r`` is laid out by :mod:`coop_drake.dynamics.robot_parameters`: the bodies' inertial
parameters, then the armatures (in ``D``) and viscous frictions (``B``) of the chosen joints.

Public API:

* :func:`robot_regressor` / :func:`regressor_products` / :func:`robot_dynamics` --
  thin wrappers over the batched engine :class:`coop_drake.dynamics.arm_set_state.ArmSetState`
  (fast path used by the controller, eqs. (44), (46)).
Drake's own dynamics and the AutoDiff regressor, the exact references these are tested
against, are in :mod:`coop_drake.plant.drake_reference`.
"""

from __future__ import annotations

from coop_drake.dynamics.arm_set_state import ArmSetState
from coop_drake.numerics.array_types import ArrayLike, FloatArray

__all__ = [
    "robot_regressor",
    "regressor_products",
    "robot_dynamics",
]


def robot_regressor(state: ArmSetState, v: ArrayLike, a: ArrayLike) -> FloatArray:
    """Block-diagonal ``Y_r(q, qdot, v, a)`` of all arms (eqs. (3), (17)).

    Args:
        state: ``ArmSet.kinematics(q, qdot)``.
        v: ``(n,)`` reference velocity ``v_r``.
        a: ``(n,)`` reference acceleration ``a_r``.

    Returns:
        ``(n, s_r)`` regressor (``s_r = state.arm_set.n_params``).
    """
    return state.regressor(v, a)


def regressor_products(state: ArmSetState, v: ArrayLike, a: ArrayLike, P_hat: ArrayLike,
                       s: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """``(Y_r P_hat, Y_r^T s)`` without forming ``Y_r`` (used by (44) and (46))."""
    return state.dynamics_products(v, a, P_hat, s)


def robot_dynamics(state: ArmSetState, v: ArrayLike, a: ArrayLike, P: ArrayLike) -> FloatArray:
    """``Y_r(q, qdot, v, a) P`` (``= D a + C v + G_r + B v`` when ``P`` is the true ``P_r``)."""
    return state.inverse_dynamics(v, a, P)




