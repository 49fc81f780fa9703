"""Wrist wrench sensing: F_e from the reaction forces, physics checks."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from coop_drake.grasp import decompose_wrenches, grasp_matrix
from coop_drake.initial_configuration import set_initial_configuration
from coop_drake.scenario import load_scenario
from conftest import build_held_diagram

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
    F_e = sensor.get_output_port().Eval(sensor.GetMyContextFromRoot(ctx))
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

    from coop_drake.cooperative_plant import AddCooperativePlant
    from coop_drake.wrist_sensor import AddWristWrenchSensor, WristWrenchSensor

    builder = DiagramBuilder()
    h = AddCooperativePlant(builder, box_scenario)
    sensor = AddWristWrenchSensor(builder, h)
    assert sensor.get_output_port().get_name() == "measured_wrenches"
    assert sensor.get_output_port().size() == 12
    names = [sensor.get_input_port(i).get_name() for i in range(sensor.num_input_ports())]
    assert names[:3] == ["reaction_forces", "body_poses", "body_spatial_accelerations"]
    with pytest.raises(ValueError, match="gravity must have 3 entries"):
        WristWrenchSensor(h, gravity=[0, 0])
