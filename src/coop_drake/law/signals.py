"""The one table of the signals a run logs: :data:`SIGNALS`.

Each :class:`SignalSpec` says what a logged signal is — its name, where it is computed
(``source``: the controller's law, its measurement, its force estimate or its state;
the plant, the trajectory, the wrist sensors, the internal-force estimator, a fault),
its size as a rule of n (joints), k (arms) and s_r (robot parameters), the unit and
the label of each of its components, and what it means (with the paper's equation).
Everything that names a signal is generated from this table:

* the controller's output ports, their typed getters ``get_<name>_output_port()`` and
  the port list of its docstring (:mod:`coop_drake.systems.controller`), and the size
  of its ``logged_signals`` port (:func:`logged_signals_size`);
* the signals a simulation logs, with their units and labels
  (:func:`coop_drake.app.logged_signals.logged_signal_catalogue`), and those the hardware
  loop logs (``coop-drake control``): the same labels for the same signal;
* the unit of each column of the tidy log table (:func:`component_units`, read by
  :mod:`coop_drake.app.output.log_table`) and the grouping of the parameter estimates
  the figures draw (:func:`parameter_kind`);
* the port list of the docs (``docs/guide.md``; a test checks it against the table).

Adding a logged output of the law: a row here (``source="law"``, ``field`` the law
output's attribute), that attribute in the compiled law's output
(:data:`coop_drake.law.layout.LAW_OUTPUT`, filled by the kernel) and in the numpy
reference (:func:`coop_drake.law.reference_law.evaluate_control_law`).

No pydrake here: this is a description the lower layers can read.
"""

from __future__ import annotations

import dataclasses
import textwrap
from collections.abc import Callable, Iterable, Sequence
from typing import NamedTuple

__all__ = ["CONTROLLER_SOURCES", "PARAMETER_KINDS", "SIGNALS", "SignalDimensions", "SignalSize", "SignalSpec",
           "UnitParts", "component_units", "controller_signals", "logged_signals_size", "parameter_kind", "signal",
           "port_list_lines"]

#: Where the controller's outputs are read: its law output (the time-dependent half),
#: its measurement (the state-only half), its internal force estimate (F_I, e_f) and its
#: continuous state [P̂_r; P̂_o; ∫e_f].
CONTROLLER_SOURCES = ("law", "measurement", "force", "state")


class SignalDimensions(NamedTuple):
    """What the sizes and labels of the signals depend on.

    Attributes:
        arm_names: the k arms' names, in the stacked order.
        num_joints: n_i of each arm.
        robot_parameter_labels: one label per entry of P̂_r (``<arm>/<body>.m`` …,
            :meth:`coop_drake.dynamics.robot_parameters.RobotParameterLayout.labels`).
    """

    arm_names: tuple[str, ...]
    num_joints: tuple[int, ...]
    robot_parameter_labels: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return int(sum(self.num_joints))

    @property
    def k(self) -> int:
        return len(self.arm_names)

    @property
    def s_r(self) -> int:
        return len(self.robot_parameter_labels)


@dataclasses.dataclass(frozen=True)
class SignalSize:
    """A size linear in the dimensions: ``n·n + k·k + s_r·s_r + const``."""

    const: int = 0
    n: int = 0
    k: int = 0
    s_r: int = 0

    def __call__(self, dims: SignalDimensions) -> int:
        return self.const + self.n * dims.n + self.k * dims.k + self.s_r * dims.s_r

    def __add__(self, other: SignalSize) -> SignalSize:
        return SignalSize(*(getattr(self, f.name) + getattr(other, f.name) for f in dataclasses.fields(self)))

    def __str__(self) -> str:
        terms = [f"{'' if c == 1 else c}{name}" for name, c in (("n", self.n), ("s_r", self.s_r), ("k", self.k)) if c]
        return " + ".join(terms + ([str(self.const)] if self.const or not terms else []))


@dataclasses.dataclass(frozen=True)
class UnitParts:
    """The units of a signal's components: consecutive parts ``(unit, width)`` repeated
    along the components (``("m", 3), ("rad", 3)``: 3 positions then 3 angles; over 6k
    components the pair repeats per arm). A width of None is an equal share of the
    components (``[q; q̇]``: two halves). ``text`` is the one-line form the logs keep
    (``"m | rad"``)."""

    parts: tuple[tuple[str, int | None], ...]

    @property
    def text(self) -> str:
        return " | ".join(unit for unit, _ in self.parts)

    def components(self, width: int) -> list[str]:
        fixed = sum(w for _, w in self.parts if w is not None)
        shared = [w for _, w in self.parts if w is None]
        share = (width - fixed) // len(shared) if shared else 0
        period = [unit for unit, w in self.parts for _ in range(share if w is None else w)]
        if not period or width % len(period):
            raise ValueError(f"units {self.text!r} do not divide {width} components")
        return period * (width // len(period))


def _one(unit: str) -> UnitParts:
    return UnitParts(((unit, 1),))


#: The kind (the figures' grouping) and unit of each parameter entry, from the last part
#: of its label (``…/iiwa_link_3.m``, ``…/iiwa_joint_2.armature``, ``P_o/m``); any other
#: (Ixx … Iyz) is a rotational inertia in kg·m² (units of revolute joints).
_PARAMETER_KINDS = {"m": ("mass", "kg"), "hx": ("first moment", "kg·m"), "hy": ("first moment", "kg·m"),
                    "hz": ("first moment", "kg·m"), "armature": ("armature", "kg·m²"),
                    "friction": ("friction", "N·m·s")}
_ROTATIONAL_INERTIA = ("rotational inertia", "kg·m²")
#: The parameter kinds, in the order the figures draw them.
PARAMETER_KINDS = ("mass", "first moment", "rotational inertia", "armature", "friction")


def parameter_kind(label: str) -> tuple[str, str]:
    """(kind, unit) of a parameter estimate from its label: kind one of mass, first
    moment, rotational inertia, armature, friction."""
    return _PARAMETER_KINDS.get(label.rsplit(".", 1)[-1].rsplit("/", 1)[-1], _ROTATIONAL_INERTIA)


@dataclasses.dataclass(frozen=True)
class SignalSpec:
    """One logged signal (a row of :data:`SIGNALS`).

    Attributes:
        name: the signal's name in the log (and the controller's output port's).
        source: where it is computed: one of :data:`CONTROLLER_SOURCES` (a controller
            output) or ``plant``, ``trajectory``, ``sensor``, ``estimator``, ``fault``.
        size: its size (:class:`SignalSize`).
        units: the units of its components (:class:`UnitParts`), or None: from the
            labels (:func:`parameter_kind`, the parameter estimates).
        labels: its column labels from the :class:`SignalDimensions`.
        description: what it is, with the paper's equation (the docstrings' text).
        field: for a controller output, the attributes of its source's value stacked
            into it (``("w", "rate")``: [w_t, λ_t]).
        unit_text: the one-line unit of the logs when ``units`` is None.
        optional: logged only when the run has it (faults).
        bundled: a controller output stacked into ``logged_signals`` (all but ``actuation``).
    """

    name: str
    source: str
    size: SignalSize
    units: UnitParts | None
    labels: Callable[[SignalDimensions], list[str]]
    description: str
    field: tuple[str, ...] = ()
    unit_text: str = ""
    optional: bool = False
    bundled: bool = True

    @property
    def in_controller(self) -> bool:
        return self.source in CONTROLLER_SOURCES

    @property
    def unit(self) -> str:
        """The one-line unit the logs keep (``"m | rad"``)."""
        return self.units.text if self.units is not None else self.unit_text

    def component_units(self, labels: Sequence[str]) -> list[str]:
        """The unit of each component, given its labels."""
        if self.units is None:
            return [parameter_kind(label)[1] for label in labels]
        return self.units.components(len(labels))


def _joint_labels(prefix: str) -> Callable[[SignalDimensions], list[str]]:
    """``arm/<prefix><j>`` for every joint j = 1 … n_i of every arm, in the stacked order."""
    return lambda d: [f"{a}/{prefix}{j + 1}" for a, n in zip(d.arm_names, d.num_joints) for j in range(n)]


_WRENCH = ("fx", "fy", "fz", "tx", "ty", "tz")
_POSE = ["x", "y", "z", "rx", "ry", "rz"]
_TWIST = ["vx", "vy", "vz", "wx", "wy", "wz"]
_FORCE_UNITS = UnitParts((("N", 3), ("N·m", 3)))
_ARM_STATE_UNITS = UnitParts((("rad", None), ("rad/s (m, m/s for prismatic joints)", None)))


def _arm_state_labels(d: SignalDimensions) -> list[str]:
    return _joint_labels("q")(d) + _joint_labels("qdot")(d)


def _wrench_labels(d: SignalDimensions) -> list[str]:
    return [f"{a}/{c}" for a in d.arm_names for c in _WRENCH]


def _fixed(labels: Iterable[str]) -> Callable[[SignalDimensions], list[str]]:
    return lambda d: list(labels)


def _per_arm(d: SignalDimensions) -> list[str]:
    return list(d.arm_names)


def _parameter_labels(d: SignalDimensions) -> list[str]:
    # imported here: the load regressor's module compiles numba kernels, and the log's
    # readers (log_table, figures) import this table without needing numba
    from coop_drake.dynamics.load_regressor import LOAD_PARAMETER_NAMES

    return [f"P_r/{label}" for label in d.robot_parameter_labels] + [f"P_o/{name}" for name in LOAD_PARAMETER_NAMES]


_N, _K, _6K = SignalSize(n=1), SignalSize(k=1), SignalSize(k=6)

#: Every signal a run logs, in the order of the log.
SIGNALS = (
    SignalSpec("arm_state", "plant", SignalSize(n=2), _ARM_STATE_UNITS, _arm_state_labels,
               "stacked [q_1 … q_k; q̇_1 … q̇_k], arms in construction order"),
    SignalSpec("actuation", "law", _N, _one("N·m (N for prismatic joints)"), _joint_labels("tau"),
               "joint torques τ (eq. 44), stacked", field=("tau",), bundled=False),
    SignalSpec("load_state", "plant", SignalSize(13), UnitParts((("quaternion", 4), ("m", 3), ("rad/s", 3),
                                                                  ("m/s", 3))),
               _fixed(["qw", "qx", "qy", "qz", "x", "y", "z", "wx", "wy", "wz", "vx", "vy", "vz"]),
               "the load's free-body state [quaternion; p; ω; v] (world frame)"),
    SignalSpec("desired_load_state", "trajectory", SignalSize(19),
               UnitParts((("m", 3), ("quaternion", 4), ("m/s", 3), ("rad/s", 3), ("m/s²", 3), ("rad/s²", 3))),
               _fixed(["x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz", "ax", "ay", "az",
                       "alx", "aly", "alz"]),
               "[p_d; quaternion; v_d; ω_d; a_d; α_d] of the load trajectory"),
    SignalSpec("load_pose_error", "law", SignalSize(6), UnitParts((("m", 3), ("rad", 3))), _fixed(_POSE),
               "e = [p − p_d; log(R R_dᵀ)] (eq. 29)", field=("e",)),
    SignalSpec("reference_velocity", "law", _N, _one("rad/s"), _joint_labels("vr"),
               "v_r (eq. 33)", field=("v_r",)),
    SignalSpec("velocity_error", "law", _N, _one("rad/s"), _joint_labels("s"),
               "q̇ − v_r (eq. 36 without the weight)", field=("s_r",)),
    SignalSpec("weighted_velocity_error", "law", _N, _one("rad/s"), _joint_labels("rho"),
               "ρ_r = w_t (q̇ − v_r) (eq. 36)", field=("rho_r",)),
    SignalSpec("load_velocity_error", "law", SignalSize(6), UnitParts((("m/s", 3), ("rad/s", 3))), _fixed(_TWIST),
               "ẋ − v_o (eq. 37 without the weight)", field=("s_o",)),
    SignalSpec("parameter_estimates", "state", SignalSize(7, s_r=1), None, _parameter_labels,
               "[P̂_r; P̂_o] (eqs. 46–47; P̂_r's layout: ``arm_set.parameter_layout``)", field=("P_r", "P_o"),
               unit_text="kg, kg·m, kg·m²; armature kg·m², friction N·m·s (kg, N·s/m prismatic)"),
    SignalSpec("measured_wrenches", "sensor", _6K, _FORCE_UNITS, _wrench_labels,
               "F_e per arm as the controller sees it (after a wrench fault, if any; eqs. 2, 4)"),
    SignalSpec("internal_force", "estimator", _6K, _FORCE_UNITS, _wrench_labels,
               "F_I = (I − G⁺G)F_e (eq. 16)"),
    SignalSpec("object_wrench", "estimator", SignalSize(6), _FORCE_UNITS, _fixed(_WRENCH),
               "the wrench the arms apply on the load, G F_e (eq. 9)"),
    SignalSpec("internal_force_error", "force", _6K, _FORCE_UNITS, _wrench_labels,
               "e_f = F_I − F_I,d (Section 2.3)", field=("e_f",)),
    SignalSpec("internal_force_integral", "state", _6K, UnitParts((("N·s", 3), ("N·m·s", 3))), _wrench_labels,
               "∫e_f (the integral of eq. 45)", field=("int_e_f",)),
    SignalSpec("null_space_residual", "measurement", _K, _one("rad"), _per_arm,
               "‖P_Ji ∇H_i‖ (Proposition 5)", field=("null_space_residual",)),
    SignalSpec("jacobian_condition", "measurement", _K, _one("1"), _per_arm,
               "condition number of J_i (assumption A4)", field=("jacobian_condition",)),
    SignalSpec("singularity_damping", "measurement", _K, _one("1"), _per_arm,
               "damping of J_i⁺ in use (0 away from singular postures; see "
               "``ControllerGains.singularity_threshold``)", field=("damping",)),
    SignalSpec("load_pose_disagreement", "measurement", SignalSize(2), UnitParts((("m", 1), ("rad", 1))),
               _fixed(["position", "angle"]),
               "largest distance between the load poses the arms' kinematics give and arm 1's "
               "(zero for rigid grasps, A1)", field=("load_pose_disagreement",)),
    SignalSpec("weight", "law", SignalSize(2), UnitParts((("1", 1), ("1/s", 1))), _fixed(["w", "lambda_t"]),
               "[w_t, λ_t = ẇ_t / w_t] (eqs. 36, 42)", field=("w", "rate")),
    SignalSpec("true_wrenches", "sensor", _6K, _FORCE_UNITS, _wrench_labels,
               "F_e the wrist sensors measure before a wrench fault", optional=True),
    SignalSpec("true_internal_force_error", "estimator", _6K, _FORCE_UNITS, _wrench_labels,
               "e_f from the wrenches before a wrench fault", optional=True),
    SignalSpec("measured_arm_state", "fault", SignalSize(n=2), _ARM_STATE_UNITS, _arm_state_labels,
               "[q; q̇] as the controller sees it (after a joint velocity noise)", optional=True),
)

_BY_NAME = {s.name: s for s in SIGNALS}
if len(_BY_NAME) != len(SIGNALS):
    raise ImportError("SIGNALS names a signal twice")


def signal(name: str) -> SignalSpec:
    """The row of :data:`SIGNALS` named ``name`` (KeyError naming the known ones)."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"no logged signal {name!r}; the signals are {list(_BY_NAME)}") from None


def controller_signals() -> tuple[SignalSpec, ...]:
    """The controller's outputs, in the table's order (``actuation`` first)."""
    return tuple(s for s in SIGNALS if s.in_controller)


def logged_signals_size() -> SignalSize:
    """The size of the controller's ``logged_signals`` port: every bundled output's."""
    total = SignalSize()
    for s in controller_signals():
        if s.bundled:
            total = total + s.size
    return total


def component_units(name: str, labels: Iterable[str]) -> list[str] | None:
    """The unit of each component of the logged signal ``name`` with these column labels,
    or None for a signal the table does not know (a log of another version)."""
    spec = _BY_NAME.get(name)
    if spec is None:
        return None
    try:
        return spec.component_units(list(labels))
    except ValueError:
        return None


def port_list_lines(indent: str = "", width: int = 92) -> list[str]:
    """The controller's output ports as ``<name>: (<size>) <description>.`` lines (wrapped
    at ``width``), then ``logged_signals``: the list of the controller's docstring."""
    entries = [(s.name, s.size, s.description) for s in controller_signals()]
    entries.append(("logged_signals", logged_signals_size(), "every output above but ``actuation``, stacked in "
                                                              "the order listed"))
    lines = []
    for name, size, description in entries:
        lines += textwrap.wrap(f"{name}: ({size}) {description}.", width, initial_indent=indent,
                               subsequent_indent=indent + "    ", break_on_hyphens=False)
    return lines
