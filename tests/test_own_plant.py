"""The controller on a plant built directly in pydrake: the general wrist sensor, the
stacked arm order (ArmStack), the controller's arm models, the grasp IK, and the
example examples/own_plant.py (run as a script and against build_simulation)."""

import dataclasses
import importlib.util
import math
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from coop_drake import (
    AddStackedArmPorts,
    ArmStack,
    arm_controller_plant,
    arm_controller_plant_from_model,
    arm_controller_plants,
    build_simulation,
    model_path,
    solve_tool_ik,
)
from coop_drake.errors import ConfigurationError, UnreachableGraspError
from coop_drake.plant.cooperative_plant import AddCooperativePlant
from coop_drake.plant.initial_configuration import solve_arm_ik, solve_initial_configuration
from coop_drake.systems.wrist_sensor import AddWristWrenchSensor, WristWrenchSensor

EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "examples" / "own_plant.py"


def user_plant(scenario, builder=None, names=None, time_step=None, approximation="sap", welds=True, finalize=True):
    """The scenario's arms and load assembled directly in pydrake (no CooperativePlant).

    Returns:
        (plant, arm instances, load body).
    """
    builder = DiagramBuilder() if builder is None else builder
    dt = scenario.time_step if time_step is None else time_step
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=dt, discrete_contact_approximation=approximation),
                                 builder)
    parser = Parser(plant)
    parser.SetAutoRenaming(True)
    arms = []
    for i, arm in enumerate(scenario.arms):
        (instance,) = parser.AddModels(scenario.arm_model_path(i))
        plant.RenameModelInstance(instance, names[i] if names else arm.name)
        base = plant.GetBodyByName("iiwa_link_0", instance)
        plant.WeldFrames(plant.world_frame(), base.body_frame(), arm.base_pose.to_rigid_transform())
        arms.append(instance)
    (load_instance,) = parser.AddModels(scenario.load_model_path())
    load = plant.GetBodyByName(scenario.load.body, load_instance)
    plant.mutable_gravity_field().set_gravity_vector(np.asarray(scenario.gravity, dtype=float))
    if welds:
        for instance, arm in zip(arms, scenario.arms):
            plant.AddWeldConstraint(plant.GetBodyByName("tool", instance), RigidTransform(), load,
                                    arm.grasp_pose.to_rigid_transform())
    if finalize:
        plant.Finalize()
    return plant, arms, load


@pytest.fixture(scope="module")
def moving_state(box_scenario):
    """The plant state [q; v] and the plant actuation of the library's closed loop at 0.2 s (mid-move)."""
    sim = build_simulation(box_scenario)
    simulator = sim.create_simulator()
    simulator.AdvanceTo(0.2)
    root = simulator.get_context()
    plant = sim.handle.plant
    pc = plant.GetMyContextFromRoot(root)
    return plant.GetPositionsAndVelocities(pc), plant.get_actuation_input_port().Eval(pc)


def sensor_output(builder, plant, sensor, x, u):
    """F_e of the sensor (wired to plant in builder) at plant state x with the actuation u fixed."""
    root = builder.Build().CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositionsAndVelocities(pc, x)
    plant.get_actuation_input_port().FixValue(pc, u)
    return sensor.get_measured_wrenches_output_port().Eval(sensor.GetMyContextFromRoot(root))


def library_wrenches(scenario, x, u):
    """F_e of the CooperativePlant path."""
    builder = DiagramBuilder()
    handle = AddCooperativePlant(builder, scenario)
    return sensor_output(builder, handle.plant, AddWristWrenchSensor(builder, handle), x, u)


def test_sensor_on_a_pydrake_plant_gives_the_cooperative_plants_wrenches_bit_for_bit(box_scenario, moving_state):
    """Same scenario state (mid-move, arms and load moving), same actuation: the sensor on a plant
    assembled in pydrake gives exactly the F_e of the CooperativePlant path, whichever way the
    sensor joints are named."""
    x, u = moving_state
    F_ref = library_wrenches(box_scenario, x, u)
    assert np.abs(F_ref).max() > 1.0  # the arms carry a 5 kg box
    specs = [
        lambda p, arms: [(a, "wrist_ft_sensor") for a in arms],
        lambda p, arms: [(p.GetModelInstanceName(a), "wrist_ft_sensor") for a in arms],
        lambda p, arms: [p.GetJointByName("wrist_ft_sensor", a) for a in arms],
    ]
    for spec in specs:
        builder = DiagramBuilder()
        plant, arms, _ = user_plant(box_scenario, builder)
        assert plant.num_multibody_states() == x.size
        sensor = AddWristWrenchSensor(builder, plant, spec(plant, arms))
        np.testing.assert_array_equal(sensor_output(builder, plant, sensor, x, u), F_ref)


def test_sensor_with_other_instance_names_and_a_unique_joint_name(box_scenario, moving_state):
    """Instance names play no part in the arithmetic; a joint name unique in the plant is enough."""
    x, u = moving_state
    F_ref = library_wrenches(box_scenario, x, u)
    builder = DiagramBuilder()
    plant, arms, _ = user_plant(box_scenario, builder, names=["arm_a", "arm_b"])
    sensor = AddWristWrenchSensor(builder, plant, [(arms[0], "wrist_ft_sensor"), ("arm_b", "wrist_ft_sensor")])
    np.testing.assert_array_equal(sensor_output(builder, plant, sensor, x, u), F_ref)
    one_arm, _, _ = user_plant(dataclasses.replace(box_scenario, arms=box_scenario.arms[:1]))
    assert WristWrenchSensor(one_arm, ["wrist_ft_sensor"]).get_measured_wrenches_output_port().size() == 6


def test_sensor_errors_name_what_is_wrong(box_scenario):
    plant, arms, load = user_plant(box_scenario)
    with pytest.raises(ConfigurationError, match=r"no joint 'wrist'; its fixed joints are \['left::wrist_ft_sensor', "
                                                 r"'left::world_welds_to_iiwa_link_0', 'right::wrist_ft_sensor'"):
        WristWrenchSensor(plant, ["wrist", "wrist"])
    with pytest.raises(ConfigurationError, match=r"sensor_joints\[1\]: model instance 'right' has no joint 'ft'; "
                                                 r"its fixed joints are \["):
        WristWrenchSensor(plant, [(arms[0], "wrist_ft_sensor"), (arms[1], "ft")])
    with pytest.raises(ConfigurationError, match=r"sensor_joints\[0\] 'left::iiwa_joint_7' is a revolute joint; a "
                                                 r"wrist sensor joint must be a fixed \(weld\) joint"):
        WristWrenchSensor(plant, [(arms[0], "iiwa_joint_7")])
    with pytest.raises(ConfigurationError, match=r"2 joints are named 'wrist_ft_sensor' \(\['left::wrist_ft_sensor', "
                                                 r"'right::wrist_ft_sensor'\]\); name the model instance"):
        WristWrenchSensor(plant, ["wrist_ft_sensor"])
    with pytest.raises(ConfigurationError, match=r"sensor_joints\[1\] is sensor_joints\[0\] again"):
        WristWrenchSensor(plant, [(arms[0], "wrist_ft_sensor"), ("left", "wrist_ft_sensor")])
    with pytest.raises(ConfigurationError, match=r"sensor_joints\[0\]: the plant has no model instance named 'middle'"):
        WristWrenchSensor(plant, [("middle", "wrist_ft_sensor")])
    for bad in ([], None, ("left", "wrist_ft_sensor"), "wrist_ft_sensor"):
        with pytest.raises(ConfigurationError, match="sensor_joints must be a list of the arms' sensor joints"):
            WristWrenchSensor(plant, bad)
    with pytest.raises(ConfigurationError, match=r"sensor_joints\[0\] must be a joint name, a \(model instance, joint "
                                                 r"name\) pair or a joint; got 3"):
        WristWrenchSensor(plant, [3])
    with pytest.raises(ConfigurationError, match=r"sensor_joints\[1\] 'right::world_welds_to_iiwa_link_0' welds "
                                                 r"'iiwa_link_0' to the world; a wrist sensor joint joins an arm's"):
        WristWrenchSensor(plant, [(arms[0], "wrist_ft_sensor"), (arms[1], "world_welds_to_iiwa_link_0")])
    gripper, gripper_arms, _ = user_plant(box_scenario, finalize=False)
    finger = gripper.AddRigidBody("finger", gripper_arms[1], SpatialInertia.SolidBoxWithMass(0.1, 0.02, 0.02, 0.02))
    gripper.WeldFrames(gripper.GetBodyByName("tool", gripper_arms[1]).body_frame(), finger.body_frame())
    gripper.Finalize()
    with pytest.raises(ConfigurationError, match=r"sensor_joints\[1\] 'right::wrist_ft_sensor': its tool body 'tool' "
                                                 r"carries the bodies \['finger'\]; .* the tool must be the last body"):
        WristWrenchSensor(gripper, [(arms[0], "wrist_ft_sensor"), (arms[1], "wrist_ft_sensor")])
    other, other_arms, _ = user_plant(box_scenario)
    with pytest.raises(ConfigurationError,
                       match=r"sensor_joints\[0\] \('wrist_ft_sensor'\) is a joint of another plant"):
        WristWrenchSensor(plant, [other.GetJointByName("wrist_ft_sensor", other_arms[0])])
    with pytest.raises(ConfigurationError, match=r"gravity must have 3 entries, got shape \(2,\)"):
        WristWrenchSensor(plant, [(arms[0], "wrist_ft_sensor")], gravity=[0.0, 0.0])
    with pytest.raises(ConfigurationError, match="needs a pydrake MultibodyPlant, got DiagramBuilder"):
        WristWrenchSensor(DiagramBuilder(), ["wrist_ft_sensor"])
    unfinished, _, _ = user_plant(box_scenario, finalize=False)
    with pytest.raises(ConfigurationError, match=r"needs a finalized MultibodyPlant: call plant.Finalize\(\) first"):
        WristWrenchSensor(unfinished, [("left", "wrist_ft_sensor")])
    continuous, _, _ = user_plant(box_scenario, time_step=0.0)
    with pytest.raises(ConfigurationError,
                       match=r"needs a discrete plant: this one is continuous \(plant.time_step\(\) "
                                                 r"== 0\).*weld constraints.*SAP solver"):
        WristWrenchSensor(continuous, [("left", "wrist_ft_sensor")])
    tamsi, _, _ = user_plant(box_scenario, approximation="tamsi", welds=False)  # TAMSI refuses weld constraints
    with pytest.raises(ConfigurationError, match=r"needs the SAP solver: this plant reports the solver "
                                                 r"DiscreteContactSolver.kTamsi \(approximation "
                                                 r"DiscreteContactApproximation.kTamsi\)"):
        WristWrenchSensor(tamsi, [("left", "wrist_ft_sensor")])
    handle = AddCooperativePlant(DiagramBuilder(), box_scenario)
    with pytest.raises(ConfigurationError, match="with a CooperativePlant, pass no sensor_joints"):
        WristWrenchSensor(handle, ["wrist_ft_sensor"])


def test_arm_stack_of_a_pydrake_plant_is_the_cooperative_plants(box_scenario):
    handle = AddCooperativePlant(DiagramBuilder(), box_scenario)
    plant, arms, _ = user_plant(box_scenario)
    arm_plants = arm_controller_plants(plant, arms, model_path("iiwa14.sdf"))
    for stack in (ArmStack.from_plant(plant, arms, arm_plants), ArmStack.from_plant(plant, ["left", "right"])):
        assert stack.k == 2 and stack.n == 14 and stack.num_joints == [7, 7] and stack.arm_names == ["left", "right"]
        assert stack.q_slices == handle.q_slices
        np.testing.assert_array_equal(stack.plant_x_indices, handle.plant_x_indices)
        for a, b in zip(stack.actuation_indices + stack.plant_q_indices + stack.plant_v_indices,
                        handle.actuation_indices + handle.plant_q_indices + handle.plant_v_indices):
            np.testing.assert_array_equal(a, b)
    # The Drake selectors take it as they take a CooperativePlant.
    builder = DiagramBuilder()
    plant, arms, _ = user_plant(box_scenario, builder)
    stack = ArmStack.from_plant(plant, arms)
    state, actuation = AddStackedArmPorts(builder, stack)
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(root)
    q = np.linspace(-1.0, 1.0, 14)
    stack.set_arm_positions(pc, q)
    stack.set_arm_velocities(pc, -q)
    np.testing.assert_array_equal(state.get_arm_state_output_port().Eval(state.GetMyContextFromRoot(root)),
                                  np.concatenate([q, -q]))
    for i, arm in enumerate(arms):
        np.testing.assert_array_equal(plant.GetPositions(pc, arm), q[stack.q_slices[i]])
    ac = actuation.GetMyMutableContextFromRoot(root)
    actuation.get_arm_torques_input_port().FixValue(ac, q)
    u = actuation.get_actuation_output_port().Eval(ac)
    np.testing.assert_array_equal(u, stack.actuation_from_stacked(q))
    for i, arm in enumerate(arms):
        np.testing.assert_array_equal(plant.GetActuationFromArray(arm, u), q[stack.q_slices[i]])


def test_arm_stack_errors(box_scenario, five_dof_arm):
    plant, arms, load = user_plant(box_scenario)
    with pytest.raises(ConfigurationError, match=r"no model instance named 'middle' \(it has \['WorldModelInstance', "
                                                 r"'DefaultModelInstance', 'left', 'right', 'box_load'\]\)"):
        ArmStack.from_plant(plant, ["left", "middle"])
    with pytest.raises(ConfigurationError, match=r"lists a model instance twice: \['left', 'left'\]"):
        ArmStack.from_plant(plant, [arms[0], "left"])
    with pytest.raises(ConfigurationError, match="must list the arms' model instances, one per arm"):
        ArmStack.from_plant(plant, [])
    with pytest.raises(ConfigurationError, match="must list the arms' model instances"):
        ArmStack.from_plant(plant, "left")
    with pytest.raises(ConfigurationError, match=r"arm 'box_load': joint 'load' has 7 positions; only 1-DOF"):
        ArmStack.from_plant(plant, ["left", "box_load"])
    with pytest.raises(ConfigurationError, match="2 arm instances but 1 arm plants"):
        ArmStack.from_plant(plant, arms, [arm_controller_plant(box_scenario, 0)])
    stubby = MultibodyPlant(0.0)
    Parser(stubby).AddModels(five_dof_arm)
    stubby.WeldFrames(stubby.world_frame(), stubby.GetBodyByName("l0").body_frame())
    stubby.Finalize()
    with pytest.raises(ConfigurationError, match=r"arm 'right': its arm plant's movable joints \['j1', .*\] are not "
                                                 r"the arm's \['iiwa_joint_1'"):
        ArmStack.from_plant(plant, arms, [arm_controller_plant(box_scenario, 0), stubby])
    unfinished, _, _ = user_plant(box_scenario, finalize=False)
    with pytest.raises(ConfigurationError, match="ArmStack.from_plant needs a finalized MultibodyPlant"):
        ArmStack.from_plant(unfinished, ["left"])


def test_arm_controller_plants_are_the_scenarios(box_scenario):
    """Same base pose (bitwise), gravity, joints and kinematics as arm_controller_plant(scenario, i)."""
    plant, arms, _ = user_plant(box_scenario)
    models = arm_controller_plants(plant, arms, model_path("iiwa14.sdf"))
    rng = np.random.default_rng(3)
    for i, model in enumerate(models):
        reference = arm_controller_plant(box_scenario, i)
        assert model.time_step() == 0.0 and model.num_constraints() == 0 and model.num_positions() == 7
        assert model.GetModelInstanceName(model.GetBodyByName("tool").model_instance()) == box_scenario.arms[i].name
        np.testing.assert_array_equal(model.gravity_field().gravity_vector(), box_scenario.gravity)
        c, cr = model.CreateDefaultContext(), reference.CreateDefaultContext()
        for _ in range(3):
            q = rng.uniform(-1.0, 1.0, 7)
            model.SetPositions(c, q)
            reference.SetPositions(cr, q)
            for name in ("iiwa_link_0", "iiwa_link_4", "tool"):
                X = model.GetBodyByName(name).EvalPoseInWorld(c)
                assert X.IsExactlyEqualTo(reference.GetBodyByName(name).EvalPoseInWorld(cr)), name


def test_arm_controller_plants_errors(box_scenario, five_dof_arm, tmp_path):
    plant, arms, _ = user_plant(box_scenario)
    iiwa = model_path("iiwa14.sdf")
    with pytest.raises(ConfigurationError, match="2 arm instances but 3 model files"):
        arm_controller_plants(plant, arms, [iiwa] * 3)
    with pytest.raises(ConfigurationError, match=r"arm model file '.*nowhere.sdf' does not exist"):
        arm_controller_plants(plant, arms, str(tmp_path / "nowhere.sdf"))
    with pytest.raises(ConfigurationError, match=r"arm 'left': no base body 'iiwa_link_0' in '.*five_dof.sdf' "
                                                 r"\(bodies: \['l0'"):
        arm_controller_plants(plant, arms, five_dof_arm)
    six = tmp_path / "six.sdf"
    from conftest import write_six_joint_iiwa

    write_six_joint_iiwa(six)
    with pytest.raises(ConfigurationError, match=r"arm 'right': model file '.*six.sdf' has the movable joints "
                                                 r"\[.*\], the arm in the plant \[.*'iiwa_joint_7'\]: not the arm's"):
        arm_controller_plants(plant, arms, [iiwa, str(six)])
    tilted = tmp_path / "tilted.sdf"
    text = open(iiwa, encoding="utf-8").read()
    start = text.index('<joint name="iiwa_joint_4" type="revolute">')
    axis = text.index("<xyz>", start)
    end = text.index("</xyz>", axis)
    tilted.write_text(text[:axis] + "<xyz>1 0 0" + text[end:], encoding="utf-8")
    with pytest.raises(ConfigurationError, match=r"arm 'left': body 'iiwa_link_4' of model file '.*tilted.sdf' is "
                                                 r".* from the same body in the plant at a test posture"):
        arm_controller_plants(plant, arms, str(tilted))
    builder = DiagramBuilder()
    loose, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    (arm,) = Parser(loose).AddModels(iiwa)
    loose.Finalize()
    with pytest.raises(ConfigurationError, match=r"arm 'iiwa14': its base body 'iiwa_link_0' is not welded to the "
                                                 r"world \(weld it with plant.WeldFrames"):
        arm_controller_plants(loose, [arm], iiwa)
    with pytest.raises(ConfigurationError, match="X_WBase must be a pydrake RigidTransform"):
        arm_controller_plant_from_model(iiwa, [0.0, 0.0, 0.0])
    with pytest.raises(ConfigurationError, match=r"gravity must be 3 finite numbers"):
        arm_controller_plant_from_model(iiwa, RigidTransform(), gravity=[0.0, math.nan, -9.81])
    with pytest.raises(ConfigurationError, match=r"arm 'stubby' \(.*five_dof.sdf\) has 5 joints; at least 6"):
        arm_controller_plant_from_model(five_dof_arm, RigidTransform(), name="stubby")


def test_solve_tool_ik_is_the_scenario_ik(box_scenario):
    """On the same arm plant and grasp, the general IK returns the scenario IK's posture bit for bit."""
    config = solve_initial_configuration(box_scenario)
    plant, arms, _ = user_plant(box_scenario)
    models = arm_controller_plants(plant, arms, model_path("iiwa14.sdf"))
    X_WL = box_scenario.load.initial_pose.to_rigid_transform()
    for i, (model, arm) in enumerate(zip(models, box_scenario.arms)):
        q, ep, eo = solve_tool_ik(model, X_WL @ arm.grasp_pose.to_rigid_transform(), arm.nominal_q)
        np.testing.assert_array_equal(q, config.q_arms[i])
        assert ep < 1e-6 and eo < 1e-6
        np.testing.assert_array_equal(q, solve_arm_ik(box_scenario, i, X_WL @ arm.grasp_pose.to_rigid_transform())[0])
    with pytest.raises(ConfigurationError, match=r"arm 'left': q_nominal has 6 entries but the arm has 7 joints"):
        solve_tool_ik(models[0], X_WL, np.zeros(6))
    with pytest.raises(ConfigurationError, match=r"the arm plant of arm 'A' has no tool body 'gripper'"):
        solve_tool_ik(models[0], X_WL, tool_body="gripper", name="A")
    with pytest.raises(UnreachableGraspError, match=r"arm 'left': grasp unreachable"):
        solve_tool_ik(models[0], RigidTransform([0.0, 0.0, 3.0]), num_restarts=1)


def load_example():
    spec = importlib.util.spec_from_file_location("own_plant_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_runs_as_a_script_and_tracks():
    """python examples/own_plant.py --duration 0.5: exits 0; the grasps close; mid-move the load is
    within 6 mm / 1.1e-3 rad of its desired pose (a full 6 s run ends at 7.4e-7 m, 1.3e-6 rad)."""
    result = subprocess.run([sys.executable, str(EXAMPLE), "--duration", "0.5"], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    closure = re.search(r"grasps closed to (\S+) m, (\S+) rad", out)
    assert closure and float(closure.group(1)) < 1e-6 and float(closure.group(2)) < 1e-6, out
    assert "simulated 0.500 s" in out
    final = re.search(r"final load error: position (\S+) m, orientation (\S+) rad", out)
    assert final, out
    position, orientation = float(final.group(1)), float(final.group(2))
    assert math.isfinite(position) and math.isfinite(orientation)
    assert position < 6e-3 and orientation < 1.1e-3, out
    bad = subprocess.run([sys.executable, str(EXAMPLE), "--duration", "-1"], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "--duration must be a positive number of seconds, got -1.0" in bad.stderr


def test_example_is_the_library_closed_loop_bit_for_bit(box_scenario):
    """The example's diagram (no CooperativePlant) with the scenario's trajectory and the shipped
    two_iiwa_box closed loop (build_simulation) are the same closed loop: after 0.3 s the plant
    state, the controller state, torques and load error are equal bit for bit."""
    example = load_example()
    assert example.CONTROLLER == box_scenario.controller
    sim = build_simulation(box_scenario)
    X0 = sim.initial_configuration.X_WLoad
    parts = example.build(box_scenario.trajectory.build(X0.translation(), X0.rotation().matrix()))
    np.testing.assert_array_equal(parts["q0"], sim.initial_configuration.q)
    runs = []
    for simulator, plant, controller in ((sim.create_simulator(), sim.handle.plant, sim.controller),
                                         (example.create_simulator(parts), parts["plant"], parts["controller"])):
        simulator.AdvanceTo(0.3)
        root = simulator.get_context()
        cc = controller.GetMyContextFromRoot(root)
        runs.append([plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(root)), controller.estimator_state(cc),
                     controller.get_actuation_output_port().Eval(cc),
                     controller.get_load_pose_error_output_port().Eval(cc)])
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
    # With its own trajectory (Drake's AngleAxis for the goal rotation) it differs by rounding only.
    parts = example.build()
    simulator = example.create_simulator(parts)
    simulator.AdvanceTo(0.3)
    cc = parts["controller"].GetMyContextFromRoot(simulator.get_context())
    np.testing.assert_allclose(parts["controller"].get_load_pose_error_output_port().Eval(cc), runs[0][3],
                               rtol=1e-6, atol=1e-12)
