"""Poses in Drake's ``schema.Transform`` form (issue 17) beside ``{xyz, rpy_deg}``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coop_drake.config.model_files import scenario_path
from coop_drake.config.scenario import Pose, ScenarioError, load_scenario

SHIPPED = Path(scenario_path("two_iiwa_box")).read_text()
BASE = "base_pose: {xyz: [0.6, 0.0, 0.0], rpy_deg: [0.0, 0.0, 180.0]}"
assert BASE in SHIPPED


def _write(tmp_path, old: str, new: str) -> Path:
    text = SHIPPED.replace(old, new)
    assert text != SHIPPED
    path = tmp_path / "transform_form.yaml"
    path.write_text(text.replace("name: two_iiwa_box", "name: transform_form"))
    return path


@pytest.mark.parametrize("written", [
    "base_pose: {translation: [0.6, 0.0, 0.0], rotation: !Rpy {deg: [0.0, 0.0, 180.0]}}",
    "base_pose:\n      translation: [0.6, 0.0, 0.0]\n      rotation: !AngleAxis {angle_deg: 180.0, axis: [0, 0, 2]}",
], ids=["Rpy", "AngleAxis"])
def test_transform_form_gives_the_same_pose(tmp_path, written):
    shipped = load_scenario("two_iiwa_box")
    mine = load_scenario(_write(tmp_path, BASE, written))
    X_ref = shipped.arms[1].base_pose.to_rigid_transform()
    X = mine.arms[1].base_pose.to_rigid_transform()
    assert np.allclose(X.GetAsMatrix4(), X_ref.GetAsMatrix4(), atol=1e-12)
    assert mine.arms[1].base_pose.translation is None and mine.arms[1].base_pose.rotation is None


def test_transform_form_identity_and_translation_only(tmp_path):
    text = "initial_pose: {xyz: [0.0, 0.0, 0.95], rpy_deg: [0.0, 0.0, 0.0]}"
    mine = load_scenario(_write(tmp_path, text,
                                "initial_pose: {translation: [0.0, 0.0, 0.95], rotation: !Identity {}}"))
    assert mine.load.initial_pose.xyz == [0.0, 0.0, 0.95] and mine.load.initial_pose.rpy_deg == [0.0, 0.0, 0.0]
    mine = load_scenario(_write(tmp_path, text, "initial_pose: {translation: [0.0, 0.0, 0.95]}"))
    assert mine.load.initial_pose.xyz == [0.0, 0.0, 0.95]


@pytest.mark.parametrize("written, message", [
    ("base_pose: {xyz: [0.6, 0.0, 0.0], rotation: !Rpy {deg: [0.0, 0.0, 180.0]}}",
     r"arms\[1\]\.base_pose mixes two pose forms: give either xyz and rpy_deg, or Drake's schema.Transform"),
    ("base_pose: {translation: [0.6, 0.0, 0.0], rotation: {deg: [0.0, 0.0, 180.0]}}",
     r"arms\[1\]\.base_pose\.rotation needs one of the tags !Rpy, !AngleAxis, !Identity .*got no tag"),
    ("base_pose: {translation: [0.6, 0.0, 0.0], rotation: !Uniform {}}",
     r"arms\[1\]\.base_pose\.rotation needs one of the tags .*got the tag !Uniform"),
    ("base_pose: {translation: [0.6, 0.0, 0.0], rotation: !Rpy {degrees: [0.0, 0.0, 180.0]}}",
     r"unknown key 'degrees' in arms\[1\]\.base_pose\.rotation \(did you mean 'deg'\?\)"),
    ("base_pose: {translation: [0.6, 0.0], rotation: !Rpy {deg: [0.0, 0.0, 180.0]}}",
     r"arm 'right'.*base_pose\.translation must be 3 finite numbers"),
    ("base_pose: {translation: [0.6, 0.0, 0.0], rotation: !AngleAxis {angle_deg: 90, axis: [0, 0, 0]}}",
     r"base_pose\.rotation: !AngleAxis needs .* a nonzero axis"),
    ("base_pose: {translation: [0.6, 0.0, 0.0], rotation: !Rpy [0, 0, 180]}",
     r"the tag !Rpy must be followed by a mapping"),
])
def test_bad_transform_forms_are_named(tmp_path, written, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(_write(tmp_path, BASE, written))


def test_pose_built_in_python():
    from coop_drake.config.pose_schema import Rpy

    pose = Pose(translation=[1.0, 2.0, 3.0], rotation=Rpy(deg=[10.0, 20.0, 30.0]))
    pose.check("pose")
    assert pose.xyz == [1.0, 2.0, 3.0] and pose.rpy_deg == [10.0, 20.0, 30.0]
    with pytest.raises(ScenarioError, match="mixes two pose forms"):
        Pose(xyz=[1.0, 0, 0], translation=[1.0, 0, 0]).check("pose")
