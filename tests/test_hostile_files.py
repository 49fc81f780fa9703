"""Hostile scenario files, YAML, model files, package URLs, ``simulate`` / ``check`` arguments and the
Python API (issue 25): cases replayed by :mod:`hostile`, the API's by :func:`test_api_refuses`."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from hostile import CHILD_START_S, CLI, Case, check_ids, replay

import coop_drake
from coop_drake.app import exit_codes
from coop_drake.config.model_files import models_dir, scenario_path

#: A YAML alias bomb: ten levels, each nine aliases of the one before (9^10 values expanded).
ALIAS_BOMB = "a0: &a0 [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 10))

CASES = [
    Case("scenario-not-utf8", ("check", "{dir}/bad.yaml"), exit_codes.BAD_INPUT,
         r"bad\.yaml.*not UTF-8.*byte 0x9f", files={"bad.yaml": b"a: \x9f\n"}),
    Case("scenario-is-a-folder", ("check", "{dir}/folder.yaml"), exit_codes.BAD_INPUT,
         r"folder\.yaml.*folder", files={"folder.yaml/x": "x"}),
    Case("scenario-missing", ("check", "{dir}/absent.yaml"), exit_codes.BAD_INPUT, r"absent\.yaml"),
    Case("scenario-alias-bomb", ("check", "{dir}/bomb.yaml"), exit_codes.BAD_INPUT,
         r"bomb\.yaml: line \d+: its aliases .* expand to more than", files={"bomb.yaml": ALIAS_BOMB}),
    Case("scenario-nested-20000", ("check", "{dir}/deep.yaml"), exit_codes.BAD_INPUT,
         r"deep\.yaml: line 1: nested more than 64 levels", files={"deep.yaml": "a: " + "[" * 20000 + "]" * 20000}),
    Case("scenario-too-large", ("check", "{dir}/big.yaml"), exit_codes.BAD_INPUT,
         r"big\.yaml: \d+ bytes, more than the 1048576", files={"big.yaml": "# " + "x" * (1024 * 1024) + "\n"}),
    Case("scenario-invalid-yaml", ("check", "{dir}/bad.yaml"), exit_codes.BAD_INPUT,
         r"bad\.yaml: not valid YAML", files={"bad.yaml": "a: [1, 2\n"}),
    Case("scenario-empty", ("check", "{dir}/empty.yaml"), exit_codes.BAD_INPUT,
         r"empty\.yaml: the file is empty", files={"empty.yaml": ""}),
    Case("scenario-duplicate-key", ("check", "{dir}/dup.yaml"), exit_codes.BAD_INPUT,
         r"dup\.yaml: line 2: duplicate key 'load'", files={"dup.yaml": "load: {}\nload: {}\n"}),
]


#: The default scenario's text; :func:`scenario` edits it.
BASE = Path(scenario_path("two_iiwa_box")).read_text()
IIWA = (models_dir() / "iiwa14.sdf").read_text()
BOX = (models_dir() / "box_load.sdf").read_text()
#: A package 'mypkg' in the folder pkg/ (its manifest and the iiwa model), and a file outside it.
PACKAGE = {"pkg/package.xml": '<?xml version="1.0"?><package format="2"><name>mypkg</name></package>',
           "pkg/arm.sdf": IIWA, "pkg/sub/readme.txt": "a folder of the package", "outside.sdf": IIWA,
           "pkg/box.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "outside.obj": "v 0 0 0\n"}


def scenario(arm_model: str | None = None, load_model: str | None = None, tail: str = "", **edits: str) -> str:
    """The default scenario with its arms' (and load's) model replaced, ``old=new`` text edits
    (keys are looked up in :data:`EDITS`), and ``tail`` appended (e.g. ``packages:``)."""
    text = BASE
    if arm_model is not None:
        text = text.replace("model: iiwa14.sdf", f"model: {json.dumps(arm_model)}")
    if load_model is not None:
        text = text.replace("model: box_load.sdf", f"model: {json.dumps(load_model)}")
    for key, new in edits.items():
        old = EDITS[key]
        assert old in text, old
        text = text.replace(old, new)
    return text + tail


EDITS = {"displacement": "displacement: [0.08, 0.05, 0.06]", "rotation": "rotation_deg: [8.0, -6.0, 10.0]",
         "move_time": "move_time: 2.5", "kind": "kind: point_to_point", "gravity": "gravity: [0.0, 0.0, -9.81]",
         "duration": "duration: 6.0"}
WITH_PACKAGE = "packages: {mypkg: pkg}\n"


def package_case(id: str, url: str, message: str, *, arm: bool = True) -> Case:
    """``check`` of the default scenario whose arms' model is ``url`` (with the package mypkg)."""
    return Case(id, ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT, message,
                files={**PACKAGE, "s.yaml": scenario(url, tail=WITH_PACKAGE)})


def mesh_case(id: str, uri: str, message: str) -> Case:
    """``check`` of the default scenario whose load model has a visual mesh at ``uri``."""
    mesh = f'<visual name="mesh"><geometry><mesh><uri>{uri}</uri></mesh></geometry></visual>'
    return Case(id, ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT, message,
                files={**PACKAGE, "box.sdf": BOX.replace("</visual>", "</visual>" + mesh, 1),
                       "s.yaml": scenario(load_model="box.sdf", tail=WITH_PACKAGE)})


def model_file_case(id: str, content, message: str) -> Case:
    """``check`` of the default scenario whose arms' model file arm.sdf holds ``content``."""
    return Case(id, ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT, message,
                files={"arm.sdf": content, "s.yaml": scenario("arm.sdf")})


def _sparse(path: Path, size: int) -> None:
    """A file of ``size`` bytes that takes no disk space (a hole)."""
    with open(path, "wb") as f:
        f.truncate(size)


def trajectory_case(id: str, command: str, message: str, **edits: str) -> Case:
    """``check`` or ``simulate --no-check`` of the default scenario with a trajectory edit."""
    argv = ("check", "{dir}/s.yaml") if command == "check" else (
        "simulate", "{dir}/s.yaml", "--no-check", "--quiet", "--output", "{dir}/out")
    return Case(id, argv, exit_codes.BAD_INPUT, message, files={"s.yaml": scenario(**edits)})


#: Joint 1 of each arm limited to ±0.02 rad: in 1.5 s the default motion drives the right arm's beyond (the
#: pre-flight's 'upper position limit crossed' at t = 1.36 s); a run with --no-check stops it at the limit.
TIGHT_IIWA = IIWA.replace("<limit><lower>-2.9671</lower><upper>2.9671</upper><effort>320</effort>",
                          "<limit><lower>-0.02</lower><upper>0.02</upper><effort>320</effort>", 1)
BEYOND_LIMITS = {"tight.sdf": TIGHT_IIWA, "s.yaml": scenario("tight.sdf", duration="duration: 1.5")}

CASES += [
    # package:// URLs stay inside their package; only the documented schemes (issue 25 item 5)
    package_case("package-url-double-slash", "package://mypkg//etc/passwd",
                 r"arm 'left': .*'package://mypkg//etc/passwd' does not resolve inside its package: it leads to "
                 r"'/etc/passwd', outside the folder"),
    package_case("package-url-dotdot", "package://mypkg/../outside.sdf",
                 r"'package://mypkg/\.\./outside\.sdf' does not resolve inside its package: it leads to "
                 r"'{dir}/outside\.sdf', outside the folder"),
    package_case("package-url-percent-dotdot", "package://mypkg/%2e%2e/outside.sdf",
                 r"'package://mypkg/%2e%2e/outside\.sdf' does not resolve: .* has no file .*'%' escapes are not "
                 r"decoded"),
    package_case("package-url-backslash", "package://mypkg/..\\outside.sdf",
                 r"does not resolve: package 'mypkg' .*a backslash is not a path separator"),
    package_case("package-url-no-name", "package:///arm.sdf",
                 r"arm 'left': 'package:///arm\.sdf' names no package: a package URL is package://NAME/PATH"),
    package_case("package-url-no-path", "package://mypkg",
                 r"arm 'left': 'package://mypkg' names no file of package 'mypkg'"),
    package_case("package-url-folder", "package://mypkg/sub",
                 r"arm 'left': 'package://mypkg/sub' names the folder '.*pkg/sub' of package 'mypkg', not a file"),
    package_case("package-unknown", "package://nopkg/arm.sdf",
                 r"arm 'left': 'package://nopkg/arm\.sdf': unknown package 'nopkg'; known packages: .*mypkg"),
    package_case("model-ref-http", "http://example.com/arm.sdf",
                 r"arm 'left': model reference 'http://example\.com/arm\.sdf': the URL scheme 'http://' is not "
                 r"supported"),
    package_case("model-ref-https", "https://example.com/arm.sdf", r"the URL scheme 'https://' is not supported"),
    package_case("model-ref-file", "file:///etc/passwd",
                 r"model reference 'file:///etc/passwd': the URL scheme 'file://' is not supported"),
    package_case("model-ref-model-scheme", "model://mypkg/arm.sdf", r"the URL scheme 'model://' is not supported"),
    package_case("model-ref-upper-case-scheme", "PACKAGE://mypkg/arm.sdf",
                 r"the URL scheme 'PACKAGE://' is not supported \(URL schemes are lower case\)"),
    Case("packages-name-differs", ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT,
         r"packages\.mypkg: folder 'pkg' holds the package 'other' \(its package\.xml\), not 'mypkg'",
         files={**PACKAGE, "pkg/package.xml": '<package format="2"><name>other</name></package>',
                "s.yaml": scenario("package://mypkg/arm.sdf", tail=WITH_PACKAGE)}),
    Case("packages-folder-missing", ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT,
         r"packages\.mypkg: folder 'nothere' does not exist",
         files={"s.yaml": scenario("package://mypkg/arm.sdf", tail="packages: {mypkg: nothere}\n")}),
    # URLs inside model files (meshes, includes)
    mesh_case("mesh-url-http", "http://example.com/box.obj",
              r"load .*model file '{dir}/box\.sdf' refers to 'http://example\.com/box\.obj': the URL scheme "
              r"'http://' is not supported in a model file"),
    mesh_case("mesh-url-file", "file:///etc/passwd", r"refers to 'file:///etc/passwd': the URL scheme 'file://'"),
    mesh_case("mesh-url-model-escape", "model://mypkg/../../outside.obj",
              r"refers to 'model://mypkg/\.\./\.\./outside\.obj' does not resolve inside its package"),
    mesh_case("mesh-url-package-escape", "package://mypkg/../outside.obj",
              r"refers to 'package://mypkg/\.\./outside\.obj' does not resolve inside its package"),
    mesh_case("mesh-url-package-no-name", "package:///box.obj",
              r"model file '{dir}/box\.sdf' refers to 'package:///box\.obj' names no package"),
    mesh_case("mesh-url-package-no-path", "package://mypkg",
              r"model file '{dir}/box\.sdf' refers to 'package://mypkg' names no file of package 'mypkg'"),
    mesh_case("mesh-url-package-missing-file", "package://mypkg/nope.obj",
              r"refers to 'package://mypkg/nope\.obj' does not resolve: package 'mypkg' .* has no file 'nope\.obj'"),
    # model files: a folder, empty, not UTF-8, not XML, missing
    Case("model-path-is-a-folder", ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT,
         r"arm 'left': model file path 'robots/arm\.sdf' \(relative to '{dir}'\) is a folder, not a model file",
         files={"robots/arm.sdf/x": "x", "s.yaml": scenario("robots/arm.sdf")}),
    model_file_case("model-file-empty", "", r"arm 'left' .*model file '{dir}/arm\.sdf' is empty"),
    model_file_case("model-file-blank", "\n  \n", r"model file '{dir}/arm\.sdf' is empty"),
    model_file_case("model-file-not-utf8", b"<?xml version='1.0'?><sdf>\xe9\xff</sdf>",
                    r"model file '{dir}/arm\.sdf' is not UTF-8 text \(byte 0xe9 at offset 26\)"),
    model_file_case("model-file-binary", bytes(range(256)), r"model file '{dir}/arm\.sdf' is not UTF-8 text"),
    model_file_case("model-file-not-xml", "hello, world\n",
                    r"model file '{dir}/arm\.sdf' is not valid XML at line 1, column 1"),
    model_file_case("model-file-truncated", IIWA[: len(IIWA) // 2],
                    r"model file '{dir}/arm\.sdf' is not valid XML at line \d+"),
    model_file_case("model-file-nested-200000", "<sdf version='1.9'><model name='m'>" + "<a>" * 200_000
                    + "</a>" * 200_000 + "</model></sdf>",
                    r"model file '{dir}/arm\.sdf' cannot be parsed: .*Element nesting is too deep"),
    model_file_case("model-file-too-large", lambda path: _sparse(path, 65 * 2**20),
                    r"model file '{dir}/arm\.sdf' is 68157440 bytes, more than the 67108864 bytes \(64 MiB\)"),
    Case("model-file-missing", ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT,
         r"arm 'left': model file missing: model file not found: 'robots/arm\.sdf'",
         files={"s.yaml": scenario("robots/arm.sdf")}),
    # the trajectory under the file's field names (issue 25 item 6)
    trajectory_case("trajectory-displacement-inf", "check",
                    r"trajectory\.displacement\[0\] must be a finite number, got inf",
                    displacement="displacement: [.inf, 0.05, 0.06]"),
    trajectory_case("trajectory-displacement-inf-simulate", "simulate",
                    r"^coop-drake simulate: scenario 'two_iiwa_box': trajectory\.displacement\[0\] must be a finite "
                    r"number, got inf", displacement="displacement: [.inf, 0.05, 0.06]"),
    Case("simulate-bad-scenario-keeps-previous-run", ("simulate", "{dir}/s.yaml", "--quiet", "--output", "{dir}/out"),
         exit_codes.BAD_INPUT, r"trajectory\.displacement\[1\] must be a finite number, got -inf",
         files={"out/log.npz": b"the previous run's log", "out/summary.json": "{}\n",
                "s.yaml": scenario(displacement="displacement: [0.0, -.inf, 0.0]")},
         unchanged=("out/log.npz", "out/summary.json")),
    trajectory_case("trajectory-displacement-nan-simulate", "simulate",
                    r"trajectory\.displacement\[2\] must be a finite number, got nan",
                    displacement="displacement: [0.0, 0.05, .nan]"),
    trajectory_case("trajectory-displacement-two-values", "check",
                    r"trajectory\.displacement needs 3 values, got 2", displacement="displacement: [0.05, 0.06]"),
    trajectory_case("trajectory-rotation-inf", "check", r"trajectory\.rotation_deg\[1\] must be a finite number",
                    rotation="rotation_deg: [8.0, -.inf, 10.0]"),
    trajectory_case("trajectory-move-time-zero", "simulate", r"trajectory\.move_time must be > 0",
                    move_time="move_time: 0"),
    trajectory_case("trajectory-move-time-inf", "check", r"trajectory\.move_time must be a finite number, got inf",
                    move_time="move_time: .inf"),
    trajectory_case("trajectory-kind-unknown", "check", r"trajectory\.kind must be one of point_to_point, periodic",
                    kind="kind: teleport"),
    trajectory_case("gravity-nan", "check", r"gravity must be 3 finite numbers, got \[nan",
                    gravity="gravity: [.nan, 0, 0]"),
    trajectory_case("scenario-duration-text", "check", r"s\.yaml: duration must be a number, got 'six'",
                    duration="duration: six"),
    # the controller and faults sections
    Case("controller-joint-damping-nan", ("simulate", "{dir}/s.yaml", "--no-check", "--quiet", "--output", "{dir}/out"),
         exit_codes.BAD_INPUT, r"^coop-drake simulate: scenario 'two_iiwa_box': controller\.joint_damping\[2\] is NaN",
         files={"s.yaml": BASE.replace("joint_damping: [40.0, 40.0, 20.0,", "joint_damping: [40.0, 40.0, .nan,")}),
    Case("controller-internal-force-inf", ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT,
         r"^coop-drake check: pre-flight replay: controller\.internal_force.* contains NaN or Inf \(first at entry",
         files={"s.yaml": BASE.replace("- [10.0, 0.0, 0.0, 0.0, 0.0, 0.0]", "- [.inf, 0.0, 0.0, 0.0, 0.0, 0.0]")}),
    Case("controller-gamma-inf", ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT,
         r"controller\.gamma must be > 0 and finite, got inf",
         files={"s.yaml": BASE.replace("gamma: 2.0", "gamma: .inf")}),
    Case("faults-wrench-noise-nan", ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT,
         r"scenario 'two_iiwa_box': faults\.wrench_noise_std\[1\] is NaN",
         files={"s.yaml": BASE + "faults: {wrench_noise_std: [0.0, .nan]}\n"}),
    Case("faults-payload-factor-without-time", ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT,
         r"faults\.payload_mass_factor is 2 but payload_change_time is -1 \(< 0: no change\)",
         files={"s.yaml": BASE + "faults: {payload_mass_factor: 2.0}\n"}),
    # YAML
    Case("scenario-python-tag", ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT,
         r"s\.yaml: not valid YAML at line \d+, column \d+: could not determine a constructor for the tag",
         files={"s.yaml": scenario(duration="duration: !!python/object/apply:os.system ['echo hi']")}),
    Case("scenario-two-documents", ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT,
         r"s\.yaml: not valid YAML at line \d+.*expected a single document", files={"s.yaml": BASE + "---\nname: x\n"}),
    Case("scenario-top-level-list", ("check", "{dir}/s.yaml"), exit_codes.BAD_INPUT,
         r"s\.yaml: the top level must be a mapping", files={"s.yaml": "- a\n- b\n"}),
    # simulate / check arguments
    Case("simulate-duration-nan", ("simulate", "--duration", "nan", "--output", "{dir}/out"), exit_codes.BAD_INPUT,
         r"^coop-drake simulate: --duration must be a finite number of seconds > 0, got nan"),
    Case("simulate-duration-negative", ("simulate", "--duration", "-1", "--output", "{dir}/out"),
         exit_codes.BAD_INPUT, r"--duration must be a finite number of seconds > 0, got -1"),
    Case("simulate-duration-text", ("simulate", "--duration", "two", "--output", "{dir}/out"), exit_codes.BAD_INPUT,
         r"argument --duration: invalid float value: 'two'"),
    Case("check-duration-inf", ("check", "--duration", "inf"), exit_codes.BAD_INPUT,
         r"^coop-drake check: --duration must be a finite number of seconds > 0, got inf"),
    Case("simulate-output-is-a-file", ("simulate", "--duration", "0.01", "--output", "{dir}/f"),
         exit_codes.OUTPUT_ERROR, r"output folder {dir}/f exists and is a file", files={"f": "keep me"},
         unchanged=("f",)),
    Case("check-json-is-a-folder", ("check", "--json", "{dir}/d"), exit_codes.OUTPUT_ERROR,
         r"--json file {dir}/d is a folder", files={"d/x": "keep me"}, unchanged=("d/x",)),
    Case("check-json-is-the-scenario", ("check", "{dir}/s.yaml", "--json", "{dir}/s.yaml"), exit_codes.OUTPUT_ERROR,
         r"--json file {dir}/s\.yaml is the scenario file {dir}/s\.yaml: writing it would replace the scenario",
         files={"s.yaml": BASE}, unchanged=("s.yaml",)),
    Case("simulate-html-is-the-scenario", ("simulate", "s.yaml", "--output", "{dir}/out", "--html", "./s.yaml"),
         exit_codes.OUTPUT_ERROR, r"--html file \./s\.yaml is the scenario file {dir}/s\.yaml",
         files={"s.yaml": BASE}, unchanged=("s.yaml",)),
    Case("simulate-unknown-scenario", ("simulate", "no_such_scenario", "--output", "{dir}/out"),
         exit_codes.BAD_INPUT, r"no shipped scenario named 'no_such_scenario'; shipped scenarios: .*two_iiwa_box"),
    # beyond the joints' limits: refused by the pre-flight, or said when it is skipped (issue 25 item 6)
    Case("check-beyond-position-limits", ("check", "{dir}/s.yaml"), exit_codes.REFUSED,
         r"^coop-drake check: scenario 'two_iiwa_box': the pre-flight replay found 1 problem\(s\): arm 'right', "
         r"joint 'iiwa_joint_1': upper position limit crossed: q = 0\.05\d* rad at t = 1\.3\d* s",
         files=BEYOND_LIMITS, seconds=20, slow=True),
    Case("simulate-beyond-position-limits", ("simulate", "{dir}/s.yaml", "--quiet", "--output", "{dir}/out"),
         exit_codes.REFUSED, r"pre-flight: .* exceeds 1 joint limit\(s\), so the run was not started: arm 'right', "
         r"joint 'iiwa_joint_1': upper position limit crossed.*\(--no-check runs it anyway\)",
         files=BEYOND_LIMITS, seconds=20, slow=True),
    Case("simulate-no-check-beyond-position-limits",
         ("simulate", "{dir}/s.yaml", "--no-check", "--quiet", "--output", "{dir}/out"), exit_codes.COMPLETED,
         r"^coop-drake simulate: warning: the run reached joint limits \(the pre-flight replay was skipped: "
         r"--no-check\): position limit of right/iiwa_joint_1; see summary\.json",
         files=BEYOND_LIMITS, seconds=60, slow=True,
         after=lambda d: _assert_summary_names(d / "out" / "summary.json", ["right/iiwa_joint_1"])),
]


def _assert_summary_names(path: Path, joints: list[str]) -> None:
    summary = json.loads(path.read_text())
    assert summary["joints_at_position_limit"] == joints, summary["joints_at_position_limit"]
    assert summary["preflight"]["ran"] is False, summary["preflight"]


def test_case_ids_are_unique():
    check_ids(CASES)


@pytest.mark.parametrize("case", [c.param() for c in CASES])
def test_hostile(case, tmp_path):
    replay(case, tmp_path)


# --------------------------------------------------------------------------------------
# The Python API: arguments of the wrong type or value, refused naming the argument (issue 25 item 6).
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def built():
    """The default scenario and its built simulation (once for the module)."""
    s = coop_drake.load_scenario("two_iiwa_box")
    return s, coop_drake.build_simulation(s)


def _replace(s, **fields):
    import dataclasses

    return dataclasses.replace(s, **fields)


#: (id, call(scenario, sim), exception, message): every public function of coop_drake.__all__ in this
#: area that takes user values (load_scenario, model_path, scenario_parser, build_simulation,
#: run_simulation, preflight_check, Scenario.validate / run_duration).
API_CASES = [
    ("load_scenario-int", lambda s, sim: coop_drake.load_scenario(42), TypeError,
     r"name_or_path must be a scenario name or a path, got 42 \(an int\)"),
    ("load_scenario-none", lambda s, sim: coop_drake.load_scenario(None), TypeError, r"name_or_path .* got None"),
    ("load_scenario-bytes", lambda s, sim: coop_drake.load_scenario(b"two_iiwa_box"), TypeError,
     r"name_or_path .* \(a bytes\)"),
    ("load_scenario-empty", lambda s, sim: coop_drake.load_scenario(""), FileNotFoundError,
     r"no shipped scenario named ''"),
    ("model_path-int", lambda s, sim: coop_drake.model_path(42), TypeError, r"model_path: name must be a string"),
    ("model_path-base_dir", lambda s, sim: coop_drake.model_path("a/b.sdf", base_dir=3), TypeError,
     r"model_path: base_dir must be a string or a path, got 3"),
    ("model_path-packages", lambda s, sim: coop_drake.model_path("package://a/b", packages=[1]), TypeError,
     r"model_path: packages must map package names to folders"),
    ("model_path-http", lambda s, sim: coop_drake.model_path("http://x/arm.sdf"), FileNotFoundError,
     r"the URL scheme 'http://' is not supported"),
    ("scenario_parser-not-a-scenario", lambda s, sim: coop_drake.scenario_parser(None, "two_iiwa_box"), TypeError,
     r"scenario must be a Scenario \(from load_scenario\), got 'two_iiwa_box' \(a str\)"),
    ("build_simulation-none", lambda s, sim: coop_drake.build_simulation(None), TypeError,
     r"scenario must be a Scenario \(from load_scenario\), got None"),
    ("build_simulation-name", lambda s, sim: coop_drake.build_simulation("two_iiwa_box"), TypeError,
     r"scenario must be a Scenario .* got 'two_iiwa_box' \(a str\)"),
    ("build_simulation-controller_config", lambda s, sim: coop_drake.build_simulation(s, controller_config={}),
     TypeError, r"controller_config must be a ControllerConfig or None, got \{\} \(a dict\)"),
    ("build_simulation-log_period", lambda s, sim: coop_drake.build_simulation(s, log_period=-0.01), ValueError,
     r"log_period must be a finite number of seconds > 0, got -0\.01"),
    ("run_simulation-string-duration", lambda s, sim: coop_drake.run_simulation(sim, "2"), TypeError,
     r"duration must be a finite number of seconds > 0, got '2'$"),
    ("run_simulation-bool-duration", lambda s, sim: coop_drake.run_simulation(sim, True), TypeError,
     r"duration must be a finite number of seconds > 0, got True$"),
    ("run_simulation-negative", lambda s, sim: coop_drake.run_simulation(sim, -1), ValueError,
     r"duration must be a finite number of seconds > 0, got -1"),
    ("run_simulation-nan", lambda s, sim: coop_drake.run_simulation(sim, math.nan), ValueError,
     r"duration .* got nan"),
    ("run_simulation-inf", lambda s, sim: coop_drake.run_simulation(sim, math.inf), ValueError,
     r"duration .* got inf"),
    ("run_simulation-not-a-simulation", lambda s, sim: coop_drake.run_simulation(s, 0.01), TypeError,
     r"sim must be a CooperativeSimulation \(from build_simulation\), got Scenario"),
    ("run_simulation-none", lambda s, sim: coop_drake.run_simulation(None, 0.01), TypeError, r"sim must be a "),
    ("run_simulation-progress", lambda s, sim: coop_drake.run_simulation(sim, 0.01, progress=3), TypeError,
     r"progress must be a function progress\(t, duration\) or None, got 3"),
    ("run_simulation-max_speed_ratio", lambda s, sim: coop_drake.run_simulation(sim, 0.01, max_speed_ratio="a"),
     TypeError, r"max_speed_ratio must be a number, got 'a'"),
    ("run_simulation-max_torque", lambda s, sim: coop_drake.run_simulation(sim, 0.01, max_torque="big"), TypeError,
     r"max_torque must be a number, got 'big'"),
    ("run_simulation-stream", lambda s, sim: coop_drake.run_simulation(sim, 0.01, stream=3), TypeError,
     r"stream must be a folder path or None, got 3"),
    ("run_simulation-chunk", lambda s, sim: coop_drake.run_simulation(sim, 0.01, chunk=0), ValueError,
     r"chunk must be a finite number of seconds > 0, got 0"),
    ("preflight_check-none", lambda s, sim: coop_drake.preflight_check(None), TypeError,
     r"scenario must be a Scenario"),
    ("preflight_check-duration", lambda s, sim: coop_drake.preflight_check(s, duration="2"), TypeError,
     r"pre-flight duration must be a finite number of seconds > 0, got '2'$"),
    ("Scenario-arms-int", lambda s, sim: _replace(s, arms=3).validate(), TypeError,
     r"scenario\.arms must be a list, got 3"),
    ("Scenario-time_step-text", lambda s, sim: _replace(s, time_step="0.001").validate(), TypeError,
     r"scenario\.time_step must be a number, got '0\.001' \(a str\)"),
    ("Scenario-nominal_q-text", lambda s, sim: _replace(s, arms=[_replace(s.arms[0], nominal_q=[0, "0"])]).validate(),
     TypeError, r"scenario\.arms\[0\]\.nominal_q\[1\] must be a number, got '0'"),
    ("Scenario-trajectory-none", lambda s, sim: _replace(s, trajectory=None).validate(), TypeError,
     r"scenario\.trajectory must be a TrajectoryConfig, got None"),
    ("Scenario-displacement-text", lambda s, sim: _replace(
        s, trajectory=_replace(s.trajectory, displacement="abc")).validate(), TypeError,
     r"scenario\.trajectory\.displacement must be a list, got 'abc'"),
    ("Scenario-displacement-inf", lambda s, sim: _replace(
        s, trajectory=_replace(s.trajectory, displacement=[math.inf, 0, 0])).validate(), ValueError,
     r"trajectory\.displacement\[0\] must be a finite number, got inf"),
    ("Scenario-packages-list", lambda s, sim: _replace(s, packages=["a"]).validate(), TypeError,
     r"scenario\.packages must be a mapping, got \['a'\]"),
    ("Scenario-gravity-text", lambda s, sim: _replace(s, gravity="down").validate(), TypeError,
     r"scenario\.gravity must be a list, got 'down'"),
    ("Scenario-run_duration-text", lambda s, sim: s.run_duration("2"), TypeError,
     r"duration must be a finite number of seconds > 0, got '2'"),
    ("record_replay-name", lambda s, sim: coop_drake.record_replay("two_iiwa_box", duration=0.1), TypeError,
     r"scenario must be a Scenario \(from load_scenario\), got 'two_iiwa_box'"),
    ("solve_initial_configuration-none", lambda s, sim: coop_drake.solve_initial_configuration(None), TypeError,
     r"scenario must be a Scenario \(from load_scenario\) or its PlantDescription, got None"),
]


def test_api_case_ids_are_unique():
    ids = [c[0] for c in API_CASES]
    assert len(ids) == len(set(ids))


@pytest.mark.parametrize("call, error, message", [pytest.param(*c[1:], id=c[0]) for c in API_CASES])
def test_api_refuses(built, call, error, message):
    scenario, sim = built
    with pytest.raises(error, match=message):
        call(scenario, sim)


def test_api_type_errors_are_value_errors_too(built):
    # callers that catch a bad value (ValueError) catch a value of the wrong type too
    with pytest.raises(ValueError, match=r"duration .* got '2'"):
        coop_drake.run_simulation(built[1], "2")


# --------------------------------------------------------------------------------------
# Ctrl-C twice during simulate: the second SIGINT arrives while the first one's outputs are being written.
# --------------------------------------------------------------------------------------
def _stream_status(folder: Path) -> dict | None:
    try:
        return json.loads((folder / "log.stream" / "status.json").read_text())
    except (OSError, ValueError):
        return None


def _wait(condition, seconds: float, what: str, proc) -> None:
    end = time.monotonic() + seconds
    while not condition():
        if proc.poll() is not None or time.monotonic() > end:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"{what} did not happen within {seconds} s; stderr: {proc.communicate()[1][-2000:]}")
        time.sleep(0.005)


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.3], ids=["second-sigint-at-once", "second-sigint-after-0.3s"])
def test_simulate_ctrl_c_twice_keeps_a_readable_log(tmp_path, delay):
    out = tmp_path / "out"
    proc = subprocess.Popen(CLI + ["simulate", "--duration", "30", "--quiet", "--output", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    _wait(lambda: (_stream_status(out) or {}).get("samples", 0) > 5, 30 + CHILD_START_S, "the run's start", proc)
    os.killpg(proc.pid, signal.SIGINT)  # the first Ctrl-C (to the process group, as a terminal sends it)
    _wait(lambda: (_stream_status(out) or {}).get("status") != "running", 10, "the run's end", proc)
    time.sleep(delay)
    os.killpg(proc.pid, signal.SIGINT)  # the second, while the outputs are being written
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("simulate did not end within 30 s of the second SIGINT")
    assert "Traceback" not in err, err
    assert proc.returncode == exit_codes.interrupted(signal.SIGINT), err
    last = [line for line in err.splitlines() if line.strip()][-1]
    # The last line names where the log is: log.npz (the outputs were finished, the second signal came
    # too late to matter; or it came while the outputs were written: log.npz is written first), or the
    # streamed log (the second signal came as the run ended, or before log.npz was written).
    npz, stream = out / "log.npz", out / "log.stream"
    assert last.startswith("coop-drake simulate: ") and "interrupted" in last, last
    if f"is in {npz}" in last:
        named = npz
    else:
        assert f"is kept in {stream} (coop_drake.load_log and coop-drake plot read it)" in last, last
        named = stream
    log = coop_drake.load_log(named)
    assert log.num_samples > 5 and log.interrupted, (log.num_samples, log.status)
