"""Bring your own robot: Drake's iiwa 14 and Franka Panda model files, used unchanged.

Drake's ``drake_models`` package is not part of the project: the tests that need it
find it with :func:`conftest.drake_models_dir` (``$COOP_DRAKE_TEST_DRAKE_MODELS``, or
``../shared/drake_models`` beside the repository) and skip where it is absent. The
tool-frame tests on the shipped iiwa14.sdf need nothing outside the repository.
"""

from __future__ import annotations

import os
import pathlib

import numpy as np
import pytest
from conftest import IIWA_URL, PANDA_URL, drake_models_dir

from coop_drake.config.model_files import PACKAGE_PATH_ENV
from coop_drake.config.scenario import (
    DEFAULT_TOOL_MASS,
    ArmSpec,
    LoadSpec,
    Pose,
    Scenario,
    ScenarioError,
    load_scenario,
    scenario_parser,
)
from coop_drake.errors import MissingPackageError

REPO = pathlib.Path(__file__).resolve().parents[1]
NEW_SCENARIOS = ("three_panda_plate", "iiwa_panda_mixed", "two_drake_iiwa_bar")
PANDA_TCP = Pose([0.0, 0.0, 0.1034], [0.0, 0.0, -45.0])


def _panda_scenario(**arm) -> Scenario:
    spec = dict(name="p", model=PANDA_URL, base_pose=Pose([0.6, 0, 0.51], [0, 0, 180]), tool_frame="panda_link8",
                tool_offset=PANDA_TCP, grasp_pose=Pose([0.10, 0, 0.075], [180, 0, 180]))
    spec.update(arm)
    return Scenario(arms=[ArmSpec(**spec)], load=LoadSpec(initial_pose=Pose([0, 0, 0.95])))


def _plant_with(scenario, i=0):
    """The controller plant of arm i, a context, the tool body and its ArmChain."""
    from coop_drake.plant.arm_model import arm_chain_of
    from coop_drake.plant.cooperative_plant import arm_controller_plant

    plant = arm_controller_plant(scenario, i)
    tool_body = scenario.arms[i].tool_body
    return plant, plant.CreateDefaultContext(), plant.GetBodyByName(tool_body), arm_chain_of(plant, tool_body)


def _assert_tool_at_frame_times_offset(scenario, frame_name, i=0, seed=0):
    """X_WTool == X_WFrame X_FrameTool at random postures, in the plant and in the controller's ArmChain."""
    from pydrake.multibody.tree import WeldJoint

    from coop_drake.dynamics.arm_chain import ArmSet

    arm = scenario.arms[i]
    plant, ctx, tool, chain = _plant_with(scenario, i)
    joint = plant.GetJointByName(arm.sensor_joint)
    assert isinstance(joint, WeldJoint) and joint.child_body().index() == tool.index()
    assert tool.default_mass() == pytest.approx(arm.tool_mass, rel=1e-15)
    frame = plant.GetFrameByName(frame_name)
    X_FT = arm.tool_offset.to_rigid_transform()
    rng = np.random.default_rng(seed)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    for _ in range(3):
        q = rng.uniform(lo, hi)
        plant.SetPositions(ctx, q)
        X_WT = plant.EvalBodyPoseInWorld(ctx, tool).GetAsMatrix4()
        expected = (frame.CalcPoseInWorld(ctx) @ X_FT).GetAsMatrix4()
        np.testing.assert_allclose(X_WT, expected, atol=1e-12)
        state = ArmSet([chain]).kinematics(q, np.zeros_like(q))  # the controller's model agrees
        np.testing.assert_allclose(state.R_tool[0], expected[:3, :3], atol=1e-12)
        np.testing.assert_allclose(state.p_tool[0], expected[:3, 3], atol=1e-12)


# --- the tool frame, on the shipped iiwa14.sdf (no Drake models needed) ------------------


def _iiwa_with_added_tool(**kw) -> Scenario:
    arm = dict(name="a", base_pose=Pose([-0.6, 0, 0]), tool_frame="iiwa_link_7", tool_body="gripper",
               sensor_joint="gripper_ft", tool_offset=Pose([0.01, -0.02, 0.09], [10.0, -20.0, 30.0]))
    arm.update(kw)
    return Scenario(arms=[ArmSpec(**arm)])


def test_tool_frame_and_offset_add_the_tool_body_and_sensor_joint():
    s = _iiwa_with_added_tool(tool_mass=0.2).validate()
    _assert_tool_at_frame_times_offset(s, "iiwa_link_7")
    plant, _, tool, chain = _plant_with(s)
    assert chain.body_names[-1] == "gripper" and chain.body_names[chain.tool] == "gripper"
    inertia = tool.default_spatial_inertia()
    assert inertia.get_mass() == 0.2 and np.allclose(inertia.get_com(), 0)
    np.testing.assert_allclose(inertia.CalcRotationalInertia().CopyToFullMatrix3(), 0.4 * 0.2 * 0.02**2 * np.eye(3))


def test_tool_frame_may_be_a_frame_that_is_not_a_body():
    s = _iiwa_with_added_tool(tool_frame="wrist_ft_sensor_parent").validate()  # the flange frame on iiwa_link_7
    _assert_tool_at_frame_times_offset(s, "wrist_ft_sensor_parent")


def test_added_tool_is_the_same_in_the_cooperative_plant():
    from pydrake.systems.framework import DiagramBuilder

    from coop_drake.plant.cooperative_plant import AddCooperativePlant

    s = _iiwa_with_added_tool(grasp_pose=Pose([-0.15, 0, 0], [0, 90, 0])).validate()
    handle = AddCooperativePlant(DiagramBuilder(), s)
    assert handle.tool_bodies[0].name() == "gripper" and handle.sensor_joints[0].name() == "gripper_ft"
    ctx = handle.plant.CreateDefaultContext()
    q = np.linspace(-0.5, 0.5, 7)
    handle.set_arm_positions(ctx, q)
    link7 = handle.plant.GetBodyByName("iiwa_link_7", handle.arm_instances[0])
    expected = handle.plant.EvalBodyPoseInWorld(ctx, link7) @ s.arms[0].tool_offset.to_rigid_transform()
    np.testing.assert_allclose(handle.tool_pose(ctx, 0).GetAsMatrix4(), expected.GetAsMatrix4(), atol=1e-12)


def test_shipped_tool_is_used_unchanged():
    # No tool_frame: nothing is added (the shipped scenarios are bit-for-bit as before,
    # see test_golden_closed_loop.py); the tool is the model's own.
    s = Scenario(arms=[ArmSpec(name="a", base_pose=Pose([-0.6, 0, 0]))]).validate()
    plant, _, tool, chain = _plant_with(s)
    assert tool.default_mass() == 0.3 and chain.b == 8
    assert not any(plant.HasBodyNamed(n) for n in ("gripper",))


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(tool_frame="iiwa_link_9"), r"tool_frame 'iiwa_link_9' is not a body or frame of the model; bodies: "
                                         r"iiwa_link_0, .*iiwa_link_7, tool; other frames: .*iiwa_joint_7"),
        (dict(tool_body="tool"),
         r"already has a body 'tool'.*remove tool_frame .*or rename the added body with tool_body"),
        (dict(sensor_joint="wrist_ft_sensor"), r"already has a joint 'wrist_ft_sensor'"),
        (dict(tool_mass=0.0), r"arm 'a'\.tool_mass must be a finite mass > 0 kg, got 0.0"),
        (dict(tool_mass=float("nan")), r"tool_mass must be a finite mass > 0 kg"),
        (dict(tool_offset=Pose([0, 0], [0, 0, 0])), r"arm 'a'\.tool_offset\.xyz must be 3 finite numbers"),
        (dict(tool_frame=""), r"tool_offset and tool_mass describe a tool body added at tool_frame; set tool_frame"),
    ],
)
def test_bad_tool_settings_are_named(kw, match):
    with pytest.raises(ScenarioError, match=match):
        _iiwa_with_added_tool(**kw).validate()


def test_model_without_tool_asks_for_a_tool_frame(tmp_path, five_dof_arm):
    text = pathlib.Path(five_dof_arm).read_text()
    bare = text[: text.index('<joint name="wrist_ft_sensor"')] + "</model></sdf>\n"
    path = tmp_path / "bare.sdf"
    path.write_text(bare)
    s = Scenario(arms=[ArmSpec(name="a", model=str(path), base_pose=Pose([-0.6, 0, 0]))])
    with pytest.raises(
        ScenarioError,
        match=r"arm 'a' .*bare.sdf.*: the model has no tool body 'tool': give the frame "
        r"to mount a tool on with tool_frame \(and tool_offset\); bodies: l0, l1, l2",
    ):
        s.validate()


# --- massless links ------------------------------------------------------------------------


def _edited_iiwa(tmp_path, name, *edits) -> str:
    from coop_drake.config.model_files import model_path

    text = pathlib.Path(model_path("iiwa14.sdf")).read_text()
    for old, new in edits:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / name
    path.write_text(text)
    return str(path)


LINK7_INERTIA = (
    "<inertia><ixx>0.001</ixx><ixy>0</ixy><ixz>0</ixz><iyy>0.001</iyy><iyz>0</iyz><izz>0.001</izz></inertia>"
)
TOOL_INERTIA = (
    "<inertia><ixx>0.0002</ixx><ixy>0</ixy><ixz>0</ixz><iyy>0.0002</iyy><iyz>0</iyz><izz>0.0001</izz></inertia>"
)
ZERO_INERTIA = "<inertia><ixx>0</ixx><ixy>0</ixy><ixz>0</ixz><iyy>0</iyy><iyz>0</iyz><izz>0</izz></inertia>"


def test_massless_welded_body_is_accepted_with_zero_parameters(tmp_path):
    path = _edited_iiwa(tmp_path, "massless_tool.sdf", ("<mass>0.3</mass>", "<mass>0</mass>"),
                        (TOOL_INERTIA, ZERO_INERTIA))
    s = Scenario(arms=[ArmSpec(name="a", model=path, base_pose=Pose([-0.6, 0, 0]))]).validate()
    _, _, _, chain = _plant_with(s)
    assert np.all(chain.inertia[chain.tool] == 0.0) and np.all(chain.inertia[: chain.tool, 0] > 0)


def test_massless_body_on_a_movable_joint_is_refused(tmp_path):
    path = _edited_iiwa(tmp_path, "massless_link7.sdf", ("<mass>1.2</mass>", "<mass>0</mass>"),
                        (LINK7_INERTIA, ZERO_INERTIA))
    with pytest.raises(ScenarioError,
                       match=r"arm 'a' \(model .*massless_link7.sdf.*\): body 'iiwa_link_7' has mass 0 kg "
                                            r"but moves on joint 'iiwa_joint_7' \(revolute\); only a body welded"):
        Scenario(arms=[ArmSpec(name="a", model=path, base_pose=Pose([-0.6, 0, 0]))]).validate()


def test_inertia_drake_would_replace_is_refused_naming_file_and_body(tmp_path):
    bad = LINK7_INERTIA.replace("<ixx>0.001</ixx>", "<ixx>1</ixx>")  # violates the triangle inequality
    path = _edited_iiwa(tmp_path, "bad_inertia.sdf", (LINK7_INERTIA, bad))
    with pytest.raises(ScenarioError, match=r"bad_inertia.sdf.*invalid inertia: .*iiwa_link_7"):
        Scenario(arms=[ArmSpec(name="a", model=path, base_pose=Pose([-0.6, 0, 0]))]).validate()


# --- Drake's model files ----------------------------------------------------------------------


def test_drake_model_files_load_unchanged(drake_models):
    from pydrake.multibody.plant import MultibodyPlant

    names = {"panda_arm.urdf", "iiwa14_no_collision.sdf"}
    copies = [p for p in REPO.rglob("*") if p.name in names and ".venv" not in p.parts]
    assert not copies, f"Drake's model files must not be copied into the project: {copies}"
    s = _panda_scenario()
    s.arms.append(ArmSpec(name="i", model=IIWA_URL, base_pose=Pose([-0.6, 0, 0]), tool_frame="iiwa_link_7",
                          tool_offset=Pose([0, 0, 0.045])))
    s.validate()
    for i, rel in enumerate(("franka_description/urdf/panda_arm.urdf", "iiwa_description/sdf/iiwa14_no_collision.sdf")):
        assert s.arm_model_path(i) == str((drake_models / rel).resolve())
    plant = MultibodyPlant(0.0)
    parser = scenario_parser(plant, s)
    panda, = parser.AddModels(s.arm_model_path(0))
    iiwa, = parser.AddModels(s.arm_model_path(1))
    plant.Finalize()
    masses = {plant.get_body(b).name(): plant.get_body(b).default_mass() for b in plant.GetBodyIndices(panda)}
    assert len(masses) == 9 and masses["panda_link8"] == 0.0 and masses["panda_link1"] == 2.74
    assert plant.GetJointByName("panda_joint8").type_name() == "weld"
    reflected = [plant.get_joint_actuator(a).default_reflected_inertia() for a in plant.GetJointActuatorIndices(iiwa)]
    assert reflected[0] == pytest.approx(
        0.0001321 * 160**2
    )  # declared in the file (model_armature: auto puts it in P_r)
    assert not plant.HasBodyNamed("tool")


def test_package_url_via_the_environment_variable(drake_models):
    s = _panda_scenario().validate()
    assert s.package_folders()["drake_models"] == str(drake_models.resolve())


def test_package_url_via_packages_relative_to_the_yaml(drake_models, tmp_path, monkeypatch):
    monkeypatch.delenv(PACKAGE_PATH_ENV)
    sub = tmp_path / "scenarios"
    sub.mkdir()
    rel = os.path.relpath(drake_models, sub)
    text = pathlib.Path(REPO / "models" / "scenarios" / "iiwa_panda_mixed.yaml").read_text()
    (sub / "mine.yaml").write_text(f"packages: {{drake_models: {rel}}}\n" + text)
    monkeypatch.chdir(drake_models)  # the current directory plays no part
    s = load_scenario(str(sub / "mine.yaml"))
    assert s.package_folders() == {"drake_models": str(drake_models.resolve())}
    assert s.arm_model_path(1) == str((drake_models / "franka_description/urdf/panda_arm.urdf").resolve())


def test_missing_package_says_how_to_provide_it(no_drake_models):
    with pytest.raises(MissingPackageError, match=r"arm 'p': 'package://drake_models/franka_description/urdf/panda_arm"
                                                  r"\.urdf': package 'drake_models' is not on this machine: Drake's "
                                                  r"download of it failed .*; give a local copy of 'drake_models' .*"
                                                  r"`packages: \{drake_models: FOLDER\}` in the scenario"):
        _panda_scenario().validate()


def test_mesh_url_of_a_missing_package_is_named(no_drake_models):
    # The Panda file by its path, without the package its meshes are in: named before Drake parses.
    folder = drake_models_dir()
    if folder is None:
        pytest.skip("Drake's drake_models folder is absent")
    path = folder / "franka_description" / "urdf" / "panda_arm.urdf"
    with pytest.raises(MissingPackageError,
                       match=r"panda_arm.urdf' refers to 'package://drake_models/franka_description/"
                                                  r"meshes/visual/link0.gltf': package 'drake_models' is not on this "
                                                  r"machine"):
        _panda_scenario(model=str(path)).validate()


def test_unresolvable_package_url_names_the_searched_path(drake_models):
    url = "package://drake_models/franka_description/urdf/panda.urdf"
    searched = str(drake_models.resolve() / "franka_description" / "urdf" / "panda.urdf")
    with pytest.raises(ScenarioError, match=r"arm 'p': model file missing: '" + url + r"' does not resolve: package "
                                            r"'drake_models' is the folder .*, and it has no file 'franka_description/"
                                            r"urdf/panda.urdf' \(searched '" + searched + r"'\)"):
        _panda_scenario(model=url).validate()


def test_unknown_panda_tool_frame_lists_its_frames(drake_models):
    with pytest.raises(ScenarioError, match=r"tool_frame 'panda_hand' is not a body or frame of the model; bodies: "
                                            r"panda_link0, .*panda_link8; other frames: panda_joint1_parent"):
        _panda_scenario(tool_frame="panda_hand").validate()


def test_panda_tool_frame_and_massless_link8(drake_models):
    s = _panda_scenario().validate()  # panda_link8 has no <inertial>: mass 0, welded to panda_link7
    assert s.arms[0].tool_mass == DEFAULT_TOOL_MASS
    _assert_tool_at_frame_times_offset(s, "panda_link8")
    _, _, _, chain = _plant_with(s)
    assert chain.body_names[-2:] == ("panda_link8", "tool")
    assert np.all(chain.inertia[chain.body_names.index("panda_link8")] == 0.0)


def test_every_parser_uses_the_scenario_packages(drake_models, tmp_path, monkeypatch):
    # A package given only through `packages:` reaches the cooperative plant and the controller plants too.
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.framework import DiagramBuilder

    from coop_drake.plant.cooperative_plant import AddCooperativePlant

    monkeypatch.delenv(PACKAGE_PATH_ENV)
    s = _panda_scenario()
    s.packages = {"drake_models": str(drake_models)}
    handle = AddCooperativePlant(DiagramBuilder(), s)
    assert handle.tool_bodies[0].name() == "tool"
    parser = scenario_parser(MultibodyPlant(0.0), s)
    assert parser.package_map().GetPath("drake_models") == str(drake_models)  # the local copy replaces the remote


@pytest.mark.parametrize("name", NEW_SCENARIOS)
def test_new_scenario_builds_solves_and_runs(drake_models, name):
    from coop_drake import build_simulation, run_simulation
    from coop_drake.plant.cooperative_plant import arm_controller_plant

    s = load_scenario(name)
    sim = build_simulation(s)
    initial = sim.initial_configuration
    assert initial.max_position_error < 1e-9 and initial.max_orientation_error < 1e-9
    for i in range(s.num_arms):
        plant = arm_controller_plant(s, i)
        q = initial.q_arms[i]
        margin = np.minimum(q - plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits() - q)
        assert margin.min() > 0.8, (s.arms[i].name, margin)  # well inside the joint limits
    log = run_simulation(sim, duration=0.3)
    assert log.status == "completed", log.status
    err = log["load_pose_error"].values
    assert np.all(np.isfinite(err)) and np.max(np.linalg.norm(err[:, :3], axis=1)) < 0.01


@pytest.mark.slow
@pytest.mark.parametrize("name", NEW_SCENARIOS)
def test_new_scenario_full_run_ends_on_target(drake_models, name):
    from coop_drake import build_simulation, run_simulation, summarize

    log = run_simulation(build_simulation(load_scenario(name)))
    assert log.status == "completed", log.status
    summary = summarize(log)
    assert summary["final_position_error_m"] < 1e-3, summary
    assert summary["final_orientation_error_deg"] < 0.1, summary
    assert summary["torque_saturation_fraction"] == 0.0, summary


def test_cli_list_flags_scenarios_whose_package_is_missing(no_drake_models, capsys):
    from coop_drake.app.cli import main

    assert main(["list"]) == 0
    lines = {line.split(":")[0].split(" ")[0]: line for line in capsys.readouterr().out.splitlines()}
    for name in NEW_SCENARIOS:
        assert lines[name].startswith(f"{name}: NEEDS package 'drake_models', which is not on this machine: ")
    assert "NEEDS" not in lines["two_iiwa_box"] and "INVALID" not in lines["two_iiwa_box"]


def test_arms_with_differently_named_tool_bodies(drake_models):
    """Each arm's own tool body carries the grasp in the controller's model too (the controller
    took arm 1's name for every arm before): the mixed scenario with the Panda's added tool
    named otherwise than the iiwa's builds, its controller's chains end at each arm's tool
    body, and the controller's load pose agrees with the plant's."""
    from coop_drake import build_simulation, run_simulation

    s = load_scenario("iiwa_panda_mixed")
    s.arms[1].tool_body, s.arms[1].sensor_joint = "panda_tool", "panda_wrist_ft_sensor"
    sim = build_simulation(s)
    chains = sim.controller.arm_set.chains
    assert [c.body_names[-1] for c in chains] == ["tool", "panda_tool"]
    log = run_simulation(sim, duration=0.05)
    assert log.status == "completed", log.status
    assert np.max(log["load_pose_disagreement"].values[:, 0]) < 1e-6
