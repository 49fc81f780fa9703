"""The replay's view (issue 17): the camera frames the arms and the load, the animation loops;
the notebooks' inline 3-D view embeds that replay."""

from __future__ import annotations

import html as html_module
import math

import numpy as np
import pytest

from coop_drake.app.replay import (
    FRAME_FILL,
    LOOP_REPETITIONS,
    MESHCAT_FOV_DEG,
    frame_scene,
    record_replay,
    replay_camera,
    replay_repetitions,
    scene_points,
)
from coop_drake.app.simulation import build_simulation
from coop_drake.config.scenario import load_scenario


def _angles_deg(camera, target, points) -> np.ndarray:
    axis = (target - camera) / np.linalg.norm(target - camera)
    rays = points - camera
    return np.degrees(np.arccos(np.clip(rays @ axis / np.linalg.norm(rays, axis=1), -1, 1)))


def test_frame_scene_puts_every_point_in_view():
    points = np.array([[-0.6, 0, 0], [0.6, 0, 0], [0, 0, 0.95], [-0.3, 0.1, 1.3], [0.3, -0.1, 1.3]])
    camera, target = frame_scene(points)
    assert np.allclose(target, 0.5 * (points.min(axis=0) + points.max(axis=0)))
    assert camera[2] > target[2] and camera[1] < target[1]  # above, in front
    half_view = math.tan(math.radians(MESHCAT_FOV_DEG / 2))
    # every point inside FRAME_FILL of the image's half-height ...
    assert np.tan(np.radians(_angles_deg(camera, target, points))).max() <= FRAME_FILL * half_view + 1e-12
    # ... and close: the bounding sphere's silhouette is exactly there
    radius = 0.5 * np.linalg.norm(points.max(axis=0) - points.min(axis=0))
    d = np.linalg.norm(camera - target)
    assert radius / math.sqrt(d**2 - radius**2) == pytest.approx(FRAME_FILL * half_view)


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "replay.html"
    scenario = load_scenario("two_iiwa_box")
    log, meshcat = record_replay(scenario, duration=0.1, html=path)
    return scenario, path.read_text(encoding="utf-8")


def test_replay_camera_frames_the_arms_and_the_load(replay):
    scenario, text = replay
    camera, target = replay_camera(text)
    assert camera is not None and target is not None
    sim = build_simulation(scenario)
    points = scene_points(sim, sim.create_simulator().get_context())
    expected_camera, expected_target = frame_scene(points)
    assert np.allclose(camera, expected_camera) and np.allclose(target, expected_target)
    seen = np.tan(np.radians(_angles_deg(camera, target, points))) / math.tan(math.radians(MESHCAT_FOV_DEG / 2))
    # every body in view, and the scene fills it: the outermost at more than half the half-height
    assert seen.max() <= FRAME_FILL + 1e-12 and seen.max() > 0.5


def test_replay_animation_loops(replay):
    assert replay_repetitions(replay[1]) == LOOP_REPETITIONS


def test_inline_view_embeds_the_replay(replay):
    from coop_drake.app.output.notebook_view import inline_replay

    view = inline_replay(replay[1], height=420)
    markup = view.data
    assert (
        markup.startswith('<div class="coop-drake-replay"><iframe') and 'height="420"' in markup and "srcdoc=" in markup
    )
    srcdoc = markup.split('srcdoc="', 1)[1].split('" width=', 1)[0]
    assert '"' not in srcdoc  # escaped: the document stays inside the attribute
    assert html_module.unescape(srcdoc) == replay[1]
