"""Builds and runs the whole closed loop of a scenario (the paper's Figure 2 as a Drake diagram).

::

    LoadTrajectorySource ──desired_load_state──▶ AdaptiveCooperativeController ──actuation──▶ plant
            plant ──state──▶ StackedArmState ──arm_state──▶ controller
            plant ──reaction forces──▶ WristWrenchSensor ──measured_wrenches──▶ controller,
                                                                              InternalForceEstimator
            loggers on every signal a user plots

:func:`build_simulation` wires it; :func:`run_simulation` runs it with Drake's
``Simulator`` and returns a :class:`SimulationLog` of named numpy arrays.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from coop_drake.app.interrupts import StopSignals, signal_name
from coop_drake.app.log_stream import (
    STREAM_FOLDER_NAME,
    LogStreamWriter,
    is_log_stream,
    read_log_stream,
    row_blocks,
    write_npz,
)
from coop_drake.app.output import atomic_write, describe_os_error
from coop_drake.app.step_checks import TORQUE_BOUND, StepMonitor, TorqueBound, time_digits
from coop_drake.config.controller_config import ControllerConfig, make_gains
from coop_drake.config.fault_config import FaultConfig
from coop_drake.config.scenario import Scenario
from coop_drake.dynamics.arm_chain import ArmSet, true_parameters
from coop_drake.dynamics.load_regressor import LOAD_PARAMETER_NAMES, load_inertia_from_parameters, load_parameters
from coop_drake.errors import OutputError, RunStopped
from coop_drake.numerics.kernel_cache import claim_compile_seconds, compile_seconds
from coop_drake.plant.arm_model import arm_chain_of
from coop_drake.plant.cooperative_plant import (
    AddCooperativePlant,
    AddStackedArmPorts,
    CooperativePlant,
    arm_controller_plant,
)
from coop_drake.plant.damping import closed_chain_inertia, nominal_inertia
from coop_drake.plant.initial_configuration import (
    InitialConfiguration,
    set_initial_configuration,
    solve_initial_configuration,
)
from coop_drake.plant.joint_limits import stacked_joint_limits
from coop_drake.systems.baseline_controllers import add_baseline_controller
from coop_drake.systems.controller import AdaptiveCooperativeController, AddAdaptiveCooperativeController
from coop_drake.systems.faults import JointVelocityNoise, WrenchSensorFault, perturbed_grasp_poses
from coop_drake.systems.internal_force import AddInternalForceEstimator
from coop_drake.systems.trajectory_source import LoadTrajectorySource
from coop_drake.systems.wrist_sensor import AddWristWrenchSensor

DEFAULT_LOG_PERIOD = 0.005


@dataclasses.dataclass
class Signal:
    """One logged signal: sample times (N,), values (N, width), unit and column labels.

    For a log read from a stream (:func:`load_log`, ``run_simulation(..., stream=...)``)
    ``values`` is a read-only ``np.memmap`` of the stream file: it is read from disk
    as it is used. :meth:`blocks` reads it in bounded blocks of rows.
    """

    times: np.ndarray
    values: np.ndarray
    unit: str
    labels: list[str]

    def blocks(self, rows: int | None = None):
        """Yields ``(times, values)`` in consecutive blocks of rows: the whole signal at
        once when it is in memory (unless ``rows`` is given), blocks of
        :data:`~coop_drake.app.log_stream.BLOCK_BYTES` read from the file when it
        is a memory-mapped stream."""
        first = 0
        for block in row_blocks(self.values, rows):
            m = block.shape[0]
            yield self.times[first:first + m], block
            first += m


@dataclasses.dataclass
class SimulationLog:
    """Everything a run recorded, plus the facts needed to interpret it.

    Attributes:
        signals: name -> :class:`Signal`.
        scenario_name: the scenario's name.
        true_robot_parameters, true_load_parameters: P_r, P_o of the simulated plant.
        arm_names, dofs: arm names and n_i.
        status: ``"completed"``, ``"stopped: <reason>"`` (a divergence check or an
            error inside the diagram), ``"interrupted at t = … s (SIGINT)"`` (a stop
            signal), or, for a streamed log whose run has not finished (still going,
            or killed), ``"unfinished: …"``.
        end_time: simulated time reached (s).
        wall_time: wall-clock time of the run (s), without the time spent compiling
            kernels during it (that is in ``compile_time``).
        compile_time: wall-clock seconds this process spent compiling the package's
            numba kernels for this run (at import, at build and during its steps) and
            not charged to an earlier run of the process
            (:func:`coop_drake.numerics.kernel_cache.claim_compile_seconds`): 0.0 when
            every kernel came from the cache. None of it is in ``wall_time``.
        effort_limits: (n,) the plant's actuator effort limits in the stacked
            joint order (N·m or N; inf where unlimited), None if unknown. The
            plant clamps the commanded torque (``actuation``) to ±these.
        events: what happened during the run besides the loop itself, e.g.
            ``"t = 0.5000 s: payload mass x1.5 (5 kg -> 7.5 kg)"``.
        joint_names: (n,) ``arm/joint`` names in the stacked joint order (the
            arm's name from the scenario, the joint's from the model), None if unknown.
        velocity_limits: (n,) the models' joint speed limits in the stacked order
            (rad/s or m/s; inf where unlimited), None if unknown.
        interrupt_signal: ``"SIGINT"``, ``"SIGTERM"`` or ``"SIGHUP"`` for a run a stop
            signal ended, else None.
        wrench_measured_at_start: True if the first sample already holds a measured
            wrist wrench (a hardware loop, which starts on a complete set of wrist
            messages); False for a simulation (see :meth:`first_measured_sample`).
    """

    signals: dict
    scenario_name: str
    true_robot_parameters: np.ndarray
    true_load_parameters: np.ndarray
    arm_names: list
    dofs: list
    status: str = "completed"
    end_time: float = 0.0
    wall_time: float = 0.0
    compile_time: float = 0.0
    effort_limits: np.ndarray | None = None
    events: list = dataclasses.field(default_factory=list)
    joint_names: list | None = None
    velocity_limits: np.ndarray | None = None
    interrupt_signal: str | None = None
    wrench_measured_at_start: bool = False

    def __getitem__(self, name: str) -> Signal:
        return self.signals[name]

    @property
    def stopped(self) -> bool:
        """True if the run ended before its duration (see ``status``)."""
        return self.status != "completed"

    @property
    def interrupted(self) -> bool:
        """True if a stop signal (SIGINT, SIGTERM, SIGHUP) ended the run."""
        return self.interrupt_signal is not None

    def raise_if_stopped(self) -> SimulationLog:
        """Returns the log of a completed run; raises :class:`~coop_drake.errors.RunStopped`
        (carrying this log, with everything recorded up to the stop) otherwise."""
        if self.stopped:
            raise RunStopped(f"run of {self.scenario_name!r} {self.status}", log=self)
        return self

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.end_time / self.wall_time if self.wall_time > 0 else math.nan

    @property
    def num_samples(self) -> int:
        """Samples per signal (every signal shares the sample times)."""
        return int(next(iter(self.signals.values())).times.shape[0]) if self.signals else 0

    @property
    def last_sample_time(self) -> float:
        """The time of the last sample (NaN for an empty log)."""
        return float(next(iter(self.signals.values())).times[-1]) if self.num_samples else math.nan

    def first_measured_sample(self) -> int:
        """Index of the first sample that holds a measured wrist wrench: every maximum of a
        run counts from it (:func:`coop_drake.app.reporting.summarize`, hence the sweeps'
        and ``tune``'s metrics, and the experiments' tables).

        The wrist sensors report the weld reaction forces of the discrete plant's last step
        (:mod:`coop_drake.systems.wrist_sensor`). The sample at the start is logged before
        the first step: its F_e is the tools' weight alone (no grasp force), so e_f = −F_I,d
        there (10 N on two_iiwa_box) and the torque of that sample is computed from it.
        Every later sample follows at least one step (the plant's update at t_0 runs before
        time advances). A log whose first sample holds a measured wrench
        (``wrench_measured_at_start``) counts from 0. ``num_samples`` if no sample holds one
        (a run stopped at its start): its maxima are then empty.
        """
        if self.wrench_measured_at_start or not self.num_samples:
            return 0
        times = next(iter(self.signals.values())).times
        return int(np.searchsorted(times, times[0], side="right"))  # the first t > t_0 (times ascend)

    def metadata(self) -> dict:
        """The ``meta/...`` entries of ``log.npz`` (and of a stream's header), as arrays."""
        data = {
            "scenario": np.array(self.scenario_name),
            "status": np.array(self.status),
            "end_time": np.array(self.end_time),
            "wall_time": np.array(self.wall_time),
            "compile_time": np.array(self.compile_time),
            "arm_names": np.array(self.arm_names),
            "dofs": np.array(self.dofs),
            "true_robot_parameters": np.asarray(self.true_robot_parameters, dtype=float),
            "true_load_parameters": np.asarray(self.true_load_parameters, dtype=float),
        }
        if self.effort_limits is not None:
            data["effort_limits"] = np.asarray(self.effort_limits, dtype=float)
        data["events"] = np.array(list(self.events), dtype=str)
        if self.joint_names is not None:
            data["joint_names"] = np.array(list(self.joint_names), dtype=str)
        if self.velocity_limits is not None:
            data["velocity_limits"] = np.asarray(self.velocity_limits, dtype=float)
        if self.interrupt_signal is not None:
            data["interrupt_signal"] = np.array(self.interrupt_signal)
        if self.wrench_measured_at_start:
            data["wrench_measured_at_start"] = np.array(True)
        return data

    def save_npz(self, path) -> None:
        """Writes every signal as ``<name>/t``, ``<name>/values`` plus units, labels and metadata.

        ``path`` (``.npz`` is appended if missing, as numpy does) is written
        atomically (:func:`coop_drake.app.output.atomic_write`): after a failure,
        e.g. a full disk, the previous file is intact. A streamed log is copied
        block by block (it is never read into memory whole). ``path`` may also be
        a binary file object.

        Raises:
            OutputError: the file could not be written.
        """
        data = {}
        for name, s in self.signals.items():
            data[f"{name}/t"] = s.times
            data[f"{name}/values"] = s.values
            data[f"{name}/unit"] = np.array(s.unit)
            data[f"{name}/labels"] = np.array(s.labels)
        data.update({f"meta/{k}": v for k, v in self.metadata().items()})
        if hasattr(path, "write"):
            write_npz(path, data)
            return
        path = str(path) if str(path).endswith(".npz") else f"{path}.npz"
        with atomic_write(path) as f:
            write_npz(f, data)

    def to_pandas(self, signals=None):
        """The log as one tidy ``pandas.DataFrame`` (columns time, signal, component,
        value, unit): see :func:`coop_drake.app.log_table.log_to_pandas` (pandas is
        the optional extra ``coop_drake[data]``, imported only here)."""
        from coop_drake.app.log_table import log_to_pandas

        return log_to_pandas(self, signals)

    def decimated(self, max_samples: int, names=None) -> SimulationLog:
        """This log with its signals (those in ``names``, default all) thinned to at
        most ``max_samples`` samples (every k-th sample, the last one always kept) and
        held in memory; the log itself when it has no more samples than that (e.g. for
        plots of a long run)."""
        n = self.num_samples
        if n <= max_samples:
            return self
        stride = int(math.ceil(n / max_samples))
        keep = np.unique(np.append(np.arange(0, n, stride), n - 1))
        signals = {}
        for name, s in self.signals.items():
            if names is not None and name not in names:
                continue
            values = np.empty((keep.size, *s.values.shape[1:]), dtype=s.values.dtype)
            first, filled = 0, 0
            for _, block in s.blocks():
                m = block.shape[0]
                inside = keep[(keep >= first) & (keep < first + m)] - first
                values[filled:filled + inside.size] = block[inside]
                first, filled = first + m, filled + inside.size
            signals[name] = Signal(times=np.asarray(s.times)[keep], values=values, unit=s.unit, labels=s.labels)
        return dataclasses.replace(self, signals=signals)


def load_log(path) -> SimulationLog:
    """Reads a run's log: a ``log.npz``, a streamed log folder (finished or not, e.g.
    of a run that was killed), or an output folder holding either.

    In an output folder the newer of ``log.npz`` and ``log.stream`` is read (a run
    that is going, or was killed, has only its stream, or a stream newer than an
    earlier run's ``log.npz``). A streamed log's signals are read-only memory maps
    (read from disk as used). For a run that has not finished, ``status`` is
    ``"unfinished: …"`` and ``end_time`` is the time of its last sample.

    Raises:
        FileNotFoundError: no log at ``path``.
    """
    p = Path(path)
    if p.is_dir():
        if is_log_stream(p):
            return _log_from_stream(p)
        npz, stream = p / "log.npz", p / STREAM_FOLDER_NAME
        stream_ok = is_log_stream(stream)
        if npz.is_file() and not (stream_ok and (stream / "header.json").stat().st_mtime > npz.stat().st_mtime):
            return _log_from_npz(npz)
        if stream_ok:
            return _log_from_stream(stream)
        raise FileNotFoundError(f"{p} holds no log (neither log.npz nor a streamed log {STREAM_FOLDER_NAME}/)")
    if p.is_file():
        return _log_from_npz(p)
    raise FileNotFoundError(f"no log at {p}")


def _log_from_npz(path) -> SimulationLog:
    with np.load(path) as data:
        keys = set(data.files)
        meta = {k[len("meta/"):]: data[k] for k in keys if k.startswith("meta/")}
        names = [k[: -len("/values")] for k in data.files if k.endswith("/values") and not k.startswith("meta/")]
        signals = {n: Signal(times=data[f"{n}/t"], values=data[f"{n}/values"], unit=str(data[f"{n}/unit"]),
                             labels=[str(x) for x in data[f"{n}/labels"]]) for n in names}
    return _log_with_meta(signals, {k: (v.tolist() if v.ndim else v.item()) for k, v in meta.items()})


def _log_from_stream(folder) -> SimulationLog:
    stream = read_log_stream(folder)
    times = stream["times"]
    signals = {n: Signal(times=times, values=v, unit=u, labels=labels) for n,
               (v, u, labels) in stream["signals"].items()}
    meta = dict(stream["meta"])
    status = stream["status"]
    meta.update(status=status["status"], end_time=status["end_time"], wall_time=status["wall_time"],
                events=status.get("events", []), interrupt_signal=status.get("interrupt_signal"))
    if not status.get("finished", False):
        last = float(times[-1]) if times.size else 0.0
        meta.update(status=f"unfinished: the log ends at t = {last:.4f} s (the run is still going, or was killed)",
                    end_time=last)
    return _log_with_meta(signals, meta)


def _log_with_meta(signals: dict, meta: dict) -> SimulationLog:
    """A SimulationLog from signals and the metadata of an npz or a stream header."""
    def optional_array(key):
        return None if meta.get(key) is None else np.asarray(meta[key], dtype=float)

    return SimulationLog(
        signals=signals, scenario_name=str(meta.get("scenario", "")),
        true_robot_parameters=np.asarray(meta.get("true_robot_parameters", []), dtype=float),
        true_load_parameters=np.asarray(meta.get("true_load_parameters", []), dtype=float),
        arm_names=[str(a) for a in meta.get("arm_names", [])], dofs=[int(d) for d in meta.get("dofs", [])],
        status=str(meta.get("status", "completed")), end_time=float(meta.get("end_time", 0.0)),
        wall_time=float(meta.get("wall_time", 0.0)), compile_time=float(meta.get("compile_time", 0.0)),
        effort_limits=optional_array("effort_limits"),
        events=[str(e) for e in meta.get("events", [])],
        joint_names=None if meta.get("joint_names") is None else [str(j) for j in meta["joint_names"]],
        velocity_limits=optional_array("velocity_limits"), interrupt_signal=meta.get("interrupt_signal"),
        wrench_measured_at_start=bool(meta.get("wrench_measured_at_start", False)),
    )


@dataclasses.dataclass
class CooperativeSimulation:
    """The built diagram and handles to its parts (from :func:`build_simulation`).

    ``joint_limits`` lists every arm joint in the stacked order
    (:class:`~coop_drake.plant.joint_limits.JointLimits`: arm and joint names, the
    model's position, speed and effort limits); messages name joints from it.
    """

    scenario: Scenario
    diagram: object
    handle: CooperativePlant
    controller: AdaptiveCooperativeController
    trajectory_source: LoadTrajectorySource
    initial_configuration: InitialConfiguration
    loggers: dict
    true_robot_parameters: np.ndarray
    true_load_parameters: np.ndarray
    signal_info: dict
    faults: FaultConfig | None = None
    fault_systems: dict = dataclasses.field(default_factory=dict)
    effort_limits: np.ndarray | None = None
    joint_limits: list = dataclasses.field(default_factory=list)
    #: Where K_r or K_o meets the explicit-step bound h·λ_max(M⁻¹K) ≥ 2 (checked at build
    #: time, :meth:`~coop_drake.plant.damping.NominalInertia.step_bound_hints`); added to a stop message.
    gain_hints: list = dataclasses.field(default_factory=list)
    log_period: float = DEFAULT_LOG_PERIOD
    #: The controller's gains and what they were built from (:func:`scenario_gains`); the
    #: pre-flight check of the run replays with them.
    design: ScenarioGains | None = None

    def create_simulator(self) -> Simulator:
        """A Simulator with explicit Euler at the plant's step and the initial configuration set.

        Explicit Euler at ``max_step_size = time_step``: the discrete plant is the
        stiff part and is stepped by SAP; the controller's continuous state
        [P̂; ∫e_f] is integrated once per plant step.
        """
        simulator = Simulator(self.diagram)
        ApplySimulatorConfig(
            SimulatorConfig(
                integration_scheme="explicit_euler",
                max_step_size=self.scenario.time_step,
                target_realtime_rate=0.0,
                publish_every_time_step=False,
            ),
            simulator,
        )
        context = simulator.get_mutable_context()
        plant_context = self.handle.plant.GetMyMutableContextFromRoot(context)
        set_initial_configuration(self.handle, plant_context, self.initial_configuration)
        return simulator


class SignalLogger:
    """One logged signal's rows of the shared ``VectorLogSink`` of :func:`build_simulation`.

    ``FindLog(context)`` works as ``VectorLogSink.FindLog``: the returned log has
    ``sample_times()`` (N,) and ``data()`` (width, N), this signal's rows only.

    Attributes:
        sink: the shared ``VectorLogSink``.
        rows: this signal's rows in the sink's data.
    """

    def __init__(self, sink, start: int, size: int):
        self.sink = sink
        self.rows = slice(start, start + size)

    def FindLog(self, context) -> SignalLog:
        """This signal's samples in the log held by the root ``context``."""
        return SignalLog(self.sink.FindLog(context), self.rows)


class SignalLog:
    """A view of some rows of a ``VectorLog`` (see :class:`SignalLogger`)."""

    def __init__(self, log, rows: slice):
        self._log = log
        self._rows = rows

    def sample_times(self) -> np.ndarray:
        """The sample times (N,)."""
        return self._log.sample_times()

    def data(self) -> np.ndarray:
        """The samples (width, N)."""
        return self._log.data()[self._rows]

    def num_samples(self) -> int:
        """N."""
        return self._log.num_samples()


def _arm_labels(handle: CooperativePlant, prefix: str) -> list[str]:
    return [f"{name}/{prefix}{j + 1}" for name, n in zip(handle.arm_names, handle.num_joints) for j in range(n)]


@dataclasses.dataclass
class ScenarioGains:
    """The gains of a scenario's controller and what they were built from (:func:`scenario_gains`).

    Attributes:
        arm_plants: per arm, its controller plant (``arm_controller_plant``).
        chains: per arm, its :class:`~coop_drake.dynamics.arm_chain.ArmChain` (with the
            armature and friction columns ``joint_terms`` chose).
        joint_terms: ``ControllerConfig.joint_term_rules()`` (which joints' armature and
            friction P_r holds).
        initial: the solved initial configuration.
        nominal_q: (n,) the stacked nominal postures (the arms' ``nominal_q``, else the
            initial configuration).
        controller_grasps: the controller's grasp poses X_LoadTool (the true ones, or
            those of a grasp offset fault).
        inertia: the :class:`~coop_drake.plant.damping.NominalInertia` the damping gains
            are derived from and checked against.
        gains: the validated :class:`~coop_drake.law.gains.ControllerGains`.
        true_load_parameters: P_o (7,) of the plant's load.
    """

    arm_plants: list
    chains: list
    joint_terms: dict
    initial: InitialConfiguration
    nominal_q: np.ndarray
    controller_grasps: list
    inertia: object
    gains: object
    true_load_parameters: np.ndarray


def scenario_gains(scenario: Scenario, handle: CooperativePlant, config: ControllerConfig | None = None,
                   faults: FaultConfig | None = None, *,
                   initial: InitialConfiguration | None = None) -> ScenarioGains:
    """The controller gains of ``scenario`` (``config``: default ``scenario.controller``) for
    the plant ``handle``, exactly as :func:`build_simulation` builds them: the arm plants,
    the initial configuration (``initial``, solved if None), the nominal postures, the
    damping gains K_r, K_o of the scenario or, where it leaves them out, derived from the
    arms' mass matrices at the nominal postures, the load's inertia and h
    (:class:`~coop_drake.plant.damping.NominalInertia`). The simulation and the
    pre-flight check (:func:`coop_drake.app.preflight.preflight_check`) both call this.

    Raises:
        GainError: a bad gain (naming its YAML key).
    """
    config = scenario.controller if config is None else config
    arm_plants = [arm_controller_plant(scenario, i) for i in range(handle.k)]
    initial = solve_initial_configuration(scenario) if initial is None else initial
    P_o_true = true_load_parameters(handle)  # the true load (for the load's inertia here)
    joint_terms = config.joint_term_rules()  # which joints' armature and friction P_r holds
    chains = [arm_chain_of(p, scenario.arms[i].tool_body, **joint_terms) for i, p in enumerate(arm_plants)]
    nominal = np.concatenate([np.asarray(a.nominal_q, float) if a.nominal_q else initial.q_arms[i]
                              for i, a in enumerate(scenario.arms)])
    # The controller's grasp poses: the true ones, or the perturbed ones of a grasp offset fault.
    controller_grasps = list(handle.X_LoadTool)
    if faults is not None and faults.grasp_offset_error != 0.0:
        controller_grasps = perturbed_grasp_poses(handle.X_LoadTool, faults.grasp_offset_error)
    # Damping gains: the scenario's, or derived from M_i(nominal_q), the load's inertia and h.
    load_mass, load_I_com = load_inertia_from_parameters(P_o_true)
    inertia = nominal_inertia(arm_plants, handle.arm_names, [nominal[s] for s in handle.q_slices],
                              scenario.time_step, load_mass, load_I_com)
    # The closed chain at the initial configuration: what the gains' step bound is checked on.
    R_WL = initial.X_WLoad.rotation().matrix()
    inertia = dataclasses.replace(inertia, closed_chain=closed_chain_inertia(
        arm_plants, initial.q_arms, load_jacobians(ArmSet(chains), handle, initial.q), load_mass, load_I_com, R_WL))
    gains = make_gains(
        config,
        dofs=list(handle.num_joints),
        parameter_layouts=[c.parameter_layout for c in chains],
        grasp_offsets_load=np.array([X.translation() for X in controller_grasps]),
        nominal_q=nominal,
        derived_joint_damping=None if config.joint_damping else inertia.default_joint_damping(),
        derived_load_damping=None if config.load_damping else inertia.default_load_damping(),
        integration_step=scenario.time_step,  # the Euler step of create_simulator (robust_adaptation)
    )
    return ScenarioGains(arm_plants=arm_plants, chains=chains, joint_terms=joint_terms, initial=initial,
                         nominal_q=nominal, controller_grasps=controller_grasps, inertia=inertia, gains=gains,
                         true_load_parameters=P_o_true)


def load_jacobians(arm_set: ArmSet, handle: CooperativePlant, q: np.ndarray) -> list:
    """Per arm, the (6, n_i) Jacobian J_i of the load's centre of mass carried by its tool
    (eq. 21; rows [v; ω], world frame) at the stacked arm positions ``q``."""
    st = arm_set.kinematics(np.asarray(q, dtype=float), np.zeros(len(q)))
    p_tool_load = np.array([X.inverse().translation() for X in handle.X_LoadTool])
    p_load = st.p_tool + (st.R_tool @ p_tool_load[..., None])[..., 0]  # assumption A1
    J = st.point_jacobian(p_load)
    return [J[i, :, :n] for i, n in enumerate(handle.num_joints)]


@dataclasses.dataclass
class ScenarioController:
    """The controller of a scenario and what it was built from (:func:`add_scenario_controller`)."""

    controller: AdaptiveCooperativeController
    arm_plants: list
    initial: InitialConfiguration
    gains: object
    inertia: object
    grasp_offsets: np.ndarray
    true_robot_parameters: np.ndarray
    true_load_parameters: np.ndarray
    design: ScenarioGains | None = None


def add_scenario_controller(builder, scenario: Scenario, handle: CooperativePlant, config: ControllerConfig,
                            faults: FaultConfig | None = None,
                            controller_backend: str = "compiled") -> ScenarioController:
    """Adds the controller of ``config`` (its ``kind``: the adaptive law or a baseline, see
    :func:`build_simulation`) for the plant ``handle`` of ``scenario`` to ``builder``, unconnected: the arm plants, the
    initial configuration, the gains (:func:`scenario_gains`: derived damping where not given) and the initial
    estimates exactly as a simulation of the scenario builds them (``coop-drake control``
    builds the same controller against LCM)."""
    kind = config.check_kind()
    if kind == "computed_torque_integral":  # the law with Γ⁻¹ = 0: P̂ stays nominal
        config = dataclasses.replace(config, robot_adaptation=[0.0] * len(config.robot_adaptation),
                                     load_adaptation=[0.0, 0.0])
    design = scenario_gains(scenario, handle, config, faults)
    arm_plants, initial, chains, gains = design.arm_plants, design.initial, design.chains, design.gains
    grasp_offsets = np.array([X.translation() for X in handle.X_LoadTool])
    # True parameters of the simulated system (for the initial error and reports only).
    P_o_true = design.true_load_parameters
    parameter_layouts = [c.parameter_layout for c in chains]
    true_per_arm = [true_parameters(c) for c in chains]
    P_r_true = np.concatenate(true_per_arm)
    controller_args = (
        arm_plants,
        design.controller_grasps,
        config.initial_estimate.robot_parameters(true_per_arm, parameter_layouts, arm_names=list(handle.arm_names),
                                                 body_names=[c.body_names for c in chains]),
        config.initial_estimate.load_parameters(P_o_true),
        gains,
    )
    joint_terms = design.joint_terms
    controller_kwargs = dict(tool_body=scenario.arms[0].tool_body, backend=controller_backend,
                             model_armature=joint_terms["armature"], model_friction=joint_terms["friction"])
    if kind == "adaptive":
        controller = AddAdaptiveCooperativeController(builder, *controller_args, **controller_kwargs)
    else:
        controller = add_baseline_controller(builder, kind, config.baseline, controller_args, controller_kwargs,
                                             design.inertia, np.concatenate(initial.q_arms))
    return ScenarioController(controller=controller, arm_plants=arm_plants, initial=initial, gains=gains,
                              inertia=design.inertia, grasp_offsets=grasp_offsets, true_robot_parameters=P_r_true,
                              true_load_parameters=P_o_true, design=design)


def build_simulation(
    scenario: Scenario,
    *,
    controller_config: ControllerConfig | None = None,
    log_period: float = DEFAULT_LOG_PERIOD,
    meshcat=None,
    faults: FaultConfig | None = None,
    controller_backend: str = "compiled",
) -> CooperativeSimulation:
    """Builds the closed-loop diagram of a scenario.

    Args:
        scenario: the scenario (validated).
        controller_config: overrides ``scenario.controller`` (ablations use this). Its
            ``kind`` picks the controller: the adaptive law or one of the baselines of
            :mod:`coop_drake.systems.baseline_controllers` (same ports, same logged
            signals; ``computed_torque_integral`` gets the gains with Γ⁻¹ = 0).
        log_period: sampling period of the loggers (s).
        meshcat: a ``pydrake.geometry.Meshcat`` to visualise on (None: no
            visualisation, the default; it costs time at every publish).
        faults: sensor faults and model errors (:class:`coop_drake.config.fault_config.FaultConfig`);
            None uses ``scenario.faults`` (None there too: today's fault-free
            diagram exactly). With faults: a :class:`~coop_drake.systems.faults.WrenchSensorFault`
            between the wrist sensor and the controller and/or a
            :class:`~coop_drake.systems.faults.JointVelocityNoise` between the arm state and
            the controller (inserted only when their noise/bias is nonzero); the
            controller is built with the grasp offsets scaled by
            ``1 + grasp_offset_error`` while the plant keeps the true grasps; a
            payload change is applied by :func:`run_simulation`. The
            :class:`~coop_drake.systems.internal_force.InternalForceEstimator` always sees
            the TRUE wrenches and grasp offsets. Extra logged signals with faults:
            ``true_wrenches`` (the sensor before the fault), ``true_internal_force_error``
            (estimator, true F_e and r_i), and ``measured_arm_state`` (with
            velocity noise); ``measured_wrenches`` is what the controller sees.
        controller_backend: the controller's implementation of the law:
            ``"compiled"`` (numba kernels, the default) or ``"numpy"`` (the
            reference; same results to rounding, several times slower).

    Returns:
        The :class:`CooperativeSimulation`.
    """
    config = scenario.controller if controller_config is None else controller_config
    config.check_kind()
    if faults is None:
        faults = getattr(scenario, "faults", None)
    if faults is not None:
        faults.validate(scenario.num_arms)
    builder = DiagramBuilder()
    handle = AddCooperativePlant(builder, scenario)
    plant = handle.plant
    k = handle.k
    arm_state, arm_actuation = AddStackedArmPorts(builder, handle)
    sensor = AddWristWrenchSensor(builder, handle)

    parts = add_scenario_controller(builder, scenario, handle, config, faults, controller_backend)
    controller, arm_plants, initial, gains, inertia = (parts.controller, parts.arm_plants, parts.initial,
                                                       parts.gains, parts.inertia)
    grasp_offsets, P_r_true, P_o_true = parts.grasp_offsets, parts.true_robot_parameters, parts.true_load_parameters
    X_WL0 = initial.X_WLoad
    trajectory = scenario.trajectory.build(X_WL0.translation(), X_WL0.rotation().matrix())
    source = builder.AddSystem(LoadTrajectorySource(trajectory))
    source.set_name("load_trajectory")
    estimator = AddInternalForceEstimator(builder, grasp_offsets, gains.internal_force_load)

    # Measurement paths to the controller, with the faults inserted.
    fault_systems = {}
    arm_state_to_controller = arm_state.get_arm_state_output_port()
    wrenches_to_controller = sensor.get_measured_wrenches_output_port()
    if faults is not None and faults.has_wrench_fault:
        wf = builder.AddSystem(WrenchSensorFault(
            k, faults.wrench_noise_std[0], faults.wrench_noise_std[1], faults.wrench_bias, faults.arms(k),
            period=scenario.time_step, seed=faults.seed,
        ))
        wf.set_name("wrench_sensor_fault")
        builder.Connect(wrenches_to_controller, wf.get_measured_wrenches_input_port())
        wrenches_to_controller = wf.get_measured_wrenches_output_port()
        fault_systems["wrench_sensor_fault"] = wf
    if faults is not None and faults.joint_velocity_noise_std > 0.0:
        vn = builder.AddSystem(JointVelocityNoise(
            handle.n, faults.joint_velocity_noise_std, period=scenario.time_step, seed=faults.seed + 1,
        ))
        vn.set_name("joint_velocity_noise")
        builder.Connect(arm_state_to_controller, vn.get_arm_state_input_port())
        arm_state_to_controller = vn.get_arm_state_output_port()
        fault_systems["joint_velocity_noise"] = vn
    builder.Connect(arm_state_to_controller, controller.get_arm_state_input_port())
    builder.Connect(source.get_desired_load_state_output_port(), controller.get_desired_load_state_input_port())
    builder.Connect(wrenches_to_controller, controller.get_measured_wrenches_input_port())
    builder.Connect(controller.get_actuation_output_port(), arm_actuation.get_arm_torques_input_port())
    builder.Connect(sensor.get_measured_wrenches_output_port(), estimator.get_measured_wrenches_input_port())
    load_state_port = plant.get_state_output_port(handle.load_instance)
    builder.Connect(load_state_port, estimator.get_load_state_input_port())

    wrench_labels = [f"{a}/{c}" for a in handle.arm_names for c in ("fx", "fy", "fz", "tx", "ty", "tz")]
    pose_labels = ["x", "y", "z", "rx", "ry", "rz"]
    twist_labels = ["vx", "vy", "vz", "wx", "wy", "wz"]
    info = {
        "arm_state": (arm_state.get_arm_state_output_port(), "rad | rad/s (m, m/s for prismatic joints)",
                      _arm_labels(handle, "q") + _arm_labels(handle, "qdot")),
        "actuation": (controller.get_actuation_output_port(), "N·m (N for prismatic joints)",
                      _arm_labels(handle, "tau")),
        "load_state": (load_state_port, "quaternion | m | rad/s | m/s",
                       ["qw", "qx", "qy", "qz", "x", "y", "z", "wx", "wy", "wz", "vx", "vy", "vz"]),
        "desired_load_state": (source.get_desired_load_state_output_port(),
                               "m | quaternion | m/s | rad/s | m/s² | rad/s²",
                               ["x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
                                "ax", "ay", "az", "alx", "aly", "alz"]),
        "load_pose_error": (controller.get_load_pose_error_output_port(), "m | rad", pose_labels),
        "reference_velocity": (controller.get_reference_velocity_output_port(), "rad/s", _arm_labels(handle, "vr")),
        "velocity_error": (controller.get_velocity_error_output_port(), "rad/s", _arm_labels(handle, "s")),
        "load_velocity_error": (controller.get_load_velocity_error_output_port(), "m/s | rad/s", twist_labels),
        "parameter_estimates": (controller.get_parameter_estimates_output_port(),
                                "kg, kg·m, kg·m²; armature kg·m², friction N·m·s (kg, N·s/m prismatic)",
                                [f"P_r/{label}" for label in controller.robot_parameter_labels(handle.arm_names)]
                                + [f"P_o/{name}" for name in LOAD_PARAMETER_NAMES]),
        "measured_wrenches": (wrenches_to_controller, "N | N·m", wrench_labels),
        "internal_force": (estimator.get_internal_force_output_port(), "N | N·m", wrench_labels),
        "object_wrench": (estimator.get_object_wrench_output_port(), "N | N·m", ["fx", "fy", "fz", "tx", "ty", "tz"]),
        "internal_force_error": (controller.get_internal_force_error_output_port(), "N | N·m", wrench_labels),
        "internal_force_integral": (controller.get_internal_force_integral_output_port(), "N·s | N·m·s",
                                    wrench_labels),
        "null_space_residual": (controller.get_null_space_residual_output_port(), "rad", list(handle.arm_names)),
        "jacobian_condition": (controller.get_jacobian_condition_output_port(), "1", list(handle.arm_names)),
        "singularity_damping": (controller.get_singularity_damping_output_port(), "1", list(handle.arm_names)),
        "load_pose_disagreement": (controller.get_load_pose_disagreement_output_port(), "m | rad",
                                   ["position", "angle"]),
        "weight": (controller.get_weight_output_port(), "1 | 1/s", ["w", "lambda_t"]),
    }
    if faults is not None:
        info["true_wrenches"] = (sensor.get_measured_wrenches_output_port(), "N | N·m", wrench_labels)
        info["true_internal_force_error"] = (estimator.get_internal_force_error_output_port(), "N | N·m",
                                             wrench_labels)
        if "joint_velocity_noise" in fault_systems:
            info["measured_arm_state"] = (arm_state_to_controller, info["arm_state"][1], info["arm_state"][2])
    # One sink for all signals (a C++ Multiplexer in front): the same samples as one
    # sink per signal, but one periodic event instead of ~20 to schedule every step.
    sink, rows = _log_sink(builder, controller, {name: port for name, (port, _, _) in info.items()}, log_period)
    loggers = {name: SignalLogger(sink, r.start, r.stop - r.start) for name, r in rows.items()}
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        MeshcatVisualizer.AddToBuilder(builder, handle.scene_graph, meshcat,
                                       MeshcatVisualizerParams(publish_period=1 / 32))
    diagram = builder.Build()
    diagram.set_name(f"coop_drake_{scenario.name}")
    return CooperativeSimulation(
        scenario=scenario, diagram=diagram, handle=handle, controller=controller, trajectory_source=source,
        initial_configuration=initial, loggers=loggers, true_robot_parameters=P_r_true,
        true_load_parameters=P_o_true, signal_info={n: (u, l) for n, (_, u, l) in info.items()},
        faults=faults, fault_systems=fault_systems, effort_limits=stacked_effort_limits(handle),
        joint_limits=stacked_joint_limits(arm_plants, handle.arm_names), log_period=log_period,
        gain_hints=inertia.step_bound_hints(gains.K_r, gains.K_o), design=parts.design,
    )


def _log_sink(builder, controller, ports: dict, log_period: float):
    """The shared ``VectorLogSink`` of :func:`build_simulation` behind one ``Multiplexer``, and
    each signal's rows in it: ``{name: slice}``.

    The controller's outputs among ``ports`` (all but ``actuation``) reach the Multiplexer
    through its one ``logged_signals`` port (the same values: one Python call per sample
    instead of one per signal), placed where the first of them is; every other port is
    wired as it is.
    """
    in_controller = controller.logged_signal_rows()
    inputs, rows, start = [], {}, 0
    controller_start = None  # where logged_signals begins in the Multiplexer's output
    for name, port in ports.items():
        if port.get_system() is controller and port.get_name() in in_controller:
            if controller_start is None:
                inputs.append(controller.get_logged_signals_output_port())
                controller_start = start
                start += inputs[-1].size()
            r = in_controller[port.get_name()]
            rows[name] = slice(controller_start + r.start, controller_start + r.stop)
            continue
        inputs.append(port)
        rows[name] = slice(start, start + port.size())
        start += port.size()
    mux = builder.AddSystem(Multiplexer([port.size() for port in inputs]))
    mux.set_name("logged_signals")
    for i, port in enumerate(inputs):
        builder.Connect(port, mux.get_input_port(i))
    sink = LogVectorOutput(mux.get_output_port(), builder, log_period)
    sink.set_name("log")
    return sink, rows


def true_load_parameters(handle: CooperativePlant) -> np.ndarray:
    """P_o (7,) of the plant's load body (eq. 18): its mass and rotational inertia about its COM."""
    load_inertia = handle.load_body.default_spatial_inertia()
    I_com = load_inertia.Shift(load_inertia.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
    return load_parameters(load_inertia.get_mass(), I_com)


def stacked_effort_limits(handle: CooperativePlant) -> np.ndarray:
    """The plant's actuator effort limits (n,) in the stacked joint order (inf: unlimited)."""
    plant = handle.plant
    by_input = {}
    for a in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(a)
        by_input[actuator.input_start()] = actuator.effort_limit()
    return np.array([by_input[int(j)] for idx in handle.actuation_indices for j in idx], dtype=float)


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

        plant = sim.handle.plant
        body = sim.handle.load_body
        plant_context = plant.GetMyMutableContextFromRoot(root_context)
        M = body.CalcSpatialInertiaInBodyFrame(plant_context)
        m = M.get_mass()
        body.SetSpatialInertiaInBodyFrame(
            plant_context, SpatialInertia(m * factor, M.get_com(), M.get_unit_inertia())
        )
        return f"payload mass x{factor:g} ({m:.4g} kg -> {m * factor:.4g} kg)"

    return action



def _speed_bound(sim: CooperativeSimulation, max_speed_ratio: float | None) -> np.ndarray | None:
    """(n,) max_speed_ratio × each joint's velocity limit (None when not asked for)."""
    if max_speed_ratio is None:
        return None
    ratio = float(max_speed_ratio)
    if not (math.isfinite(ratio) and ratio > 0):
        raise ValueError(f"max_speed_ratio must be finite and > 0, got {max_speed_ratio}")
    if len(sim.joint_limits) != sim.handle.n:
        raise ValueError("max_speed_ratio needs the joint limits of every arm joint (sim.joint_limits)")
    return ratio * np.array([lim.velocity_limit for lim in sim.joint_limits])


def _positive_seconds(name: str, value) -> float:
    """``value`` as a finite number of seconds > 0, or a ValueError naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number of seconds, got {value!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise ValueError(f"{name} must be finite and > 0 s, got {value!r}")
    return x


def default_torque_bound(sim: CooperativeSimulation) -> TorqueBound:
    """The default torque stop of :func:`run_simulation`: :data:`~coop_drake.app.step_checks.TORQUE_STOP_FACTOR`
    × each joint's own effort limit (:meth:`~coop_drake.app.step_checks.TorqueBound.per_joint`)."""
    return TorqueBound.of(stacked_effort_limits(sim.handle))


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


def logged_columns(sim: CooperativeSimulation) -> int:
    """Values per log sample: every logged signal's width (the shared sink's input size)."""
    return sum(logger.rows.stop - logger.rows.start for logger in sim.loggers.values())


def estimated_log_bytes(sim: CooperativeSimulation, duration: float) -> int:
    """Bytes of a run's streamed log: 8 × (columns + 1) per sample, one sample per log period."""
    samples = int(math.ceil(duration / sim.log_period)) + 2
    return 8 * (logged_columns(sim) + 1) * samples


def _simulation_log(sim: CooperativeSimulation, signals: dict, **fields) -> SimulationLog:
    """The SimulationLog of ``sim`` with these signals and run fields (status, times, events, ...)."""
    return SimulationLog(
        signals=signals, scenario_name=sim.scenario.name, true_robot_parameters=sim.true_robot_parameters,
        true_load_parameters=sim.true_load_parameters, arm_names=list(sim.handle.arm_names),
        dofs=list(sim.handle.num_joints),
        effort_limits=None if sim.effort_limits is None else np.array(sim.effort_limits),
        joint_names=[lim.name for lim in sim.joint_limits] or None,
        velocity_limits=np.array([lim.velocity_limit for lim in sim.joint_limits]) if sim.joint_limits else None,
        **fields,
    )


class _LogDrain:
    """Moves the shared sink's samples to a :class:`~coop_drake.app.log_stream.LogStreamWriter`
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
            return _log_from_stream(self.writer.folder).signals
        log = self.sink.FindLog(self.root_context)
        times, data = np.array(log.sample_times()), np.array(log.data())
        out = {}
        for name, logger in sim.loggers.items():
            unit, labels = sim.signal_info[name]
            out[name] = Signal(times=times.copy(), values=np.array(data[logger.rows].T), unit=unit, labels=labels)
        return out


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
    closed-chain drift above ``max_grasp_drift``, and,
    with ``max_speed_ratio``, a joint speed above that multiple of its limit. A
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
            (:func:`coop_drake.app.reporting.summarize`).
        stream: a folder to stream the log into as the run goes
            (:mod:`coop_drake.app.log_stream`: readable at any moment, even after
            SIGKILL, up to the last chunk); the logger is emptied after each chunk
            so memory stays flat, and the returned log's signals are memory maps
            of the stream. None (the default): the log is kept in memory.
        handle_signals: False leaves the process's signal handlers alone.

    Raises:
        ValueError: ``duration`` or ``chunk`` is not finite and > 0, ``max_torque`` or
            ``max_grasp_drift`` is not > 0, or a bad ``max_speed_ratio`` (each named).
        OutputError: the stream could not be written (the run stops there; the
            error's ``log`` is the log streamed so far).
    """
    duration = sim.scenario.duration if duration is None else duration
    duration = _positive_seconds("duration", duration)
    chunk = _positive_seconds("chunk", chunk)
    simulator = sim.create_simulator() if simulator is None else simulator
    context = simulator.get_mutable_context()
    speed_bound = _speed_bound(sim, max_speed_ratio)
    for name, bound in (("max_torque", max_torque), ("max_grasp_drift", max_grasp_drift)):
        if bound is not None and not float(bound) > 0:
            raise ValueError(f"{name} must be > 0 (inf: no bound), got {bound}")
    torque_bound = TorqueBound.of(stacked_effort_limits(sim.handle), max_torque)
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
    steps = max(1, int(math.ceil(duration / chunk - 1e-9)))
    stops = sorted({duration if i == steps - 1 else (i + 1) * chunk for i in range(steps)}
                   | {ta for ta, _ in pending if 0.0 <= ta < duration})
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
