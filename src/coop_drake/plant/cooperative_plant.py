"""The simulated cooperative system: k arms rigidly holding one free load.

:func:`AddCooperativePlant` builds a discrete (SAP) ``MultibodyPlant`` with the
scenario's arms, each base welded to the world, one FREE load body, and one weld
constraint per arm between its tool frame and its grasp frame on the load.

Stacked-arm conventions (used everywhere in the package)::

    q   = [q_1; ...; q_k]            (n = sum n_i)
    v   = [qdot_1; ...; qdot_k]      (n)
    x   = [q; v]                     (2n), the "arm state"
    tau = [tau_1; ...; tau_k]        (n)

Within arm i the joint order is that of :func:`arm_controller_plant` (the arm
alone), so the controller's model and the simulated arm agree joint by joint.
The plant's own ordering (which also holds the load's 7 positions, quaternion
first, and 6 velocities, angular first) is mapped by name, never assumed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import ModelInstanceIndex, RigidBody, SpatialInertia, WeldJoint
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import ConstantVectorSource, Selector, SelectorParams

from coop_drake.config.plant_description import ArmDescription, PlantDescription, describe_plant
from coop_drake.config.scenario import ADDED_TOOL_RADIUS, Scenario, ScenarioError, describe_frames
from coop_drake.errors import ConfigurationError
from coop_drake.plant.arm_model import MIN_ARM_JOINTS
from coop_drake.plant.arm_stack import ArmStack, arm_joints

__all__ = [
    "CooperativePlant",
    "AddCooperativePlant",
    "arm_controller_plant",
    "StackedArmState",
    "StackedArmActuation",
    "AddStackedArmPorts",
    "MIN_ARM_JOINTS",
]


def _attach_tool(plant: MultibodyPlant, instance: ModelInstanceIndex, arm: ArmDescription) -> None:
    """Adds arm's tool body and its wrist sensor weld at ``arm.tool_frame`` (see ``ArmSpec``).

    The body ``arm.tool_body`` (mass ``arm.tool_mass``, a solid sphere of radius
    ADDED_TOOL_RADIUS centred on its frame origin) is welded by the joint
    ``arm.sensor_joint`` at ``arm.X_FrameTool``, so the tool frame
    pose is X_WFrame X_FrameTool.
    """
    if not plant.HasFrameNamed(arm.tool_frame, instance):
        frames = [plant.get_frame(f).name() for f in plant.GetFrameIndices(instance)]
        bodies = [plant.get_body(b).name() for b in plant.GetBodyIndices(instance)]
        raise ScenarioError(
            f"arm {arm.name!r}: tool_frame {arm.tool_frame!r} is not a body or frame of {arm.model!r}; "
            f"{describe_frames(bodies, frames)}"
        )
    if plant.HasBodyNamed(arm.tool_body, instance) or plant.HasJointNamed(arm.sensor_joint, instance):
        raise ScenarioError(
            f"arm {arm.name!r}: {arm.model!r} already has a body {arm.tool_body!r} or a joint {arm.sensor_joint!r}; "
            "remove tool_frame to use the model's own tool"
        )
    frame = plant.GetFrameByName(arm.tool_frame, instance)
    tool = plant.AddRigidBody(arm.tool_body, instance,
                              SpatialInertia.SolidSphereWithMass(arm.tool_mass, ADDED_TOOL_RADIUS))
    plant.AddJoint(WeldJoint(arm.sensor_joint, frame, tool.body_frame(), arm.X_FrameTool))


def _add_arm(plant: MultibodyPlant, parser, arm: ArmDescription) -> ModelInstanceIndex:
    """Parses the arm into plant (``parser``: one with the scenario's packages), renames its
    instance, adds its tool at ``tool_frame`` if one is named, welds its base."""
    instances = parser.AddModels(arm.model_file)
    if len(instances) != 1:
        raise ScenarioError(f"arm {arm.name!r}: model {arm.model!r} holds {len(instances)} models, need exactly 1")
    instance = instances[0]
    plant.RenameModelInstance(instance, arm.name)
    body_indices = plant.GetBodyIndices(instance)
    if arm.base_body:
        if not plant.HasBodyNamed(arm.base_body, instance):
            raise ScenarioError(f"arm {arm.name!r}: no base body {arm.base_body!r} in {arm.model!r}")
        base = plant.GetBodyByName(arm.base_body, instance)
    else:
        base = plant.get_body(body_indices[0])
    if arm.tool_frame:
        _attach_tool(plant, instance, arm)
    for name in (arm.tool_body,):
        if not plant.HasBodyNamed(name, instance):
            raise ScenarioError(f"arm {arm.name!r}: no tool body {name!r} in {arm.model!r}")
    if not plant.HasJointNamed(arm.sensor_joint, instance):
        raise ScenarioError(f"arm {arm.name!r}: no sensor joint {arm.sensor_joint!r} in {arm.model!r}")
    plant.WeldFrames(plant.world_frame(), base.body_frame(), arm.X_WBase)
    return instance


def _arm_joints(plant: MultibodyPlant, instance: ModelInstanceIndex):
    """Returns the arm's movable joints in position order, checking they are 1-DOF."""
    try:
        return arm_joints(plant, instance)
    except ConfigurationError as err:
        raise ScenarioError(str(err)) from None


def arm_controller_plant(scenario: Scenario | PlantDescription, i: int) -> MultibodyPlant:
    """Returns the controller's model of arm i: the arm alone, base welded.

    A finalized CONTINUOUS (time_step = 0) plant, unconstrained (no load, no
    weld constraint), with the arm's base welded at the scenario's base pose and
    the scenario's gravity, so world-frame quantities (Jacobians, gravity
    torques) agree with the cooperative plant. The arm's model instance is
    named after the arm; its tool body/frame is ``scenario.arms[i].tool_body``
    (added at ``tool_frame`` exactly as in the cooperative plant, when one is
    named). Its position order is the stacked order of arm i.

    Args:
        scenario: the scenario (its model references resolved here, not validated), or its
            :class:`~coop_drake.config.plant_description.PlantDescription`.
        i: the arm's index.

    Raises:
        IndexError: i out of range.
        ScenarioError: model problems, or fewer than 6 joints (naming the arm).
    """
    description = describe_plant(scenario, validate=False)
    if not 0 <= i < description.num_arms:
        raise IndexError(f"arm index {i} out of range for a scenario with {description.num_arms} arms")
    arm = description.arms[i]
    plant = MultibodyPlant(time_step=0.0)
    instance = _add_arm(plant, description.parser(plant), arm)
    plant.mutable_gravity_field().set_gravity_vector(description.gravity)
    plant.Finalize()
    n = plant.num_positions()
    if n < MIN_ARM_JOINTS:
        raise ScenarioError(
            f"arm {arm.name!r} ({arm.model}) has {n} joints; "
            f"at least {MIN_ARM_JOINTS} are needed to hold a rigid grasp"
        )
    _arm_joints(plant, instance)
    return plant


@dataclass
class CooperativePlant(ArmStack):
    """Handle returned by :func:`AddCooperativePlant`.

    An :class:`~coop_drake.plant.arm_stack.ArmStack` — the stacked arm order: ``plant``
    (the discrete, SAP, finalized MultibodyPlant), ``arm_instances``, ``arm_names`` (the
    scenario's, also the instances' names), ``num_joints``, ``n``, ``q_slices``, the
    index maps ``plant_q_indices``, ``plant_v_indices``, ``plant_x_indices``,
    ``actuation_indices``, and its ``arm_state``, ``set_arm_positions``, ... methods —
    plus the load and the grasps.

    Attributes:
        scenario: the scenario it was built from (None when built from a description).
        description: the :class:`~coop_drake.config.plant_description.PlantDescription`
            it was built from.
        arm_plants: per arm, the controller's model of the arm (:func:`arm_controller_plant`),
            built once here; the controller assembly and the initial inverse kinematics use them.
        scene_graph: the plant's SceneGraph.
        load_instance: the load's model instance.
        load_body: the free load body.
        load_q_indices: the load's 7 positions (quaternion w,x,y,z then xyz) in
            the plant's position vector.
        load_v_indices: the load's 6 velocities (angular then linear, world) in
            the plant's velocity vector.
        tool_bodies: per arm, the tool body (carries the weld constraint).
        sensor_joints: per arm, the wrist F/T sensor weld joint.
        X_LoadTool: per arm, the grasp pose (tool frame in the load frame).
        X_WBase: per arm, the base pose in the world.
        weld_constraint_ids: per arm, the weld constraint id.
    """

    scenario: Scenario | None
    description: PlantDescription
    arm_plants: list
    scene_graph: SceneGraph
    load_instance: ModelInstanceIndex
    load_body: RigidBody
    load_q_indices: np.ndarray
    load_v_indices: np.ndarray
    tool_bodies: list
    sensor_joints: list
    X_LoadTool: list[RigidTransform]
    X_WBase: list[RigidTransform]
    weld_constraint_ids: list = field(default_factory=list)

    def load_pose(self, plant_context) -> RigidTransform:
        """Returns the load pose X_WLoad."""
        return self.plant.EvalBodyPoseInWorld(plant_context, self.load_body)

    def tool_pose(self, plant_context, i: int) -> RigidTransform:
        """Returns arm i's tool pose X_WTool."""
        return self.plant.EvalBodyPoseInWorld(plant_context, self.tool_bodies[i])


def AddCooperativePlant(builder: DiagramBuilder, scenario: Scenario | PlantDescription) -> CooperativePlant:
    """Adds the cooperative plant and its SceneGraph to builder.

    A discrete MultibodyPlant (SAP, ``scenario.time_step``) with the k arms of
    the scenario (bases welded), the free load body, and a weld constraint per
    arm holding the arm's tool frame at its grasp pose on the load. The plant is
    finalized.

    Args:
        builder: the diagram builder.
        scenario: a scenario (validated and described here, once:
            :func:`~coop_drake.config.plant_description.describe_plant`), or its description.

    Returns:
        The :class:`CooperativePlant` handle.

    Raises:
        ScenarioError: invalid scenario, a model without the named bodies or
            joints, an arm with < 6 joints or with unactuated joints (naming
            the arm), a load body that is not free.
    """
    description = describe_plant(scenario)
    config = MultibodyPlantConfig(time_step=description.time_step, discrete_contact_approximation="sap")
    plant, scene_graph = AddMultibodyPlant(config, builder)
    parser = description.parser(plant)
    arm_instances = [_add_arm(plant, parser, arm) for arm in description.arms]

    load_instances = parser.AddModels(description.load_model_file)
    if len(load_instances) != 1:
        raise ScenarioError(f"load model {description.load_model!r} holds {len(load_instances)} models, need exactly 1")
    load_instance = load_instances[0]
    if not plant.HasBodyNamed(description.load_body, load_instance):
        raise ScenarioError(f"load model {description.load_model!r} has no body {description.load_body!r}")
    load_body = plant.GetBodyByName(description.load_body, load_instance)
    plant.mutable_gravity_field().set_gravity_vector(description.gravity)

    tool_bodies, sensor_joints, constraint_ids = [], [], []
    for arm, instance in zip(description.arms, arm_instances):
        tool = plant.GetBodyByName(arm.tool_body, instance)
        constraint_ids.append(plant.AddWeldConstraint(tool, RigidTransform(), load_body, arm.X_LoadTool))
        tool_bodies.append(tool)
        sensor_joints.append(plant.GetJointByName(arm.sensor_joint, instance))
    plant.Finalize()

    if not load_body.is_floating_base_body():
        raise ScenarioError(f"load body {description.load_body!r} must be a free body (do not weld it)")

    # Map the stacked arm order (the controller plant's order) to the plant's.
    arm_plants = [arm_controller_plant(description, i) for i in range(description.num_arms)]  # raises for < 6 joints
    try:
        stack = ArmStack.from_plant(plant, arm_instances, arm_plants)
    except ConfigurationError as err:
        raise ScenarioError(str(err)) from None

    q0 = load_body.floating_positions_start()
    v0 = load_body.floating_velocities_start_in_v()
    return CooperativePlant(
        **{f.name: getattr(stack, f.name) for f in fields(ArmStack)},
        scenario=None if isinstance(scenario, PlantDescription) else scenario,
        description=description,
        arm_plants=arm_plants,
        scene_graph=scene_graph,
        load_instance=load_instance,
        load_body=load_body,
        load_q_indices=np.arange(q0, q0 + 7),
        load_v_indices=np.arange(v0, v0 + 6),
        tool_bodies=tool_bodies,
        sensor_joints=sensor_joints,
        X_LoadTool=[arm.X_LoadTool for arm in description.arms],
        X_WBase=[arm.X_WBase for arm in description.arms],
        weld_constraint_ids=constraint_ids,
    )


class StackedArmState(Selector):
    """Selects the stacked arm state from the plant state.

    A Drake :class:`~pydrake.systems.primitives.Selector` (C++, element copies, no
    Python callback at run time).

    .. pydrake_system::

        name: StackedArmState
        input_ports:
        - plant_state
        output_ports:
        - arm_state

    Input ports:
        plant_state: (n_x) the plant's state [q_plant; v_plant],
            n_x = ``plant.num_multibody_states()``.

    Output ports:
        arm_state: (2n) [q_1..q_k; qdot_1..qdot_k]. It depends on the plant state
            only (not on time): the controller caches its state-only half on it
            across the two evaluations per plant step.

    Args:
        handle: the stacked arm order: a :class:`CooperativePlant`, or an
            :class:`~coop_drake.plant.arm_stack.ArmStack` of any plant
            (``ArmStack.from_plant(plant, arm_instances, arm_plants)``).
    """

    def __init__(self, handle: ArmStack):
        P = SelectorParams
        params = P()
        params.inputs = [P.InputPortParams(name="plant_state", size=handle.plant.num_multibody_states())]
        selections = [P.OutputSelection(input_port_index=0, input_offset=int(i)) for i in handle.plant_x_indices]
        params.outputs = [P.OutputPortParams(name="arm_state", selections=selections)]
        super().__init__(params)
        self._plant_state_port = self.get_input_port(0)
        self._arm_state_port = self.get_output_port(0)

    def get_plant_state_input_port(self) -> InputPort:
        """``plant_state`` (n_x): connect ``plant.get_state_output_port()``."""
        return self._plant_state_port

    def get_arm_state_output_port(self) -> OutputPort:
        """``arm_state`` (2n): the stacked [q; q̇]."""
        return self._arm_state_port


class StackedArmActuation(Selector):
    """Scatters stacked arm torques into the plant's actuation vector.

    A Drake :class:`~pydrake.systems.primitives.Selector` (C++, element copies, no
    Python callback at run time).

    .. pydrake_system::

        name: StackedArmActuation
        input_ports:
        - arm_torques
        - <span style="color:gray">unused_actuation</span>
        output_ports:
        - actuation

    The port in gray exists only if the plant has actuators that drive no arm joint.

    Input ports:
        arm_torques: (n) tau = [tau_1; ...; tau_k].
        unused_actuation: (1) only if the plant has actuators that drive no arm
            joint (e.g. an actuated load model): their value (one input entry, fed
            with zero by :func:`AddStackedArmPorts`, is used for all of them).

    Output ports:
        actuation: (n_u) the plant's full actuation vector, n_u =
            ``plant.num_actuated_dofs()``, to be connected to
            ``plant.get_actuation_input_port()``.

    Args:
        handle: the stacked arm order: a :class:`CooperativePlant` or an
            :class:`~coop_drake.plant.arm_stack.ArmStack` of any plant.
    """

    def __init__(self, handle: ArmStack):
        P = SelectorParams
        nu = handle.plant.num_actuated_dofs()
        source = np.full(nu, -1, dtype=int)  # stacked index driving each actuation entry
        source[np.concatenate(handle.actuation_indices).astype(int)] = np.arange(handle.n)
        inputs = [P.InputPortParams(name="arm_torques", size=handle.n)]
        if np.any(source < 0):
            inputs.append(P.InputPortParams(name="unused_actuation", size=1))
        selections = [P.OutputSelection(input_port_index=0, input_offset=int(s)) if s >= 0
                      else P.OutputSelection(input_port_index=1, input_offset=0) for s in source]
        params = P()
        params.inputs = inputs
        params.outputs = [P.OutputPortParams(name="actuation", selections=selections)]
        super().__init__(params)
        self._arm_torques_port = self.get_input_port(0)
        self._unused_actuation_port = self.get_input_port(1) if len(inputs) == 2 else None
        self._actuation_port = self.get_output_port(0)

    def get_arm_torques_input_port(self) -> InputPort:
        """``arm_torques`` (n): the stacked arm torques τ."""
        return self._arm_torques_port

    def get_unused_actuation_input_port(self) -> InputPort | None:
        """``unused_actuation`` (1), or None when every plant actuator drives an arm joint
        (the port is then not declared)."""
        return self._unused_actuation_port

    def get_actuation_output_port(self) -> OutputPort:
        """``actuation`` (n_u): connect to ``plant.get_actuation_input_port()``."""
        return self._actuation_port


def AddStackedArmPorts(builder: DiagramBuilder, handle: ArmStack):
    """Adds and wires :class:`StackedArmState` and :class:`StackedArmActuation`
    for ``handle``'s plant: a :class:`CooperativePlant`, or an
    :class:`~coop_drake.plant.arm_stack.ArmStack` of a plant built in pydrake.

    The state selector reads ``plant.get_state_output_port()``; the actuation
    scatterer drives ``plant.get_actuation_input_port()`` (and, if the plant has
    actuators outside the arms, gets a zero source for them). Connect a controller
    to ``state.get_arm_state_output_port()`` (2n) and
    ``actuation.get_arm_torques_input_port()`` (n).

    Returns:
        (state, actuation): the two systems.
    """
    plant = handle.plant
    state = builder.AddSystem(StackedArmState(handle))
    state.set_name("stacked_arm_state")
    actuation = builder.AddSystem(StackedArmActuation(handle))
    actuation.set_name("stacked_arm_actuation")
    builder.Connect(plant.get_state_output_port(), state.get_plant_state_input_port())
    builder.Connect(actuation.get_actuation_output_port(), plant.get_actuation_input_port())
    unused = actuation.get_unused_actuation_input_port()
    if unused is not None:
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(1)))
        zero.set_name("unused_actuation")
        builder.Connect(zero.get_output_port(), unused)
    return state, actuation
