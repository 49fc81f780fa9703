"""``coop-drake hardware-sim SCENARIO``: the cooperative plant in real time, speaking only LCM.

Per arm, as its driver would (Drake's ``IiwaCommandReceiver`` / ``IiwaStatusSender`` in
torque-only mode for an iiwa, the ``Panda`` twins in torque mode for a Panda):
it receives ``lcmt_iiwa_command`` / ``lcmt_panda_command`` and applies the commanded
torque as the joint torque, and publishes ``lcmt_iiwa_status`` / ``lcmt_panda_status``
and the wrist wrench as ``lcmt_force_torque`` in the sensor frame
(:class:`~coop_drake.systems.lcm_interfaces.SensorFrameWrenches`) every status period.

Timing. The plant is stepped by Drake's ``Simulator`` one step at a time against the
wall clock (step n ends at wall time t_0 + n·h): after a step it publishes, then handles
LCM until the step's deadline and copies the commands received into the subscribers'
state (their forced update events; the subscribers' own events would apply a command
one step later), so a command that answers a status (its timestamp is the status's) within the step is
applied in the next step, as the single-process simulation does, and a later one a step later
(counted as a late step). When the machine cannot keep real time (the step and its
publishing take longer than h, or the answer comes after the deadline), it waits for
the commands answering its status up to ``hardware.command_window`` past the
deadline, falling behind real time instead of applying every command a step late (the
summary reports the real-time factor); it blocks on LCM meanwhile (woken by the answer),
so that it does not compete, polling, with the controller computing that answer on a
machine that runs both. Brakes: the plant does not move until every arm has been commanded, and
stops again (its velocities set to zero and the plant no longer stepped: status keeps
coming, with a frozen timestamp and zero velocities) when an arm's commands stop for
``hardware.command_timeout``; it resumes, from rest, when they come back.

Bad commands. Every command is checked before it can reach the plant
(:func:`command_problem`): a message that does not decode, a torque vector of the wrong
size, a NaN/Inf torque, a torque beyond its joint's effort limit, a Panda command not in
torque mode. A bad command engages the brakes at once (the plant stops and holds its
position) and prints one line on stderr naming the channel and the field, e.g.
``coop-drake hardware-sim: IIWA_COMMAND_left: joint_torque has 5 entries, the arm has 7;
holding``; the plant moves again when every arm has a valid command. Only checked
commands reach the command receivers: the subscriber systems listen on a private
in-process LCM (``memq://``) to which the checked commands are forwarded.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time

import numpy as np
from drake import lcmt_force_torque, lcmt_panda_status
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import (
    IiwaCommandReceiver,
    IiwaControlMode,
    IiwaStatusSender,
    PandaCommandReceiver,
    PandaControlMode,
    PandaStatusSender,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import Demultiplexer, Multiplexer

from coop_drake.app import exit_codes
from coop_drake.app.hardware.wire import describe_channels, make_lcm, scenario_channels, wait_until
from coop_drake.app.interrupts import StopSignals, signal_name
from coop_drake.config.hardware_config import HardwareConfig
from coop_drake.config.scenario import Scenario
from coop_drake.plant.cooperative_plant import AddCooperativePlant, AddStackedArmPorts, CooperativePlant
from coop_drake.plant.initial_configuration import set_initial_configuration, solve_initial_configuration
from coop_drake.plant.joint_limits import JointLimits, arm_joint_limits
from coop_drake.systems.lcm_interfaces import COMMAND_MESSAGES, STATUS_MESSAGES, ForceTorqueSender, SensorFrameWrenches


@dataclasses.dataclass
class HardwareSim:
    """The simulated hardware's diagram and its LCM ends (from :func:`build_hardware_sim`)."""

    scenario: Scenario
    diagram: Diagram
    handle: CooperativePlant
    channels: list
    config: HardwareConfig
    lcm: DrakeLcm
    period: float
    publishers: list
    subscribers: list
    command_stamps: list  # per arm, the timestamp (µs) of its latest command
    command_wall: list  # per arm, the wall time its latest valid command arrived (NaN after a bad one)
    private_lcm: DrakeLcm  # in-process: the checked commands, for the subscriber systems
    problems: list  # per arm, what is wrong with its latest command (None: valid)


def command_problem(msg, driver: str, limits: list[JointLimits], channel: str) -> str | None:
    """What is wrong with a decoded command ``msg`` for an arm of ``driver`` whose joints have
    ``limits`` (size, NaN/Inf, effort limit, a Panda's mode), naming ``channel`` and the field;
    None if it can be applied."""
    n = len(limits)
    if driver == "panda" and msg.control_mode_expected != lcmt_panda_status.CONTROL_MODE_TORQUE:
        return (f"{channel}: control_mode_expected = {msg.control_mode_expected}, the arm runs in torque mode "
                f"(CONTROL_MODE_TORQUE = {lcmt_panda_status.CONTROL_MODE_TORQUE})")
    tau = msg.joint_torque
    if len(tau) != n:
        return f"{channel}: joint_torque has {len(tau)} entries, the arm has {n}"
    if math.isfinite(sum(tau)) and all(abs(x) <= lim.effort_limit for x, lim in zip(tau, limits)):
        return None  # the fast path of every command
    for j, (x, lim) in enumerate(zip(tau, limits)):
        unit = "N" if lim.prismatic else "N·m"
        if not math.isfinite(x):
            return f"{channel}: joint_torque[{j}] = {x} ({lim.joint})"
        if abs(x) > lim.effort_limit:
            return (f"{channel}: joint_torque[{j}] = {x:g} {unit} is beyond {lim.joint}'s effort limit "
                    f"{lim.effort_limit:g} {unit}")
    return None


def build_hardware_sim(scenario: Scenario, *, lcm_url: str | None = None, channel_prefix: str | None = None,
                       command_timeout: float | None = None) -> HardwareSim:
    """The plant of ``scenario`` with, per arm, a command subscriber and receiver, a status
    sender and publisher and a wrist F/T publisher (see the module docstring);
    ``channel_prefix`` and ``command_timeout`` replace the scenario's if given."""
    config, channels = scenario_channels(scenario, channel_prefix, command_timeout=command_timeout)
    lcm = make_lcm(config, lcm_url, scenario.name)
    period = config.period(scenario.time_step)
    builder = DiagramBuilder()
    handle = AddCooperativePlant(builder, scenario)
    arm_state, arm_actuation = AddStackedArmPorts(builder, handle)
    dofs = list(handle.num_joints)
    split = builder.AddSystem(Demultiplexer(dofs + dofs))
    builder.Connect(arm_state.get_arm_state_output_port(), split.get_input_port(0))
    torques = builder.AddSystem(Multiplexer(dofs))
    builder.Connect(torques.get_output_port(0), arm_actuation.get_arm_torques_input_port())
    k = len(dofs)
    publishers, subscribers, stamps, walls = [], [], [-1] * k, [math.nan] * k
    private = DrakeLcm("memq://")
    problems: list[str | None] = [None] * k
    printed: list[tuple[str | None, float]] = [(None, -math.inf)] * k  # per arm, the last problem printed, when
    arm_limits = [arm_joint_limits(p, c.arm) for p, c in zip(handle.arm_plants, channels)]
    for i, (ch, n) in enumerate(zip(channels, dofs)):
        q, v = split.get_output_port(i), split.get_output_port(k + i)
        sub = builder.AddSystem(LcmSubscriberSystem.Make(ch.command, COMMAND_MESSAGES[ch.driver], private,
                                                         use_cpp_serializer=True))
        subscribers.append(sub)
        if ch.driver == "iiwa":
            receiver = builder.AddSystem(IiwaCommandReceiver(n, IiwaControlMode.kTorqueOnly))
            sender = builder.AddSystem(IiwaStatusSender(n))
            builder.Connect(q, sender.get_position_commanded_input_port())  # torque-only: no position command
            builder.Connect(v, sender.get_velocity_estimated_input_port())
        else:
            receiver = builder.AddSystem(PandaCommandReceiver(n, PandaControlMode.kTorque))
            sender = builder.AddSystem(PandaStatusSender(n))
            builder.Connect(v, sender.get_velocity_measured_input_port())
        builder.Connect(sub.get_output_port(0), receiver.get_message_input_port())
        builder.Connect(q, receiver.get_position_measured_input_port())
        torque = receiver.get_commanded_torque_output_port()
        builder.Connect(torque, torques.get_input_port(i))
        builder.Connect(q, sender.get_position_measured_input_port())
        builder.Connect(torque, sender.get_torque_commanded_input_port())
        builder.Connect(torque, sender.get_torque_measured_input_port())
        pub = builder.AddSystem(LcmPublisherSystem.Make(ch.status, STATUS_MESSAGES[ch.driver], lcm,
                                                        publish_period=period,
                                                        use_cpp_serializer=True))
        builder.Connect(sender.get_output_port(0), pub.get_input_port(0))
        publishers.append(pub)

        def note(data, i=i, ch=ch, message_type=COMMAND_MESSAGES[ch.driver],
                 limits=arm_limits[i]):  # checks a command; forwards a valid one
            now = time.perf_counter()
            try:
                msg = message_type.decode(data)
                problem = command_problem(msg, ch.driver, limits, ch.command)
            except Exception as err:  # (LCM's decoder raises ValueError, struct.error, ...)
                msg, problem = None, f"{ch.command}: not a {message_type.__name__} message ({len(data)} bytes: {err})"
            if problem is None:
                assert msg is not None
                problems[i], walls[i], stamps[i] = None, now, msg.utime
                private.Publish(ch.command, msg.encode())  # re-encoded: exactly the bytes of the fields checked
                return
            problems[i], walls[i] = problem, math.nan
            if printed[i][0] != problem or now - printed[i][1] > 1.0:  # once per problem (again every second)
                printed[i] = (problem, now)
                print(f"coop-drake hardware-sim: {problem}; holding", file=sys.stderr, flush=True)

        lcm.Subscribe(ch.command, note)
    wrenches = builder.AddSystem(SensorFrameWrenches(handle))
    builder.Connect(handle.plant.get_reaction_forces_output_port(), wrenches.get_reaction_forces_input_port())
    ft = builder.AddSystem(ForceTorqueSender(handle.arm_names))
    builder.Connect(wrenches.get_sensor_wrenches_output_port(), ft.get_sensor_wrenches_input_port())
    for i, ch in enumerate(channels):
        pub = builder.AddSystem(LcmPublisherSystem.Make(ch.force_torque, lcmt_force_torque, lcm, publish_period=period))
        builder.Connect(ft.get_force_torque_output_port(i), pub.get_input_port(0))
        publishers.append(pub)
    diagram = builder.Build()
    diagram.set_name(f"hardware_sim_{scenario.name}")
    return HardwareSim(scenario=scenario, diagram=diagram, handle=handle, channels=channels, config=config, lcm=lcm,
                       period=period, publishers=publishers, subscribers=subscribers, command_stamps=stamps,
                       command_wall=walls, private_lcm=private, problems=problems)


def run_hardware_sim(hw: HardwareSim, duration: float | None = None, *, realtime_rate: float = 1.0,
                     out=None) -> int:
    """Runs the simulated hardware until SIGINT/SIGTERM/SIGHUP (or ``duration`` simulated
    seconds); prints what happens (brakes, a summary) to ``out``. ``realtime_rate`` < 1
    runs slower than real time (simulated seconds per wall second; the status period
    and the command timeout stay wall-clock). Returns the exit status: 0 after
    ``duration``, 128 + the signal's number after a stop signal."""
    out = sys.stdout if out is None else out  # (at call time: a redirected sys.stdout counts)
    if not (math.isfinite(realtime_rate) and realtime_rate > 0):
        raise ValueError(f"realtime_rate must be finite and > 0, got {realtime_rate}")
    scenario, lcm = hw.scenario, hw.lcm
    h = scenario.time_step
    simulator = Simulator(hw.diagram)
    context = simulator.get_mutable_context()
    plant_context = hw.handle.plant.GetMyMutableContextFromRoot(context)
    set_initial_configuration(hw.handle, plant_context, solve_initial_configuration(
        hw.handle.description, arm_plants=hw.handle.arm_plants))
    simulator.Initialize()
    pub_contexts = [p.GetMyContextFromRoot(context) for p in hw.publishers]
    subscribers = [(s, s.GetMyMutableContextFromRoot(context)) for s in hw.subscribers]
    timeout = hw.config.command_timeout
    window = hw.config.command_window
    names = [c.command for c in hw.channels]
    print(f"coop-drake hardware-sim: {scenario.name}, {hw.handle.k} arms, plant step {h * 1e3:g} ms, status every "
          f"{hw.period * 1e3:g} ms on {lcm.get_lcm_url()}\n{describe_channels(hw.channels)}\n"
          "brakes on until every arm is commanded", file=out, flush=True)
    steps = late = brake_events = 0
    moved_time = moving_wall = 0.0
    braked, ever_moved = True, False
    status = exit_codes.COMPLETED
    with StopSignals() as signals:
        next_publish = time.perf_counter()
        while signals.received is None:
            t = context.get_time()
            if duration is not None and t >= duration - 1e-12:
                break
            if braked:
                now = time.perf_counter()
                if now >= next_publish:  # status with the frozen timestamp, at the status rate
                    for p, c in zip(hw.publishers, pub_contexts):
                        p.ForcedPublish(c)
                    next_publish = now + hw.period / realtime_rate
                wait_until(min(next_publish, time.perf_counter() + 1e-3), lcm)
                now = time.perf_counter()
                fresh = [now - w <= timeout for w in hw.command_wall]
                if all(fresh):
                    braked = False
                    print(f"t = {t:.4f} s: every arm commanded, {'resuming' if ever_moved else 'starting'}",
                          file=out, flush=True)
                    ever_moved = True
                    wall_ref, t_ref = time.perf_counter(), t
                continue
            hw.private_lcm.HandleSubscriptions(0)  # the checked commands, to the subscriber systems
            for sub, sub_context in subscribers:  # the commands handled so far, into this step (not the next)
                sub.ExecuteForcedEvents(sub_context)
            step_wall = time.perf_counter()
            steps += 1
            simulator.AdvanceTo(steps * h)  # on the grid of the plant's and publishers' periodic events (k·h)
            deadline = wall_ref + (context.get_time() - t_ref) / realtime_rate
            window_end = max(deadline, time.perf_counter() + window)
            answer = int(context.get_time() * 1e6) - 1  # a command stamped with this status's time (±1 µs)
            wait_until(deadline, lcm)
            while (any(c < answer for c in hw.command_stamps)  # behind real time: wait for the answer
                   and time.perf_counter() < window_end):
                lcm.HandleSubscriptions(1)  # blocks until a message (the answer) or 1 ms: no polling meanwhile
            now = time.perf_counter()
            moving_wall += now - step_wall
            moved_time += h
            if any(c < answer for c in hw.command_stamps):
                late += 1
            stale = [names[i] for i, w in enumerate(hw.command_wall) if now - w > timeout]
            bad = [names[i] for i, p in enumerate(hw.problems) if p is not None]
            if stale or bad:
                braked = True
                brake_events += 1
                next_publish = now
                hw.handle.plant.SetVelocities(plant_context, np.zeros(hw.handle.plant.num_velocities()))  # stopped
                why = (f"a bad command on {', '.join(bad)}" if bad else
                       f"no command on {', '.join(stale)} for {timeout:g} s")
                print(f"t = {context.get_time():.4f} s: {why}: brakes on (status goes on with a frozen timestamp)",
                      file=out, flush=True)
        if signals.received is not None:
            status = exit_codes.interrupted(signals.received)
    how = f"interrupted ({signal_name(signals.received)})" if signals.received is not None else "completed"
    print(f"coop-drake hardware-sim: {how} at t = {context.get_time():.4f} s: {steps} plant steps, "
          f"{late} applied a command older "
          f"than the last status (late), brakes engaged {brake_events} time(s) after the start; real-time factor "
          f"{moved_time / max(moving_wall, 1e-9):.3f} while moving", file=out, flush=True)
    return status
