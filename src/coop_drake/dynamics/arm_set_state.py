"""The state-dependent part of the batched arm engine: :class:`ArmSetState`, everything
an :class:`~coop_drake.dynamics.arm_chain.ArmSet` of k arms gives at one measured state
``(q, qdot)`` — the tool frames' poses and twists, point Jacobians and their time
derivatives, the two regressor products ``Y_r P_hat`` and ``Y_r^T s`` of the adaptive
law (44), (46) without forming ``Y_r``, and the full regressor ``Y_r`` of eq. (17).

Method (derived in the docstrings below). Internally spatial vectors are ANGULAR
FIRST, ``[w; v]`` (Featherstone's Pluecker convention); everything returned to the
caller follows the package convention (linear first). Body ``b``'s motion transform
``X_b`` maps body-frame motion vectors (about the body origin) to world-origin
Pluecker coordinates::

    X_b = [[R, 0], [[p]x R, R]],     X_b^-1 = P X_b^T P,  P = [[0, I], [I, 0]].

Joint ``j`` has world-origin motion subspace ``S_j = X_b S_j^B`` (``S^B = [a; p x a]``
for a revolute joint through the point ``p`` of its child body, ``[0; a]`` for a
prismatic one). The velocity of body ``b`` is ``V_b = sum_{j <= b} S_j qdot_j`` and
``dS_j/dt = V_j x S_j``. For the Christoffel (symmetric) factorisation ``C(q, u) w`` is
the polarisation of the quadratic velocity terms, so with two velocity fields
``V^u`` (from ``u = qdot``) and ``V^w`` (from ``w = v``)::

    A_b  = sum_{j <= b} [S_j a_j + 1/2 (V^u_j x S_j w_j + V^w_j x S_j u_j)] + a_grav
    f_b  = I_b A_b + 1/2 [V^u_b x* I_b V^w_b + V^w_b x* I_b V^u_b]
    tau  = sum_b J_b^T f_b                          (= D a + C v + G_r, eq. (3)/(17))

In the body frame ``f_b^B = K_b pi_b`` is linear in the 10 inertial parameters of the
body, so ``Y_r`` has the block ``(J_b^B)^T K_b`` for body ``b``; hence
``Y_r P_hat = sum_b (J_b^B)^T K_b pi_hat_b`` and ``Y_r^T s = [K_b^T J_b^B s]_b``.
Gravity enters as the base acceleration ``a_grav = [0; -g]`` (``g`` the plant's
gravity vector), which gives ``G_r = -tau_g`` of Drake.

The forward-kinematics recursion uses pointer jumping over the parent array, so it
costs ``ceil(log2(depth))`` batched matrix products and works for trees.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from coop_drake.dynamics.spatial_algebra import (
    BODY_REGRESSOR_TENSOR,
    INV_TRANSPOSE_INDEX,
    NEG_MOTION_CROSS_TENSOR,
    POINT_SHIFT_CONSTANT,
    POINT_SHIFT_TENSOR,
    SKEW_VEE_INDEX,
)
from coop_drake.numerics.array_types import ArrayLike, FloatArray
from coop_drake.numerics.checks import finite_vector

if TYPE_CHECKING:
    from coop_drake.dynamics.arm_chain import ArmSet

__all__ = ["ArmSetState"]


class ArmSetState:
    """Everything that depends only on the measured state ``(q, qdot)`` of an ArmSet.

    Attributes:
        arm_set: The owning :class:`ArmSet`.
        R_tool: ``(k, 3, 3)`` world orientation of each tool frame.
        p_tool: ``(k, 3)`` world position of each tool frame origin.
        twist_tool: ``(k, 6)`` tool twist ``[v; w]`` (world frame, at the tool origin).
        X_W: ``(k, B, 6, 6)`` body-to-world-origin Pluecker motion transforms (slot 0
            is the world).
    """

    __slots__ = ("arm_set", "X_W", "S", "Sdot", "_XinvT", "_ncrmS", "_u", "_Vu",
                 "_VuB", "_R_tool", "_p_tool", "_twist_tool")
    X_W: FloatArray
    S: FloatArray
    Sdot: FloatArray
    _XinvT: FloatArray
    _ncrmS: FloatArray
    _u: FloatArray
    _Vu: FloatArray
    _VuB: FloatArray
    _R_tool: FloatArray | None
    _p_tool: FloatArray | None
    _twist_tool: FloatArray | None

    def __init__(self, arm_set: ArmSet, qs: FloatArray) -> None:
        A = arm_set
        k, B = A.k, A.B
        self.arm_set = A
        q, u = qs[0], qs[1]
        coef = A._coef
        np.sin(q, out=coef[..., 0, 1])
        np.cos(q, out=coef[..., 0, 2])
        coef[..., 0, 3] = q
        X: FloatArray = (coef @ A._P).reshape(k * B, 6, 6)  # joint-local transforms X_{parent, i}(q)
        for ptr in A._ptrs:  # pointer jumping: X_{anc(i), i} <- X_{anc(anc(i)), anc(i)} X
            X = X.take(ptr, axis=0) @ X
        X2 = X.reshape(k * B, 36)
        X = X.reshape(k, B, 6, 6)
        self.X_W = X
        # X^-1 = P X^T P with P swapping the angular and linear halves.
        XinvT = X2.take(INV_TRANSPOSE_INDEX, axis=1).reshape(k, B, 6, 6)
        self._XinvT = XinvT
        S = (X @ A._S_B)[..., 0]  # (k, B, 6) world-origin motion subspaces S_j
        self.S = S
        ncrmS = S.reshape(k * B, 6).dot(NEG_MOTION_CROSS_TENSOR).reshape(k, B, 6, 6)  # m -> m x S_j
        self._ncrmS = ncrmS
        Vu = A._mask2.dot((S * u[..., None]).reshape(k * B, 6)).reshape(k, B, 6)  # V_b = sum_{j<=b} S_j qdot_j
        self._Vu = Vu
        Sdot = (ncrmS @ Vu[..., None])[..., 0]  # dS_j/dt = V_j x S_j
        self.Sdot = Sdot
        self._u = u[..., None]
        VuB = (Vu[:, :, None, :] @ XinvT).reshape(k, B, 6)  # body-frame twists X^-1 V
        self._VuB = VuB
        self._R_tool = self._p_tool = self._twist_tool = None  # computed when first asked for

    def _tool_pose(self) -> tuple[FloatArray, FloatArray]:
        A = self.arm_set
        Xt = self.X_W.reshape(A.k * A.B, 6, 6).take(A._tool_flat, axis=0)
        R = Xt[:, :3, :3]
        px = (Xt[:, 3:, :3] @ R.swapaxes(-1, -2)).reshape(A.k, 9)
        self._R_tool = R
        self._p_tool = p = px.take(SKEW_VEE_INDEX, axis=1)
        return R, p

    @property
    def R_tool(self) -> FloatArray:
        """``(k, 3, 3)`` world orientation of each tool frame."""
        if self._R_tool is None:
            return self._tool_pose()[0]
        return self._R_tool

    @property
    def p_tool(self) -> FloatArray:
        """``(k, 3)`` world position of each tool frame origin."""
        if self._p_tool is None:
            return self._tool_pose()[1]
        return self._p_tool

    @property
    def twist_tool(self) -> FloatArray:
        """``(k, 6)`` tool twist ``[v; w]`` (world frame, at the tool origin)."""
        if self._twist_tool is None:
            A = self.arm_set
            # Body-frame [w_B; v_B] rotated to the world, reordered to [v; w].
            wv = self.R_tool @ self._VuB.reshape(A.k * A.B, 2, 3).take(A._tool_flat, axis=0).swapaxes(-1, -2)
            twist: FloatArray = wv[:, :, ::-1].swapaxes(-1, -2).reshape(A.k, 6)
            self._twist_tool = twist
            return twist
        return self._twist_tool


    # ---- Jacobians -------------------------------------------------------------------
    def _shift(self, p: ArrayLike) -> FloatArray:
        p_W: FloatArray = np.asarray(p, dtype=float)
        k = self.arm_set.k
        if p_W.shape != (k, 3):
            raise ValueError(f"p_W must have shape ({k}, 3), got {p_W.shape}")
        # A sum of finite floats is finite unless it overflows; only then check entry-wise.
        if not math.isfinite(sum(p_W.ravel().tolist())) and not np.all(np.isfinite(p_W)):
            raise ValueError("p_W contains NaN or infinite entries")
        T = p_W @ POINT_SHIFT_TENSOR
        T += POINT_SHIFT_CONSTANT
        return T.reshape(k, 6, 6)

    def point_jacobian(self, p_W: ArrayLike) -> FloatArray:
        """Jacobians of points rigidly attached to each tool body.

        Args:
            p_W: ``(k, 3)`` current world positions of the points (one per arm).

        Returns:
            ``(k, 6, n_max)`` array; ``J[i, :, :n_i]`` is arm ``i``'s 6 x n_i Jacobian
            (rows: linear velocity of the point, then angular velocity, world frame;
            columns in the arm's joint order). Columns ``>= n_i`` are zero.
        """
        T = self._shift(p_W)
        return T @ self.S.swapaxes(-1, -2) @ self.arm_set._sel

    def point_jacobian_dot(self, p_W: ArrayLike) -> FloatArray:
        """Exact time derivative of :meth:`point_jacobian` (the point moves with the tool).

        Args:
            p_W: ``(k, 3)`` current world positions of the points.

        Returns:
            ``(k, 6, n_max)`` array, same layout as :meth:`point_jacobian`.
        """
        T = self._shift(p_W)
        Vt = self._Vu.reshape(-1, 6).take(self.arm_set._tool_flat, axis=0)  # tool twist
        pdot: FloatArray = (T[:, :3, :] @ Vt[..., None])[..., 0]  # velocity of the point
        Tdot = (pdot @ POINT_SHIFT_TENSOR).reshape(-1, 6, 6)
        return (T @ self.Sdot.swapaxes(-1, -2) + Tdot @ self.S.swapaxes(-1, -2)) @ self.arm_set._sel

    def point_jacobian_and_dot(self, p_W: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Fused :meth:`point_jacobian` and :meth:`point_jacobian_dot` (one validation,
        one shift matrix, shared products); results equal the separate calls.

        Args:
            p_W: ``(k, 3)`` current world positions of the points (one per arm).

        Returns:
            ``(J, Jdot)``, each ``(k, 6, n_max)`` (layout of :meth:`point_jacobian`).
        """
        T = self._shift(p_W)
        A = self.arm_set
        St = self.S.swapaxes(-1, -2)
        Vt = self._Vu.reshape(-1, 6).take(A._tool_flat, axis=0)  # tool twist
        pdot: FloatArray = (T[:, :3, :] @ Vt[..., None])[..., 0]  # velocity of the point
        Tdot = (pdot @ POINT_SHIFT_TENSOR).reshape(-1, 6, 6)
        J = (T @ St) @ A._sel
        Jdot = (T @ self.Sdot.swapaxes(-1, -2) + Tdot @ St) @ A._sel
        return J, Jdot

    def tool_jacobian(self) -> FloatArray:
        """Jacobian of the tool frame origin, ``(k, 6, n_max)`` (see point_jacobian)."""
        return self.point_jacobian(self.p_tool)

    # ---- Dynamics --------------------------------------------------------------------
    def _body_quantities(self, v: ArrayLike, a: ArrayLike, s: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Per-body regressor matrices K_b (f_b^B = K_b pi_b) and J_b^B s (body frame)."""
        A = self.arm_set
        n, k, B = A.n, A.k, A.B
        db = A._dbuf
        try:
            db[0, :n] = a
            db[1, :n] = v
            db[2, :n] = s
        except (ValueError, TypeError):
            self._validate(v, a, s)
            raise
        if type(v) is not np.ndarray or type(a) is not np.ndarray or \
                type(s) is not np.ndarray or v.shape != (n,) or a.shape != (n,) or \
                s.shape != (n,) or not math.isfinite(db.sum()):
            self._validate(v, a, s)
        vs = db.take(A._qidx, axis=1)  # (3, k, B): a, v, s per slot (slot 0: a = 1)
        vv = vs[1]
        # Rows [S a, S v, S s]; slot 0 carries the gravity pseudo-joint S_0 = [0; -g].
        Z = vs.transpose(1, 2, 0)[..., None] * self.S[:, :, None, :]  # (k, B, 3, 6)
        M = A._mask2.dot(Z.reshape(k * B, 18)).reshape(k, B, 3, 6)  # sums over ancestors
        w = (self._ncrmS @ M[:, :, 1, :, None])[..., 0]  # V^v_j x S_j
        zeta = self.Sdot * vv[..., None]  # 2 x polarised bias acceleration of each joint
        zeta += w * self._u
        M[:, :, 0, :] += A._hmask2.dot(zeta.reshape(k * B, 6)).reshape(k, B, 6)  # A_b
        R = M @ self._XinvT  # body frame rows: [A_b, V^v_b, J_b^B s]
        buf = A._kbuf
        buf[..., :6] = R[:, :, 0]
        np.multiply(self._VuB[..., :, None], R[:, :, 1, None, :], out=A._kbuf_outer)
        # f_b^B = I A + 1/2 [V^u x* I V^v + V^v x* I V^u] = K_b pi_b  (K linear in A,
        # bilinear in (V^u, V^v): one product with a constant 42 x 60 tensor).
        K = buf.reshape(k * B, 42).dot(BODY_REGRESSOR_TENSOR).reshape(k, B, 6, 10)
        return K, R[:, :, 2]

    def _validate(self, v: ArrayLike, a: ArrayLike, s: ArrayLike | None) -> None:
        n = self.arm_set.n
        finite_vector("v", v, n)
        finite_vector("a", a, n)
        if s is not None:
            finite_vector("s", s, n)

    def dynamics_products(self, v: ArrayLike, a: ArrayLike, P_hat: ArrayLike,
                          s: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The two regressor products of the adaptive law (44), (46).

        Args:
            v: ``(n,)`` reference velocity ``v_r``.
            a: ``(n,)`` reference acceleration ``a_r``.
            P_hat: ``(n_params,)`` parameter estimate (layout ``arm_set.parameter_layout``).
            s: ``(n,)`` vector multiplying ``Y_r^T``.

        Returns:
            ``(Y_r P_hat, Y_r^T s)`` with ``Y_r = Y_r(q, qdot, v, a)`` (eq. (17)); an
            armature parameter adds ``I_a,j a_j`` to joint j's torque and has the entry
            ``a_j s_j`` of ``Y_r^T s``, a friction parameter ``b_j v_j`` and ``v_j s_j``.
        """
        A = self.arm_set
        k, B = A.k, A.B
        K, y = self._body_quantities(v, a, s)
        P_hat = np.asarray(P_hat, dtype=float)
        if P_hat.shape != (A.n_params,):
            raise ValueError(f"P_hat must be a vector of size {A.n_params}, got shape {P_hat.shape}")
        pe = A._pext
        pe[:-1] = P_hat
        pb = pe.take(A._pgather)  # zero for the world / padding slots
        f = K @ pb.reshape(k, B, 10, 1)  # body-frame forces f_b^B = K_b pi_b
        fO = self._XinvT @ f  # world-origin forces X^-T f^B
        F = A._mask2T.dot(fO.reshape(k * B, 6)).reshape(k, B, 6)  # sum over descendants-or-self
        tau = (self.S * F).sum(-1).reshape(-1).take(A._tau_idx)  # tau_j = S_j^T F_j
        body_yts = (y[:, :, None, :] @ K).reshape(-1).take(A._pi_idx)  # K_b^T J_b^B s
        if not math.isfinite(P_hat.sum()) and not np.isfinite(P_hat).all():
            raise ValueError("P_hat contains NaN or infinite entries")
        if not A._has_joint_terms:
            return tau, body_yts
        a, v, s = A._dbuf[0, :A.n], A._dbuf[1, :A.n], A._dbuf[2, :A.n]  # validated copies of the inputs
        yts = np.zeros(A.n_params)
        yts[A._body_param_idx] = body_yts
        ja, jf = A._armature_joints, A._friction_joints
        tau[ja] += P_hat[A._armature_params] * a[ja]  # D gains I_a,j on its diagonal
        tau[jf] += P_hat[A._friction_params] * v[jf]  # viscous friction b_j v_j
        yts[A._armature_params] = a[ja] * s[ja]
        yts[A._friction_params] = v[jf] * s[jf]
        return tau, yts

    def regressor(self, v: ArrayLike, a: ArrayLike) -> FloatArray:
        """Full block-diagonal regressor ``Y_r(q, qdot, v, a)``, ``(n, n_params)``.

        ``Y_r pi = D(q) a + C(q, qdot) v + G_r(q) + B v`` (eqs. (3), (17)), ``C`` the
        Christoffel factorisation, ``D`` including the modelled armatures and ``B``
        the diagonal of the modelled viscous frictions: an armature parameter of
        joint j has the column ``a_j e_j``, a friction parameter ``v_j e_j``.
        """
        A = self.arm_set
        K, _ = self._body_quantities(v, a, np.zeros(A.n))
        a, v = A._dbuf[0, :A.n].copy(), A._dbuf[1, :A.n].copy()  # validated copies
        JB = (self._XinvT.swapaxes(-1, -2) @ self.S.swapaxes(-1, -2)[:, None]) * A._mask[:, :, None, :]
        Yk = np.einsum("kbij,kbip->kjbp", JB, K)  # (k, joint slot, body slot, 10)
        Y = np.zeros((A.n, A.n_params))
        for i, c in enumerate(A.chains):
            rows = np.zeros(c.n, dtype=int)
            for bb in range(c.b):
                if c.q_index[bb] >= 0:
                    rows[c.q_index[bb]] = bb + 1
            start = A.param_slices[i].start + c.parameter_layout.slices()["bodies"].start
            Y[A.dof_slices[i], start:start + 10 * c.b] = Yk[i][rows][:, 1:c.b + 1].reshape(c.n, -1)
        Y[A._armature_joints, A._armature_params] = a[A._armature_joints]
        Y[A._friction_joints, A._friction_params] = v[A._friction_joints]
        return Y

    def inverse_dynamics(self, v: ArrayLike, a: ArrayLike, P: ArrayLike) -> FloatArray:
        """``Y_r(q, qdot, v, a) P`` only (e.g. with the true parameters)."""
        return self.dynamics_products(v, a, P, np.zeros(self.arm_set.n))[0]
