"""What a scenario's model files hold, read by parsing them once, and the checks on it.

:class:`coop_drake.config.scenario.Scenario` validates its models through
:func:`check_scenario_models`: every arm body's and the load's mass, the arms' tool
frames and nominal postures, the load's centre of mass and the grasp points on the
load's geometry. A model file is parsed once per path, modification time, body and
package map (:func:`_model_info`).
"""

import contextlib
import math
import os
from dataclasses import dataclass, field

import numpy as np

from coop_drake.config.model_files import BadModelReference, check_package_references, make_parser
from coop_drake.config.model_text import check_model_text, check_model_urls
from coop_drake.errors import MissingPackageError, ScenarioError

#: A grasp point may lie this far (m, per axis) outside the load geometry's bounding box.
GRASP_MARGIN = 0.02
#: For a load body without any geometry: largest grasp distance (m) from its COM.
MAX_GRASP_DISTANCE = 0.5


def check_scenario_models(scenario, label: str) -> None:
    """Masses of the arm and load bodies, the arms' tool frames and nominal postures, the load's COM,
    grasp points on the load (the model checks of :meth:`coop_drake.config.scenario.Scenario.validate`).

    Args:
        scenario: the :class:`~coop_drake.config.scenario.Scenario` (its models resolved).
        label: how the messages name the scenario (``scenario 'two_iiwa_box'``).

    Raises:
        ScenarioError: naming the arm or the load, the model file and what is wrong.
    """
    packages = scenario.package_folders()
    for i, arm in enumerate(scenario.arms):
        path = scenario.arm_model_path(i, packages)
        where = f"{label}: arm {arm.name!r} (model {arm.model!r}, file {path!r})"
        info = _model_info(path, "", packages, where)
        base = arm.base_body or info.first_body
        for body, m in info.masses.items():
            if math.isfinite(m) and m > 0:
                continue
            joint, kind = info.inboard.get(body, ("", ""))
            if m == 0 and (body == base or kind == "weld"):
                continue  # a massless body rigidly welded to its parent: zero parameters
            if m == 0 and joint:
                raise ScenarioError(
                    f"{where}: body {body!r} has mass 0 kg but moves on joint {joint!r} ({kind}); only a body "
                    "welded to its parent (a fixed joint) may be massless"
                )
            raise ScenarioError(f"{where}: body {body!r} has mass {m:g} kg; every arm body needs a finite mass > 0")
        if info.warnings:
            raise ScenarioError(f"{where}: invalid inertia: {info.warnings[0]}")
        _check_tool_frame(arm, info, where)
        _check_nominal_q(arm, info, f"{label}: arm {arm.name!r}")
    lpath = scenario.load_model_path(packages)
    info = _model_info(lpath, scenario.load.body, packages, f"{label}: load (model {scenario.load.model!r})")
    where = f"{label}: load (model {scenario.load.model!r}, body {scenario.load.body!r})"
    if info.error:
        raise ScenarioError(f"{where}: {info.error}")
    m = info.masses.get(scenario.load.body, math.nan)
    if not (math.isfinite(m) and m > 0):
        raise ScenarioError(f"{where}: mass is {m:g} kg; the load needs a finite mass > 0")
    if info.warnings:
        raise ScenarioError(f"{where}: invalid inertia: {info.warnings[0]}")
    if np.linalg.norm(info.com) > 1e-6:
        raise ScenarioError(
            f"{where}: the body frame origin must be the centre of mass; the COM is at "
            f"{np.round(info.com, 6).tolist()} m in the body frame"
        )
    for arm in scenario.arms:
        p = np.asarray(arm.grasp_pose.xyz, dtype=float)
        if info.bounds is not None:
            lo, hi = info.bounds[0] - GRASP_MARGIN, info.bounds[1] + GRASP_MARGIN
            if np.any(p < lo) or np.any(p > hi):
                raise ScenarioError(
                    f"{label}: arm {arm.name!r}: grasp_pose.xyz {p.tolist()} is off the load: a grasp point must lie "
                    f"within the load geometry's bounding box enlarged by {GRASP_MARGIN} m, "
                    f"x in [{lo[0]:.3f}, {hi[0]:.3f}], y in [{lo[1]:.3f}, {hi[1]:.3f}], "
                    f"z in [{lo[2]:.3f}, {hi[2]:.3f}] m (load frame)"
                )
        elif np.linalg.norm(p) > MAX_GRASP_DISTANCE:
            raise ScenarioError(
                f"{label}: arm {arm.name!r}: grasp_pose.xyz {p.tolist()} is {np.linalg.norm(p):.3f} m from the load's "
                f"centre of mass; a load without geometry allows at most {MAX_GRASP_DISTANCE} m"
            )


@contextlib.contextmanager
def model_errors(where: str, missing: str):
    """Re-raises a missing file (FileNotFoundError) as ScenarioError after ``missing``, a reference
    that cannot name a file (BadModelReference: a folder, another URL scheme) as ScenarioError after
    ``where``, and a MissingPackageError with ``where`` in front (same class: ``coop-drake list``
    tells them apart)."""
    try:
        yield
    except BadModelReference as e:
        raise ScenarioError(f"{where}: {e}") from None
    except FileNotFoundError as e:
        raise ScenarioError(f"{missing}: {e}") from None
    except MissingPackageError as e:
        raise MissingPackageError(f"{where}: {e}", package=e.package) from None


def describe_frames(bodies, frames) -> str:
    """``"bodies: a, b; other frames: c"``: the names a tool_frame may take, for error messages."""
    others = [f for f in frames if f not in set(bodies)]
    return f"bodies: {', '.join(bodies) or 'none'}; other frames: {', '.join(others) or 'none'}"


def _check_tool_frame(arm, info: "_ModelInfo", where: str) -> None:
    """The arm's tool: an existing tool body and sensor joint, or a tool_frame to add them at (see ArmSpec)."""
    bodies = list(info.masses)
    if arm.tool_frame:
        if arm.tool_frame not in info.frames:
            raise ScenarioError(
                f"{where}: tool_frame {arm.tool_frame!r} is not a body or frame of the model; "
                f"{describe_frames(bodies, info.frames)}"
            )
        for kind, name, present in (("body", arm.tool_body, bodies), ("joint", arm.sensor_joint, info.joints)):
            if name in present:
                raise ScenarioError(
                    f"{where}: the model already has a {kind} {name!r}, so no tool can be added at tool_frame "
                    f"{arm.tool_frame!r}: remove tool_frame to use the model's own tool, or rename the added "
                    f"{kind} with {'tool_body' if kind == 'body' else 'sensor_joint'}"
                )
        return
    hint = (f"give the frame to mount a tool on with tool_frame (and tool_offset); "
            f"{describe_frames(bodies, info.frames)}")
    if arm.tool_body not in bodies:
        raise ScenarioError(f"{where}: the model has no tool body {arm.tool_body!r}: {hint}")
    if arm.sensor_joint not in info.joints:
        raise ScenarioError(f"{where}: the model has no sensor joint {arm.sensor_joint!r} (a fixed joint to the tool "
                            f"body): {hint}")


def _check_nominal_q(arm, info: "_ModelInfo", where: str) -> None:
    """The arm's nominal_q (if given): one entry per joint of the model, each within its joint's limits."""
    if not arm.nominal_q:
        return
    if len(arm.nominal_q) != len(info.positions):
        names = ", ".join(name for name, *_ in info.positions)
        raise ScenarioError(f"{where}.nominal_q has {len(arm.nominal_q)} entries but the arm (model {arm.model!r}) has "
                            f"{len(info.positions)} joints: {names}")
    for j, (q, (joint, lower, upper, unit)) in enumerate(zip(arm.nominal_q, info.positions)):
        if not lower <= q <= upper:
            raise ScenarioError(
                f"{where}.nominal_q[{j}] = {q:g} {unit} for joint {joint!r} is outside the joint's limits "
                f"[{lower:g}, {upper:g}] {unit} (model {arm.model!r})"
            )


@dataclass
class _ModelInfo:
    """What the checks read from a parsed model file.

    Attributes:
        masses: body name -> mass (kg); a non-positive mass in the file wins
            over Drake's replacement.
        warnings: Drake's parser warnings about masses or inertias.
        com: the named body's centre of mass in its frame (zeros if none).
        bounds: the named body's geometry bounding box (see load_geometry_bounds).
        error: why the named body is missing ('' if found or none named).
        first_body: the model's first body (the default base).
        inboard: body name -> (joint name, joint type name) of its inboard joint
            in the model ('quaternion_floating' for a body without one).
        frames: the names of all frames of the model (body frames included).
        joints: the names of the model's joints.
        positions: the model's 1-DOF joints in the order of their positions (the
            arm's joint order: a base welded to the world instead of floating, as
            in the plants built from the scenario, leaves it unchanged), each as
            (joint name, lower limit, upper limit, unit 'rad' or 'm').
    """

    masses: dict
    warnings: list
    com: np.ndarray
    bounds: tuple | None
    error: str = ""
    first_body: str = ""
    inboard: dict = field(default_factory=dict)
    frames: list = field(default_factory=list)
    joints: list = field(default_factory=list)
    positions: list = field(default_factory=list)


def _shape_corners(shape) -> np.ndarray | None:
    """Corners (or vertices) of a shape's bounding volume in its geometry frame; None if unknown."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Sphere

    if isinstance(shape, Box):
        h = np.array([shape.width(), shape.depth(), shape.height()]) / 2
    elif isinstance(shape, Cylinder):
        h = np.array([shape.radius(), shape.radius(), shape.length() / 2])
    elif isinstance(shape, Sphere):
        h = np.full(3, shape.radius())
    elif isinstance(shape, Ellipsoid):
        h = np.array([shape.a(), shape.b(), shape.c()])
    elif isinstance(shape, Capsule):
        h = np.array([shape.radius(), shape.radius(), shape.length() / 2 + shape.radius()])
    elif isinstance(shape, (Mesh, Convex)):
        try:
            hull = shape.GetConvexHull()
            return np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        except Exception:
            return None
    else:
        return None
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return signs * h


def load_geometry_bounds(plant, scene_graph, body) -> tuple | None:
    """(lo, hi) of the axis-aligned bounding box, in the body frame, of a body's visual and
    collision geometry; None if it has none (or none of a known shape)."""
    inspector = scene_graph.model_inspector()
    points = []
    for gid in list(plant.GetVisualGeometriesForBody(body)) + list(plant.GetCollisionGeometriesForBody(body)):
        corners = _shape_corners(inspector.GetShape(gid))
        if corners is None:
            continue
        X = inspector.GetPoseInFrame(gid)
        points.append(corners @ X.rotation().matrix().T + X.translation())
    if not points:
        return None
    pts = np.vstack(points)
    return pts.min(axis=0), pts.max(axis=0)


def _file_masses(path: str) -> dict:
    """Link masses as written in an SDF/URDF file (so a negative mass is seen before Drake replaces it)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return {}
    out: dict[str, float] = {}
    for link in root.iter("link"):
        mass = link.find("inertial/mass")
        if mass is None:
            continue
        text = mass.get("value") if mass.get("value") is not None else mass.text
        try:
            out[link.get("name", "?")] = math.nan if text is None else float(text)
        except ValueError:
            out[link.get("name", "?")] = math.nan
    return out


_MODEL_INFO_CACHE: dict = {}


def _model_info(path: str, body_name: str, packages: dict, where: str) -> _ModelInfo:
    """Parses a model file once (cached by path, modification time, body and packages) and reads its facts.

    ``where`` starts the error messages (a package URL in the file that does
    not resolve, a file Drake cannot parse).
    """
    import logging

    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    key = (os.path.abspath(path), os.stat(path).st_mtime_ns, body_name, tuple(sorted(packages.items())))
    if key in _MODEL_INFO_CACHE:
        return _MODEL_INFO_CACHE[key]
    root = check_model_text(path, where)  # empty, not UTF-8, not XML: named before Drake parses it
    with model_errors(where, where):
        check_model_urls(path, root, packages)
        check_package_references(path, packages)
    warnings: list = []

    class _Catch(logging.Handler):
        def emit(self, record):
            msg = record.getMessage()
            if "inertia" in msg or "mass" in msg:
                warnings.append(msg.strip())

    handler = _Catch(level=logging.WARNING)
    drake_logger = logging.getLogger("drake")
    drake_logger.addHandler(handler)
    try:
        plant, scene_graph = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
        parser = make_parser(plant, packages, auto_renaming=False)  # MissingPackageError: Drake has no package map
        try:
            instances = parser.AddModels(path)
        except Exception as e:
            raise ScenarioError(f"{where}: model file {path!r} cannot be parsed: {e}") from None
        plant.Finalize()
    finally:
        drake_logger.removeHandler(handler)
    context = plant.CreateDefaultContext()
    masses, inboard, frames, joints, positions = {}, {}, [], [], []
    for inst in instances:
        for b in plant.GetBodyIndices(inst):
            bd = plant.get_body(b)
            masses[bd.name()] = float(bd.default_mass())
        frames += [plant.get_frame(f).name() for f in plant.GetFrameIndices(inst)]
        for j in plant.GetJointIndices(inst):  # includes the floating joints Finalize adds to free bodies
            joint = plant.get_joint(j)
            inboard[joint.child_body().name()] = (joint.name(), joint.type_name())
            if not joint.is_ephemeral():
                joints.append(joint.name())
            if joint.num_positions() == 1:
                positions.append((joint.position_start(), joint.name(), float(joint.position_lower_limits()[0]),
                                  float(joint.position_upper_limits()[0]),
                                  "m" if joint.type_name() == "prismatic" else "rad"))
    for name, m in _file_masses(path).items():  # what the file says wins over Drake's replacement
        if name in masses and not (math.isfinite(m) and m > 0):
            masses[name] = m
    com, bounds, error = np.zeros(3), None, ""
    if body_name:
        if not any(plant.HasBodyNamed(body_name, inst) for inst in instances):
            error = f"the model has no body {body_name!r}"
        else:
            body = plant.GetBodyByName(body_name)
            com = np.array(body.CalcSpatialInertiaInBodyFrame(context).get_com())
            bounds = load_geometry_bounds(plant, scene_graph, body)
    first = plant.GetBodyIndices(instances[0]) if instances else []
    info = _ModelInfo(masses=masses, warnings=warnings, com=com, bounds=bounds, error=error,
                      first_body=plant.get_body(first[0]).name() if len(first) else "",
                      inboard=inboard, frames=frames, joints=joints,
                      positions=[entry[1:] for entry in sorted(positions)])
    _MODEL_INFO_CACHE[key] = info
    return info
