"""Compiled (numba) kinematics and dynamics of k serial arms: the fast twin of
:mod:`coop_drake.dynamics.arm_chain`, with the same stacking of joints and parameters.

Spatial vectors are angular first, ``[w; v]``, in world-origin Pluecker coordinates
inside the kernels; what is returned to Python callers is documented per function.

* :func:`fill_forward_kinematics` — world pose of every body, joint motion subspaces
  S_j, their rates dS_j/dt = V_j × S_j and body velocities V_b.
* :func:`regressor_products` — Y_r(q, q̇, v, a) P̂ and Y_rᵀ s (eq. 17) by a
  Christoffel-polarised Newton–Euler pass, without forming Y_r.
* :class:`CompiledArmSet` — an :class:`~coop_drake.dynamics.arm_chain.ArmSet` as flat
  arrays for these kernels.
"""

from __future__ import annotations

import math
from typing import TypeAlias

import numba
import numpy as np

from coop_drake.dynamics.arm_chain import ArmSet, JointType
from coop_drake.numerics.array_types import ArrayLike, FloatArray, IntArray
from coop_drake.numerics.checks import finite_vector
from coop_drake.numerics.kernel_cache import compile_kernels
from coop_drake.numerics.kernel_types import F1, KernelDecorator

__all__ = ["CompiledArmSet", "all_finite", "checked_vector", "fill_forward_kinematics", "forward_kinematics",
           "regressor_products"]

_jit: KernelDecorator = numba.njit(cache=True, nogil=True, error_model="numpy")

#: (R, p, S, dS/dt, V) of every body (see :func:`forward_kinematics`).
Kinematics: TypeAlias = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]


@_jit
def _cross_into(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float, out: FloatArray,
                o: int) -> None:
    out[o] = a1 * b2 - a2 * b1
    out[o + 1] = a2 * b0 - a0 * b2
    out[o + 2] = a0 * b1 - a1 * b0


@_jit
def _motion_cross(V: FloatArray, m: FloatArray, out: FloatArray) -> None:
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
def _to_body(R: FloatArray, p: FloatArray, V: FloatArray, out: FloatArray) -> None:
    """Body-frame motion vector X⁻¹V: ω_B = Rᵀω, v_B = Rᵀ(v_O + ω × p)."""
    w0, w1, w2 = V[0], V[1], V[2]
    u0 = V[3] + w1 * p[2] - w2 * p[1]
    u1 = V[4] + w2 * p[0] - w0 * p[2]
    u2 = V[5] + w0 * p[1] - w1 * p[0]
    for i in range(3):
        out[i] = R[0, i] * w0 + R[1, i] * w1 + R[2, i] * w2
        out[3 + i] = R[0, i] * u0 + R[1, i] * u1 + R[2, i] * u2


@_jit
def _inertia_times(pi: FloatArray, o: int, z: FloatArray, out: FloatArray) -> None:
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
def _add_force_cross(V: FloatArray, f: FloatArray, scale: float, out: FloatArray) -> None:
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
def _add_bilinear_coefficients(x: FloatArray, z: FloatArray, scale: float, out: FloatArray, o: int) -> None:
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


@_jit
def forward_kinematics(q: FloatArray, qd: FloatArray, nbody: IntArray, parent: IntArray, jtype: IntArray,
                       axis: FloatArray, X_PF: FloatArray, X_MC: FloatArray, qidx: IntArray) -> Kinematics:
    """World poses R (k, B, 3, 3), p (k, B, 3) of every body; S, dS/dt and body
    velocities V (k, B, 6), angular-first world-origin Pluecker coordinates."""
    k, B = parent.shape
    R = np.zeros((k, B, 3, 3))
    p = np.zeros((k, B, 3))
    S = np.zeros((k, B, 6))
    Sdot = np.zeros((k, B, 6))
    V = np.zeros((k, B, 6))
    fill_forward_kinematics(q, qd, nbody, parent, jtype, axis, X_PF, X_MC, qidx, R, p, S, Sdot, V)
    return R, p, S, Sdot, V


@_jit
def fill_forward_kinematics(q: FloatArray, qd: FloatArray, nbody: IntArray, parent: IntArray, jtype: IntArray,
                            axis: FloatArray, X_PF: FloatArray, X_MC: FloatArray, qidx: IntArray, R: FloatArray,
                            p: FloatArray, S: FloatArray, Sdot: FloatArray, V: FloatArray) -> None:
    """:func:`forward_kinematics` into zeroed arrays."""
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
            if jtype[i, b] == JointType.REVOLUTE:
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
                d = qj if jtype[i, b] == JointType.PRISMATIC else 0.0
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
            if jtype[i, b] == JointType.REVOLUTE:
                S[i, b, 0], S[i, b, 1], S[i, b, 2] = aw0, aw1, aw2
                _cross_into(pM[0], pM[1], pM[2], aw0, aw1, aw2, S[i, b], 3)
            elif jtype[i, b] == JointType.PRISMATIC:
                S[i, b, 3], S[i, b, 4], S[i, b, 5] = aw0, aw1, aw2
            # V_b = V_parent + S_b q̇_b;  dS_b/dt = V_b × S_b.
            u = qd[jt] if jt >= 0 else 0.0
            for c in range(6):
                V[i, b, c] = (V[i, par, c] if par >= 0 else 0.0) + S[i, b, c] * u
            _motion_cross(V[i, b], S[i, b], Sdot[i, b])


@_jit
def regressor_products(nbody: IntArray, parent: IntArray, qidx: IntArray, pofs: IntArray, joint_params: IntArray,
                       R: FloatArray, p: FloatArray, S: FloatArray, Sdot: FloatArray, V: FloatArray, qd: FloatArray,
                       v: FloatArray, a: FloatArray, P_hat: FloatArray, s: FloatArray,
                       gravity: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Y_r(q, q̇, v, a) P̂ and Y_r(q, q̇, v, a)ᵀ s without forming Y_r (eq. 17).

    ``pofs[i]`` is where arm i's body parameters start in P̂ (10 per body);
    ``joint_params`` (2, n) the index in P̂ of each stacked joint's armature I_a,j
    (row 0) and viscous friction b_j (row 1), −1 for none
    (:meth:`coop_drake.dynamics.robot_parameters.RobotParameterLayout.joint_parameter_index`),
    or (2, 0) if no joint has either: they add I_a,j a_j + b_j v_j to τ_j, and a_j s_j,
    v_j s_j to Y_rᵀ s.

    The Christoffel-polarised Newton–Euler pass of :mod:`coop_drake.dynamics.arm_chain`, with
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
    for j in range(joint_params.shape[1]):
        ia = joint_params[0, j]
        if ia >= 0:  # armature: D gains I_a,j on its diagonal
            tau[j] += P_hat[ia] * a[j]
            yts[ia] = a[j] * s[j]
        ib = joint_params[1, j]
        if ib >= 0:  # viscous friction b_j v_j
            tau[j] += P_hat[ib] * v[j]
            yts[ib] = v[j] * s[j]
    return tau, yts


class CompiledArmSet:
    """The static description of k arms as flat arrays for the kernels, with the
    compiled kinematics and regressor products (the fast twin of
    :class:`coop_drake.dynamics.arm_chain.ArmSet`; same stacking of joints and parameters).

    Args:
        arm_set: the :class:`coop_drake.dynamics.arm_chain.ArmSet` to compile.
    """

    def __init__(self, arm_set: ArmSet) -> None:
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
        layout = arm_set.parameter_layout
        #: Where each arm's body parameters start in P_r, and each joint's armature and friction index.
        self.pofs = np.array([sl.start + a.slices()["bodies"].start for sl, a in zip(layout.arm_slices, layout.arms)],
                             dtype=np.int64)
        # (2, 0) when no joint has either: the kernels' loop over the joint terms then does nothing.
        self.joint_params = np.ascontiguousarray(
            layout.joint_parameter_index() if layout.has_joint_terms else np.zeros((2, 0), dtype=np.int64))
        for i, c in enumerate(chains):
            b = c.b
            self.parent[i, :b] = c.parent
            self.jtype[i, :b] = c.joint_type
            self.axis[i, :b] = c.axis
            self.X_PF[i, :b] = c.X_PF
            self.X_MC[i, :b] = np.linalg.inv(c.X_CM)
            self.qidx[i, :b] = np.where(c.q_index >= 0, c.q_index + self.qoff[i], -1)
        self.gravity = np.asarray(arm_set.gravity, dtype=float).copy()

    def kinematics(self, q: ArrayLike, qdot: ArrayLike) -> Kinematics:
        """(R, p, S, dS/dt, V) of every body at (q, q̇): world poses (k, B, 3, 3), (k, B, 3);
        joint motion subspaces, their rates and body velocities (k, B, 6), angular first,
        world-origin Pluecker coordinates."""
        q = checked_vector("q", q, self.n)
        qdot = checked_vector("qdot", qdot, self.n)
        return forward_kinematics(q, qdot, self.nbody, self.parent, self.jtype, self.axis, self.X_PF, self.X_MC,
                                   self.qidx)

    def dynamics_products(self, q: ArrayLike, qdot: ArrayLike, v: ArrayLike, a: ArrayLike, P_hat: ArrayLike,
                          s: ArrayLike, kinematics: Kinematics | None = None) -> tuple[FloatArray, FloatArray]:
        """(Y_r P̂, Y_rᵀ s) with Y_r = Y_r(q, q̇, v, a) of eq. (17), the Christoffel form
        (as :meth:`coop_drake.dynamics.arm_chain.ArmSetState.dynamics_products`).

        Args:
            q, qdot, v, a, s: (n,) stacked; P_hat: (n_params,), layout ``arm_set.parameter_layout``.
            kinematics: :meth:`kinematics` at (q, q̇), if already at hand.
        """
        R, p, S, Sdot, V = self.kinematics(q, qdot) if kinematics is None else kinematics
        return regressor_products(
            self.nbody, self.parent, self.qidx, self.pofs, self.joint_params, R, p, S, Sdot, V,
            checked_vector("qdot", qdot, self.n),
            checked_vector("v", v, self.n), checked_vector("a", a, self.n),
                                  checked_vector("P_hat", P_hat, self.n_params),
            checked_vector("s", s, self.n), self.gravity)


def checked_vector(name: str, x: ArrayLike, size: int) -> FloatArray:
    """x as a contiguous float64 (size,) array with finite entries; otherwise the
    ValueError of :func:`coop_drake.numerics.checks.finite_vector`, naming ``name``."""
    if type(x) is np.ndarray and x.dtype == _F64 and x.shape == (size,) and x.flags.c_contiguous \
            and all_finite(x):
        return x
    return np.ascontiguousarray(finite_vector(name, x, size))


_F64 = np.dtype(np.float64)


@_jit
def all_finite(x: FloatArray) -> bool:
    """True if no entry of the float vector x is NaN or infinite (compiled: ~0.1 µs)."""
    for v in x:
        if not math.isfinite(v):
            return False
    return True


# The one specialisation of all_finite, compiled at import (not at the first step of a run):
# a float64 vector, as the controller passes it.
compile_kernels(__name__, {"all_finite": (all_finite, (F1,))})
