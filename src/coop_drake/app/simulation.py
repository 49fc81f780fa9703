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

import dataclasses
import math
import time
from typing import Callable

import numpy as np
from pydrake.systems.analysis import Simulator, SimulatorConfig, ApplySimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from coop_drake.dynamics.arm_chain import true_parameters
from coop_drake.plant.arm_model import arm_chain_of
from coop_drake.systems.baseline_controllers import add_baseline_controller
from coop_drake.systems.controller import AddAdaptiveCooperativeController, AdaptiveCooperativeController
from coop_drake.config.controller_config import ControllerConfig, make_gains
from coop_drake.config.fault_config import FaultConfig
from coop_drake.errors import RunStopped
from coop_drake.systems.faults import JointVelocityNoise, WrenchSensorFault, perturbed_grasp_poses
from coop_drake.plant.cooperative_plant import AddCooperativePlant, AddStackedArmPorts, CooperativePlant, arm_controller_plant
from coop_drake.plant.joint_limits import describe_stacked_joint, stacked_joint_limits
from coop_drake.plant.damping import nominal_inertia
from coop_drake.plant.initial_configuration import (
    InitialConfiguration,
    grasp_mismatch,
    set_initial_configuration,
    solve_initial_configuration,
)
from coop_drake.systems.internal_force import AddInternalForceEstimator
from coop_drake.dynamics.load_regressor import LOAD_PARAMETER_NAMES, load_inertia_from_parameters, load_parameters
from coop_drake.config.scenario import Scenario
from coop_drake.systems.trajectory_source import LoadTrajectorySource
from coop_drake.systems.wrist_sensor import AddWristWrenchSensor

DEFAULT_LOG_PERIOD = 0.005


@dataclasses.dataclass
class Signal:
    """One logged signal: sample times (N,), values (N, width), unit and column labels."""

    times: np.ndarray
    values: np.ndarray
    unit: str
    labels: list[str]


@dataclasses.dataclass
class SimulationLog:
    """Everything a run recorded, plus the facts needed to interpret it.

    Attributes:
        signals: name -> :class:`Signal`.
        scenario_name: the scenario's name.
        true_robot_parameters, true_load_parameters: P_r, P_o of the simulated plant.
        arm_names, dofs: arm names and n_i.
        status: ``"completed"`` or ``"stopped: <reason>"``.
        end_time: simulated time reached (s).
        wall_time: wall-clock time of the run (s).
        effort_limits: (n,) the plant's actuator effort limits in the stacked
            joint order (N·m or N; inf where unlimited), None if unknown. The
            plant clamps the commanded torque (``actuation``) to ±these.
        events: what happened during the run besides the loop itself, e.g.
            ``"t = 0.5000 s: payload mass x1.5 (5 kg -> 7.5 kg)"``.
        joint_names: (n,) ``arm/joint`` names in the stacked joint order (the
            arm's name from the scenario, the joint's from the model), None if unknown.
        velocity_limits: (n,) the models' joint speed limits in the stacked order
            (rad/s or m/s; inf where unlimited), None if unknown.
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
    effort_limits: np.ndarray | None = None
    events: list = dataclasses.field(default_factory=list)
    joint_names: list | None = None
    velocity_limits: np.ndarray | None = None

    def __getitem__(self, name: str) -> Signal:
        return self.signals[name]

    @property
    def stopped(self) -> bool:
        """True if the run ended before its duration (see ``status``)."""
        return self.status != "completed"

    def raise_if_stopped(self) -> "SimulationLog":
        """Returns the log of a completed run; raises :class:`~coop_drake.errors.RunStopped`
        (carrying this log, with everything recorded up to the stop) otherwise."""
        if self.stopped:
            raise RunStopped(f"run of {self.scenario_name!r} {self.status}", log=self)
        return self

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.end_time / self.wall_time if self.wall_time > 0 else math.nan

    def save_npz(self, path) -> None:
        """Writes every signal as ``<name>/t``, ``<name>/values`` plus units, labels and metadata."""
        data = {}
        for name, s in self.signals.items():
            data[f"{name}/t"] = s.times
            data[f"{name}/values"] = s.values
            data[f"{name}/unit"] = np.array(s.unit)
            data[f"{name}/labels"] = np.array(s.labels)
        data["meta/scenario"] = np.array(self.scenario_name)
        data["meta/status"] = np.array(self.status)
        data["meta/end_time"] = np.array(self.end_time)
        data["meta/wall_time"] = np.array(self.wall_time)
        data["meta/arm_names"] = np.array(self.arm_names)
        data["meta/dofs"] = np.array(self.dofs)
        data["meta/true_robot_parameters"] = self.true_robot_parameters
        data["meta/true_load_parameters"] = self.true_load_parameters
        if self.effort_limits is not None:
            data["meta/effort_limits"] = np.asarray(self.effort_limits, dtype=float)
        data["meta/events"] = np.array(list(self.events), dtype=str)
        if self.joint_names is not None:
            data["meta/joint_names"] = np.array(list(self.joint_names), dtype=str)
        if self.velocity_limits is not None:
            data["meta/velocity_limits"] = np.asarray(self.velocity_limits, dtype=float)
        np.savez_compressed(path, **data)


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

    def FindLog(self, context) -> "SignalLog":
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
    kind = config.check_kind()
    if kind == "computed_torque_integral":  # the law with Γ⁻¹ = 0: P̂ stays nominal
        config = dataclasses.replace(config, robot_adaptation=[0.0] * len(config.robot_adaptation),
                                     load_adaptation=[0.0, 0.0])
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

    arm_plants = [arm_controller_plant(scenario, i) for i in range(k)]
    initial = solve_initial_configuration(scenario)
    grasp_offsets = np.array([X.translation() for X in handle.X_LoadTool])

    # True parameters of the simulated system (for the initial error and reports only).
    P_o_true = true_load_parameters(handle)

    joint_terms = config.joint_term_rules()  # which joints' armature and friction P_r holds
    chains = [arm_chain_of(p, scenario.arms[i].tool_body, **joint_terms) for i, p in enumerate(arm_plants)]
    parameter_layouts = [c.parameter_layout for c in chains]
    true_per_arm = [true_parameters(c) for c in chains]
    P_r_true = np.concatenate(true_per_arm)
    nominal = np.concatenate([np.asarray(a.nominal_q, float) if a.nominal_q else initial.q_arms[i] for i, a in enumerate(scenario.arms)])
    # The controller's grasp poses: the true ones, or the perturbed ones of a grasp offset fault.
    controller_grasps = list(handle.X_LoadTool)
    if faults is not None and faults.grasp_offset_error != 0.0:
        controller_grasps = perturbed_grasp_poses(handle.X_LoadTool, faults.grasp_offset_error)
    # Damping gains: the scenario's, or derived from M_i(nominal_q), the load's inertia and h.
    load_mass, load_I_com = load_inertia_from_parameters(P_o_true)
    inertia = nominal_inertia(arm_plants, handle.arm_names, [nominal[s] for s in handle.q_slices],
                              scenario.time_step, load_mass, load_I_com)
    gains = make_gains(
        config,
        dofs=list(handle.num_joints),
        parameter_layouts=parameter_layouts,
        grasp_offsets_load=np.array([X.translation() for X in controller_grasps]),
        nominal_q=nominal,
        derived_joint_damping=None if config.joint_damping else inertia.default_joint_damping(),
        derived_load_damping=None if config.load_damping else inertia.default_load_damping(),
    )
    controller_args = (
        arm_plants,
        controller_grasps,
        config.initial_estimate.robot_parameters(true_per_arm, parameter_layouts, arm_names=list(handle.arm_names),
                                                 body_names=[c.body_names for c in chains]),
        config.initial_estimate.load_parameters(P_o_true),
        gains,
    )
    controller_kwargs = dict(tool_body=scenario.arms[0].tool_body, backend=controller_backend,
                             model_armature=joint_terms["armature"], model_friction=joint_terms["friction"])
    if kind == "adaptive":
        controller = AddAdaptiveCooperativeController(builder, *controller_args, **controller_kwargs)
    else:
        controller = add_baseline_controller(builder, kind, config.baseline, controller_args, controller_kwargs,
                                             inertia, np.concatenate(initial.q_arms))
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
    mux = builder.AddSystem(Multiplexer([port.size() for port, _, _ in info.values()]))
    mux.set_name("logged_signals")
    for i, (port, _, _) in enumerate(info.values()):
        builder.Connect(port, mux.get_input_port(i))
    sink = LogVectorOutput(mux.get_output_port(), builder, log_period)
    sink.set_name("log")
    loggers, start = {}, 0
    for name, (port, _, _) in info.items():
        loggers[name] = SignalLogger(sink, start, port.size())
        start += port.size()
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        MeshcatVisualizer.AddToBuilder(builder, handle.scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1 / 32))
    diagram = builder.Build()
    diagram.set_name(f"coop_drake_{scenario.name}")
    return CooperativeSimulation(
        scenario=scenario, diagram=diagram, handle=handle, controller=controller, trajectory_source=source,
        initial_configuration=initial, loggers=loggers, true_robot_parameters=P_r_true,
        true_load_parameters=P_o_true, signal_info={n: (u, l) for n, (_, u, l) in info.items()},
        faults=faults, fault_systems=fault_systems, effort_limits=stacked_effort_limits(handle),
        joint_limits=stacked_joint_limits(arm_plants, handle.arm_names),
        gain_hints=inertia.step_bound_hints(gains.K_r, gains.K_o),
    )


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


def _speed_over_bound(sim: CooperativeSimulation, context, plant_context, bound: np.ndarray, checked: int):
    """The first joint speed above ``bound`` in the arm_state samples logged since sample
    ``checked`` or at the current state: (message or "", number of samples checked)."""
    n = sim.handle.n
    log = sim.loggers["arm_state"].FindLog(context)
    times = np.append(log.sample_times()[checked:], context.get_time())
    speeds = np.abs(np.hstack((log.data()[n:, checked:], sim.handle.arm_velocities(plant_context)[:, None])))
    over = speeds > bound[:, None]
    if not over.any():
        return "", log.num_samples()
    s = int(np.flatnonzero(over.any(axis=0))[0])
    candidates = np.flatnonzero(over[:, s])
    with np.errstate(divide="ignore"):
        j = int(candidates[np.argmax(speeds[candidates, s] / bound[candidates])])  # the largest excess
    lim = sim.joint_limits[j]
    return (f"speed {speeds[j, s]:.4g} {lim.velocity_unit} of {lim.describe()} exceeds "
            f"{bound[j]:.4g} {lim.velocity_unit} (its limit {lim.velocity_limit:.4g}) at t = {times[s]:.4f} s"), checked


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
) -> SimulationLog:
    """Runs a built simulation and returns its log.

    The run advances in chunks of ``chunk`` seconds; after each chunk it checks
    for divergence (non-finite state, |τ| above ``max_torque``, closed-chain drift
    above ``max_grasp_drift``). A divergence, or an error raised inside the
    diagram (e.g. NaN on a controller input, w_t overflow), stops the run with
    ``status = "stopped: <reason at time t>"``; the log up to then is returned.

    Args:
        sim: from :func:`build_simulation`.
        duration: simulated time (s); default ``sim.scenario.duration``.
        progress: ``progress(t, duration)`` called after each chunk.
        chunk: check interval (s).
        max_torque: bound on any |τ_j| (default: 5× the largest effort limit).
        max_grasp_drift: bound on the tool/grasp mismatch (m).
        actions: ``(t, action)`` pairs; ``action(sim, root_context)`` is called
            once when the run reaches time t (the run stops exactly there),
            e.g. to change the load's mass in the plant context mid-run
            (:func:`payload_change_action`). A string it returns is recorded in
            ``log.events``. A payload change of ``sim.faults`` is added here
            automatically.
        simulator: a simulator from ``sim.create_simulator()`` to use (e.g. to
            record a Meshcat replay around the run); a new one if None.
        max_speed_ratio: if given, also stop when a joint's speed |q̇_j| exceeds
            this multiple of its model's velocity limit (checked after each chunk
            on the logged ``arm_state`` samples and the state at the chunk's end;
            the message names the arm and the joint). None (the default): joint
            speeds are only reported (:func:`coop_drake.app.reporting.summarize`).
    """
    duration = sim.scenario.duration if duration is None else float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0, got {duration}")
    simulator = sim.create_simulator() if simulator is None else simulator
    context = simulator.get_mutable_context()
    plant = sim.handle.plant
    plant_context = plant.GetMyContextFromRoot(context)
    controller_context = sim.controller.GetMyContextFromRoot(context)
    speed_bound = _speed_bound(sim, max_speed_ratio)
    speed_checked = 0  # arm_state samples already checked against speed_bound
    if max_torque is None:
        limits = [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()]
        finite = [l for l in limits if math.isfinite(l)]
        max_torque = 5.0 * max(finite) if finite else math.inf
    status = "completed"
    wall0 = time.perf_counter()
    simulator.Initialize()
    actions = list(actions)
    if sim.faults is not None and sim.faults.has_payload_change:
        actions.append((sim.faults.payload_change_time, payload_change_action(sim.faults.payload_mass_factor)))
    events = []
    pending = sorted(((float(ta), fn) for ta, fn in actions), key=lambda x: x[0])
    steps = max(1, int(math.ceil(duration / chunk - 1e-9)))
    stops = sorted({duration if i == steps - 1 else (i + 1) * chunk for i in range(steps)}
                   | {ta for ta, _ in pending if 0.0 <= ta < duration})
    t = 0.0
    for t_next in stops:
        while pending and pending[0][0] <= t + 1e-12:
            note = pending.pop(0)[1](sim, context)
            if isinstance(note, str):
                events.append(f"t = {context.get_time():.4f} s: {note}")
        try:
            simulator.AdvanceTo(t_next)
        except Exception as err:  # the log so far is still returned
            status = f"stopped: {type(err).__name__} at t = {context.get_time():.4f} s: {err}"
            break
        t = context.get_time()
        x = plant.GetPositionsAndVelocities(plant_context)
        if not np.isfinite(x).all():
            status = f"stopped: non-finite plant state at t = {t:.4f} s"
            break
        xc = sim.controller.estimator_state(controller_context)
        if not np.isfinite(xc).all():
            status = f"stopped: non-finite controller state (P̂ or ∫e_f) at t = {t:.4f} s"
            break
        tau = sim.controller.get_actuation_output_port().Eval(controller_context)
        if not np.isfinite(tau).all():
            status = f"stopped: non-finite torque at t = {t:.4f} s"
            break
        if np.max(np.abs(tau)) > max_torque:
            j = int(np.argmax(np.abs(tau)))
            status = (f"stopped: torque {tau[j]:.1f} on {describe_stacked_joint(sim.joint_limits, j)} "
                      f"exceeds the bound {max_torque:.1f} at t = {t:.4f} s")
            break
        drift = float(np.max(grasp_mismatch(sim.handle, plant_context)[0]))
        if drift > max_grasp_drift:
            status = f"stopped: closed-chain drift {drift:.3g} m exceeds {max_grasp_drift:.3g} m at t = {t:.4f} s"
            break
        if speed_bound is not None:
            over, speed_checked = _speed_over_bound(sim, context, plant_context, speed_bound, speed_checked)
            if over:
                status = f"stopped: {over} (max_speed_ratio {max_speed_ratio:g})"
                break
        if progress is not None:
            progress(t, duration)
    if status != "completed" and sim.gain_hints:
        status += "; damping beyond the explicit-step bound: " + "; ".join(sim.gain_hints)
    wall = time.perf_counter() - wall0
    signals = {}
    for name, logger in sim.loggers.items():
        log = logger.FindLog(context)
        unit, labels = sim.signal_info[name]
        signals[name] = Signal(times=np.array(log.sample_times()), values=np.array(log.data()).T, unit=unit, labels=labels)
    return SimulationLog(
        signals=signals, scenario_name=sim.scenario.name, true_robot_parameters=sim.true_robot_parameters,
        true_load_parameters=sim.true_load_parameters, arm_names=list(sim.handle.arm_names),
        dofs=list(sim.handle.num_joints), status=status, end_time=float(context.get_time()), wall_time=wall,
        effort_limits=None if sim.effort_limits is None else np.array(sim.effort_limits), events=events,
        joint_names=[lim.name for lim in sim.joint_limits] or None,
        velocity_limits=np.array([lim.velocity_limit for lim in sim.joint_limits]) if sim.joint_limits else None,
    )
