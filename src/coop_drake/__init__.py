"""coop_drake: adaptive control of redundant multiple robots in cooperative motion.

An implementation, as Drake systems, of M. Zribi, S. Ahmad and S. Luo, "Adaptive
Control of Redundant Multiple Robots in Cooperative Motion" (J. Intelligent and
Robotic Systems, 1996). Equation numbers in docstrings refer to that paper.

The public API is re-exported here, so that scripts do not depend on the internal
layout::

    from coop_drake import load_scenario, build_simulation, run_simulation, summarize

The subpackages are layers, each importing only those listed before it:

* ``errors`` (module) — the exception hierarchy under :class:`CoopDrakeError`.
* ``numerics`` — argument checks and small dense linear algebra.
* ``geometry`` — rotations, quaternions and the grasp matrix (eqs. 9, 13–16).
* ``dynamics`` — arm chains, kinematics, the regressors Y_r and Y_o, redundancy
  (eqs. 17–26, 88): a numpy reference and its compiled twin.
* ``trajectories`` — desired load trajectories (pure math).
* ``law`` — the adaptive law (eqs. 29–47), its gains, weighting and data layouts.
* ``config`` — the scenario file schema and its validation.
* ``plant`` — the cooperative MultibodyPlant, arm models read from it, the initial
  configuration.
* ``systems`` — the Drake LeafSystems: controller, wrist sensor, internal-force
  estimator, trajectory source, faults.
* ``app`` — simulation, reporting, replay, experiments, benchmark, command line.

``numerics``, ``geometry``, ``dynamics``, ``trajectories`` and ``law`` import no
pydrake.

Conventions used everywhere in the package (the paper's, not Drake's):

* Twists are ordered linear first, ``[v; w]``; wrenches force first, ``[f; eta]``.
  Drake's ``SpatialVelocity``/``SpatialForce`` are angular first and are reordered
  at the boundary.
* Everything is expressed in the world frame unless a name says otherwise.
* Quaternions are ``(w, x, y, z)``.
* A body's inertial parameters are ``[m, m*cx, m*cy, m*cz, Ixx, Iyy, Izz, Ixy, Ixz,
  Iyz]``: mass, first moment and rotational inertia about the body origin, in the
  body frame (10 per body).
* The load's parameters are ``[m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``: mass and the
  rotational inertia about its centre of mass in the load frame (7).
"""

from __future__ import annotations

import importlib

__version__ = "0.2.0"

# Public name -> module that defines it. Imported on first use (PEP 562), so that
# ``import coop_drake.geometry`` does not load pydrake or compile anything.
_PUBLIC = {
    # errors
    "CoopDrakeError": "coop_drake.errors",
    "OutputError": "coop_drake.errors",
    # configuration
    "Scenario": "coop_drake.config.scenario",
    "load_scenario": "coop_drake.config.scenario",
    "scenario_parser": "coop_drake.config.scenario",
    "list_scenarios": "coop_drake.config.model_files",
    "model_path": "coop_drake.config.model_files",
    "ControllerConfig": "coop_drake.config.controller_config",
    "make_gains": "coop_drake.config.controller_config",
    "TrajectoryConfig": "coop_drake.config.trajectory_config",
    "FaultConfig": "coop_drake.config.fault_config",
    # the law
    "ControllerGains": "coop_drake.law.gains",
    "damping_from_inertia": "coop_drake.law.gain_design",
    "WeightingSchedule": "coop_drake.law.weighting",
    # robustness modifications of (46)-(47) beyond the paper (off by default)
    "AdaptationModifications": "coop_drake.law.adaptation_modifications",
    "RobustAdaptationConfig": "coop_drake.config.controller_config",
    # trajectories
    "LoadTrajectory": "coop_drake.trajectories.load_trajectory",
    "PointToPoint": "coop_drake.trajectories.load_trajectory",
    "Periodic": "coop_drake.trajectories.load_trajectory",
    "Hold": "coop_drake.trajectories.load_trajectory",
    # the plant
    "CooperativePlant": "coop_drake.plant.cooperative_plant",
    "AddCooperativePlant": "coop_drake.plant.cooperative_plant",
    "arm_controller_plant": "coop_drake.plant.cooperative_plant",
    "solve_initial_configuration": "coop_drake.plant.initial_configuration",
    "nominal_inertia": "coop_drake.plant.damping",
    "StackedArmState": "coop_drake.plant.cooperative_plant",
    "StackedArmActuation": "coop_drake.plant.cooperative_plant",
    "AddStackedArmPorts": "coop_drake.plant.cooperative_plant",
    # your own plant (built in pydrake): stacked arm order, controller arm models, IK, parameters
    "ArmStack": "coop_drake.plant.arm_stack",
    "arm_controller_plants": "coop_drake.plant.arm_model",
    "arm_controller_plant_from_model": "coop_drake.plant.arm_model",
    "arm_chain_of": "coop_drake.plant.arm_model",
    "solve_tool_ik": "coop_drake.plant.initial_configuration",
    "true_parameters": "coop_drake.dynamics.arm_chain",
    "load_parameters": "coop_drake.dynamics.load_regressor",
    # systems
    "AdaptiveCooperativeController": "coop_drake.systems.controller",
    "AddAdaptiveCooperativeController": "coop_drake.systems.controller",
    "WristWrenchSensor": "coop_drake.systems.wrist_sensor",
    "AddWristWrenchSensor": "coop_drake.systems.wrist_sensor",
    "InternalForceEstimator": "coop_drake.systems.internal_force",
    "AddInternalForceEstimator": "coop_drake.systems.internal_force",
    "LoadTrajectorySource": "coop_drake.systems.trajectory_source",
    "AddLoadTrajectorySource": "coop_drake.systems.trajectory_source",
    # application
    "CooperativeSimulation": "coop_drake.app.simulation",
    "SimulationLog": "coop_drake.app.output.log",
    "load_log": "coop_drake.app.output.log",
    "build_simulation": "coop_drake.app.simulation",
    "run_simulation": "coop_drake.app.run_loop",
    "summarize": "coop_drake.app.output.reporting",
    "write_plots": "coop_drake.app.output.figures",
    # the workbench: figures as objects, redrawn from a saved log, the log as a table
    "standard_figures": "coop_drake.app.output.figures",
    "redraw_plots": "coop_drake.app.output.redraw",
    "write_csv": "coop_drake.app.output.log_table",
    "run_experiment": "coop_drake.app.experiments",
    "run_fault_study": "coop_drake.app.robustness",
    "record_replay": "coop_drake.app.replay",
    "preflight_check": "coop_drake.app.preflight",
    "PreflightReport": "coop_drake.app.preflight",
    # the robots' LCM wire (coop-drake hardware-sim / control)
    "build_hardware_sim": "coop_drake.app.hardware.hardware_sim",
    "run_hardware_sim": "coop_drake.app.hardware.hardware_sim",
    "build_control": "coop_drake.app.hardware.control",
    "run_control": "coop_drake.app.hardware.control",
    "HardwareConfig": "coop_drake.config.hardware_config",
    # sweeps and gain tuning on Dask (coop-drake sweep / tune; the engine needs the `sweep` extra)
    "load_spec": "coop_drake.app.sweeps.spec",
    "SweepSpec": "coop_drake.app.sweeps.spec",
    "dask_client": "coop_drake.app.sweeps.engine",
    "TrialEngine": "coop_drake.app.sweeps.engine",
    "run_tune": "coop_drake.app.sweeps.tune",
    "write_sweep_plots": "coop_drake.app.sweeps.plots",
}

# derived from _PUBLIC, the one table of the lazily imported names (so not a literal list)
__all__ = sorted(_PUBLIC) + ["__version__"]  # noqa: PLE0605


def __getattr__(name: str):
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'coop_drake' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
