"""The run loop of a built simulation (:func:`run_simulation`): Drake's ``Simulator``
advanced chunk by chunk with the step checks as its monitor, the log drained to a stream
(:class:`_LogDrain`), run actions such as a payload change (:func:`payload_change_action`),
the stop signals handled, and the run's :class:`~coop_drake.app.output.log.SimulationLog`.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING

import numpy as np
from pydrake.systems.analysis import Simulator

from coop_drake.app.interrupts import StopSignals, signal_name
from coop_drake.app.logged_signals import check_log_fits_in_memory
from coop_drake.app.output.files import describe_os_error
from coop_drake.app.output.log import Signal, SimulationLog, log_from_stream
from coop_drake.app.output.log_stream import LogStreamWriter
from coop_drake.app.scenario_controller import stacked_effort_limits
from coop_drake.app.step_checks import TORQUE_BOUND, StepMonitor, TorqueBound, time_digits
from coop_drake.errors import ArgumentTypeError, OutputError
from coop_drake.numerics.checks import (
    describe_type,
    positive_seconds,
    real_number,
    require_type,
)
from coop_drake.numerics.kernel_cache import claim_compile_seconds, compile_seconds

if TYPE_CHECKING:
    from coop_drake.app.simulation import CooperativeSimulation


def _simulation_log(sim: CooperativeSimulation, signals: dict, **fields) -> SimulationLog:
    """The SimulationLog of ``sim`` with these signals and run fields (status, times, events, ...)."""
    return SimulationLog(
        signals=signals, scenario_name=sim.scenario.name, true_robot_parameters=sim.true_robot_parameters,
        true_load_parameters=sim.true_load_parameters, arm_names=list(sim.cooperative_plant.arm_names),
        dofs=list(sim.cooperative_plant.num_joints),
        effort_limits=None if sim.effort_limits is None else np.array(sim.effort_limits),
        joint_names=[lim.name for lim in sim.joint_limits] or None,
        velocity_limits=np.array([lim.velocity_limit for lim in sim.joint_limits]) if sim.joint_limits else None,
        **fields,
    )


class _LogDrain:
    """Moves the shared sink's samples to a :class:`~coop_drake.app.output.log_stream.LogStreamWriter`
    and clears the sink (so memory stays flat), or keeps them in the sink (no stream)."""

    def __init__(self, sim: CooperativeSimulation, context, stream, duration: float):
        self.sink = next(iter(sim.loggers.values())).sink
        self.root_context = context
        self.sink_context = self.sink.GetMyContextFromRoot(context)
        self.writer = None
        self._last_streamed = -math.inf
        if stream is not None:
            columns = {name: (logger.rows.start, logger.rows.stop - logger.rows.start, *sim.signal_info[name])
                       for name, logger in sim.loggers.items()}
            meta = {k: v for k, v in _simulation_log(sim, {}).metadata().items()
                    if k not in ("status", "end_time", "wall_time", "compile_time", "events")}
            meta.update(duration=duration, log_period=sim.log_period)
            try:
                self.writer = LogStreamWriter(stream, columns, meta)
            except OSError as err:
                raise OutputError(f"cannot start the streamed log in {stream}: {describe_os_error(err)}") from None

    def drain(self) -> None:
        """Streams the samples logged since the last drain (no-op without a stream)."""
        if self.writer is None:
            return
        log = self.sink.FindMutableLog(self.root_context)
        if log.num_samples() == 0:
            return
        times = np.array(log.sample_times())
        data = np.array(log.data().T)  # (N, columns), a copy: Clear() frees the sink's storage
        log.Clear()
        self.writer.append(times, data)
        self._last_streamed = float(times[-1])

    def last_time(self) -> float:
        """The time of the last sample logged (-inf before the first)."""
        log = self.sink.FindLog(self.root_context)
        if log.num_samples():
            return float(log.sample_times()[-1])
        return self._last_streamed

    def record_final_sample(self, t: float) -> None:
        """Logs one more sample at ``t`` (the time a run stopped) if the last one is earlier;
        skipped if a signal cannot be evaluated there (e.g. after NaN reached the controller)."""
        if t > self.last_time() + 1e-12:
            try:
                self.sink.ForcedPublish(self.sink_context)
            except Exception:
                pass

    def signals(self, sim: CooperativeSimulation) -> dict:
        """Every signal, from the sink (in memory) or from the stream (memory-mapped)."""
        if self.writer is not None:
            return log_from_stream(self.writer.folder).signals
        log = self.sink.FindLog(self.root_context)
        times, data = np.array(log.sample_times()), np.array(log.data())
        out = {}
        for name, logger in sim.loggers.items():
            unit, labels = sim.signal_info[name]
            out[name] = Signal(times=times.copy(), values=np.array(data[logger.rows].T), unit=unit, labels=labels)
        return out


def stop_times(duration: float, chunk: float, action_times=()):
    """The times a run advances to, in order and each once: every ``chunk`` s, ``duration``
    last, and the action times within ``[0, duration)``. A generator: a long run at a short
    chunk (10^9 stops) costs no memory before it starts."""
    import heapq

    steps = max(1, int(math.ceil(duration / chunk - 1e-9)))
    chunks = (duration if i == steps - 1 else (i + 1) * chunk for i in range(steps))
    last = None
    for t in heapq.merge(chunks, sorted(ta for ta in action_times if 0.0 <= ta < duration)):
        if t != last:
            yield t
        last = t


def run_simulation(
    sim: CooperativeSimulation,
    duration: float | None = None,
    *,
    progress: Callable[[float, float], None] | None = None,
    chunk: float = 0.1,
    max_torque: float | None = None,
    max_grasp_drift: float = 1e-3,
    actions=(),
    simulator: Simulator | None = None,
    max_speed_ratio: float | None = None,
    stream=None,
    handle_signals: bool = True,
) -> SimulationLog:
    """Runs a built simulation and returns its log.

    Every plant step is checked for divergence (:class:`~coop_drake.app.step_checks.StepMonitor`,
    the simulator's monitor): a non-finite plant state, controller state or torque,
    a joint's |τ_j| above its torque bound (by default
    :data:`~coop_drake.app.step_checks.TORQUE_STOP_FACTOR` × its own effort limit),
    closed-chain drift above ``max_grasp_drift``, and, with ``max_speed_ratio``, a
    joint speed above that multiple of its limit. A
    violation, or an error raised inside the diagram (e.g. NaN on a controller
    input, w_t overflow), stops the run at that step with
    ``status = "stopped: <reason> at t = <step time> s"``; the log up to then is
    returned (plus one sample at the stop time when it can be evaluated). A torque
    stop also says how long that joint's command had been at or beyond its effort
    limit (the logged samples); a divergence (torque, NaN, a bad controller input)
    gets the explicit-step hint only when the closed chain's damping is at or beyond
    h·λ_max(M⁻¹K) = 2 (``sim.gain_hints``; the hint says it *may* be the cause).

    While the run goes, SIGINT, SIGTERM and SIGHUP only set a flag (see
    :class:`~coop_drake.app.interrupts.StopSignals`); the run stops at the next
    plant step with ``status = "interrupted at t = … s (SIGINT)"`` and
    ``log.interrupt_signal = "SIGINT"``, and the previous signal handlers are
    restored before returning.

    Args:
        sim: from :func:`build_simulation`.
        duration: simulated time (s); default ``sim.scenario.duration``. Finite and > 0.
        progress: ``progress(t, duration)`` called after each chunk.
        chunk: simulated time (s) between progress reports and stream writes
            (the checks run at every step regardless). Finite and > 0.
        max_torque: one bound on every |τ_j| instead of the default per-joint one
            (:func:`default_torque_bound`: 5 × each joint's own effort limit).
        max_grasp_drift: bound on the tool/grasp mismatch (m); ``math.inf`` skips the check
            (and the position kinematics it evaluates at each step, about a third of
            the checks' cost).
        actions: ``(t, action)`` pairs; ``action(sim, root_context)`` is called
            once when the run reaches time t (the run stops exactly there),
            e.g. to change the load's mass in the plant context mid-run
            (:func:`payload_change_action`). A string it returns is recorded in
            ``log.events``. A payload change of ``sim.faults`` is added here
            automatically.
        simulator: a simulator from ``sim.create_simulator()`` to use (e.g. to
            record a Meshcat replay around the run); a new one if None. A monitor
            it already has is called after the checks of each step.
        max_speed_ratio: if given, also stop when a joint's speed |q̇_j| exceeds
            this multiple of its model's velocity limit (the message names the arm
            and the joint). None (the default): joint speeds are only reported
            (:func:`coop_drake.app.output.reporting.summarize`).
        stream: a folder to stream the log into as the run goes
            (:mod:`coop_drake.app.output.log_stream`: readable at any moment, even after
            SIGKILL, up to the last chunk); the logger is emptied after each chunk
            so memory stays flat, and the returned log's signals are memory maps
            of the stream. None (the default): the log is kept in memory.
        handle_signals: False leaves the process's signal handlers alone.

    Raises:
        ValueError: ``duration`` or ``chunk`` is not finite and > 0, a log kept in memory would not fit
            in the memory available (:func:`~coop_drake.app.logged_signals.check_log_fits_in_memory`), ``max_torque`` or
            ``max_grasp_drift`` is not > 0, or a bad ``max_speed_ratio`` (each named).
        TypeError: an argument of the wrong type, named (``sim`` that is not a
            CooperativeSimulation, a ``duration`` that is a string or a bool, a
            ``progress`` that is not callable, ...): an
            :class:`~coop_drake.errors.ArgumentTypeError`, a ValueError too.
        OutputError: the stream could not be written (the run stops there; the
            error's ``log`` is the log streamed so far).
    """
    _check_run_arguments(sim, progress, stream, actions)
    duration = sim.scenario.run_duration(duration)
    chunk = positive_seconds("chunk", chunk)
    if stream is None:  # the log is held in memory: refused before the run if it cannot fit
        check_log_fits_in_memory(sim, duration)
    speed_bound = _speed_bound(sim, max_speed_ratio)
    for name, bound in (("max_torque", max_torque), ("max_grasp_drift", max_grasp_drift)):
        if bound is not None and not real_number(name, bound) > 0:
            raise ValueError(f"{name} must be > 0 (inf: no bound), got {bound}")
    simulator = sim.create_simulator() if simulator is None else simulator
    context = simulator.get_mutable_context()
    torque_bound = TorqueBound.of(stacked_effort_limits(sim.cooperative_plant), max_torque)
    status = "completed"
    wall0 = time.perf_counter()
    compile0 = compile_seconds()  # a kernel compiled during the run is not run time

    def run_wall_time() -> float:
        return time.perf_counter() - wall0 - (compile_seconds() - compile0)
    actions = list(actions)
    if sim.faults is not None and sim.faults.has_payload_change:
        actions.append((sim.faults.payload_change_time, payload_change_action(sim.faults.payload_mass_factor)))
    events = []
    pending = sorted(((float(ta), fn) for ta, fn in actions), key=lambda x: x[0])
    stops = stop_times(duration, chunk, [ta for ta, _ in pending])
    digits = time_digits(sim.scenario.time_step)
    drain = _LogDrain(sim, context, stream, duration)
    signals = StopSignals() if handle_signals else None
    monitor = StepMonitor(sim, context, torque_bound=torque_bound, max_grasp_drift=max_grasp_drift,
                          speed_bound=speed_bound, max_speed_ratio=max_speed_ratio, stop=signals)
    monitor_stop = False
    previous_monitor = simulator.get_monitor()
    if previous_monitor is None:
        simulator.set_monitor(monitor)
    else:
        simulator.set_monitor(lambda root: monitor(root) or previous_monitor(root))
    output_error = None

    def ended() -> str | None:
        if monitor.interrupted is not None:
            return f"interrupted at t = {monitor.stop_time:.{digits}f} s ({signal_name(monitor.interrupted)})"
        if monitor.violation is not None:
            return f"stopped: {monitor.violation}"
        return None

    try:
        with signals if signals is not None else contextlib.nullcontext():
            simulator.Initialize()  # calls the monitor at t = 0 (a termination there is only recorded)
            for t_next in stops:
                reason = ended()
                if reason is not None:
                    status, monitor_stop = reason, True
                    break
                while pending and pending[0][0] <= context.get_time() + 1e-12:
                    note = pending.pop(0)[1](sim, context)
                    if isinstance(note, str):
                        events.append(f"t = {context.get_time():.4f} s: {note}")
                try:
                    simulator.AdvanceTo(t_next)
                except Exception as err:  # the log so far is still returned
                    status = f"stopped: {type(err).__name__} at t = {context.get_time():.{digits}f} s: {err}"
                    break
                reason = ended()
                if reason is not None:
                    status, monitor_stop = reason, True
                    break
                drain.drain()
                if drain.writer is not None:
                    # atomic, not fsync'ed (an fsync per chunk was ~10 % of a run); the final status is
                    drain.writer.write_status("running", context.get_time(), run_wall_time(), events,
                                              durable=False)
                if progress is not None:
                    progress(context.get_time(), duration)
            if monitor_stop:
                drain.record_final_sample(context.get_time())
            drain.drain()
    except OSError as err:  # the stream could not be written (e.g. the disk is full)
        if drain.writer is None:  # no stream: not an output error of the run's (e.g. from a progress callback)
            raise
        output_error = err if isinstance(err, OutputError) else OutputError(
            f"cannot write the streamed log in {drain.writer.folder}: {describe_os_error(err)}")
        status = f"stopped: output error at t = {context.get_time():.{digits}f} s: {output_error}"
    finally:
        simulator.clear_monitor()
        if previous_monitor is not None:
            simulator.set_monitor(previous_monitor)
    wall = run_wall_time()
    interrupt = signal_name(monitor.interrupted) if monitor.interrupted is not None else None
    closed = drain.writer is None
    if drain.writer is not None:
        try:
            drain.writer.close()
            closed = True
        except OSError as err:
            if output_error is None:
                output_error = OutputError(
                    f"cannot finish the streamed log in {drain.writer.folder}: {describe_os_error(err)}")
    signals_logged = drain.signals(sim)
    if monitor.violation_code == TORQUE_BOUND:
        status += _saturation_evidence(sim, signals_logged["actuation"], monitor.violation_index)
    if status.startswith(("stopped: torque", "stopped: non-finite", "stopped: InputError")) and sim.gain_hints:
        # a divergence (torque, NaN) where the closed chain's damping is beyond the explicit-step
        # bound: that may be its cause (the hints are empty when the gains meet the bound)
        status += "; the damping may be the cause, beyond the explicit-step bound: " + "; ".join(sim.gain_hints)
    if drain.writer is not None and closed:
        try:
            drain.writer.write_status(status, context.get_time(), wall, events, finished=True,
                                      interrupt_signal=interrupt)
        except OSError as err:
            if output_error is None:
                output_error = OutputError(
                    f"cannot finish the streamed log in {drain.writer.folder}: {describe_os_error(err)}")
    log = _simulation_log(sim, signals_logged, status=status, end_time=float(context.get_time()), wall_time=wall,
                          compile_time=claim_compile_seconds(), events=events, interrupt_signal=interrupt)
    if output_error is not None:
        output_error.log = log
        raise output_error
    if signals is not None:
        signals.pass_on()  # a command that chains runs may stop here (CommandSignals)
    return log


def payload_change_action(factor: float):
    """A :func:`run_simulation` action scaling the load's mass and rotational inertia by ``factor``.

    The load's spatial inertia in the plant context becomes
    ``SpatialInertia(factor·m, p_com, G)`` (same COM, same unit inertia: a
    uniformly denser load). The controller is not told.
    """
    factor = float(factor)
    if not (math.isfinite(factor) and factor > 0):
        raise ValueError(f"payload factor must be finite and > 0, got {factor}")

    def action(sim: CooperativeSimulation, root_context) -> str:
        from pydrake.multibody.tree import SpatialInertia

        plant = sim.cooperative_plant.plant
        body = sim.cooperative_plant.load_body
        plant_context = plant.GetMyMutableContextFromRoot(root_context)
        M = body.CalcSpatialInertiaInBodyFrame(plant_context)
        m = M.get_mass()
        body.SetSpatialInertiaInBodyFrame(
            plant_context, SpatialInertia(m * factor, M.get_com(), M.get_unit_inertia())
        )
        return f"payload mass x{factor:g} ({m:.4g} kg -> {m * factor:.4g} kg)"

    return action


def _check_run_arguments(sim, progress, stream, actions) -> None:
    """run_simulation's arguments of the wrong type, named (an ArgumentTypeError: a TypeError and a ValueError)."""
    from coop_drake.app.simulation import CooperativeSimulation  # here: that module imports this one

    require_type("sim", sim, CooperativeSimulation, "a CooperativeSimulation (from build_simulation)")
    if progress is not None and not callable(progress):
        raise ArgumentTypeError(f"progress must be a function progress(t, duration) or None, "
                                f"got {describe_type(progress)}")
    if stream is not None:
        require_type("stream", stream, (str, os.PathLike), "a folder path or None")
    if isinstance(actions, (str, bytes)) or not isinstance(actions, Iterable):
        raise ArgumentTypeError(f"actions must be (t, action) pairs, got {describe_type(actions)}")


def _speed_bound(sim: CooperativeSimulation, max_speed_ratio: float | None) -> np.ndarray | None:
    """(n,) max_speed_ratio × each joint's velocity limit (None when not asked for)."""
    if max_speed_ratio is None:
        return None
    ratio = real_number("max_speed_ratio", max_speed_ratio)
    if not (math.isfinite(ratio) and ratio > 0):
        raise ValueError(f"max_speed_ratio must be finite and > 0, got {max_speed_ratio}")
    if len(sim.joint_limits) != sim.cooperative_plant.n:
        raise ValueError("max_speed_ratio needs the joint limits of every arm joint (sim.joint_limits)")
    return ratio * np.array([lim.velocity_limit for lim in sim.joint_limits])


def default_torque_bound(sim: CooperativeSimulation) -> TorqueBound:
    """The default torque stop of :func:`run_simulation`: :data:`~coop_drake.app.step_checks.TORQUE_STOP_FACTOR`
    × each joint's own effort limit (:meth:`~coop_drake.app.step_checks.TorqueBound.per_joint`)."""
    return TorqueBound.of(stacked_effort_limits(sim.cooperative_plant))


def _saturation_evidence(sim: CooperativeSimulation, actuation: Signal, j: int) -> str:
    """What the log says of joint j before a torque stop: how long its commanded |τ_j| had been
    at or beyond its effort limit (the plant applied only ±the limit), or that it had not."""
    if sim.effort_limits is None or not 0 <= j < len(sim.effort_limits):
        return ""
    limit = float(sim.effort_limits[j])
    if not (math.isfinite(limit) and limit > 0) or actuation.times.size == 0:
        return ""
    unit = sim.joint_limits[j].effort_unit if j < len(sim.joint_limits) else "N·m"
    times = np.asarray(actuation.times)
    over = np.abs(np.asarray(actuation.values[:, j])) >= limit
    if not over[-1]:
        return f"; its command was within its effort limit {limit:.4g} {unit} until the last logged sample"
    below = np.flatnonzero(~over)
    since = float(times[below[-1] + 1]) if below.size else float(times[0])
    digits = time_digits(sim.scenario.time_step)
    return (f"; its command had been at or beyond its effort limit {limit:.4g} {unit} (saturated: the plant applies "
            f"at most that) since t = {since:.{digits}f} s, the logged samples say")
