"""The kinematic and inertial model of an arm, read from a Drake ``MultibodyPlant``.

:func:`arm_chain_from_plant` turns one model instance of a finalized plant into the
plain-array :class:`~coop_drake.dynamics.arm_chain.ArmChain` that the dynamics and
law layers compute with (they never see a plant).
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JointIndex

from coop_drake.dynamics.arm_chain import ArmChain, ArmSet, JointType
from coop_drake.dynamics.robot_parameters import modelled_joints

__all__ = ["arm_chain_from_plant", "arm_set_from_plant", "arm_chain_of"]


def _pose_to_matrix(X) -> np.ndarray:
    return np.asarray(X.GetAsMatrix4(), dtype=float)


def arm_chain_from_plant(plant, model_instance, tool_body: str = "tool", context=None, *,
                         armature: str = "auto", friction: str = "auto") -> ArmChain:
    """Extract one arm from a finalized (double) ``MultibodyPlant``.

    Besides the bodies' inertias it reads, per joint, the reflected rotor inertia of the
    joint's actuator (``JointActuator.calc_reflected_inertia``: rotor inertia × gear
    ratio², zero for a joint without an actuator) and the joint's viscous damping
    (``Joint.GetDampingVector``): Drake adds the first to the diagonal of the mass
    matrix and applies the second as the torque −b q̇.

    Args:
        plant: Finalized ``MultibodyPlant`` containing the arm, its base welded to
            the world.
        model_instance: The arm's ``ModelInstanceIndex``.
        tool_body: Name of the body (in this instance) whose frame is the tool frame.
        context: Optional plant context to read inertias, reflected inertias and
            damping from (default: the plant's default values).
        armature: which joints get an armature parameter in P_r
            (:func:`coop_drake.dynamics.robot_parameters.modelled_joints`): ``"auto"``
            (those whose reflected inertia is nonzero), ``"all"`` or ``"none"``.
        friction: likewise for the viscous friction (``"auto"``: nonzero damping).

    Returns:
        The arm description.

    Raises:
        ValueError: plant not finalized, unsupported joint types, quaternion joints,
            missing tool body, no moving bodies, bodies not forming a tree rooted
            at the world-welded base, an unknown ``armature`` / ``friction`` rule.
    """
    if not plant.is_finalized():
        raise ValueError("arm_chain_from_plant needs a finalized MultibodyPlant")
    nq_i = plant.num_positions(model_instance)
    nv_i = plant.num_velocities(model_instance)
    if nq_i != nv_i:
        raise ValueError(
            f"model instance {plant.GetModelInstanceName(model_instance)!r} has "
            f"{nq_i} positions but {nv_i} velocities (quaternion/ball joints are "
            "not supported)")
    if context is None:
        context = plant.CreateDefaultContext()
    welded = {int(bd.index()) for bd in plant.GetBodiesWeldedTo(plant.world_body())}
    inst_bodies = [int(i) for i in plant.GetBodyIndices(model_instance)]
    moving = [i for i in inst_bodies if i not in welded]
    if not moving:
        raise ValueError("the model instance has no bodies that move relative to the world")
    inboard = {}
    for ji in range(plant.num_joints()):
        from pydrake.multibody.tree import JointIndex

        jt = plant.get_joint(JointIndex(ji))
        c = int(jt.child_body().index())
        if c in moving:
            inboard[c] = jt
    sel_q = plant.GetPositionsFromArray(
        model_instance, np.arange(plant.num_positions(), dtype=float)).astype(int)
    sel_v = plant.GetVelocitiesFromArray(
        model_instance, np.arange(plant.num_velocities(), dtype=float)).astype(int)
    # Topological order.
    order, done = [], set()
    pending = sorted(moving)
    while pending:
        progressed = False
        for bi in list(pending):
            if bi not in inboard:
                raise ValueError(f"body {plant.get_body(BodyIndex(bi)).name()!r} has no inboard joint")
            par = int(inboard[bi].parent_body().index())
            if par in welded or par in done:
                order.append(bi)
                done.add(bi)
                pending.remove(bi)
                progressed = True
            elif par not in moving:
                raise ValueError(
                    f"body {plant.get_body(BodyIndex(bi)).name()!r} hangs from body "
                    f"{plant.get_body(BodyIndex(par)).name()!r}, which is neither in the "
                    "arm nor welded to the world")
        if not progressed:
            raise ValueError("the arm's bodies do not form a tree")
    pos = {bi: k for k, bi in enumerate(order)}
    b = len(order)
    parent = np.full(b, -1, dtype=int)
    jtype = np.zeros(b, dtype=int)
    axis = np.zeros((b, 3))
    qidx = np.full(b, -1, dtype=int)
    X_PF = np.zeros((b, 4, 4))
    X_CM = np.zeros((b, 4, 4))
    inertia = np.zeros((b, 10))
    names, jnames = [], []
    base_name, X_WBase = None, None
    for k, bi in enumerate(order):
        jt = inboard[bi]
        body = plant.get_body(BodyIndex(bi))
        names.append(body.name())
        jnames.append(jt.name())
        try:
            jtype[k] = JointType.from_type_name(jt.type_name())
        except ValueError as e:
            raise ValueError(f"joint {jt.name()!r}: {e}") from None
        pb = jt.parent_body()
        X_PF[k] = _pose_to_matrix(jt.frame_on_parent().GetFixedPoseInBodyFrame())
        X_CM[k] = _pose_to_matrix(jt.frame_on_child().GetFixedPoseInBodyFrame())
        if jtype[k] == JointType.WELD:  # a weld holds M at a fixed X_FM (identity from SDF/URDF, not from WeldFrames)
            X_PF[k] = X_PF[k] @ _pose_to_matrix(jt.X_FM())
        if int(pb.index()) in pos:
            parent[k] = pos[int(pb.index())]
        else:
            X_WP = _pose_to_matrix(plant.EvalBodyPoseInWorld(context, pb))
            X_PF[k] = X_WP @ X_PF[k]
            if base_name is None:
                base_name, X_WBase = pb.name(), X_WP
        if jtype[k] == JointType.REVOLUTE:
            axis[k] = np.asarray(jt.revolute_axis(), dtype=float)
        elif jtype[k] == JointType.PRISMATIC:
            axis[k] = np.asarray(jt.translation_axis(), dtype=float)
        if jtype[k] != JointType.WELD:
            qs = np.flatnonzero(sel_q == jt.position_start())
            vs = np.flatnonzero(sel_v == jt.velocity_start())
            if qs.size != 1 or vs.size != 1 or qs[0] != vs[0]:
                raise ValueError(f"joint {jt.name()!r}: position/velocity index mismatch")
            qidx[k] = int(qs[0])
        M = body.CalcSpatialInertiaInBodyFrame(context)
        m = float(M.get_mass())
        inertia[k, 0] = m
        inertia[k, 1:4] = m * np.asarray(M.get_com(), dtype=float)
        Io = np.asarray(M.CalcRotationalInertia().CopyToFullMatrix3(), dtype=float)
        inertia[k, 4:] = [Io[0, 0], Io[1, 1], Io[2, 2], Io[0, 1], Io[0, 2], Io[1, 2]]
    if tool_body not in names:
        raise ValueError(
            f"tool body {tool_body!r} is not a moving body of model instance "
            f"{plant.GetModelInstanceName(model_instance)!r} (bodies: {names})")
    n = int(nq_i)
    if sorted(qidx[qidx >= 0].tolist()) != list(range(n)):
        raise ValueError("the arm's joints do not cover all its generalized coordinates")
    pnames = [None] * n
    reflected_inertia, damping = np.zeros(n), np.zeros(n)
    actuated = {int(plant.get_joint_actuator(a).joint().index()): plant.get_joint_actuator(a)
                for a in plant.GetJointActuatorIndices(model_instance)}
    for k in range(b):
        if qidx[k] >= 0:
            pnames[qidx[k]] = jnames[k]
            joint = inboard[order[k]]
            if int(joint.index()) in actuated:
                reflected_inertia[qidx[k]] = actuated[int(joint.index())].calc_reflected_inertia(context)
            damping[qidx[k]] = joint.GetDampingVector(context)[0]
    return ArmChain(
        name=plant.GetModelInstanceName(model_instance),
        body_names=tuple(names),
        body_indices=tuple(order),
        joint_names=tuple(jnames),
        parent=parent,
        joint_type=jtype,
        axis=axis,
        q_index=qidx,
        X_PF=X_PF,
        X_CM=X_CM,
        X_WBase=X_WBase,
        base_body_name=base_name,
        inertia=inertia,
        tool=names.index(tool_body),
        n=n,
        b=b,
        gravity=np.asarray(plant.gravity_field().gravity_vector(), dtype=float).copy(),
        position_names=tuple(pnames),
        armature=reflected_inertia,
        friction=damping,
        armature_joints=modelled_joints(armature, reflected_inertia, "armature"),
        friction_joints=modelled_joints(friction, damping, "friction"),
    )


def arm_set_from_plant(plant, model_instances, tool_body: str = "tool", *, armature: str = "auto",
                       friction: str = "auto") -> ArmSet:
    """Convenience: one :class:`ArmChain` per model instance of ``plant`` (``armature``,
    ``friction`` as in :func:`arm_chain_from_plant`, for every arm)."""
    return ArmSet([arm_chain_from_plant(plant, mi, tool_body, armature=armature, friction=friction)
                   for mi in model_instances])


def arm_chain_of(plant: MultibodyPlant, tool_body: str = "tool", *, armature: str = "auto",
                 friction: str = "auto") -> ArmChain:
    """The :class:`ArmChain` of an arm-only controller plant (its one arm model instance;
    ``armature``, ``friction`` as in :func:`arm_chain_from_plant`)."""
    return arm_chain_from_plant(plant, _arm_instance(plant), tool_body=tool_body, armature=armature,
                                friction=friction)


def _arm_instance(plant: MultibodyPlant):
    """The one model instance of an arm-only plant that has joints with dofs."""
    instances = {
        plant.get_joint(j).model_instance()
        for j in plant.GetJointIndices()
        if plant.get_joint(j).num_velocities() > 0
    }
    if len(instances) != 1:
        raise ValueError(
            f"an arm controller plant must hold exactly one arm model instance with joints; found {len(instances)}"
        )
    return instances.pop()
