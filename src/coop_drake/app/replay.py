"""3-D replay of a run with Drake's Meshcat: live on localhost and/or as a self-contained HTML file.

:func:`record_replay` builds the closed loop with a ``MeshcatVisualizer``
(``build_simulation(..., meshcat=meshcat)``), records the run into Meshcat's
animation (``StartRecording`` / ``StopRecording`` / ``PublishRecording``) and
writes ``meshcat.StaticHtml()``, which inlines the viewer's JavaScript and the
recorded scene: the file opens offline (:func:`html_is_self_contained` checks
that no script is loaded over http(s)).

The camera starts framing the scene (:func:`frame_scene`: every arm and the load
at the initial configuration, seen from the front, above), and the recorded
animation repeats (:data:`LOOP_REPETITIONS` times) instead of stopping after one
play. :func:`replay_camera` and :func:`replay_repetitions` read both back from a
written replay.
"""

from __future__ import annotations

import math
import re
import struct

import numpy as np

from coop_drake.app.output.files import atomic_write_text, check_output_file

_REMOTE_SCRIPT = re.compile(r"<script[^>]*\bsrc\s*=\s*['\"]?\s*(https?:)?//", re.IGNORECASE)


def html_is_self_contained(html: str) -> bool:
    """True if no ``<script src=...>`` points to an http(s) or protocol-relative URL."""
    return _REMOTE_SCRIPT.search(html) is None


#: Plays of the recorded animation in a replay (Meshcat's default, 1, plays it once).
LOOP_REPETITIONS = 1_000_000
#: From the scene's centre to the camera: in front (−y), to the side (+x), above (+z).
CAMERA_DIRECTION = np.array([0.55, -1.0, 0.55])
#: Meshcat's default perspective camera: vertical field of view (degrees).
MESHCAT_FOV_DEG = 75.0
#: The framed sphere fills this fraction of the view's height.
FRAME_FILL = 0.8


def scene_points(sim, context) -> np.ndarray:
    """(m, 3) world positions of the origins of every arm body and the load body in ``context``
    (the diagram's root context; an arm's base included)."""
    plant = sim.cooperative_plant.plant
    plant_context = plant.GetMyContextFromRoot(context)
    bodies = [plant.get_body(b) for inst in sim.cooperative_plant.arm_instances for b in plant.GetBodyIndices(inst)]
    bodies.append(sim.cooperative_plant.load_body)
    return np.array([plant.EvalBodyPoseInWorld(plant_context, b).translation() for b in bodies])


def frame_scene(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A camera position and target (world, m) in which ``points`` fill the view.

    The target is the centre of the points' bounding box; the camera looks at it along
    :data:`CAMERA_DIRECTION`, at the distance where the sphere around the box fills
    :data:`FRAME_FILL` of the image's height (Meshcat's vertical field of view
    :data:`MESHCAT_FOV_DEG`; the wider horizontal one is then filled less).
    """
    points = np.asarray(points, dtype=float)
    low, high = points.min(axis=0), points.max(axis=0)
    target = 0.5 * (low + high)
    radius = max(0.5 * float(np.linalg.norm(high - low)), 0.2)
    # the sphere's angular radius α: tan α = FRAME_FILL · tan(fov/2) in the image plane
    alpha = math.atan(FRAME_FILL * math.tan(math.radians(MESHCAT_FOV_DEG) / 2))
    distance = radius / math.sin(alpha)
    direction = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION)
    return target + distance * direction, target


def record_replay(scenario, *, duration: float | None = None, html=None, live: bool = False, progress=None,
                  meshcat=None, before_run=None, **run_kwargs):
    """Runs a scenario with Meshcat and optionally writes the HTML replay.

    Args:
        scenario: a :class:`coop_drake.config.scenario.Scenario`.
        duration: simulated time (s), default the scenario's.
        html: path of the HTML replay to write (None: none).
        live: keep the Meshcat server's URL printed for a live view (the server
            lives as long as the returned Meshcat object).
        progress: forwarded to :func:`coop_drake.app.simulation.run_simulation`.
        meshcat: an existing ``pydrake.geometry.Meshcat`` (default: a new one on localhost).
        before_run: ``before_run(sim)`` called with the built simulation before it runs
            (e.g. the command line's free-space check).
        **run_kwargs: forwarded to :func:`coop_drake.app.simulation.run_simulation`.

    The camera frames the arms and the load (:func:`frame_scene`); the animation loops.

    Returns:
        ``(log, meshcat)``.

    Raises:
        RuntimeError: the written HTML would load a script from the network.
        OutputError: the HTML file could not be written (it is written atomically:
            a previous file stays intact).
    """
    from pydrake.geometry import Meshcat

    from coop_drake.app.simulation import build_simulation, run_simulation
    from coop_drake.config.scenario import Scenario
    from coop_drake.numerics.checks import require_type

    require_type("scenario", scenario, Scenario, "a Scenario (from load_scenario)")  # before Meshcat starts
    if meshcat is None:
        meshcat = Meshcat()
    if live:
        print(f"Meshcat live view: {meshcat.web_url()}")
    sim = build_simulation(scenario, meshcat=meshcat)
    if before_run is not None:
        before_run(sim)
    simulator = sim.create_simulator()
    camera, target = frame_scene(scene_points(sim, simulator.get_context()))
    meshcat.SetCameraPose(camera, target)
    meshcat.StartRecording()
    log = run_simulation(sim, duration, progress=progress, simulator=simulator, **run_kwargs)
    meshcat.StopRecording()
    recording = meshcat.get_mutable_recording()
    recording.set_loop_mode(recording.LoopMode.kLoopRepeat)
    recording.set_repetitions(LOOP_REPETITIONS)
    meshcat.PublishRecording()
    if html is not None:
        text = meshcat.StaticHtml()
        if not html_is_self_contained(text):
            raise RuntimeError("Meshcat's StaticHtml loads a script over the network; refusing to write it")
        path = check_output_file(html, "HTML replay")
        atomic_write_text(path, text)
    return log, meshcat


_DATA_URI = re.compile(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)")
_PATH = re.compile(rb"/drake/[\x21-\x7e]+")


def replay_commands(html: str) -> list[bytes]:
    """The msgpack Meshcat commands embedded in a StaticHtml replay (base64 data URIs), decoded."""
    import base64

    return [base64.b64decode(m.group(1)) for m in _DATA_URI.finditer(html)]


def replay_scene_paths(html: str) -> set[str]:
    """The scene-tree paths (``/drake/...``) that the replay's commands set objects or transforms on."""
    out: set[str] = set()
    for cmd in replay_commands(html):
        out.update(p.decode("ascii", "replace") for p in _PATH.findall(cmd))
    return out


def _float64s_after(command: bytes, key: bytes, count: int = 3) -> list[float] | None:
    """The ``count`` msgpack float64 values of the array right after ``key`` in a command."""
    i = command.find(key)
    if i < 0:
        return None
    i += len(key)
    if command[i] != 0x90 + count:  # a fixarray of ``count`` entries
        return None
    i += 1
    values = []
    for _ in range(count):
        if command[i] != 0xCB:  # float64
            return None
        values.append(struct.unpack(">d", command[i + 1:i + 9])[0])
        i += 9
    return values


def _three_to_drake(p) -> np.ndarray:
    """A point in three.js's y-up world (Meshcat's) in Drake's z-up world."""
    return np.array([p[0], -p[2], p[1]])


def replay_camera(html: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The camera position and target (Drake's world frame, m) a StaticHtml replay starts with
    (None for what it does not set)."""
    position = target = None
    for cmd in replay_commands(html):
        if b"/Cameras/default/rotated/<object>" in cmd:
            p = _float64s_after(cmd, b"\xa8position\xa5value")
            position = _three_to_drake(p) if p is not None else position
        if b"set_target" in cmd:
            t = _float64s_after(cmd, b"\xa5value")
            target = _three_to_drake(t) if t is not None else target
    return position, target


def replay_repetitions(html: str) -> int | None:
    """How many times a StaticHtml replay plays its animation (its ``repetitions`` option), None if unset."""
    for cmd in replay_commands(html):
        i = cmd.find(b"\xabrepetitions")
        if i < 0:
            continue
        j = i + len(b"\xabrepetitions")
        tag = cmd[j]
        if tag < 0x80:
            return tag
        sizes = {0xCC: ">B", 0xCD: ">H", 0xCE: ">I", 0xCF: ">Q", 0xD0: ">b", 0xD1: ">h", 0xD2: ">i", 0xD3: ">q"}
        if tag in sizes:
            return struct.unpack_from(sizes[tag], cmd, j + 1)[0]
    return None
