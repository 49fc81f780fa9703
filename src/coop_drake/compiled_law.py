"""The control law of :mod:`coop_drake.adaptive_law`, compiled with numba.

Same equations, same inputs and outputs, as :func:`coop_drake.adaptive_law.measure_arms`
and :func:`coop_drake.adaptive_law.evaluate_control_law`; those numpy functions (and,
behind them, Drake's own dynamics and the AutoDiff regressor) are the exact
reference this module is tested against. Why compile: at this size (two 7-DOF arms,
6 x 7 Jacobians, 6 x 6 inverses) the numpy path is bound by per-call overhead
(about 200 calls of ~1 µs per evaluation); written as loops and compiled, one
evaluation takes a few µs. The control loop of a real arm runs at 1 kHz, so this is
what makes the controller usable beyond simulation (paper, Section 6).

Conventions follow :mod:`coop_drake.arm_chain`: spatial vectors are angular first,
``[w; v]``, in world-origin Pluecker coordinates inside the kernels; Jacobians and
twists returned to the caller are linear first. No ``fastmath``: results agree with
the numpy reference to rounding (about 1e-13 relative in the tests).

Kernels:

* :func:`_measure_kernel` — the state-only half: forward kinematics of every body,
  motion subspaces S_j and dS_j/dt, the load pose from each arm (A1, eq. 21), the
  load Jacobians J_i and dJ_i/dt, the (damped) pseudo-inverse J_i⁺ with its exact
  derivative (eqs. 22–26), the null-space term μ_i P_Ji ∇H_i and its derivative
  (eqs. 33, 88), the grasp matrix G (9) and G⁺ (16).
* :func:`_law_kernel` — the time-dependent half: e (29), v_o (34), v_r (33), a_r (42),
  a_o (43), ρ (36)–(37), the regressor products Y_r P̂_r and Y_rᵀρ_r (17) by a
  Christoffel-polarised Newton–Euler pass, Y_o (18), τ (44)–(45) and (46)–(47).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from coop_drake.arm_chain import JOINT_PRISMATIC, JOINT_REVOLUTE
from coop_drake.grasp import grasp_matrix_and_pinv_kernel, internal_force_kernel, wrenches_to_world_kernel
from coop_drake.input_checks import finite_vector
from coop_drake.load_regressor import load_regressor_kernel
from coop_drake.redundancy import cholesky_inverse_kernel
from coop_drake.rotation import (left_jacobian_inverse_apply_kernel, rotation_from_unit_quaternion_kernel,
                                 rotation_log_kernel)

__all__ = ["CompiledArmSet", "CompiledControlLaw", "SingularJacobianError", "all_finite", "quaternion_norm_if_finite"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


class SingularJacobianError(RuntimeError):
    """J_i J_iᵀ (or G Gᵀ) is not positive definite and no damping is configured."""


# --------------------------------------------------------------------------------------
# Small dense algebra (6 x 6 and below).
# --------------------------------------------------------------------------------------
@_jit
def _min_eigenpair(A):
    """Smallest eigenvalue and a unit eigenvector of a symmetric A."""
    ev, V = _jacobi_eigen(A)
    best = 0
    for i in range(1, ev.shape[0]):
        if ev[i] < ev[best]:
            best = i
    return ev[best], V[:, best].copy()


@_jit
def _jacobi_eigen(A):
    """Eigenvalues (unsorted) and unit eigenvectors (columns) of a symmetric A, by
    cyclic Jacobi rotations to full precision."""
    n = A.shape[0]
    a = A.copy()
    V = np.eye(n)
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


@_jit
def _gain_times(diag, MT, y, scale, out):
    """out += scale · M y for a gain matrix M given as its diagonal ``diag`` (when M is
    diagonal, the usual case) or else as MT = Mᵀ (row-major, ``diag`` empty): the
    inner loop then runs along a row of MT, so it vectorises without reassociating."""
    if diag.shape[0] > 0:
        for a in range(diag.shape[0]):
            out[a] += diag[a] * (scale * y[a])
        return
    for c in range(MT.shape[0]):
        yc = scale * y[c]
        for a in range(MT.shape[1]):
            out[a] += MT[c, a] * yc


@_jit
def _cross_into(a0, a1, a2, b0, b1, b2, out, o):
    out[o] = a1 * b2 - a2 * b1
    out[o + 1] = a2 * b0 - a0 * b2
    out[o + 2] = a0 * b1 - a1 * b0


@_jit
def _motion_cross(V, m, out):
    """out = V × m for angular-first spatial motion vectors (crm)."""
    w0, w1, w2, v0, v1, v2 = V[0], V[1], V[2], V[3], V[4], V[5]
    m0, m1, m2, m3, m4, m5 = m[0], m[1], m[2], m[3], m[4], m[5]
    out[0] = w1 * m2 - w2 * m1
    out[1] = w2 * m0 - w0 * m2
    out[2] = w0 * m1 - w1 * m0
    out[3] = w1 * m5 - w2 * m4 + v1 * m2 - v2 * m1
    out[4] = w2 * m3 - w0 * m5 + v2 * m0 - v0 * m2
    out[5] = w0 * m4 - w1 * m3 + v0 * m1 - v1 * m0


@_jit
def _to_body(R, p, V, out):
    """Body-frame motion vector X⁻¹V: ω_B = Rᵀω, v_B = Rᵀ(v_O + ω × p)."""
    w0, w1, w2 = V[0], V[1], V[2]
    u0 = V[3] + w1 * p[2] - w2 * p[1]
    u1 = V[4] + w2 * p[0] - w0 * p[2]
    u2 = V[5] + w0 * p[1] - w1 * p[0]
    for i in range(3):
        out[i] = R[0, i] * w0 + R[1, i] * w1 + R[2, i] * w2
        out[3 + i] = R[0, i] * u0 + R[1, i] * u1 + R[2, i] * u2


@_jit
def _inertia_times(pi, o, z, out):
    """out = I(π) z, the body-frame spatial inertia with parameters π[o:o+10]
    ([m, h, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]) times an angular-first motion vector."""
    m = pi[o]
    h0, h1, h2 = pi[o + 1], pi[o + 2], pi[o + 3]
    Ixx, Iyy, Izz, Ixy, Ixz, Iyz = pi[o + 4], pi[o + 5], pi[o + 6], pi[o + 7], pi[o + 8], pi[o + 9]
    zw0, zw1, zw2, zv0, zv1, zv2 = z[0], z[1], z[2], z[3], z[4], z[5]
    out[0] = Ixx * zw0 + Ixy * zw1 + Ixz * zw2 + h1 * zv2 - h2 * zv1
    out[1] = Ixy * zw0 + Iyy * zw1 + Iyz * zw2 + h2 * zv0 - h0 * zv2
    out[2] = Ixz * zw0 + Iyz * zw1 + Izz * zw2 + h0 * zv1 - h1 * zv0
    out[3] = m * zv0 - (h1 * zw2 - h2 * zw1)
    out[4] = m * zv1 - (h2 * zw0 - h0 * zw2)
    out[5] = m * zv2 - (h0 * zw1 - h1 * zw0)


@_jit
def _add_force_cross(V, f, scale, out):
    """out += scale · (V ×* f) (crf, angular first: [ω × n + v × f; ω × f])."""
    w0, w1, w2, v0, v1, v2 = V[0], V[1], V[2], V[3], V[4], V[5]
    n0, n1, n2, f0, f1, f2 = f[0], f[1], f[2], f[3], f[4], f[5]
    out[0] += scale * (w1 * n2 - w2 * n1 + v1 * f2 - v2 * f1)
    out[1] += scale * (w2 * n0 - w0 * n2 + v2 * f0 - v0 * f2)
    out[2] += scale * (w0 * n1 - w1 * n0 + v0 * f1 - v1 * f0)
    out[3] += scale * (w1 * f2 - w2 * f1)
    out[4] += scale * (w2 * f0 - w0 * f2)
    out[5] += scale * (w0 * f1 - w1 * f0)


@_jit
def _add_bilinear_coefficients(x, z, scale, out, o):
    """out[o:o+10] += scale · φ(x, z), where x·I(π)z = φ(x, z)·π (φ symmetric)."""
    xw0, xw1, xw2, xv0, xv1, xv2 = x[0], x[1], x[2], x[3], x[4], x[5]
    zw0, zw1, zw2, zv0, zv1, zv2 = z[0], z[1], z[2], z[3], z[4], z[5]
    out[o] += scale * (xv0 * zv0 + xv1 * zv1 + xv2 * zv2)
    # h · (z_v × x_w + x_v × z_w)
    out[o + 1] += scale * (zv1 * xw2 - zv2 * xw1 + xv1 * zw2 - xv2 * zw1)
    out[o + 2] += scale * (zv2 * xw0 - zv0 * xw2 + xv2 * zw0 - xv0 * zw2)
    out[o + 3] += scale * (zv0 * xw1 - zv1 * xw0 + xv0 * zw1 - xv1 * zw0)
    out[o + 4] += scale * (xw0 * zw0)
    out[o + 5] += scale * (xw1 * zw1)
    out[o + 6] += scale * (xw2 * zw2)
    out[o + 7] += scale * (xw0 * zw1 + xw1 * zw0)
    out[o + 8] += scale * (xw0 * zw2 + xw2 * zw0)
    out[o + 9] += scale * (xw1 * zw2 + xw2 * zw1)


# --------------------------------------------------------------------------------------
# The state-only half.
# --------------------------------------------------------------------------------------
@_jit
def _forward_kinematics(q, qd, nbody, parent, jtype, axis, X_PF, X_MC, qidx):
    """World poses R (k, B, 3, 3), p (k, B, 3) of every body; S, dS/dt and body
    velocities V (k, B, 6), angular-first world-origin Pluecker coordinates."""
    k, B = parent.shape
    R = np.zeros((k, B, 3, 3))
    p = np.zeros((k, B, 3))
    S = np.zeros((k, B, 6))
    Sdot = np.zeros((k, B, 6))
    V = np.zeros((k, B, 6))
    _fill_forward_kinematics(q, qd, nbody, parent, jtype, axis, X_PF, X_MC, qidx, R, p, S, Sdot, V)
    return R, p, S, Sdot, V


@_jit
def _fill_forward_kinematics(q, qd, nbody, parent, jtype, axis, X_PF, X_MC, qidx, R, p, S, Sdot, V):
    """:func:`_forward_kinematics` into zeroed arrays."""
    k = parent.shape[0]
    RF = np.empty((3, 3))
    RM = np.empty((3, 3))
    pF = np.empty(3)
    pM = np.empty(3)
    for i in range(k):
        for b in range(nbody[i]):
            par = parent[i, b]
            # X_WF = X_WP X_PF (for a base body, X_PF is already X_WF).
            for r in range(3):
                for c in range(3):
                    if par < 0:
                        RF[r, c] = X_PF[i, b, r, c]
                    else:
                        RF[r, c] = R[i, par, r, 0] * X_PF[i, b, 0, c] + R[i, par, r, 1] * X_PF[i, b, 1, c] \
                            + R[i, par, r, 2] * X_PF[i, b, 2, c]
                if par < 0:
                    pF[r] = X_PF[i, b, r, 3]
                else:
                    pF[r] = R[i, par, r, 0] * X_PF[i, b, 0, 3] + R[i, par, r, 1] * X_PF[i, b, 1, 3] \
                        + R[i, par, r, 2] * X_PF[i, b, 2, 3] + p[i, par, r]
            a0, a1, a2 = axis[i, b, 0], axis[i, b, 1], axis[i, b, 2]
            jt = qidx[i, b]
            qj = q[jt] if jt >= 0 else 0.0
            # X_WM = X_WF X_FM(q): Rodrigues for a revolute joint, a shift for a prismatic one.
            if jtype[i, b] == JOINT_REVOLUTE:
                # R_WM = R_WF (I + sin q [a]× + (1 − cos q)[a]×²); the joint origin stays put.
                sq, cq = math.sin(qj), math.cos(qj)
                vq = 1.0 - cq
                for r in range(3):
                    x0, x1, x2 = RF[r, 0], RF[r, 1], RF[r, 2]
                    ka0 = x1 * a2 - x2 * a1  # row r of R_WF [a]×
                    ka1 = x2 * a0 - x0 * a2
                    ka2 = x0 * a1 - x1 * a0
                    kk0 = ka1 * a2 - ka2 * a1  # row r of R_WF [a]×²
                    kk1 = ka2 * a0 - ka0 * a2
                    kk2 = ka0 * a1 - ka1 * a0
                    RM[r, 0] = x0 + sq * ka0 + vq * kk0
                    RM[r, 1] = x1 + sq * ka1 + vq * kk1
                    RM[r, 2] = x2 + sq * ka2 + vq * kk2
                    pM[r] = pF[r]
            else:
                d = qj if jtype[i, b] == JOINT_PRISMATIC else 0.0
                for r in range(3):
                    for c in range(3):
                        RM[r, c] = RF[r, c]
                    pM[r] = pF[r] + d * (RF[r, 0] * a0 + RF[r, 1] * a1 + RF[r, 2] * a2)
            # X_WB = X_WM X_MC.
            for r in range(3):
                for c in range(3):
                    R[i, b, r, c] = RM[r, 0] * X_MC[i, b, 0, c] + RM[r, 1] * X_MC[i, b, 1, c] \
                        + RM[r, 2] * X_MC[i, b, 2, c]
                p[i, b, r] = RM[r, 0] * X_MC[i, b, 0, 3] + RM[r, 1] * X_MC[i, b, 1, 3] \
                    + RM[r, 2] * X_MC[i, b, 2, 3] + pM[r]
            # Motion subspace S_j (world origin): [a; p_M × a] revolute, [0; a] prismatic.
            aw0 = RF[0, 0] * a0 + RF[0, 1] * a1 + RF[0, 2] * a2
            aw1 = RF[1, 0] * a0 + RF[1, 1] * a1 + RF[1, 2] * a2
            aw2 = RF[2, 0] * a0 + RF[2, 1] * a1 + RF[2, 2] * a2
            if jtype[i, b] == JOINT_REVOLUTE:
                S[i, b, 0], S[i, b, 1], S[i, b, 2] = aw0, aw1, aw2
                _cross_into(pM[0], pM[1], pM[2], aw0, aw1, aw2, S[i, b], 3)
            elif jtype[i, b] == JOINT_PRISMATIC:
                S[i, b, 3], S[i, b, 4], S[i, b, 5] = aw0, aw1, aw2
            # V_b = V_parent + S_b q̇_b;  dS_b/dt = V_b × S_b.
            u = qd[jt] if jt >= 0 else 0.0
            for c in range(6):
                V[i, b, c] = (V[i, par, c] if par >= 0 else 0.0) + S[i, b, c] * u
            _motion_cross(V[i, b], S[i, b], Sdot[i, b])


MEASUREMENT_FIELDS = ("R_load_arms", "p_load_arms", "xdot", "r", "J", "J_pinv", "J_pinv_dot", "null_velocity",
                      "null_velocity_dot", "null_space_residual", "G", "G_pinv", "JJt", "damping",
                      "R_bodies", "p_bodies", "S", "Sdot", "V")
"""The views of :func:`_measurement_views`, in order (see ArmMeasurement for their meaning;
R_bodies, p_bodies, S, Sdot, V are the kinematics of :func:`_forward_kinematics`)."""


def _measurement_size(k: int, m: int, B: int) -> int:
    return 9 * k + 3 * k + 6 + 3 * k + 3 * 6 * k * m + 2 * k * m + k + 3 * 36 * k + k + 12 * k * B + 18 * k * B


@_jit
def _measurement_views(buf, k, m, B):
    """The arrays of one measurement as views of its flat buffer (MEASUREMENT_FIELDS)."""
    o = 0
    R_load = buf[o:o + 9 * k].reshape((k, 3, 3))
    o += 9 * k
    p_load = buf[o:o + 3 * k].reshape((k, 3))
    o += 3 * k
    xdot = buf[o:o + 6]
    o += 6
    r = buf[o:o + 3 * k].reshape((k, 3))
    o += 3 * k
    J = buf[o:o + 6 * k * m].reshape((k, 6, m))
    o += 6 * k * m
    J_pinv = buf[o:o + 6 * k * m].reshape((k, m, 6))
    o += 6 * k * m
    J_pinv_dot = buf[o:o + 6 * k * m].reshape((k, m, 6))
    o += 6 * k * m
    null_velocity = buf[o:o + k * m].reshape((k, m))
    o += k * m
    null_velocity_dot = buf[o:o + k * m].reshape((k, m))
    o += k * m
    residual = buf[o:o + k]
    o += k
    G = buf[o:o + 36 * k].reshape((6, 6 * k))
    o += 36 * k
    G_pinv = buf[o:o + 36 * k].reshape((6 * k, 6))
    o += 36 * k
    A = buf[o:o + 36 * k].reshape((k, 6, 6))
    o += 36 * k
    damping = buf[o:o + k]
    o += k
    R = buf[o:o + 9 * k * B].reshape((k, B, 3, 3))
    o += 9 * k * B
    p = buf[o:o + 3 * k * B].reshape((k, B, 3))
    o += 3 * k * B
    S = buf[o:o + 6 * k * B].reshape((k, B, 6))
    o += 6 * k * B
    Sdot = buf[o:o + 6 * k * B].reshape((k, B, 6))
    o += 6 * k * B
    V = buf[o:o + 6 * k * B].reshape((k, B, 6))
    return (R_load, p_load, xdot, r, J, J_pinv, J_pinv_dot, null_velocity, null_velocity_dot, residual, G, G_pinv,
            A, damping, R, p, S, Sdot, V)


@_jit
def _measure_kernel(q, qd, nbody, parent, jtype, axis, X_PF, X_MC, qidx, qoff, dofs, tool,
                    p_tool_load, R_tool_load, q_c, M_h, mu, s0, max_damping, buf):
    """Fills the zeroed measurement buffer ``buf``; returns 0, i + 1 if J_i J_iᵀ cannot
    be inverted (no damping configured), or -1 if G Gᵀ cannot (non-finite input)."""
    k = nbody.shape[0]
    m = M_h.shape[1]
    B = parent.shape[1]
    (R_load, p_load, xdot, r, J, J_pinv, J_pinv_dot, null_velocity, null_velocity_dot, residual, G, G_pinv,
     A, damping, R, p, S, Sdot, V) = _measurement_views(buf, k, m, B)
    _fill_forward_kinematics(q, qd, nbody, parent, jtype, axis, X_PF, X_MC, qidx, R, p, S, Sdot, V)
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
    # (coop_drake.redundancy.singularity_robust_pinv_and_dot).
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
            ev, u = _min_eigenpair(A[i])
            if ev < s0:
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
def _internal_force_kernel(buf, k, m, B, F_e, F_Id_load):
    """F_I = F_e − G⁺(G F_e) (eq. 16) and e_f = F_I − F_I,d (F_I,d rotated from the load
    frame by arm 1's R_load), both (6k,)."""
    views = _measurement_views(buf, k, m, B)
    R_load, G, G_pinv = views[0][0], views[10], views[11]
    F_Id = np.empty(6 * k)
    wrenches_to_world_kernel(R_load, F_Id_load, F_Id)
    F_o = np.empty(6)
    F_I = np.empty(6 * k)
    e_f = np.empty(6 * k)
    internal_force_kernel(G, G_pinv, F_e, F_Id, F_o, F_I, e_f)
    return F_I, e_f


@_jit
def _diagnostics_kernel(buf, k, m, B):
    """[‖P_Ji ∇H_i‖ (k), cond(J_i) (k), damping (k), load pose disagreement (2)] of one
    measurement (see ArmMeasurement.jacobian_condition and
    coop_drake.adaptive_law.load_pose_disagreement)."""
    views = _measurement_views(buf, k, m, B)
    R_load, p_load, residual, A, damping = views[0], views[1], views[9], views[12], views[13]
    out = np.empty(3 * k + 2)
    for i in range(k):
        out[i] = residual[i]
        ev, _ = _jacobi_eigen(A[i])
        lo, hi = ev.min(), ev.max()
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


# --------------------------------------------------------------------------------------
# The time-dependent half.
# --------------------------------------------------------------------------------------
@_jit
def _load_reference(R, p, xdot, desired, gamma):
    """e (29), v_o (34) and v̇_o (see coop_drake.adaptive_law.load_reference)."""
    d = desired
    Rd = np.empty((3, 3))
    rotation_from_unit_quaternion_kernel(d[3], d[4], d[5], d[6], Rd)
    E = np.empty((3, 3))  # E = R R_dᵀ
    for i in range(3):
        for j in range(3):
            E[i, j] = R[i, 0] * Rd[j, 0] + R[i, 1] * Rd[j, 1] + R[i, 2] * Rd[j, 2]
    phi0, phi1, phi2 = rotation_log_kernel(E)
    Ewd = np.empty(3)
    Eal = np.empty(3)
    for i in range(3):
        Ewd[i] = E[i, 0] * d[10] + E[i, 1] * d[11] + E[i, 2] * d[12]
        Eal[i] = E[i, 0] * d[16] + E[i, 1] * d[17] + E[i, 2] * d[18]
    v0, v1, v2, w0, w1, w2 = xdot[0], xdot[1], xdot[2], xdot[3], xdot[4], xdot[5]
    pd0, pd1, pd2 = left_jacobian_inverse_apply_kernel(phi0, phi1, phi2, w0 - Ewd[0], w1 - Ewd[1], w2 - Ewd[2])
    g = gamma
    e = np.empty(6)
    v_o = np.empty(6)
    v_o_dot = np.empty(6)
    e[3], e[4], e[5] = phi0, phi1, phi2
    for i in range(3):
        e[i] = p[i] - d[i]
        v_o[i] = d[7 + i] - g * e[i]
        v_o_dot[i] = d[13 + i] - g * (xdot[i] - d[7 + i])
    v_o[3], v_o[4], v_o[5] = Ewd[0] - g * phi0, Ewd[1] - g * phi1, Ewd[2] - g * phi2
    v_o_dot[3] = w1 * Ewd[2] - w2 * Ewd[1] + Eal[0] - g * pd0
    v_o_dot[4] = w2 * Ewd[0] - w0 * Ewd[2] + Eal[1] - g * pd1
    v_o_dot[5] = w0 * Ewd[1] - w1 * Ewd[0] + Eal[2] - g * pd2
    return e, v_o, v_o_dot


@_jit
def _regressor_products(nbody, parent, qidx, pofs, R, p, S, Sdot, V, qd, v, a, P_hat, s, gravity):
    """Y_r(q, q̇, v, a) P̂ and Y_r(q, q̇, v, a)ᵀ s without forming Y_r (eq. 17).

    The Christoffel-polarised Newton–Euler pass of :mod:`coop_drake.arm_chain`, with
    the two velocity fields V^u (from u = q̇, given as V) and V^w (from w = v):
    A_b = Σ_{j≤b} [S_j a_j + ½(Ṡ_j w_j + (V^w_j × S_j) u_j)] + [0; −g],
    f_b = I_b A_b + ½[V^u_b ×* I_b V^w_b + V^w_b ×* I_b V^u_b], τ_j = S_jᵀ Σ_{b≥j} f_b.
    Since y·(U ×* g) = −(U × y)·g and x·I(π)z = φ(x, z)·π, in body coordinates
    y·f_b = [φ(y, A) − ½φ(U × y, W) − ½φ(W × y, U)]·π_b: the block of Y_rᵀ s for
    body b, with y = J_b s its velocity under the joint rates s.
    """
    k, B = parent.shape
    tau = np.zeros(v.shape[0])
    yts = np.zeros(P_hat.shape[0])
    Vw = np.zeros((B, 6))
    Vs = np.zeros((B, 6))
    Acc = np.zeros((B, 6))
    F = np.zeros((B, 6))
    tmp = np.empty(6)
    U = np.empty(6)
    W = np.empty(6)
    Ab = np.empty(6)
    Y = np.empty(6)
    f = np.empty(6)
    IW = np.empty(6)
    IU = np.empty(6)
    for i in range(k):
        nb = nbody[i]
        for b in range(nb):
            par = parent[i, b]
            jt = qidx[i, b]
            ub = qd[jt] if jt >= 0 else 0.0
            wb = v[jt] if jt >= 0 else 0.0
            ab = a[jt] if jt >= 0 else 0.0
            sb = s[jt] if jt >= 0 else 0.0
            Sb = S[i, b]
            for c in range(6):
                Vw[b, c] = (Vw[par, c] if par >= 0 else 0.0) + Sb[c] * wb
                Vs[b, c] = (Vs[par, c] if par >= 0 else 0.0) + Sb[c] * sb
            _motion_cross(Vw[b], Sb, tmp)  # V^w_b × S_b
            for c in range(6):
                if par >= 0:
                    base = Acc[par, c]
                else:
                    base = -gravity[c - 3] if c >= 3 else 0.0
                Acc[b, c] = base + Sb[c] * ab + 0.5 * (Sdot[i, b, c] * wb + tmp[c] * ub)
            Rb = R[i, b]
            pb = p[i, b]
            _to_body(Rb, pb, V[i, b], U)
            _to_body(Rb, pb, Vw[b], W)
            _to_body(Rb, pb, Acc[b], Ab)
            _to_body(Rb, pb, Vs[b], Y)
            o = pofs[i] + 10 * b
            _inertia_times(P_hat, o, Ab, f)
            _inertia_times(P_hat, o, W, IW)
            _inertia_times(P_hat, o, U, IU)
            _add_force_cross(U, IW, 0.5, f)
            _add_force_cross(W, IU, 0.5, f)
            # world-origin force: [R n + p × R f; R f]
            for c in range(3):
                F[b, 3 + c] = Rb[c, 0] * f[3] + Rb[c, 1] * f[4] + Rb[c, 2] * f[5]
            _cross_into(pb[0], pb[1], pb[2], F[b, 3], F[b, 4], F[b, 5], F[b], 0)
            for c in range(3):
                F[b, c] += Rb[c, 0] * f[0] + Rb[c, 1] * f[1] + Rb[c, 2] * f[2]
            # Y_rᵀ s, block of body b.
            _add_bilinear_coefficients(Y, Ab, 1.0, yts, o)
            _motion_cross(U, Y, tmp)
            _add_bilinear_coefficients(tmp, W, -0.5, yts, o)
            _motion_cross(W, Y, tmp)
            _add_bilinear_coefficients(tmp, U, -0.5, yts, o)
        for b in range(nb - 1, -1, -1):  # children come after their parents
            jt = qidx[i, b]
            if jt >= 0:
                x = 0.0
                for c in range(6):
                    x += S[i, b, c] * F[b, c]
                tau[jt] = x
            par = parent[i, b]
            if par >= 0:
                for c in range(6):
                    F[par, c] += F[b, c]
    return tau, yts


LAW_FIELDS = ("tau", "P_r_dot", "P_o_dot", "e", "v_o", "a_o", "v_r", "a_r", "s_r", "s_o")
"""The views of :func:`_law_views`, in order (see ControlLawOutput)."""


def _law_sizes(n: int, s_r: int) -> tuple:
    return (n, s_r, 7, 6, 6, 6, n, n, n, 6)


@_jit
def _law_views(out, n, s_r):
    """The arrays of one law evaluation as views of its flat buffer (LAW_FIELDS)."""
    tau = out[0:n]
    o = n
    P_r_dot = out[o:o + s_r]
    o += s_r
    P_o_dot = out[o:o + 7]
    o += 7
    e = out[o:o + 6]
    v_o = out[o + 6:o + 12]
    a_o = out[o + 12:o + 18]
    o += 18
    v_r = out[o:o + n]
    a_r = out[o + n:o + 2 * n]
    s_r = out[o + 2 * n:o + 3 * n]
    s_o = out[o + 3 * n:o + 3 * n + 6]
    return tau, P_r_dot, P_o_dot, e, v_o, a_o, v_r, a_r, s_r, s_o


@_jit
def _law_kernel(nbody, parent, qidx, pofs, qoff, dofs, gravity, meas, m, qd, w, lam, desired, P_r, P_o,
                int_e_f, gamma, K_r, adaptation_r, adaptation_o, K_o, K_f, F_Id_load, out):
    """Fills ``out`` (see :func:`_law_views`) from the measurement buffer ``meas``."""
    k, B = parent.shape
    n = qd.shape[0]
    (R_load_arms, p_load_arms, xdot, r, J, J_pinv, J_pinv_dot, null_velocity, null_velocity_dot, _res, _G,
     G_pinv, _A, _damping, R, p, S, Sdot, V) = _measurement_views(meas, k, m, B)
    R_load = R_load_arms[0]
    p_load = p_load_arms[0]
    tau, P_r_dot, P_o_dot, e_out, v_o_out, a_o_out, v_r, a_r, s_r, s_o = _law_views(out, n, P_r.shape[0])
    e, v_o, v_o_dot = _load_reference(R_load, p_load, xdot, desired, gamma)
    # eq. (33): v_r = J⁺ v_o + μ P_J ∇H, and its exact derivative.
    v_r_dot = np.empty(n)
    for i in range(k):
        for j in range(dofs[i]):
            x = null_velocity[i, j]
            y = null_velocity_dot[i, j]
            for c in range(6):
                x += J_pinv[i, j, c] * v_o[c]
                y += J_pinv_dot[i, j, c] * v_o[c] + J_pinv[i, j, c] * v_o_dot[c]
            v_r[qoff[i] + j] = x
            v_r_dot[qoff[i] + j] = y
    rho_r = np.empty(n)
    for j in range(n):
        s_r[j] = qd[j] - v_r[j]
        a_r[j] = v_r_dot[j] - lam * s_r[j]  # eq. (42): v̇_r + λ(v_r − q̇)
        rho_r[j] = w * s_r[j]  # eq. (36)
    a_o = np.empty(6)
    rho_o = np.empty(6)
    for j in range(6):
        s_o[j] = xdot[j] - v_o[j]
        a_o[j] = v_o_dot[j] - lam * s_o[j]  # eq. (43)
        rho_o[j] = w * s_o[j]  # eq. (37)
        e_out[j] = e[j]
        v_o_out[j] = v_o[j]
        a_o_out[j] = a_o[j]
    Y_r_P, Y_r_T_rho = _regressor_products(
        nbody, parent, qidx, pofs, R, p, S, Sdot, V, qd, v_r, a_r, P_r, rho_r, gravity)  # eqs. (17), (19)
    Y_o = load_regressor_kernel(R_load, xdot[3:], v_o, a_o, gravity)  # eq. (18)
    # eq. (44): J_eᵀ[G⁺(Y_oP̂_o − K_o s_o) + τ_f], τ_f = F_I,d − K_f ∫e_f (45), F_I,d carried
    # from the load frame; J_eiᵀF = J_iᵀ[f; η + r_i × f] (the wrench shifted to the load COM).
    Fo = np.empty(6)
    for a in range(6):
        x = 0.0
        for c in range(7):
            x += Y_o[a, c] * P_o[c]
        for c in range(6):
            x -= K_o[a, c] * s_o[c]
        Fo[a] = x
    tau[:] = Y_r_P
    F_Id = np.empty(6 * k)
    wrenches_to_world_kernel(R_load, F_Id_load, F_Id)
    Fi = np.empty(6)
    for i in range(k):
        for a in range(6):
            x = 0.0
            for c in range(6):
                x += G_pinv[6 * i + a, c] * Fo[c]
            Fi[a] = x + F_Id[6 * i + a] - K_f[6 * i + a] * int_e_f[6 * i + a]
        f0, f1, f2 = Fi[0], Fi[1], Fi[2]
        Fi[3] += r[i, 1] * f2 - r[i, 2] * f1
        Fi[4] += r[i, 2] * f0 - r[i, 0] * f2
        Fi[5] += r[i, 0] * f1 - r[i, 1] * f0
        for j in range(dofs[i]):
            x = 0.0
            for a in range(6):
                x += J[i, a, j] * Fi[a]
            tau[qoff[i] + j] += x
    _gain_times(K_r[0], K_r[1], s_r, -1.0, tau)
    P_r_dot[:] = 0.0
    _gain_times(adaptation_r[0], adaptation_r[1], Y_r_T_rho, -w, P_r_dot)  # eq. (46)
    yo = np.zeros(7)
    for c in range(7):
        for a in range(6):
            yo[c] += Y_o[a, c] * rho_o[a]
    P_o_dot[:] = 0.0
    _gain_times(adaptation_o[0], adaptation_o[1], yo, -w, P_o_dot)  # eq. (47)
    return out


# --------------------------------------------------------------------------------------
# The Python face.
# --------------------------------------------------------------------------------------
class CompiledArmSet:
    """The static description of k arms as flat arrays for the kernels, with the
    compiled kinematics and regressor products (the fast twin of
    :class:`coop_drake.arm_chain.ArmSet`; same stacking of joints and parameters).

    Args:
        arm_set: the :class:`coop_drake.arm_chain.ArmSet` to compile.
    """

    def __init__(self, arm_set):
        chains = arm_set.chains
        k = len(chains)
        B = max(c.b for c in chains)
        self.arm_set = arm_set
        self.k, self.n, self.n_params = k, arm_set.n, arm_set.n_params
        self.nbody = np.array([c.b for c in chains], dtype=np.int64)
        self.parent = np.full((k, B), -1, dtype=np.int64)
        self.jtype = np.zeros((k, B), dtype=np.int64)
        self.axis = np.zeros((k, B, 3))
        self.X_PF = np.zeros((k, B, 4, 4))
        self.X_MC = np.zeros((k, B, 4, 4))
        self.qidx = np.full((k, B), -1, dtype=np.int64)  # stacked joint index of each body's joint
        self.qoff = np.array([sl.start for sl in arm_set.dof_slices], dtype=np.int64)
        self.dofs = np.array([c.n for c in chains], dtype=np.int64)
        self.tool = np.array([c.tool for c in chains], dtype=np.int64)
        self.pofs = np.array([sl.start for sl in arm_set.param_slices], dtype=np.int64)
        for i, c in enumerate(chains):
            b = c.b
            self.parent[i, :b] = c.parent
            self.jtype[i, :b] = c.joint_type
            self.axis[i, :b] = c.axis
            self.X_PF[i, :b] = c.X_PF
            self.X_MC[i, :b] = np.linalg.inv(c.X_CM)
            self.qidx[i, :b] = np.where(c.q_index >= 0, c.q_index + self.qoff[i], -1)
        self.gravity = np.asarray(arm_set.gravity, dtype=float).copy()

    def kinematics(self, q, qdot):
        """(R, p, S, dS/dt, V) of every body at (q, q̇): world poses (k, B, 3, 3), (k, B, 3);
        joint motion subspaces, their rates and body velocities (k, B, 6), angular first,
        world-origin Pluecker coordinates."""
        q = _vector("q", q, self.n)
        qdot = _vector("qdot", qdot, self.n)
        return _forward_kinematics(q, qdot, self.nbody, self.parent, self.jtype, self.axis, self.X_PF, self.X_MC,
                                   self.qidx)

    def dynamics_products(self, q, qdot, v, a, P_hat, s, kinematics=None):
        """(Y_r P̂, Y_rᵀ s) with Y_r = Y_r(q, q̇, v, a) of eq. (17), the Christoffel form
        (as :meth:`coop_drake.arm_chain.ArmSetState.dynamics_products`).

        Args:
            q, qdot, v, a, s: (n,) stacked; P_hat: (Σ 10 b_i,).
            kinematics: :meth:`kinematics` at (q, q̇), if already at hand.
        """
        R, p, S, Sdot, V = self.kinematics(q, qdot) if kinematics is None else kinematics
        return _regressor_products(
            self.nbody, self.parent, self.qidx, self.pofs, R, p, S, Sdot, V, _vector("qdot", qdot, self.n),
            _vector("v", v, self.n), _vector("a", a, self.n), _vector("P_hat", P_hat, self.n_params),
            _vector("s", s, self.n), self.gravity)


class CompiledControlLaw:
    """The two halves of the control law for one arm set, compiled.

    Drop-in for :func:`coop_drake.adaptive_law.measure_arms`,
    :func:`coop_drake.adaptive_law.evaluate_control_law` and
    :func:`coop_drake.adaptive_law.internal_force_error` (the interface of
    :class:`coop_drake.adaptive_law.NumpyControlLaw`): its results carry the same
    attributes as :class:`~coop_drake.adaptive_law.ArmMeasurement` and
    :class:`~coop_drake.adaptive_law.ControlLawOutput`, each held in one flat
    buffer (returning two arrays instead of thirty saves more than the kernels cost).

    Args:
        arm_set: the :class:`coop_drake.arm_chain.ArmSet` of the k arms.
        layout: their :class:`coop_drake.adaptive_law.ArmLayout` (with M_h of eq. 88).
        p_tool_load, R_tool_load: (k, 3), (k, 3, 3) load COM and orientation in each tool frame.
        gains: the validated :class:`coop_drake.controller_gains.ControllerGains`.
    """

    def __init__(self, arm_set, layout, p_tool_load, R_tool_load, gains):
        self.arms = A = CompiledArmSet(arm_set)
        k = A.k
        self.k, self.n, self.m = k, A.n, layout.m
        if layout.k != k or layout.n != A.n:
            raise ValueError("layout and arm set describe different arms")
        self.p_tool_load = np.ascontiguousarray(p_tool_load, dtype=float)
        self.R_tool_load = np.ascontiguousarray(R_tool_load, dtype=float)
        if self.p_tool_load.shape != (k, 3) or self.R_tool_load.shape != (k, 3, 3):
            raise ValueError(f"p_tool_load must be ({k}, 3) and R_tool_load ({k}, 3, 3)")
        self.gains = gains
        self.q_c = np.ascontiguousarray(gains.q_c, dtype=float)
        self.M_h = np.ascontiguousarray(layout.M_h)
        self.mu = np.ascontiguousarray(gains.mu, dtype=float)
        self.s0 = float(gains.singularity_threshold) ** 2
        self.max_damping = float(gains.singularity_damping)
        self._K_r = _gain_operand(gains.K_r)
        self._adaptation_r = _gain_operand(gains.adaptation_r)
        self._adaptation_o = _gain_operand(gains.adaptation_o)
        self._K_o = np.ascontiguousarray(gains.K_o, dtype=float)
        self._gamma = float(gains.gamma)
        self._K_f = np.ascontiguousarray(gains.K_f, dtype=float)
        self._F_Id_load = np.ascontiguousarray(np.reshape(gains.internal_force_load, (k, 6)), dtype=float)
        self._B = A.parent.shape[1]
        self._measurement_size = _measurement_size(k, self.m, self._B)
        sizes = _law_sizes(A.n, A.n_params)
        ends = np.cumsum(sizes).tolist()
        self._law_size = ends[-1]
        self._law_slices = {name: slice(e - d, e) for name, d, e in zip(LAW_FIELDS, sizes, ends)}
        # [P̂_r rate; P̂_o rate] are adjacent: the state derivative without a copy.
        self._law_slices["parameter_rates"] = slice(ends[0], ends[2])

    def measure(self, q, qdot, *, validate: bool = True) -> "CompiledMeasurement":
        """The state-only half (see :func:`coop_drake.adaptive_law.measure_arms`).

        Args:
            q, qdot: (n,) stacked joint positions and velocities.
            validate: check sizes and finiteness (the controller passes False: its
                ports fix the sizes and it checks its inputs itself). Without
                validation, arrays of the wrong size or dtype are undefined behaviour.

        Raises:
            ValueError: wrong sizes or NaN/Inf in q, q̇.
            SingularJacobianError: J_i J_iᵀ singular with no damping configured.
        """
        A = self.arms
        if validate:
            q = _vector("q", q, self.n)
            qdot = _vector("qdot", qdot, self.n)
        buf = np.zeros(self._measurement_size)
        status = _measure_kernel(
            q, qdot, A.nbody, A.parent, A.jtype, A.axis, A.X_PF, A.X_MC, A.qidx, A.qoff, A.dofs, A.tool,
            self.p_tool_load, self.R_tool_load, self.q_c, self.M_h, self.mu, self.s0, self.max_damping, buf)
        if status > 0:
            raise SingularJacobianError(
                f"arm {status - 1}: J J^T is singular (the arm is at a singular posture, assumption A4) and "
                "no damping is configured; set the controller's singularity_threshold and singularity_damping"
            )
        if status < 0:  # G G^T >= k I for finite grasp offsets: only non-finite input gets here
            raise SingularJacobianError("G G^T is not positive definite: the grasp offsets r_i are not finite")
        return CompiledMeasurement(buf, qdot, self.k, self.m, self._B)

    def evaluate(self, meas: "CompiledMeasurement", t: float, desired, P_r, P_o, int_e_f, *,
                 validate: bool = True) -> "CompiledLawOutput":
        """The time-dependent half (see :func:`coop_drake.adaptive_law.evaluate_control_law`);
        ``validate`` as in :meth:`measure`."""
        A = self.arms
        g = self.gains
        w, lam = g.weighting.weight_and_rate(t)
        if validate:
            desired = _vector("desired", desired, 19)
            P_r = _vector("P_r", P_r, A.n_params)
            P_o = _vector("P_o", P_o, 7)
            int_e_f = _vector("int_e_f", int_e_f, 6 * self.k)
        out = np.empty(self._law_size)
        _law_kernel(
            A.nbody, A.parent, A.qidx, A.pofs, A.qoff, A.dofs, A.gravity, meas.buffer, self.m, meas.qdot,
            float(w), float(lam), desired, P_r, P_o, int_e_f, self._gamma, self._K_r, self._adaptation_r, self._adaptation_o,
            self._K_o, self._K_f, self._F_Id_load, out)
        return CompiledLawOutput(out, self._law_slices, w, lam)

    def internal_force_error(self, meas: "CompiledMeasurement", F_e, *, validate: bool = True):
        """F_I = (I − G⁺G)F_e (eq. 16) and e_f = F_I − F_I,d, both (6k,)
        (see :func:`coop_drake.adaptive_law.internal_force_error`); ``validate`` as in
        :meth:`measure`."""
        if validate:
            F_e = _vector("F_e", F_e, 6 * self.k)
        return _internal_force_kernel(meas.buffer, self.k, self.m, self._B, F_e, self._F_Id_load)


class CompiledMeasurement:
    """The state-only half of the law in one flat buffer (:func:`_measurement_views`).

    Has the attributes of :class:`coop_drake.adaptive_law.ArmMeasurement` (``J``,
    ``J_pinv``, ``G``, ``R_load``, ``jacobian_condition`` …); the views are made
    the first time one is asked for, since the compiled law reads the buffer itself.
    """

    __slots__ = ("buffer", "qdot", "_dims", "_views", "_diagnostics")

    def __init__(self, buffer: np.ndarray, qdot: np.ndarray, k: int, m: int, B: int):
        self.buffer = buffer
        self.qdot = qdot
        self._dims = (k, m, B)
        self._views = None
        self._diagnostics = None

    def _diagnostic(self, part: int) -> np.ndarray:
        d = self._diagnostics
        if d is None:
            d = self._diagnostics = _diagnostics_kernel(self.buffer, *self._dims)
        k = self._dims[0]
        return d[part * k: part * k + k] if part < 3 else d[3 * k:]

    @property
    def null_space_residual(self) -> np.ndarray:
        """(k,) ‖P_Ji ∇H_i‖ (Proposition 5)."""
        return self._diagnostic(0)

    @property
    def jacobian_condition(self) -> np.ndarray:
        """(k,) condition number of each J_i (large: near a singular posture)."""
        return self._diagnostic(1)

    @property
    def damping(self) -> np.ndarray:
        """(k,) damped-least-squares damping in use (0: plain J⁺)."""
        return self._diagnostic(2)

    @property
    def load_pose_disagreement(self) -> np.ndarray:
        """(2,) see :func:`coop_drake.adaptive_law.load_pose_disagreement`."""
        return self._diagnostic(3)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        views = self._views
        if views is None:
            views = self._views = dict(zip(MEASUREMENT_FIELDS, _measurement_views(self.buffer, *self._dims)))
            views["R_load"] = views["R_load_arms"][0]
            views["p_load"] = views["p_load_arms"][0]
        try:
            return views[name]
        except KeyError:
            raise AttributeError(f"CompiledMeasurement has no attribute {name!r}") from None


class CompiledLawOutput:
    """One evaluation of the compiled law in one flat buffer (:func:`_law_views`), with
    the attributes of :class:`coop_drake.adaptive_law.ControlLawOutput`."""

    __slots__ = ("buffer", "_slices", "w", "rate")

    def __init__(self, buffer: np.ndarray, slices: dict, w: float, rate: float):
        self.buffer = buffer
        self._slices = slices
        self.w = w
        self.rate = rate

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self.buffer[self._slices[name]]
        except KeyError:
            raise AttributeError(f"CompiledLawOutput has no attribute {name!r}") from None


def _gain_operand(M) -> tuple:
    """(diagonal, empty) for a diagonal gain matrix, (empty, Mᵀ) otherwise (see _gain_times)."""
    M = np.asarray(M, dtype=float)
    if np.array_equal(M, np.diag(np.diag(M))):
        return np.ascontiguousarray(np.diag(M)), np.zeros((0, 0))
    return np.zeros(0), np.ascontiguousarray(M.T)


def _vector(name: str, x, size: int) -> np.ndarray:
    """x as a contiguous float64 (size,) array with finite entries; otherwise the
    ValueError of :func:`coop_drake.input_checks.finite_vector`, naming ``name``."""
    if type(x) is np.ndarray and x.dtype == _F64 and x.shape == (size,) and x.flags.c_contiguous \
            and all_finite(x):
        return x
    return np.ascontiguousarray(finite_vector(name, x, size))


_F64 = np.dtype(np.float64)


@_jit
def quaternion_norm_if_finite(desired):
    """‖desired[3:7]‖ (the desired load quaternion), or NaN if any entry of the desired
    load state is NaN or infinite."""
    for v in desired:
        if not math.isfinite(v):
            return np.nan
    return math.sqrt(desired[3] ** 2 + desired[4] ** 2 + desired[5] ** 2 + desired[6] ** 2)


@_jit
def all_finite(x):
    """True if no entry of the float vector x is NaN or infinite (compiled: ~0.1 µs)."""
    for v in x:
        if not math.isfinite(v):
            return False
    return True
