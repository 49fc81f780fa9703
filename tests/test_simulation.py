"""The wired diagram, the internal-force estimator, the CLI main job and stopped runs."""

import json
import re

import numpy as np
import pytest

from coop_drake.app.cli import main
from coop_drake.app.simulation import build_simulation, run_simulation
from coop_drake.config.scenario import load_scenario
from coop_drake.config.trajectory_config import TrajectoryConfig, TrajectoryConfigError
from coop_drake.errors import CoopDrakeError, RunStopped
from coop_drake.geometry.grasp import grasp_matrix
from coop_drake.geometry.rotation import rotation_exp, rotation_matrix_to_quaternion
from coop_drake.systems.internal_force import InternalForceEstimator


def test_internal_force_estimator_splits_wrenches():
    rng = np.random.default_rng(3)
    r = rng.normal(0, 0.3, (3, 3))
    F_Id = np.zeros((3, 6))
    est = InternalForceEstimator(r, F_Id)
    c = est.CreateDefaultContext()
    R = rotation_exp(np.array([0.3, -0.2, 0.5]))
    F_e = rng.normal(0, 10, 18)
    est.get_measured_wrenches_input_port().FixValue(c, F_e)
    est.get_load_state_input_port().FixValue(c, np.concatenate((rotation_matrix_to_quaternion(R), [0.1, 0.2, 0.3],
                                                                np.zeros(6))))
    F_I = est.get_internal_force_output_port().Eval(c)
    F_o = est.get_object_wrench_output_port().Eval(c)
    G = grasp_matrix(r @ R.T)
    np.testing.assert_allclose(G @ F_I, 0, atol=1e-12)  # eq. (16): G F_I = 0
    np.testing.assert_allclose(F_o, G @ F_e, atol=1e-12)  # eq. (13)
    np.testing.assert_allclose(F_e, np.linalg.pinv(G) @ F_o + F_I, atol=1e-10)  # eq. (16)
    np.testing.assert_allclose(est.get_internal_force_error_output_port().Eval(c), F_I, atol=1e-15)
    with pytest.raises(ValueError, match="grasp_offsets_load"):
        InternalForceEstimator(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="6k"):
        InternalForceEstimator(r, np.zeros(5))
    for q, match in (([np.nan, 0, 0, 1], "NaN or Inf"), ([0, 0, 0, 0], "zero norm")):
        est.get_load_state_input_port().FixValue(c, np.concatenate((q, np.zeros(9))))
        with pytest.raises(ValueError, match=f"load_state quaternion .* {match}"):
            est.get_internal_force_output_port().Eval(c)


def test_internal_force_estimator_with_desired_internal_forces():
    """e_f = F_I - F_I,d with F_I,d given in the load frame and rotated with the load; a
    non-unit quaternion is normalised."""
    rng = np.random.default_rng(4)
    r = np.array([[-0.15, 0.0, 0.0], [0.15, 0.0, 0.0]])
    F_Id = np.array([[20.0, 0, 0, 0, 0, 0], [-20.0, 0, 0, 0, 0, 0]])  # a squeeze, in ker G
    est = InternalForceEstimator(r, F_Id)
    c = est.CreateDefaultContext()
    R = rotation_exp(np.array([0.2, 0.4, -0.3]))
    F_e = rng.normal(0, 10, 12)
    est.get_measured_wrenches_input_port().FixValue(c, F_e)
    x = np.concatenate((2.0 * rotation_matrix_to_quaternion(R), [0.1, 0.2, 0.3], np.zeros(6)))
    est.get_load_state_input_port().FixValue(c, x)
    F_I = est.get_internal_force_output_port().Eval(c)
    G = grasp_matrix(r @ R.T)
    np.testing.assert_allclose(F_I, F_e - np.linalg.pinv(G) @ (G @ F_e), atol=1e-12)
    F_Id_world = (F_Id.reshape(2, 2, 3) @ R.T).reshape(-1)
    np.testing.assert_allclose(G @ F_Id_world, 0, atol=1e-12)
    np.testing.assert_allclose(est.get_internal_force_error_output_port().Eval(c), F_I - F_Id_world, atol=1e-12)


def test_trajectory_config_builds_and_rejects():
    R0 = np.eye(3)
    p0 = np.array([0.0, 0.0, 1.0])
    cfg = TrajectoryConfig(kind="point_to_point", start_delay=0.5, displacement=[0.1, 0, 0], rotation_deg=[0, 0, 30],
                           move_time=1.0)
    traj = cfg.build(p0, R0)
    assert cfg.motion_time() == pytest.approx(1.5)
    x = traj.evaluate(5.0)
    np.testing.assert_allclose(x.p, p0 + [0.1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(x.R, rotation_exp(np.radians([0, 0, 30])), atol=1e-12)
    assert np.allclose(traj.evaluate(0.3).p, p0)
    cfg = TrajectoryConfig(kind="periodic", amplitude=0.05, period=2.0, cycles=1.0)
    traj = cfg.build(p0, R0)
    np.testing.assert_allclose(traj.evaluate(2.5).p, p0, atol=1e-12)  # back at the centre, held
    assert np.linalg.norm(traj.evaluate(0.5).p - p0) > 0.01
    for bad, match in [
        (dict(kind="spiral"), "kind"),
        (dict(move_time=0.0), "move_time"),
        (dict(start_delay=-1.0), "start_delay"),
        (dict(displacement=[0.1, 0.2]), "3 values"),
        (dict(kind="periodic", period=0.0), "period"),
        (dict(kind="periodic", shape="square"), "shape"),
    ]:
        with pytest.raises(TrajectoryConfigError, match=match):
            TrajectoryConfig(**bad).build(p0, R0)


@pytest.fixture(scope="module")
def sim():
    return build_simulation(load_scenario("two_iiwa_box"))


def test_diagram_wiring_and_initial_state(sim):
    names = {s.get_name() for s in sim.diagram.GetSystems()}
    assert {"adaptive_cooperative_controller", "internal_force_estimator", "load_trajectory",
            "wrist_wrench_sensor"} <= names
    simulator = sim.create_simulator()
    ctx = simulator.get_context()
    c = sim.controller.GetMyContextFromRoot(ctx)
    # At t = 0 the load sits on its desired pose and the grasps close the chains.
    np.testing.assert_allclose(sim.controller.get_load_pose_error_output_port().Eval(c), 0, atol=1e-9)
    assert sim.controller.get_actuation_output_port().Eval(c).shape == (14,)


def test_every_signal_is_logged_at_the_log_period_with_its_labels(sim):
    """All signals share one sink; each one's rows are exactly its port's values at the samples."""
    simulator = sim.create_simulator()
    log = run_simulation(sim, 0.05, simulator=simulator)
    assert log.status == "completed" and not log.stopped
    assert log.raise_if_stopped() is log
    root = simulator.get_context()
    assert set(log.signals) == set(sim.signal_info) == set(sim.loggers)
    for name, signal in log.signals.items():
        np.testing.assert_allclose(signal.times, np.arange(11) * 0.005, rtol=0, atol=1e-12)
        assert signal.values.shape == (11, len(signal.labels)), name
        assert (signal.unit, signal.labels) == sim.signal_info[name]
    # the last sample (t = 0.05 s) is each port's value in the final context
    sensor = sim.diagram.GetSubsystemByName("wrist_wrench_sensor")
    ports = {"arm_state": sim.diagram.GetSubsystemByName("stacked_arm_state").get_arm_state_output_port(),
             "desired_load_state": sim.trajectory_source.get_desired_load_state_output_port(),
             "measured_wrenches": sensor.get_measured_wrenches_output_port(),
             "actuation": sim.controller.get_actuation_output_port(),
             "parameter_estimates": sim.controller.get_parameter_estimates_output_port(),
             "load_state": sim.handle.plant.get_state_output_port(sim.handle.load_instance)}
    est = sim.diagram.GetSubsystemByName("internal_force_estimator")
    ports.update(internal_force=est.get_internal_force_output_port(), object_wrench=est.get_object_wrench_output_port())
    for name, port in ports.items():
        value = port.Eval(port.get_system().GetMyContextFromRoot(root))
        np.testing.assert_array_equal(log[name].values[-1], value, err_msg=name)


def test_a_diverging_run_stops_with_its_cause_and_keeps_the_log(sim, tmp_path):
    def poison(s, root_context):  # NaN in P̂ at t = 0.2 s makes τ NaN
        c = s.controller.GetMyMutableContextFromRoot(root_context)
        x = c.get_mutable_continuous_state_vector()
        v = x.CopyToVector()
        v[0] = np.nan
        x.SetFromVector(v)

    log = run_simulation(sim, 0.6, actions=[(0.2, poison)])
    assert log.status.startswith("stopped")
    assert "t = 0.2" in log.status
    assert log["load_pose_error"].times[-1] == pytest.approx(0.2, abs=0.011)
    log.save_npz(tmp_path / "log.npz")
    assert np.load(tmp_path / "log.npz")["load_pose_error/values"].shape[0] > 10
    assert log.stopped
    with pytest.raises(RunStopped, match="stopped") as info:  # one of the coop_drake.errors
        log.raise_if_stopped()
    assert isinstance(info.value, CoopDrakeError) and info.value.log is log
    log = run_simulation(sim, 0.3, max_torque=1.0)
    assert log.status.startswith("stopped: torque") and "exceeds the bound 1.0" in log.status
    # The message names the arm and the joint (not an index into all arms' joints).
    assert re.search(r"torque -?\d+\.\d on arm '(left|right)', joint 'iiwa_joint_[1-7]' exceeds",
                     log.status), log.status


def test_an_os_error_of_a_progress_callback_propagates_from_a_run_without_a_stream(sim):
    # An OSError inside the run (here a progress callback's broken pipe) is the streamed
    # log's output error only when there is a stream; without one it reached for the
    # missing stream's folder (AttributeError) and now propagates as raised.
    def progress(t, duration):
        raise BrokenPipeError("progress output closed")

    with pytest.raises(BrokenPipeError, match="progress output closed"):
        run_simulation(sim, 0.1, progress=progress, handle_signals=False)


def test_cli_simulate_writes_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--duration", "0.3", "--output", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["simulated_time_s"] == pytest.approx(0.3)
    for key in ("final_position_error_m", "max_orientation_error_deg", "max_internal_force_error_N",
                "robot_parameter_estimate_norm", "final_null_space_residual", "real_time_factor", "wall_time_s"):
        assert key in summary
    # Joint speeds against the models' velocity limits, per arm and joint by name.
    speeds = summary["joint_speed"]
    assert len(speeds) == 14 and speeds["right/iiwa_joint_4"]["velocity_limit"] == pytest.approx(1.309)
    assert all(0 <= v["ratio"] < 1 for v in speeds.values()) and summary["joints_over_velocity_limit"] == []
    assert summary["max_joint_speed_ratio"] == max(v["ratio"] for v in speeds.values())
    data = np.load(out / "log.npz")
    assert data["actuation/values"].shape == (61, 14)  # t = 0, 0.005, ..., 0.3
    assert str(data["load_pose_error/unit"]) == "m | rad"
    for png in ("tracking_error.png", "parameter_estimates.png", "internal_forces.png", "joint_torques.png"):
        assert (out / png).stat().st_size > 10_000
    assert main(["simulate", "no_such_scenario", "--output", str(out)]) == 1
    assert "no_such_scenario" in capsys.readouterr().err
    assert main(["simulate", "--duration", "-1", "--output", str(out)]) == 1


def test_cli_fault_study(tmp_path):
    out = tmp_path / "faults"
    assert main(["faults", "--duration", "0.2", "--output", str(out)]) == 0
    result = json.loads((out / "fault_study.json").read_text())
    assert result  # one entry per run, compared with the fault-free run
    assert (out / "fault_study.png").stat().st_size > 10_000
    assert main(["faults", "--duration", "0", "--output", str(out)]) == 1


def test_the_stop_times_are_the_chunks_and_the_actions_in_order_each_once():
    """run_simulation's stops (issue 25: a set of every chunk boundary, built before the run,
    took minutes and gigabytes for 1e9 s): lazily merged, in order, without repeats."""
    import itertools

    from coop_drake.app.run_loop import stop_times

    assert list(stop_times(1.0, 0.25, [0.5, 0.1, 1.0, -1.0, 0.1])) == [0.1, 0.25, 0.5, 0.75, 1.0]
    assert list(stop_times(0.3, 1.0)) == [0.3]
    first = list(itertools.islice(stop_times(1e9, 0.001), 3))  # a generator: answers at once
    assert first == [0.001, 0.002, 0.003]
