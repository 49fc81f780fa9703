"""The plain-array description of serial robot arms: one arm (:class:`ArmChain`, its
bodies, joints and inertial parameters, extracted from a Drake ``MultibodyPlant`` by
:mod:`coop_drake.plant.arm_model`), its parameter vector (:func:`true_parameters`,
:func:`parameters_to_inertias`, :func:`inertias_to_parameters`), and a batch of k arms
(:class:`ArmSet`) laid out as arrays shaped ``(k, slots, ...)`` for the batched engine of
:mod:`coop_drake.dynamics.arm_set_state` (:meth:`ArmSet.kinematics` gives its
:class:`~coop_drake.dynamics.arm_set_state.ArmSetState`): forward kinematics of the
``tool`` frame, its twist, point Jacobians and their time derivatives; the two regressor
products ``Y_r(q, qdot, v, a) @ P_hat`` and ``Y_r(q, qdot, v, a).T @ s`` of the adaptive
law (44), (46) without forming ``Y_r``; the full block-diagonal regressor ``Y_r`` of
eq. (17) (property P4) for tests and identification. The spatial algebra they use is in
:mod:`coop_drake.dynamics.spatial_algebra`.

Each arm's block of the parameter vector is laid out by
:mod:`coop_drake.dynamics.robot_parameters`: the bodies' 10 inertial parameters each,
then the armatures I_a,j and the viscous frictions b_j of the chosen joints. Those
add ``I_a,j a_j + b_j v_j`` to joint j's torque (Y_r gets the columns ``a_j`` and
``v_j``); the Newton–Euler pass of the engine computes the bodies' part.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from coop_drake.dynamics.arm_set_state import ArmSetState
from coop_drake.dynamics.robot_parameters import ArmParameterLayout, RobotParameterLayout
from coop_drake.dynamics.spatial_algebra import motion_transform, spatial_inertia_matrix
from coop_drake.geometry.rotation import hat
from coop_drake.numerics.array_types import ArrayLike, FloatArray, IntArray
from coop_drake.numerics.checks import finite_vector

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
    def from_type_name(cls, type_name: str) -> JointType:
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
    body_names: tuple[str, ...]
    body_indices: tuple[int, ...]
    joint_names: tuple[str, ...]
    parent: IntArray
    joint_type: IntArray
    axis: FloatArray
    q_index: IntArray
    X_PF: FloatArray
    X_CM: FloatArray
    X_WBase: FloatArray
    base_body_name: str
    inertia: FloatArray
    tool: int
    n: int
    b: int
    gravity: FloatArray
    position_names: tuple[str, ...]
    # None: zeros; __post_init__ sets an (n,) float array
    armature: FloatArray = None  # type: ignore[assignment]  # the declared type is the attribute's after __post_init__
    friction: FloatArray = None  # type: ignore[assignment]  # likewise
    armature_joints: tuple[int, ...] = ()
    friction_joints: tuple[int, ...] = ()

    def __post_init__(self) -> None:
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

    def ancestors(self, k: int) -> list[int]:
        """Indices of body ``k`` and its ancestors in the arm (excluding the base)."""
        out: list[int] = []
        while k >= 0:
            out.append(k)
            k = int(self.parent[k])
        return out


def true_parameters(chain: ArmChain) -> FloatArray:
    """The arm's true parameter vector ``pi`` in the layout ``chain.parameter_layout``
    (:data:`coop_drake.dynamics.robot_parameters.ARM_PARAMETERS`): the 10 inertial
    parameters of each body in body order, then the model's armature of each
    ``armature_joints`` joint, then its friction of each ``friction_joints`` joint."""
    if not chain.parameter_layout.has_joint_terms:
        return chain.inertia.reshape(-1).copy()
    return np.concatenate((chain.inertia.reshape(-1), chain.armature[list(chain.armature_joints)],
                           chain.friction[list(chain.friction_joints)]))


def parameters_to_inertias(pi: ArrayLike) -> list[tuple[float, FloatArray, FloatArray]]:
    """Convert a stacked parameter vector to physical quantities per body.

    Args:
        pi: ``(10 b,)`` parameters ``[m, m c, I_origin]`` per body (body frame).

    Returns:
        A list of ``(mass, com (3,), I_about_com (3, 3))`` per body.

    Raises:
        ValueError: size not a multiple of 10, non-finite entries, mass <= 0.
    """
    params: FloatArray = np.asarray(pi, dtype=float)
    if params.ndim != 1 or params.size % 10 != 0:
        raise ValueError(f"parameter vector size must be a multiple of 10, got shape {params.shape}")
    if not np.all(np.isfinite(params)):
        raise ValueError("parameter vector contains NaN or infinite entries")
    out: list[tuple[float, FloatArray, FloatArray]] = []
    for k, p in enumerate(params.reshape(-1, 10)):
        m = p[0]
        if m <= 0:
            raise ValueError(f"body {k}: mass must be positive, got {m}")
        c = p[1:4] / m
        Io = spatial_inertia_matrix(p)[:3, :3]
        Ic = Io - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
        out.append((float(m), c, Ic))
    return out


def inertias_to_parameters(inertias: Sequence[tuple[float, ArrayLike, ArrayLike]]) -> FloatArray:
    """Inverse of :func:`parameters_to_inertias`.

    Args:
        inertias: Sequence of ``(mass, com (3,), I_about_com (3, 3))``.

    Returns:
        ``(10 b,)`` parameter vector.
    """
    out: list[list[Any]] = []
    for k, (m, com, I_com) in enumerate(inertias):
        c: FloatArray = np.asarray(com, dtype=float)
        Ic: FloatArray = np.asarray(I_com, dtype=float)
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

    def __init__(self, chains: Sequence[ArmChain]) -> None:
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
        pi_idx: list[int] = []
        body_param_idx: list[int] = []
        tau_idx = np.zeros(self.n, dtype=int)
        for i, c in enumerate(chains):
            tool[i] = c.tool + 1
            for bb in range(c.b):
                s = bb + 1
                parent[i, s] = c.parent[bb] + 1
                depth[i, s] = depth[i, parent[i, s]] + 1
                XF = motion_transform(c.X_PF[bb])
                XM = motion_transform(np.linalg.inv(c.X_CM[bb]))
                a = c.axis[bb]
                Ka = np.zeros((6, 6))
                K2 = np.zeros((6, 6))
                Na = np.zeros((6, 6))
                P[i, s, 0] = (XF @ XM).ravel()
                if c.joint_type[bb] == JointType.REVOLUTE:
                    Ka[:3, :3] = Ka[3:, 3:] = hat(a)
                    K2[:3, :3] = K2[3:, 3:] = hat(a) @ hat(a)
                elif c.joint_type[bb] == JointType.PRISMATIC:
                    Na[3:, :3] = hat(a)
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


    def true_parameters(self) -> FloatArray:
        """Stacked true parameters of all arms, size ``n_params`` (see :func:`true_parameters`)."""
        return np.concatenate([true_parameters(c) for c in self.chains])

    def split_dofs(self, x: FloatArray) -> list[FloatArray]:
        """Split a stacked joint-space vector into per-arm pieces."""
        return [x[sl] for sl in self.dof_slices]

    def kinematics(self, q: ArrayLike, qdot: ArrayLike) -> ArmSetState:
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
            finite_vector("q", q, n)
            finite_vector("qdot", qdot, n)
            raise
        if type(q) is not np.ndarray or type(qdot) is not np.ndarray or q.shape != (n,) \
                or qdot.shape != (n,) or not math.isfinite(qb.sum()):
            finite_vector("q", q, n)
            finite_vector("qdot", qdot, n)
        return ArmSetState(self, qb[:, self._qidx])
