"""Fault systems (sensor noise held per step), FaultConfig, fault insertion, torque saturation."""

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from coop_drake.app.simulation import build_simulation, payload_change_action, run_simulation
from coop_drake.config.fault_config import FaultConfig, FaultConfigError
from coop_drake.config.model_files import model_path
from coop_drake.config.scenario import load_scenario
from coop_drake.systems.faults import JointVelocityNoise, WrenchSensorFault, perturbed_grasp_poses

H = 1e-3


def _fault_diagram(system, input_port, u):
    """``system`` fed with the constant ``u`` on ``input_port`` (one of its ports)."""
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantVectorSource(u))
    sys = builder.AddSystem(system)
    builder.Connect(src.get_output_port(), input_port)
    return builder.Build(), sys


def test_wrench_fault_is_held_over_the_step_and_reproducible():
    u = np.arange(12.0)
    fault = WrenchSensorFault(2, 1.0, 0.1, [2, 0, -2, 0.1, 0, 0], arms=[0], period=H, seed=7)
    diagram, sys = _fault_diagram(fault, fault.get_measured_wrenches_input_port(), u)
    sim = Simulator(diagram)
    ctx = sys.GetMyContextFromRoot(sim.get_context())
    samples = []
    for j in range(1, 401):
        sim.AdvanceTo(j * H + 0.3 * H)  # mid-step: the update at j·H has happened
        y1 = sys.get_measured_wrenches_output_port().Eval(ctx).copy()
        y2 = sys.get_measured_wrenches_output_port().Eval(ctx).copy()  # a second evaluation in the same step
        np.testing.assert_array_equal(y1, y2)
        sim.AdvanceTo(j * H + 0.9 * H)  # still inside the step: same held sample
        np.testing.assert_array_equal(sys.get_measured_wrenches_output_port().Eval(ctx), y1)
        samples.append(y1 - u)
    d = np.array(samples)
    np.testing.assert_array_equal(d[:, 6:], 0.0)  # arm 1 is not faulty
    assert np.all(np.abs(np.diff(d[:, 0])) > 0)  # a new sample every step
    # mean = bias within 4 standard errors (400 samples: std / 20)
    assert np.all(np.abs(d[:, :6].mean(axis=0) - [2, 0, -2, 0.1, 0, 0]) < 4 * np.array([1, 1, 1, .1, .1, .1]) / 20)
    np.testing.assert_allclose(d[:, :6].std(axis=0), [1, 1, 1, 0.1, 0.1, 0.1], rtol=0.15)
    # the same seed gives the same noise, another seed another one
    fault2 = WrenchSensorFault(2, 1.0, 0.1, [2, 0, -2, 0.1, 0, 0], arms=[0], period=H, seed=7)
    diagram2, sys2 = _fault_diagram(fault2, fault2.get_measured_wrenches_input_port(), u)
    sim2 = Simulator(diagram2)
    sim2.AdvanceTo(400 * H + 0.3 * H)
    y_last = sys2.get_measured_wrenches_output_port().Eval(sys2.GetMyContextFromRoot(sim2.get_context()))
    np.testing.assert_array_equal(y_last - u, d[-1])
    with pytest.raises(ValueError, match="out of range"):
        WrenchSensorFault(2, 1.0, 0.1, arms=[2], period=H)


def test_joint_velocity_noise_only_on_qdot():
    n = 4
    u = np.arange(2.0 * n)
    noise = JointVelocityNoise(n, 0.05, period=H, seed=1)
    diagram, sys = _fault_diagram(noise, noise.get_arm_state_input_port(), u)
    sim = Simulator(diagram)
    ctx = sys.GetMyContextFromRoot(sim.get_context())
    sim.AdvanceTo(2.5 * H)
    y = sys.get_arm_state_output_port().Eval(ctx)
    np.testing.assert_array_equal(y[:n], u[:n])
    assert np.all(y[n:] != u[n:]) and np.all(np.abs(y[n:] - u[n:]) < 0.5)


def test_fault_config_yaml_and_validation():
    cfg = yaml_load_typed(schema=FaultConfig,
                          data="wrench_noise_std: [1.0, 0.1]\nfaulty_arms: [1]\ngrasp_offset_error: 0.2\n")
    assert cfg.wrench_noise_std == [1.0, 0.1] and cfg.faulty_arms == [1] and cfg.validate(2) is cfg
    assert cfg.has_wrench_fault and not cfg.has_payload_change and cfg.arms(2) == [1]
    for bad, match in [
        (dict(wrench_noise_std=[1.0]), "wrench_noise_std"),
        (dict(wrench_noise_std=[-1.0, 0.0]), "wrench_noise_std"),
        (dict(wrench_bias=[0.0] * 5), "wrench_bias"),
        (dict(faulty_arms=[3]), "faulty_arms"),
        (dict(joint_velocity_noise_std=-0.1), "joint_velocity_noise_std"),
        (dict(grasp_offset_error=-1.0), "grasp_offset_error"),
        (dict(payload_mass_factor=0.0), "payload_mass_factor"),
    ]:
        with pytest.raises(FaultConfigError, match=match):
            FaultConfig(**bad).validate(2)


def test_scenario_faults_section(tmp_path):
    from coop_drake.config.model_files import scenario_path
    from coop_drake.config.scenario import ScenarioError

    text = open(scenario_path("two_iiwa_box")).read()
    p = tmp_path / "f.yaml"
    p.write_text(text + "faults: {joint_velocity_noise_std: 0.01, seed: 4}\n")
    s = load_scenario(p)
    assert s.faults.joint_velocity_noise_std == 0.01 and s.faults.seed == 4
    assert load_scenario("two_iiwa_box").faults is None
    p.write_text(text + "faults: {joint_velocity_noise: 0.01}\n")
    with pytest.raises(ScenarioError, match="unknown key 'joint_velocity_noise' in faults"):
        load_scenario(p)
    p.write_text(text + "faults: {faulty_arms: [5]}\n")
    with pytest.raises(ScenarioError, match="faulty_arms"):
        load_scenario(p)


@pytest.fixture(scope="module")
def box():
    return load_scenario("two_iiwa_box")


def _names(sim):
    return sorted(s.get_name() for s in sim.diagram.GetSystems())


def test_fault_insertion_and_none_is_todays_diagram(box):
    plain = build_simulation(box)
    assert "wrench_sensor_fault" not in _names(plain) and "joint_velocity_noise" not in _names(plain)
    assert "true_wrenches" not in plain.loggers
    faulty = build_simulation(box, faults=FaultConfig(wrench_noise_std=[1.0, 0.1], faulty_arms=[0],
                                                      joint_velocity_noise_std=0.01, grasp_offset_error=0.2))
    extra = set(_names(faulty)) - set(_names(plain))
    assert {"wrench_sensor_fault", "joint_velocity_noise"} <= extra
    assert {"true_wrenches", "true_internal_force_error", "measured_arm_state"} <= set(faulty.loggers)
    # the controller is told r_i x 1.2; the plant keeps the true grasps
    r_true = np.array([X.translation() for X in faulty.handle.X_LoadTool])
    np.testing.assert_allclose(r_true, [[-0.15, 0, 0], [0.15, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(faulty.controller.grasp_offsets_load, 1.2 * r_true, atol=1e-12)
    X = perturbed_grasp_poses(faulty.handle.X_LoadTool, -0.5)
    np.testing.assert_allclose(X[1].rotation().matrix(), faulty.handle.X_LoadTool[1].rotation().matrix())
    # the measured wrenches differ from the true ones on arm 0 only
    sim = faulty.create_simulator()
    sim.AdvanceTo(0.005)
    root = sim.get_context()
    wf = faulty.fault_systems["wrench_sensor_fault"]
    c = wf.GetMyContextFromRoot(root)
    d = wf.get_measured_wrenches_output_port().Eval(c) - wf.get_measured_wrenches_input_port().Eval(c)
    assert np.all(d[:6] != 0) and np.all(d[6:] == 0)


def test_payload_change_action_scales_the_load(box):
    sim = build_simulation(box, faults=FaultConfig(payload_change_time=0.05, payload_mass_factor=1.5))
    simulator = sim.create_simulator()
    log = run_simulation(sim, 0.1, simulator=simulator)
    assert log.status == "completed"
    assert len(log.events) == 1 and "t = 0.0500 s: payload mass x1.5 (5 kg -> 7.5 kg)" == log.events[0]
    pc = sim.handle.plant.GetMyContextFromRoot(simulator.get_context())
    M = sim.handle.load_body.CalcSpatialInertiaInBodyFrame(pc)
    assert M.get_mass() == pytest.approx(7.5)
    np.testing.assert_allclose(M.CalcRotationalInertia().get_moments(),
                               1.5 * np.array([0.026041667, 0.046875, 0.054166667]), rtol=1e-9)
    with pytest.raises(ValueError, match="factor"):
        payload_change_action(-1.0)


def test_plant_clamps_torque_at_the_effort_limit():
    """The SAP plant enforces the SDF <effort>: commanding 100 or 1000 N·m on a 40 N·m joint
    gives exactly the motion of 40 N·m, and the net actuation reports 40."""
    results = []
    for tau6 in (40.0, 100.0, 1000.0):
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=H, discrete_contact_approximation="sap"), builder)
        Parser(plant).AddModels(model_path("iiwa14.sdf"))
        plant.WeldFrames(plant.world_frame(), plant.GetBodyByName("iiwa_link_0").body_frame())
        plant.Finalize()
        diagram = builder.Build()
        sim = Simulator(diagram)
        pc = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
        u = np.zeros(7)
        u[5] = tau6
        plant.get_actuation_input_port().FixValue(pc, u)
        sim.AdvanceTo(5 * H)
        results.append((plant.get_net_actuation_output_port().Eval(pc).copy(), plant.GetVelocities(pc).copy()))
    for net, v in results:
        assert net[5] == pytest.approx(40.0)
        np.testing.assert_allclose(v, results[0][1], rtol=1e-12, atol=1e-12)


def test_summary_reports_saturation(box, tmp_path):
    from coop_drake.app.output.reporting import summarize
    from coop_drake.app.robustness import scenario_with_effort_limit

    sc = scenario_with_effort_limit(box, 0, "iiwa_joint_6", 2.5, tmp_path)
    sim = build_simulation(sc)
    assert sim.effort_limits[5] == 2.5 and sim.effort_limits[12] == 40.0
    log = run_simulation(sim, 0.2)
    s = summarize(log)
    assert log.status == "completed"
    assert s["torque_saturation_fraction"] > 0.5
    assert s["torque_saturation_fraction_per_joint"][5] > 0.5
    assert max(s["torque_saturation_fraction_per_joint"][:5] + s["torque_saturation_fraction_per_joint"][6:]) == 0.0
    assert np.abs(log["actuation"].values[:, 5]).max() >= 2.5  # the command exceeds the limit; the plant clamps
