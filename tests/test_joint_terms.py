"""Armature (reflected rotor inertia) and viscous joint friction in the model class (eq. 17).

Drake adds each actuator's reflected inertia (rotor inertia × gear ratio²) to the diagonal
of the mass matrix and applies each joint's damping as −b q̇. P_r holds an armature I_a,j
and a friction b_j for the chosen joints (coop_drake.dynamics.robot_parameters), so
Y_r P_r = D a + C v + G_r + B v is Drake's dynamics again: checked here against Drake on
its own iiwa (rotor inertias on every joint) and Panda models and on variants of the
project's models with damping and rotor inertias, for both engines, the AutoDiff
regressor, the controller (τ = Drake's inverse dynamics when P̂ = P and s = 0) and the
closed loop's wiring.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import (
    DRAKE_ARMS,
    JOINT_TERM_VARIANTS,
    add_drake_arm,
    law_engines,
    requires_drake_models,
    write_joint_term_variant,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import MultibodyForces

from coop_drake.config.controller_config import ControllerConfig, InitialEstimateConfig, make_gains
from coop_drake.config.model_files import model_path
from coop_drake.dynamics.arm_chain import ArmSet, true_parameters
from coop_drake.dynamics.compiled_chain import CompiledArmSet
from coop_drake.dynamics.load_regressor import load_parameters
from coop_drake.dynamics.robot_parameters import ARM_PARAMETERS, ArmParameterLayout, modelled_joints
from coop_drake.errors import GainError
from coop_drake.plant.arm_model import arm_chain_from_plant, arm_chain_of
from coop_drake.plant.drake_reference import autodiff_regressor, drake_dynamics
from coop_drake.systems.controller import AdaptiveCooperativeController

BASES = {"iiwa14_terms": "iiwa_link_0", "gantry7_terms": "gantry_base", "iiwa14": "iiwa_link_0"}
X_BASE = RigidTransform(RollPitchYaw(0.3, 0.1, -0.5), [0.2, 0.3, 0.4])
RELATIVE = 1e-9  # Y_r P_r against Drake, relative to the largest torque


def _config(**fields) -> ControllerConfig:
    """A controller section with fixed damping gains (empty ones would mean "derive them",
    which needs the plant; these tests are about the parameter layout)."""
    return ControllerConfig(**{"joint_damping": [10.0], "load_damping": [60.0, 60.0, 60.0, 6.0, 6.0, 6.0], **fields})



def _arm_plant(name, tmp_path, X_WBase=X_BASE):
    """A continuous plant holding one arm (Drake's, or a model of this project or its
    joint-term variant), base welded at X_WBase; returns (plant, instance)."""
    plant = MultibodyPlant(0.0)
    if name in DRAKE_ARMS:
        instance = add_drake_arm(plant, name, X_WBase)
    else:
        variant = name in JOINT_TERM_VARIANTS
        path = write_joint_term_variant(name, tmp_path) if variant else str(model_path(f"{name}.sdf"))
        instance = Parser(plant).AddModels(path)[0]
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BASES[name], instance), X_WBase)
    plant.Finalize()
    return plant, instance


def _states(n, seed, count=20):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-1.5, 1.5, size=(4, n))


def _assert_regressor_is_drake(plant, chain, seed):
    """Y_r P_r of both engines equals drake_dynamics to RELATIVE; returns the largest relative error."""
    arms = ArmSet([chain])
    fast = CompiledArmSet(arms)
    pi = true_parameters(chain)
    ctx = plant.CreateDefaultContext()
    worst = 0.0
    for q, u, v, a in _states(chain.n, seed):
        ref = drake_dynamics(plant, ctx, q, u, v, a)
        scale = np.abs(ref).max()
        numpy_tau = arms.kinematics(q, u).inverse_dynamics(v, a, pi)
        compiled_tau, _ = fast.dynamics_products(q, u, v, a, pi, np.zeros(chain.n))
        full = arms.kinematics(q, u).regressor(v, a) @ pi
        for tau in (numpy_tau, compiled_tau, full):
            worst = max(worst, np.abs(tau - ref).max() / scale)
    assert worst <= RELATIVE
    return worst


@requires_drake_models
@pytest.mark.parametrize("name", sorted(DRAKE_ARMS))
def test_regressor_with_rotor_inertia_is_drakes_dynamics(name, tmp_path):
    plant, instance = _arm_plant(name, tmp_path)
    chain = arm_chain_from_plant(plant, instance)
    # Drake's models declare a rotor inertia and gear ratio on every joint, no damping.
    assert chain.armature_joints == tuple(range(7)) and chain.friction_joints == ()
    expected = [plant.get_joint_actuator(i).default_reflected_inertia() for i in plant.GetJointActuatorIndices()]
    np.testing.assert_array_equal(chain.armature, expected)
    assert chain.armature.min() > 0.2  # iiwa: 3.38 (joints 1-4), 1.16-1.32 (wrist); Panda: 0.21-0.61
    assert chain.parameter_layout.size == 10 * chain.b + 7
    _assert_regressor_is_drake(plant, chain, seed=1)
    # Without the armature columns the true parameters do not give Drake's torque.
    bodies_only = arm_chain_from_plant(plant, instance, armature="none")
    assert bodies_only.parameter_layout.size == 10 * chain.b
    ctx = plant.CreateDefaultContext()
    q, u, v, a = next(_states(7, 2))
    ref = drake_dynamics(plant, ctx, q, u, v, a)
    missing = ArmSet([bodies_only]).kinematics(q, u).inverse_dynamics(v, a, true_parameters(bodies_only))
    np.testing.assert_allclose(missing + chain.armature * a, ref, rtol=0, atol=RELATIVE * np.abs(ref).max())
    assert np.abs(missing - ref).max() > 0.05 * np.abs(ref).max()  # here 8 % (Panda), 25 % (iiwa) of the torque


@requires_drake_models
@pytest.mark.parametrize("name", sorted(DRAKE_ARMS))
def test_autodiff_regressor_covers_the_armature_columns(name, tmp_path):
    plant, instance = _arm_plant(name, tmp_path)
    chain = arm_chain_from_plant(plant, instance)
    arms = ArmSet([chain])
    ctx = plant.CreateDefaultContext()
    seed = true_parameters(chain)
    seed[np.flatnonzero(chain.parameter_layout.kinds() == 0)] += 0.5  # Panda's link 8 is massless
    for q, u, v, a in _states(7, 3, count=5):
        Yad = autodiff_regressor(plant, ctx, q, u, v, a, parameters=seed)
        Y = arms.kinematics(q, u).regressor(v, a)
        assert Y.shape == Yad.shape == (7, 10 * chain.b + 7)
        assert np.abs(Y - Yad).max() <= 1e-10 * np.abs(Yad).max()
        np.testing.assert_array_equal(Y[:, 10 * chain.b:], np.diag(a))  # the columns a_j e_j


@pytest.mark.parametrize("name", sorted(JOINT_TERM_VARIANTS))
def test_friction_and_armature_columns_are_drakes_damping_and_rotor_inertia(name, tmp_path):
    """Revolute (iiwa) and prismatic (gantry) joints with damping and rotor inertias on some joints."""
    plant, instance = _arm_plant(name, tmp_path)
    chain = arm_chain_from_plant(plant, instance)
    _, damping, rotor = JOINT_TERM_VARIANTS[name]
    assert [chain.position_names[j] for j in chain.friction_joints] == sorted(damping)
    assert [chain.position_names[j] for j in chain.armature_joints] == sorted(rotor)
    np.testing.assert_allclose(chain.friction[list(chain.friction_joints)], [damping[j] for j in sorted(damping)])
    np.testing.assert_allclose(chain.armature[list(chain.armature_joints)],
                               [rotor[j][0] * rotor[j][1] ** 2 for j in sorted(rotor)])
    _assert_regressor_is_drake(plant, chain, seed=4)
    arms = ArmSet([chain])
    ctx = plant.CreateDefaultContext()
    b = chain.b
    for q, u, v, a in _states(7, 5, count=5):
        Yad = autodiff_regressor(plant, ctx, q, u, v, a)
        Y = arms.kinematics(q, u).regressor(v, a)
        assert np.abs(Y - Yad).max() <= 1e-10 * np.abs(Yad).max()
        n_a = len(chain.armature_joints)
        np.testing.assert_array_equal(Y[list(chain.friction_joints), 10 * b + n_a + np.arange(len(damping))],
                                      v[list(chain.friction_joints)])  # the columns v_j e_j
        # drake_dynamics' damping term is Drake's own damping torque when v = q̇: with
        # v = q̇, D a + c(q, q̇) − τ_g + B q̇ is Drake's inverse dynamics with its force elements.
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, u)
        forces = MultibodyForces(plant)
        plant.CalcForceElementsContribution(ctx, forces)
        inverse = plant.CalcInverseDynamics(ctx, a, forces)
        ours = drake_dynamics(plant, ctx, q, u, u, a)
        np.testing.assert_allclose(ours, inverse, rtol=0, atol=1e-12 * np.abs(inverse).max())
        assert np.abs(forces.generalized_forces()).max() > 0.1  # the damping is there


def test_joint_rules_and_the_parameter_layout(tmp_path):
    plant, instance = _arm_plant("iiwa14_terms", tmp_path)
    auto = arm_chain_from_plant(plant, instance)
    every = arm_chain_from_plant(plant, instance, armature="all", friction="all")
    none = arm_chain_from_plant(plant, instance, armature="none", friction="none")
    assert (auto.armature_joints, auto.friction_joints) == ((1, 2), (0, 1, 5))
    assert every.armature_joints == every.friction_joints == tuple(range(7))
    assert none.parameter_layout.size == 80 and not none.parameter_layout.has_joint_terms
    np.testing.assert_array_equal(true_parameters(none), none.inertia.reshape(-1))
    pi = true_parameters(every)
    parts = every.parameter_layout.split(pi)
    np.testing.assert_array_equal(parts["bodies"], every.inertia)
    np.testing.assert_array_equal(parts["armature"], every.armature)
    np.testing.assert_array_equal(parts["friction"], [0.7, 1.3, 0, 0, 0, 0.2, 0])
    labels = auto.parameter_layout.labels()
    assert labels[:2] == ("iiwa_link_1.m", "iiwa_link_1.hx") and labels[80:] == (
        "iiwa_joint_2.armature", "iiwa_joint_3.armature", "iiwa_joint_1.friction", "iiwa_joint_2.friction",
        "iiwa_joint_6.friction")
    assert ARM_PARAMETERS.slices(**auto.parameter_layout.dimensions)["friction"] == slice(82, 85)
    # The shipped iiwa14 declares neither: "auto" leaves P_r as it was (10 per body).
    shipped, mi = _arm_plant("iiwa14", tmp_path)
    chain = arm_chain_from_plant(shipped, mi)
    assert chain.armature_joints == chain.friction_joints == () and chain.parameter_layout.size == 80
    with pytest.raises(ValueError, match="armature must be one of auto, all, none; got 'some'"):
        arm_chain_from_plant(plant, instance, armature="some")
    with pytest.raises(ValueError, match="friction_joints must be increasing joint indices in \\[0, 7\\)"):
        ArmParameterLayout(chain.body_names, chain.position_names, (), (3, 1))
    with pytest.raises(ValueError, match="armature must be 7 finite values"):
        dataclasses.replace(chain, armature=np.ones(6))
    with pytest.raises(ValueError, match="must have 85 entries \\(10 per body for 8 bodies, 2 armatures, 3 frictions"):
        auto.parameter_layout.split(np.zeros(80))
    assert modelled_joints("auto", [0.0, 2.0, 0.0, 1.0]) == (1, 3)
    with pytest.raises(ValueError, match="model_friction must be one of auto, all, none; got 'yes'"):
        AdaptiveCooperativeController([shipped], [RigidTransform()], np.zeros(80), np.zeros(7), None,
                                      model_friction="yes")


def test_arms_with_and_without_joint_terms_in_one_set(tmp_path):
    """Different parameter counts per arm: each arm's block where its layout says, and the
    compiled products equal the numpy ones and the full regressor."""
    chains = []
    for name in ("iiwa14_terms", "iiwa14", "gantry7_terms"):
        plant, instance = _arm_plant(name, tmp_path)
        chains.append(arm_chain_from_plant(plant, instance))
    arms = ArmSet(chains)
    sizes = [c.parameter_layout.size for c in chains]
    assert sizes == [85, 80, 10 * chains[2].b + 4] and arms.n_params == sum(sizes)
    assert [sl.stop - sl.start for sl in arms.param_slices] == sizes
    fast = CompiledArmSet(arms)
    rng = np.random.default_rng(8)
    for _ in range(10):
        q, qdot, v, a, s = rng.normal(size=(5, arms.n))
        P = rng.normal(size=arms.n_params)
        st = arms.kinematics(q, qdot)
        Y = st.regressor(v, a)
        tau_ref, yts_ref = st.dynamics_products(v, a, P, s)
        tau, yts = fast.dynamics_products(q, qdot, v, a, P, s)
        np.testing.assert_allclose(tau_ref, Y @ P, rtol=0, atol=1e-12 * np.abs(Y @ P).max())
        np.testing.assert_allclose(yts_ref, Y.T @ s, rtol=0, atol=1e-12 * np.abs(Y.T @ s).max())
        np.testing.assert_allclose(tau, tau_ref, rtol=0, atol=1e-11 * np.abs(tau_ref).max())
        np.testing.assert_allclose(yts, yts_ref, rtol=0, atol=1e-11 * np.abs(yts_ref).max())
        for i, (rows, cols) in enumerate(zip(arms.dof_slices, arms.param_slices)):
            single = ArmSet([chains[i]]).kinematics(q[rows], qdot[rows]).regressor(v[rows], a[rows])
            np.testing.assert_allclose(Y[rows, cols], single, rtol=0, atol=1e-12 * np.abs(single).max())
            assert not np.any(np.delete(Y[rows], np.arange(cols.start, cols.stop), axis=1))


def test_adaptation_gains_and_initial_estimates_follow_the_layout(tmp_path):
    plant, instance = _arm_plant("iiwa14_terms", tmp_path)
    chain = arm_chain_from_plant(plant, instance)
    layout = chain.parameter_layout
    base = dict(dofs=[7], grasp_offsets_load=np.zeros((1, 3)), nominal_q=np.zeros(7))
    five = make_gains(_config(robot_adaptation=[0.5, 0.05, 0.005, 0.02, 0.3]), parameter_layouts=[layout],
                      **base)
    diagonal = np.diag(five.adaptation_r)
    assert diagonal.shape == (85,)
    np.testing.assert_array_equal(diagonal[:10], [0.5, 0.05, 0.05, 0.05] + [0.005] * 6)
    np.testing.assert_array_equal(diagonal[80:], [0.02, 0.02, 0.3, 0.3, 0.3])
    three = make_gains(_config(), parameter_layouts=[layout], **base)
    np.testing.assert_array_equal(np.diag(three.adaptation_r)[80:], [0.005] * 5)  # the inertia value
    # Bodies only: the same Γ_r⁻¹ from the body count as from the layout.
    bodies_only = arm_chain_from_plant(plant, instance, armature="none", friction="none").parameter_layout
    np.testing.assert_array_equal(make_gains(_config(), bodies=[8], **base).adaptation_r,
                                  make_gains(_config(), parameter_layouts=[bodies_only], **base).adaptation_r)
    for config, match in [
        (_config(robot_adaptation=[0.5, 0.05, 0.005, 0.1]), "robot_adaptation: 3 values .* or 5 .*got 4"),
        (_config(robot_adaptation=[0.5, 0.05, 0.005, -0.1, 0.0]),
         r"controller\.robot_adaptation \(adaptation_r\) must be positive semi-definite.*-0\.1"),
        (_config(model_friction="yes"), "controller.model_friction must be one of auto, all, none; got 'yes'"),
    ]:
        with pytest.raises(GainError, match=match):
            config.joint_term_rules()
            make_gains(config, parameter_layouts=[layout], **base)
    with pytest.raises(GainError, match="bodies \\[7\\] disagree"):
        make_gains(_config(), bodies=[7], parameter_layouts=[layout], **base)
    with pytest.raises(GainError, match="arms of \\[7\\] joints, the gains are for \\[6\\]"):
        make_gains(_config(), parameter_layouts=[layout], **{**base, "dofs": [6]})
    # Initial estimates: body j and the j-th armature / friction joint scaled by 1 ± arm_error.
    pi = true_parameters(chain)
    estimate = InitialEstimateConfig(arm_error=0.3).robot_parameters([pi], [layout])
    parts = layout.split(estimate)
    np.testing.assert_allclose(parts["bodies"], chain.inertia * np.where(np.arange(8) % 2, 0.7, 1.3)[:, None])
    np.testing.assert_allclose(parts["armature"], layout.split(pi)["armature"] * [1.3, 0.7])
    np.testing.assert_allclose(parts["friction"], [0.7 * 1.3, 1.3 * 0.7, 0.2 * 1.3])
    np.testing.assert_array_equal(InitialEstimateConfig().robot_parameters([chain.inertia.reshape(-1)]),
                                  InitialEstimateConfig().robot_parameters([chain.inertia.reshape(-1)],
                                                                           [bodies_only]))


def _controller_arms(tmp_path):
    """Drake's iiwa (rotor inertias), the project's iiwa14 (neither) and the gantry variant with
    damping and rotor inertias: one arm set with different parameter counts per arm."""
    poses = [RigidTransform(RollPitchYaw(0.0, 0.0, 0.3), [-0.7, 0.0, 0.0]),
             RigidTransform(RollPitchYaw(0.0, 0.0, 2.9), [0.7, 0.1, 0.0]),
             RigidTransform(RollPitchYaw(0.0, 0.0, 1.5), [0.0, -1.2, -0.6])]
    return [_arm_plant(name, tmp_path, X)[0] for name, X in zip(("drake_iiwa", "iiwa14", "gantry7_terms"), poses)]


@requires_drake_models
@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_controller_with_true_parameters_gives_drakes_inverse_dynamics(backend, tmp_path):
    """With P̂_r = P_r, P̂_o = 0, no internal force and q̇ = v_r (so s = 0 and ẋ = v_o), the
    torque (44) is Y_r(q, q̇, v_r, a_r) P_r = D a_r + C(q, q̇) q̇ + G_r + B q̇: Drake's
    inverse dynamics of each arm plant with its force elements (gravity, damping),
    reflected rotor inertias included."""
    plants = _controller_arms(tmp_path)
    chains = [arm_chain_of(p) for p in plants]
    assert [len(c.armature_joints) for c in chains] == [7, 0, 2]
    assert [len(c.friction_joints) for c in chains] == [0, 0, 2]
    X_LT = [RigidTransform(RollPitchYaw(0.0, 1.57, 0.0), [-0.15, 0.0, 0.0]),
            RigidTransform(RollPitchYaw(0.0, 1.57, 3.14), [0.15, 0.0, 0.0]),
            RigidTransform(RollPitchYaw(1.57, 0.0, 0.0), [0.0, -0.1, 0.0])]
    dofs = [c.n for c in chains]
    n = sum(dofs)
    rng = np.random.default_rng(21)
    q = rng.uniform(-1.0, 1.0, n)
    gains = make_gains(_config(), dofs=dofs, parameter_layouts=[c.parameter_layout for c in chains],
                       grasp_offsets_load=np.array([X.translation() for X in X_LT]), nominal_q=q + 0.1)
    P_r = np.concatenate([true_parameters(c) for c in chains])
    P_o, int_e_f = np.zeros(7), np.zeros(18)
    # The controller accepts only a physically valid P̂_o(0); P̂_o = 0 (no load term) is set in its state below.
    P_o_valid = load_parameters(1.0, np.diag([0.01, 0.02, 0.03]))
    ctl = AdaptiveCooperativeController(plants, X_LT, P_r, P_o_valid, gains, engine=law_engines()[backend])
    assert ctl.robot_parameter_count() == P_r.size == 10 * sum(c.b for c in chains) + 11
    np.testing.assert_array_equal(ctl.true_robot_parameters(), P_r)
    assert ctl.robot_parameter_labels(["a", "b", "c"])[10 * chains[0].b] == "a/iiwa_joint_1.armature"
    desired = np.concatenate((rng.normal(0, 0.3, 3), rng.normal(size=4), rng.normal(0, 0.3, 12)))
    desired[3:7] /= np.linalg.norm(desired[3:7])
    t = 0.4
    v_r = ctl.law.evaluate(ctl.law.measure(q, np.zeros(n)), t, desired, P_r, P_o, int_e_f).v_r.copy()  # no q̇ in v_r
    context = ctl.CreateDefaultContext()
    context.SetTime(t)
    context.SetContinuousState(np.concatenate((P_r, P_o, int_e_f)))
    ctl.get_arm_state_input_port().FixValue(context, np.concatenate((q, v_r)))
    ctl.get_desired_load_state_input_port().FixValue(context, desired)
    ctl.get_measured_wrenches_input_port().FixValue(context, np.zeros(18))
    tau = ctl.get_actuation_output_port().Eval(context)
    out = ctl.law.evaluate(ctl.law.measure(q, v_r), t, desired, P_r, P_o, int_e_f)
    np.testing.assert_array_equal(out.tau, tau)
    assert np.abs(out.s_r).max() <= 1e-12 * np.abs(v_r).max() and np.abs(out.s_o).max() <= 1e-12 * np.abs(v_r).max()
    reference = []
    for plant, rows in zip(plants, np.split(np.arange(n), np.cumsum(dofs)[:-1])):
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, q[rows])
        plant.SetVelocities(ctx, v_r[rows])
        forces = MultibodyForces(plant)
        plant.CalcForceElementsContribution(ctx, forces)
        reference.append(plant.CalcInverseDynamics(ctx, out.a_r[rows], forces))
    reference = np.concatenate(reference)
    assert np.abs(tau - reference).max() <= RELATIVE * np.abs(reference).max()
    # Without the armature and friction parameters the torque misses I_a a_r + B q̇.
    P_r_bodies = np.concatenate([c.inertia.reshape(-1) for c in chains])
    plain = AdaptiveCooperativeController(plants, X_LT, P_r_bodies, P_o_valid,
                                          make_gains(_config(), dofs=dofs, bodies=[c.b for c in chains],
                                                     grasp_offsets_load=np.array([X.translation() for X in X_LT]),
                                                     nominal_q=q + 0.1),
                                          engine=law_engines()[backend], model_armature="none", model_friction="none")
    plain_context = plain.CreateDefaultContext()
    plain_context.SetTime(t)
    plain_context.SetContinuousState(np.concatenate((P_r_bodies, P_o, int_e_f)))
    for port, value in ((plain.get_arm_state_input_port(), np.concatenate((q, v_r))),
                        (plain.get_desired_load_state_input_port(), desired),
                        (plain.get_measured_wrenches_input_port(), np.zeros(18))):
        port.FixValue(plain_context, value)
    plain_tau = plain.get_actuation_output_port().Eval(plain_context)
    assert np.abs(plain_tau - reference).max() > 1e-3 * np.abs(reference).max()


def test_closed_loop_with_armature_and_friction_on_every_joint(box_scenario):
    """model_armature / model_friction = all on the shipped iiwa14 (which declares neither):
    7 + 7 more parameters per arm, zero to start with, adapted by (46), logged with labels."""
    from coop_drake import build_simulation, run_simulation

    config = dataclasses.replace(box_scenario.controller, model_armature="all", model_friction="all")
    sim = build_simulation(box_scenario, controller_config=config)
    s_r = sim.controller.robot_parameter_count()
    assert s_r == 2 * (80 + 14) == sim.true_robot_parameters.size
    log = run_simulation(sim, duration=0.05)
    assert log.status == "completed"
    P = log["parameter_estimates"]
    assert P.values.shape[1] == s_r + 7
    assert P.labels[80:82] == ["P_r/left/iiwa_joint_1.armature", "P_r/left/iiwa_joint_2.armature"]
    assert P.labels[s_r:s_r + 2] == ["P_o/m", "P_o/Ixx"]
    armature = P.values[:, 80:87]
    assert np.all(armature[0] == 0.0) and np.abs(armature[-1]).max() > 0.0  # adapted from zero
    with pytest.raises(GainError, match="controller.model_armature must be one of"):
        build_simulation(box_scenario, controller_config=dataclasses.replace(config, model_armature="every"))
