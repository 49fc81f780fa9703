"""Wrist force/torque sensing: the wrenches the arms apply on the load (F_e).

Each arm's wrist sensor is a fixed joint (``wrist_ft_sensor`` in the shipped models)
between its last link and its small tool body; the tool carries the weld constraint
to the load. Any discrete (SAP) plant with such joints will do: the plant of
:func:`~coop_drake.plant.cooperative_plant.AddCooperativePlant` or one built directly
in pydrake (``AddWristWrenchSensor(builder, plant, [(left, "wrist_ft_sensor"), ...])``).
The plant reports that joint's reaction ``F_TJc_Jc``: the spatial force the last
link applies on the tool (the joint's child body), at and expressed in the
joint's child frame Jc. That includes the force needed to carry and accelerate
the tool itself. Newton-Euler on the tool body,

    F_link->tool + F_gravity,tool + F_load->tool = M_tool A_tool + b(w),

gives the wrench the arm applies ON the load at the grasp point (tool origin):

    F_e,i = -F_load->tool = F_link->tool + F_gravity,tool - (M_tool A_tool + b),

which is eq. (2)'s ``F_ei = [f_ei; eta_ei]``, here expressed in the world frame at
the tool frame origin; :class:`WristWrenchSensor` stacks them as in eq. (4).

Cost. The sensor runs once per plant step. Drake's list-valued ports cost a few µs
each to convert to Python (one object per body or joint), so the sensor reads only
the two lists nothing else provides — the joint reaction forces and the body
spatial accelerations, both sampled by the discrete plant at its last step — and
gets each tool's orientation R_WT and angular velocity w_WT from the plant state
vector through the arm's joint chain (rotations only: the tool's position is not
needed). One compiled kernel (:func:`coop_drake.dynamics.wrist_wrench.wrist_wrench_kernel`) does the chain and the
Newton-Euler algebra for all k arms.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialAcceleration, SpatialForce
from pydrake.multibody.plant import DiscreteContactSolver
from pydrake.multibody.tree import Joint
from pydrake.systems.framework import BasicVector, DiagramBuilder, InputPort, LeafSystem, OutputPort

from coop_drake.dynamics.arm_chain import JointType
from coop_drake.dynamics.wrist_wrench import TOOL_COLUMNS, tool_orientations_kernel, wrist_wrench_kernel
from coop_drake.errors import ConfigurationError
from coop_drake.plant.arm_stack import check_finalized_plant, model_instance
from coop_drake.plant.cooperative_plant import CooperativePlant

__all__ = ["WristWrenchSensor", "AddWristWrenchSensor", "SensorChainTables", "sensor_chain_tables", "wrenches_on_load"]

# Columns of the per-arm tool table (``tool``): see :data:`coop_drake.dynamics.wrist_wrench.TOOL_COLUMNS`.
_TOOL_COLUMNS = TOOL_COLUMNS


def _tool_chain(plant, tool, arm_name: str):
    """Arm's chain from the world to ``tool``: [(fixed R, joint or None, JointType or None)],
    world first.

    Each entry is the fixed rotation accumulated since the previous movable joint and
    the movable joint that follows it, with its kind (None for the trailing entry up to
    the tool).
    """
    parent_joint = {}
    for j in plant.GetJointIndices():
        joint = plant.get_joint(j)
        parent_joint[int(joint.child_body().index())] = joint
    path = []
    body = tool
    world = int(plant.world_body().index())
    while int(body.index()) != world:
        joint = parent_joint.get(int(body.index()))
        if joint is None:
            raise ValueError(f"arm {arm_name!r}: body {body.name()!r} has no inboard joint")
        path.append(joint)
        body = joint.parent_body()
    path.reverse()
    entries: list[tuple[np.ndarray, Joint | None, JointType | None]] = []
    R = np.eye(3)
    for joint in path:
        R_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame().rotation().matrix()
        R_CM = joint.frame_on_child().GetFixedPoseInBodyFrame().rotation().matrix()
        R = R @ R_PF
        try:
            kind = JointType.from_type_name(joint.type_name())
        except ValueError:
            raise ValueError(
                f"arm {arm_name!r}: joint {joint.name()!r} ({joint.type_name()}) between the world and the tool "
                "is not supported by the wrist sensor (revolute, prismatic and weld joints only)"
            ) from None
        if kind == JointType.WELD:
            R = R @ joint.X_FM().rotation().matrix()
        else:
            entries.append((R, joint, kind))
            R = np.eye(3)
        R = R @ R_CM.T  # frame M to the child body frame
    entries.append((R, None, None))
    return entries


@dataclasses.dataclass(frozen=True)
class SensorChainTables:
    """The constant tables of :func:`wrenches_on_load` for k arms (see :func:`sensor_chain_tables`)."""

    tool: np.ndarray        # (k, 25): R_TJc, p_TJc, tool mass, p_TScm, I_Scm_T per arm
    chain_rot: np.ndarray   # fixed rotations of the joint chains
    chain_axis: np.ndarray  # (joints, 3) joint axes
    chain_int: np.ndarray   # (joints, 3) [JointType, position index, velocity index] in the state vector
    arm_start: np.ndarray   # (k + 1,) first joint of each arm


def sensor_chain_tables(arms) -> SensorChainTables:
    """The tables of :func:`wrenches_on_load` for arms given as ``(plant, sensor joint,
    position offset, velocity offset)``: a joint's position (velocity) is entry
    ``position offset + joint.position_start()`` (``velocity offset +
    joint.velocity_start()``) of the state vector the kernel reads. One plant for all
    arms: ``(plant, joint, 0, plant.num_positions())`` (the plant state [q; v]); one
    arm plant per arm: offsets into the stacked arm state [q_1 … q_k; q̇_1 … q̇_k].
    Each tool body is its sensor joint's child; its inertia is the plant's default.
    """
    tool_rows, chain_rot, chain_axis, chain_int, arm_start = [], [], [], [], [0]
    contexts: dict[int, object] = {}  # id(plant) -> its default context
    for plant, joint, q_offset, v_offset in arms:
        context = contexts.setdefault(id(plant), plant.CreateDefaultContext())
        tool = joint.child_body()
        arm_name = plant.GetModelInstanceName(joint.model_instance())
        X_TJc = joint.frame_on_child().GetFixedPoseInBodyFrame()
        M = tool.CalcSpatialInertiaInBodyFrame(context)
        m = M.get_mass()
        p = M.get_com()
        I_To = M.CalcRotationalInertia().CopyToFullMatrix3()
        I_cm = I_To - m * (np.dot(p, p) * np.eye(3) - np.outer(p, p))  # about the COM, tool frame
        tool_rows.append(np.concatenate((X_TJc.rotation().matrix().ravel(), X_TJc.translation(), [m], p,
                                         I_cm.ravel())))
        for R, chain_joint, kind in _tool_chain(plant, tool, arm_name):
            chain_rot.append(R)
            if chain_joint is None:
                continue
            revolute = kind == JointType.REVOLUTE
            axis = chain_joint.revolute_axis() if revolute else chain_joint.translation_axis()
            chain_axis.append(axis)
            chain_int.append((int(kind), q_offset + chain_joint.position_start(),
                              v_offset + chain_joint.velocity_start()))
        arm_start.append(len(chain_int))
    k = len(tool_rows)
    return SensorChainTables(
        tool=np.array(tool_rows, dtype=float).reshape(k, _TOOL_COLUMNS),
        chain_rot=np.array(chain_rot, dtype=float).reshape(-1, 3, 3),
        chain_axis=np.array(chain_axis, dtype=float).reshape(-1, 3),
        chain_int=np.array(chain_int, dtype=np.int64).reshape(-1, 3),
        arm_start=np.array(arm_start, dtype=np.int64),
    )


def wrenches_on_load(x, F, A, tables: SensorChainTables, g, out) -> None:
    """F_e (6k, force first, world frame, at each tool origin) into ``out``: from the state
    vector ``x`` the tables index, the sensor joints' reactions ``F`` (k, 6: [torque;
    force] the last link applies on the tool, at and in the sensor joint's child frame
    Jc) and the tools' spatial accelerations ``A`` (k, 6: [α; a_To], world; zeros
    remove the tool's weight and velocity terms only). See the module docstring."""
    wrist_wrench_kernel(x, F, A, tables.chain_rot, tables.chain_axis, tables.chain_int, tables.arm_start, tables.tool,
                   g, out)


class WristWrenchSensor(LeafSystem):
    """Measures F_e = [F_e1; ...; F_ek] (eqs. 2 and 4) from the plant's reaction forces.

    F_ei = [f_ei; eta_ei] is the wrench arm i applies on the load at its grasp
    point (tool frame origin), expressed in the world frame, with the tool's own
    weight and inertia removed.

    .. pydrake_system::

        name: WristWrenchSensor
        input_ports:
        - reaction_forces
        - body_spatial_accelerations
        - plant_state
        output_ports:
        - measured_wrenches

    Input ports:
        reaction_forces: (abstract) list of SpatialForce indexed by JointIndex,
            from ``plant.get_reaction_forces_output_port()``.
        body_spatial_accelerations: (abstract) list of SpatialAcceleration indexed
            by BodyIndex, from ``plant.get_body_spatial_accelerations_output_port()``.
        plant_state: (n_x) [q; v] from ``plant.get_state_output_port()``, n_x =
            ``plant.num_multibody_states()``, for each tool's orientation and
            angular velocity (gyroscopic and centripetal terms).

    Output ports:
        measured_wrenches: (6k) F_e, [f; η] per arm (force first), world frame.

    Any plant. The sensor works on any finalized, discrete MultibodyPlant that uses
    the SAP solver (the one that computes the reaction forces of weld constraints)
    and whose arms each end in a fixed (weld) joint between the last link and a
    tool body that carries the weld constraint to the load: pass the plant and
    those joints, one per arm in the stacked order. Each tool body is its sensor
    joint's child.

    Args:
        plant: the finalized, discrete (SAP) MultibodyPlant; or a
            :class:`~coop_drake.plant.cooperative_plant.CooperativePlant`, whose
            plant and ``sensor_joints`` are then used (its tool bodies must be the
            joints' children).
        sensor_joints: per arm, its sensor joint: a joint name (unique in the
            plant), a ``(model instance, joint name)`` pair (the instance as a
            ``ModelInstanceIndex`` or its name, e.g. ``(left, "wrist_ft_sensor")``)
            or a joint of the plant. None with a CooperativePlant.
        gravity: gravity vector; the plant's if None.

    Raises:
        ConfigurationError (a ValueError), naming what is wrong: not a
            MultibodyPlant, or not finalized; a continuous plant (``time_step() ==
            0``) or a discrete one not on the SAP solver (the message says what
            the plant reports); no sensor joints, a joint the plant lacks (listing
            its fixed joints), an ambiguous name, a joint of another plant, a joint
            listed twice, a joint that is not fixed (weld), one that welds a body to
            the world, a tool body that carries other bodies; gravity not a 3-vector;
            a CooperativePlant whose sensor joint's child is not its tool; a joint
            other than revolute, prismatic or weld between the world and a tool
            (naming the arm and joint).
    """

    def __init__(self, plant, sensor_joints=None, *, gravity=None):
        super().__init__()
        plant, joints = _plant_and_sensor_joints(plant, sensor_joints)
        self._k = len(joints)
        g = plant.gravity_field().gravity_vector() if gravity is None else np.asarray(gravity, dtype=float)
        if g.shape != (3,):
            raise ConfigurationError(f"gravity must have 3 entries, got shape {g.shape}")
        self._g = np.array(g, dtype=float)
        self._joint = [int(joint.index()) for joint in joints]
        self._body = [int(joint.child_body().index()) for joint in joints]
        self._F, self._A = np.empty((self._k, 6)), np.empty((self._k, 6))  # scratch rows of _calc
        nq = plant.num_positions()
        self._tables = sensor_chain_tables([(plant, joint, 0, nq) for joint in joints])
        self._nx = plant.num_multibody_states()
        self._reactions = self.DeclareAbstractInputPort("reaction_forces", AbstractValue.Make([SpatialForce()]))
        self._accelerations = self.DeclareAbstractInputPort(
            "body_spatial_accelerations", AbstractValue.Make([SpatialAcceleration()])
        )
        self._state = self.DeclareVectorInputPort("plant_state", self._nx)
        ports = (self._reactions, self._accelerations, self._state)
        self._measured_wrenches_port = self.DeclareVectorOutputPort(
            "measured_wrenches", 6 * self._k, self._calc, {self.input_port_ticket(p.get_index()) for p in ports}
        )

    # --- ports: one getter per port, named get_<port name>_<input|output>_port ----------
    def get_reaction_forces_input_port(self) -> InputPort:
        """``reaction_forces`` (abstract): the plant's joint reaction forces."""
        return self._reactions

    def get_body_spatial_accelerations_input_port(self) -> InputPort:
        """``body_spatial_accelerations`` (abstract): the plant's body spatial accelerations."""
        return self._accelerations

    def get_plant_state_input_port(self) -> InputPort:
        """``plant_state`` (``plant.num_multibody_states()``): [q; v] of the plant."""
        return self._state

    def get_measured_wrenches_output_port(self) -> OutputPort:
        """``measured_wrenches`` (6k): F_e (eqs. 2, 4), world frame."""
        return self._measured_wrenches_port

    def tool_kinematics(self, plant_state) -> tuple[np.ndarray, np.ndarray]:
        """Each tool's orientation R_WT (k, 3, 3) and angular velocity w_WT (k, 3, world)
        from the plant state [q; v], as the sensor computes them."""
        x = np.asarray(plant_state, dtype=float)
        if x.shape != (self._nx,):
            raise ValueError(f"plant state has shape {x.shape}, expected ({self._nx},)")
        R = np.empty((self._k, 3, 3))
        w = np.empty((self._k, 3))
        t = self._tables
        tool_orientations_kernel(x, t.chain_rot, t.chain_axis, t.chain_int, t.arm_start, R, w)
        return R, w

    def _calc(self, context, output: BasicVector):
        F_all = self._reactions.Eval(context)
        A_all = self._accelerations.Eval(context)
        F, A = self._F, self._A  # scratch rows, read by the kernel before _calc returns
        for i, (j, b) in enumerate(zip(self._joint, self._body)):
            F[i] = F_all[j].get_coeffs()  # [torque; force] at Jc, in Jc
            A[i] = A_all[b].get_coeffs()  # [alpha; a_To], world
        wrenches_on_load(self._state.Eval(context), F, A, self._tables, self._g, output.get_mutable_value())


def AddWristWrenchSensor(builder: DiagramBuilder, plant, sensor_joints=None, *, gravity=None) -> WristWrenchSensor:
    """Adds a :class:`WristWrenchSensor` for ``plant`` and wires its inputs from the plant.

    Args:
        builder: the diagram builder holding the plant.
        plant: the finalized, discrete (SAP) MultibodyPlant, or a
            :class:`~coop_drake.plant.cooperative_plant.CooperativePlant`.
        sensor_joints: per arm, its sensor joint (see :class:`WristWrenchSensor`);
            None with a CooperativePlant.
        gravity: gravity vector; the plant's if None.

    Returns:
        The sensor; read F_e (6k) from ``sensor.get_measured_wrenches_output_port()``.
    """
    sensor = builder.AddSystem(WristWrenchSensor(plant, sensor_joints, gravity=gravity))
    sensor.set_name("wrist_wrench_sensor")
    plant = plant.plant if isinstance(plant, CooperativePlant) else plant
    builder.Connect(plant.get_reaction_forces_output_port(), sensor.get_reaction_forces_input_port())
    builder.Connect(
        plant.get_body_spatial_accelerations_output_port(), sensor.get_body_spatial_accelerations_input_port()
    )
    builder.Connect(plant.get_state_output_port(), sensor.get_plant_state_input_port())
    return sensor


def _plant_and_sensor_joints(plant, sensor_joints) -> tuple:
    """(plant, [sensor joint per arm]) from a plant and joint specifications, or from a
    CooperativePlant (its plant and sensor joints, each checked to hold its tool)."""
    if isinstance(plant, CooperativePlant):
        handle = plant
        if sensor_joints is not None:
            raise ConfigurationError("with a CooperativePlant, pass no sensor_joints: its own sensor joints are used")
        for i, (joint, tool) in enumerate(zip(handle.sensor_joints, handle.tool_bodies)):
            if joint.child_body().index() != tool.index():
                raise ConfigurationError(
                    f"arm {handle.arm_names[i]!r}: sensor joint {joint.name()!r} must have the tool body "
                    f"{tool.name()!r} as its child, not {joint.child_body().name()!r}"
                )
        plant, sensor_joints = handle.plant, list(handle.sensor_joints)
    check_finalized_plant(plant, "WristWrenchSensor")
    if plant.time_step() == 0.0:
        raise ConfigurationError(
            "WristWrenchSensor needs a discrete plant: this one is continuous (plant.time_step() == 0). The sensor "
            "reads the reaction forces of the weld constraints holding the load, which only a discrete plant on the "
            "SAP solver computes: build it with MultibodyPlantConfig(time_step=h, discrete_contact_approximation="
            "'sap')"
        )
    if plant.get_discrete_contact_solver() != DiscreteContactSolver.kSap:
        raise ConfigurationError(
            f"WristWrenchSensor needs the SAP solver: this plant reports the solver "
            f"{plant.get_discrete_contact_solver()} (approximation {plant.get_discrete_contact_approximation()}); "
            "call plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap) before Finalize()"
        )
    single = isinstance(sensor_joints, (str, Joint)) or (
        isinstance(sensor_joints, tuple) and len(sensor_joints) == 2 and isinstance(sensor_joints[1], str))
    if sensor_joints is None or single or len(sensor_joints) == 0:
        raise ConfigurationError(
            "sensor_joints must be a list of the arms' sensor joints, one per arm (at least one), e.g. "
            f"[(left, 'wrist_ft_sensor'), (right, 'wrist_ft_sensor')]; got {sensor_joints!r}"
        )
    joints = [_sensor_joint(plant, spec, i) for i, spec in enumerate(sensor_joints)]
    seen: dict[int, int] = {}  # joint index -> its place in sensor_joints
    for i, joint in enumerate(joints):
        j = int(joint.index())
        if j in seen:
            raise ConfigurationError(f"sensor_joints[{i}] is sensor_joints[{seen[j]}] again "
                                     f"({_scoped(plant, joint)!r})")
        seen[j] = i
        if joint.type_name() != "weld":
            raise ConfigurationError(
                f"sensor_joints[{i}] {_scoped(plant, joint)!r} is a {joint.type_name()} joint; a wrist sensor joint "
                "must be a fixed (weld) joint between the arm's last link and its tool body"
            )
        if joint.parent_body().index() == plant.world_body().index():
            raise ConfigurationError(
                f"sensor_joints[{i}] {_scoped(plant, joint)!r} welds {joint.child_body().name()!r} to the world; a "
                "wrist sensor joint joins an arm's last link to its tool body"
            )
        outboard = [plant.get_joint(j).child_body().name() for j in plant.GetJointIndices()
                    if plant.get_joint(j).parent_body().index() == joint.child_body().index()]
        if outboard:
            raise ConfigurationError(
                f"sensor_joints[{i}] {_scoped(plant, joint)!r}: its tool body {joint.child_body().name()!r} carries "
                f"the bodies {outboard}; the sensor balances the forces on the tool body alone (Newton-Euler), so the "
                "tool must be the last body of the arm"
            )
    return plant, joints


def _sensor_joint(plant, spec, i: int):
    """The joint of plant that ``sensor_joints[i]`` names (a name, an (instance, name) pair or a joint)."""
    if isinstance(spec, Joint):
        if spec.GetParentPlant() is not plant:
            raise ConfigurationError(f"sensor_joints[{i}] ({spec.name()!r}) is a joint of another plant")
        return spec
    if isinstance(spec, str):
        matches = [plant.get_joint(j) for j in plant.GetJointIndices() if plant.get_joint(j).name() == spec]
        if len(matches) > 1:
            raise ConfigurationError(
                f"sensor_joints[{i}]: {len(matches)} joints are named {spec!r} "
                f"({[_scoped(plant, j) for j in matches]}); name the model instance: (instance, {spec!r})"
            )
        if matches:
            return matches[0]
        raise ConfigurationError(f"sensor_joints[{i}]: the plant has no joint {spec!r}; {_fixed_joints(plant)}")
    if isinstance(spec, tuple) and len(spec) == 2 and isinstance(spec[1], str):
        try:
            instance = model_instance(plant, spec[0])
        except ConfigurationError as err:
            raise ConfigurationError(f"sensor_joints[{i}]: {err}") from None
        if not plant.HasJointNamed(spec[1], instance):
            raise ConfigurationError(
                f"sensor_joints[{i}]: model instance {plant.GetModelInstanceName(instance)!r} has no joint "
                f"{spec[1]!r}; {_fixed_joints(plant)}"
            )
        return plant.GetJointByName(spec[1], instance)
    raise ConfigurationError(
        f"sensor_joints[{i}] must be a joint name, a (model instance, joint name) pair or a joint; got {spec!r}"
    )


def _scoped(plant, joint) -> str:
    """``instance::joint``, Drake's scoped name."""
    return f"{plant.GetModelInstanceName(joint.model_instance())}::{joint.name()}"


def _fixed_joints(plant) -> str:
    """The plant's fixed (weld) joints, for an error message."""
    welds = [_scoped(plant, plant.get_joint(j)) for j in plant.GetJointIndices()
             if plant.get_joint(j).type_name() == "weld"]
    return f"its fixed joints are {welds}" if welds else "it has no fixed joints"
