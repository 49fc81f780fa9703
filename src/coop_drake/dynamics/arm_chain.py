"""Batched kinematics and regressor products for k serial robot arms.

This module is the numerical engine behind the robot side of the adaptive controller
of Zribi, Ahmad & Luo (1996). It extracts a static description of each arm from a
Drake ``MultibodyPlant`` (:class:`ArmChain`) and then evaluates, for a batch of arms
(:class:`ArmSet`), everything the controller needs at one measured state with a few
numpy calls on arrays shaped ``(k, slots, ...)``:

* forward kinematics of the ``tool`` frame, its twist, point Jacobians and their time
  derivatives (used for the pseudo-inverse of the Jacobian and its derivative);
* the two regressor products ``Y_r(q, qdot, v, a) @ P_hat`` and
  ``Y_r(q, qdot, v, a).T @ s`` of the adaptive law (44), (46), without forming ``Y_r``;
* the full block-diagonal regressor ``Y_r`` of eq. (17) (property P4) for tests and
  identification.

Each arm's block of the parameter vector is laid out by
:mod:`coop_drake.dynamics.robot_parameters`: the bodies' 10 inertial parameters each,
then the armatures I_a,j and the viscous frictions b_j of the chosen joints. Those
add ``I_a,j a_j + b_j v_j`` to joint j's torque (Y_r gets the columns ``a_j`` and
``v_j``); the Newton–Euler pass below computes the bodies' part.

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

import dataclasses
import enum
import math
from typing import Sequence

import numpy as np

from coop_drake.numerics.checks import finite_vector
from coop_drake.geometry.rotation import hat
from coop_drake.dynamics.robot_parameters import ArmParameterLayout, RobotParameterLayout

__all__ = [
    "ArmChain",
    "ArmSet",
    "ArmSetState",
    "JointType",
    "true_parameters",
    "parameters_to_inertias",
    "inertias_to_parameters",
    "spatial_inertia_matrix",
]


class JointType(enum.IntEnum):
    """Kind of a body's inboard joint; the int values are the codes stored in
    :attr:`ArmChain.joint_type` and compared against inside the compiled kernels of
    :mod:`coop_drake.dynamics.compiled_chain` (numba treats the members as int constants).
    """

    WELD = 0
    REVOLUTE = 1
    PRISMATIC = 2

    @classmethod
    def from_type_name(cls, type_name: str) -> "JointType":
        """The member for a joint type name as Drake spells it (``"weld"``,
        ``"revolute"``, ``"prismatic"``).

        Raises:
            ValueError: any other name, listing the supported ones.
        """
        try:
            return cls[type_name.upper()]
        except KeyError:
            raise ValueError(
                f"unsupported type {type_name!r} (only revolute, prismatic and weld joints are "
                "supported)") from None


# --------------------------------------------------------------------------------------
# Small spatial-algebra helpers (angular-first, used only at set-up time).
# --------------------------------------------------------------------------------------
_skew = hat


def _motion_transform(T: np.ndarray) -> np.ndarray:
    """6x6 Pluecker motion transform [[R, 0], [[p]x R, R]] of a 4x4 pose."""
    R, p = T[:3, :3], T[:3, 3]
    X = np.zeros((6, 6))
    X[:3, :3] = R
    X[3:, 3:] = R
    X[3:, :3] = _skew(p) @ R
    return X


def _crm(V: np.ndarray) -> np.ndarray:
    """Motion cross-product matrix: crm(V) m = V x m (angular first)."""
    X = np.zeros((6, 6))
    X[:3, :3] = _skew(V[:3])
    X[3:, 3:] = _skew(V[:3])
    X[3:, :3] = _skew(V[3:])
    return X


def spatial_inertia_matrix(pi_b: np.ndarray) -> np.ndarray:
    """Angular-first 6x6 spatial inertia about the body origin, in the body frame.

    Args:
        pi_b: ``[m, hx, hy, hz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` with ``h = m c`` and
            the rotational inertia about the body origin (matrix entries, so
            ``Ixy`` is the (0, 1) entry of the inertia matrix, as in Drake and SDF).

    Returns:
        ``[[I_O, [h]x], [[h]x^T, m 1]]``.
    """
    pi_b = np.asarray(pi_b, dtype=float)
    if pi_b.shape != (10,):
        raise ValueError(f"body parameter vector must have 10 entries, got shape {pi_b.shape}")
    m, h = pi_b[0], pi_b[1:4]
    Ixx, Iyy, Izz, Ixy, Ixz, Iyz = pi_b[4:]
    M = np.zeros((6, 6))
    M[:3, :3] = [[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]]
    M[:3, 3:] = _skew(h)
    M[3:, :3] = _skew(h).T
    M[3:, 3:] = m * np.eye(3)
    return M


def _basis_tensors():
    """Constant tensors turning vectors into matrices with a single matmul."""
    ecrm = np.stack([_crm(e).ravel() for e in np.eye(6)])  # V @ ecrm -> crm(V)
    ecrf = np.stack([(-_crm(e).T).ravel() for e in np.eye(6)])  # V @ ecrf -> crf(V)
    E = np.stack([spatial_inertia_matrix(e) for e in np.eye(10)])  # (10, 6, 6)
    e60 = np.ascontiguousarray(E.transpose(1, 0, 2).reshape(60, 6))  # (E_p x)_i at i*10+p
    e_inertia = np.ascontiguousarray(E.reshape(10, 36))
    # Shift to a point p and reorder to linear first: [s_v + s_w x p; s_w].
    t0 = np.zeros((6, 6))
    t0[:3, 3:] = np.eye(3)
    t0[3:, :3] = np.eye(3)
    tp = np.zeros((3, 36))
    for c in range(3):
        M = np.zeros((6, 6))
        M[:3, :3] = -_skew(np.eye(3)[c])
        tp[c] = M.ravel()
    return ecrm, ecrf, e60, e_inertia, t0.ravel(), tp


_ECRM, _ECRF, _E60, _EINERTIA, _T0, _TP = _basis_tensors()
_PERM6 = np.array([3, 4, 5, 0, 1, 2])
_ROW_P = _PERM6[:, None]
_C1 = np.array([1, 2, 0])
_INV_IDX = np.array([[_PERM6[j] * 6 + _PERM6[i] for j in range(6)] for i in range(6)]).ravel()
_VEE_IDX = np.array([7, 2, 3])  # (2,1), (0,2), (1,0) of a 3x3 skew matrix
_NECRM = -_ECRM
_HECRF = 0.5 * _ECRF
_INVT_IDX = np.array([[_PERM6[i] * 6 + _PERM6[j] for j in range(6)] for i in range(6)]).ravel()


def _k_tensor() -> np.ndarray:
    """(42, 60) tensor: [A, vec(U W^T)] @ T = vec(K), K = E(A) + sym. crf(U) E(W)."""
    E = np.stack([spatial_inertia_matrix(e) for e in np.eye(10)])  # (10, 6, 6)

    def EX(x):  # 6 x 10 matrix with columns E_p x
        return np.einsum("pij,j->ip", E, x)

    T = np.zeros((42, 60))
    for a in range(6):
        T[a] = EX(np.eye(6)[a]).ravel()
        for b in range(6):
            ea, eb = np.eye(6)[a], np.eye(6)[b]
            crf_a, crf_b = -_crm(ea).T, -_crm(eb).T
            T[6 + 6 * a + b] = (0.5 * (crf_a @ EX(eb) + crf_b @ EX(ea))).ravel()
    return T


_KTENSOR = _k_tensor()
_C2 = np.array([2, 0, 1])
_COL_P = _PERM6[None, :]


_check_vector = finite_vector


# --------------------------------------------------------------------------------------
# One arm.
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class ArmChain:
    """Static kinematic/inertial description of one arm extracted from a plant.

    Bodies are the moving bodies of the model instance (everything not welded to the
    world, including welded end bodies such as ``tool``) in topological order.

    Attributes:
        name: Model instance name.
        body_names: Names of the ``b`` bodies, topological order.
        body_indices: Drake ``BodyIndex`` (as int) of each body.
        joint_names: Name of each body's inboard joint.
        parent: ``(b,)`` index of the parent body in this list, ``-1`` for a body whose
            parent is welded to the world (the base).
        joint_type: ``(b,)`` :class:`JointType` codes (int).
        axis: ``(b, 3)`` unit joint axis in the joint's parent frame F (= child frame M);
            zero for welds.
        q_index: ``(b,)`` index, within this arm's generalized coordinates, of the
            coordinate the joint drives (``-1`` for welds).
        X_PF: ``(b, 4, 4)`` pose of the joint frame F in the parent body. For bodies
            with ``parent == -1`` this is already composed with the world pose of the
            base body, i.e. it is ``X_WF``.
        X_CM: ``(b, 4, 4)`` pose of the joint frame M in the child body.
        X_WBase: ``(4, 4)`` world pose of the (welded) base body.
        base_body_name: Name of the base body.
        inertia: ``(b, 10)`` inertial parameters per body (package convention).
        tool: Index of the tool body in the body list.
        n: Number of degrees of freedom.
        b: Number of bodies.
        gravity: ``(3,)`` gravity vector of the plant (world frame).
        position_names: Names of the arm's generalized coordinates in order.
        armature: ``(n,)`` the model's reflected rotor inertia I_a,j of each joint
            (rotor inertia × gear ratio², in the order of the generalized coordinates;
            zero where the model declares none).
        friction: ``(n,)`` the model's viscous joint damping b_j of each joint (joint
            torque −b_j q̇_j in the plant), same order.
        armature_joints: the joints (indices into the generalized coordinates,
            increasing) whose armature is a parameter of P_r (and a column a_j of Y_r).
        friction_joints: likewise for friction (a column v_j of Y_r).
    """

    name: str
    body_names: tuple
    body_indices: tuple
    joint_names: tuple
    parent: np.ndarray
    joint_type: np.ndarray
    axis: np.ndarray
    q_index: np.ndarray
    X_PF: np.ndarray
    X_CM: np.ndarray
    X_WBase: np.ndarray
    base_body_name: str
    inertia: np.ndarray
    tool: int
    n: int
    b: int
    gravity: np.ndarray
    position_names: tuple
    armature: np.ndarray = None
    friction: np.ndarray = None
    armature_joints: tuple = ()
    friction_joints: tuple = ()

    def __post_init__(self):
        for name in ("armature", "friction"):
            value = getattr(self, name)
            value = np.zeros(self.n) if value is None else np.array(value, dtype=float).reshape(-1)
            if value.shape != (self.n,) or not np.all(np.isfinite(value)):
                raise ValueError(f"arm {self.name!r}: {name} must be {self.n} finite values (one per joint), "
                                 f"got {value.tolist()}")
            object.__setattr__(self, name, value)
        layout = self.parameter_layout  # checks the joint indices
        object.__setattr__(self, "armature_joints", layout.armature_joints)
        object.__setattr__(self, "friction_joints", layout.friction_joints)

    @property
    def parameter_layout(self) -> ArmParameterLayout:
        """The arm's block of P_r: its bodies, then its armature and friction joints."""
        return ArmParameterLayout(self.body_names, self.position_names, self.armature_joints, self.friction_joints)

    def ancestors(self, k: int) -> list:
        """Indices of body ``k`` and its ancestors in the arm (excluding the base)."""
        out = []
        while k >= 0:
            out.append(k)
            k = int(self.parent[k])
        return out


def true_parameters(chain: ArmChain) -> np.ndarray:
    """The arm's true parameter vector ``pi`` in the layout ``chain.parameter_layout``
    (:data:`coop_drake.dynamics.robot_parameters.ARM_PARAMETERS`): the 10 inertial
    parameters of each body in body order, then the model's armature of each
    ``armature_joints`` joint, then its friction of each ``friction_joints`` joint."""
    if not chain.parameter_layout.has_joint_terms:
        return chain.inertia.reshape(-1).copy()
    return np.concatenate((chain.inertia.reshape(-1), chain.armature[list(chain.armature_joints)],
                           chain.friction[list(chain.friction_joints)]))


def parameters_to_inertias(pi) -> list:
    """Convert a stacked parameter vector to physical quantities per body.

    Args:
        pi: ``(10 b,)`` parameters ``[m, m c, I_origin]`` per body (body frame).

    Returns:
        A list of ``(mass, com (3,), I_about_com (3, 3))`` per body.

    Raises:
        ValueError: size not a multiple of 10, non-finite entries, mass <= 0.
    """
    pi = np.asarray(pi, dtype=float)
    if pi.ndim != 1 or pi.size % 10 != 0:
        raise ValueError(f"parameter vector size must be a multiple of 10, got shape {pi.shape}")
    if not np.all(np.isfinite(pi)):
        raise ValueError("parameter vector contains NaN or infinite entries")
    out = []
    for k, p in enumerate(pi.reshape(-1, 10)):
        m = p[0]
        if m <= 0:
            raise ValueError(f"body {k}: mass must be positive, got {m}")
        c = p[1:4] / m
        Io = spatial_inertia_matrix(p)[:3, :3]
        Ic = Io - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
        out.append((float(m), c, Ic))
    return out


def inertias_to_parameters(inertias: Sequence) -> np.ndarray:
    """Inverse of :func:`parameters_to_inertias`.

    Args:
        inertias: Sequence of ``(mass, com (3,), I_about_com (3, 3))``.

    Returns:
        ``(10 b,)`` parameter vector.
    """
    out = []
    for k, (m, c, Ic) in enumerate(inertias):
        c = np.asarray(c, dtype=float)
        Ic = np.asarray(Ic, dtype=float)
        if c.shape != (3,) or Ic.shape != (3, 3):
            raise ValueError(f"body {k}: com must have shape (3,) and inertia (3, 3)")
        Io = Ic + m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
        out.append([m, *(m * c), Io[0, 0], Io[1, 1], Io[2, 2], Io[0, 1], Io[0, 2], Io[1, 2]])
    return np.asarray(out, dtype=float).reshape(-1)


# --------------------------------------------------------------------------------------
# A batch of arms.
# --------------------------------------------------------------------------------------
class ArmSet:
    """A batch of ``k`` arms evaluated together.

    Stacked joint vectors (``q``, ``qdot``, ``v``, ``a``, ``s``, torques) have size
    ``n = sum(n_i)`` in arm order (``dof_slices[i]``); stacked parameter vectors have
    size ``n_params = parameter_layout.size`` (``param_slices[i]``), each arm's block laid
    out by its :class:`~coop_drake.dynamics.robot_parameters.ArmParameterLayout` (bodies
    in body order, then armatures, then frictions).

    Internally every arm is padded to ``B = max(b_i) + 1`` body slots; slot 0 is the
    world (identity pose, zero inertia), slot ``s >= 1`` is body ``s - 1``.
    """

    def __init__(self, chains: Sequence[ArmChain]):
        chains = list(chains)
        if not chains:
            raise ValueError("ArmSet needs at least one ArmChain")
        g = chains[0].gravity
        for c in chains:
            if not np.allclose(c.gravity, g):
                raise ValueError("all arms must share the same gravity vector")
        self.chains = tuple(chains)
        self.k = k = len(chains)
        self.n_dofs = tuple(c.n for c in chains)
        self.n_bodies = tuple(c.b for c in chains)
        self.n = int(sum(self.n_dofs))
        #: The stacked P_r's layout (:mod:`coop_drake.dynamics.robot_parameters`).
        self.parameter_layout = layout = RobotParameterLayout([c.parameter_layout for c in chains])
        self.n_params = layout.size
        self.n_max = max(self.n_dofs)
        off = np.concatenate([[0], np.cumsum(self.n_dofs)]).astype(int)
        self.dof_slices = tuple(slice(int(off[i]), int(off[i + 1])) for i in range(k))
        self.param_slices = layout.arm_slices
        # Where each arm's body parameters start in P_r.
        body_start = [sl.start + a.slices()["bodies"].start for sl, a in zip(layout.arm_slices, layout.arms)]
        self.B = B = max(self.n_bodies) + 1
        self.gravity = g.copy()

        P = np.zeros((k, B, 4, 36))
        P[:, :, 0, :] = np.eye(6).ravel()
        parent = np.zeros((k, B), dtype=int)
        S_B = np.zeros((k, B, 6, 1))
        mask = np.zeros((k, B, B))  # mask[i, b, j] = 1: j ancestor-or-self of b
        mask[:, :, 0] = 1.0
        qidx = np.full((k, B), self.n, dtype=int)
        tool = np.zeros(k, dtype=int)
        sel = np.zeros((k, B, self.n_max))
        depth = np.zeros((k, B), dtype=int)
        pi_idx, body_param_idx, tau_idx = [], [], np.zeros(self.n, dtype=int)
        for i, c in enumerate(chains):
            tool[i] = c.tool + 1
            for bb in range(c.b):
                s = bb + 1
                parent[i, s] = c.parent[bb] + 1
                depth[i, s] = depth[i, parent[i, s]] + 1
                XF = _motion_transform(c.X_PF[bb])
                XM = _motion_transform(np.linalg.inv(c.X_CM[bb]))
                a = c.axis[bb]
                Ka = np.zeros((6, 6))
                K2 = np.zeros((6, 6))
                Na = np.zeros((6, 6))
                P[i, s, 0] = (XF @ XM).ravel()
                if c.joint_type[bb] == JointType.REVOLUTE:
                    Ka[:3, :3] = Ka[3:, 3:] = _skew(a)
                    K2[:3, :3] = K2[3:, 3:] = _skew(a) @ _skew(a)
                elif c.joint_type[bb] == JointType.PRISMATIC:
                    Na[3:, :3] = _skew(a)
                # X(q) = P0 + sin q P1 + (1 - cos q) P2 + q P3, stored with coefficients
                # [1, sin q, cos q, q].
                P[i, s, 0] += (XF @ K2 @ XM).ravel()
                P[i, s, 1] = (XF @ Ka @ XM).ravel()
                P[i, s, 2] = -(XF @ K2 @ XM).ravel()
                P[i, s, 3] = (XF @ Na @ XM).ravel()
                # Motion subspace in the child body frame (about the body origin).
                R_CM, p_CM = c.X_CM[bb][:3, :3], c.X_CM[bb][:3, 3]
                aC = R_CM @ a
                if c.joint_type[bb] == JointType.REVOLUTE:
                    S_B[i, s, :3, 0] = aC
                    S_B[i, s, 3:, 0] = np.cross(p_CM, aC)
                elif c.joint_type[bb] == JointType.PRISMATIC:
                    S_B[i, s, 3:, 0] = aC
                for anc in c.ancestors(bb):
                    mask[i, s, anc + 1] = 1.0
                if c.q_index[bb] >= 0:
                    qidx[i, s] = off[i] + c.q_index[bb]
                    tau_idx[off[i] + c.q_index[bb]] = i * B + s
                pi_idx.extend(range((i * B + s) * 10, (i * B + s) * 10 + 10))
                body_param_idx.extend(range(body_start[i] + 10 * bb, body_start[i] + 10 * bb + 10))
            for anc in c.ancestors(c.tool):
                if c.q_index[anc] >= 0:
                    sel[i, anc + 1, c.q_index[anc]] = 1.0
        self._P = P
        self._S_B = S_B
        self._mask = mask
        self._maskT = np.ascontiguousarray(mask.transpose(0, 2, 1))
        # Block-diagonal 2-D versions (one BLAS call for all arms).
        self._mask2 = np.zeros((k * B, k * B))
        for i in range(k):
            self._mask2[i * B:(i + 1) * B, i * B:(i + 1) * B] = mask[i]
        self._mask2T = np.ascontiguousarray(self._mask2.T)
        self._hmask2 = 0.5 * self._mask2
        self._qidx = qidx
        self._sel = sel
        self._pi_idx = np.asarray(pi_idx, dtype=int)
        # Gather map P_hat -> (k, B, 10) slots; unused slots read the trailing zero of _pext.
        self._body_param_idx = np.asarray(body_param_idx, dtype=int)
        pgather = np.full(k * B * 10, self.n_params, dtype=int)
        pgather[self._pi_idx] = self._body_param_idx
        self._pgather = pgather
        # The joint terms: stacked joints with an armature (friction) parameter and its index in P_r.
        joint_params = layout.joint_parameter_index()
        self._has_joint_terms = layout.has_joint_terms
        self._armature_joints = np.flatnonzero(joint_params[0] >= 0)
        self._armature_params = joint_params[0, self._armature_joints]
        self._friction_joints = np.flatnonzero(joint_params[1] >= 0)
        self._friction_params = joint_params[1, self._friction_joints]
        self._pext = np.zeros(self.n_params + 1)
        self._tau_idx = tau_idx
        # Pointer-jumping schedule over flat slot indices (k * B).
        flat_parent = (parent + B * np.arange(k)[:, None]).reshape(-1)
        ptrs, ptr = [], flat_parent.copy()
        rounds = int(np.ceil(np.log2(max(2, depth.max()))))
        if 2 ** rounds < depth.max():
            rounds += 1
        for _ in range(rounds):
            ptrs.append(ptr.copy())
            ptr = ptr[ptr]
        self._ptrs = tuple(ptrs)
        self._tool_flat = tool + B * np.arange(k)
        self._qbuf = np.zeros((2, self.n + 1))
        self._dbuf = np.zeros((3, self.n + 1))
        self._dbuf[0, self.n] = 1.0  # "acceleration" of the gravity pseudo-joint (slot 0)
        self._qidx[:, 0] = self.n
        self._S_B[:, 0, 3:, 0] = -g  # slot 0: base acceleration a_grav = [0; -g]
        self._kbuf = np.zeros((k, B, 42))
        self._kbuf_outer = self._kbuf[..., 6:].reshape(k, B, 6, 6)
        if not np.shares_memory(self._kbuf_outer, self._kbuf):  # pragma: no cover
            raise RuntimeError("internal error: K buffer view is not a view")
        self._coef = np.zeros((k, B, 1, 4))
        self._coef[..., 0, 0] = 1.0


    def true_parameters(self) -> np.ndarray:
        """Stacked true parameters of all arms, size ``n_params`` (see :func:`true_parameters`)."""
        return np.concatenate([true_parameters(c) for c in self.chains])

    def split_dofs(self, x) -> list:
        """Split a stacked joint-space vector into per-arm pieces."""
        return [x[sl] for sl in self.dof_slices]

    def kinematics(self, q, qdot) -> "ArmSetState":
        """Evaluate all state-dependent quantities at ``(q, qdot)``.

        Args:
            q: ``(n,)`` stacked joint positions.
            qdot: ``(n,)`` stacked joint velocities.

        Returns:
            :class:`ArmSetState`.

        Raises:
            ValueError: wrong sizes or non-finite entries.
        """
        n = self.n
        qb = self._qbuf
        try:
            qb[0, :n] = q
            qb[1, :n] = qdot
        except (ValueError, TypeError):
            _check_vector("q", q, n)
            _check_vector("qdot", qdot, n)
            raise
        if type(q) is not np.ndarray or type(qdot) is not np.ndarray or q.shape != (n,) \
                or qdot.shape != (n,) or not math.isfinite(qb.sum()):
            _check_vector("q", q, n)
            _check_vector("qdot", qdot, n)
        return ArmSetState(self, qb[:, self._qidx])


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

    def __init__(self, arm_set: ArmSet, qs: np.ndarray):
        A = arm_set
        k, B = A.k, A.B
        self.arm_set = A
        q, u = qs[0], qs[1]
        coef = A._coef
        np.sin(q, out=coef[..., 0, 1])
        np.cos(q, out=coef[..., 0, 2])
        coef[..., 0, 3] = q
        X = (coef @ A._P).reshape(k * B, 6, 6)  # joint-local transforms X_{parent, i}(q)
        for ptr in A._ptrs:  # pointer jumping: X_{anc(i), i} <- X_{anc(anc(i)), anc(i)} X
            X = X.take(ptr, axis=0) @ X
        X2 = X.reshape(k * B, 36)
        X = X.reshape(k, B, 6, 6)
        self.X_W = X
        # X^-1 = P X^T P with P swapping the angular and linear halves.
        XinvT = X2.take(_INVT_IDX, axis=1).reshape(k, B, 6, 6)
        self._XinvT = XinvT
        S = (X @ A._S_B)[..., 0]  # (k, B, 6) world-origin motion subspaces S_j
        self.S = S
        ncrmS = S.reshape(k * B, 6).dot(_NECRM).reshape(k, B, 6, 6)  # m -> m x S_j
        self._ncrmS = ncrmS
        Vu = A._mask2.dot((S * u[..., None]).reshape(k * B, 6)).reshape(k, B, 6)  # V_b = sum_{j<=b} S_j qdot_j
        self._Vu = Vu
        Sdot = (ncrmS @ Vu[..., None])[..., 0]  # dS_j/dt = V_j x S_j
        self.Sdot = Sdot
        self._u = u[..., None]
        VuB = (Vu[:, :, None, :] @ XinvT).reshape(k, B, 6)  # body-frame twists X^-1 V
        self._VuB = VuB
        self._R_tool = self._p_tool = self._twist_tool = None  # computed when first asked for

    def _tool_pose(self):
        A = self.arm_set
        Xt = self.X_W.reshape(A.k * A.B, 6, 6).take(A._tool_flat, axis=0)
        R = Xt[:, :3, :3]
        px = (Xt[:, 3:, :3] @ R.swapaxes(-1, -2)).reshape(A.k, 9)
        self._R_tool = R
        self._p_tool = px.take(_VEE_IDX, axis=1)

    @property
    def R_tool(self) -> np.ndarray:
        """``(k, 3, 3)`` world orientation of each tool frame."""
        if self._R_tool is None:
            self._tool_pose()
        return self._R_tool

    @property
    def p_tool(self) -> np.ndarray:
        """``(k, 3)`` world position of each tool frame origin."""
        if self._p_tool is None:
            self._tool_pose()
        return self._p_tool

    @property
    def twist_tool(self) -> np.ndarray:
        """``(k, 6)`` tool twist ``[v; w]`` (world frame, at the tool origin)."""
        if self._twist_tool is None:
            A = self.arm_set
            # Body-frame [w_B; v_B] rotated to the world, reordered to [v; w].
            wv = self.R_tool @ self._VuB.reshape(A.k * A.B, 2, 3).take(A._tool_flat, axis=0).swapaxes(-1, -2)
            self._twist_tool = wv[:, :, ::-1].swapaxes(-1, -2).reshape(A.k, 6)
        return self._twist_tool


    # ---- Jacobians -------------------------------------------------------------------
    def _shift(self, p_W):
        p_W = np.asarray(p_W, dtype=float)
        k = self.arm_set.k
        if p_W.shape != (k, 3):
            raise ValueError(f"p_W must have shape ({k}, 3), got {p_W.shape}")
        # A sum of finite floats is finite unless it overflows; only then check entry-wise.
        if not math.isfinite(sum(p_W.ravel().tolist())) and not np.all(np.isfinite(p_W)):
            raise ValueError("p_W contains NaN or infinite entries")
        T = p_W @ _TP
        T += _T0
        return T.reshape(k, 6, 6)

    def point_jacobian(self, p_W) -> np.ndarray:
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

    def point_jacobian_dot(self, p_W) -> np.ndarray:
        """Exact time derivative of :meth:`point_jacobian` (the point moves with the tool).

        Args:
            p_W: ``(k, 3)`` current world positions of the points.

        Returns:
            ``(k, 6, n_max)`` array, same layout as :meth:`point_jacobian`.
        """
        T = self._shift(p_W)
        Vt = self._Vu.reshape(-1, 6).take(self.arm_set._tool_flat, axis=0)  # tool twist
        pdot = (T[:, :3, :] @ Vt[..., None])[..., 0]  # velocity of the point
        Tdot = (pdot @ _TP).reshape(-1, 6, 6)
        return (T @ self.Sdot.swapaxes(-1, -2) + Tdot @ self.S.swapaxes(-1, -2)) @ self.arm_set._sel

    def point_jacobian_and_dot(self, p_W):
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
        pdot = (T[:, :3, :] @ Vt[..., None])[..., 0]  # velocity of the point
        Tdot = (pdot @ _TP).reshape(-1, 6, 6)
        J = (T @ St) @ A._sel
        Jdot = (T @ self.Sdot.swapaxes(-1, -2) + Tdot @ St) @ A._sel
        return J, Jdot

    def tool_jacobian(self) -> np.ndarray:
        """Jacobian of the tool frame origin, ``(k, 6, n_max)`` (see point_jacobian)."""
        return self.point_jacobian(self.p_tool)

    # ---- Dynamics --------------------------------------------------------------------
    def _body_quantities(self, v, a, s):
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
        K = buf.reshape(k * B, 42).dot(_KTENSOR).reshape(k, B, 6, 10)
        return K, R[:, :, 2]

    def _validate(self, v, a, s):
        n = self.arm_set.n
        _check_vector("v", v, n)
        _check_vector("a", a, n)
        if s is not None:
            _check_vector("s", s, n)

    def dynamics_products(self, v, a, P_hat, s):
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

    def regressor(self, v, a) -> np.ndarray:
        """Full block-diagonal regressor ``Y_r(q, qdot, v, a)``, ``(n, n_params)``.

        ``Y_r pi = D(q) a + C(q, qdot) v + G_r(q) + B v`` (eqs. (3), (17)), ``C`` the
        Christoffel factorisation, ``D`` including the modelled armatures and ``B``
        the diagonal of the modelled viscous frictions: an armature parameter of
        joint j has the column ``a_j e_j``, a friction parameter ``v_j e_j``.
        """
        A = self.arm_set
        k, B = A.k, A.B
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

    def inverse_dynamics(self, v, a, P) -> np.ndarray:
        """``Y_r(q, qdot, v, a) P`` only (e.g. with the true parameters)."""
        return self.dynamics_products(v, a, P, np.zeros(self.arm_set.n))[0]
