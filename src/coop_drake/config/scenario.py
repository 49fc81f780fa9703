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



import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw

from coop_drake.config.controller_config import ControllerConfig
from coop_drake.config.fault_config import FaultConfig, FaultConfigError
from coop_drake.config.field_types import check_field_types, first_nan_field
from coop_drake.config.hardware_config import HardwareConfig
from coop_drake.config.model_checks import (
    GRASP_MARGIN,
    MAX_GRASP_DISTANCE,
    check_scenario_models,
    describe_frames,
    load_geometry_bounds,
    model_errors,
)
from coop_drake.config.model_files import environment_packages, make_parser, model_path, package_xml_name, scenario_path
from coop_drake.config.pose_schema import (
    PROJECT_POSE_KEYS,
    TRANSFORM_POSE_KEYS,
    AngleAxis,
    Identity,
    Rpy,
    rotation_rpy_deg,
)
from coop_drake.config.trajectory_config import TrajectoryConfig
from coop_drake.config.yaml_loading import check_keys, load_yaml_unique_keys, read_yaml_text
from coop_drake.errors import (
    GainError,
    MissingPackageError,
    ParameterEstimateError,
    ScenarioError,
    TrajectoryConfigError,
)
from coop_drake.numerics.checks import positive_seconds, require_type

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
            manifest = path / "package.xml"
            if manifest.is_file() and (declared := package_xml_name(manifest)) != name:
                raise ScenarioError(f"{self._label()}: packages.{name}: folder {folder!r} holds the package "
                                    f"{declared!r} (its package.xml), not {name!r}; name it {declared!r} or give the "
                                    f"folder of package {name!r}")
            folders[name] = str(path.resolve())
        return folders

    def _model_path(self, reference: str, owner: str, missing: str,
                    packages: Mapping[str, str] | None) -> str:
        """Resolves a model reference with the scenario's packages (``packages``: those of
        :meth:`package_folders`, when the caller has them already); errors start with
        ``owner`` / ``missing``."""
        with model_errors(f"{self._label()}: {owner}", f"{self._label()}: {missing}"):
            return model_path(reference, self.base_dir, self.package_folders() if packages is None else packages)

    def arm_model_path(self, i: int, packages: Mapping[str, str] | None = None) -> str:
        """Returns the resolved model file path of arm i (ScenarioError if it does not resolve).

        ``packages``: :meth:`package_folders`, if the caller has them (resolving several
        references, so that the package paths are crawled once); found here if None.
        """
        owner = f"arm {self.arms[i].name!r}"
        return self._model_path(self.arms[i].model, owner, f"{owner}: model file missing", packages)

    def load_model_path(self, packages: Mapping[str, str] | None = None) -> str:
        """Returns the resolved model file path of the load (ScenarioError if it does not resolve);
        ``packages`` as for :meth:`arm_model_path`."""
        return self._model_path(self.load.model, "load", "load model file missing", packages)

    def validate(self) -> "Scenario":
        """Checks the scenario; raises ScenarioError naming the problem (ArgumentTypeError, a TypeError
        and a ValueError, for a field of the wrong type: ``scenario.time_step must be a number``). Returns self."""
        check_field_types(self, "scenario", recurse=(ArmSpec, LoadSpec, Pose, TrajectoryConfig))
        label = self._label()
        for section in ("controller", "faults", "hardware"):
            nan = first_nan_field(getattr(self, section), section)
            if nan is not None:
                raise ScenarioError(f"{label}: {nan} is NaN; give a number")
        if not (np.isfinite(self.time_step) and 0.0 < self.time_step <= MAX_TIME_STEP):
            raise ScenarioError(
                f"{label}: time_step must be in (0, {MAX_TIME_STEP}] s, got {self.time_step}"
            )
        try:
            self.run_duration()
        except ValueError as e:
            raise ScenarioError(f"{label}: {e}") from None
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
            self.trajectory.check()
        except TrajectoryConfigError as e:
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

    def run_duration(self, duration=None) -> float:
        """How long a run of the scenario lasts (s): ``duration`` if given, else the scenario's
        ``duration``; checked (the one check of a duration: finite and > 0).

        Raises:
            ValueError: ``duration must be a finite number of seconds > 0, got …``.
        """
        return positive_seconds("duration", self.duration if duration is None else duration)

    def hardware_config(self) -> HardwareConfig:
        """The validated ``hardware:`` section, or its defaults when the file has none."""
        config = self.hardware if self.hardware is not None else HardwareConfig()
        try:
            return config.validate([a.name for a in self.arms], self.time_step)
        except ScenarioError as e:
            raise ScenarioError(f"{self._label()}: {e}") from None

    def _check_models(self, label: str) -> None:
        """Masses of the arm and load bodies, the arms' tool frames, the load's COM, grasp points on the load
        (:func:`coop_drake.config.model_checks.check_scenario_models`)."""
        check_scenario_models(self, label)


def _check_pose_form(data: dict, where: str, source: str) -> None:
    """A pose in a file takes one form (``xyz``/``rpy_deg`` or Drake's ``translation``/``rotation``)."""
    if set(data) & set(PROJECT_POSE_KEYS) and set(data) & set(TRANSFORM_POSE_KEYS):
        raise ScenarioError(f"{source}: {_mixed_pose_message(where or 'the pose')}")


def _check_no_loader_keys(data: dict, where: str, source: str) -> None:
    """A scenario file does not set the fields the loader sets."""
    for key in data:
        if key in _LOADER_FIELDS:
            raise ScenarioError(
                f"{source}: {key!r} is not a key of a scenario file: it is set by the loader (the file's folder)"
            )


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
        FileNotFoundError: the scenario file does not exist (or is a folder).
        ScenarioError: a file that is not UTF-8 text, unknown or duplicated key, wrong type, invalid value,
            empty file or no ``load:`` with a ``model:`` (the message names the
            key and the file).
    """
    require_type("name_or_path", name_or_path, (str, os.PathLike), "a scenario name or a path")
    path = scenario_path(name_or_path)
    text = read_yaml_text(path, "scenario file")
    return scenario_from_yaml(text, path, os.path.dirname(path), os.path.splitext(os.path.basename(path))[0])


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
    check_keys(raw, Scenario, "", source,
               mapping_rules={Pose: _check_pose_form, Scenario: _check_no_loader_keys})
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
    require_type("scenario", scenario, Scenario, "a Scenario (from load_scenario)")
    return make_parser(plant, scenario.package_folders(), auto_renaming=auto_renaming)
