"""Cooperative plant assembly, index maps and the initial configuration."""

import dataclasses
import os

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder

from coop_drake.config.model_files import model_path
from coop_drake.config.scenario import ArmSpec, Pose, ScenarioError, load_scenario
from coop_drake.plant.cooperative_plant import AddCooperativePlant, AddStackedArmPorts, arm_controller_plant
from coop_drake.plant.initial_configuration import (
    UnreachableGraspError,
    grasp_mismatch,
    set_initial_configuration,
    solve_initial_configuration,
)


def build(scenario):
    builder = DiagramBuilder()
    handle = AddCooperativePlant(builder, scenario)
    state, actuation = AddStackedArmPorts(builder, handle)
    return builder, handle, state, actuation


def test_handle_structure(box_scenario):
    _, h, _, _ = build(box_scenario)
    p = h.plant
    assert p.time_step() == pytest.approx(1e-3) and h.k == 2 and h.n == 14 and h.num_joints == [7, 7]
    assert h.arm_names == ["left", "right"]
    assert [p.GetModelInstanceName(m) for m in h.arm_instances] == ["left", "right"]
    assert h.q_slices == [slice(0, 7), slice(7, 14)]
    assert p.num_positions() == 14 + 7 and p.num_velocities() == 14 + 6 and p.num_actuated_dofs() == 14
    assert h.load_body.is_floating_base_body() and h.load_body.name() == "load"
    assert p.num_constraints() == 2
    assert [j.name() for j in h.sensor_joints] == ["wrist_ft_sensor"] * 2
    assert [b.name() for b in h.tool_bodies] == ["tool"] * 2
    for X, arm in zip(h.X_LoadTool, box_scenario.arms):
        assert X.IsExactlyEqualTo(arm.grasp_pose.to_rigid_transform())


def test_state_and_actuation_maps(box_scenario):
    _, h, _, _ = build(box_scenario)
    p = h.plant
    ctx = p.CreateDefaultContext()
    q = np.arange(1, h.n + 1) * 0.01
    v = -np.arange(1, h.n + 1) * 0.1
    h.set_arm_positions(ctx, q)
    h.set_arm_velocities(ctx, v)
    X_WL = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.1, 0.2, 0.9])
    p.SetFreeBodyPose(ctx, h.load_body, X_WL)
    for i, inst in enumerate(h.arm_instances):
        for j in range(7):
            joint = p.GetJointByName(f"iiwa_joint_{j + 1}", inst)
            assert joint.GetOnePosition(ctx) == q[h.q_slices[i]][j]
            assert joint.GetOneVelocity(ctx) == v[h.q_slices[i]][j]
    x = p.GetPositionsAndVelocities(ctx)
    assert np.array_equal(h.arm_state(x), np.concatenate([q, v]))
    assert np.array_equal(h.arm_positions(ctx), q) and np.array_equal(h.arm_velocities(ctx), v)
    qw = p.GetPositions(ctx)[h.load_q_indices]
    assert qw[:4] == pytest.approx(X_WL.rotation().ToQuaternion().wxyz())
    assert qw[4:] == pytest.approx(X_WL.translation())
    u = h.actuation_from_stacked(q)
    for i, inst in enumerate(h.arm_instances):
        for j in range(7):
            joint = p.GetJointByName(f"iiwa_joint_{j + 1}", inst)
            (a,) = [
                p.get_joint_actuator(k)
                for k in p.GetJointActuatorIndices(inst)
                if p.get_joint_actuator(k).joint().index() == joint.index()
            ]
            assert u[a.input_start()] == q[h.q_slices[i]][j]


def test_stacked_systems(box_scenario):
    builder, h, state, actuation = build(box_scenario)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = h.plant.GetMyMutableContextFromRoot(ctx)
    q = np.linspace(-1, 1, h.n)
    h.set_arm_positions(pc, q)
    assert state.get_arm_state_output_port().size() == 2 * h.n and actuation.get_arm_torques_input_port().size() == h.n
    out = state.get_arm_state_output_port().Eval(state.GetMyContextFromRoot(ctx))
    assert np.array_equal(out, np.concatenate([q, np.zeros(h.n)]))
    ac = actuation.GetMyMutableContextFromRoot(ctx)
    actuation.get_arm_torques_input_port().FixValue(ac, q)
    assert np.array_equal(actuation.get_actuation_output_port().Eval(ac), h.actuation_from_stacked(q))


def test_stacked_systems_are_drake_selectors(box_scenario):
    """C++ element copies (no Python callback per step), with the documented port names."""
    from pydrake.systems.primitives import Selector

    _, h, state, actuation = build(box_scenario)
    assert isinstance(state, Selector) and isinstance(actuation, Selector)
    assert state.get_plant_state_input_port().get_name() == "plant_state"
    assert state.get_arm_state_output_port().get_name() == "arm_state"
    assert state.get_plant_state_input_port().size() == h.plant.num_multibody_states()
    assert actuation.get_arm_torques_input_port().get_name() == "arm_torques"
    assert actuation.get_actuation_output_port().get_name() == "actuation"
    assert actuation.get_actuation_output_port().size() == h.plant.num_actuated_dofs()


def test_actuators_outside_the_arms_get_zero(box_scenario, tmp_path):
    """A load model with an actuated joint: the scatterer drives it with 0 (a zero source)."""
    load = tmp_path / "load.sdf"
    load.write_text("""<?xml version="1.0"?>
<sdf version="1.9"><model name="flapped_box">
  <link name="load"><inertial><mass>5.0</mass>
    <inertia><ixx>0.026</ixx><iyy>0.047</iyy><izz>0.054</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial></link>
  <link name="flap"><pose>0 0 0.1 0 0 0</pose><inertial><mass>0.1</mass>
    <inertia><ixx>1e-4</ixx><iyy>1e-4</iyy><izz>1e-4</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial></link>
  <joint name="hinge" type="revolute"><parent>load</parent><child>flap</child>
    <axis><xyz>1 0 0</xyz><limit><lower>-1</lower><upper>1</upper><effort>10</effort></limit></axis></joint>
</model></sdf>
""")
    s = dataclasses.replace(box_scenario, load=dataclasses.replace(box_scenario.load, model=str(load)))
    builder, h, state, actuation = build(s)
    p = h.plant
    assert p.num_actuated_dofs() == h.n + 1
    assert actuation.num_input_ports() == 2
    assert actuation.get_unused_actuation_input_port() is actuation.get_input_port(1)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    ac = actuation.GetMyMutableContextFromRoot(ctx)
    tau = np.linspace(1, 2, h.n)
    actuation.get_arm_torques_input_port().FixValue(ac, tau)
    u = actuation.get_actuation_output_port().Eval(ac)
    (hinge,) = [p.get_joint_actuator(a) for a in p.GetJointActuatorIndices(h.load_instance)]
    assert u[hinge.input_start()] == 0.0
    assert np.array_equal(u, h.actuation_from_stacked(tau))


def test_mismatched_sizes_are_clear(box_scenario):
    _, h, _, _ = build(box_scenario)
    ctx = h.plant.CreateDefaultContext()
    with pytest.raises(ValueError, match=r"stacked arm positions q has shape \(13,\), expected \(14,\)"):
        h.set_arm_positions(ctx, np.zeros(13))
    with pytest.raises(ValueError, match="stacked arm torques"):
        h.actuation_from_stacked(np.zeros(7))
    with pytest.raises(ValueError, match="plant state has shape"):
        h.arm_state(np.zeros(5))
    bad = dataclasses.replace(box_scenario, arms=[dataclasses.replace(box_scenario.arms[0], nominal_q=[0.0] * 6)])
    with pytest.raises(ScenarioError, match="arm 'left': nominal_q has 6 entries but the arm has 7 joints"):
        solve_initial_configuration(bad)


def test_arm_with_five_joints_is_rejected(box_scenario, five_dof_arm):
    arms = [box_scenario.arms[0], ArmSpec(name="stubby", model=five_dof_arm, base_pose=Pose([0.6, 0, 0]))]
    s = dataclasses.replace(box_scenario, arms=arms)
    with pytest.raises(ScenarioError, match="arm 'stubby'.*has 5 joints; at least 6"):
        build(s)


def test_grasp_outside_workspace(box_scenario):
    far = dataclasses.replace(
        box_scenario.load, initial_pose=Pose(xyz=[0.0, 0.0, 3.0])
    )
    s = dataclasses.replace(box_scenario, load=far)
    with pytest.raises(UnreachableGraspError, match="arm 'left': grasp unreachable"):
        solve_initial_configuration(s)


@pytest.mark.parametrize("name", ["two_iiwa_box", "three_iiwa_plate", "four_iiwa_plate"])
def test_closed_chain_after_ik(name):
    s = load_scenario(name)
    builder, h, _, _ = build(s)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = h.plant.GetMyMutableContextFromRoot(ctx)
    config = solve_initial_configuration(s)
    set_initial_configuration(h, pc, config)
    ep, eo = grasp_mismatch(h, pc)
    assert ep.max() < 1e-6 and eo.max() < 1e-6
    assert config.max_position_error < 1e-6 and config.max_orientation_error < 1e-6
    lo, hi = h.plant.GetPositionLowerLimits(), h.plant.GetPositionUpperLimits()
    qp = h.plant.GetPositions(pc)
    assert np.all(qp >= lo) and np.all(qp <= hi)
    assert np.all(h.plant.GetVelocities(pc) == 0)
    # Nearest to the nominal posture: each arm stays close to its nominal_q.
    for i, arm in enumerate(s.arms):
        assert np.linalg.norm(config.q_arms[i] - np.asarray(arm.nominal_q)) < 0.05


def test_controller_plant_matches(box_scenario):
    _, h, _, _ = build(box_scenario)
    ctx = h.plant.CreateDefaultContext()
    q = np.linspace(-0.5, 0.5, h.n)
    h.set_arm_positions(ctx, q)
    for i in range(h.k):
        cp = arm_controller_plant(box_scenario, i)
        assert cp.time_step() == 0.0 and cp.num_positions() == 7 and cp.num_constraints() == 0
        c = cp.CreateDefaultContext()
        cp.SetPositions(c, q[h.q_slices[i]])
        X1 = cp.GetBodyByName("tool").EvalPoseInWorld(c)
        X2 = h.tool_pose(ctx, i)
        assert np.allclose(X1.GetAsMatrix4(), X2.GetAsMatrix4(), atol=1e-14)
    with pytest.raises(IndexError):
        arm_controller_plant(box_scenario, 2)


def test_single_arm_scenario(box_scenario):
    s = dataclasses.replace(box_scenario, arms=box_scenario.arms[:1])
    _, h, _, _ = build(s)
    assert h.k == 1 and h.n == 7 and h.plant.num_constraints() == 1


def test_gantry_arm_if_present(box_scenario):
    try:
        path = model_path("gantry7.sdf")
    except FileNotFoundError:
        pytest.skip("gantry7.sdf not shipped yet")
    arms = [box_scenario.arms[0], dataclasses.replace(box_scenario.arms[1], model=path, nominal_q=[])]
    s = dataclasses.replace(box_scenario, arms=arms)
    _, h, _, _ = build(s)
    assert h.num_joints[1] == arm_controller_plant(s, 1).num_positions() >= 6
    assert os.path.basename(path) == "gantry7.sdf"
