"""``coop-drake control SCENARIO``: the adaptive controller against the robots' LCM wire.

The controller is the same :class:`~coop_drake.systems.controller.AdaptiveCooperativeController`
a simulation builds (:func:`~coop_drake.app.simulation.add_scenario_controller`); the loop
sets its three inputs itself each cycle (fixed input values), with the functions of the
LCM adapters of :mod:`coop_drake.systems.lcm_interfaces`, and publishes the command bytes
Drake's senders would::

    <arm>_status ──stack_arm_state──────────────────────▶ arm_state ─────────┐
    <arm>_force_torque ──WorldFrameWrenches.wrenches_from_messages──▶ measured_wrenches ─▶ controller
    trajectory.evaluate_vector(t) ──────────────────────▶ desired_load_state ┘      │ actuation
    LCM ◀── TorqueCommandEncoder (IiwaCommandSender / PandaCommandSender bytes) ◀──┘

(No Python systems between the messages and the controller: each costs a callback and a
cache entry per cycle. :class:`~coop_drake.systems.lcm_interfaces.ArmStatusStack` and
:class:`~coop_drake.systems.lcm_interfaces.WorldFrameWrenches` are the same conversions
as systems, for a diagram of one's own.)

Event-driven loop (no Simulator): it waits on LCM; when every arm's status and every
wrist sensor's message of one timestamp t has arrived (a complete set), it sets the
set as the inputs, takes the controller's continuous state [P̂; ∫e_f] one explicit-Euler
step over the measured period from the previous set's time t_p (the step Drake's
simulator takes after a plant step: x_c ← x_c + (t − t_p)·f(t_p, x_c, new measurement),
with the desired state at t_p that the previous cycle computed), sets the time to t
(t − t_first of the status timestamps) and the desired state at t, evaluates the
actuation, checks it and publishes the torque commands. The state-only half of the law
is computed once for both evaluations (the controller caches it on ``arm_state``), so
the loop reproduces the single-process simulation's arithmetic whenever no cycle is late.

Safety: it refuses to start (exit 2) without a complete set of fresh status within
``hardware.startup_timeout``; until then it holds the arms that did report with a
gravity-compensating torque (the arm plants' ``CalcGravityGeneralizedForces``). It
stops commanding (exit 2, the reason printed) on a channel without a new message for
``hardware.status_timeout`` (dropped) or whose timestamp does not advance (stale), status
timestamps that jump by more than ``hardware.status_timeout`` between two cycles, a
NaN/Inf or a wrong size in a message, a torque above its joint's bound
(``hardware.max_torque``, else 5 × the joint's own effort limit, as in simulation) or a
joint speed above
``max_speed_ratio`` × its limit (:func:`coop_drake.app.step_checks.first_violation`, the
simulation's bounds), or an error of the controller. SIGINT/SIGTERM/SIGHUP end it
cleanly (exit 128 + signal).

One controller per channel set: before it sends anything it listens on its command channels
for :func:`listen_seconds` (another controller commanding there: it refuses to start,
exit 2), and while it runs it counts the messages on them against those it sent (LCM
delivers a process's own messages back to it): one more than it sent is another
controller's, and it stops commanding (exit 2), naming the channel.

Its log goes to ``--output`` (checked and locked before the loop starts,
:func:`~coop_drake.app.hardware.control_log.prepare_control_output`), streamed as the loop
runs (:mod:`~coop_drake.app.hardware.control_log`: a SIGKILL loses at most
:data:`~coop_drake.app.hardware.control_log.STREAM_CHUNK` s of cycles) and ``log.npz`` (a
:class:`~coop_drake.app.simulation.SimulationLog`) when it ends, with ``timing.json`` (a run
that never started, e.g. refused, writes neither: an earlier run's files stay).
"""

from __future__ import annotations

import dataclasses
import gc
import json
import math
import os
import sys
import time
from typing import Any

import numpy as np
from drake import lcmt_force_torque
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, FixedInputPortValue

from coop_drake.app import exit_codes
from coop_drake.app.hardware.control_log import (
    HARDWARE_LOGGED_SIGNALS,
    ControlLog,
    prepare_control_output,
)
from coop_drake.app.hardware.timing import LoopTiming
from coop_drake.app.hardware.wire import describe_channels, make_lcm, scenario_channels
from coop_drake.app.interrupts import StopSignals, signal_name
from coop_drake.app.logged_signals import DEFAULT_LOG_PERIOD
from coop_drake.app.output.files import OutputFolder, atomic_write_text
from coop_drake.app.output.log import SimulationLog
from coop_drake.app.scenario_controller import add_scenario_controller, stacked_effort_limits
from coop_drake.app.step_checks import OK, TorqueBound, arm_kinematics, first_violation_without_drift, violation_message
from coop_drake.config.hardware_config import HardwareConfig
from coop_drake.config.scenario import Scenario
from coop_drake.errors import CoopDrakeError, OutputError, RunError
from coop_drake.plant.cooperative_plant import AddCooperativePlant
from coop_drake.plant.joint_limits import describe_stacked_joint, stacked_joint_limits
from coop_drake.systems.controller import AdaptiveCooperativeController
from coop_drake.systems.lcm_interfaces import (
    FORCE_TORQUE_FIELDS,
    STATUS_FIELDS,
    STATUS_MESSAGES,
    TorqueCommandEncoder,
    WorldFrameWrenches,
    stack_arm_state,
    status_message,
)
from coop_drake.trajectories.load_state_layout import DESIRED_LOAD_STATE_SIZE
from coop_drake.trajectories.load_trajectory import LoadTrajectory

__all__ = ["ControlLoop", "build_control", "run_control", "prepare_control_output", "listen_seconds",
           "HARDWARE_LOGGED_SIGNALS", "gravity_hold_torques"]


def listen_seconds(period: float) -> float:
    """How long ``control`` listens on its command channels before it sends anything: 0.1 s,
    or 20 status periods if longer (another controller answers every status)."""
    return max(0.1, 20 * period)


@dataclasses.dataclass
class ControlLoop:
    """The controller, its context and its LCM ends (from :func:`build_control`).

    ``diagram`` holds the controller alone with its three inputs exported and fixed
    (``arm_state_input``, ``measured_wrenches_input``, ``desired_load_state_input``);
    :meth:`set_measurement`, :meth:`set_desired` and :meth:`publish` are the cycle's
    steps between the wire and the controller (see the module docstring)."""

    scenario: Scenario
    diagram: Diagram
    context: Context
    controller: AdaptiveCooperativeController
    channels: list
    config: HardwareConfig
    lcm: DrakeLcm
    period: float
    arm_state_input: FixedInputPortValue
    measured_wrenches_input: FixedInputPortValue
    desired_load_state_input: FixedInputPortValue
    wrench_converter: WorldFrameWrenches
    trajectory: LoadTrajectory
    arm_plants: list
    joint_limits: list
    torque_bound: TorqueBound
    speed_bound: np.ndarray
    true_robot_parameters: np.ndarray
    true_load_parameters: np.ndarray
    effort_limits: np.ndarray

    def __post_init__(self):
        self.arm_names = [c.arm for c in self.channels]
        self.drivers = [c.driver for c in self.channels]
        self.dofs = [p.num_positions() for p in self.arm_plants]
        self.starts = np.cumsum([0] + self.dofs)
        self.encoders = [TorqueCommandEncoder(d, n) for d, n in zip(self.drivers, self.dofs)]
        n, k = int(self.starts[-1]), len(self.channels)
        self._arm_state = np.zeros(2 * n)
        self._wrenches = np.zeros(6 * k)
        self._desired, self._desired_prev = np.empty(DESIRED_LOAD_STATE_SIZE), np.empty(DESIRED_LOAD_STATE_SIZE)
        self._controller_context = self.controller.GetMyMutableContextFromRoot(self.context)
        self._xc = self._controller_context.get_mutable_continuous_state_vector()
        self._actuation = self.controller.get_actuation_output_port()
        # (the drift is not checked: no load pose on the wire)
        self._kinematics = arm_kinematics(self.controller.arm_set)
        self._v_index = np.arange(n, 2 * n, dtype=np.int64)
        self.sent = [0] * k  # per arm, the commands this loop published

    def first_violation(self, x, xc, tau) -> tuple:
        """(code, index, value) of the first bound ``x``, ``xc``, ``tau`` break, the simulation's
        per-step checks without the drift (:func:`~coop_drake.app.step_checks.first_violation_without_drift`)."""
        return first_violation_without_drift(x, xc, tau, self.torque_bound.values, self._kinematics, self._v_index,
                                             self.speed_bound)

    def set_measurement(self, statuses, force_torques) -> np.ndarray:
        """Sets the controller's ``arm_state`` and ``measured_wrenches`` from one status and
        one ``lcmt_force_torque`` message per arm (:func:`stack_arm_state`,
        :meth:`WorldFrameWrenches.wrenches_from_messages`); returns ``arm_state``."""
        stack_arm_state(statuses, self.drivers, self.dofs, self.arm_names, self._arm_state)
        self.wrench_converter.wrenches_from_messages(self._arm_state, force_torques, self._wrenches)
        self.arm_state_input.GetMutableData().get_mutable_value().SetFromVector(self._arm_state)
        self.measured_wrenches_input.GetMutableData().get_mutable_value().SetFromVector(self._wrenches)
        return self._arm_state

    def step(self, statuses, force_torques, t_prev: float | None, t: float) -> tuple:
        """One cycle's computation on a complete set of messages of time ``t`` (s of control
        time; ``t_prev`` the previous cycle's, None for the first): sets the measurement,
        takes [P̂; ∫e_f] one explicit-Euler step from ``t_prev`` to ``t`` with the derivative
        at (t_prev, the new measurement, x_d(t_prev)) — the step Drake's simulator takes
        after a plant step — then evaluates the actuation at (t, x_d(t)). Returns
        (arm_state, [P̂; ∫e_f], τ, the wall time the Euler step ended); arm_state is a
        buffer the next cycle overwrites."""
        x = self.set_measurement(statuses, force_torques)
        if t_prev is not None:  # x_c(t) = x_c(t_prev) + (t - t_prev) f(t_prev, x_c, new measurement)
            self.context.SetTime(t_prev)
            self.set_desired(self._desired_prev)  # x_d(t_prev), computed by the previous cycle
            xdot = self.controller.EvalTimeDerivatives(self._controller_context).get_vector().CopyToVector()
            self._xc.SetFromVector(self._xc.CopyToVector() + (t - t_prev) * xdot)
        t_euler = time.perf_counter()
        self.context.SetTime(t)
        self.set_desired(self.trajectory.evaluate_vector(t, self._desired))
        tau = self._actuation.Eval(self._controller_context)
        self._desired, self._desired_prev = self._desired_prev, self._desired
        return x, self._xc.CopyToVector(), tau, t_euler

    def set_desired(self, desired: np.ndarray) -> None:
        """Sets the controller's ``desired_load_state`` (19)."""
        self.desired_load_state_input.GetMutableData().get_mutable_value().SetFromVector(desired)

    def publish(self, i: int, t: float, tau) -> None:
        """Publishes arm i's torque command ``tau`` with the timestamp t (s)."""
        self.lcm.Publish(self.channels[i].command, self.encoders[i].encode(t, tau))
        self.sent[i] += 1


def build_control(scenario: Scenario, *, lcm_url: str | None = None, channel_prefix: str | None = None,
                  status_timeout: float | None = None) -> ControlLoop:
    """The controller of ``scenario`` (the one a simulation builds), its inputs fixed for the
    loop to set (see the module docstring) and its LCM ends; ``channel_prefix`` and
    ``status_timeout`` replace the scenario's if given."""
    config, channels = scenario_channels(scenario, channel_prefix, status_timeout=status_timeout)
    lcm = make_lcm(config, lcm_url, scenario.name)
    model = DiagramBuilder()  # the model of the system (grasps, the load's nominal inertia); never simulated
    handle = AddCooperativePlant(model, scenario)
    builder = DiagramBuilder()
    parts = add_scenario_controller(builder, scenario, handle, scenario.controller)
    controller = parts.controller
    names = list(handle.arm_names)
    inputs = [builder.ExportInput(port, port.get_name()) for port in (
        controller.get_arm_state_input_port(), controller.get_measured_wrenches_input_port(),
        controller.get_desired_load_state_input_port())]
    diagram = builder.Build()
    diagram.set_name(f"control_{scenario.name}")
    context = diagram.CreateDefaultContext()
    fixed = [diagram.get_input_port(i).FixValue(context, np.zeros(diagram.get_input_port(i).size())) for i in inputs]
    X_WL0 = parts.initial.X_WLoad
    trajectory = scenario.trajectory.build(X_WL0.translation(), X_WL0.rotation().matrix())
    wrenches = WorldFrameWrenches(parts.arm_plants, [a.sensor_joint for a in scenario.arms], scenario.gravity)
    limits = stacked_joint_limits(parts.arm_plants, names)
    effort = stacked_effort_limits(handle)
    torque_bound = TorqueBound.of(effort, config.max_torque or None)  # max_torque 0: the per-joint default
    speed_bound = config.max_speed_ratio * np.array([lim.velocity_limit for lim in limits])
    loop = ControlLoop(
        scenario=scenario, diagram=diagram, context=context, controller=controller, channels=channels, config=config,
        lcm=lcm, period=config.period(scenario.time_step), arm_state_input=fixed[0], measured_wrenches_input=fixed[1],
        desired_load_state_input=fixed[2], wrench_converter=wrenches, trajectory=trajectory,
                       arm_plants=parts.arm_plants,
        joint_limits=limits, torque_bound=torque_bound, speed_bound=speed_bound,
        true_robot_parameters=parts.true_robot_parameters, true_load_parameters=parts.true_load_parameters,
        effort_limits=effort)
    _warm_up(loop, parts.initial.q_arms)
    return loop


def _warm_up(loop: ControlLoop, q_arms) -> None:
    """Runs every step of a cycle once at the initial configuration (at rest, no wrench; the
    controller on a context of its own), so that the first cycle neither compiles nor loads
    a kernel: the message conversions, the law and the checks."""
    statuses = [status_message(driver, q, np.zeros(len(q))) for driver, q in zip(loop.drivers, q_arms)]
    x = loop.set_measurement(statuses, [lcmt_force_torque() for _ in q_arms]).copy()  # (the first cycle overwrites)
    context = loop.diagram.CreateDefaultContext()
    for i, value in enumerate((x, np.zeros(6 * len(q_arms)), loop.trajectory.evaluate_vector(0.0))):
        loop.diagram.get_input_port(i).FixValue(context, value)
    ctl_context = loop.controller.GetMyContextFromRoot(context)
    tau = loop.controller.get_actuation_output_port().Eval(ctl_context)
    loop.controller.EvalTimeDerivatives(ctl_context)
    loop.first_violation(x, ctl_context.get_continuous_state_vector().CopyToVector(), tau)
    for encoder in loop.encoders:
        encoder.encode(0.0, tau[:encoder.n])


class _Wire:
    """The messages of the current cycle and each channel's arrival bookkeeping."""

    def __init__(self, loop: ControlLoop):
        self.loop = loop
        k = len(loop.channels)
        self.k = k
        self.slots = [c.status for c in loop.channels] + [c.force_torque for c in loop.channels]
        self.types: list[type | None] = [STATUS_MESSAGES[c.driver] for c in loop.channels] + [None] * k
        self.last_any = [math.nan] * (2 * k)  # wall time of the last message
        self.last_new = [math.nan] * (2 * k)  # wall time of the last message with an advancing timestamp
        self.last_stamp = [-1] * (2 * k)
        self.pending: dict[int, dict[int, Any]] = {}  # timestamp -> {slot: message}
        # (stamp, {slot: message}, arrival) of a complete set not yet used
        self.complete: tuple[int, dict[int, Any], float] | None = None
        self.error: str | None = None
        self.latest: list[Any] = [None] * (2 * k)  # the last message decoded on each channel
        self.commands = [0] * k  # per arm, the messages seen on its command channel (ours come back too)

    def command_counter(self, i: int):
        def count(data: bytes) -> None:
            self.commands[i] += 1
        return count

    def foreign(self) -> str | None:
        """The message for another controller's commands on a command channel (more messages
        there than this loop sent), None if there are none."""
        for i, (seen, sent) in enumerate(zip(self.commands, self.loop.sent)):
            if seen > sent:
                channel = self.loop.channels[i].command
                return (f"another controller is commanding on {channel}: {seen - sent} message(s) there that this "
                        f"process did not send; two controllers on the same channels would fight over the arms "
                        f"(stop the other one, or give this one its own --channel-prefix / --lcm-url)")
        return None

    def handler(self, slot: int, message_type):
        def handle(data: bytes) -> None:
            now = time.perf_counter()
            try:
                msg = message_type.decode(data)
            except Exception as err:
                self.error = f"malformed message on {self.slots[slot]}: {err}"
                return
            stamp = int(msg.utime if slot < self.k else msg.timestamp)
            self.last_any[slot] = now
            self.latest[slot] = msg
            if stamp <= self.last_stamp[slot]:
                return
            self.last_stamp[slot] = stamp
            self.last_new[slot] = now
            entry = self.pending.setdefault(stamp, {})
            entry[slot] = msg
            if len(self.pending) > 1000:  # timestamps that never complete a set (a silent channel): forget them
                del self.pending[min(self.pending)]
            if len(entry) == 2 * self.k:
                self.complete = (stamp, entry, now)
                for s in [s for s in self.pending if s <= stamp]:
                    del self.pending[s]
        return handle


def _message_problem(msg, driver: str | None, n: int, channel: str, loop: ControlLoop, first_joint: int) -> str | None:
    """Why a message cannot be used (wrong size, NaN/Inf), naming the channel, field and joint; None if fine."""
    if driver is None:
        values = [getattr(msg, f) for f in FORCE_TORQUE_FIELDS]
        if math.isfinite(sum(values)):  # the fast path of every cycle
            return None
        bad = [f for f, v in zip(FORCE_TORQUE_FIELDS, values) if not math.isfinite(v)]
        return f"{bad[0]} = {getattr(msg, bad[0])} in {channel} (lcmt_force_torque)" if bad else None
    for field in STATUS_FIELDS[driver]:
        values = getattr(msg, field)
        if len(values) != n:
            return f"{channel}: {field} has {len(values)} entries, the arm has {n} joints"
        if math.isfinite(sum(values)):
            continue
        bad_joints = [j for j, v in enumerate(values) if not math.isfinite(v)]
        if bad_joints:
            j = bad_joints[0]
            return (f"{field}[{j}] = {values[j]} ({describe_stacked_joint(loop.joint_limits, first_joint + j)}) "
                    f"in {channel}")
    return None


def gravity_hold_torques(arm_plant, contexts: dict, q) -> np.ndarray:
    """The torque that holds an arm still against gravity at q: −(gravity generalized forces)
    of the controller's arm plant (the arm alone, without the load)."""
    context = contexts.setdefault(id(arm_plant), arm_plant.CreateDefaultContext())
    arm_plant.SetPositions(context, np.asarray(q, dtype=float))
    return -arm_plant.CalcGravityGeneralizedForces(context)


def _log_meta(loop: ControlLoop) -> dict:
    """The metadata of the loop's log (a SimulationLog's, without the run's status and times)."""
    return SimulationLog(
        signals={}, scenario_name=loop.scenario.name, true_robot_parameters=loop.true_robot_parameters,
        true_load_parameters=loop.true_load_parameters, arm_names=loop.arm_names, dofs=list(loop.dofs),
        effort_limits=loop.effort_limits, joint_names=[lim.name for lim in loop.joint_limits],
        velocity_limits=np.array([lim.velocity_limit for lim in loop.joint_limits]),
        wrench_measured_at_start=True,  # the loop starts on a complete set of wrist messages
    ).metadata()


def run_control(loop: ControlLoop, duration: float | None = None, *, output: str | OutputFolder | None = None,
                out=None, err=None, progress_period: float = 1.0, realtime_priority: int = 0,
                log_period: float = DEFAULT_LOG_PERIOD, busy_wait: bool = False) -> int:
    """Runs the control loop until a stop signal, ``duration`` seconds of control time, or a
    safety stop (see the module docstring). With ``output`` (a folder, or an
    :class:`~coop_drake.app.output.files.OutputFolder` the caller checked and locked) it
    streams its log there as it runs (one sample of the signals every ``log_period`` s of
    control time) and writes ``log.npz`` and ``timing.json`` (the timing of every cycle) when
    it ends. Progress goes to ``out``, stops and warnings to ``err`` (default: sys.stdout,
    sys.stderr). ``realtime_priority`` > 0 asks for that SCHED_FIFO priority for the
    process (as libfranka does for its 1 kHz loop; a warning, and normal scheduling, where
    it is not permitted). ``busy_wait``: poll LCM without blocking (the process keeps its core
    busy between cycles, so the cycle runs on a warm CPU; see docs/performance.md, "The LCM
    loop", for what it buys here). Returns the exit status (0, 2 stopped by a check or another
    controller on its channels, 3 the log could not be written, 128 + signal).

    Raises:
        OutputError: ``output`` cannot be used (checked before anything is sent).
    """
    out = sys.stdout if out is None else out  # (at call time: a redirected sys.stdout / sys.stderr counts)
    err = sys.stderr if err is None else err
    own_folder = output is not None and not isinstance(output, OutputFolder)
    folder = prepare_control_output(output) if own_folder else output
    assert folder is None or isinstance(folder, OutputFolder)
    try:
        return _run(loop, duration, folder, out, err, progress_period, realtime_priority, log_period, busy_wait)
    finally:
        if own_folder and folder is not None:
            folder.close()


def _run(loop: ControlLoop, duration, folder: OutputFolder | None, out, err, progress_period: float,
         realtime_priority: int, log_period: float, busy_wait: bool) -> int:
    cfg, lcm, ch = loop.config, loop.lcm, loop.channels
    scheduling = "normal"
    if realtime_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(realtime_priority)))
            scheduling = f"SCHED_FIFO {int(realtime_priority)}"
        except (AttributeError, OSError) as error:
            print(f"coop-drake control: warning: SCHED_FIFO priority {realtime_priority} not granted ({error}); "
                  "running with normal scheduling", file=err, flush=True)
    if busy_wait and scheduling != "normal":
        print("coop-drake control: warning: --busy-wait at SCHED_FIFO priority never yields its core: any process "
              "the kernel places on that core (the simulated hardware, LCM's other end) gets only the real-time "
              "throttling's 5 % (seen here: hardware-sim at a real-time factor of 0.005); give the loop a core of its "
              "own or use one of the two", file=err, flush=True)
    k = len(ch)
    wire = _Wire(loop)
    for slot in range(2 * k):
        lcm.Subscribe(wire.slots[slot], wire.handler(slot, wire.types[slot] or lcmt_force_torque))
    for i in range(k):
        lcm.Subscribe(ch[i].command, wire.command_counter(i))
    loop.sent = [0] * k
    ctl = loop.controller
    ctl_context = ctl.GetMyMutableContextFromRoot(loop.context)
    pose_error = ctl.get_load_pose_error_output_port()
    wrench_port = ctl.get_measured_wrenches_input_port()
    dofs, starts = loop.dofs, loop.starts
    wait_ms = 0 if busy_wait else max(1, min(10, int(cfg.status_timeout * 1e3 / 4)))
    timing = LoopTiming(loop.period)
    log = None if folder is None else ControlLog(folder.path, _log_meta(loop), loop.arm_names, dofs, log_period)
    gravity_contexts: dict = {}
    listen = listen_seconds(loop.period)
    print(f"coop-drake control: {loop.scenario.name}, {k} arms on {lcm.get_lcm_url()}\n{describe_channels(ch)}\n"
          f"listening {listen:g} s for another controller on the command channels, then waiting up to "
          f"{cfg.startup_timeout:g} s for status (holding gravity compensation meanwhile)", file=out, flush=True)
    reason, status = None, exit_codes.COMPLETED
    t0_stamp = None
    t_prev = None
    t = 0.0
    next_progress = next_log = 0.0
    held: list[float | None] = [None] * k  # per arm, the arrival time of the status it is held at
    start_wall = time.perf_counter()
    gc_was_enabled = gc.isenabled()
    signals = StopSignals()
    try:
        with signals:
            gc.disable()  # no collector pauses inside the 1 kHz loop (collected when it ends)
            while signals.received is None:
                lcm.HandleSubscriptions(wait_ms)
                now = time.perf_counter()
                if wire.error is not None:
                    raise RunError(wire.error)
                other = wire.foreign()
                if other is not None:
                    raise RunError(("refusing to start: " if t0_stamp is None else "") + other)
                if now - start_wall < listen:  # nothing sent yet: only listening
                    continue
                if t0_stamp is None and wire.complete is None:  # starting: hold the arms that reported
                    for i in range(k):
                        msg = wire.latest[i]
                        if msg is not None and wire.last_any[i] != held[i]:
                            held[i] = wire.last_any[i]
                            q = np.asarray(getattr(msg, STATUS_FIELDS[ch[i].driver][0]), dtype=float)
                            if q.shape == (dofs[i],) and np.all(np.isfinite(q)):
                                loop.publish(i, msg.utime * 1e-6,
                                             gravity_hold_torques(loop.arm_plants[i], gravity_contexts, q))
                    if now - start_wall > cfg.startup_timeout:
                        missing = [s for i, s in enumerate(wire.slots) if math.isnan(wire.last_any[i])]
                        stale = [s for i, s in enumerate(wire.slots) if not math.isnan(wire.last_any[i])]
                        raise RunError(
                            f"refusing to start: no complete set of fresh status within {cfg.startup_timeout:g} s; "
                            + (f"nothing received on {', '.join(missing)}" if missing else
                               f"messages on {', '.join(stale)} but never one timestamp on every channel")
                            + " (is the hardware or `coop-drake hardware-sim` running, on the same LCM URL and "
                              "channels?)")
                    # keep waiting for a complete set
                if wire.complete is not None:
                    stamp, msgs, arrival = wire.complete
                    wire.complete = None
                    t_start = time.perf_counter()
                    arrival = max(arrival, start_wall + listen)  # (a set held while listening: from then)
                    for slot in range(2 * k):
                        i = slot % k
                        problem = _message_problem(msgs[slot], ch[i].driver if slot < k else None, dofs[i],
                                                   wire.slots[slot], loop, int(starts[i]))
                        if problem is not None:
                            raise RunError(f"bad message: {problem}")
                    if t0_stamp is None:
                        t0_stamp = stamp
                        print(f"first complete status set at timestamp {stamp * 1e-6:.6f} s: control starts",
                              file=out, flush=True)
                    t = (stamp - t0_stamp) * 1e-6
                    if t_prev is not None and t - t_prev > cfg.status_timeout:  # no Euler step over a jump
                        raise RunError(
                            f"status timestamps jumped by {t - t_prev:.4f} s between two complete sets (t = "
                            f"{t_prev:.4f} s -> {t:.4f} s), more than the status timeout {cfg.status_timeout:g} s: "
                            "the hardware's clock jumped, or every set in between was lost")
                    t_checked = time.perf_counter()
                    try:
                        x, xc, tau, t_euler = loop.step([msgs[i] for i in range(k)], [msgs[k + i] for i in range(k)],
                                                        t_prev, t)
                        t_law = time.perf_counter()
                    except CoopDrakeError as error:
                        raise RunError(f"controller error at t = {t:.4f} s: {error}") from None
                    code, j, value = loop.first_violation(x, xc, tau)
                    if code != OK:
                        raise RunError(violation_message(code, j, value, f"at t = {t:.4f} s", ctl, loop.joint_limits,
                                                        loop.torque_bound, loop.speed_bound, cfg.max_speed_ratio))
                    t_bounds = time.perf_counter()
                    for i in range(k):
                        loop.publish(i, stamp * 1e-6, tau[starts[i]:starts[i + 1]])
                    done = time.perf_counter()
                    timing.record(stamp, arrival, done, (t_start, t_checked, t_euler, t_law, t_bounds))
                    t_prev = t
                    if log is not None and t >= next_log - 1e-9:  # a sample every log period, as a simulation logs
                        next_log += log_period
                        try:
                            F = wrench_port.Eval(ctl_context)
                        except CoopDrakeError as error:  # (not `err`: that is the stream the stop is printed to)
                            raise RunError(f"controller error at t = {t:.4f} s: {error}") from None
                        log.add(t, x, tau, pose_error.Eval(ctl_context), F)
                        if log.due(t):  # a block of the stream: after the commands are out
                            log.flush(time.perf_counter() - start_wall)
                    if t >= next_progress:
                        e = pose_error.Eval(ctl_context)
                        print(f"t = {t:.3f} s: position error {1e3 * np.linalg.norm(e[:3]):.3f} mm, orientation error "
                              f"{np.degrees(np.linalg.norm(e[3:])):.3f} deg; {timing.short()}", file=out, flush=True)
                        next_progress += progress_period
                    if duration is not None and t >= duration - 1e-9:
                        break
                if t0_stamp is not None:
                    dead = _silent_channel(wire, now, cfg.status_timeout)
                    if dead is not None:
                        raise RunError(dead)
            if signals.received is not None:
                status = exit_codes.interrupted(signals.received)
                reason = f"interrupted ({signal_name(signals.received)})"
    except RunError as stop:
        reason = str(stop)
        status = exit_codes.STOPPED
        print(f"coop-drake control: stopped commanding: {reason}", file=err, flush=True)
    except OutputError as error:  # the stream could not be written: no command goes out unlogged
        reason = f"output error: {error}"
        status = exit_codes.OUTPUT_ERROR
        print(f"coop-drake control: stopped commanding: {reason}", file=err, flush=True)
    finally:
        if gc_was_enabled:
            gc.enable()
    report = timing.report()
    report.update(scheduling=scheduling, busy_wait=bool(busy_wait), status=reason or "completed",
                  control_time=t if t0_stamp is not None else 0.0)
    print(f"coop-drake control: {reason or 'completed'}; {timing.summary()}", file=out, flush=True)
    print("timing " + json.dumps(report), file=out, flush=True)
    if log is not None and log.empty:  # it never started: nothing to write, an earlier run's files stay
        log.discard()
        print(f"coop-drake control: nothing logged; {log.folder} is left as it was", file=out, flush=True)
    elif log is not None and status != exit_codes.OUTPUT_ERROR:
        wall = time.perf_counter() - start_wall
        if signals.received is not None:
            final = f"interrupted at t = {log.last_time:.4f} s ({signal_name(signals.received)})"
        else:
            final = "completed" if reason is None else f"stopped: {reason}"
        log.finish(final, wall, None if signals.received is None else signal_name(signals.received))
        atomic_write_text(os.path.join(log.folder, "timing.json"), json.dumps(report, indent=1))
    return status


def _silent_channel(wire: _Wire, now: float, timeout: float) -> str | None:
    """The stop message for a channel without a new message for ``timeout`` s (None if all are fresh)."""
    silent = [i for i in range(2 * wire.k) if now - wire.last_new[i] > timeout]
    if not silent:
        return None
    i = silent[0]
    if now - wire.last_any[i] <= timeout:
        return (f"stale status on {wire.slots[i]}: messages arrive but their timestamp has not advanced for "
                f"{timeout:g} s (stuck at {wire.last_stamp[i] * 1e-6:.6f} s: the hardware stopped or is braked)")
    others = "" if len(silent) == 2 * wire.k else " while the other channels go on"
    return (f"channel {wire.slots[i]} dropped: no message for {now - wire.last_any[i]:.3f} s "
            f"(timeout {timeout:g} s){others}")
