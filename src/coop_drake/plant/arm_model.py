"""The kinematic and inertial model of an arm, read from a Drake ``MultibodyPlant``.

:func:`arm_chain_from_plant` turns one model instance of a finalized plant into the
plain-array :class:`~coop_drake.dynamics.arm_chain.ArmChain` that the dynamics and
law layers compute with (they never see a plant).

The controller's model of an arm is a plant of its own: the arm alone, continuous,
unconstrained, its base welded at its true pose. :func:`arm_controller_plant_from_model`
builds one from a model file and a base pose; :func:`arm_controller_plants` builds
them for the arms of a plant you assembled yourself (base poses and gravity read
from it, the result checked against it).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JointIndex

from coop_drake.dynamics.arm_chain import ArmChain, ArmSet, JointType
from coop_drake.dynamics.robot_parameters import modelled_joints
from coop_drake.errors import ConfigurationError
from coop_drake.plant.arm_stack import arm_joints, check_finalized_plant, model_instance

__all__ = [
    "arm_chain_from_plant",
    "arm_set_from_plant",
    "arm_chain_of",
    "arm_controller_plant_from_model",
    "arm_controller_plants",
    "MIN_ARM_JOINTS",
]

#: An arm needs at least this many joints to hold a 6-DOF grasp.
MIN_ARM_JOINTS = 6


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
    base_name: str | None = None
    X_WBase: Any = None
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
        if jtype[k] == JointType.WELD and not jt.X_FM().IsExactlyIdentity():
            # A weld's own fixed pose X_FM (parsed model files put it into the parent
            # frame, leaving X_FM = I; a WeldJoint built in code may not): fold it into X_PF.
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
    pnames: list[Any] = [None] * n  # each set below: the joints cover all n coordinates (checked above)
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
    # order[0] hangs from a body welded to the world (moving is not empty), which set both
    assert base_name is not None and X_WBase is not None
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


def arm_controller_plant_from_model(model_file, X_WBase: RigidTransform, *, gravity=None, base_body: str | None = None,
                                    name: str | None = None) -> MultibodyPlant:
    """The controller's model of one arm: the arm of ``model_file`` alone, its base welded at X_WBase.

    A finalized CONTINUOUS (time_step = 0) plant with no load and no constraint, as
    :class:`~coop_drake.systems.controller.AdaptiveCooperativeController` needs for
    each arm (its ``arm_plants``); the controller reads its kinematics and body
    structure, so its base pose and gravity must be those of the simulated arm.

    Args:
        model_file: path of the arm's model file (SDFormat/URDF holding one model),
            e.g. ``coop_drake.model_path("iiwa14.sdf")``.
        X_WBase: the pose of the base body in the world.
        gravity: gravity vector (3,); Drake's default (0, 0, -9.81) if None.
        base_body: the body welded to the world; the model's first body if None.
        name: the model instance's name (default: the model's own).

    Raises:
        ConfigurationError: a missing file, a file with other than one model, an
            unknown base body, a bad gravity vector, an arm with fewer than
            :data:`MIN_ARM_JOINTS` joints or with joints other than 1-DOF.
    """
    path = os.fspath(model_file)
    if not os.path.isfile(path):
        raise ConfigurationError(f"arm model file {path!r} does not exist")
    if not isinstance(X_WBase, RigidTransform):
        raise ConfigurationError(f"X_WBase must be a pydrake RigidTransform, got {type(X_WBase).__name__}")
    plant = MultibodyPlant(time_step=0.0)
    instances = Parser(plant).AddModels(path)
    if len(instances) != 1:
        raise ConfigurationError(f"arm model file {path!r} holds {len(instances)} models, need exactly 1")
    (instance,) = instances
    if name is not None:
        plant.RenameModelInstance(instance, name)
    label = plant.GetModelInstanceName(instance)
    if base_body is None:
        base = plant.get_body(plant.GetBodyIndices(instance)[0])
    elif plant.HasBodyNamed(base_body, instance):
        base = plant.GetBodyByName(base_body, instance)
    else:
        bodies = [plant.get_body(b).name() for b in plant.GetBodyIndices(instance)]
        raise ConfigurationError(f"arm {label!r}: no base body {base_body!r} in {path!r} (bodies: {bodies})")
    plant.WeldFrames(plant.world_frame(), base.body_frame(), X_WBase)
    if gravity is not None:
        g = np.asarray(gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ConfigurationError(f"gravity must be 3 finite numbers, got {gravity!r}")
        plant.mutable_gravity_field().set_gravity_vector(g)
    plant.Finalize()
    n = plant.num_positions()
    if n < MIN_ARM_JOINTS:
        raise ConfigurationError(
            f"arm {label!r} ({path}) has {n} joints; at least {MIN_ARM_JOINTS} are needed to hold a rigid grasp"
        )
    arm_joints(plant, instance)
    return plant


def arm_controller_plants(plant: MultibodyPlant, arm_instances: Sequence, model_files) -> list[MultibodyPlant]:
    """The controller's arm models (``arm_plants``) for the arms of a plant you built.

    For each arm: its model file parsed alone by :func:`arm_controller_plant_from_model`,
    with the model instance's name in ``plant``, the base body that ``plant`` welds
    to the world (the arm's root body) welded at the pose it has in ``plant``, and
    ``plant``'s gravity. Each model is checked against ``plant``: the same movable
    joints, and every body at the same pose (1e-9 m, 1e-9 rad) at a test posture.

    Args:
        plant: the finalized plant holding the arms (any time step).
        arm_instances: per arm, its ModelInstanceIndex or name, in the stacked order.
        model_files: per arm, the model file the arm was parsed from; one path for
            all arms if they share it.

    Raises:
        ConfigurationError: not a finalized plant; sizes; an unknown instance; an
            arm whose root body is not welded to the world; a model file that is not
            the arm's (different joints or kinematics), naming the arm.
    """
    check_finalized_plant(plant, "arm_controller_plants")
    if isinstance(model_files, (str, os.PathLike)):
        model_files = [model_files] * len(arm_instances)
    if len(model_files) != len(arm_instances):
        raise ConfigurationError(f"{len(arm_instances)} arm instances but {len(model_files)} model files")
    context = plant.CreateDefaultContext()
    out = []
    for instance, path in zip(arm_instances, model_files):
        instance = model_instance(plant, instance)
        name = plant.GetModelInstanceName(instance)
        base = _root_body(plant, instance, name)
        arm_plant = arm_controller_plant_from_model(
            path, plant.EvalBodyPoseInWorld(context, base), gravity=plant.gravity_field().gravity_vector(),
            base_body=base.name(), name=name,
        )
        _check_same_arm(plant, instance, arm_plant, name, path)
        out.append(arm_plant)
    return out


def _root_body(plant: MultibodyPlant, instance, name: str):
    """The model instance's one body whose inboard joint comes from outside the instance;
    it must be welded to the world."""
    inside = {int(b) for b in plant.GetBodyIndices(instance)}
    parent = {int(plant.get_joint(j).child_body().index()): int(plant.get_joint(j).parent_body().index())
              for j in plant.GetJointIndices()}
    roots = [b for b in sorted(inside) if parent.get(b) not in inside]
    if len(roots) != 1:
        raise ConfigurationError(f"arm {name!r}: {len(roots)} root bodies, need one chain from a base body")
    base = plant.get_body(BodyIndex(roots[0]))
    welded = {int(b.index()) for b in plant.GetBodiesWeldedTo(plant.world_body())}
    if roots[0] not in welded:
        raise ConfigurationError(
            f"arm {name!r}: its base body {base.name()!r} is not welded to the world "
            "(weld it with plant.WeldFrames(plant.world_frame(), base.body_frame(), X_WBase))"
        )
    return base


def _check_same_arm(plant: MultibodyPlant, instance, arm_plant: MultibodyPlant, name: str, path) -> None:
    """Raises unless arm_plant has the arm's movable joints and, at a test posture,
    every body of the arm at the pose it has in plant."""
    joints = {j.name(): j for j in arm_joints(plant, instance)}
    model = {j.name(): j for j in arm_joints(arm_plant, arm_plant.GetModelInstanceByName(name))}
    if sorted(joints) != sorted(model):
        raise ConfigurationError(
            f"arm {name!r}: model file {os.fspath(path)!r} has the movable joints {sorted(model)}, "
            f"the arm in the plant {sorted(joints)}: not the arm's model file"
        )
    context, arm_context = plant.CreateDefaultContext(), arm_plant.CreateDefaultContext()
    q, q_arm = plant.GetPositions(context), arm_plant.GetPositions(arm_context)
    for k, joint_name in enumerate(sorted(joints)):
        q[joints[joint_name].position_start()] = q_arm[model[joint_name].position_start()] = 0.3 * np.sin(k + 1.0)
    plant.SetPositions(context, q)  # a posture away from the zero configuration
    arm_plant.SetPositions(arm_context, q_arm)
    for b in arm_plant.GetBodyIndices(arm_plant.GetModelInstanceByName(name)):
        body = arm_plant.get_body(b)
        if not plant.HasBodyNamed(body.name(), instance):
            raise ConfigurationError(
                f"arm {name!r}: model file {os.fspath(path)!r} has a body {body.name()!r} that the arm in the plant "
                "lacks: not the arm's model file"
            )
        X_arm = arm_plant.EvalBodyPoseInWorld(arm_context, body)
        X = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName(body.name(), instance))
        dp = float(np.linalg.norm(X.translation() - X_arm.translation()))
        da = float((X.rotation().inverse() @ X_arm.rotation()).ToAngleAxis().angle())
        if dp > 1e-9 or da > 1e-9:
            raise ConfigurationError(
                f"arm {name!r}: body {body.name()!r} of model file {os.fspath(path)!r} is {dp:.3g} m, {da:.3g} rad "
                "from the same body in the plant at a test posture: not the arm's model file"
            )
