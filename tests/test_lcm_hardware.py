"""The controller on the robots' LCM wire (``coop-drake hardware-sim`` / ``control``).

Real processes on real loopback LCM (UDP multicast, ttl=0): each test has its own
port and channel prefix, so runs cannot cross. The safety tests play the hardware in
the test process (a real publisher of status and F/T messages) against a real
``control`` subprocess.
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_iiwa_status
from hostile import CommandProcess
from pydrake.lcm import DrakeLcm

from coop_drake.app import exit_codes
from coop_drake.app.simulation import build_simulation, load_log, run_simulation
from coop_drake.config.scenario import load_scenario
from coop_drake.plant.cooperative_plant import arm_controller_plant
from coop_drake.plant.initial_configuration import solve_initial_configuration

_PORTS = itertools.count(7800 + (os.getpid() % 500) * 2)
#: The loopback run may differ from the single-process simulation only where a cycle is
#: late (a command applied a step later) or by the tool-inertia term the F/T message
#: cannot carry: load position error within 0.05 mm + 2 %, orientation within 0.01°.
POSITION_TOLERANCE_M, POSITION_TOLERANCE_REL, ANGLE_TOLERANCE_DEG = 5e-5, 0.02, 0.01


def _url() -> str:
    return f"udpm://239.255.76.67:{next(_PORTS)}?ttl=0"


def _error_at(path: Path, t: float) -> np.ndarray:
    with np.load(path) as d:
        times, values = d["load_pose_error/t"], d["load_pose_error/values"]
    return values[int(np.argmin(np.abs(times - t)))]


def _loopback_run(scenario_name: str, t_check: float, tmp_path: Path, *control_options):
    """hardware-sim and control (with ``control_options``) as two real subprocesses; control
    interrupted once past t_check, then the hardware; returns the control's log folder and
    both exit codes."""
    url, prefix = _url(), f"T{os.getpid()}_{scenario_name}_"
    # generous timeouts: the shared test machine may stall a process for a few 0.1 s
    hw = CommandProcess("hardware-sim", scenario_name, "--lcm-url", url, "--channel-prefix", prefix,
                        "--command-timeout", "2")
    out = tmp_path / "control"
    ctl = CommandProcess("control", scenario_name, "--lcm-url", url, "--channel-prefix", prefix, "--output", str(out),
                   "--status-timeout", "2", *control_options)
    try:
        ctl.wait_for(f"t = {t_check:.3f} s")
        ctl.interrupt()
        ctl_code = ctl.finish()
        hw.wait_for("brakes on (status goes on")  # the hardware saw the commands stop
        hw.interrupt()
        hw_code = hw.finish()
    finally:
        ctl.kill()
        hw.kill()
    return out, ctl, hw, ctl_code, hw_code


def _check_tracks_like_simulation(scenario, out: Path, t_check: float) -> None:
    log = run_simulation(build_simulation(scenario, log_period=0.001), duration=t_check, handle_signals=False)
    e_sim = log["load_pose_error"].values[-1]
    e_lcm = _error_at(out / "log.npz", t_check)
    hardware = load_log(out / "log.npz")
    for name, s in hardware.signals.items():  # both logs' units and labels are the signal table's
        assert (s.unit, s.labels) == (log[name].unit, log[name].labels), name
    dp = np.linalg.norm(e_lcm[:3] - e_sim[:3])
    assert dp <= POSITION_TOLERANCE_M + POSITION_TOLERANCE_REL * np.linalg.norm(e_sim[:3]), (e_lcm, e_sim)
    assert np.degrees(np.linalg.norm(e_lcm[3:] - e_sim[3:])) <= ANGLE_TOLERANCE_DEG, (e_lcm, e_sim)


def _check_clean_exits(ctl, hw, ctl_code, hw_code, out: Path) -> None:
    assert ctl_code == exit_codes.interrupted(signal.SIGINT), (ctl.out[-5:], ctl.err[-5:])
    assert hw_code == exit_codes.interrupted(signal.SIGINT), (hw.out[-5:], hw.err[-5:])
    assert not any("Traceback" in line for line in ctl.err + hw.err), ctl.err + hw.err
    assert any("coop-drake control: interrupted (SIGINT)" in line for line in ctl.out)
    assert any("coop-drake hardware-sim: interrupted (SIGINT)" in line for line in hw.out)
    timing = [line for line in ctl.out if line.startswith("timing ")]
    assert timing and '"latency_us"' in timing[0] and '"missed_cycles"' in timing[0]
    assert (out / "timing.json").is_file() and (out / "log.npz").is_file()
    # the loop starts on a complete set of wrist messages: its maxima count from the first sample
    assert load_log(out / "log.npz").first_measured_sample() == 0


def test_two_iiwa_box_over_loopback_lcm_tracks_like_the_simulation(tmp_path):
    t_check = 3.0
    out, ctl, hw, ctl_code, hw_code = _loopback_run("two_iiwa_box", t_check, tmp_path)
    _check_clean_exits(ctl, hw, ctl_code, hw_code, out)
    _check_tracks_like_simulation(load_scenario("two_iiwa_box"), out, t_check)


def test_mixed_iiwa_and_panda_over_loopback_lcm(tmp_path, drake_models):
    t_check = 2.0
    out, ctl, hw, ctl_code, hw_code = _loopback_run("iiwa_panda_mixed", t_check, tmp_path, "--busy-wait")
    _check_clean_exits(ctl, hw, ctl_code, hw_code, out)
    assert '"busy_wait": true' in (out / "timing.json").read_text()  # (this run polls LCM between cycles)
    assert any("panda (panda): command T" in line and "PANDA_COMMAND_panda" in line for line in hw.out)
    _check_tracks_like_simulation(load_scenario("iiwa_panda_mixed"), out, t_check)


# --- safety, against a hardware played by the test --------------------------------------

class _FakeHardware:
    """Publishes two_iiwa_box's status (at its initial configuration, at rest) and zero F/T
    at about 1 kHz on real LCM; ``fault`` changes what it sends from a given cycle on."""

    def __init__(self, url: str, prefix: str):
        sc = load_scenario("two_iiwa_box")
        self.q = solve_initial_configuration(sc).q_arms
        self.lcm = DrakeLcm(url)
        self.prefix = prefix
        self.arms = [a.name for a in sc.arms]
        self.commands: list[tuple[float, str, lcmt_iiwa_command]] = []
        for arm in self.arms:
            self.lcm.Subscribe(f"{prefix}IIWA_COMMAND_{arm}", lambda data, arm=arm: self.commands.append(
                (time.monotonic(), arm, lcmt_iiwa_command.decode(data))))
        self.fault_at: int | None = None
        self.fault = None
        self.send_force_torque = True
        self.cycle = 0
        self.fault_time: float | None = None
        self.fault_utime: int | None = None  # the timestamp of the first faulty status
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(10)

    def _status(self, i: int, utime: int) -> lcmt_iiwa_status:
        m = lcmt_iiwa_status()
        m.utime, m.num_joints = utime, 7
        m.joint_position_measured = [float(x) for x in self.q[i]]
        for f in ("joint_velocity_estimated", "joint_position_commanded", "joint_position_ipo", "joint_torque_measured",
                  "joint_torque_commanded", "joint_torque_external"):
            setattr(m, f, [0.0] * 7)
        return m

    def _run(self):
        while not self._stop.is_set():
            utime = 1000 * self.cycle
            faulty = self.fault_at is not None and self.cycle >= self.fault_at
            if faulty and self.fault_time is None:
                self.fault_time, self.fault_utime = time.monotonic(), utime
            for i, arm in enumerate(self.arms):
                status, ft = self._status(i, utime), lcmt_force_torque()
                ft.timestamp = utime
                if faulty:
                    status, ft = self.fault(i, status, ft)
                if status is not None:
                    self.lcm.Publish(f"{self.prefix}IIWA_STATUS_{arm}", status.encode())
                if ft is not None and self.send_force_torque:
                    self.lcm.Publish(f"{self.prefix}FORCE_TORQUE_{arm}", ft.encode())
            self.lcm.HandleSubscriptions(0)
            self.cycle += 1
            time.sleep(0.001)


def _control_against_fake(tmp_path, fault, *, fault_after_commands: int = 200, send_force_torque: bool = True,
                          timeout: float = 240.0, control_options=()):
    url, prefix = _url(), f"S{os.getpid()}_{tmp_path.name[-12:]}_"
    with _FakeHardware(url, prefix) as hw:
        hw.send_force_torque = send_force_torque
        ctl = CommandProcess("control", "two_iiwa_box", "--lcm-url", url, "--channel-prefix", prefix, *control_options)
        try:
            end = time.monotonic() + timeout
            while fault is not None and len(hw.commands) < fault_after_commands and time.monotonic() < end:
                assert ctl.proc.poll() is None, (ctl.out, ctl.err)
                time.sleep(0.05)
            if fault is not None:
                hw.fault, hw.fault_at = fault, hw.cycle + 1
            code = ctl.finish(timeout)
        finally:
            ctl.kill()
        time.sleep(0.5)  # any command still on its way
    return ctl, code, hw


def _stop_message(ctl) -> str:
    lines = [line for line in ctl.err if "stopped commanding" in line]
    assert lines, (ctl.out[-10:], ctl.err[-10:])
    return lines[0]


def _no_command_answers_the_fault(hw, *, fault_answered: bool = False) -> None:
    """No command answers a status sent after the fault began: a command carries the
    timestamp of the status set it was computed from, so every command must answer one
    before the fault (or the first faulty one, if ``fault_answered``: a frozen timestamp is
    fresh the first time it comes), and none is sent twice for one status set (nothing
    repeats an old command after the fault either). Counted in status sets, not in time:
    it holds on a loaded machine, where commands computed before the fault may still be
    on their way after it."""
    assert hw.fault_time is not None and hw.fault_utime is not None
    last = hw.fault_utime if fault_answered else hw.fault_utime - 1
    late = [c for c in hw.commands if c[2].utime > last]
    assert not late, f"{len(late)} commands answer statuses after the fault (utime {hw.fault_utime})"
    for arm in hw.arms:
        stamps = [c[2].utime for c in hw.commands if c[1] == arm and c[0] > hw.fault_time]
        assert len(stamps) == len(set(stamps)), f"arm {arm}: a command repeated after the fault"


def _stopped_by(tmp_path, fault, *, fault_answered: bool = False, **options) -> str:
    """``control`` against the fake hardware with ``fault``: it must stop (exit 2) and command
    nothing that answers a status after the fault; returns its stop message."""
    ctl, code, hw = _control_against_fake(tmp_path, fault, **options)
    assert code == exit_codes.STOPPED
    message = _stop_message(ctl)
    _no_command_answers_the_fault(hw, fault_answered=fault_answered)
    return message


def _velocity_fault(arm: int, joint: int, value: float):
    """A fault that sets joint ``joint``'s velocity in arm ``arm``'s status to ``value``."""
    def fault(i, status, ft):
        if i == arm:
            v = list(status.joint_velocity_estimated)
            v[joint] = value
            status.joint_velocity_estimated = v
        return status, ft
    return fault


def test_nan_in_a_status_message_stops_commanding_with_the_joint_named(tmp_path):
    message = _stopped_by(tmp_path, _velocity_fault(0, 3, math.nan))
    assert (
        "joint_velocity_estimated[3] = nan" in message and "iiwa_joint_4" in message and "IIWA_STATUS_left" in message
    )


def test_a_dropped_channel_stops_commanding_naming_the_channel(tmp_path):
    def drop_right_force_torque(i, status, ft):
        return status, (None if i == 1 else ft)

    # (polling LCM instead of blocking: the silence is detected all the same)
    message = _stopped_by(tmp_path, drop_right_force_torque, control_options=("--busy-wait",))
    assert "FORCE_TORQUE_right dropped" in message and "while the other channels go on" in message


def test_stale_status_stops_commanding(tmp_path):
    frozen = {}

    def freeze(i, status, ft):
        stamp = frozen.setdefault("utime", status.utime)
        status.utime, ft.timestamp = stamp, stamp
        return status, ft

    message = _stopped_by(tmp_path, freeze, fault_answered=True)
    assert "stale status on" in message and "timestamp has not advanced for 0.25 s" in message


def test_refuses_to_start_without_fresh_status_and_holds_gravity_meanwhile(tmp_path):
    ctl, code, hw = _control_against_fake(tmp_path, None, send_force_torque=False)
    assert code == exit_codes.STOPPED
    message = _stop_message(ctl)
    assert "refusing to start" in message and "FORCE_TORQUE_left" in message and "FORCE_TORQUE_right" in message
    assert "IIWA_STATUS" not in message.split("nothing received on")[1]
    # until then each arm that reported got the torque holding it against gravity (the arm alone)
    sc = load_scenario("two_iiwa_box")
    for i, arm in enumerate(hw.arms):
        plant = arm_controller_plant(sc, i)
        context = plant.CreateDefaultContext()
        plant.SetPositions(context, hw.q[i])
        expected = -plant.CalcGravityGeneralizedForces(context)
        sent = [c for c in hw.commands if c[1] == arm]
        assert sent, f"no command for arm {arm}"
        assert sent[-1][2].num_joints == 0  # torque-only mode
        np.testing.assert_allclose(sent[-1][2].joint_torque, expected, rtol=1e-9, atol=1e-9)


def test_a_joint_speed_beyond_its_limit_stops_commanding(tmp_path):
    message = _stopped_by(tmp_path, _velocity_fault(1, 0, 5.0))  # iiwa_joint_1's limit is 1.48 rad/s
    assert "speed 5 rad/s of arm 'right', joint 'iiwa_joint_1' exceeds" in message and "its limit 1.484" in message


def _kernel_specialisations() -> dict:
    """Each numba kernel of the package and its number of compiled (or loaded) signatures."""
    import numba

    counts = {}
    for name, module in list(sys.modules.items()):
        if name.startswith("coop_drake"):
            for attr, value in vars(module).items():
                if isinstance(value, numba.core.registry.CPUDispatcher):
                    counts[f"{name}.{attr}"] = len(value.signatures)
    return counts


def _status_set(loop, q_arms, i: int):
    """Status and F/T messages of cycle i: the arms near their initial configuration, moving slowly."""
    from coop_drake.systems.lcm_interfaces import status_message

    statuses, wrenches = [], []
    for c, q in zip(loop.channels, q_arms):
        statuses.append(status_message(c.driver, np.asarray(q) + 1e-4 * i, [0.1] * len(q)))
        ft = lcmt_force_torque()
        ft.fx, ft.fy, ft.fz, ft.tx, ft.ty, ft.tz = 1.0 * i, -2.0, 30.0, 0.1, 0.2 * i, -0.3
        wrenches.append(ft)
    return statuses, wrenches


def test_control_cycle_equals_the_adapter_systems_diagram_and_compiles_nothing():
    """The loop's cycle (the controller's inputs set from the messages directly) gives τ and
    [P̂; ∫e_f] bit for bit equal to the same controller wired to ArmStatusStack,
    WorldFrameWrenches and LoadTrajectorySource in a diagram; and after build_control
    (its warm-up) no cycle compiles or loads a kernel."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.framework import DiagramBuilder

    from coop_drake.app.hardware.control import build_control
    from coop_drake.app.simulation import add_scenario_controller
    from coop_drake.plant.cooperative_plant import AddCooperativePlant
    from coop_drake.systems.lcm_interfaces import ArmStatusStack, WorldFrameWrenches
    from coop_drake.systems.trajectory_source import LoadTrajectorySource

    sc = load_scenario("two_iiwa_box")
    loop = build_control(sc, lcm_url=_url())
    q_arms = solve_initial_configuration(sc).q_arms
    before = _kernel_specialisations()

    builder = DiagramBuilder()
    handle = AddCooperativePlant(DiagramBuilder(), sc)
    parts = add_scenario_controller(builder, sc, handle, sc.controller)
    ctl = parts.controller
    names, dofs = list(handle.arm_names), list(handle.num_joints)
    stack = builder.AddSystem(ArmStatusStack(names, [c.driver for c in loop.channels], dofs))
    world = builder.AddSystem(WorldFrameWrenches(parts.arm_plants, [a.sensor_joint for a in sc.arms], sc.gravity))
    X = parts.initial.X_WLoad
    source = builder.AddSystem(LoadTrajectorySource(sc.trajectory.build(X.translation(), X.rotation().matrix())))
    builder.Connect(stack.get_arm_state_output_port(), ctl.get_arm_state_input_port())
    builder.Connect(stack.get_arm_state_output_port(), world.get_arm_state_input_port())
    builder.Connect(world.get_measured_wrenches_output_port(), ctl.get_measured_wrenches_input_port())
    builder.Connect(source.get_desired_load_state_output_port(), ctl.get_desired_load_state_input_port())
    status_ports = [builder.ExportInput(stack.get_status_input_port(i), f"s{i}") for i in range(len(names))]
    ft_ports = [builder.ExportInput(world.get_force_torque_input_port(i), f"f{i}") for i in range(len(names))]
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    ctl_context = ctl.GetMyMutableContextFromRoot(context)
    xc = ctl_context.get_mutable_continuous_state_vector()
    xc0 = xc.CopyToVector()

    t_prev = None
    for i in range(6):
        t = 1e-3 * i
        statuses, wrenches = _status_set(loop, q_arms, i)
        x, xc_loop, tau, _ = loop.step(statuses, wrenches, t_prev, t)
        for port, msg in zip(status_ports + ft_ports, statuses + wrenches):
            diagram.get_input_port(port).FixValue(context, AbstractValue.Make(msg))
        if t_prev is not None:
            context.SetTime(t_prev)
            xdot = ctl.EvalTimeDerivatives(ctl_context).get_vector().CopyToVector()
            xc.SetFromVector(xc.CopyToVector() + (t - t_prev) * xdot)
        context.SetTime(t)
        np.testing.assert_array_equal(tau, ctl.get_actuation_output_port().Eval(ctl_context))
        np.testing.assert_array_equal(xc_loop, xc.CopyToVector())
        np.testing.assert_array_equal(x, stack.get_arm_state_output_port().Eval(stack.GetMyContextFromRoot(context)))
        assert loop.first_violation(x, xc_loop, tau)[0] == 0
        t_prev = t
    assert np.max(np.abs(xc_loop - xc0)) > 1e-6  # the estimator moved: the comparison is not of the initial state
    after = {name: count for name, count in _kernel_specialisations().items() if name in before}
    assert after == before, {name: (before[name], after[name]) for name in after if after[name] != before[name]}
