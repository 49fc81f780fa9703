"""Typed scenario description, loaded from YAML.

A scenario names the arms (model file, base pose, grasp pose on the load, a
nominal joint posture for the inverse kinematics), the load (model file, body,
initial pose), the time step and gravity. See README.md for the schema and an
example. Load one with :func:`load_scenario`.

The dataclasses are plain Python dataclasses read with
:func:`pydrake.common.yaml.yaml_load_typed`; unknown or misspelled keys are
rejected with a message that names the key and where it is. New fields can be
added to :class:`Scenario` (with defaults) without breaking existing files.
"""



import dataclasses
import difflib
import math
import os
import typing
from dataclasses import dataclass, field

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw

from coop_drake.errors import ScenarioError
from coop_drake.config.controller_config import ControllerConfig
from coop_drake.config.fault_config import FaultConfig, FaultConfigError
from coop_drake.config.model_files import model_path, scenario_path
from coop_drake.config.trajectory_config import TrajectoryConfig

__all__ = [
    "Pose", "ArmSpec", "LoadSpec", "Scenario", "ScenarioError", "load_scenario", "MAX_TIME_STEP",
    "MIN_BASE_SEPARATION", "GRASP_MARGIN", "MAX_GRASP_DISTANCE", "load_geometry_bounds",
]

#: Largest accepted simulation time step, in seconds.
MAX_TIME_STEP = 0.01
#: Two arm bases closer than this (m) are taken to coincide.
MIN_BASE_SEPARATION = 0.05
#: A grasp point may lie this far (m, per axis) outside the load geometry's bounding box.
GRASP_MARGIN = 0.02
#: For a load body without any geometry: largest grasp distance (m) from its COM.
MAX_GRASP_DISTANCE = 0.5



@dataclass
class Pose:
    """A rigid pose: position ``xyz`` in metres, orientation ``rpy_deg`` in degrees.

    The rotation is ``R = Rz(yaw) Ry(pitch) Rx(roll)`` with ``rpy_deg = [roll,
    pitch, yaw]`` (Drake's and URDF's convention).
    """

    xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def check(self, where: str) -> None:
        """Raises ScenarioError unless xyz and rpy_deg are finite 3-vectors."""
        for key in ("xyz", "rpy_deg"):
            value = getattr(self, key)
            if len(value) != 3 or not np.all(np.isfinite(np.asarray(value, dtype=float))):
                raise ScenarioError(f"{where}.{key} must be 3 finite numbers, got {list(value)}")

    def to_rigid_transform(self) -> RigidTransform:
        """Returns the pose as a Drake RigidTransform."""
        rpy = RollPitchYaw(np.deg2rad(np.asarray(self.rpy_deg, dtype=float)))
        return RigidTransform(rpy, np.asarray(self.xyz, dtype=float))


@dataclass
class ArmSpec:
    """One arm.

    Attributes:
        name: unique name; also the arm's model instance name in the plant.
        model: shipped model file name (see ``coop-drake list``) or a path.
        base_pose: pose of the arm's base body in the world.
        grasp_pose: pose of the arm's tool frame in the LOAD body frame
            (``X_LoadTool``); the weld constraint holds the tool there.
        nominal_q: nominal joint posture (model units: rad or m), the cost
            target of the initial inverse kinematics; empty means zeros.
        base_body: body welded to the world; empty means the model's first body.
        tool_body: the body carrying the weld constraint (the grasp frame is its
            body frame).
        sensor_joint: the fixed joint between the last link and the tool whose
            reaction is the wrist force/torque measurement.
    """

    name: str = ""
    model: str = "iiwa14.sdf"
    base_pose: Pose = field(default_factory=Pose)
    grasp_pose: Pose = field(default_factory=Pose)
    nominal_q: list[float] = field(default_factory=list)
    base_body: str = ""
    tool_body: str = "tool"
    sensor_joint: str = "wrist_ft_sensor"


@dataclass
class LoadSpec:
    """The load (a single free body).

    Attributes:
        model: shipped model file name or a path.
        body: name of the load body; its frame origin must be its centre of mass.
        initial_pose: pose of the load body frame in the world at t = 0.
    """

    model: str = "box_load.sdf"
    body: str = "load"
    initial_pose: Pose = field(default_factory=Pose)


@dataclass
class Scenario:
    """A cooperative-manipulation scenario.

    Attributes:
        name: a label (defaults to the file stem when loaded from a file).
        description: free text.
        arms: the k >= 1 arms, in the stacked order used everywhere.
        load: the load.
        time_step: discrete plant time step (s), in (0, 0.01].
        gravity: gravity vector in the world (m/s^2).
        duration: default length of a simulation run (s), > 0.
        controller: gains, weighting and initial estimate of the adaptive
            controller (:class:`coop_drake.config.controller_config.ControllerConfig`).
        trajectory: the desired load motion
            (:class:`coop_drake.config.trajectory_config.TrajectoryConfig`).
        faults: sensor faults and model errors of the run
            (:class:`coop_drake.config.fault_config.FaultConfig`); None (default): none.

    Validation (:meth:`validate`) also parses the model files: every arm body
    and the load body must have a finite mass > 0 (read from the file and from
    the parsed plant; Drake itself silently replaces an invalid inertia by a
    1 kg default, so its parser warnings are turned into errors too), the load
    body frame origin must be its centre of mass, and each grasp point (the
    origin of ``grasp_pose`` in the load frame) must lie on or near the load:
    inside the axis-aligned bounding box (load frame) of the load body's visual
    and collision geometry enlarged by :data:`GRASP_MARGIN` (0.02 m) on every
    side, or, for a load body without geometry, within :data:`MAX_GRASP_DISTANCE`
    (0.5 m) of its centre of mass.
    """

    name: str = ""
    description: str = ""
    arms: list[ArmSpec] = field(default_factory=list)
    load: LoadSpec = field(default_factory=LoadSpec)
    time_step: float = 1e-3
    gravity: list[float] = field(default_factory=lambda: [0.0, 0.0, -9.81])
    duration: float = 6.0
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    faults: typing.Optional[FaultConfig] = None

    @property
    def num_arms(self) -> int:
        return len(self.arms)

    def arm_model_path(self, i: int) -> str:
        """Returns the resolved model file path of arm i."""
        return model_path(self.arms[i].model)

    def load_model_path(self) -> str:
        """Returns the resolved model file path of the load."""
        return model_path(self.load.model)

    def validate(self) -> "Scenario":
        """Checks the scenario; raises ScenarioError naming the problem. Returns self."""
        label = f"scenario {self.name!r}" if self.name else "scenario"
        if not (np.isfinite(self.time_step) and 0.0 < self.time_step <= MAX_TIME_STEP):
            raise ScenarioError(
                f"{label}: time_step must be in (0, {MAX_TIME_STEP}] s, got {self.time_step}"
            )
        if not (np.isfinite(self.duration) and self.duration > 0.0):
            raise ScenarioError(f"{label}: duration must be > 0 s, got {self.duration}")
        if len(self.gravity) != 3 or not np.all(np.isfinite(self.gravity)):
            raise ScenarioError(f"{label}: gravity must be 3 finite numbers, got {list(self.gravity)}")
        if len(self.arms) < 1:
            raise ScenarioError(f"{label}: needs at least one arm, got none")
        seen: dict[str, int] = {}
        for i, arm in enumerate(self.arms):
            where = f"{label}: arms[{i}]"
            if not arm.name or "::" in arm.name:
                raise ScenarioError(f"{where}: name must be a non-empty string without '::', got {arm.name!r}")
            if arm.name in seen:
                raise ScenarioError(f"{label}: duplicate arm name {arm.name!r} (arms[{seen[arm.name]}] and arms[{i}])")
            seen[arm.name] = i
            where = f"{label}: arm {arm.name!r}"
            arm.base_pose.check(f"{where}.base_pose")
            arm.grasp_pose.check(f"{where}.grasp_pose")
            if not np.all(np.isfinite(np.asarray(arm.nominal_q, dtype=float))):
                raise ScenarioError(f"{where}.nominal_q must be finite, got {list(arm.nominal_q)}")
            try:
                model_path(arm.model)
            except FileNotFoundError as e:
                raise ScenarioError(f"{where}: model file missing: {e}") from None
        for i in range(len(self.arms)):
            for j in range(i):
                d = np.linalg.norm(np.subtract(self.arms[i].base_pose.xyz, self.arms[j].base_pose.xyz))
                if d < MIN_BASE_SEPARATION:
                    raise ScenarioError(
                        f"{label}: the bases of arms {self.arms[j].name!r} and {self.arms[i].name!r} coincide "
                        f"({d:.3g} m apart, need >= {MIN_BASE_SEPARATION} m)"
                    )
        self.load.initial_pose.check(f"{label}: load.initial_pose")
        if not self.load.body:
            raise ScenarioError(f"{label}: load.body must name the load body")
        try:
            model_path(self.load.model)
        except FileNotFoundError as e:
            raise ScenarioError(f"{label}: load model file missing: {e}") from None
        if self.faults is not None:
            try:
                self.faults.validate(len(self.arms))
            except FaultConfigError as e:
                raise ScenarioError(f"{label}: {e}") from None
        self._check_models(label)
        return self

    def _check_models(self, label: str) -> None:
        """Masses of the arm and load bodies, the load's COM, grasp points on the load."""
        for arm in self.arms:
            info = _model_info(model_path(arm.model), "")
            where = f"{label}: arm {arm.name!r} (model {arm.model!r})"
            for body, m in info.masses.items():
                if not (math.isfinite(m) and m > 0):
                    raise ScenarioError(f"{where}: body {body!r} has mass {m:g} kg; every arm body needs a finite mass > 0")
            if info.warnings:
                raise ScenarioError(f"{where}: invalid inertia: {info.warnings[0]}")
        lpath = model_path(self.load.model)
        info = _model_info(lpath, self.load.body)
        where = f"{label}: load (model {self.load.model!r}, body {self.load.body!r})"
        if info.error:
            raise ScenarioError(f"{where}: {info.error}")
        m = info.masses.get(self.load.body, math.nan)
        if not (math.isfinite(m) and m > 0):
            raise ScenarioError(f"{where}: mass is {m:g} kg; the load needs a finite mass > 0")
        if info.warnings:
            raise ScenarioError(f"{where}: invalid inertia: {info.warnings[0]}")
        if np.linalg.norm(info.com) > 1e-6:
            raise ScenarioError(
                f"{where}: the body frame origin must be the centre of mass; the COM is at "
                f"{np.round(info.com, 6).tolist()} m in the body frame"
            )
        for arm in self.arms:
            p = np.asarray(arm.grasp_pose.xyz, dtype=float)
            if info.bounds is not None:
                lo, hi = info.bounds[0] - GRASP_MARGIN, info.bounds[1] + GRASP_MARGIN
                if np.any(p < lo) or np.any(p > hi):
                    raise ScenarioError(
                        f"{label}: arm {arm.name!r}: grasp_pose.xyz {p.tolist()} is off the load: a grasp point must lie "
                        f"within the load geometry's bounding box enlarged by {GRASP_MARGIN} m, "
                        f"x in [{lo[0]:.3f}, {hi[0]:.3f}], y in [{lo[1]:.3f}, {hi[1]:.3f}], z in [{lo[2]:.3f}, {hi[2]:.3f}] m (load frame)"
                    )
            elif np.linalg.norm(p) > MAX_GRASP_DISTANCE:
                raise ScenarioError(
                    f"{label}: arm {arm.name!r}: grasp_pose.xyz {p.tolist()} is {np.linalg.norm(p):.3f} m from the load's "
                    f"centre of mass; a load without geometry allows at most {MAX_GRASP_DISTANCE} m"
                )


@dataclass
class _ModelInfo:
    masses: dict
    warnings: list
    com: np.ndarray
    bounds: typing.Optional[tuple]
    error: str = ""


def _shape_corners(shape) -> typing.Optional[np.ndarray]:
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
        except Exception:  # noqa: BLE001 - unreadable mesh: no bound from it
            return None
    else:
        return None
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return signs * h


def load_geometry_bounds(plant, scene_graph, body) -> typing.Optional[tuple]:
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
    out = {}
    for link in root.iter("link"):
        mass = link.find("inertial/mass")
        if mass is None:
            continue
        text = mass.get("value") if mass.get("value") is not None else mass.text
        try:
            out[link.get("name", "?")] = float(text)
        except (TypeError, ValueError):
            out[link.get("name", "?")] = math.nan
    return out


_MODEL_INFO_CACHE: dict = {}


def _model_info(path: str, body_name: str) -> _ModelInfo:
    """Parses a model file once (cached by path, modification time and body) and reads its facts."""
    import logging

    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    key = (os.path.abspath(path), os.stat(path).st_mtime_ns, body_name)
    if key in _MODEL_INFO_CACHE:
        return _MODEL_INFO_CACHE[key]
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
        try:
            instances = Parser(plant).AddModels(path)
        except Exception as e:  # noqa: BLE001 - Drake's parser error, reported with the file
            raise ScenarioError(f"model file {path!r} cannot be parsed: {e}") from None
        plant.Finalize()
    finally:
        drake_logger.removeHandler(handler)
    context = plant.CreateDefaultContext()
    masses = {}
    for inst in instances:
        for b in plant.GetBodyIndices(inst):
            bd = plant.get_body(b)
            masses[bd.name()] = float(bd.default_mass())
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
    info = _ModelInfo(masses=masses, warnings=warnings, com=com, bounds=bounds, error=error)
    _MODEL_INFO_CACHE[key] = info
    return info


def _field_types(cls) -> dict[str, typing.Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _type_name(value) -> str:
    return {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean", int: "an integer",
            float: "a number", type(None): "empty (null)"}.get(type(value), type(value).__name__)


def _wrong_type(source: str, where: str, expected: str, value) -> ScenarioError:
    shown = repr(value) if len(repr(value)) <= 60 else repr(value)[:57] + "..."
    return ScenarioError(f"{source}: {where or 'the top level'} must be {expected}, got {shown} ({_type_name(value)})")


def _check_scalar(data, schema, where: str, source: str) -> None:
    """Rejects a value that Drake's loader would not convert to ``schema``, with a readable message."""
    if schema is float:
        if isinstance(data, bool) or isinstance(data, (list, dict)) or data is None:
            raise _wrong_type(source, where, "a number", data)
        if isinstance(data, str):  # YAML 1.1 reads 1e-3 as a string; Drake converts it
            try:
                float(data)
            except ValueError:
                raise _wrong_type(source, where, "a number", data) from None
    elif schema is int:
        ok = isinstance(data, int) and not isinstance(data, bool)
        if isinstance(data, str):
            try:
                int(data)
                ok = True
            except ValueError:
                ok = False
        if not ok:
            raise _wrong_type(source, where, "an integer", data)
    elif schema is str:
        if isinstance(data, (list, dict)) or data is None:
            raise _wrong_type(source, where, "a string", data)


def _check_keys(data, schema, where: str, source: str) -> None:
    """Walks raw YAML data against the dataclass schema; rejects unknown keys and wrong types."""
    if typing.get_origin(schema) is typing.Union:  # Optional[X]
        args = [a for a in typing.get_args(schema) if a is not type(None)]
        if data is None:
            return
        schema = args[0]
    if dataclasses.is_dataclass(schema):
        if data is None:
            return
        if not isinstance(data, dict):
            raise _wrong_type(source, where, "a mapping (key: value)", data)
        types = _field_types(schema)
        for key, value in data.items():
            if key not in types:
                close = difflib.get_close_matches(str(key), list(types), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                known = ", ".join(types)
                raise ScenarioError(
                    f"{source}: unknown key {key!r} in {where or 'the top level'}{hint}; known keys: {known}"
                )
            _check_keys(value, types[key], f"{where}.{key}" if where else str(key), source)
    elif typing.get_origin(schema) is list:
        (item,) = typing.get_args(schema)
        if not isinstance(data, list):
            inner = {float: "numbers", int: "integers", str: "strings"}.get(item, "entries")
            raise _wrong_type(source, where, f"a list of {inner}", data)
        for i, value in enumerate(data):
            _check_keys(value, item, f"{where}[{i}]", source)
    else:
        _check_scalar(data, schema, where, source)


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """Loads and validates a scenario.

    Args:
        name_or_path: a shipped scenario name (``coop-drake list``) or a path
            to a YAML file.

    Returns:
        The validated Scenario; its ``name`` defaults to the file stem.

    Raises:
        FileNotFoundError: the scenario file does not exist.
        ScenarioError: unknown key, wrong type or invalid value (the message
            names the key and the file).
    """
    path = scenario_path(name_or_path)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{path}: not valid YAML: {e}") from None
    _check_keys(raw, Scenario, "", path)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except (RuntimeError, ValueError, TypeError, AssertionError) as e:
        raise ScenarioError(f"{path}: {e}") from None
    if not scenario.name:
        scenario.name = os.path.splitext(os.path.basename(path))[0]
    return scenario.validate()
