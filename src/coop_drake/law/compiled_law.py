"""The control law of :mod:`coop_drake.law.reference_law`, compiled with numba.

Same equations, same inputs and outputs, as :func:`coop_drake.law.reference_law.measure_arms`
and :func:`coop_drake.law.reference_law.evaluate_control_law`; those numpy functions (and,
behind them, Drake's own dynamics and the AutoDiff regressor) are the exact
reference this module is tested against. Why compile: at this size (two 7-DOF arms,
6 x 7 Jacobians, 6 x 6 inverses) the numpy path is bound by per-call overhead
(about 200 calls of ~1 µs per evaluation); written as loops and compiled, one
evaluation takes a few µs. The control loop of a real arm runs at 1 kHz, so this is
what makes the controller usable beyond simulation (paper, Section 6).

Conventions follow :mod:`coop_drake.dynamics.arm_chain`: spatial vectors are angular first,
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
  Christoffel-polarised Newton–Euler pass (with the armature and friction columns
  a_r,j, v_r,j of the joints that have those parameters, see
  :mod:`coop_drake.dynamics.robot_parameters`), Y_o (18), τ (44)–(45) and (46)–(47).

Each fills one flat buffer whose layout, and the kernels' views of it, are generated
from :data:`coop_drake.law.layout.MEASUREMENT` and :data:`coop_drake.law.layout.LAW_OUTPUT`
(the desired load state's from :data:`coop_drake.law.layout.DESIRED_LOAD_STATE`). Numba
caches these kernels with the layouts compiled in; this module checks at import that the
cache matches the descriptions (see :mod:`coop_drake.numerics.buffer_layout`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from coop_drake.errors import SingularJacobianError
from coop_drake.dynamics.compiled_chain import (CompiledArmSet, _add_force_cross, _cross_into, _motion_cross,
                                                all_finite, checked_vector, fill_forward_kinematics,
                                                regressor_products)
from coop_drake.geometry.grasp import grasp_matrix_and_pinv_kernel, internal_force_kernel, wrenches_to_world_kernel
from coop_drake.dynamics.load_regressor import load_regressor_kernel
from coop_drake.numerics.dense import cholesky_inverse_kernel, jacobi_eigen, min_eigenpair
from coop_drake.numerics.kernel_cache import compile_kernels
from coop_drake.numerics.kernel_types import F1 as _F1, F2 as _F2, F3 as _F3, F4 as _F4, I1 as _I1, I2 as _I2, f8 as _f8, i8 as _i8
from coop_drake.geometry.rotation import (left_jacobian_inverse_apply_kernel, rotation_from_unit_quaternion_kernel,
                                 rotation_log_kernel)
from coop_drake.law.adaptation_modifications import adaptation_modifier
from coop_drake.law.layout import (ARM_1_LOAD_POSE, DESIRED_LOAD_STATE, DESIRED_LOAD_STATE_SIZE, LAW_OUTPUT,
                                   LOAD_PARAMETER_COUNT, MEASUREMENT, PARAMETER_RATE_FIELDS)

__all__ = ["CompiledArmSet", "CompiledControlLaw", "SingularJacobianError", "all_finite", "quaternion_norm_if_finite"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

# The kernels' views of their buffers, generated from the layouts (coop_drake.law.layout).
_measurement_views = MEASUREMENT.numba_views
_law_views = LAW_OUTPUT.numba_views
#: Where each part of the desired load state starts (compile-time constants: the few
#: entries the kernels read cost no views).
_X_D = DESIRED_LOAD_STATE.offsets_tuple()

#: The layouts the kernels read, as numba freezes them into its cache of this module.
_LAYOUT_FINGERPRINTS = (MEASUREMENT.fingerprint(), LAW_OUTPUT.fingerprint(), DESIRED_LOAD_STATE.fingerprint())


@_jit
def _cached_layout_fingerprints():
    """The fingerprints of the layouts this module's kernels were compiled with: a cached
    copy keeps the values of the time it was compiled, like the kernels' offsets."""
    return _LAYOUT_FINGERPRINTS


if _cached_layout_fingerprints() != _LAYOUT_FINGERPRINTS:
    raise ImportError(
        f"numba's cache of {__file__} was compiled for other data layouts than coop_drake.law.layout and "
        f"coop_drake.trajectories.load_state_layout describe now: delete the files compiled_law.*.nbi and "
        f"compiled_law.*.nbc in {_cached_layout_fingerprints.stats.cache_path} and import again")


# --------------------------------------------------------------------------------------
# Small dense algebra (6 x 6 and below).
# --------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------
# The state-only half.
# --------------------------------------------------------------------------------------


@_jit
def _measure_kernel(q, qd, nbody, parent, jtype, axis, X_PF, X_MC, qidx, qoff, dofs, tool,
                    p_tool_load, R_tool_load, q_c, M_h, mu, s0, max_damping, buf):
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
def _internal_force_kernel(buf, k, m, B, F_e, F_Id_load):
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
def _diagnostics_kernel(buf, k, m, B):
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


# --------------------------------------------------------------------------------------
# The time-dependent half.
# --------------------------------------------------------------------------------------
@_jit
def _load_reference(R, p, xdot, desired, gamma):
    """e (29), v_o (34) and v̇_o (see coop_drake.law.reference_law.load_reference)."""
    d = desired
    p_d, q_d, v_d, w_d, a_d, alpha_d = _X_D  # offsets of p_d, the quaternion, v_d, ω_d, a_d, α_d
    Rd = np.empty((3, 3))
    rotation_from_unit_quaternion_kernel(d[q_d], d[q_d + 1], d[q_d + 2], d[q_d + 3], Rd)
    E = np.empty((3, 3))  # E = R R_dᵀ
    for i in range(3):
        for j in range(3):
            E[i, j] = R[i, 0] * Rd[j, 0] + R[i, 1] * Rd[j, 1] + R[i, 2] * Rd[j, 2]
    phi0, phi1, phi2 = rotation_log_kernel(E)
    Ewd = np.empty(3)
    Eal = np.empty(3)
    for i in range(3):
        Ewd[i] = E[i, 0] * d[w_d] + E[i, 1] * d[w_d + 1] + E[i, 2] * d[w_d + 2]
        Eal[i] = E[i, 0] * d[alpha_d] + E[i, 1] * d[alpha_d + 1] + E[i, 2] * d[alpha_d + 2]
    v0, v1, v2, w0, w1, w2 = xdot[0], xdot[1], xdot[2], xdot[3], xdot[4], xdot[5]
    pd0, pd1, pd2 = left_jacobian_inverse_apply_kernel(phi0, phi1, phi2, w0 - Ewd[0], w1 - Ewd[1], w2 - Ewd[2])
    g = gamma
    e = np.empty(6)
    v_o = np.empty(6)
    v_o_dot = np.empty(6)
    e[3], e[4], e[5] = phi0, phi1, phi2
    for i in range(3):
        e[i] = p[i] - d[p_d + i]
        v_o[i] = d[v_d + i] - g * e[i]
        v_o_dot[i] = d[a_d + i] - g * (xdot[i] - d[v_d + i])
    v_o[3], v_o[4], v_o[5] = Ewd[0] - g * phi0, Ewd[1] - g * phi1, Ewd[2] - g * phi2
    v_o_dot[3] = w1 * Ewd[2] - w2 * Ewd[1] + Eal[0] - g * pd0
    v_o_dot[4] = w2 * Ewd[0] - w0 * Ewd[2] + Eal[1] - g * pd1
    v_o_dot[5] = w0 * Ewd[1] - w1 * Ewd[0] + Eal[2] - g * pd2
    return e, v_o, v_o_dot


@_jit
def _law_kernel(nbody, parent, qidx, pofs, joint_params, qoff, dofs, gravity, meas, m, qd, w, lam, desired, P_r,
                P_o, int_e_f, gamma, K_r, adaptation_r, adaptation_o, K_o, K_f, F_Id_load, out):
    """Fills ``out`` (layout LAW_OUTPUT) from the measurement buffer ``meas`` (layout MEASUREMENT)."""
    k, B = parent.shape
    n = qd.shape[0]
    views = _measurement_views(meas, k, m, B)
    R_load = views.R_load_arms[0]
    p_load = views.p_load_arms[0]
    xdot, r, J, J_pinv, J_pinv_dot = views.xdot, views.r, views.J, views.J_pinv, views.J_pinv_dot
    null_velocity, null_velocity_dot, G_pinv = views.null_velocity, views.null_velocity_dot, views.G_pinv
    R, p, S, Sdot, V = views.R_bodies, views.p_bodies, views.S, views.Sdot, views.V
    result = _law_views(out, n, P_r.shape[0])
    tau, P_r_dot, P_o_dot = result.tau, result.P_r_dot, result.P_o_dot
    e_out, v_o_out, a_o_out = result.e, result.v_o, result.a_o
    v_r, a_r, s_r, s_o, rho_r = result.v_r, result.a_r, result.s_r, result.s_o, result.rho_r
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
    Y_r_P, Y_r_T_rho = regressor_products(
        nbody, parent, qidx, pofs, joint_params, R, p, S, Sdot, V, qd, v_r, a_r, P_r, rho_r, gravity)  # eqs. (17), (19)
    Y_o = load_regressor_kernel(R_load, xdot[3:], v_o, a_o, gravity)  # eq. (18)
    # eq. (44): J_eᵀ[G⁺(Y_oP̂_o − K_o s_o) + τ_f], τ_f = F_I,d − K_f ∫e_f (45), F_I,d carried
    # from the load frame; J_eiᵀF = J_iᵀ[f; η + r_i × f] (the wrench shifted to the load COM).
    Fo = np.empty(6)
    for a in range(6):
        x = 0.0
        for c in range(LOAD_PARAMETER_COUNT):
            x += Y_o[a, c] * P_o[c]
        for c in range(6):
            x -= K_o[a, c] * s_o[c]
        Fo[a] = x
    for j in range(n):  # an element loop: an array-to-array slice assignment compiles numba's shape-mismatch message (~2 s)
        tau[j] = Y_r_P[j]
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
    yo = np.zeros(LOAD_PARAMETER_COUNT)
    for c in range(LOAD_PARAMETER_COUNT):
        for a in range(6):
            yo[c] += Y_o[a, c] * rho_o[a]
    P_o_dot[:] = 0.0
    _gain_times(adaptation_o[0], adaptation_o[1], yo, -w, P_o_dot)  # eq. (47)
    return out


# --------------------------------------------------------------------------------------
# The Python face.
# --------------------------------------------------------------------------------------


class CompiledControlLaw:
    """The two halves of the control law for one arm set, compiled.

    Drop-in for :func:`coop_drake.law.reference_law.measure_arms`,
    :func:`coop_drake.law.reference_law.evaluate_control_law` and
    :func:`coop_drake.law.reference_law.internal_force_error` (the interface of
    :class:`coop_drake.law.reference_law.NumpyControlLaw`): its results carry the same
    attributes as :class:`~coop_drake.law.reference_law.ArmMeasurement` and
    :class:`~coop_drake.law.reference_law.ControlLawOutput`, each held in one flat
    buffer (returning two arrays instead of thirty saves more than the kernels cost).

    Args:
        arm_set: the :class:`coop_drake.dynamics.arm_chain.ArmSet` of the k arms.
        layout: their :class:`coop_drake.law.reference_law.ArmLayout` (with M_h of eq. 88).
        p_tool_load, R_tool_load: (k, 3), (k, 3, 3) load COM and orientation in each tool frame.
        gains: the validated :class:`coop_drake.law.gains.ControllerGains`.
        initial_estimates: (P̂_r(0), P̂_o(0)), needed when ``gains.modifications`` is on.
    """

    def __init__(self, arm_set, layout, p_tool_load, R_tool_load, gains, initial_estimates=None):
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
        self._measurement_size = MEASUREMENT.size(k=k, m=self.m, B=self._B)
        law_dims = {"n": A.n, "s_r": A.n_params}
        self._law_size = LAW_OUTPUT.size(**law_dims)
        self._law_slices = LAW_OUTPUT.slices(**law_dims)
        # [P̂_r rate; P̂_o rate] are adjacent: the state derivative without a copy.
        self._law_slices["parameter_rates"] = LAW_OUTPUT.span(PARAMETER_RATE_FIELDS[0], PARAMETER_RATE_FIELDS[-1],
                                                              **law_dims)
        #: The bound robustness modifications of (46)–(47), or None (the paper's law).
        self.modifier = adaptation_modifier(gains, arm_set.parameter_layout, initial_estimates)

    def measure(self, q, qdot, *, validate: bool = True) -> "CompiledMeasurement":
        """The state-only half (see :func:`coop_drake.law.reference_law.measure_arms`).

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
            q = checked_vector("q", q, self.n)
            qdot = checked_vector("qdot", qdot, self.n)
        buf = np.zeros(self._measurement_size)
        status = _measure_kernel(
            q, qdot, A.nbody, A.parent, A.jtype, A.axis, A.X_PF, A.X_MC, A.qidx, A.qoff, A.dofs, A.tool,
            self.p_tool_load, self.R_tool_load, self.q_c, self.M_h, self.mu, self.s0, self.max_damping, buf)
        if status > 0:
            raise SingularJacobianError.for_arm(status - 1)
        if status < 0:  # G G^T >= k I for finite grasp offsets: only non-finite input gets here
            raise SingularJacobianError("G G^T is not positive definite: the grasp offsets r_i are not finite")
        return CompiledMeasurement(buf, qdot, self.k, self.m, self._B)

    def evaluate(self, meas: "CompiledMeasurement", t: float, desired, P_r, P_o, int_e_f, *,
                 validate: bool = True) -> "CompiledLawOutput":
        """The time-dependent half (see :func:`coop_drake.law.reference_law.evaluate_control_law`);
        ``validate`` as in :meth:`measure`."""
        A = self.arms
        g = self.gains
        w, lam = g.weighting.weight_and_rate(t)
        if validate:
            desired = checked_vector("desired", desired, DESIRED_LOAD_STATE_SIZE)
            P_r = checked_vector("P_r", P_r, A.n_params)
            P_o = checked_vector("P_o", P_o, LOAD_PARAMETER_COUNT)
            int_e_f = checked_vector("int_e_f", int_e_f, 6 * self.k)
        out = np.empty(self._law_size)
        _law_kernel(
            A.nbody, A.parent, A.qidx, A.pofs, A.joint_params, A.qoff, A.dofs, A.gravity, meas.buffer, self.m,
            meas.qdot, float(w), float(lam), desired, P_r, P_o, int_e_f, self._gamma, self._K_r, self._adaptation_r,
            self._adaptation_o, self._K_o, self._K_f, self._F_Id_load, out)
        if self.modifier is not None:  # beyond the paper (off by default): modifies Ṗ̂ in the buffer
            sl = self._law_slices
            self.modifier.apply_compiled(np.concatenate((P_r, P_o)), out[sl["parameter_rates"]], out[sl["s_r"]],
                                         out[sl["s_o"]], w)
        return CompiledLawOutput(out, self._law_slices, w, lam)

    def internal_force_error(self, meas: "CompiledMeasurement", F_e, *, validate: bool = True):
        """F_I = (I − G⁺G)F_e (eq. 16) and e_f = F_I − F_I,d, both (6k,)
        (see :func:`coop_drake.law.reference_law.internal_force_error`); ``validate`` as in
        :meth:`measure`."""
        if validate:
            F_e = checked_vector("F_e", F_e, 6 * self.k)
        return _internal_force_kernel(meas.buffer, self.k, self.m, self._B, F_e, self._F_Id_load)


class CompiledMeasurement:
    """The state-only half of the law in one flat buffer (layout :data:`coop_drake.law.layout.MEASUREMENT`).

    Has the attributes of :class:`coop_drake.law.reference_law.ArmMeasurement` (``J``,
    ``J_pinv``, ``G``, ``R_load``, ``jacobian_condition`` …) and the arms' kinematics
    (``R_bodies``, ``p_bodies``, ``S``, ``Sdot``, ``V``), all views of the buffer; the
    views are made the first time one is asked for, since the compiled law reads the
    buffer itself.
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
        """(2,) see :func:`coop_drake.law.reference_law.load_pose_disagreement`."""
        return self._diagnostic(3)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        views = self._views
        if views is None:
            views = MEASUREMENT.views(self.buffer, **dict(zip(MEASUREMENT.dimensions, self._dims)))._asdict()
            for attribute, field in ARM_1_LOAD_POSE.items():
                views[attribute] = views[field][0]
            self._views = views
        try:
            return views[name]
        except KeyError:
            raise AttributeError(f"CompiledMeasurement has no attribute {name!r}") from None


class CompiledLawOutput:
    """One evaluation of the compiled law in one flat buffer (layout
    :data:`coop_drake.law.layout.LAW_OUTPUT`), with the attributes of
    :class:`coop_drake.law.reference_law.ControlLawOutput`: its fields and
    ``parameter_rates`` (the [Ṗ_r; Ṗ_o] slice, no copy) as views of the buffer."""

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


@_jit
def quaternion_norm_if_finite(desired):
    """The norm of the desired load state's quaternion, or NaN if any entry of the desired
    load state is NaN or infinite."""
    for v in desired:
        if not math.isfinite(v):
            return np.nan
    q = _X_D.quaternion
    return math.sqrt(desired[q] ** 2 + desired[q + 1] ** 2 + desired[q + 2] ** 2 + desired[q + 3] ** 2)




# --------------------------------------------------------------------------------------
# The one specialisation of each kernel, compiled at import (see
# coop_drake.numerics.kernel_cache.compile_kernels): the argument types the methods above pass.
# --------------------------------------------------------------------------------------

_ADAPTATION = numba.types.Tuple((_F1, _F2))
#: Kernel name → (dispatcher, signature).
KERNEL_SIGNATURES = {
    "_measure_kernel": (_measure_kernel, (_F1, _F1, _I1, _I2, _I2, _F3, _F4, _F4, _I2, _I1, _I1, _I1, _F2, _F3, _F1,
                                          _F3, _F1, _f8, _f8, _F1)),
    "_law_kernel": (_law_kernel, (_I1, _I2, _I2, _I1, _I2, _I1, _I1, _F1, _F1, _i8, _F1, _f8, _f8, _F1, _F1, _F1,
                                  _F1, _f8, _ADAPTATION, _ADAPTATION, _ADAPTATION, _F2, _F1, _F2, _F1)),
    "_internal_force_kernel": (_internal_force_kernel, (_F1, _i8, _i8, _i8, _F1, _F2)),
    "_diagnostics_kernel": (_diagnostics_kernel, (_F1, _i8, _i8, _i8)),
    "quaternion_norm_if_finite": (quaternion_norm_if_finite, (_F1,)),
}
compile_kernels(__name__, KERNEL_SIGNATURES, background=("_law_kernel",))
