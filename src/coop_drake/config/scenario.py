"""Typed scenario description, loaded from YAML.

A scenario names the arms (model file, base pose, grasp pose on the load, a
nominal joint posture for the inverse kinematics, the tool frame), the load
(model file, body, initial pose), the packages its model URLs refer to, the time
step and gravity. See docs/scenarios.md for the schema and an example. Load one with
:func:`load_scenario`; parse its models with :func:`scenario_parser`.

The dataclasses are plain Python dataclasses read with
:func:`pydrake.common.yaml.yaml_load_typed`; unknown or misspelled keys are
rejected with a message that names the key and where it is, and so are a key
given twice in one mapping (named with both lines), an empty file and a file
without ``load:`` and its ``model:`` (a file never gets a default load). New
fields can be added to :class:`Scenario` (with defaults) without breaking
existing files.
"""



import contextlib
import dataclasses
import difflib
import math
import os
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw

from coop_drake.config.controller_config import ControllerConfig
from coop_drake.config.fault_config import FaultConfig, FaultConfigError
from coop_drake.config.hardware_config import HardwareConfig
from coop_drake.config.model_files import (
    check_package_references,
    environment_packages,
    make_parser,
    model_path,
    scenario_path,
)
from coop_drake.config.pose_schema import (
    PROJECT_POSE_KEYS,
    TRANSFORM_POSE_KEYS,
    AngleAxis,
    Identity,
    Rpy,
    rotation_rpy_deg,
)
from coop_drake.config.trajectory_config import TrajectoryConfig
from coop_drake.errors import GainError, MissingPackageError, ParameterEstimateError, ScenarioError

__all__ = [
    "Pose", "ArmSpec", "LoadSpec", "Scenario", "ScenarioError", "load_scenario", "scenario_parser", "MAX_TIME_STEP",
    "MIN_BASE_SEPARATION", "GRASP_MARGIN", "MAX_GRASP_DISTANCE", "DEFAULT_TOOL_MASS", "ADDED_TOOL_RADIUS",
    "load_geometry_bounds", "describe_frames", "scenario_from_yaml", "load_yaml_unique_keys",
]

#: Largest accepted simulation time step, in seconds: what the closed chain tolerates.
#: Measured on two_iiwa_box over 1 s (largest tool/grasp mismatch, the run stops at
#: 1 mm): 2.7 µm at 1 ms, 11 µm at 2 ms (~h^2); beyond, the drift grows faster than h^2
#: (40 µm at 2.5 ms, 0.33 mm at 3 ms, 1.5 mm at 4 ms) and at 5 and 10 ms the run diverges
#: within 0.06 s. See docs/scenarios.md ("Time step") for the full runs.
MAX_TIME_STEP = 0.002
#: Two arm bases closer than this (m) are taken to coincide.
MIN_BASE_SEPARATION = 0.05
#: A grasp point may lie this far (m, per axis) outside the load geometry's bounding box.
GRASP_MARGIN = 0.02
#: For a load body without any geometry: largest grasp distance (m) from its COM.
MAX_GRASP_DISTANCE = 0.5
#: Default mass (kg) of the tool body added at an arm's ``tool_frame``.
DEFAULT_TOOL_MASS = 0.05
#: The added tool body is a uniform solid sphere of this radius (m) centred on the tool
#: frame origin: rotational inertia 2/5 m r^2 about every axis (8e-6 kg m^2 at 0.05 kg).
ADDED_TOOL_RADIUS = 0.02
#: Scenario fields that are set by :func:`load_scenario`, not written in the YAML file.
_LOADER_FIELDS = ("base_dir",)



@dataclass
class Pose:
    """A rigid pose: position ``xyz`` in metres, orientation ``rpy_deg`` in degrees.

    The rotation is ``R = Rz(yaw) Ry(pitch) Rx(roll)`` with ``rpy_deg = [roll,
    pitch, yaw]`` (Drake's and URDF's convention).

    A pose may instead be written in the form of Drake's
    ``pydrake.common.schema.Transform``: ``translation`` (m) and ``rotation``
    (``!Rpy {deg: [...]}``, ``!AngleAxis {angle_deg: θ, axis: [...]}`` or
    ``!Identity {}``; see :mod:`coop_drake.config.pose_schema`). :meth:`check`
    turns that form into ``xyz`` and ``rpy_deg`` (and clears ``translation`` and
    ``rotation``); one pose may not mix the two forms.
    """

    xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    translation: list[float] | None = None
    rotation: None | Rpy | AngleAxis | Identity = None

    def check(self, where: str) -> None:
        """Raises ScenarioError unless xyz and rpy_deg are finite 3-vectors (after
        :meth:`resolve_transform_form`)."""
        self.resolve_transform_form(where)
        for key in ("xyz", "rpy_deg"):
            value = getattr(self, key)
            if len(value) != 3 or not np.all(np.isfinite(np.asarray(value, dtype=float))):
                raise ScenarioError(f"{where}.{key} must be 3 finite numbers, got {list(value)}")

    def resolve_transform_form(self, where: str = "pose") -> "Pose":
        """Moves a ``schema.Transform``-form pose (``translation``, ``rotation``) into
        ``xyz`` and ``rpy_deg``; nothing to do for a pose in the project's form.

        Raises:
            ScenarioError: the pose mixes both forms (``xyz``/``rpy_deg`` not zero
                beside ``translation``/``rotation``), or a bad ``translation`` or ``rotation``.
        """
        if self.translation is None and self.rotation is None:
            return self
        if np.any(np.asarray(self.xyz, dtype=float)) or np.any(np.asarray(self.rpy_deg, dtype=float)):
            raise ScenarioError(_mixed_pose_message(where))
        if self.translation is not None:
            value = list(self.translation)
            if len(value) != 3 or not np.all(np.isfinite(np.asarray(value, dtype=float))):
                raise ScenarioError(f"{where}.translation must be 3 finite numbers, got {value}")
            self.xyz = [float(x) for x in value]
        if self.rotation is not None:
            try:
                self.rpy_deg = rotation_rpy_deg(self.rotation, where)
            except ValueError as e:
                raise ScenarioError(str(e)) from None
        self.translation, self.rotation = None, None
        return self

    def to_rigid_transform(self) -> RigidTransform:
        """Returns the pose as a Drake RigidTransform."""
        self.resolve_transform_form()
        rpy = RollPitchYaw(np.deg2rad(np.asarray(self.rpy_deg, dtype=float)))
        return RigidTransform(rpy, np.asarray(self.xyz, dtype=float))

    def is_identity(self) -> bool:
        """True if xyz and rpy_deg are all zero."""
        self.resolve_transform_form()
        return not np.any(np.asarray(self.xyz, dtype=float)) and not np.any(np.asarray(self.rpy_deg, dtype=float))


def _mixed_pose_message(where: str) -> str:
    return (f"{where} mixes two pose forms: give either xyz and rpy_deg, or Drake's schema.Transform "
            f"translation and rotation (e.g. rotation: !Rpy {{deg: [0, 0, 90]}}), not keys of both")


@dataclass
class ArmSpec:
    """One arm.

    The arm's tool (grasp) frame is the body frame of ``tool_body``, which hangs
    from the arm through the fixed joint ``sensor_joint`` (the wrist force/torque
    sensor). A model that has both (the shipped iiwa14.sdf) is used as it is. For
    a model that has neither (Drake's iiwa14 and Panda files), name the frame to
    mount the tool on with ``tool_frame``: the library then adds, in every plant
    it builds from the scenario, a body ``tool_body`` of mass ``tool_mass`` (a
    solid sphere of radius :data:`ADDED_TOOL_RADIUS` centred on its frame origin)
    welded by a joint ``sensor_joint`` at ``X_FrameTool = tool_offset``.

    Attributes:
        name: unique name; also the arm's model instance name in the plant.
        model: a model reference: a shipped model file name (see
            :func:`coop_drake.config.model_files.list_models`), a path (relative:
            to the scenario file's folder), or ``package://NAME/PATH``.
        base_pose: pose of the arm's base body in the world.
        grasp_pose: pose of the arm's tool frame in the LOAD body frame
            (``X_LoadTool``); the weld constraint holds the tool there.
        nominal_q: nominal joint posture (model units: rad or m), the cost
            target of the initial inverse kinematics; empty means zeros.
        base_body: body welded to the world; empty means the model's first body.
        tool_body: the body carrying the weld constraint (the grasp frame is its
            body frame); with ``tool_frame``, the name of the added body.
        sensor_joint: the fixed joint between the last link and the tool whose
            reaction is the wrist force/torque measurement; with
            ``tool_frame``, the name of the added joint.
        tool_frame: empty (default): the model has ``tool_body`` and
            ``sensor_joint``. Otherwise a body or frame name of the model to
            which the tool body is added.
        tool_offset: pose of the added tool frame in ``tool_frame``
            (only with ``tool_frame``).
        tool_mass: mass (kg, > 0) of the added tool body (only with ``tool_frame``).
    """

    name: str = ""
    model: str = "iiwa14.sdf"
    base_pose: Pose = field(default_factory=Pose)
    grasp_pose: Pose = field(default_factory=Pose)
    nominal_q: list[float] = field(default_factory=list)
    base_body: str = ""
    tool_body: str = "tool"
    sensor_joint: str = "wrist_ft_sensor"
    tool_frame: str = ""
    tool_offset: Pose = field(default_factory=Pose)
    tool_mass: float = DEFAULT_TOOL_MASS

    def check_tool(self, where: str) -> None:
        """Raises ScenarioError for an invalid tool_offset / tool_mass, or for either without tool_frame."""
        self.tool_offset.check(f"{where}.tool_offset")
        if not (math.isfinite(self.tool_mass) and self.tool_mass > 0):
            raise ScenarioError(f"{where}.tool_mass must be a finite mass > 0 kg, got {self.tool_mass}")
        if not self.tool_frame and (not self.tool_offset.is_identity() or self.tool_mass != DEFAULT_TOOL_MASS):
            raise ScenarioError(
                f"{where}: tool_offset and tool_mass describe a tool body added at tool_frame; set tool_frame "
                "(a body or frame of the model) or remove them"
            )


@dataclass
class LoadSpec:
    """The load (a single free body).

    Attributes:
        model: a model reference, as :attr:`ArmSpec.model`.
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
        time_step: discrete plant time step (s), in (0, :data:`MAX_TIME_STEP`] = (0, 0.002].
        gravity: gravity vector in the world (m/s^2).
        duration: default length of a simulation run (s), > 0.
        controller: gains, weighting and initial estimate of the adaptive
            controller (:class:`coop_drake.config.controller_config.ControllerConfig`).
        trajectory: the desired load motion
            (:class:`coop_drake.config.trajectory_config.TrajectoryConfig`).
        faults: sensor faults and model errors of the run
            (:class:`coop_drake.config.fault_config.FaultConfig`); None (default): none.
        hardware: the LCM interface of ``coop-drake hardware-sim`` / ``control``
            (:class:`coop_drake.config.hardware_config.HardwareConfig`); None
            (default): its defaults (:meth:`hardware_config`).
        packages: package name -> folder, for ``package://NAME/...`` model
            references and the URLs inside the model files; a relative folder
            is relative to ``base_dir``. They come before (override) the packages
            found through the environment variables ``COOP_DRAKE_PACKAGE_PATH``
            and ``ROS_PACKAGE_PATH`` (see :meth:`package_folders`), and these
            before Drake's own (its remote ``drake_models``, downloaded on first
            use).
        base_dir: the folder that relative model paths and package folders are
            resolved against. :func:`load_scenario` sets it to the YAML file's
            folder (it is not a key of the file); empty (a Scenario built in
            Python): the current directory.

    Validation (:meth:`validate`) also resolves the model references (and every
    ``package://`` URL inside the files) and parses the model files: every arm
    body and the load body must have a finite mass > 0 (read from the file and
    from the parsed plant; Drake itself silently replaces an invalid inertia by
    a 1 kg default, so its parser warnings are turned into errors too), except
    that an arm body rigidly welded to its parent (or the base body) may be
    massless (mass 0, e.g. the Panda's ``panda_link8``: its 10 inertial
    parameters are then zero in the controller's model, and adaptation may move
    their estimate like any other); each arm's tool frame must exist (see
    :class:`ArmSpec`); the load
    body frame origin must be its centre of mass; each arm's ``nominal_q``, if
    given, has one entry per joint of the model, each within the joint's
    position limits; and each grasp point (the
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
    faults: FaultConfig | None = None
    hardware: HardwareConfig | None = None
    packages: dict[str, str] = field(default_factory=dict)
    base_dir: str = ""

    @property
    def num_arms(self) -> int:
        return len(self.arms)

    def _label(self) -> str:
        return f"scenario {self.name!r}" if self.name else "scenario"

    def package_folders(self) -> dict[str, str]:
        """Package name -> absolute folder for the scenario's ``package://`` URLs.

        The packages found through ``COOP_DRAKE_PACKAGE_PATH`` and
        ``ROS_PACKAGE_PATH``
        (:func:`coop_drake.config.model_files.environment_packages`; an entry
        that is not a folder is skipped and logged), then the scenario's
        ``packages:`` (relative folders joined to ``base_dir``), which replace an
        environment package of the same name. Drake's own packages are not
        listed: a URL of a package not listed here resolves through Drake
        (``drake_models``: downloaded on first use).

        Raises:
            MissingPackageError: a ``packages:`` folder does not exist (naming
                the field and the folder), or an unreadable package.xml.
        """
        folders = environment_packages()
        for name, folder in self.packages.items():
            if not name or "/" in name:
                raise ScenarioError(f"{self._label()}: packages: a package name must be non-empty without '/', "
                                    f"got {name!r}")
            path = Path(folder).expanduser()
            if not path.is_absolute():
                path = Path(self.base_dir or ".") / path
            if not path.is_dir():
                raise MissingPackageError(
                    f"{self._label()}: packages.{name}: folder {folder!r} does not exist (looked for {str(path)!r})",
                    package=name,
                )
            folders[name] = str(path.resolve())
        return folders

    def _model_path(self, reference: str, owner: str, missing: str) -> str:
        """Resolves a model reference with the scenario's packages; errors start with ``owner`` / ``missing``."""
        with _model_errors(f"{self._label()}: {owner}", f"{self._label()}: {missing}"):
            return model_path(reference, self.base_dir, self.package_folders())

    def arm_model_path(self, i: int) -> str:
        """Returns the resolved model file path of arm i (ScenarioError if it does not resolve)."""
        owner = f"arm {self.arms[i].name!r}"
        return self._model_path(self.arms[i].model, owner, f"{owner}: model file missing")

    def load_model_path(self) -> str:
        """Returns the resolved model file path of the load (ScenarioError if it does not resolve)."""
        return self._model_path(self.load.model, "load", "load model file missing")

    def validate(self) -> "Scenario":
        """Checks the scenario; raises ScenarioError naming the problem. Returns self."""
        label = self._label()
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
            arm.check_tool(where)
            if not np.all(np.isfinite(np.asarray(arm.nominal_q, dtype=float))):
                raise ScenarioError(f"{where}.nominal_q must be finite, got {list(arm.nominal_q)}")
            self.arm_model_path(i)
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
        self.load_model_path()
        try:
            self.controller.initial_estimate.check()
        except ParameterEstimateError as e:
            raise ScenarioError(f"{label}: {e}") from None
        try:
            self.controller.check_kind()
        except GainError as e:
            raise ScenarioError(f"{label}: {e}") from None
        if self.faults is not None:
            try:
                self.faults.validate(len(self.arms))
            except FaultConfigError as e:
                raise ScenarioError(f"{label}: {e}") from None
        self.hardware_config()
        self._check_models(label)
        return self

    def hardware_config(self) -> HardwareConfig:
        """The validated ``hardware:`` section, or its defaults when the file has none."""
        config = self.hardware if self.hardware is not None else HardwareConfig()
        try:
            return config.validate([a.name for a in self.arms], self.time_step)
        except ScenarioError as e:
            raise ScenarioError(f"{self._label()}: {e}") from None

    def _check_models(self, label: str) -> None:
        """Masses of the arm and load bodies, the arms' tool frames, the load's COM, grasp points on the load."""
        packages = self.package_folders()
        for i, arm in enumerate(self.arms):
            path = self.arm_model_path(i)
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
        lpath = self.load_model_path()
        info = _model_info(lpath, self.load.body, packages, f"{label}: load (model {self.load.model!r})")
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
                        f"{label}: arm {arm.name!r}: grasp_pose.xyz {p.tolist()} is off the load: "
                        f"a grasp point must lie "
                        f"within the load geometry's bounding box enlarged by {GRASP_MARGIN} m, "
                        f"x in [{lo[0]:.3f}, {hi[0]:.3f}], y in [{lo[1]:.3f}, {hi[1]:.3f}], "
                        f"z in [{lo[2]:.3f}, {hi[2]:.3f}] m (load frame)"
                    )
            elif np.linalg.norm(p) > MAX_GRASP_DISTANCE:
                raise ScenarioError(
                    f"{label}: arm {arm.name!r}: grasp_pose.xyz {p.tolist()} is {np.linalg.norm(p):.3f} m "
                    f"from the load's "
                    f"centre of mass; a load without geometry allows at most {MAX_GRASP_DISTANCE} m"
                )


@contextlib.contextmanager
def _model_errors(where: str, missing: str):
    """Re-raises a missing file (FileNotFoundError) as ScenarioError after ``missing``, and a
    MissingPackageError with ``where`` in front (same class: ``coop-drake list`` tells them apart)."""
    try:
        yield
    except FileNotFoundError as e:
        raise ScenarioError(f"{missing}: {e}") from None
    except MissingPackageError as e:
        raise MissingPackageError(f"{where}: {e}", package=e.package) from None


def describe_frames(bodies, frames) -> str:
    """``"bodies: a, b; other frames: c"``: the names a tool_frame may take, for error messages."""
    others = [f for f in frames if f not in set(bodies)]
    return f"bodies: {', '.join(bodies) or 'none'}; other frames: {', '.join(others) or 'none'}"


def _check_tool_frame(arm: ArmSpec, info: "_ModelInfo", where: str) -> None:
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


def _check_nominal_q(arm: ArmSpec, info: "_ModelInfo", where: str) -> None:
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
    with _model_errors(where, where):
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
    if typing.get_origin(schema) is typing.Union:  # Optional[X], or a tagged choice of dataclasses
        args = [a for a in typing.get_args(schema) if a is not type(None)]
        if data is None:
            return
        schema = args[0] if len(args) == 1 else _tagged_choice(data, args, where, source)
    if dataclasses.is_dataclass(schema):
        if data is None:
            return
        if not isinstance(data, dict):
            raise _wrong_type(source, where, "a mapping (key: value)", data)
        if schema is Pose and set(data) & set(PROJECT_POSE_KEYS) and set(data) & set(TRANSFORM_POSE_KEYS):
            raise ScenarioError(f"{source}: {_mixed_pose_message(where or 'the pose')}")
        types = _field_types(schema)
        for key, value in data.items():
            if schema is Scenario and key in _LOADER_FIELDS:
                raise ScenarioError(
                    f"{source}: {key!r} is not a key of a scenario file: it is set by the loader (the file's folder)"
                )
            if key not in types:
                close = difflib.get_close_matches(str(key), list(types), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                known = ", ".join(types)
                raise ScenarioError(
                    f"{source}: unknown key {key!r} in {where or 'the top level'}{hint}; known keys: {known}"
                )
            _check_keys(value, types[key], f"{where}.{key}" if where else str(key), source)
    elif typing.get_origin(schema) is dict:
        key_type, value_type = typing.get_args(schema)
        if not isinstance(data, dict):
            raise _wrong_type(source, where, "a mapping (key: value)", data)
        for key, value in data.items():
            _check_scalar(key, key_type, f"{where} key {key!r}", source)
            _check_keys(value, value_type, f"{where}.{key}", source)
    elif typing.get_origin(schema) is list:
        (item,) = typing.get_args(schema)
        if not isinstance(data, list):
            inner = {float: "numbers", int: "integers", str: "strings"}.get(item, "entries")
            raise _wrong_type(source, where, f"a list of {inner}", data)
        for i, value in enumerate(data):
            _check_keys(value, item, f"{where}[{i}]", source)
    else:
        _check_scalar(data, schema, where, source)


def _tagged_choice(data, choices, where: str, source: str):
    """The dataclass of ``choices`` that the YAML tag of ``data`` names (``!Rpy`` -> ``Rpy``)."""
    tag = getattr(data, "yaml_tag", None)
    names = {f"!{c.__name__}": c for c in choices}
    if tag in names:
        return names[tag]
    got = f"the tag {tag}" if tag else "no tag"
    raise ScenarioError(f"{source}: {where} needs one of the tags {', '.join(names)} (Drake's schema.Rotation), "
                        f"e.g. {where.rsplit('.', 1)[-1]}: !Rpy {{deg: [0, 0, 90]}}; got {got}")


class _TaggedMapping(dict):
    """A YAML mapping written with a local tag (``!Rpy {deg: [...]}``): the dict and its ``yaml_tag``."""

    yaml_tag = None


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's SafeLoader, except that a mapping with a repeated key is an error.

    SafeLoader silently keeps the last value of a repeated key (and so would
    Drake's ``yaml_load_typed``). Keys brought in by a merge (``<<: *anchor``) may
    be overridden as YAML intends; only keys written twice in one mapping fail, with
    a ScenarioError naming the key and both lines (the caller adds the file).
    """

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    hash(key)
                except TypeError:  # an unhashable key: SafeLoader reports it
                    continue
                line = key_node.start_mark.line + 1
                if key in seen:
                    raise ScenarioError(
                        f"line {line}: duplicate key {key!r} (first given on line {seen[key]}); each key may appear "
                        "only once in a mapping (YAML would silently keep the last value)"
                    )
                seen[key] = line
        return super().construct_mapping(node, deep=deep)

    def construct_tagged(self, tag_suffix: str, node):
        """A node with a local tag (``!Rpy``): a mapping kept with its tag (checked by the schema walk)."""
        if isinstance(node, yaml.MappingNode):
            data = _TaggedMapping(self.construct_mapping(node, deep=True))
        elif isinstance(node, yaml.ScalarNode) and node.value == "":  # ``!Identity`` alone
            data = _TaggedMapping()
        else:
            raise ScenarioError(f"line {node.start_mark.line + 1}: the tag !{tag_suffix} must be followed by a "
                                "mapping, e.g. !Rpy {deg: [0, 0, 90]}")
        data.yaml_tag = f"!{tag_suffix}"
        return data


_UniqueKeyLoader.add_multi_constructor("!", _UniqueKeyLoader.construct_tagged)


def _check_required_keys(raw: dict, source: str) -> None:
    """A scenario file must describe its load: ``load:`` with a ``model:`` (no default box)."""
    load = raw.get("load")
    if not isinstance(load, dict) or "model" not in load:
        missing = "'load:'" if "load" not in raw else "'load.model'"
        raise ScenarioError(
            f"{source}: {missing} is required: a scenario file names its load's model, e.g. "
            "load: {model: box_load.sdf, body: load, initial_pose: {xyz: [0, 0, 0.95], rpy_deg: [0, 0, 0]}}"
        )


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """Loads and validates a scenario.

    Args:
        name_or_path: a shipped scenario name (``coop-drake list``) or a path
            to a YAML file.

    Returns:
        The validated Scenario; its ``name`` defaults to the file stem, its
        ``base_dir`` is the file's folder (relative model paths and package
        folders in the file are relative to it).

    Raises:
        FileNotFoundError: the scenario file does not exist.
        ScenarioError: unknown or duplicated key, wrong type, invalid value,
            empty file or no ``load:`` with a ``model:`` (the message names the
            key and the file).
    """
    path = scenario_path(name_or_path)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    return scenario_from_yaml(text, path, os.path.dirname(path), os.path.splitext(os.path.basename(path))[0])


def load_yaml_unique_keys(text: str, source: str):
    """Parses YAML text (PyYAML's safe loader) refusing a key given twice in one mapping.

    Raises:
        ScenarioError: a duplicate key (both lines named) or invalid YAML, after ``source``.
    """
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)
    except ScenarioError as e:  # a duplicate key
        raise ScenarioError(f"{source}: {e}") from None
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source}: not valid YAML: {e}") from None


def scenario_from_yaml(text: str, source: str, base_dir: str = "", default_name: str = "") -> Scenario:
    """Parses and validates the YAML text of a scenario, as :func:`load_scenario` does a file.

    Args:
        text: the scenario's YAML.
        source: what the text is (a file path, a trial): the errors start with it.
        base_dir: the folder relative model paths and package folders are resolved against.
        default_name: the name when the text gives none.

    Raises:
        ScenarioError: as :func:`load_scenario`.
    """
    raw = load_yaml_unique_keys(text, source)
    if raw is None:
        raise ScenarioError(f"{source}: the file is empty (no YAML mapping in it); a scenario needs at least "
                            f"'load:' and 'arms:' (see docs/scenarios.md)")
    _check_keys(raw, Scenario, "", source)
    _check_required_keys(raw, source)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except (RuntimeError, ValueError, TypeError, AssertionError) as e:
        raise ScenarioError(f"{source}: {e}") from None
    if not scenario.name:
        scenario.name = default_name
    scenario.base_dir = base_dir
    return scenario.validate()


def scenario_parser(plant, scenario: Scenario, auto_renaming: bool = True):
    """The Drake ``Parser`` to add a scenario's models to ``plant``.

    Every parser coop_drake creates for a scenario comes from here: its package
    map holds the scenario's packages (:meth:`Scenario.package_folders`), so the
    ``package://`` URLs of the model references and of the meshes inside the
    files resolve the same way in the cooperative plant, the controller's arm
    plants and the scenario checks. See
    :func:`coop_drake.config.model_files.make_parser`.
    """
    return make_parser(plant, scenario.package_folders(), auto_renaming=auto_renaming)
