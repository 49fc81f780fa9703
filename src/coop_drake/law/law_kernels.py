"""The time-dependent half of the compiled control law (numba kernels): what
:func:`coop_drake.law.reference_law.evaluate_control_law` computes, written as loops.

* :func:`_law_kernel` — e (29), v_o (34), v_r (33), a_r (42), a_o (43), ρ (36)–(37), the
  regressor products Y_r P̂_r and Y_rᵀρ_r (17) by a Christoffel-polarised Newton–Euler
  pass (with the armature and friction columns a_r,j, v_r,j of the joints that have
  those parameters, see :mod:`coop_drake.dynamics.robot_parameters`), Y_o (18),
  τ (44)–(45) and (46)–(47), into one flat buffer of layout
  :data:`coop_drake.law.layout.LAW_OUTPUT`, from the measurement buffer of
  :mod:`coop_drake.law.measurement_kernels`.
* :func:`_load_reference` — e (29), v_o (34) and v̇_o.
* :func:`quaternion_norm_if_finite` — the check of the desired load state's quaternion.

The Python face is :class:`coop_drake.law.compiled_law.CompiledControlLaw`, which also
compiles these kernels at import (:data:`LAW_KERNEL_SIGNATURES`). Conventions and the
reason for compiling: :mod:`coop_drake.law.compiled_law`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple, TypeAlias, cast

import numba
import numpy as np

from coop_drake.dynamics.compiled_chain import regressor_products
from coop_drake.dynamics.load_regressor import load_regressor_kernel
from coop_drake.geometry.grasp import wrenches_to_world_kernel
from coop_drake.geometry.rotation import (
    left_jacobian_inverse_apply_kernel,
    rotation_from_unit_quaternion_kernel,
    rotation_log_kernel,
)
from coop_drake.law.layout import (
    DESIRED_LOAD_STATE,
    LAW_OUTPUT,
    LAYOUT_FINGERPRINTS,
    LOAD_PARAMETER_COUNT,
    MEASUREMENT,
    check_cached_layouts,
)
from coop_drake.numerics.array_types import FloatArray, IntArray
from coop_drake.numerics.kernel_types import F1, F2, I1, I2, KernelDecorator, f8, i8

__all__ = ["GainOperand", "LAW_KERNEL_SIGNATURES", "quaternion_norm_if_finite"]

_jit: KernelDecorator = numba.njit(cache=True, nogil=True, error_model="numpy")

# The kernels' views of their buffers, generated from the layouts (coop_drake.law.layout).
_measurement_views = MEASUREMENT.numba_views
_law_views = LAW_OUTPUT.numba_views
#: Where each part of the desired load state starts (compile-time constants: the few
#: entries the kernels read cost no views).
_X_D = cast("_DesiredLoadStateOffsets", DESIRED_LOAD_STATE.offsets_tuple())

#: A gain matrix as the kernels take it: (diagonal, empty) or (empty, Mᵀ) (see _gain_times).
GainOperand: TypeAlias = tuple[FloatArray, FloatArray]

if TYPE_CHECKING:
    class _DesiredLoadStateOffsets(NamedTuple):
        """What mypy sees of ``DESIRED_LOAD_STATE.offsets_tuple()`` (a named tuple made at run
        time, its fields those of coop_drake.trajectories.load_state_layout.DESIRED_LOAD_STATE)."""

        position: int
        quaternion: int
        velocity: int
        angular_velocity: int
        acceleration: int
        angular_acceleration: int


@_jit
def _cached_layout_fingerprints() -> tuple[int, int, int]:
    """The layouts this module's kernels were compiled with (see check_cached_layouts)."""
    return LAYOUT_FINGERPRINTS


check_cached_layouts(_cached_layout_fingerprints, __file__)


# --------------------------------------------------------------------------------------
# Small dense algebra (6 x 6 and below).
# --------------------------------------------------------------------------------------


@_jit
def _gain_times(diag: FloatArray, MT: FloatArray, y: FloatArray, scale: float, out: FloatArray) -> None:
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
def _load_reference(R: FloatArray, p: FloatArray, xdot: FloatArray, desired: FloatArray,
                    gamma: float) -> tuple[FloatArray, FloatArray, FloatArray]:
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
    w0, w1, w2 = xdot[3], xdot[4], xdot[5]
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
def _law_kernel(nbody: IntArray, parent: IntArray, qidx: IntArray, pofs: IntArray, joint_params: IntArray,
                qoff: IntArray, dofs: IntArray, gravity: FloatArray, meas: FloatArray, m: int, qd: FloatArray,
                w: float, lam: float, desired: FloatArray, P_r: FloatArray, P_o: FloatArray, int_e_f: FloatArray,
                gamma: float, K_r: GainOperand, adaptation_r: GainOperand, adaptation_o: GainOperand,
                K_o: FloatArray, K_f: FloatArray, F_Id_load: FloatArray, out: FloatArray) -> FloatArray:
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
    for j in range(
        n
    ):  # an element loop: an array-to-array slice assignment compiles numba's shape-mismatch message (~2 s)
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


@_jit
def quaternion_norm_if_finite(desired: FloatArray) -> float:
    """The norm of the desired load state's quaternion, or NaN if any entry of the desired
    load state is NaN or infinite."""
    for v in desired:
        if not math.isfinite(v):
            return np.nan
    q = _X_D.quaternion
    return math.sqrt(desired[q] ** 2 + desired[q + 1] ** 2 + desired[q + 2] ** 2 + desired[q + 3] ** 2)


_ADAPTATION = numba.types.Tuple((F1, F2))
#: Kernel name → (dispatcher, numba signature): the argument types CompiledControlLaw passes.
LAW_KERNEL_SIGNATURES = {
    "_law_kernel": (_law_kernel, (I1, I2, I2, I1, I2, I1, I1, F1, F1, i8, F1, f8, f8, F1, F1, F1,
                                  F1, f8, _ADAPTATION, _ADAPTATION, _ADAPTATION, F2, F1, F2, F1)),
    "quaternion_norm_if_finite": (quaternion_norm_if_finite, (F1,)),
}
