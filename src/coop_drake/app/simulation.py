"""Builds and runs the whole closed loop of a scenario (the paper's Figure 2 as a Drake diagram).

::

    LoadTrajectorySource ──desired_load_state──▶ AdaptiveCooperativeController ──actuation──▶ plant
            plant ──state──▶ StackedArmState ──arm_state──▶ controller
            plant ──reaction forces──▶ WristWrenchSensor ──measured_wrenches──▶ controller,
                                                                              InternalForceEstimator
            loggers on every signal a user plots

:func:`build_simulation` wires it, as Drake's ``examples/hardware_sim.py`` does: one row
of ``Add…`` calls, each from plain values of the scenario; :func:`run_simulation` (the
run loop, :mod:`coop_drake.app.run_loop`) runs it with Drake's ``Simulator`` and returns
a :class:`SimulationLog` of named numpy arrays (the log data model,
:mod:`coop_drake.app.output.log`).

The parts live in their own modules and are re-exported here (``from
coop_drake.app.simulation import X`` keeps working): the controller assembly
(:mod:`coop_drake.app.scenario_controller`), the measurement faults
(:mod:`coop_drake.app.fault_wiring`), what is logged (:mod:`coop_drake.app.logged_signals`),
the run loop (:mod:`coop_drake.app.run_loop`) and the log (:mod:`coop_drake.app.output.log`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import Diagram, DiagramBuilder

from coop_drake.app.fault_wiring import AddMeasurementFaults
from coop_drake.app.logged_signals import (
    DEFAULT_LOG_PERIOD,
    AddSignalLoggers,
    SignalLog,
    SignalLogger,
    estimated_log_bytes,
    logged_columns,
    logged_signal_catalogue,
)
from coop_drake.app.output.log import Signal, SimulationLog, load_log
from coop_drake.app.run_loop import default_torque_bound, payload_change_action, run_simulation
from coop_drake.app.scenario_controller import (
    ScenarioController,
    ScenarioGains,
    add_scenario_controller,
    load_jacobians,
    scenario_gains,
    stacked_effort_limits,
    true_load_parameters,
)
from coop_drake.config.controller_config import ControllerConfig
from coop_drake.config.fault_config import FaultConfig
from coop_drake.config.scenario import Scenario
from coop_drake.numerics.checks import positive_seconds, require_type
from coop_drake.plant.cooperative_plant import AddCooperativePlant, AddStackedArmPorts, CooperativePlant
from coop_drake.plant.initial_configuration import InitialConfiguration, set_initial_configuration
from coop_drake.plant.joint_limits import stacked_joint_limits
from coop_drake.systems.controller import AdaptiveCooperativeController
from coop_drake.systems.internal_force import AddInternalForceEstimator
from coop_drake.systems.trajectory_source import AddLoadTrajectorySource, LoadTrajectorySource
from coop_drake.systems.wrist_sensor import AddWristWrenchSensor

#: The names importable from here (defined here, or re-exported from the modules above).
__all__ = [
    "CooperativeSimulation", "build_simulation",
    # the run loop (run_loop)
    "run_simulation", "payload_change_action", "default_torque_bound",
    # the log data model (output.log)
    "Signal", "SimulationLog", "load_log",
    # what is logged (logged_signals)
    "DEFAULT_LOG_PERIOD", "SignalLogger", "SignalLog", "logged_columns", "estimated_log_bytes",
    # the controller assembly (scenario_controller)
    "ScenarioGains", "scenario_gains", "ScenarioController", "add_scenario_controller", "load_jacobians",
    "true_load_parameters", "stacked_effort_limits",
]


@dataclasses.dataclass
class CooperativeSimulation:
    """The built diagram and handles to its parts (from :func:`build_simulation`).

    ``cooperative_plant`` is the :class:`~coop_drake.plant.cooperative_plant.CooperativePlant`
    (``handle``, its former name, still reads it). ``joint_limits`` lists every arm joint in
    the stacked order (:class:`~coop_drake.plant.joint_limits.JointLimits`: arm and joint
    names, the model's position, speed and effort limits); messages name joints from it.
    """

    scenario: Scenario
    diagram: Diagram
    cooperative_plant: CooperativePlant
    controller: AdaptiveCooperativeController
    trajectory_source: LoadTrajectorySource
    initial_configuration: InitialConfiguration
    loggers: dict
    true_robot_parameters: np.ndarray
    true_load_parameters: np.ndarray
    #: name -> (unit, labels) of every logged signal.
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

    @property
    def handle(self) -> CooperativePlant:
        """The former name of :attr:`cooperative_plant` (kept for scripts that use it)."""
        return self.cooperative_plant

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
        plant_context = self.cooperative_plant.plant.GetMyMutableContextFromRoot(context)
        set_initial_configuration(self.cooperative_plant, plant_context, self.initial_configuration)
        return simulator


def build_simulation(
    scenario: Scenario,
    *,
    controller_config: ControllerConfig | None = None,
    log_period: float = DEFAULT_LOG_PERIOD,
    meshcat=None,
    faults: FaultConfig | None = None,
) -> CooperativeSimulation:
    """Builds the closed-loop diagram of a scenario.

    Args:
        scenario: the scenario (validated).
        controller_config: overrides ``scenario.controller`` (ablations use this). Its
            ``kind`` picks the controller's law: the adaptive law or one of the baselines
            registered in :mod:`coop_drake.law.controller_kinds` (same ports, same logged
            signals; a kind with ``zero_adaptation_gains``, ``computed_torque_integral``,
            gets the gains with Γ⁻¹ = 0).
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

    Returns:
        The :class:`CooperativeSimulation`.

    Raises:
        TypeError: ``scenario`` is not a Scenario, ``controller_config`` / ``faults`` not
            one of theirs (an :class:`~coop_drake.errors.ArgumentTypeError`, a
            ValueError too).
        ValueError: ``log_period`` is not a finite number of seconds > 0.
    """
    require_type("scenario", scenario, Scenario, "a Scenario (from load_scenario)")
    require_type("controller_config", controller_config, (ControllerConfig, type(None)), "a ControllerConfig or None")
    require_type("faults", faults, (FaultConfig, type(None)), "a FaultConfig or None")
    log_period = positive_seconds("log_period", log_period)
    # The scenario, resolved once: every Add… below gets plain values.
    config = scenario.controller if controller_config is None else controller_config
    config.check_kind()
    faults = getattr(scenario, "faults", None) if faults is None else faults
    if faults is not None:
        faults.validate(scenario.num_arms)

    builder = DiagramBuilder()
    cooperative_plant = AddCooperativePlant(builder, scenario)
    arm_state, arm_actuation = AddStackedArmPorts(builder, cooperative_plant)
    sensor = AddWristWrenchSensor(builder, cooperative_plant)
    assembled = add_scenario_controller(builder, scenario, cooperative_plant, config, faults)
    controller = assembled.controller
    X_WL0 = assembled.initial.X_WLoad
    source = AddLoadTrajectorySource(builder, scenario.trajectory.build(X_WL0.translation(),
                                                                        X_WL0.rotation().matrix()))
    estimator = AddInternalForceEstimator(builder, assembled.grasp_offsets, assembled.gains.internal_force_load)
    measured = AddMeasurementFaults(builder, arm_state.get_arm_state_output_port(),
                                    sensor.get_measured_wrenches_output_port(), faults,
                                    num_arms=cooperative_plant.k, num_joints=cooperative_plant.n,
                                    time_step=scenario.time_step)

    builder.Connect(measured.arm_state, controller.get_arm_state_input_port())
    builder.Connect(source.get_desired_load_state_output_port(), controller.get_desired_load_state_input_port())
    builder.Connect(measured.wrenches, controller.get_measured_wrenches_input_port())
    builder.Connect(controller.get_actuation_output_port(), arm_actuation.get_arm_torques_input_port())
    builder.Connect(sensor.get_measured_wrenches_output_port(), estimator.get_measured_wrenches_input_port())
    load_state_port = cooperative_plant.plant.get_state_output_port(cooperative_plant.load_instance)
    builder.Connect(load_state_port, estimator.get_load_state_input_port())

    catalogue = logged_signal_catalogue(
        cooperative_plant.arm_names, cooperative_plant.num_joints, controller=controller,
        arm_state_port=arm_state.get_arm_state_output_port(), load_state_port=load_state_port,
        desired_load_state_port=source.get_desired_load_state_output_port(),
        measured_wrenches_port=measured.wrenches, estimator=estimator,
        true_wrenches_port=None if faults is None else sensor.get_measured_wrenches_output_port(),
        measured_arm_state_port=measured.arm_state if "joint_velocity_noise" in measured.fault_systems else None)
    loggers = AddSignalLoggers(builder, controller, catalogue, log_period)
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        MeshcatVisualizer.AddToBuilder(builder, cooperative_plant.scene_graph, meshcat,
                                       MeshcatVisualizerParams(publish_period=1 / 32))
    diagram = builder.Build()
    diagram.set_name(f"coop_drake_{scenario.name}")
    return CooperativeSimulation(
        scenario=scenario, diagram=diagram, cooperative_plant=cooperative_plant, controller=controller,
        trajectory_source=source, initial_configuration=assembled.initial, loggers=loggers,
        true_robot_parameters=assembled.true_robot_parameters, true_load_parameters=assembled.true_load_parameters,
        signal_info={name: (signal.unit, signal.labels) for name, signal in catalogue.items()},
        faults=faults, fault_systems=measured.fault_systems, effort_limits=stacked_effort_limits(cooperative_plant),
        joint_limits=stacked_joint_limits(assembled.arm_plants, cooperative_plant.arm_names), log_period=log_period,
        gain_hints=assembled.inertia.step_bound_hints(assembled.gains.K_r, assembled.gains.K_o),
        design=assembled.design,
    )
