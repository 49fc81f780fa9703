"""The checks of one simulation step as one compiled kernel: non-finite state or torque,
the torque and speed bounds, the closed-chain drift (:func:`first_violation`). Plain
arrays in, a code out: no pydrake; :class:`coop_drake.app.step_checks.StepMonitor` runs it
as the Drake ``Simulator``'s monitor and words its result.
"""

from __future__ import annotations

import numba
import numpy as np

from coop_drake.dynamics.compiled_chain import fill_forward_kinematics
from coop_drake.numerics.array_types import FloatArray, IntArray
from coop_drake.numerics.kernel_cache import compile_kernels
from coop_drake.numerics.kernel_types import F1, F1_READONLY, F2, F3, F4, I1, I2, KernelDecorator, f8, i8

_jit: KernelDecorator = numba.njit(cache=True, nogil=True, error_model="numpy")

__all__ = ["OK", "NONFINITE_PLANT_STATE", "NONFINITE_CONTROLLER_STATE", "NONFINITE_TORQUE", "TORQUE_BOUND",
           "GRASP_DRIFT", "SPEED_BOUND", "first_violation"]

#: The codes :func:`first_violation` returns.
OK, NONFINITE_PLANT_STATE, NONFINITE_CONTROLLER_STATE, NONFINITE_TORQUE, TORQUE_BOUND, GRASP_DRIFT, SPEED_BOUND = range(
    7
)


@_jit
def first_violation(x: FloatArray, xc: FloatArray, tau: FloatArray, torque_bound: FloatArray, max_drift: float,
                    arm_q: IntArray, load_q: int, grasp_in_load: FloatArray, nbody: IntArray, parent: IntArray,
                    jtype: IntArray, axis: FloatArray, X_PF: FloatArray, X_MC: FloatArray, qidx: IntArray,
                    tool: IntArray, v_index: IntArray, speed_bound: FloatArray) -> tuple[int, int, float]:
    """The first bound a step violates: ``(code, index, value)``, ``(OK, -1, 0.0)`` if none.

    Checked in this order: non-finite x, xc, τ; |τ_j| > ``torque_bound[j]`` (index:
    the joint with the largest |τ_j| / bound); drift ‖p_tool,i − X_WL p_grasp,i‖ > ``max_drift`` (index: the arm
    with the largest drift, value: its drift); |q̇_j| > ``speed_bound[j]`` (index:
    the joint with the largest speed / bound).

    The drift is computed here from the plant's positions: the arms' tool origins by
    the compiled forward kinematics of the arm models
    (:func:`coop_drake.dynamics.compiled_chain.fill_forward_kinematics`, the same
    kinematics as the plant's arms), the load pose from its free-body quaternion and
    position.

    Args:
        x: the plant state [q; v]; xc: the controller state; tau: the commanded torque.
        torque_bound: (n,) bound on each |τ_j| (:attr:`coop_drake.app.step_checks.TorqueBound.values`).
        arm_q: (n,) positions of the stacked arm joints in ``x``.
        load_q: where the load's [quaternion w, x, y, z; position] starts in ``x``.
        grasp_in_load: (k, 3) each arm's grasp point in the load frame; (0, 3): the
            drift is not checked.
        nbody … tool: the arms' kinematic description
            (:class:`coop_drake.dynamics.compiled_chain.CompiledArmSet`).
        v_index: (n,) positions of the stacked arm joint speeds in ``x``;
        speed_bound: (n,) bound on each |q̇_j| (empty: speeds are not checked).
    """
    for i in range(x.size):
        if not np.isfinite(x[i]):
            return NONFINITE_PLANT_STATE, i, x[i]
    for i in range(xc.size):
        if not np.isfinite(xc[i]):
            return NONFINITE_CONTROLLER_STATE, i, xc[i]
    worst, ratio = -1, 1.0
    for i in range(tau.size):
        a = abs(tau[i])
        if not np.isfinite(a):
            return NONFINITE_TORQUE, i, tau[i]
        if a > torque_bound[i]:
            r = a / torque_bound[i] if torque_bound[i] > 0 else np.inf
            if worst < 0 or r > ratio:
                worst, ratio = i, r
    if worst >= 0:
        return TORQUE_BOUND, worst, tau[worst]
    k = grasp_in_load.shape[0]
    if k > 0:
        n = arm_q.size
        q = np.empty(n)
        for j in range(n):
            q[j] = x[arm_q[j]]
        B = parent.shape[1]
        R = np.zeros((k, B, 3, 3))
        p = np.zeros((k, B, 3))
        S = np.zeros((k, B, 6))
        Sdot = np.zeros((k, B, 6))
        V = np.zeros((k, B, 6))
        fill_forward_kinematics(q, np.zeros(n), nbody, parent, jtype, axis, X_PF, X_MC, qidx, R, p, S, Sdot, V)
        qw, qx, qy, qz = x[load_q], x[load_q + 1], x[load_q + 2], x[load_q + 3]
        norm = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw / norm, qx / norm, qy / norm, qz / norm
        R_WL = np.array([
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
            [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
            [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)]])
        worst, largest = -1, max_drift * max_drift
        for i in range(k):
            d2 = 0.0
            for r in range(3):
                grasp = x[load_q + 4 + r] + R_WL[r, 0] * grasp_in_load[i, 0] + R_WL[r, 1] * grasp_in_load[i, 1] \
                    + R_WL[r, 2] * grasp_in_load[i, 2]
                d = p[i, tool[i], r] - grasp
                d2 += d * d
            if not d2 <= largest:  # NaN drift counts as exceeding
                worst, largest = i, d2
        if worst >= 0:
            return GRASP_DRIFT, worst, np.sqrt(largest)
    worst, ratio = -1, 1.0
    for j in range(speed_bound.size):
        s = abs(x[v_index[j]])
        if s > speed_bound[j]:
            r = s / speed_bound[j] if speed_bound[j] > 0 else np.inf
            if worst < 0 or r > ratio:
                worst, ratio = j, r
    if worst >= 0:
        return SPEED_BOUND, worst, abs(x[v_index[worst]])
    return OK, -1, 0.0


# The one specialisation of the kernel, compiled at import (not at the first step of a run):
# the argument types StepMonitor passes (x and xc are read-only context values).
compile_kernels(__name__, {"first_violation": (first_violation, (F1_READONLY, F1_READONLY, F1, F1, f8, I1, i8, F2, I1,
                                                                 I2, I2, F3, F4, F4, I2, I1, I1, F1))})
