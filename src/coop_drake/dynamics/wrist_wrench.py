"""The compiled Newton–Euler of the wrist sensors' tool bodies: the wrenches the arms apply
on the load (F_e, eq. 2) from the sensor joints' reactions, the tools' spatial
accelerations and the arms' joint chains (derivation and conventions in
:mod:`coop_drake.systems.wrist_sensor`, the Drake system that calls it).

Plain arrays in, plain arrays out: no pydrake, so the kernels are compiled with the
package's others (:mod:`coop_drake.numerics.kernel_cache`).
"""

from __future__ import annotations

import numba
import numpy as np

from coop_drake.dynamics.arm_chain import JointType
from coop_drake.numerics.array_types import FloatArray, IntArray
from coop_drake.numerics.kernel_cache import compile_kernels
from coop_drake.numerics.kernel_types import F1, F2, F3, I1, I2, KernelDecorator

__all__ = ["TOOL_COLUMNS", "tool_orientations_kernel", "wrist_wrench_kernel"]

_jit: KernelDecorator = numba.njit(cache=True)

#: Columns of the per-arm tool table (``tool``): R_TJc (9), p_TJc (3), m (1), p_TScm (3), I_Scm_T (9).
TOOL_COLUMNS = 25


@_jit
def tool_orientations_kernel(x: FloatArray, chain_rot: FloatArray, chain_axis: FloatArray, chain_int: IntArray,
                             arm_start: IntArray, R_out: FloatArray, w_out: FloatArray) -> None:
    """Tool orientation R_WT and angular velocity w_WT (world) of each arm from [q; v].

    Row j of chain_int is [JointType code, position index, velocity index in x] of joint j.
    Arm i's chain is its movable joints j = arm_start[i] .. arm_start[i + 1] - 1 from
    the world out, each preceded by the fixed rotation chain_rot[j + i] (every weld
    and frame offset since the previous joint, merged) and followed, after the last
    joint, by chain_rot[arm_start[i + 1] + i] (up to the tool frame). A revolute
    joint turns by q about its axis a (same in its frames F and M, Rodrigues' formula)
    and adds qdot R_WF a to the angular velocity; a prismatic joint only translates.
    Writes R_out (k, 3, 3) and w_out (k, 3); allocates nothing.
    """
    k = arm_start.shape[0] - 1
    for i in range(k):
        R = R_out[i]
        for r in range(3):
            for c in range(3):
                R[r, c] = 1.0 if r == c else 0.0
        w0 = 0.0
        w1 = 0.0
        w2 = 0.0
        for j in range(arm_start[i], arm_start[i + 1] + 1):
            _right_multiply(R, chain_rot[j + i])
            if j == arm_start[i + 1] or chain_int[j, 0] != JointType.REVOLUTE:
                continue
            a0, a1, a2 = chain_axis[j, 0], chain_axis[j, 1], chain_axis[j, 2]
            q = x[chain_int[j, 1]]
            qd = x[chain_int[j, 2]]
            w0 += qd * (R[0, 0] * a0 + R[0, 1] * a1 + R[0, 2] * a2)  # qdot R_WF a
            w1 += qd * (R[1, 0] * a0 + R[1, 1] * a1 + R[1, 2] * a2)
            w2 += qd * (R[2, 0] * a0 + R[2, 1] * a1 + R[2, 2] * a2)
            s = np.sin(q)
            c = np.cos(q)
            t = 1.0 - c
            # R <- R R_FM(q), R_FM = c I + s [a]x + (1 - c) a a^T
            for r in range(3):
                x0, x1, x2 = R[r, 0], R[r, 1], R[r, 2]
                R[r, 0] = x0 * (t * a0 * a0 + c) + x1 * (t * a0 * a1 + s * a2) + x2 * (t * a0 * a2 - s * a1)
                R[r, 1] = x0 * (t * a0 * a1 - s * a2) + x1 * (t * a1 * a1 + c) + x2 * (t * a1 * a2 + s * a0)
                R[r, 2] = x0 * (t * a0 * a2 + s * a1) + x1 * (t * a1 * a2 - s * a0) + x2 * (t * a2 * a2 + c)
        w_out[i, 0] = w0
        w_out[i, 1] = w1
        w_out[i, 2] = w2


@_jit
def _right_multiply(R: FloatArray, F: FloatArray) -> None:
    """R <- R F in place (3 x 3)."""
    for r in range(3):
        x0, x1, x2 = R[r, 0], R[r, 1], R[r, 2]
        for c in range(3):
            R[r, c] = x0 * F[0, c] + x1 * F[1, c] + x2 * F[2, c]


@_jit
def _mv(M: FloatArray, x0: float, x1: float, x2: float) -> tuple[float, float, float]:
    """M x for 3 x 3 M, as three scalars."""
    return (M[0, 0] * x0 + M[0, 1] * x1 + M[0, 2] * x2,
            M[1, 0] * x0 + M[1, 1] * x1 + M[1, 2] * x2,
            M[2, 0] * x0 + M[2, 1] * x1 + M[2, 2] * x2)


@_jit
def _cross(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """a x b, as three scalars."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@_jit
def wrist_wrench_kernel(x: FloatArray, F: FloatArray, A: FloatArray, chain_rot: FloatArray, chain_axis: FloatArray,
                        chain_int: IntArray, arm_start: IntArray, tool: FloatArray, g: FloatArray,
                        out: FloatArray) -> None:
    """F_e (6k, force first, world) into out from the plant state x = [q; v], the sensor
    joints' reactions F (k, 6: [torque; force] on the tool at Jc, in Jc) and the tools'
    spatial accelerations A (k, 6: [alpha; a_To], world). See :mod:`coop_drake.systems.wrist_sensor`."""
    R_all = np.empty((F.shape[0], 3, 3))
    w_all = np.empty((F.shape[0], 3))
    tool_orientations_kernel(x, chain_rot, chain_axis, chain_int, arm_start, R_all, w_all)
    g0, g1, g2 = g[0], g[1], g[2]
    for i in range(F.shape[0]):
        R = R_all[i]
        w0, w1, w2 = w_all[i, 0], w_all[i, 1], w_all[i, 2]
        row = tool[i]
        m = row[12]
        al0, al1, al2 = A[i, 0], A[i, 1], A[i, 2]
        # Reaction of the link on the tool, at Jc, in W (R_WJc = R R_TJc); shifted to To.
        u0, u1, u2 = _mv(row[0:9].reshape((3, 3)), F[i, 3], F[i, 4], F[i, 5])
        fl0, fl1, fl2 = _mv(R, u0, u1, u2)
        u0, u1, u2 = _mv(row[0:9].reshape((3, 3)), F[i, 0], F[i, 1], F[i, 2])
        tl0, tl1, tl2 = _mv(R, u0, u1, u2)
        pj0, pj1, pj2 = _mv(R, row[9], row[10], row[11])
        c0, c1, c2 = _cross(pj0, pj1, pj2, fl0, fl1, fl2)
        tl0, tl1, tl2 = tl0 + c0, tl1 + c1, tl2 + c2
        # Tool momentum rate about To (world): COM offset p = R p_TScm, I_cm = R I_Scm_T R^T.
        p0, p1, p2 = _mv(R, row[13], row[14], row[15])
        # a_cm = a_To + alpha x p + w x (w x p);  f_rest = f_grav - f_inertia = m g - m a_cm
        c0, c1, c2 = _cross(al0, al1, al2, p0, p1, p2)
        d0, d1, d2 = _cross(w0, w1, w2, p0, p1, p2)
        e0, e1, e2 = _cross(w0, w1, w2, d0, d1, d2)
        fg0, fg1, fg2 = m * g0, m * g1, m * g2
        fi0 = m * (A[i, 3] + c0 + e0)
        fi1 = m * (A[i, 4] + c1 + e1)
        fi2 = m * (A[i, 5] + c2 + e2)
        fr0, fr1, fr2 = fg0 - fi0, fg1 - fi1, fg2 - fi2
        # t_grav - t_inertia = p x f_rest - (I_cm alpha + w x I_cm w), I_cm y = R (I (R^T y))
        I_T = row[16:25].reshape((3, 3))
        u0 = R[0, 0] * al0 + R[1, 0] * al1 + R[2, 0] * al2
        u1 = R[0, 1] * al0 + R[1, 1] * al1 + R[2, 1] * al2
        u2 = R[0, 2] * al0 + R[1, 2] * al1 + R[2, 2] * al2
        u0, u1, u2 = _mv(I_T, u0, u1, u2)
        ia0, ia1, ia2 = _mv(R, u0, u1, u2)
        u0 = R[0, 0] * w0 + R[1, 0] * w1 + R[2, 0] * w2
        u1 = R[0, 1] * w0 + R[1, 1] * w1 + R[2, 1] * w2
        u2 = R[0, 2] * w0 + R[1, 2] * w1 + R[2, 2] * w2
        u0, u1, u2 = _mv(I_T, u0, u1, u2)
        iw0, iw1, iw2 = _mv(R, u0, u1, u2)
        c0, c1, c2 = _cross(p0, p1, p2, fr0, fr1, fr2)
        d0, d1, d2 = _cross(w0, w1, w2, iw0, iw1, iw2)
        o = 6 * i
        out[o + 0] = fl0 + fg0 - fi0
        out[o + 1] = fl1 + fg1 - fi1
        out[o + 2] = fl2 + fg2 - fi2
        out[o + 3] = tl0 + (c0 - ia0 - d0)
        out[o + 4] = tl1 + (c1 - ia1 - d1)
        out[o + 5] = tl2 + (c2 - ia2 - d2)


compile_kernels(__name__, {"wrist_wrench_kernel": (wrist_wrench_kernel, (F1, F2, F2, F3, F2, I2, I1, F2, F1, F1))})
