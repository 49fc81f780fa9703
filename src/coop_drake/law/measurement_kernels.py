"""The state-only half of the compiled control law (numba kernels): what
:func:`coop_drake.law.reference_law.measure_arms` computes, written as loops.

* :func:`_measure_kernel` — forward kinematics of every body, motion subspaces S_j and
  dS_j/dt, the load pose from each arm (A1, eq. 21), the load Jacobians J_i and dJ_i/dt,
  the (damped) pseudo-inverse J_i⁺ with its exact derivative (eqs. 22–26), the
  null-space term μ_i P_Ji ∇H_i and its derivative (eqs. 33, 88), the grasp matrix G (9)
  and G⁺ (16), into one flat buffer of layout :data:`coop_drake.law.layout.MEASUREMENT`.
* :func:`_internal_force_kernel` — F_I and e_f (eq. 16) from that buffer.
* :func:`_diagnostics_kernel` — null-space residual, cond(J_i), damping and the load
  pose disagreement of one measurement.

The Python face is :class:`coop_drake.law.compiled_law.CompiledControlLaw`, which also
compiles these kernels at import (:data:`MEASUREMENT_KERNEL_SIGNATURES`). Conventions and
the reason for compiling: :mod:`coop_drake.law.compiled_law`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from coop_drake.dynamics.compiled_chain import fill_forward_kinematics
from coop_drake.geometry.grasp import grasp_matrix_and_pinv_kernel, internal_force_kernel, wrenches_to_world_kernel
from coop_drake.law.layout import LAYOUT_FINGERPRINTS, MEASUREMENT, check_cached_layouts
from coop_drake.numerics.array_types import FloatArray, IntArray
from coop_drake.numerics.dense import cholesky_inverse_kernel, jacobi_eigen, min_eigenpair
from coop_drake.numerics.kernel_types import F1, F2, F3, F4, I1, I2, KernelDecorator, f8, i8

__all__ = ["MEASUREMENT_KERNEL_SIGNATURES"]

_jit: KernelDecorator = numba.njit(cache=True, nogil=True, error_model="numpy")

# The kernels' views of their buffer, generated from the layout (coop_drake.law.layout).
_measurement_views = MEASUREMENT.numba_views


@_jit
def _cached_layout_fingerprints() -> tuple[int, int, int]:
    """The layouts this module's kernels were compiled with (see check_cached_layouts)."""
    return LAYOUT_FINGERPRINTS


check_cached_layouts(_cached_layout_fingerprints, __file__)


@_jit
def _measure_kernel(q: FloatArray, qd: FloatArray, nbody: IntArray, parent: IntArray, jtype: IntArray,
                    axis: FloatArray, X_PF: FloatArray, X_MC: FloatArray, qidx: IntArray, qoff: IntArray,
                    dofs: IntArray, tool: IntArray, p_tool_load: FloatArray, R_tool_load: FloatArray,
                    q_c: FloatArray, M_h: FloatArray, mu: FloatArray, s0: float, max_damping: float,
                    buf: FloatArray) -> int:
    """Fills the zeroed measurement buffer ``buf``; returns 0, i + 1 if J_i J_iᵀ cannot
    be inverted (no damping configured), or -1 if G Gᵀ cannot (non-finite input)."""
    k = nbody.shape[0]
    m = M_h.shape[1]
    B = parent.shape[1]
    views = _measurement_views(buf, k, m, B)
    R_load, p_load, xdot, r, J = views.R_load_arms, views.p_load_arms, views.xdot, views.r, views.J
    J_pinv, J_pinv_dot, A, damping = views.J_pinv, views.J_pinv_dot, views.JJt, views.damping
    null_velocity, null_velocity_dot, residual = views.null_velocity, views.null_velocity_dot, views.null_space_residual
    G, G_pinv = views.G, views.G_pinv
    R, p, S, Sdot, V = views.R_bodies, views.p_bodies, views.S, views.Sdot, views.V
    fill_forward_kinematics(q, qd, nbody, parent, jtype, axis, X_PF, X_MC, qidx, R, p, S, Sdot, V)
    d: float  # a column index (int) below, then a damping: no bytecode, numba types each assignment
    Jdot = np.zeros((k, 6, m))
    for i in range(k):
        t = tool[i]
        Rt = R[i, t]
        # Rigid grasp (A1): the load frame rides on the tool frame at a fixed offset.
        for c in range(3):
            rp = Rt[c, 0] * p_tool_load[i, 0] + Rt[c, 1] * p_tool_load[i, 1] + Rt[c, 2] * p_tool_load[i, 2]
            p_load[i, c] = p[i, t, c] + rp
            r[i, c] = -rp  # grasp point minus load COM (eq. 6's r_i)
            for d in range(3):
                R_load[i, c, d] = Rt[c, 0] * R_tool_load[i, 0, d] + Rt[c, 1] * R_tool_load[i, 1, d] \
                    + Rt[c, 2] * R_tool_load[i, 2, d]
        # J_i = T_i⁻ᵀ J_ei (eq. 21): the Jacobian of the load COM point P carried by the
        # tool; columns [S_v + S_w × P; S_w]. dJ/dt with Ṗ = v_O + ω × P of the tool.
        P0, P1, P2 = p_load[i, 0], p_load[i, 1], p_load[i, 2]
        Vt = V[i, t]
        Pd0 = Vt[3] + Vt[1] * P2 - Vt[2] * P1
        Pd1 = Vt[4] + Vt[2] * P0 - Vt[0] * P2
        Pd2 = Vt[5] + Vt[0] * P1 - Vt[1] * P0
        b = t
        while b >= 0:
            jt = qidx[i, b]
            if jt >= 0:
                col = jt - qoff[i]
                s = S[i, b]
                sd = Sdot[i, b]
                J[i, 0, col] = s[3] + s[1] * P2 - s[2] * P1
                J[i, 1, col] = s[4] + s[2] * P0 - s[0] * P2
                J[i, 2, col] = s[5] + s[0] * P1 - s[1] * P0
                J[i, 3, col] = s[0]
                J[i, 4, col] = s[1]
                J[i, 5, col] = s[2]
                Jdot[i, 0, col] = sd[3] + sd[1] * P2 - sd[2] * P1 + s[1] * Pd2 - s[2] * Pd1
                Jdot[i, 1, col] = sd[4] + sd[2] * P0 - sd[0] * P2 + s[2] * Pd0 - s[0] * Pd2
                Jdot[i, 2, col] = sd[5] + sd[0] * P1 - sd[1] * P0 + s[0] * Pd1 - s[1] * Pd0
                Jdot[i, 3, col] = sd[0]
                Jdot[i, 4, col] = sd[1]
                Jdot[i, 5, col] = sd[2]
            b = parent[i, b]
    # eq. (15): ẋ = J_1 q̇_1
    for r6 in range(6):
        for c in range(dofs[0]):
            xdot[r6] += J[0, r6, c] * qd[qoff[0] + c]
    # J⁺ = Jᵀ(JJᵀ)⁻¹ and d/dt J⁺ = (J̇ᵀ − J⁺Ȧ)(JJᵀ)⁻¹ (eqs. 22–26), damped near singularities
    # (coop_drake.dynamics.redundancy.singularity_robust_pinv_and_dot).
    status = 0
    Ainv = np.empty((6, 6))
    Adot = np.empty((6, 6))
    Ad = np.empty((6, 6))
    for i in range(k):
        for a in range(6):
            for c in range(6):
                x = 0.0
                y = 0.0
                for j in range(m):
                    x += J[i, a, j] * J[i, c, j]
                    y += Jdot[i, a, j] * J[i, c, j] + J[i, a, j] * Jdot[i, c, j]
                A[i, a, c] = x
                Adot[a, c] = y
        ok = cholesky_inverse_kernel(A[i], Ainv)
        tr = 0.0
        if ok:
            for a in range(6):
                tr += Ainv[a, a]
        if (not ok) or 1.0 / tr < s0:
            ev, u = min_eigenpair(A[i])
            if s0 > 0.0 and ev < s0:  # a zero threshold disables damping (no division by it)
                f = 1.0 - ev / s0
                d = max_damping * max_damping * f * f
                uAu = 0.0
                for a in range(6):
                    for c in range(6):
                        uAu += u[a] * Adot[a, c] * u[c]
                rate = -2.0 * max_damping * max_damping * f / s0 * uAu
                damping[i] = d
                for a in range(6):
                    for c in range(6):
                        Ad[a, c] = A[i, a, c] + (d if a == c else 0.0)
                    Adot[a, a] += rate
                ok = cholesky_inverse_kernel(Ad, Ainv)
            if not ok:
                status = i + 1
                continue
        for j in range(m):
            for c in range(6):
                x = 0.0
                for a in range(6):
                    x += J[i, a, j] * Ainv[a, c]
                J_pinv[i, j, c] = x
        for j in range(m):
            for c in range(6):
                x = Jdot[i, c, j]
                for a in range(6):
                    x -= J_pinv[i, j, a] * Adot[a, c]
                Ad[0, c] = x
            for c in range(6):
                x = 0.0
                for a in range(6):
                    x += Ad[0, a] * Ainv[a, c]
                J_pinv_dot[i, j, c] = x
    # Null-space term μ P_J ∇H (eqs. 33, 88) and its exact derivative
    # d/dt(P ∇H) = Ṗ ∇H + P M_h q̇ with Ṗ = −(J̇⁺J + J⁺J̇).
    g0 = np.empty(m)
    g1 = np.empty(m)
    for i in range(k):
        n_i = dofs[i]
        o = qoff[i]
        for a in range(m):
            x = 0.0
            y = 0.0
            for c in range(n_i):
                x += M_h[i, a, c] * (q[o + c] - q_c[o + c])
                y += M_h[i, a, c] * qd[o + c]
            g0[a] = x
            g1[a] = y
        JV0 = np.zeros(6)
        JV1 = np.zeros(6)
        JdV0 = np.zeros(6)
        for a in range(6):
            for c in range(m):
                JV0[a] += J[i, a, c] * g0[c]
                JV1[a] += J[i, a, c] * g1[c]
                JdV0[a] += Jdot[i, a, c] * g0[c]
        ss = 0.0
        for j in range(m):
            x0 = 0.0
            x1 = 0.0
            x2 = 0.0
            x3 = 0.0
            for a in range(6):
                x0 += J_pinv[i, j, a] * JV0[a]
                x1 += J_pinv[i, j, a] * JV1[a]
                x2 += J_pinv[i, j, a] * JdV0[a]
                x3 += J_pinv_dot[i, j, a] * JV0[a]
            pg = g0[j] - x0
            null_velocity[i, j] = mu[i] * pg
            null_velocity_dot[i, j] = mu[i] * (g1[j] - x1 - x3 - x2)
            ss += pg * pg
        residual[i] = math.sqrt(ss)
    # Grasp matrix G (eq. 9) and G⁺ = Gᵀ(GGᵀ)⁻¹ (eq. 16).
    if not grasp_matrix_and_pinv_kernel(r, G, G_pinv):
        status = -1
    return status


@_jit
def _internal_force_kernel(buf: FloatArray, k: int, m: int, B: int, F_e: FloatArray,
                           F_Id_load: FloatArray) -> tuple[FloatArray, FloatArray]:
    """F_I = F_e − G⁺(G F_e) (eq. 16) and e_f = F_I − F_I,d (F_I,d rotated from the load
    frame by arm 1's R_load), both (6k,)."""
    views = _measurement_views(buf, k, m, B)
    R_load, G, G_pinv = views.R_load_arms[0], views.G, views.G_pinv
    F_Id = np.empty(6 * k)
    wrenches_to_world_kernel(R_load, F_Id_load, F_Id)
    F_o = np.empty(6)
    F_I = np.empty(6 * k)
    e_f = np.empty(6 * k)
    internal_force_kernel(G, G_pinv, F_e, F_Id, F_o, F_I, e_f)
    return F_I, e_f


@_jit
def _diagnostics_kernel(buf: FloatArray, k: int, m: int, B: int) -> FloatArray:
    """[‖P_Ji ∇H_i‖ (k), cond(J_i) (k), damping (k), load pose disagreement (2)] of one
    measurement (see ArmMeasurement.jacobian_condition and
    coop_drake.law.reference_law.load_pose_disagreement)."""
    views = _measurement_views(buf, k, m, B)
    R_load, p_load, residual = views.R_load_arms, views.p_load_arms, views.null_space_residual
    A, damping = views.JJt, views.damping
    out = np.empty(3 * k + 2)
    for i in range(k):
        out[i] = residual[i]
        ev, _ = jacobi_eigen(A[i])
        lo = hi = ev[0]  # ev.min(), ev.max() (NaN if any is NaN) as a loop: no library overloads to compile
        for c in range(1, ev.shape[0]):
            v = ev[c]
            if v < lo or v != v:
                lo = v
            if v > hi or v != v:
                hi = v
        out[k + i] = math.sqrt(hi / lo) if lo > 0.0 else np.inf
        out[2 * k + i] = damping[i]
    dp = 0.0
    angle = 0.0
    R1 = R_load[0]
    for i in range(k):
        d2 = 0.0
        for c in range(3):
            d2 += (p_load[i, c] - p_load[0, c]) ** 2
        dp = max(dp, math.sqrt(d2))
        E = np.empty((3, 3))  # R_1ᵀ R_i
        for a in range(3):
            for c in range(3):
                E[a, c] = R1[0, a] * R_load[i, 0, c] + R1[1, a] * R_load[i, 1, c] + R1[2, a] * R_load[i, 2, c]
        cos = (E[0, 0] + E[1, 1] + E[2, 2] - 1.0) * 0.5
        sin = 0.5 * math.sqrt((E[2, 1] - E[1, 2]) ** 2 + (E[0, 2] - E[2, 0]) ** 2 + (E[1, 0] - E[0, 1]) ** 2)
        angle = max(angle, math.atan2(sin, cos))  # accurate near 0
    out[3 * k] = dp
    out[3 * k + 1] = angle
    return out


#: Kernel name → (dispatcher, numba signature): the argument types CompiledControlLaw passes.
MEASUREMENT_KERNEL_SIGNATURES = {
    "_measure_kernel": (_measure_kernel, (F1, F1, I1, I2, I2, F3, F4, F4, I2, I1, I1, I1, F2, F3, F1,
                                          F3, F1, f8, f8, F1)),
    "_internal_force_kernel": (_internal_force_kernel, (F1, i8, i8, i8, F1, F2)),
    "_diagnostics_kernel": (_diagnostics_kernel, (F1, i8, i8, i8)),
}
