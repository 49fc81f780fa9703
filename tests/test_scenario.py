"""Scenario schema, loading and validation."""

import dataclasses
import os
import re

import numpy as np
import pytest

from coop_drake.config.model_files import list_scenarios
from coop_drake.config.scenario import MAX_TIME_STEP, ArmSpec, LoadSpec, Pose, Scenario, ScenarioError, load_scenario

GOOD = """
name: tiny
time_step: 0.001
load: {model: box_load.sdf, body: load, initial_pose: {xyz: [0, 0, 0.95], rpy_deg: [0, 0, 0]}}
arms:
  - name: left
    model: iiwa14.sdf
    base_pose: {xyz: [-0.6, 0, 0], rpy_deg: [0, 0, 0]}
    grasp_pose: {xyz: [-0.15, 0, 0], rpy_deg: [0, 90, 0]}
    nominal_q: [0, -0.09, 0, -1.2, 0, 0.44, 0]
"""


def write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_shipped_scenarios_load_and_default_is_two_arm_box():
    names = list_scenarios()
    assert {"two_iiwa_box", "three_iiwa_plate", "four_iiwa_plate"} <= set(names)
    s = load_scenario("two_iiwa_box")
    assert s.num_arms == 2 and s.load.model == "box_load.sdf"
    assert [a.name for a in s.arms] == ["left", "right"]
    d = np.subtract(s.arms[1].base_pose.xyz, s.arms[0].base_pose.xyz)
    assert d == pytest.approx([1.2, 0, 0])
    assert load_scenario("three_iiwa_plate").num_arms == 3
    assert load_scenario("four_iiwa_plate").num_arms == 4


def test_box_tool_z_points_into_end_faces():
    s = load_scenario("two_iiwa_box")
    for arm in s.arms:
        X = arm.grasp_pose.to_rigid_transform()
        z = X.rotation().matrix()[:, 2]
        p = X.translation()
        assert abs(p[0]) == pytest.approx(0.15)  # on an end face
        assert z == pytest.approx(-np.sign(p[0]) * np.array([1, 0, 0]), abs=1e-12)  # inward normal


def test_pose_degrees():
    X = Pose(xyz=[1, 2, 3], rpy_deg=[0, 0, 90]).to_rigid_transform()
    assert X.rotation().matrix() @ np.array([1, 0, 0]) == pytest.approx([0, 1, 0], abs=1e-15)
    assert X.translation() == pytest.approx([1, 2, 3])


def test_user_path_loads(tmp_path):
    s = load_scenario(write(tmp_path, GOOD))
    assert s.name == "tiny" and s.arms[0].nominal_q[3] == -1.2


@pytest.mark.parametrize(
    "bad, key",
    [
        (GOOD.replace("time_step:", "time_stepp:"), "time_stepp"),
        (GOOD.replace("rpy_deg: [0, 90, 0]", "rpy: [0, 90, 0]"), "rpy"),
        (GOOD.replace("    nominal_q:", "    nominal_qq:"), "nominal_qq"),
    ],
)
def test_unknown_key_is_named(tmp_path, bad, key):
    with pytest.raises(ScenarioError, match=f"unknown key '{key}'") as e:
        load_scenario(write(tmp_path, bad))
    assert "s.yaml" in str(e.value)


@pytest.mark.parametrize("section, key, suggestion", [
    ("faults:\n  wrench_noise_stdd: [0.1, 0.01]\n", "faults.wrench_noise_stdd", "wrench_noise_std"),
    ("hardware:\n  lcm_urll: udpm://239.255.76.67:7667\n", "hardware.lcm_urll", "lcm_url"),
])
def test_an_optional_section_is_checked_key_by_key(tmp_path, section, key, suggestion):
    """faults: and hardware: are optional sections (``X | None``); their keys are checked like
    any other section's (the message names the key with its section and the closest field),
    whichever way the union is spelt in the dataclass."""
    with pytest.raises(ScenarioError, match=rf"unknown key '{key.split('.')[1]}'.*did you mean '{suggestion}'") as e:
        load_scenario(write(tmp_path, GOOD + section))
    assert key.split(".")[0] in str(e.value) and "s.yaml" in str(e.value)


def test_a_scenario_path_that_is_a_folder_is_named_as_one(tmp_path):
    (tmp_path / "runs").mkdir()
    with pytest.raises(FileNotFoundError, match=r"scenario path '.*runs' is a folder, not a YAML file"):
        load_scenario(tmp_path / "runs")


def test_a_scenario_file_that_is_not_utf8_is_named_with_the_byte(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(GOOD.replace("name: tiny", "name: caf\xe9").encode("latin-1"))
    expected = r"latin1\.yaml: not UTF-8 text \(byte 0xe9 at offset \d+\): a scenario file is YAML written in UTF-8"
    with pytest.raises(ScenarioError, match=expected):
        load_scenario(path)


def test_unknown_key_suggests_and_locates(tmp_path):
    with pytest.raises(ScenarioError, match=r"arms\[0\]\.grasp_pose.*did you mean 'rpy_deg'"):
        load_scenario(write(tmp_path, GOOD.replace("rpy_deg: [0, 90, 0]", "rpy_dg: [0, 90, 0]")))


def test_wrong_type_is_clear(tmp_path):
    with pytest.raises(ScenarioError, match="s.yaml"):
        load_scenario(write(tmp_path, GOOD.replace("time_step: 0.001", "time_step: fast")))


def base(**kw):
    arms = kw.pop(
        "arms",
        [
            ArmSpec(name="a", base_pose=Pose([-0.6, 0, 0])),
            ArmSpec(name="b", base_pose=Pose([0.6, 0, 0])),
        ],
    )
    return Scenario(arms=arms, **kw)


@pytest.mark.parametrize("dt", [0.0, -1e-3, 0.0021, 0.005, 0.01, 0.011, float("nan")])
def test_time_step_range(dt):
    with pytest.raises(ScenarioError, match=r"time_step must be in \(0, 0.002\] s"):
        base(time_step=dt).validate()


def test_time_step_limits_accepted():
    assert MAX_TIME_STEP == 0.002
    base(time_step=0.002).validate()
    base(time_step=1e-4).validate()


def test_duplicate_names():
    with pytest.raises(ScenarioError, match="duplicate arm name 'a'"):
        base(arms=[ArmSpec(name="a", base_pose=Pose([0, 0, 0])),
                   ArmSpec(name="a", base_pose=Pose([1, 0, 0]))]).validate()


def test_coinciding_bases():
    with pytest.raises(ScenarioError, match="bases of arms 'a' and 'b' coincide"):
        base(arms=[ArmSpec(name="a", base_pose=Pose([0, 0, 0])),
                   ArmSpec(name="b", base_pose=Pose([0, 0.01, 0]))]).validate()


def test_no_arms():
    with pytest.raises(ScenarioError, match="at least one arm"):
        Scenario(arms=[]).validate()


def test_missing_model_file(tmp_path):
    with pytest.raises(ScenarioError, match="arm 'b'.*model file missing.*nope.sdf"):
        base(arms=[ArmSpec(name="a", base_pose=Pose([0, 0, 0])),
                   ArmSpec(name="b", model="nope.sdf", base_pose=Pose([1, 0, 0]))]).validate()
    with pytest.raises(ScenarioError, match="load model file missing"):
        base(load=LoadSpec(model=str(tmp_path / "missing.sdf"))).validate()


def test_bad_pose_size():
    with pytest.raises(ScenarioError, match=r"grasp_pose\.xyz must be 3"):
        base(arms=[ArmSpec(name="a", grasp_pose=Pose(xyz=[0, 0]))]).validate()


def test_scenario_is_extensible():
    # New fields with defaults (the lead adds controller/trajectory/duration) keep
    # old files loading: the schema is a plain dataclass.
    assert dataclasses.is_dataclass(Scenario)
    names = {f.name for f in dataclasses.fields(Scenario)}
    assert {"arms", "load", "time_step", "gravity"} <= names


# --- bad input (issue 7): each a clear error naming the field and what is allowed ------


@pytest.mark.parametrize(
    "old, new, match",
    [
        ("time_step: 0.001", "time_step: fast", r"time_step must be a number, got 'fast' \(a string\)"),
        ("[-0.15, 0, 0]", "[-0.15, zero, 0]", r"arms\[0\]\.grasp_pose\.xyz\[1\] must be a number, got 'zero'"),
        ("    model: iiwa14.sdf", "    model: [iiwa14.sdf]",
         r"arms\[0\]\.model must be a string, got \['iiwa14.sdf'\]"),
        ("nominal_q: [0, -0.09, 0, -1.2, 0, 0.44, 0]", "nominal_q: 0.5",
         r"arms\[0\]\.nominal_q must be a list of numbers"),
        ("load: {", "load: 3\nx: {", r"load must be a mapping \(key: value\), got 3"),
    ],
)
def test_wrong_type_names_the_field(tmp_path, old, new, match):
    assert old in GOOD
    with pytest.raises(ScenarioError, match=match) as e:
        load_scenario(write(tmp_path, GOOD.replace(old, new, 1)))
    assert "s.yaml" in str(e.value)


def test_exponent_floats_still_load(tmp_path):
    # YAML 1.1 reads 1e-3 as a string; Drake converts it, so it must not be rejected.
    assert load_scenario(write(tmp_path, GOOD.replace("time_step: 0.001", "time_step: 1e-3"))).time_step == 1e-3


@pytest.mark.parametrize("value, shown", [("0", "0.0"), ("-1.0", "-1.0"), (".nan", "nan"), (".inf", "inf")])
def test_duration_must_be_positive(tmp_path, value, shown):
    with pytest.raises(ScenarioError, match=rf"duration must be a finite number of seconds > 0, got {shown}$"):
        load_scenario(write(tmp_path, GOOD + f"duration: {value}\n"))


@pytest.mark.parametrize("value, ok", [("0.0", False), ("-0.001", False), ("0.0101", False), ("0.01", False),
                                       ("0.0025", False), ("0.002", True)])
def test_time_step_range_from_yaml(tmp_path, value, ok):
    path = write(tmp_path, GOOD.replace("time_step: 0.001", f"time_step: {value}"))
    if ok:
        assert load_scenario(path).time_step == 0.002
    else:
        with pytest.raises(ScenarioError, match=r"time_step must be in \(0, 0.002\] s"):
            load_scenario(path)


def test_missing_model_file_from_yaml(tmp_path):
    with pytest.raises(ScenarioError, match="arm 'left': model file missing.*nope.sdf"):
        load_scenario(write(tmp_path, GOOD.replace("model: iiwa14.sdf", "model: nope.sdf")))


def _with_mass(tmp_path, model, old, new):
    from coop_drake.config.model_files import model_path

    text = open(model_path(model)).read()
    assert old in text
    p = tmp_path / f"bad_{model}"
    p.write_text(text.replace(old, new, 1))
    return str(p)


@pytest.mark.parametrize("mass", ["0.0", "-5.0"])
def test_load_mass_must_be_positive(tmp_path, mass):
    # Drake's parser replaces an invalid inertia by a 1 kg default (with a warning): the
    # check reads the file and the parsed plant.
    p = _with_mass(tmp_path, "box_load.sdf", "<mass>5.0</mass>", f"<mass>{mass}</mass>")
    with pytest.raises(
        ScenarioError,
        match=rf"load \(model .*, body 'load'\): mass is {float(mass):g} kg; the load needs a finite mass > 0",
    ):
        base(load=LoadSpec(model=p)).validate()


def test_arm_body_mass_must_be_positive(tmp_path):
    p = _with_mass(tmp_path, "iiwa14.sdf", "<mass>6.35</mass>", "<mass>-6.35</mass>")
    arms = [ArmSpec(name="a", base_pose=Pose([-0.6, 0, 0])), ArmSpec(name="b", model=p, base_pose=Pose([0.6, 0, 0]))]
    with pytest.raises(ScenarioError,
                       match=r"arm 'b' .*body 'iiwa_link_2' has mass -6.35 kg; every arm body needs a finite mass > 0"):
        base(arms=arms).validate()


def test_load_com_must_be_the_frame_origin(tmp_path):
    p = _with_mass(tmp_path, "box_load.sdf", "<pose>0 0 0 0 0 0</pose>", "<pose>0.05 0 0 0 0 0</pose>")
    with pytest.raises(ScenarioError, match="body frame origin must be the centre of mass"):
        base(load=LoadSpec(model=p)).validate()


@pytest.mark.parametrize(
    "xyz, ok",
    [([-0.15, 0, 0], True), ([-0.169, 0.05, 0], True), ([-0.2, 0, 0], False), ([0, 0.13, 0], False),
     ([0, 0, -0.1], False)],
)
def test_grasp_point_must_lie_on_the_load(xyz, ok):
    # box_load: 0.30 x 0.20 x 0.15 m, so the allowed box is +-0.17, +-0.12, +-0.095 m.
    arms = [ArmSpec(name="a", base_pose=Pose([-0.6, 0, 0]), grasp_pose=Pose(xyz)),
            ArmSpec(name="b", base_pose=Pose([0.6, 0, 0]))]
    if ok:
        base(arms=arms).validate()
    else:
        with pytest.raises(
            ScenarioError,
            match=r"arm 'a': grasp_pose.xyz .* is off the load.*enlarged by 0.02 m.*x in \[-0.170, 0.170\]",
        ):
            base(arms=arms).validate()


def test_grasp_without_load_geometry_uses_the_com_distance(tmp_path):
    from coop_drake.config.model_files import model_path

    text = open(model_path("box_load.sdf")).read()
    start, end = text.index("<visual"), text.index("</visual>") + len("</visual>")
    p = tmp_path / "bare.sdf"
    p.write_text(text[:start] + text[end:])
    arms = [ArmSpec(name="a", base_pose=Pose([-0.6, 0, 0]), grasp_pose=Pose([0.4, 0, 0])),
            ArmSpec(name="b", base_pose=Pose([0.6, 0, 0]))]
    base(load=LoadSpec(model=str(p)), arms=arms).validate()
    arms[0].grasp_pose = Pose([0.6, 0, 0])
    with pytest.raises(ScenarioError,
                       match="0.600 m from the load's centre of mass; a load without geometry allows at most 0.5 m"):
        base(load=LoadSpec(model=str(p)), arms=arms).validate()


def test_coinciding_bases_from_yaml(tmp_path):
    second = GOOD.split("arms:\n")[1].replace("name: left", "name: right")
    text = GOOD + second.replace("grasp_pose: {xyz: [-0.15, 0, 0]", "grasp_pose: {xyz: [0.15, 0, 0]")
    with pytest.raises(ScenarioError, match=r"bases of arms 'left' and 'right' coincide \(0 m apart, need >= 0.05 m\)"):
        load_scenario(write(tmp_path, text))


# --- model references: relative paths, packages (issue 12) ------------------------------------


def _own_package(root, name="my_robots"):
    """A package folder ``root/name`` (package.xml naming ``name``) holding a copy of the shipped iiwa14.sdf."""
    from coop_drake.config.model_files import model_path

    folder = root / name
    (folder / "sdf").mkdir(parents=True)
    (folder / "package.xml").write_text(f'<?xml version="1.0"?>\n<package format="2"><name>{name}</name></package>\n')
    (folder / "sdf" / "arm.sdf").write_text(open(model_path("iiwa14.sdf")).read())
    return folder


def _with_arm_model(model, extra=""):
    return extra + GOOD.replace("model: iiwa14.sdf", f"model: {model}")


def test_relative_model_paths_are_relative_to_the_yaml_file(tmp_path, monkeypatch):
    from coop_drake.config.model_files import model_path

    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "arm.sdf").write_text(open(model_path("iiwa14.sdf")).read())
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "scenarios" / "my_box.sdf").write_text(open(model_path("box_load.sdf")).read())
    text = _with_arm_model("../robots/arm.sdf").replace("model: box_load.sdf", "model: my_box.sdf")
    path = write(tmp_path / "scenarios", text)
    monkeypatch.chdir(tmp_path / "robots")  # the current directory plays no part
    s = load_scenario(path)
    assert s.base_dir == str(tmp_path / "scenarios")
    assert s.arm_model_path(0) == str((tmp_path / "robots" / "arm.sdf").resolve())
    assert s.load_model_path() == str((tmp_path / "scenarios" / "my_box.sdf").resolve())
    with pytest.raises(ScenarioError, match=r"arm 'left': model file missing: model file not found: "
                                            r"'robots/arm.sdf' \(relative to '.*scenarios'\)"):
        load_scenario(write(tmp_path / "scenarios", _with_arm_model("robots/arm.sdf"), "t.yaml"))


def test_a_python_scenario_resolves_relative_paths_in_the_current_directory(tmp_path, monkeypatch):
    from coop_drake.config.model_files import model_path

    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "arm.sdf").write_text(open(model_path("iiwa14.sdf")).read())
    s = Scenario(arms=[ArmSpec(name="a", model="robots/arm.sdf")])
    monkeypatch.chdir(tmp_path)
    assert s.validate().arm_model_path(0) == str((tmp_path / "robots" / "arm.sdf").resolve())
    monkeypatch.chdir(tmp_path / "robots")
    with pytest.raises(ScenarioError, match="model file missing: model file not found: 'robots/arm.sdf'"):
        s.validate()


def test_packages_mapping_is_relative_to_the_yaml_file(tmp_path, monkeypatch):
    from coop_drake.config.model_files import PACKAGE_PATH_ENV

    monkeypatch.delenv(PACKAGE_PATH_ENV, raising=False)
    folder = _own_package(tmp_path / "pkgs")
    (tmp_path / "scenarios").mkdir()
    path = write(tmp_path / "scenarios", _with_arm_model("package://my_robots/sdf/arm.sdf",
                                                         "packages: {my_robots: ../pkgs/my_robots}\n"))
    monkeypatch.chdir(folder)
    s = load_scenario(path)
    assert s.packages == {"my_robots": "../pkgs/my_robots"}
    assert s.package_folders() == {"my_robots": str(folder.resolve())}
    assert s.arm_model_path(0) == str((folder / "sdf" / "arm.sdf").resolve())


def test_a_package_url_stays_inside_its_package(tmp_path, monkeypatch):
    """``package://NAME/PATH`` names a file of the package: a PATH that climbs out of the
    package's folder with '..' is refused, naming the URL, where it leads and the package's
    folder — although the file exists. A symbolic link inside the package (colcon's
    ``--symlink-install`` makes them) is the package's own and resolves."""
    from coop_drake.config.model_files import PACKAGE_PATH_ENV, model_path

    monkeypatch.delenv(PACKAGE_PATH_ENV, raising=False)
    folder = _own_package(tmp_path / "pkgs")
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "arm.sdf").write_text(open(model_path("iiwa14.sdf")).read())
    packages = "packages: {my_robots: pkgs/my_robots}\n"
    url = "package://my_robots/../../outside/arm.sdf"
    expected = (r"model file missing: '" + re.escape(url) + r"' does not resolve inside its package: it leads to '"
                + re.escape(str(outside / "arm.sdf")) + r"', outside the folder .* of package 'my_robots'")
    with pytest.raises(ScenarioError, match=expected):
        load_scenario(write(tmp_path, _with_arm_model(url, packages)))
    (folder / "sdf" / "linked").symlink_to(outside, target_is_directory=True)
    s = load_scenario(write(tmp_path, _with_arm_model("package://my_robots/sdf/linked/arm.sdf", packages), "t.yaml"))
    assert s.arm_model_path(0) == str((outside / "arm.sdf").resolve())


def test_package_path_environment_variable(tmp_path, monkeypatch):
    from coop_drake.config.model_files import PACKAGE_PATH_ENV, environment_packages

    folder = _own_package(tmp_path / "deep" / "below")
    other = _own_package(tmp_path / "second", "my_robots")  # the same name later on the path: the first wins
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.setenv(PACKAGE_PATH_ENV, os.pathsep.join([str(empty), str(tmp_path / "deep"), "", str(other.parent)]))
    assert environment_packages() == {"my_robots": str(folder.resolve())}  # found by crawling downward
    s = load_scenario(write(tmp_path, _with_arm_model("package://my_robots/sdf/arm.sdf")))
    assert s.arm_model_path(0) == str((folder / "sdf" / "arm.sdf").resolve())
    # A scenario's own `packages:` entry replaces the environment's package of that name.
    s = load_scenario(write(tmp_path, _with_arm_model("package://my_robots/sdf/arm.sdf",
                                                      "packages: {my_robots: second/my_robots}\n"), "t.yaml"))
    assert s.arm_model_path(0) == str((other / "sdf" / "arm.sdf").resolve())
    # An entry that is not a folder is skipped (and logged): the scenario's own entry still resolves.
    monkeypatch.setenv(PACKAGE_PATH_ENV, str(tmp_path / "nowhere"))
    assert s.validate().arm_model_path(0) == str((other / "sdf" / "arm.sdf").resolve())


def test_package_errors_name_what_is_known_and_searched(tmp_path, monkeypatch):
    from coop_drake.config.model_files import PACKAGE_PATH_ENV
    from coop_drake.errors import MissingPackageError

    monkeypatch.delenv(PACKAGE_PATH_ENV, raising=False)
    folder = _own_package(tmp_path)
    head = "packages: {my_robots: my_robots}\n"
    with pytest.raises(MissingPackageError, match=r"arm 'left': 'package://robots/sdf/arm.sdf': unknown package "
                                                  r"'robots'; known packages: drake, drake_models, my_robots"):
        load_scenario(write(tmp_path, _with_arm_model("package://robots/sdf/arm.sdf", head)))
    searched = str(folder.resolve() / "arm.sdf")
    with pytest.raises(ScenarioError, match=r"arm 'left': model file missing: 'package://my_robots/arm.sdf' does not "
                                            r"resolve: package 'my_robots' is the folder .*, and it has no file "
                                            rf"'arm.sdf' \(searched '{searched}'\)"):
        load_scenario(write(tmp_path, _with_arm_model("package://my_robots/arm.sdf", head)))
    with pytest.raises(MissingPackageError,
                       match=r"packages.my_robots: folder 'nope' does not exist \(looked for '.*nope'\)"):
        load_scenario(write(tmp_path,
                            _with_arm_model("package://my_robots/sdf/arm.sdf", "packages: {my_robots: nope}\n")))
    with pytest.raises(ScenarioError, match=r"arm 'left': model reference 'model://my_robots/sdf/arm.sdf': the URL "
                                            r"scheme 'model://' is not supported"):
        load_scenario(write(tmp_path, _with_arm_model("model://my_robots/sdf/arm.sdf", head)))


@pytest.mark.parametrize(
    "head, match",
    [
        ("packages: [my_robots]\n", r"packages must be a mapping \(key: value\), got \['my_robots'\]"),
        ("packages: {my_robots: [a]}\n", r"packages\.my_robots must be a string"),
        ("base_dir: /tmp\n", r"'base_dir' is not a key of a scenario file: it is set by the loader"),
    ],
)
def test_packages_and_loader_fields_in_yaml(tmp_path, head, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario(write(tmp_path, head + GOOD))


def test_package_urls_in_xml_comments_are_not_checked(tmp_path, monkeypatch):
    from coop_drake.config.model_files import PACKAGE_PATH_ENV, check_package_references

    monkeypatch.delenv(PACKAGE_PATH_ENV, raising=False)
    arm = _own_package(tmp_path) / "sdf" / "arm.sdf"
    text = arm.read_text()
    arm.write_text(text + "<!-- was package://old_robots/mesh.obj -->\n")
    check_package_references(str(arm), {})
    arm.write_text(text + "<!-- a --><uri>package://old_robots/mesh.obj</uri><!-- b -->\n")
    with pytest.raises(ScenarioError,
                       match=r"arm.sdf' refers to 'package://old_robots/mesh.obj': unknown package 'old_robots'"):
        check_package_references(str(arm), {})


# --- no value silently reinterpreted (issue 13) ---------------------------------------------


@pytest.mark.parametrize("text", ["", "\n", "# only a comment\n"])
def test_an_empty_file_is_named(tmp_path, text):
    path = write(tmp_path, text, name="empty.yaml")
    with pytest.raises(ScenarioError, match=r"empty.yaml: the file is empty .*'load:' and 'arms:'"):
        load_scenario(path)


@pytest.mark.parametrize(
    "old, new, key, line, first",
    [
        ("time_step: 0.001\n", "time_step: 0.001\ntime_step: 0.002\n", "time_step", 4, 3),  # top level
        ("    nominal_q:", "    model: iiwa14.sdf\n    nominal_q:", "model", 10, 7),  # inside arms[0]
        ("rpy_deg: [0, 90, 0]}", "rpy_deg: [0, 90, 0], xyz: [0, 0, 0]}", "xyz", 9, 9),  # a flow mapping
    ],
)
def test_a_duplicated_key_is_named_with_its_line(tmp_path, old, new, key, line, first):
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ScenarioError,
                       match=rf"s.yaml: line {line}: duplicate key '{key}' \(first given on line {first}\)"):
        load_scenario(path)


def test_yaml_merge_keys_may_still_be_overridden(tmp_path):
    text = GOOD.replace("name: tiny\n", "name: tiny\nposes: &p {xyz: [0, 0, 0.95], rpy_deg: [0, 0, 0]}\n")
    text = text.replace("initial_pose: {xyz: [0, 0, 0.95], rpy_deg: [0, 0, 0]}",
                        "initial_pose: {<<: *p, xyz: [0, 0, 0.9]}")
    with pytest.raises(ScenarioError, match="unknown key 'poses'"):  # merging itself is fine; 'poses' is not a key
        load_scenario(write(tmp_path, text))


@pytest.mark.parametrize(
    "load, missing",
    [(None, "'load:'"), ("load:\n", "'load.model'"), ("load: {body: load}\n", "'load.model'")],
)
def test_the_load_is_required_in_a_file(tmp_path, load, missing):
    line = "load: {model: box_load.sdf, body: load, initial_pose: {xyz: [0, 0, 0.95], rpy_deg: [0, 0, 0]}}\n"
    assert line in GOOD
    path = write(tmp_path, GOOD.replace(line, load or ""))
    with pytest.raises(ScenarioError, match=rf"s.yaml: {missing} is required: a scenario file names its load's model"):
        load_scenario(path)


@pytest.mark.parametrize(
    "nominal_q, match",
    [
        (
            "[0, -0.09, 0, -2.5, 0, 0.44, 0]",
            r"arm 'left'.nominal_q\[3\] = -2.5 rad for joint 'iiwa_joint_4' is outside the joint's limits "
            r"\[-2.0944, 2.0944\] rad",
        ),
        (
            "[3.0, -0.09, 0, -1.2, 0, 0.44, 0]",
            r"arm 'left'.nominal_q\[0\] = 3 rad for joint 'iiwa_joint_1' is outside the joint's limits "
            r"\[-2.9671, 2.9671\] rad",
        ),
        (
            "[0, -0.09, 0, -1.2, 0, 0.44]",
            r"arm 'left'.nominal_q has 6 entries but the arm .* has 7 joints: iiwa_joint_1, ",
        ),
    ],
)
def test_nominal_q_is_checked_against_the_joint_limits(tmp_path, nominal_q, match):
    path = write(tmp_path, GOOD.replace("[0, -0.09, 0, -1.2, 0, 0.44, 0]", nominal_q))
    with pytest.raises(ScenarioError, match=match):
        load_scenario(path)
    arms = [ArmSpec(name="a", base_pose=Pose([-0.6, 0, 0]), nominal_q=[0.0, 0.0, 0.0, 2.1, 0.0, 0.0, 0.0]),
            ArmSpec(name="b", base_pose=Pose([0.6, 0, 0]))]
    with pytest.raises(ScenarioError, match=r"arm 'a'.nominal_q\[3\] = 2.1 rad for joint 'iiwa_joint_4'"):
        base(arms=arms).validate()  # a Scenario built in Python too
    arms[0].nominal_q[3] = 2.0944  # on the limit: accepted
    base(arms=arms).validate()


def test_the_checked_joint_order_is_the_arm_plants():
    """The config layer reads the limits from its own parse of the model (base floating):
    the same joints, in the same order and with the same limits as the arm's plant."""
    from coop_drake.config.model_checks import _model_info
    from coop_drake.plant.cooperative_plant import arm_controller_plant
    from coop_drake.plant.joint_limits import arm_joint_limits

    sc = load_scenario("two_iiwa_box")
    info = _model_info(sc.arm_model_path(0), "", sc.package_folders(), "test")
    limits = arm_joint_limits(arm_controller_plant(sc, 0), sc.arms[0].name)
    assert [p[:3] for p in info.positions] == [(lim.joint, lim.position_lower, lim.position_upper) for lim in limits]


@pytest.mark.parametrize(
    "estimate, match",
    [
        ("{arm_error: 5.0}", r"controller.initial_estimate.arm_error must be in \(-1, 1\), got 5: .* -4 for every "
                             r"odd-numbered body"),
        ("{arm_error: -1.0}", r"controller.initial_estimate.arm_error must be in \(-1, 1\), got -1: .* 0 for every "
                              r"even-numbered body"),
        ("{load_mass_error: -1.0}", r"controller.initial_estimate.load_mass_error must be > -1, got -1"),
        ("{load_inertia_error: -1.5}", r"controller.initial_estimate.load_inertia_error must be > -1, got -1.5"),
    ],
)
def test_initial_estimate_range_is_checked_on_load(tmp_path, estimate, match):
    path = write(tmp_path, GOOD + f"controller: {{initial_estimate: {estimate}}}\n")
    with pytest.raises(ScenarioError, match=r"scenario 'tiny': " + match):
        load_scenario(path)


def test_initial_estimate_inside_the_range_loads(tmp_path):
    path = write(tmp_path, GOOD + "controller: {initial_estimate: {arm_error: 0.99, load_mass_error: -0.99, "
                                  "load_inertia_error: -0.99}}\n")
    assert load_scenario(path).controller.initial_estimate.arm_error == 0.99


@pytest.mark.parametrize("time_step, tolerated", [(MAX_TIME_STEP, True), (2 * MAX_TIME_STEP, False)])
def test_the_largest_time_step_is_what_the_closed_chain_tolerates(time_step, tolerated, monkeypatch):
    """two_iiwa_box over 1 s: at MAX_TIME_STEP the arms' load poses stay within 20 µm of each
    other (measured 11 µm; the run stops at 1 mm); at twice that step the closed chain drifts
    past the 1 mm stop bound (measured 1.5 mm at 0.88 s), which is why it is refused."""
    import math

    import coop_drake.config.scenario as scenario_module
    from coop_drake.app.simulation import build_simulation, run_simulation

    sc = load_scenario("two_iiwa_box")
    sc.time_step = time_step
    monkeypatch.setattr(scenario_module, "MAX_TIME_STEP", 0.01)  # the plant validates again: allow the larger step
    # both stops off: the drift itself is measured (at 4 ms the per-joint torque stop, 5 × a wrist
    # joint's 40 N·m, would end the run before the drift passes 1 mm)
    log = run_simulation(build_simulation(sc), 1.0, max_grasp_drift=math.inf, max_torque=math.inf)
    drift = float(np.max(log["load_pose_disagreement"].values[:, 0]))
    if tolerated:
        assert log.status == "completed" and drift < 2e-5, (log.status, drift)
    else:
        assert drift > 1e-3, drift
