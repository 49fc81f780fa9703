"""The robot parameter vector P_r (eqs. 17, 19, 46): what it holds and in which order.

The regressor Y_r(q, q̇, v, a) of property P4 (eq. 17) is linear in

* the 10 inertial parameters of every moving body of an arm,
  ``[m, m c (3), I_O (Ixx, Iyy, Izz, Ixy, Ixz, Iyz)]`` (:data:`BODY_PARAMETER_NAMES`);
* an armature I_a,j per chosen joint: the reflected rotor inertia (rotor inertia ×
  gear ratio²), which adds I_a,j to the j-th diagonal entry of D(q), so Y_r gets the
  column a_j;
* a viscous friction coefficient b_j per chosen joint (joint torque b_j q̇_j), so Y_r
  gets the column v_j.

With v = v_r the friction column is the standard Slotine–Li form: the controller's
torque (44) carries B̂ v_r, the plant's dynamics B q̇, and with P̂ = P the error
equation of Theorem 1 gains the dissipative term B s (s = q̇ − v_r), so V̇ only gets
an extra −ρᵀBρ ≤ 0.

:data:`ARM_PARAMETERS` is the one description of an arm's block of P_r — the bodies'
10 each, then the armatures, then the frictions — and :class:`ArmParameterLayout` /
:class:`RobotParameterLayout` give it for one arm and for the stacked arms: the numpy
and compiled regressors, the gains Γ_r⁻¹ (46), the initial estimates, the
controller's state size s_r and the log's labels all read it from here.

Which joints carry an armature or a friction parameter is chosen per arm by a rule
(:data:`JOINT_TERM_RULES`, :func:`modelled_joints`): ``auto`` — the joints whose model
declares a nonzero value, ``all`` — every joint, ``none`` — no joint.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from coop_drake.numerics.array_types import ArrayLike, FloatArray, IntArray
from coop_drake.numerics.buffer_layout import BufferLayout

__all__ = [
    "ARM_PARAMETERS",
    "ArmParameterLayout",
    "BODY_PARAMETER_COUNT",
    "BODY_PARAMETER_NAMES",
    "JOINT_TERM_RULES",
    "PARAMETER_KINDS",
    "RobotParameterLayout",
    "checked_joint_term_rule",
    "modelled_joints",
]

#: One body's inertial parameters in P_r, in order (h = m c; I about the body origin,
#: body frame, matrix entries as in Drake and SDF).
BODY_PARAMETER_NAMES = ("m", "hx", "hy", "hz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
BODY_PARAMETER_COUNT = len(BODY_PARAMETER_NAMES)

#: The kinds of entries of P_r, by the index :meth:`ArmParameterLayout.kinds` returns
#: (Γ_r⁻¹ of eq. 46 is given per kind).
PARAMETER_KINDS = ("mass", "first moment", "inertia", "armature", "friction")
_BODY_KINDS = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2, 2])

#: An arm's block of P_r: dimensions b (moving bodies), n_a (joints with an armature
#: parameter) and n_f (joints with a friction parameter).
ARM_PARAMETERS = BufferLayout("arm_parameters", (
    ("bodies", ("b", BODY_PARAMETER_COUNT), "inertial parameters [m, m c, I_O] of each moving body (eq. 17)"),
    ("armature", ("n_a",), "reflected rotor inertia I_a,j of each armature joint: D(q) gains I_a,j on its diagonal"),
    ("friction", ("n_f",), "viscous friction b_j of each friction joint: joint torque b_j q̇_j"),
), dimensions=("b", "n_a", "n_f"))

#: How the joints with an armature (or friction) parameter are chosen, per arm.
JOINT_TERM_RULES = ("auto", "all", "none")


def checked_joint_term_rule(what: str, rule: Any) -> str:
    """``rule`` if it is one of :data:`JOINT_TERM_RULES`.

    Raises:
        ValueError: ``"<what> must be one of auto, all, none; got …"``.
    """
    if not isinstance(rule, str) or rule not in JOINT_TERM_RULES:
        raise ValueError(f"{what} must be one of {', '.join(JOINT_TERM_RULES)}; got {rule!r}")
    return rule


def modelled_joints(rule: str, model_values: ArrayLike, what: str = "joint term") -> tuple[int, ...]:
    """The joints (indices into the arm's joint order) that get a parameter under ``rule``.

    Args:
        rule: ``"auto"`` (the joints whose ``model_values`` entry is nonzero), ``"all"``
            or ``"none"``.
        model_values: (n,) the model's value per joint (reflected inertia or damping).
        what: how error messages call the rule's option.

    Raises:
        ValueError: an unknown rule, naming ``what`` and the allowed rules.
    """
    values = np.asarray(model_values, dtype=float).reshape(-1)
    rule = checked_joint_term_rule(what, rule)
    if rule == "auto":
        return tuple(int(j) for j in np.flatnonzero(values != 0.0))
    return tuple(range(values.size)) if rule == "all" else ()


def _joint_indices(name: str, joints: Iterable[Any], n: int) -> tuple[int, ...]:
    out = tuple(int(j) for j in joints)
    if any(b <= a for a, b in zip(out, out[1:])) or any(not 0 <= j < n for j in out):
        raise ValueError(f"{name} must be increasing joint indices in [0, {n}), got {list(out)}")
    return out


@dataclasses.dataclass(frozen=True)
class ArmParameterLayout:
    """One arm's block of P_r (:data:`ARM_PARAMETERS`): 10 per body, then the armatures
    of ``armature_joints``, then the frictions of ``friction_joints``.

    Attributes:
        body_names: the arm's moving bodies, in the order of their parameters.
        joint_names: the arm's joints, in the order of its generalized coordinates.
        armature_joints: indices into ``joint_names`` of the joints with an armature
            parameter, increasing.
        friction_joints: likewise for friction.

    Raises:
        ValueError: joint indices out of range or not increasing.
    """

    # Sequences as given; tuples after __post_init__.
    body_names: Sequence[str]
    joint_names: Sequence[str]
    armature_joints: Sequence[int] = ()
    friction_joints: Sequence[int] = ()

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        object.__setattr__(self, "body_names", tuple(self.body_names))
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "armature_joints", _joint_indices("armature_joints", self.armature_joints, n))
        object.__setattr__(self, "friction_joints", _joint_indices("friction_joints", self.friction_joints, n))

    @property
    def dimensions(self) -> dict[str, int]:
        """The dimensions of :data:`ARM_PARAMETERS` for this arm."""
        return {"b": len(self.body_names), "n_a": len(self.armature_joints), "n_f": len(self.friction_joints)}

    @property
    def num_bodies(self) -> int:
        """b, the number of moving bodies."""
        return len(self.body_names)

    @property
    def has_joint_terms(self) -> bool:
        """True if the arm has armature or friction parameters."""
        return bool(self.armature_joints or self.friction_joints)

    @property
    def size(self) -> int:
        """10 b + n_a + n_f."""
        return ARM_PARAMETERS.size(**self.dimensions)

    def slices(self) -> dict[str, slice]:
        """``{"bodies", "armature", "friction"}`` → slice of the arm's block."""
        return ARM_PARAMETERS.slices(**self.dimensions)

    def kinds(self) -> IntArray:
        """(size,) the index in :data:`PARAMETER_KINDS` of each entry."""
        return np.concatenate((np.tile(_BODY_KINDS, self.num_bodies),
                               np.full(len(self.armature_joints), 3), np.full(len(self.friction_joints), 4)))

    def alternating_index(self) -> IntArray:
        """(size,) for each entry, the index of its body among the bodies, or of its joint
        among the armature (friction) joints: the position whose parity alternates the
        sign of the initial estimate errors."""
        return np.concatenate((np.repeat(np.arange(self.num_bodies), BODY_PARAMETER_COUNT),
                               np.arange(len(self.armature_joints)), np.arange(len(self.friction_joints))))

    def labels(self) -> tuple[str, ...]:
        """One label per entry: ``<body>.<m|hx|…|Iyz>``, ``<joint>.armature``, ``<joint>.friction``."""
        return (tuple(f"{b}.{p}" for b in self.body_names for p in BODY_PARAMETER_NAMES)
                + tuple(f"{self.joint_names[j]}.armature" for j in self.armature_joints)
                + tuple(f"{self.joint_names[j]}.friction" for j in self.friction_joints))

    def split(self, pi: ArrayLike) -> dict[str, FloatArray]:
        """The arm's parameter vector as ``{"bodies": (b, 10), "armature": (n_a,),
        "friction": (n_f,)}`` views.

        Raises:
            ValueError: ``pi`` is not a vector of :attr:`size` entries.
        """
        p: FloatArray = np.asarray(pi, dtype=float)
        if p.shape != (self.size,):
            raise ValueError(f"the arm's parameter vector must have {self.size} entries "
                             f"({self.description()}), got shape {p.shape}")
        # the fields of the views' named tuple (BufferLayout.views types it as a tuple)
        return dict(zip(ARM_PARAMETERS.names, ARM_PARAMETERS.views(np.ascontiguousarray(p), **self.dimensions)))

    def description(self) -> str:
        """E.g. ``"10 per body for 8 bodies, 7 armatures, 0 frictions"``."""
        d = self.dimensions
        return f"{BODY_PARAMETER_COUNT} per body for {d['b']} bodies, {d['n_a']} armatures, {d['n_f']} frictions"


class RobotParameterLayout:
    """The stacked P_r = [P_r,1; …; P_r,k] of k arms, each block an :class:`ArmParameterLayout`.

    Args:
        arms: one :class:`ArmParameterLayout` per arm, in the stacked order.

    Attributes:
        arms: as given (a tuple).
        size: s_r = Σ (10 b_i + n_a,i + n_f,i).
        arm_slices: arm i's block of P_r.
    """

    def __init__(self, arms: Sequence[ArmParameterLayout]):
        self.arms = tuple(arms)
        starts = np.concatenate(([0], np.cumsum([a.size for a in self.arms]))).astype(int)
        self.size = int(starts[-1])
        self.arm_slices = tuple(slice(int(starts[i]), int(starts[i + 1])) for i in range(len(self.arms)))

    @property
    def has_joint_terms(self) -> bool:
        """True if any arm has armature or friction parameters."""
        return any(a.has_joint_terms for a in self.arms)

    def joint_parameter_index(self) -> IntArray:
        """(2, n) int64: for each stacked joint, the index in P_r of its armature (row 0)
        and of its friction (row 1) parameter, −1 where it has none (n = Σ n_i)."""
        out: list[IntArray] = []
        for a, sl in zip(self.arms, self.arm_slices):
            index = np.full((2, len(a.joint_names)), -1, dtype=np.int64)
            block = a.slices()
            for row, (field, joints) in enumerate((("armature", a.armature_joints), ("friction", a.friction_joints))):
                index[row, list(joints)] = sl.start + block[field].start + np.arange(len(joints))
            out.append(index)
        return np.concatenate(out, axis=1) if out else np.zeros((2, 0), dtype=np.int64)

    def kinds(self) -> IntArray:
        """(s_r,) the index in :data:`PARAMETER_KINDS` of each entry."""
        return np.concatenate([a.kinds() for a in self.arms])

    def labels(self, arm_names: Sequence[str] | None = None) -> tuple[str, ...]:
        """One label per entry of P_r, ``<arm>/<label of ArmParameterLayout.labels>``
        (arms named ``arm<i>`` unless ``arm_names`` is given)."""
        names = [f"arm{i}" for i in range(len(self.arms))] if arm_names is None else list(arm_names)
        if len(names) != len(self.arms):
            raise ValueError(f"{len(names)} arm names for {len(self.arms)} arms")
        return tuple(f"{name}/{label}" for name, a in zip(names, self.arms) for label in a.labels())

    def description(self) -> str:
        """What P_r holds, arm by arm (for error messages)."""
        return "; ".join(f"arm {i}: {a.description()}" for i, a in enumerate(self.arms))
