"""LeafSystems between the controller's vectors and the robots' LCM messages.

Drake's own systems do the driver messages' command side
(:class:`pydrake.manipulation.IiwaCommandSender` / ``PandaCommandSender``) and the
simulated hardware's side (``IiwaCommandReceiver``, ``IiwaStatusSender``, the Panda
twins). These adapt the rest:

* :class:`ArmStatusStack` — the arms' status messages (``lcmt_iiwa_status`` /
  ``lcmt_panda_status``, Python objects) → the controller's stacked ``arm_state``
  [q_1 … q_k; q̇_1 … q̇_k].
* :class:`WorldFrameWrenches` — the wrist sensors' ``lcmt_force_torque`` messages (in
  each sensor's frame, as an F/T sensor reports) and ``arm_state`` → the controller's
  ``measured_wrenches`` F_e (eqs. 2, 4: world frame, at the grasp point, tool weight
  removed), with the same chain tables and Newton-Euler kernel as the simulated
  :class:`~coop_drake.systems.wrist_sensor.WristWrenchSensor`, on the controller's arm
  plants. The tool's acceleration is not on the wire: its weight and velocity terms
  are removed, its inertial force m·a (a small tool's: 0.05 kg × a) is not.
* :class:`TorqueCommandEncoder` — a torque command as the bytes Drake's
  ``IiwaCommandSender`` / ``PandaCommandSender`` publish (the control loop's fast path).
* :class:`SensorFrameWrenches` and :class:`ForceTorqueSender` (the simulated hardware)
  — the plant's sensor-joint reactions → per arm a ``lcmt_force_torque`` message in the
  sensor frame.

Sensor frame convention: the wrench the arm's last link applies on the tool through
the sensor joint, at and expressed in the joint's child frame (Drake's reaction
``F_CJc_Jc``; for a tool added at ``tool_frame``, the tool frame).
"""

from __future__ import annotations

import numpy as np
from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_iiwa_status, lcmt_panda_command, lcmt_panda_status
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import InputPort, LeafSystem, OutputPort

from coop_drake.errors import ConfigurationError
from coop_drake.plant.cooperative_plant import CooperativePlant
from coop_drake.systems.wrist_sensor import sensor_chain_tables, wrenches_on_load

__all__ = ["ArmStatusStack", "WorldFrameWrenches", "SensorFrameWrenches", "ForceTorqueSender",
           "TorqueCommandEncoder", "stack_arm_state", "status_message",
           "STATUS_MESSAGES", "COMMAND_MESSAGES", "STATUS_FIELDS", "FORCE_TORQUE_FIELDS"]

#: Driver -> its status / command message type.
STATUS_MESSAGES = {"iiwa": lcmt_iiwa_status, "panda": lcmt_panda_status}
COMMAND_MESSAGES = {"iiwa": lcmt_iiwa_command, "panda": lcmt_panda_command}
#: Driver -> the status fields holding the measured positions and velocities.
STATUS_FIELDS = {"iiwa": ("joint_position_measured", "joint_velocity_estimated"),
                 "panda": ("joint_position", "joint_velocity")}
#: The fields of ``lcmt_force_torque``, force first.
FORCE_TORQUE_FIELDS = ("fx", "fy", "fz", "tx", "ty", "tz")


def _check_drivers(drivers, dofs) -> None:
    if len(drivers) != len(dofs) or not drivers:
        raise ConfigurationError(f"one driver per arm is needed: {len(dofs)} arms, drivers {list(drivers)}")
    for i, d in enumerate(drivers):
        if d not in STATUS_MESSAGES:
            raise ConfigurationError(f"arm {i}: driver must be one of {sorted(STATUS_MESSAGES)}, got {d!r}")


class ArmStatusStack(LeafSystem):
    """Stacks the arms' status messages into the controller's ``arm_state``.

    .. pydrake_system::

        name: ArmStatusStack
        input_ports:
        - <arm>_status (one per arm)
        output_ports:
        - arm_state

    Input ports:
        <arm>_status: (abstract) the arm's latest ``lcmt_iiwa_status`` (positions from
            ``joint_position_measured``, speeds from ``joint_velocity_estimated``) or
            ``lcmt_panda_status`` (``joint_position``, ``joint_velocity``) Python
            message, per its driver.

    Output ports:
        arm_state: (2n) [q_1 … q_k; q̇_1 … q̇_k] in the stacked order.

    Args:
        arm_names: the arms, in the stacked order (port names).
        drivers: per arm ``"iiwa"`` or ``"panda"``.
        dofs: per arm its number of joints n_i (a message of another size is an error
            when the output is evaluated).
    """

    def __init__(self, arm_names, drivers, dofs):
        super().__init__()
        _check_drivers(drivers, dofs)
        self._drivers = list(drivers)
        self._names = list(arm_names)
        self._dofs = [int(d) for d in dofs]
        self._n = sum(self._dofs)
        self._ports = [self.DeclareAbstractInputPort(f"{name}_status", AbstractValue.Make(STATUS_MESSAGES[d]()))
                       for name, d in zip(self._names, self._drivers)]
        self._arm_state_port = self.DeclareVectorOutputPort(
            "arm_state", 2 * self._n, self._calc, {self.all_input_ports_ticket()})

    def get_status_input_port(self, i: int) -> InputPort:
        """``<arm>_status`` of arm i (abstract)."""
        return self._ports[i]

    def get_arm_state_output_port(self) -> OutputPort:
        """``arm_state`` (2n): [q; q̇] stacked."""
        return self._arm_state_port

    def _calc(self, context, output) -> None:
        stack_arm_state([port.Eval(context) for port in self._ports], self._drivers, self._dofs, self._names,
                        output.get_mutable_value())


def stack_arm_state(messages, drivers, dofs, arm_names, out) -> None:
    """Writes [q_1 … q_k; q̇_1 … q̇_k] of the arms' status ``messages`` (one per arm, of the
    arm's driver: see :data:`STATUS_FIELDS`) into ``out`` (2n); the stacking of
    :class:`ArmStatusStack`, used as well by the control loop on the messages it receives.

    Raises:
        ConfigurationError: a message whose positions or velocities are not the arm's
            joint count (naming the arm).
    """
    n = len(out) // 2
    s = 0
    for msg, driver, d, name in zip(messages, drivers, dofs, arm_names):
        q_field, v_field = STATUS_FIELDS[driver]
        q, v = getattr(msg, q_field), getattr(msg, v_field)
        if len(q) != d or len(v) != d:
            raise ConfigurationError(
                f"arm {name!r}: status message has {len(q)} positions and {len(v)} velocities, the arm has {d} joints")
        out[s:s + d] = q
        out[n + s:n + s + d] = v
        s += d


def status_message(driver: str, q, v):
    """A status message of ``driver`` (see :data:`STATUS_MESSAGES`) holding the positions ``q``
    and velocities ``v`` in the fields :func:`stack_arm_state` reads (:data:`STATUS_FIELDS`);
    its other fields are the message type's defaults."""
    msg = STATUS_MESSAGES[driver]()
    q_field, v_field = STATUS_FIELDS[driver]
    setattr(msg, q_field, [float(x) for x in q])
    setattr(msg, v_field, [float(x) for x in v])
    return msg


class WorldFrameWrenches(LeafSystem):
    """The wrist sensors' messages (sensor frame) → F_e in the world frame (eqs. 2, 4).

    .. pydrake_system::

        name: WorldFrameWrenches
        input_ports:
        - arm_state
        - <arm>_force_torque (one per arm)
        output_ports:
        - measured_wrenches

    Input ports:
        arm_state: (2n) [q; q̇] stacked (for each sensor's orientation and angular velocity).
        <arm>_force_torque: (abstract) the arm's latest ``lcmt_force_torque`` Python
            message: the wrench the last link applies on the tool, in the sensor frame.

    Output ports:
        measured_wrenches: (6k) F_e per arm, [f; η] on the load at the grasp point,
            world frame, the tool's weight (and velocity terms) removed.

    Args:
        arm_plants: the controller's arm plants (each holding one arm, its tool and
            its sensor joint), in the stacked order.
        sensor_joints: per arm, the name of its sensor joint.
        gravity: the gravity vector; the first arm plant's if None.
    """

    def __init__(self, arm_plants, sensor_joints, gravity=None):
        super().__init__()
        if len(arm_plants) != len(sensor_joints) or not arm_plants:
            raise ConfigurationError(f"{len(arm_plants)} arm plants but {len(sensor_joints)} sensor joints")
        dofs = [p.num_positions() for p in arm_plants]
        n = sum(dofs)
        arms, start = [], 0
        self._names = []
        for plant, joint_name, d in zip(arm_plants, sensor_joints, dofs):
            if not plant.HasJointNamed(joint_name):
                raise ConfigurationError(f"arm plant {len(arms)} has no sensor joint {joint_name!r}")
            joint = plant.GetJointByName(joint_name)
            arms.append((plant, joint, start, n + start))
            self._names.append(plant.GetModelInstanceName(joint.model_instance()))
            start += d
        self._tables = sensor_chain_tables(arms)
        g = arm_plants[0].gravity_field().gravity_vector() if gravity is None else gravity
        self._g = np.array(g, dtype=float).reshape(3)
        self._k = len(arm_plants)
        self._F = np.zeros((self._k, 6))
        self._A = np.zeros((self._k, 6))  # tool accelerations: not measured
        self._arm_state_port = self.DeclareVectorInputPort("arm_state", 2 * n)
        self._ports = [self.DeclareAbstractInputPort(f"{name}_force_torque", AbstractValue.Make(lcmt_force_torque()))
                       for name in self._names]
        self._measured_wrenches_port = self.DeclareVectorOutputPort(
            "measured_wrenches", 6 * self._k, self._calc, {self.all_input_ports_ticket()})

    def get_arm_state_input_port(self) -> InputPort:
        """``arm_state`` (2n)."""
        return self._arm_state_port

    def get_force_torque_input_port(self, i: int) -> InputPort:
        """``<arm>_force_torque`` of arm i (abstract)."""
        return self._ports[i]

    def get_measured_wrenches_output_port(self) -> OutputPort:
        """``measured_wrenches`` (6k): F_e, world frame."""
        return self._measured_wrenches_port

    def _calc(self, context, output) -> None:
        self.wrenches_from_messages(self._arm_state_port.Eval(context), [port.Eval(context) for port in self._ports],
                                    output.get_mutable_value())

    def wrenches_from_messages(self, arm_state, messages, out) -> None:
        """Writes F_e (6k, world frame) into ``out`` from ``arm_state`` (2n) and one
        ``lcmt_force_torque`` per arm: this system's output, as a function (the control
        loop calls it on the messages it receives, without a Drake port in between)."""
        F = self._F
        for i, m in enumerate(messages):
            F[i] = (m.tx, m.ty, m.tz, m.fx, m.fy, m.fz)  # Drake's SpatialForce order: torque first
        wrenches_on_load(np.ascontiguousarray(arm_state, dtype=float), F, self._A, self._tables, self._g, out)


class TorqueCommandEncoder:
    """One arm's torque command as the bytes Drake's command sender publishes.

    ``IiwaCommandSender`` in ``kTorqueOnly`` mode and ``PandaCommandSender`` in ``kTorque``
    mode (what :class:`~pydrake.systems.lcm.LcmPublisherSystem` would publish after them):
    ``utime`` = the time in µs, truncated; no positions; the n torques; for the Panda
    ``control_mode_expected = CONTROL_MODE_TORQUE``. The control loop publishes these bytes
    itself (``DrakeLcm.Publish``), without a two-system diagram per arm and cycle; the
    tests check them byte for byte against Drake's senders.

    Args:
        driver: ``"iiwa"`` or ``"panda"``.
        n: the arm's joint count.
    """

    def __init__(self, driver: str, n: int):
        if driver not in COMMAND_MESSAGES:
            raise ConfigurationError(f"driver must be one of {sorted(COMMAND_MESSAGES)}, got {driver!r}")
        self.driver = driver
        self.n = int(n)
        msg = COMMAND_MESSAGES[driver]()
        if driver == "iiwa":
            msg.num_joints, msg.joint_position, msg.num_torques = 0, [], self.n
        else:
            msg.num_joint_position, msg.joint_position, msg.num_joint_velocity, msg.joint_velocity = 0, [], 0, []
            msg.num_joint_torque = self.n
            msg.control_mode_expected = lcmt_panda_status.CONTROL_MODE_TORQUE
        self._msg = msg

    def encode(self, t: float, tau) -> bytes:
        """The command message with timestamp ``t`` (s) and torques ``tau`` (n), encoded."""
        if len(tau) != self.n:
            raise ValueError(f"{len(tau)} torques for an arm of {self.n} joints")
        self._msg.utime = int(t * 1e6)
        self._msg.joint_torque = tau.tolist() if isinstance(tau, np.ndarray) else [float(x) for x in tau]
        return self._msg.encode()


class SensorFrameWrenches(LeafSystem):
    """The plant's wrist sensor joint reactions, in each sensor's frame (the simulated F/T sensors).

    .. pydrake_system::

        name: SensorFrameWrenches
        input_ports:
        - reaction_forces
        output_ports:
        - sensor_wrenches

    Input ports:
        reaction_forces: (abstract) ``plant.get_reaction_forces_output_port()``.

    Output ports:
        sensor_wrenches: (6k) per arm [fx, fy, fz, tx, ty, tz]: the wrench the last
            link applies on the tool, at and in the sensor joint's child frame.

    Args:
        handle: the :class:`~coop_drake.plant.cooperative_plant.CooperativePlant`.
    """

    def __init__(self, handle: CooperativePlant):
        super().__init__()
        self._joints = [int(j.index()) for j in handle.sensor_joints]
        self._reactions = self.DeclareAbstractInputPort("reaction_forces", AbstractValue.Make([SpatialForce()]))
        self._port = self.DeclareVectorOutputPort("sensor_wrenches", 6 * len(self._joints), self._calc,
                                                  {self.all_input_ports_ticket()})

    def get_reaction_forces_input_port(self) -> InputPort:
        """``reaction_forces`` (abstract)."""
        return self._reactions

    def get_sensor_wrenches_output_port(self) -> OutputPort:
        """``sensor_wrenches`` (6k)."""
        return self._port

    def _calc(self, context, output) -> None:
        reactions = self._reactions.Eval(context)
        out = output.get_mutable_value()
        for i, j in enumerate(self._joints):
            F = reactions[j]
            out[6 * i:6 * i + 3] = F.translational()
            out[6 * i + 3:6 * i + 6] = F.rotational()


class ForceTorqueSender(LeafSystem):
    """``sensor_wrenches`` (6k) → one ``lcmt_force_torque`` message per arm (timestamp: the context time, µs).

    .. pydrake_system::

        name: ForceTorqueSender
        input_ports:
        - sensor_wrenches
        output_ports:
        - <arm>_force_torque (one per arm)

    Args:
        arm_names: the arms, in the stacked order (port names).
    """

    def __init__(self, arm_names):
        super().__init__()
        self._names = list(arm_names)
        self._input = self.DeclareVectorInputPort("sensor_wrenches", 6 * len(self._names))
        self._outputs = []
        for i, name in enumerate(self._names):
            self._outputs.append(self.DeclareAbstractOutputPort(
                f"{name}_force_torque", lambda: AbstractValue.Make(lcmt_force_torque()),
                lambda context, value, i=i: value.set_value(self._message(context, i)),
                {self.all_input_ports_ticket(), self.time_ticket()}))

    def get_sensor_wrenches_input_port(self) -> InputPort:
        """``sensor_wrenches`` (6k)."""
        return self._input

    def get_force_torque_output_port(self, i: int) -> OutputPort:
        """``<arm>_force_torque`` of arm i (abstract)."""
        return self._outputs[i]

    def _message(self, context, i: int):
        w = self._input.Eval(context)[6 * i:6 * i + 6]
        m = lcmt_force_torque()
        m.timestamp = int(context.get_time() * 1e6)  # truncated, as Drake's status senders set utime
        m.fx, m.fy, m.fz, m.tx, m.ty, m.tz = (float(c) for c in w)
        return m
