"""The LCM adapter systems and the scenario's ``hardware:`` section (no process, no network)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from drake import lcmt_iiwa_status, lcmt_panda_status
from pydrake.common.value import AbstractValue

from coop_drake.app.simulation import build_simulation
from coop_drake.config.hardware_config import ArmHardwareConfig, HardwareConfig
from coop_drake.config.model_files import scenario_path
from coop_drake.config.scenario import load_scenario
from coop_drake.errors import ConfigurationError, ScenarioError
from coop_drake.plant.cooperative_plant import arm_controller_plant
from coop_drake.systems.lcm_interfaces import (
    COMMAND_MESSAGES,
    STATUS_FIELDS,
    ArmStatusStack,
    ForceTorqueSender,
    SensorFrameWrenches,
    TorqueCommandEncoder,
    WorldFrameWrenches,
    status_message,
)
from coop_drake.systems.wrist_sensor import wrenches_on_load


@pytest.fixture(scope="module")
def box_run():
    """two_iiwa_box's closed loop 0.3 s into its move, and its context."""
    sim = build_simulation(load_scenario("two_iiwa_box"))
    simulator = sim.create_simulator()
    simulator.AdvanceTo(0.3)
    return sim, simulator.get_context()


def _messages_from_plant(sim, context):
    """The hardware side: the sensor-frame wrench of each arm, as lcmt_force_torque messages."""
    h = sim.handle
    sensor_frame = SensorFrameWrenches(h)
    c = sensor_frame.CreateDefaultContext()
    reactions = h.plant.get_reaction_forces_output_port().Eval(h.plant.GetMyContextFromRoot(context))
    sensor_frame.get_reaction_forces_input_port().FixValue(c, AbstractValue.Make(reactions))
    sender = ForceTorqueSender(h.arm_names)
    cs = sender.CreateDefaultContext()
    cs.SetTime(0.3)
    sender.get_sensor_wrenches_input_port().FixValue(cs, sensor_frame.get_sensor_wrenches_output_port().Eval(c))
    return [sender.get_force_torque_output_port(i).Eval(cs) for i in range(h.k)], reactions


def test_world_frame_wrenches_from_the_wire_match_the_simulated_sensor(box_run):
    sim, context = box_run
    sc = sim.scenario
    h = sim.handle
    messages, reactions = _messages_from_plant(sim, context)
    assert [m.timestamp for m in messages] == [300000, 300000]
    arm_plants = [arm_controller_plant(sc, i) for i in range(h.k)]
    world = WorldFrameWrenches(arm_plants, [a.sensor_joint for a in sc.arms], sc.gravity)
    c = world.CreateDefaultContext()
    arm_state = sim.controller.get_arm_state_input_port().Eval(sim.controller.GetMyContextFromRoot(context))
    world.get_arm_state_input_port().FixValue(c, arm_state)
    for i, m in enumerate(messages):
        world.get_force_torque_input_port(i).FixValue(c, AbstractValue.Make(m))
    ours = world.get_measured_wrenches_output_port().Eval(c)
    # The simulated sensor's kernel on the cooperative plant's state, without the tool
    # accelerations the wire does not carry: the same numbers from the arm plants' chains.
    sensor = sim.diagram.GetSubsystemByName("wrist_wrench_sensor")
    x = h.plant.GetPositionsAndVelocities(h.plant.GetMyContextFromRoot(context))
    F = np.array([reactions[int(j.index())].get_coeffs() for j in h.sensor_joints])
    expected = np.zeros(6 * h.k)
    wrenches_on_load(x, F, np.zeros((h.k, 6)), sensor._tables, np.asarray(sc.gravity, float), expected)
    np.testing.assert_allclose(ours, expected, rtol=1e-10, atol=1e-10)
    # and the full simulated measurement differs only by the tool's inertial force (small)
    full = sensor.get_measured_wrenches_output_port().Eval(sensor.GetMyContextFromRoot(context))
    assert np.max(np.abs(ours - full)) < 0.1
    assert np.max(np.abs(full)) > 10.0  # a real load is carried


def test_arm_status_stack_stacks_iiwa_and_panda_messages():
    stack = ArmStatusStack(["a", "b"], ["iiwa", "panda"], [2, 3])
    c = stack.CreateDefaultContext()
    s1 = lcmt_iiwa_status()
    s1.joint_position_measured, s1.joint_velocity_estimated = [1.0, 2.0], [10.0, 20.0]
    s2 = lcmt_panda_status()
    s2.joint_position, s2.joint_velocity = [3.0, 4.0, 5.0], [30.0, 40.0, 50.0]
    stack.get_status_input_port(0).FixValue(c, AbstractValue.Make(s1))
    stack.get_status_input_port(1).FixValue(c, AbstractValue.Make(s2))
    np.testing.assert_array_equal(stack.get_arm_state_output_port().Eval(c), [1, 2, 3, 4, 5, 10, 20, 30, 40, 50])
    for driver, msg in (("iiwa", s1), ("panda", s2)):  # status_message writes the same fields
        q_field, v_field = STATUS_FIELDS[driver]
        made = status_message(driver, getattr(msg, q_field), getattr(msg, v_field))
        assert type(made) is type(msg) and made.encode() == msg.encode()
    s2.joint_position = [3.0, 4.0]
    stack.get_status_input_port(1).FixValue(c, AbstractValue.Make(s2))
    with pytest.raises(ConfigurationError,
                       match="arm 'b': status message has 2 positions and 3 velocities, the arm has 3"):
        stack.get_arm_state_output_port().Eval(c)
    with pytest.raises(ConfigurationError, match="driver must be one of"):
        ArmStatusStack(["a"], ["ur5"], [6])


@pytest.mark.parametrize("driver", ["iiwa", "panda"])
def test_torque_command_encoder_writes_the_bytes_of_drakes_command_sender(driver):
    """Drake's sender (torque-only / torque mode) into an LcmPublisherSystem on in-memory LCM,
    against the encoder, at times whose µs truncation matters and torques of every sign."""
    from pydrake.lcm import DrakeLcm
    from pydrake.manipulation import IiwaCommandSender, IiwaControlMode, PandaCommandSender, PandaControlMode
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.lcm import LcmPublisherSystem

    n = 7
    lcm = DrakeLcm("memq://")
    received = []
    lcm.Subscribe("CMD", received.append)
    builder = DiagramBuilder()  # (the C++ message does not cross into Python: sender and publisher in a diagram)
    if driver == "iiwa":
        sender = builder.AddSystem(IiwaCommandSender(n, IiwaControlMode.kTorqueOnly))
    else:
        sender = builder.AddSystem(PandaCommandSender(n, PandaControlMode.kTorque))
    publisher = builder.AddSystem(LcmPublisherSystem.Make("CMD", COMMAND_MESSAGES[driver], lcm,
                                                          use_cpp_serializer=True))
    builder.Connect(sender.get_output_port(0), publisher.get_input_port())
    builder.ExportInput(sender.get_torque_input_port(), "torque")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    encoder = TorqueCommandEncoder(driver, n)
    rng = np.random.default_rng(3)
    for t in (0.0, 0.001, 1.2345678, 2.0000009999, 17.3):
        tau = rng.normal(scale=50.0, size=n)
        context.SetTime(t)
        diagram.get_input_port(0).FixValue(context, tau)
        publisher.ForcedPublish(publisher.GetMyContextFromRoot(context))
        lcm.HandleSubscriptions(0)
        assert received[-1] == encoder.encode(t, tau), t
        assert received[-1] == encoder.encode(t, list(tau)), t
    assert len(received) == 5
    with pytest.raises(ValueError, match="6 torques for an arm of 7 joints"):
        encoder.encode(0.0, np.zeros(6))
    with pytest.raises(ConfigurationError, match="driver must be one of"):
        TorqueCommandEncoder("ur5", 6)


def test_hardware_defaults_follow_drakes_drivers():
    one = HardwareConfig().arm_channels(["arm"], ["iiwa14.sdf"])[0]
    assert (one.driver, one.command, one.status, one.force_torque) == ("iiwa", "IIWA_COMMAND", "IIWA_STATUS",
                                                                       "FORCE_TORQUE")
    left, panda = HardwareConfig(channel_prefix="P_").arm_channels(
        ["left", "panda"], ["iiwa14.sdf", "package://drake_models/franka_description/urdf/panda_arm.urdf"])
    assert (left.command, left.status, left.force_torque) == ("P_IIWA_COMMAND_left", "P_IIWA_STATUS_left",
                                                              "P_FORCE_TORQUE_left")
    assert (panda.driver, panda.command, panda.status) == ("panda", "P_PANDA_COMMAND_panda", "P_PANDA_STATUS_panda")
    assert HardwareConfig().period(0.001) == 0.001 and HardwareConfig(status_period=0.005).period(0.001) == 0.005


def test_hardware_section_errors_name_the_field(tmp_path):
    arms = ["left", "right"]
    with pytest.raises(ScenarioError, match="hardware.arms: no arm named 'middle'"):
        HardwareConfig(arms={"middle": ArmHardwareConfig()}).validate(arms, 0.001)
    with pytest.raises(ScenarioError, match=r"hardware.arms.left.driver must be one of \['iiwa', 'panda'\]"):
        HardwareConfig(arms={"left": ArmHardwareConfig(driver="kuka")}).validate(arms, 0.001)
    with pytest.raises(ScenarioError, match="hardware.status_timeout must be finite and > 0"):
        HardwareConfig(status_timeout=-1.0).validate(arms, 0.001)
    with pytest.raises(ScenarioError, match="hardware.status_period 0.0005 s is shorter than the plant's time step"):
        HardwareConfig(status_period=0.0005).validate(arms, 0.001)
    with pytest.raises(ScenarioError, match="channel 'S' is used twice"):
        HardwareConfig(arms={"left": ArmHardwareConfig(status_channel="S"),
                             "right": ArmHardwareConfig(status_channel="S")}).arm_channels(arms, ["a", "b"])
    base = open(scenario_path("two_iiwa_box"), encoding="utf-8").read()
    good = tmp_path / "good.yaml"
    good.write_text(base + "\nhardware:\n  channel_prefix: X_\n  arms: {right: {status_channel: RS}}\n")
    sc = load_scenario(good)
    channels = sc.hardware_config().arm_channels(["left", "right"], [a.model for a in sc.arms])
    assert channels[1].status == "X_RS" and channels[0].status == "X_IIWA_STATUS_left"
    bad = tmp_path / "bad.yaml"
    bad.write_text(base + "\nhardware:\n  status_timout: 1.0\n")
    with pytest.raises(ScenarioError, match="unknown key 'status_timout' in hardware.*did you mean 'status_timeout'"):
        load_scenario(bad)
    bad.write_text(base + "\nhardware:\n  arms: {centre: {driver: iiwa}}\n")
    with pytest.raises(ScenarioError, match="hardware.arms: no arm named 'centre'"):
        load_scenario(bad)
    assert math.isfinite(sc.hardware_config().status_timeout)
