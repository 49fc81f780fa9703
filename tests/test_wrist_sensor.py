"""Wrist wrench sensing: F_e from the reaction forces, physics checks."""

import numpy as np
import pytest
from conftest import build_held_diagram
from pydrake.systems.analysis import Simulator

from coop_drake.config.scenario import load_scenario
from coop_drake.geometry.grasp import decompose_wrenches, grasp_matrix
from coop_drake.plant.initial_configuration import set_initial_configuration

T_SIM = 1.0


def run(d, t=T_SIM):
    h = d["handle"]
    sim = Simulator(d["diagram"])
    ctx = sim.get_mutable_context()
    pc = h.plant.GetMyMutableContextFromRoot(ctx)
    set_initial_configuration(h, pc, d["config"])
    X0 = h.load_pose(pc)
    sim.AdvanceTo(t)
    sensor = d["sensor"]
    F_e = sensor.get_measured_wrenches_output_port().Eval(sensor.GetMyContextFromRoot(ctx))
    return sim, pc, X0, F_e


def load_mass(h):
    return h.load_body.CalcSpatialInertiaInBodyFrame(h.plant.CreateDefaultContext()).get_mass()


@pytest.mark.parametrize("name", ["two_iiwa_box", "three_iiwa_plate"])
def test_load_held_still_and_weight_measured(name):
    s = load_scenario(name)
    d = build_held_diagram(s)
    h = d["handle"]
    sim, pc, X0, F_e = run(d)
    X1 = h.load_pose(pc)
    assert np.linalg.norm(X1.translation() - X0.translation()) < 5e-6  # metres: micrometres
    assert (X0.rotation().inverse() @ X1.rotation()).ToAngleAxis().angle() < 5e-6
    assert F_e.shape == (6 * h.k,)
    m, g = load_mass(h), np.asarray(s.gravity)
    f_sum = F_e.reshape(h.k, 6)[:, :3].sum(axis=0)
    weight = m * np.linalg.norm(g)
    assert f_sum[2] == pytest.approx(weight, rel=1e-6)
    assert np.abs(f_sum[:2]).max() < 1e-6 * weight
    r = np.array([h.tool_pose(pc, i).translation() - X1.translation() for i in range(h.k)])
    G = grasp_matrix(r)
    F_o = G @ F_e
    assert np.abs(F_o[3:]).max() < 1e-6 * weight * 0.3
    # The arms deliver the commanded distribution F_e = G^+ F_o (unique for 7-joint arms).
    assert F_e == pytest.approx(d["F_e_cmd"], abs=1e-4 * weight)


def test_tool_weight_is_removed():
    """Without compensation the raw sensor reaction would carry the tool's weight too."""
    s = load_scenario("two_iiwa_box")
    d = build_held_diagram(s)
    h = d["handle"]
    sim, pc, X0, F_e = run(d, 0.3)
    raw = h.plant.get_reaction_forces_output_port().Eval(pc)
    m_tool = h.tool_bodies[0].CalcSpatialInertiaInBodyFrame(h.plant.CreateDefaultContext()).get_mass()
    for i in range(h.k):
        F = raw[int(h.sensor_joints[i].index())]
        f_raw_W = h.tool_pose(pc, i).rotation() @ F.translational()
        assert f_raw_W[2] - F_e[6 * i + 2] == pytest.approx(m_tool * 9.81, rel=1e-5)


def test_squeeze_is_internal_force():
    s = load_scenario("two_iiwa_box")
    squeeze = 20.0  # N, each arm pushes towards the other
    F_s = np.zeros(12)
    F_s[0], F_s[6] = squeeze, -squeeze  # left (-x side) pushes +x, right pushes -x
    d0 = build_held_diagram(s)
    G_cmd = d0["G"]
    assert np.abs(G_cmd @ F_s).max() < 1e-12  # F_squeeze is in ker G
    d = build_held_diagram(s, F_squeeze=F_s)
    h = d["handle"]
    sim, pc, X0, F_e = run(d)
    X1 = h.load_pose(pc)
    assert np.linalg.norm(X1.translation() - X0.translation()) < 5e-6
    r = np.array([h.tool_pose(pc, i).translation() - X1.translation() for i in range(h.k)])
    G = grasp_matrix(r)
    F_o, F_I = decompose_wrenches(G, F_e)
    weight = load_mass(h) * 9.81
    # The holding PD reacts to the weld's micrometre compliance, so the realised
    # squeeze differs from the command by ~1e-4 relative.
    assert F_I == pytest.approx(F_s, abs=5e-4 * squeeze)
    assert F_o == pytest.approx(np.array([0, 0, weight, 0, 0, 0]), abs=1e-6 * weight)
    # Same load wrench as without the squeeze.
    _, _, _, F_e0 = run(d0)
    assert G @ F_e == pytest.approx(G @ F_e0, abs=1e-6 * weight)


def test_sensor_ports_and_size_checks(box_scenario):
    from pydrake.systems.framework import DiagramBuilder

    from coop_drake.plant.cooperative_plant import AddCooperativePlant
    from coop_drake.systems.wrist_sensor import AddWristWrenchSensor, WristWrenchSensor

    builder = DiagramBuilder()
    h = AddCooperativePlant(builder, box_scenario)
    sensor = AddWristWrenchSensor(builder, h)
    assert sensor.get_measured_wrenches_output_port().get_name() == "measured_wrenches"
    assert sensor.get_measured_wrenches_output_port().size() == 12
    names = [sensor.get_input_port(i).get_name() for i in range(sensor.num_input_ports())]
    assert names == ["reaction_forces", "body_spatial_accelerations", "plant_state"]
    with pytest.raises(ValueError, match="gravity must have 3 entries"):
        WristWrenchSensor(h, gravity=[0, 0])
    with pytest.raises(ValueError, match=r"plant state has shape \(3,\), expected \(41,\)"):
        sensor.tool_kinematics(np.zeros(3))


def newton_euler_reference(h, pc, g):
    """F_e from Drake's own tool pose, velocity and acceleration (the body list ports), in numpy.

    Newton-Euler on each tool body (module docstring of coop_drake.systems.wrist_sensor): the
    link's reaction on the tool, shifted from Jc to the tool origin, plus the tool's
    weight, minus its momentum rate about the tool origin.
    """
    p = h.plant
    F_all = p.get_reaction_forces_output_port().Eval(pc)
    A_all = p.get_body_spatial_accelerations_output_port().Eval(pc)
    out = []
    for joint, tool in zip(h.sensor_joints, h.tool_bodies):
        X_WT = p.EvalBodyPoseInWorld(pc, tool)
        w = p.EvalBodySpatialVelocityInWorld(pc, tool).rotational()
        A = A_all[int(tool.index())]
        alpha, a_To = A.rotational(), A.translational()
        F = F_all[int(joint.index())]
        X_TJc = joint.frame_on_child().GetFixedPoseInBodyFrame()
        R = X_WT.rotation().matrix()
        R_WJc = R @ X_TJc.rotation().matrix()
        f_link = R_WJc @ F.translational()
        t_link = R_WJc @ F.rotational() + np.cross(R @ X_TJc.translation(), f_link)
        M = tool.CalcSpatialInertiaInBodyFrame(p.CreateDefaultContext())
        m, p_com = M.get_mass(), R @ M.get_com()
        I_cm = R @ M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3() @ R.T
        f_rest = m * np.asarray(g) - m * (a_To + np.cross(alpha, p_com) + np.cross(w, np.cross(w, p_com)))
        t_rest = np.cross(p_com, f_rest) - I_cm @ alpha - np.cross(w, I_cm @ w)
        out.append(np.concatenate((f_link + f_rest, t_link + t_rest)))
    return np.concatenate(out)


@pytest.mark.parametrize("name", ["two_iiwa_box", "three_iiwa_plate"])
def test_sensor_matches_newton_euler_on_drakes_tool_kinematics(name):
    """The sensor's kinematics (tool R_WT, w_WT from the joint chain) and algebra agree to
    rounding with Newton-Euler on Drake's own tool pose, velocity and acceleration, while
    the arms move (joint velocities kicked off the hold, so w, alpha, the reactions and
    the gyroscopic terms are all nonzero)."""
    s = load_scenario(name)
    d = build_held_diagram(s)
    h, sensor = d["handle"], d["sensor"]
    sim = Simulator(d["diagram"])
    ctx = sim.get_mutable_context()
    pc = h.plant.GetMyMutableContextFromRoot(ctx)
    set_initial_configuration(h, pc, d["config"])
    h.set_arm_velocities(pc, 0.3 * np.sin(np.arange(h.n)))
    for t in (0.003, 0.02, 0.1):
        sim.AdvanceTo(t)
        F_e = sensor.get_measured_wrenches_output_port().Eval(sensor.GetMyContextFromRoot(ctx))
        ref = newton_euler_reference(h, pc, s.gravity)
        scale = np.abs(ref).max()
        assert scale > 1.0
        np.testing.assert_allclose(F_e, ref, rtol=0, atol=1e-12 * scale)
        R, w = sensor.tool_kinematics(h.plant.GetPositionsAndVelocities(pc))
        for i, tool in enumerate(h.tool_bodies):
            np.testing.assert_allclose(R[i], h.plant.EvalBodyPoseInWorld(pc, tool).rotation().matrix(), rtol=0,
                                       atol=1e-14)
            w_drake = h.plant.EvalBodySpatialVelocityInWorld(pc, tool).rotational()
            assert np.linalg.norm(w_drake) > 1e-3
            np.testing.assert_allclose(w[i], w_drake, rtol=0, atol=1e-14 * max(1.0, np.linalg.norm(w_drake)))


def test_tool_kinematics_with_prismatic_joints(box_scenario):
    """The joint chain handles prismatic joints (the gantry arm): R_WT and w_WT as Drake's."""
    import dataclasses

    from pydrake.systems.framework import DiagramBuilder

    from coop_drake.config.model_files import model_path
    from coop_drake.plant.cooperative_plant import AddCooperativePlant
    from coop_drake.systems.wrist_sensor import WristWrenchSensor

    try:
        path = model_path("gantry7.sdf")
    except FileNotFoundError:
        pytest.skip("gantry7.sdf not shipped")
    arms = [box_scenario.arms[0], dataclasses.replace(box_scenario.arms[1], model=path, nominal_q=[])]
    h = AddCooperativePlant(DiagramBuilder(), dataclasses.replace(box_scenario, arms=arms))
    sensor = WristWrenchSensor(h)
    p = h.plant
    kinds = {p.get_joint(j).type_name() for j in p.GetJointIndices(h.arm_instances[1])}
    assert "prismatic" in kinds
    ctx = p.CreateDefaultContext()
    rng = np.random.default_rng(7)
    for _ in range(5):
        h.set_arm_positions(ctx, rng.uniform(-0.5, 0.5, h.n))
        h.set_arm_velocities(ctx, rng.normal(0, 1, h.n))
        R, w = sensor.tool_kinematics(p.GetPositionsAndVelocities(ctx))
        for i, tool in enumerate(h.tool_bodies):
            np.testing.assert_allclose(R[i], p.EvalBodyPoseInWorld(ctx, tool).rotation().matrix(), rtol=0, atol=1e-14)
            np.testing.assert_allclose(w[i], p.EvalBodySpatialVelocityInWorld(ctx, tool).rotational(), rtol=0,
                                       atol=1e-13)
