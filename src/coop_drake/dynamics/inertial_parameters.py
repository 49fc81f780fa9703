"""Physical validity of inertial parameter vectors (pure numpy).

A rigid body exists with mass m and rotational inertia I about its centre of mass
exactly when m > 0 and I is symmetric positive definite with principal moments that
satisfy the triangle inequality (each at most the sum of the other two). These
functions check the package's two parameter layouts against that:

* an arm body's 10 parameters ``[m, m c (3), I about the body origin (Ixx, Iyy, Izz,
  Ixy, Ixz, Iyz)]`` (the robot regressor's P_r, eq. 17), whose inertia is taken to
  the COM by the parallel-axis theorem first;
* the load's 7 parameters ``[m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` about its COM
  (P_o, eqs. 20-26).

A body whose 10 parameters are all zero is a massless body (e.g. a link welded to
its parent with no ``<inertial>``); it is valid where the caller says so
(``massless``). The controller checks its initial estimates P̂_r(0), P̂_o(0) with
:func:`robot_parameter_violations` and :func:`load_parameter_violation`; the
scenario's ``initial_estimate`` builds them and reports a violation in its own terms.
"""

from __future__ import annotations

import numpy as np

from coop_drake.dynamics.arm_chain import parameters_to_inertias
from coop_drake.dynamics.load_regressor import load_inertia_from_parameters
from coop_drake.numerics.array_types import ArrayLike, FloatArray

__all__ = [
    "TRIANGLE_TOLERANCE",
    "rotational_inertia_violation",
    "body_parameter_violation",
    "robot_parameter_violations",
    "load_parameter_violation",
]

#: Relative slack of the triangle inequality (times the largest principal moment), so
#: that the limiting bodies (a thin plate: I_zz = I_xx + I_yy) pass despite rounding.
TRIANGLE_TOLERANCE = 1e-10


def rotational_inertia_violation(I_com: FloatArray) -> str:
    """Why a rotational inertia about the COM is not a rigid body's ('' if it is one).

    Args:
        I_com: (3, 3) symmetric rotational inertia about the centre of mass (kg m^2).

    Returns:
        '' if I_com is positive definite and its principal moments satisfy the
        triangle inequality (to :data:`TRIANGLE_TOLERANCE`); otherwise a reason
        naming the principal moments.
    """
    moments = np.linalg.eigvalsh(0.5 * (I_com + I_com.T))  # ascending
    shown = ", ".join(f"{m:.4g}" for m in moments)
    if not moments[0] > 0.0:
        return f"its rotational inertia about the COM is not positive definite (principal moments {shown} kg m^2)"
    if moments[0] + moments[1] < moments[2] * (1.0 - TRIANGLE_TOLERANCE):
        return (f"its principal moments of inertia {shown} kg m^2 violate the triangle inequality "
                f"({moments[0]:.4g} + {moments[1]:.4g} < {moments[2]:.4g})")
    return ""


def body_parameter_violation(body_parameters: ArrayLike, massless: bool = False) -> str:
    """Why an arm body's 10 inertial parameters are not a rigid body's ('' if they are one).

    Args:
        body_parameters: (10,) ``[m, m c (3), Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``, the
            inertia about the body origin in the body frame.
        massless: accept all 10 parameters zero (a massless body).

    Returns:
        '' for a valid body; otherwise the reason (non-finite entries, mass not
        positive, inertia about the COM not positive definite or violating the
        triangle inequality).
    """
    p = np.asarray(body_parameters, dtype=float)
    if not np.all(np.isfinite(p)):
        return "its parameters contain NaN or Inf"
    if massless and not np.any(p):
        return ""
    if not p[0] > 0.0:
        return f"its mass {p[0]:.4g} kg is not positive"
    ((_, _, I_com),) = parameters_to_inertias(p)
    return rotational_inertia_violation(I_com)


def robot_parameter_violations(robot_parameters: ArrayLike,
                               massless: ArrayLike | None = None) -> list[tuple[int, str]]:
    """The bodies of a stacked P_r (10 per body) that are not rigid bodies.

    Args:
        robot_parameters: (10 b,) parameters of b bodies (see
            :func:`body_parameter_violation`).
        massless: (b,) booleans, True where an all-zero body is accepted (the
            model's massless bodies); None: nowhere.

    Returns:
        ``(body index, reason)`` for each invalid body, in order (empty: all valid).
    """
    bodies = np.asarray(robot_parameters, dtype=float).reshape(-1, 10)
    allowed = np.zeros(len(bodies), dtype=bool) if massless is None else np.asarray(massless, dtype=bool)
    violations: list[tuple[int, str]] = []
    for j, (p, zero_ok) in enumerate(zip(bodies, allowed)):
        reason = body_parameter_violation(p, massless=bool(zero_ok))
        if reason:
            violations.append((j, reason))
    return violations


def load_parameter_violation(load_parameters: ArrayLike) -> str:
    """Why the load's 7 parameters ``[m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` (about its COM)
    are not a rigid body's ('' if they are one): see :func:`body_parameter_violation`."""
    p = np.asarray(load_parameters, dtype=float)
    if not np.all(np.isfinite(p)):
        return "its parameters contain NaN or Inf"
    if not p[0] > 0.0:
        return f"its mass {p[0]:.4g} kg is not positive"
    return rotational_inertia_violation(load_inertia_from_parameters(p)[1])
