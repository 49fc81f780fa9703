"""Controller assembly: the gains and the controller of a scenario, built exactly as a
simulation builds them (:func:`scenario_gains`, :func:`add_scenario_controller`), and the
plant facts they and the run loop read (:func:`true_load_parameters`,
:func:`stacked_effort_limits`).

:func:`coop_drake.app.simulation.build_simulation`, the pre-flight check and
``coop-drake control`` (the controller on LCM) all assemble their controller here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from coop_drake.config.controller_config import ControllerConfig, make_gains
from coop_drake.config.fault_config import FaultConfig
from coop_drake.config.scenario import Scenario
from coop_drake.dynamics.arm_chain import ArmSet, true_parameters
from coop_drake.dynamics.load_regressor import load_inertia_from_parameters, load_parameters
from coop_drake.law.controller_kinds import controller_kind
from coop_drake.law.gains import ControllerGains
from coop_drake.plant.arm_model import arm_chain_of
from coop_drake.plant.cooperative_plant import CooperativePlant
from coop_drake.plant.damping import NominalInertia, closed_chain_inertia, nominal_inertia
from coop_drake.plant.initial_configuration import InitialConfiguration, solve_initial_configuration
from coop_drake.systems.controller import AdaptiveCooperativeController, AddAdaptiveCooperativeController
from coop_drake.systems.faults import perturbed_grasp_poses


def law_config_of_kind(config: ControllerConfig, kind: str) -> ControllerConfig:
    """The controller configuration the law of controller ``kind`` is built from: ``config``
    itself, except for a kind with ``zero_adaptation_gains`` (``computed_torque_integral``,
    the law with Γ⁻¹ = 0: P̂ stays nominal)."""
    if controller_kind(kind).zero_adaptation_gains:
        return dataclasses.replace(config, robot_adaptation=[0.0] * len(config.robot_adaptation),
                                   load_adaptation=[0.0, 0.0])
    return config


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
    inertia: NominalInertia
    gains: ControllerGains
    true_load_parameters: np.ndarray


def scenario_gains(scenario: Scenario, cooperative_plant: CooperativePlant, config: ControllerConfig | None = None,
                   faults: FaultConfig | None = None, *,
                   initial: InitialConfiguration | None = None) -> ScenarioGains:
    """The controller gains of ``scenario`` (``config``: default ``scenario.controller``) for
    the plant ``cooperative_plant``, exactly as :func:`build_simulation` builds them: the arm plants,
    the initial configuration (``initial``, solved if None), the nominal postures, the
    damping gains K_r, K_o of the scenario or, where it leaves them out, derived from the
    arms' mass matrices at the nominal postures, the load's inertia and h
    (:class:`~coop_drake.plant.damping.NominalInertia`). The simulation and the
    pre-flight check (:func:`coop_drake.app.preflight.preflight_check`) both call this.

    Raises:
        GainError: a bad gain (naming its YAML key).
    """
    config = scenario.controller if config is None else config
    arms = cooperative_plant.description.arms
    arm_plants = cooperative_plant.arm_plants
    initial = solve_initial_configuration(cooperative_plant.description, arm_plants=arm_plants) \
        if initial is None else initial
    P_o_true = true_load_parameters(cooperative_plant)  # the true load (for the load's inertia here)
    joint_terms = config.joint_term_rules()  # which joints' armature and friction P_r holds
    chains = [arm_chain_of(p, arm.tool_body, **joint_terms) for arm, p in zip(arms, arm_plants)]
    nominal = np.concatenate([arm.nominal_q if len(arm.nominal_q) else initial.q_arms[i]
                              for i, arm in enumerate(arms)])
    # The controller's grasp poses: the true ones, or the perturbed ones of a grasp offset fault.
    controller_grasps = list(cooperative_plant.X_LoadTool)
    if faults is not None and faults.grasp_offset_error != 0.0:
        controller_grasps = perturbed_grasp_poses(cooperative_plant.X_LoadTool, faults.grasp_offset_error)
    # Damping gains: the scenario's, or derived from M_i(nominal_q), the load's inertia and h.
    load_mass, load_I_com = load_inertia_from_parameters(P_o_true)
    inertia = nominal_inertia(arm_plants, cooperative_plant.arm_names, [nominal[s] for s in cooperative_plant.q_slices],
                              cooperative_plant.description.time_step, load_mass, load_I_com)
    # The closed chain at the initial configuration: what the gains' step bound is checked on.
    R_WL = initial.X_WLoad.rotation().matrix()
    inertia = dataclasses.replace(inertia, closed_chain=closed_chain_inertia(
        arm_plants, initial.q_arms, load_jacobians(ArmSet(chains), cooperative_plant, initial.q), load_mass, load_I_com,
        R_WL))
    gains = make_gains(
        config,
        dofs=list(cooperative_plant.num_joints),
        parameter_layouts=[c.parameter_layout for c in chains],
        grasp_offsets_load=np.array([X.translation() for X in controller_grasps]),
        nominal_q=nominal,
        derived_joint_damping=None if config.joint_damping else inertia.default_joint_damping(),
        derived_load_damping=None if config.load_damping else inertia.default_load_damping(),
        # the Euler step of create_simulator (robust_adaptation)
        integration_step=cooperative_plant.description.time_step,
    )
    return ScenarioGains(arm_plants=arm_plants, chains=chains, joint_terms=joint_terms, initial=initial,
                         nominal_q=nominal, controller_grasps=controller_grasps, inertia=inertia, gains=gains,
                         true_load_parameters=P_o_true)


def load_jacobians(arm_set: ArmSet, cooperative_plant: CooperativePlant, q: np.ndarray) -> list:
    """Per arm, the (6, n_i) Jacobian J_i of the load's centre of mass carried by its tool
    (eq. 21; rows [v; ω], world frame) at the stacked arm positions ``q``."""
    st = arm_set.kinematics(np.asarray(q, dtype=float), np.zeros(len(q)))
    p_tool_load = np.array([X.inverse().translation() for X in cooperative_plant.X_LoadTool])
    p_load = st.p_tool + (st.R_tool @ p_tool_load[..., None])[..., 0]  # assumption A1
    J = st.point_jacobian(p_load)
    return [J[i, :, :n] for i, n in enumerate(cooperative_plant.num_joints)]


@dataclasses.dataclass
class ScenarioController:
    """The controller of a scenario and what it was built from (:func:`add_scenario_controller`)."""

    controller: AdaptiveCooperativeController
    arm_plants: list
    initial: InitialConfiguration
    gains: ControllerGains
    inertia: NominalInertia
    grasp_offsets: np.ndarray
    true_robot_parameters: np.ndarray
    true_load_parameters: np.ndarray
    design: ScenarioGains | None = None


def add_scenario_controller(builder, scenario: Scenario, cooperative_plant: CooperativePlant, config: ControllerConfig,
                            faults: FaultConfig | None = None) -> ScenarioController:
    """Adds the controller of ``config`` (its ``kind``: the adaptive law or a baseline, see
    :func:`build_simulation`) for the plant ``cooperative_plant`` of ``scenario`` to
    ``builder``, unconnected: the arm plants, the initial configuration, the gains
    (:func:`scenario_gains`: derived damping where not given) and the initial estimates
    exactly as a simulation of the scenario builds them (``coop-drake control`` builds
    the same controller against LCM)."""
    kind = config.check_kind()
    config = law_config_of_kind(config, kind)
    design = scenario_gains(scenario, cooperative_plant, config, faults)
    arm_plants, initial, chains, gains = design.arm_plants, design.initial, design.chains, design.gains
    grasp_offsets = np.array([X.translation() for X in cooperative_plant.X_LoadTool])
    # True parameters of the simulated system (for the initial error and reports only).
    P_o_true = design.true_load_parameters
    parameter_layouts = [c.parameter_layout for c in chains]
    true_per_arm = [true_parameters(c) for c in chains]
    P_r_true = np.concatenate(true_per_arm)
    controller_args = (
        arm_plants,
        design.controller_grasps,
        config.initial_estimate.robot_parameters(true_per_arm, parameter_layouts,
                                                 arm_names=list(cooperative_plant.arm_names),
                                                 body_names=[c.body_names for c in chains]),
        config.initial_estimate.load_parameters(P_o_true),
        gains,
    )
    joint_terms = design.joint_terms
    controller_kwargs = dict(tool_body=[arm.tool_body for arm in cooperative_plant.description.arms],
                             model_armature=joint_terms["armature"], model_friction=joint_terms["friction"])
    law = controller_kind(kind).from_scenario(config.baseline, gains=gains, mass_matrices=design.inertia.mass_matrices,
                                              initial_posture=np.concatenate(initial.q_arms))
    controller = AddAdaptiveCooperativeController(builder, *controller_args, law=law, **controller_kwargs)
    return ScenarioController(controller=controller, arm_plants=arm_plants, initial=initial, gains=gains,
                              inertia=design.inertia, grasp_offsets=grasp_offsets, true_robot_parameters=P_r_true,
                              true_load_parameters=P_o_true, design=design)



def true_load_parameters(cooperative_plant: CooperativePlant) -> np.ndarray:
    """P_o (7,) of the plant's load body (eq. 18): its mass and rotational inertia about its COM."""
    load_inertia = cooperative_plant.load_body.default_spatial_inertia()
    I_com = load_inertia.Shift(load_inertia.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
    return load_parameters(load_inertia.get_mass(), I_com)


def stacked_effort_limits(cooperative_plant: CooperativePlant) -> np.ndarray:
    """The plant's actuator effort limits (n,) in the stacked joint order (inf: unlimited)."""
    plant = cooperative_plant.plant
    by_input = {}
    for a in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(a)
        by_input[actuator.input_start()] = actuator.effort_limit()
    return np.array([by_input[int(j)] for idx in cooperative_plant.actuation_indices for j in idx], dtype=float)
