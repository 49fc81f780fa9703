"""The scenario's ``controller:`` section: gains, weighting, the initial estimate, the controller kind.

These dataclasses are read from YAML by ``yaml_load_typed`` (unknown keys fail) and
turned into a validated :class:`coop_drake.law.gains.ControllerGains` by
:func:`make_gains`. The YAML keys are not the code's names (``joint_damping`` is
``K_r``): each :class:`ControllerConfig` field carries, as its metadata, the
``ControllerGains`` field it becomes, its paper symbol, unit and shape (written there
once, with its default); :data:`GAIN_NAMES` is read from them, :func:`make_gains` maps
the keys through it, its error messages name the keys from it, and docs/scenarios.md's
"Gain names" table is :func:`gain_table_markdown` (checked by a test).
"""


import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from coop_drake.config.baseline_config import BaselineConfig
from coop_drake.config.initial_estimate import InitialEstimateConfig
from coop_drake.dynamics.robot_parameters import (
    PARAMETER_KINDS,
    ArmParameterLayout,
    RobotParameterLayout,
    checked_joint_term_rule,
)
from coop_drake.errors import GainError
from coop_drake.law.adaptation_modifications import AdaptationModifications
from coop_drake.law.composite_adaptation import DEFAULT_FILTER_BANDWIDTH, CompositeAdaptation
from coop_drake.law.controller_kinds import CONTROLLER_KINDS, DEFAULT_CONTROLLER_KIND, controller_kind
from coop_drake.law.gains import DEFAULT_SINGULARITY_DAMPING, DEFAULT_SINGULARITY_THRESHOLD, ControllerGains
from coop_drake.law.weighting import WeightingSchedule

__all__ = [
    "GainName", "GAIN_NAMES", "GAINS_FIELD", "gain_table_markdown", "WeightingConfig", "RobustAdaptationConfig",
    "CompositeConfig", "ControllerConfig", "InitialEstimateConfig", "BaselineConfig", "per_joint", "make_gains",
]


@dataclasses.dataclass(frozen=True)
class GainName:
    """One row of :data:`GAIN_NAMES`: a ``controller:`` key and what it is in the code and the paper.

    Attributes:
        yaml_key: the key under ``controller:`` (a :class:`ControllerConfig` field).
        gains_field: the :class:`~coop_drake.law.gains.ControllerGains` field it
            becomes; empty for a key that is not a gain (``initial_estimate``).
        symbol: the paper's symbol and the equation that uses it.
        unit: SI unit of the values.
        yaml_form: what the YAML value holds.
        gains_shape: what the ``ControllerGains`` field holds.
    """

    yaml_key: str
    gains_field: str
    symbol: str
    unit: str
    yaml_form: str
    gains_shape: str


def _key(default=dataclasses.MISSING, *, factory=dataclasses.MISSING, gains_field: str = "", symbol: str, unit: str,
         yaml_form: str, gains_shape: str):
    """A :class:`ControllerConfig` field: its default (``default``, or ``factory`` for a list or a
    section) and, as metadata, the rest of its :class:`GainName` row."""
    metadata = {"gain_name": dict(gains_field=gains_field, symbol=symbol, unit=unit, yaml_form=yaml_form,
                                  gains_shape=gains_shape)}
    if factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


@dataclasses.dataclass
class WeightingConfig:
    """The weighting w_t of eqs. (36)–(47).

    Attributes:
        kind: ``"exponential"`` — the paper's w_t = e^{λt}, exact, refused once w_t²
            would overflow; or ``"capped"`` — e^{λt} until ``cap_time``, then a C¹
            blend over ``blend_time`` to a constant (Theorem 1 still holds; the
            e^{−λt} rate of Corollary 1 only while w grows).
        lam: λ ≥ 0 (1/s).
        cap_time: with ``capped``: when the blend to a constant starts (s).
        blend_time: with ``capped``: length of the blend (s).
    """

    kind: str = "capped"
    lam: float = 1.0
    cap_time: float = 3.0
    blend_time: float = 1.0

    def schedule(self) -> WeightingSchedule:
        """The :class:`WeightingSchedule` this section describes."""
        try:
            if self.kind == "exponential":
                return WeightingSchedule("exponential", self.lam)
            if self.kind == "capped":
                return WeightingSchedule("capped", self.lam, t1=self.cap_time, t_blend=self.blend_time)
        except ValueError as err:
            raise GainError(f"controller.weighting: {err}") from None
        raise GainError(f"controller.weighting.kind must be 'exponential' or 'capped', got {self.kind!r}")


#: The modifications' defaults: all off (the law is the paper's).
_ALL_OFF = AdaptationModifications()


@dataclasses.dataclass
class RobustAdaptationConfig:
    """Robustness modifications of the update laws (46)–(47) that the paper does NOT have;
    all off by default (docs/design.md, "Robust adaptation (beyond the paper)").

    The fields are those of :class:`coop_drake.law.adaptation_modifications.AdaptationModifications`
    (what each does is documented there), with its defaults; a test checks the names and types
    are the same.

    Attributes:
        sigma: σ-modification rate (1/s per unit of Γ⁻¹); 0: off.
        dead_zone: dead zone on ρ (as ρ); 0: off.
        dead_zone_width: the width over which the dead zone blends in (as ρ).
        projection: project P̂ onto physically valid bodies.
        projection_margin, projection_zone: the projection's margin and zone (fractions).
        projection_step: the projection's step guard (s); 0 means the plant's time step
            (:meth:`settings`).
    """

    sigma: float = _ALL_OFF.sigma
    dead_zone: float = _ALL_OFF.dead_zone
    dead_zone_width: float = _ALL_OFF.dead_zone_width
    projection: bool = _ALL_OFF.projection
    projection_margin: float = _ALL_OFF.projection_margin
    projection_zone: float = _ALL_OFF.projection_zone
    projection_step: float = _ALL_OFF.projection_step

    def settings(self, integration_step=None) -> AdaptationModifications:
        """The validated :class:`AdaptationModifications`; ``integration_step`` (s) is used when
        ``projection_step`` is 0.

        Raises:
            GainError: naming ``controller.robust_adaptation.<key>`` and what is allowed.
        """
        fields = dataclasses.asdict(self)
        if self.projection and fields["projection_step"] == 0 and integration_step is not None:
            fields["projection_step"] = float(integration_step)
        return AdaptationModifications.build(name="controller.robust_adaptation", **fields)


def _composite_key(default=dataclasses.MISSING, *, factory=dataclasses.MISSING, symbol: str, unit: str):
    """A :class:`CompositeConfig` field with its paper symbol and unit as metadata."""
    metadata = {"composite": dict(symbol=symbol, unit=unit)}
    if factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


@dataclasses.dataclass
class CompositeConfig:
    """Composite adaptation of the load's parameters (issue 26), NOT in the paper: the term
    −Γ_o⁻¹ W_fᵀ K_p (W_f P̂_o − F_f) of the measured wrist wrenches added to (47)
    (:mod:`coop_drake.law.composite_adaptation`, docs/identification.md "Composite
    adaptation"). Absent or empty (``{}``): off, the paper's law.

    Attributes:
        prediction_gain: [κ_f, κ_η] ≥ 0, K_p = diag(κ_f 1₃, κ_η 1₃) on the force and
            torque rows of the prediction error; empty: off (and then no other key may be given).
        filter_bandwidth: λ > 0 of the filter H(s) = λ/(s + λ) of Φ and F_o (1/s); empty
            (null): :data:`~coop_drake.law.composite_adaptation.DEFAULT_FILTER_BANDWIDTH`.
            λh ≤ 0.5 with the plant step h.
    """

    prediction_gain: list[float] = _composite_key(
        factory=list, symbol="K_p = diag(κ_f 1₃, κ_η 1₃) of (47c)", unit="m/(N·s), 1/(N·m·s)")
    filter_bandwidth: float | None = _composite_key(
        None, symbol=f"λ of H(s) = λ/(s + λ) (default {DEFAULT_FILTER_BANDWIDTH:g})", unit="1/s")

    def settings(self, integration_step=None) -> CompositeAdaptation:
        """The validated :class:`CompositeAdaptation`; ``integration_step`` (s) bounds λ.

        Raises:
            GainError: naming ``controller.composite.<key>`` and what is allowed.
        """
        return CompositeAdaptation.build(filter_bandwidth=self.filter_bandwidth, prediction_gain=self.prediction_gain,
                                         name="controller.composite", integration_step=integration_step)


@dataclasses.dataclass
class ControllerConfig:
    """Gains of the adaptive law (44)–(47) and of the redundancy cost (88), and the controller kind.

    Diagonal gains are lists; a per-joint list has either n_i entries (applied to
    every arm, when all arms have n_i joints) or n = Σ n_i entries (all arms).
    Each field's ``ControllerGains`` name, paper symbol, unit and shape are its
    metadata (:data:`GAIN_NAMES`, docs/scenarios.md "Gain names"); in the shapes, n_i is
    arm i's joints, n = Σ n_i, k the arms, s_r = Σ (10·b_i + n_a,i + n_f,i) the robot
    parameters (b_i bodies, n_a,i armature and n_f,i friction joints;
    :mod:`coop_drake.dynamics.robot_parameters`).

    Attributes:
        gamma: γ > 0 of v_o = ẋ_d − γe (eq. 34), 1/s.
        mu: μ ≤ 0 of the null-space term of v_r (eq. 33), one value for all arms.
        joint_damping: diagonal of K_r (N·m·s/rad), per joint. With a discrete
            plant of step h the damping acts explicitly: h·λ_max(M_i⁻¹K_r,i) < 2 is
            needed. Empty (the default): derived from each arm's mass matrix at its
            nominal posture, its effort limits and h
            (:func:`coop_drake.law.gain_design.damping_from_inertia`); values given
            are used as they are.
        load_damping: diagonal of K_o (6): [N·s/m ×3, N·m·s/rad ×3]. Empty (the
            default): derived from the load's mass, smallest principal inertia and h.
        robot_adaptation: Γ_r⁻¹ per parameter kind [mass, first moment, inertia]
            (applied to each body's 10 parameters), or [mass, first moment, inertia,
            armature, friction] (the last two for each joint's armature and friction
            parameters; with 3 values they take the inertia value). Zeros freeze P̂_r.
        load_adaptation: Γ_o⁻¹ per kind [mass, inertia]. Zeros freeze P̂_o.
        force_integral_gain: diagonal of K_f (6, per arm; eq. 45) ≥ 0.
        internal_force: F_I,d per arm as [f (3); η (3)] in the LOAD frame; it must
            be internal (G F_I,d = 0). Empty means zero.
        redundancy_weight: diagonal of M_h (eq. 88), per joint.
        redundancy_center: q_c (eq. 88), per joint; empty means each arm's
            nominal posture from the scenario.
        singularity_threshold: σ_min(J_i) below which J_i⁺ is replaced by a damped
            least-squares inverse (fallback for postures near a singularity,
            assumption A4); 0 disables the fallback.
        singularity_damping: damping factor reached at σ_min = 0.
        weighting: see :class:`WeightingConfig`.
        initial_estimate: see :class:`~coop_drake.config.initial_estimate.InitialEstimateConfig`.
        model_armature: which joints of each arm get an armature (reflected rotor
            inertia) parameter I_a,j in P_r: ``auto`` — the joints whose model declares
            a nonzero one (Drake's ``drake:rotor_inertia`` × ``drake:gear_ratio``²),
            ``all`` or ``none``.
        model_friction: likewise for a viscous friction parameter b_j (``auto``: the
            joints whose model declares damping, ``<dynamics damping=…>``).
        kind: which controller the closed loop uses: ``adaptive`` (the default, the
            paper's law) or a baseline, one of the registered kinds
            (:data:`coop_drake.law.controller_kinds.CONTROLLER_KINDS`).
        baseline: the baselines' own gains (:class:`~coop_drake.config.baseline_config.BaselineConfig`).
        robust_adaptation: modifications of (46)–(47) beyond the paper, off by default
            (:class:`RobustAdaptationConfig`).
        composite: composite adaptation of P̂_o beyond the paper, off by default
            (:class:`CompositeConfig`).
    """

    gamma: float = _key(2.0, gains_field="gamma", symbol="γ (34)", unit="1/s", yaml_form="one value > 0",
                        gains_shape="float")
    mu: float = _key(-2.0, gains_field="mu", symbol="μ_i (33)", unit="1/s (per unit M_h)",
                     yaml_form="one value ≤ 0, all arms", gains_shape="(k,)")
    joint_damping: list[float] = _key(
        factory=list, gains_field="K_r", symbol="K_r (44)", unit="N·m·s/rad (N·s/m prismatic)",
        yaml_form="diagonal: 1, n_i (each arm) or n values; empty: derived", gains_shape="(n, n)")
    load_damping: list[float] = _key(
        factory=list, gains_field="K_o", symbol="K_o (44)", unit="N·s/m ×3, N·m·s/rad ×3",
        yaml_form="diagonal: 6 values; empty: derived", gains_shape="(6, 6)")
    robot_adaptation: list[float] = _key(
        factory=lambda: [0.5, 0.05, 0.005], gains_field="adaptation_r", symbol="Γ_r⁻¹ (46)",
        unit="kg²/J, (kg·m)²/J, (kg·m²)²/J; armature (kg·m²)²/J, friction (N·m·s)²/J (revolute joints)",
        yaml_form="3 values [mass, first moment, inertia], each body, or 5: […, armature, friction] (with 3 "
                  "these take the inertia value)", gains_shape="(s_r, s_r) diagonal")
    load_adaptation: list[float] = _key(
        factory=lambda: [2.0, 0.02], gains_field="adaptation_o", symbol="Γ_o⁻¹ (47)", unit="kg²/J, (kg·m²)²/J",
        yaml_form="2 values [mass, inertia]", gains_shape="(7, 7) diagonal")
    force_integral_gain: list[float] = _key(
        factory=lambda: [0.5, 0.5, 0.5, 0.0, 0.0, 0.0], gains_field="K_f", symbol="K_f (45)", unit="1/s",
        yaml_form="diagonal: 1, 6 (each arm) or 6k values", gains_shape="(6k,) the diagonal")
    internal_force: list[list[float]] = _key(
        factory=list, gains_field="internal_force_load", symbol="F_I,d (45), load frame", unit="N, N·m",
        yaml_form="k rows [f (3); η (3)]; empty: zero", gains_shape="(k, 6)")
    redundancy_weight: list[float] = _key(
        factory=lambda: [1.0], gains_field="M_h", symbol="M_h (88)", unit="1",
        yaml_form="diagonals: 1, n_i (each arm) or n values", gains_shape="k matrices (n_i, n_i)")
    redundancy_center: list[float] = _key(
        factory=list, gains_field="q_c", symbol="q_c (88)", unit="rad (m prismatic)",
        yaml_form="1, n_i (each arm) or n values; empty: nominal_q", gains_shape="(n,)")
    singularity_threshold: float = _key(
        DEFAULT_SINGULARITY_THRESHOLD, gains_field="singularity_threshold",
        symbol="σ_min(J_i) below which J_i⁺ is damped (A4)", unit="as σ(J_i)", yaml_form="one value ≥ 0; 0: off",
        gains_shape="float")
    singularity_damping: float = _key(
        DEFAULT_SINGULARITY_DAMPING, gains_field="singularity_damping", symbol="damping of J_i⁺ at σ_min = 0 (A4)",
        unit="as σ(J_i)", yaml_form="one value ≥ 0", gains_shape="float")
    weighting: WeightingConfig = _key(
        factory=WeightingConfig, gains_field="weighting", symbol="w_t, λ (36)", unit="λ 1/s; times s",
        yaml_form="{kind, lam, cap_time, blend_time}", gains_shape="WeightingSchedule")
    initial_estimate: InitialEstimateConfig = _key(
        factory=InitialEstimateConfig, symbol="P̂_r(0), P̂_o(0) (46), (47)", unit="1 (relative errors)",
        yaml_form="{arm_error, load_mass_error, load_inertia_error}",
        gains_shape="not a gain: the controller's initial state")
    model_armature: str = _key(
        "auto", symbol="armatures I_a,j in P_r: columns a_j of Y_r (17)", unit="—",
        yaml_form="auto (joints whose model declares a reflected inertia), all or none; each arm",
        gains_shape="not a gain: the layout of P_r")
    model_friction: str = _key(
        "auto", symbol="viscous frictions b_j in P_r: columns v_j of Y_r (17)", unit="—",
        yaml_form="auto (joints whose model declares damping), all or none; each arm",
        gains_shape="not a gain: the layout of P_r")
    kind: str = _key(
        DEFAULT_CONTROLLER_KIND, symbol="which controller: the law (44)–(47) or a baseline", unit="—",
        yaml_form=", ".join(f"{name} (default)" if name == DEFAULT_CONTROLLER_KIND else name
                            for name in list(CONTROLLER_KINDS)[:-1]) + " or " + list(CONTROLLER_KINDS)[-1],
        gains_shape="not a gain: selects the controller's law")
    baseline: BaselineConfig = _key(
        factory=BaselineConfig, symbol="the baselines' gains (not the paper's)",
        unit="rad/s, 1/s, 1/s², N/m, N·m/rad, …",
        yaml_form="{" + ", ".join(f.name for f in dataclasses.fields(BaselineConfig)) + "}",
        gains_shape="not a gain of the law: BaselineConfig")
    robust_adaptation: RobustAdaptationConfig = _key(
        factory=RobustAdaptationConfig, gains_field="modifications",
        symbol="NOT in the paper: σ-modification, dead zone on ρ, projection of P̂ (46)–(47)",
        unit="σ: 1/s per unit of Γ⁻¹; dead zone: as ρ; margin, zone: 1; step: s",
        yaml_form="{" + ", ".join(f.name for f in dataclasses.fields(RobustAdaptationConfig)) + "}; default: all off",
        gains_shape="AdaptationModifications")
    composite: CompositeConfig = _key(
        factory=CompositeConfig, gains_field="composite",
        symbol="NOT in the paper: composite adaptation, (47) + −Γ_o⁻¹W_fᵀK_p(W_fP̂_o − F_f) (47c); "
               + "; ".join(f"{f.name}: {f.metadata['composite']['symbol']}"
                           for f in dataclasses.fields(CompositeConfig)),
        unit="; ".join(f"{f.name}: {f.metadata['composite']['unit']}" for f in dataclasses.fields(CompositeConfig)),
        yaml_form="{" + ", ".join(f.name for f in dataclasses.fields(CompositeConfig)) + "}; absent or empty: off",
        gains_shape="CompositeAdaptation")

    def check_kind(self) -> str:
        """``kind``, checked; with a kind that uses them, also the baseline gains
        (:meth:`~coop_drake.config.baseline_config.BaselineConfig.check`).

        Raises:
            GainError: ``controller.kind`` is not a registered kind, naming the field, the value
                and the registered kinds (:func:`coop_drake.law.controller_kinds.controller_kind`).
        """
        if controller_kind(self.kind, "controller.kind").uses_baseline_gains:
            self.baseline.check()
        return self.kind

    def joint_term_rules(self) -> dict:
        """``{"armature": model_armature, "friction": model_friction}``, checked (the keyword
        arguments of :func:`coop_drake.plant.arm_model.arm_chain_of`).

        Raises:
            GainError: a value other than ``auto``, ``all`` or ``none``, naming the key.
        """
        try:
            return {term: checked_joint_term_rule(f"controller.model_{term}", getattr(self, f"model_{term}"))
                    for term in ("armature", "friction")}
        except ValueError as err:
            raise GainError(str(err)) from None


#: The one table of names: YAML key → ControllerGains field → paper symbol → unit → shape, read from
#: the metadata of the :class:`ControllerConfig` fields (in their order).
GAIN_NAMES = tuple(GainName(yaml_key=f.name, **f.metadata["gain_name"]) for f in dataclasses.fields(ControllerConfig))

#: ControllerGains field of each gain's YAML key (the rows of :data:`GAIN_NAMES` that are gains).
GAINS_FIELD = {row.yaml_key: row.gains_field for row in GAIN_NAMES if row.gains_field}


def gain_table_markdown() -> str:
    """:data:`GAIN_NAMES` as the Markdown table docs/scenarios.md shows under "Gain names"."""
    lines = [
        "| YAML key (`controller:`) | `ControllerGains` field | paper | unit | YAML value | in `ControllerGains` |",
        "|---|---|---|---|---|---|",
    ]
    for row in GAIN_NAMES:
        field = f"`{row.gains_field}`" if row.gains_field else "—"
        lines.append(f"| `{row.yaml_key}` | {field} | {row.symbol} | {row.unit} | {row.yaml_form} "
                     f"| {row.gains_shape} |")
    return "\n".join(lines)


def _yaml_name(key: str) -> str:
    """How an error message calls a gain: its YAML key, and its code name where that differs."""
    field = GAINS_FIELD[key]
    return f"controller.{key}" if field == key else f"controller.{key} ({field})"


def _derived(key: str, values):
    """The derived default of an empty ``controller.<key>``; a clear error if the caller gave none."""
    if values is None:
        raise GainError(
            f"{_yaml_name(key)} is empty, which means 'derive it from the inertia and the plant step', but no "
            "derived values were given: give the values in the scenario, or pass make_gains(..., "
            f"derived_{key}=...) (build_simulation does; see coop_drake.plant.damping.nominal_inertia)"
        )
    return values


def per_joint(name: str, values, dofs: list[int]) -> np.ndarray:
    """Expands a per-joint list to all n = Σ n_i joints (see :class:`ControllerConfig`).

    A single value applies to every joint; n_i values apply to every arm when all
    arms have n_i joints; n values are taken as they are.
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    n = int(sum(dofs))
    if v.size == 1:
        return np.full(n, v[0])
    if v.size == n:
        return v
    if len(set(dofs)) == 1 and v.size == dofs[0]:
        return np.tile(v, len(dofs))
    raise GainError(
        f"controller.{name}: {v.size} values given; 1, {n} (all joints) "
        + (f"or {dofs[0]} (per arm) " if len(set(dofs)) == 1 else "")
        + "are allowed"
    )


def make_gains(
    config: ControllerConfig,
    *,
    dofs: list[int],
    bodies: list[int] | None = None,
    grasp_offsets_load: np.ndarray,
    nominal_q: np.ndarray,
    derived_joint_damping=None,
    derived_load_damping=None,
    parameter_layouts: Sequence[ArmParameterLayout] | None = None,
    integration_step: float | None = None,
) -> ControllerGains:
    """Builds the validated :class:`ControllerGains` of a scenario.

    Each ``controller:`` value is expanded to its full form (see :data:`GAIN_NAMES`)
    and handed to :meth:`ControllerGains.build` under the field name the table gives;
    errors name the YAML key (``controller.joint_damping (K_r) must be positive
    definite``).

    Args:
        config: the scenario's controller section.
        dofs: n_i per arm.
        bodies: b_i (moving bodies, 10 parameters each) per arm, for arms without
            armature and friction parameters; or give ``parameter_layouts``.
        grasp_offsets_load: (k, 3) grasp points minus load COM, load frame.
        nominal_q: (n,) stacked nominal postures (default q_c).
        derived_joint_damping: (n,) the K_r diagonal to use when
            ``config.joint_damping`` is empty (the derived default; see
            :meth:`coop_drake.plant.damping.NominalInertia.default_joint_damping`).
        derived_load_damping: (6,) the K_o diagonal to use when
            ``config.load_damping`` is empty.
        parameter_layouts: each arm's block of P_r
            (``ArmChain.parameter_layout``), which Γ_r⁻¹ follows.
        integration_step: the simulator's largest step (s), for the projection's step
            guard when ``robust_adaptation.projection_step`` is 0 (build_simulation
            gives the plant step).

    Raises:
        GainError: naming the YAML key that is wrong and why (also an empty
            ``joint_damping``/``load_damping`` without the derived values).
    """
    k = len(dofs)
    layout = _robot_parameter_layout(dofs, bodies, parameter_layouts)
    ra = np.asarray(config.robot_adaptation, dtype=float)
    if ra.shape not in ((3,), (len(PARAMETER_KINDS),)):
        raise GainError("controller.robot_adaptation: 3 values [mass, first moment, inertia] or 5 [mass, first "
                        f"moment, inertia, armature, friction] are required, got {ra.size}")
    if not np.all(np.isfinite(ra)) or np.any(ra < 0.0):
        raise GainError(f"{_yaml_name('robot_adaptation')} must be positive semi-definite: every value must be "
                        f"finite and >= 0 (0 freezes those estimates), got {ra.tolist()}")
    la = np.asarray(config.load_adaptation, dtype=float)
    if la.shape != (2,):
        raise GainError("controller.load_adaptation: 2 values [mass, inertia] are required")
    per_kind = ra if ra.size == len(PARAMETER_KINDS) else np.concatenate((ra, [ra[2], ra[2]]))
    adaptation_r = per_kind[layout.kinds()]  # Γ_r⁻¹ diagonal, one entry per parameter of P_r
    adaptation_o = np.concatenate(([la[0]], np.full(6, la[1])))
    kf = np.asarray(config.force_integral_gain, dtype=float)
    if kf.size not in (1, 6, 6 * k):
        raise GainError(f"controller.force_integral_gain: 1, 6 or {6 * k} values are required, got {kf.size}")
    K_f = np.full(6 * k, kf[0]) if kf.size == 1 else (np.tile(kf, k) if kf.size == 6 else kf)
    if config.internal_force:
        F_Id = np.asarray(config.internal_force, dtype=float)
        if F_Id.shape != (k, 6):
            raise GainError(f"controller.internal_force: {k} rows of 6 values [f; eta] are required, "
                            f"got shape {F_Id.shape}")
    else:
        F_Id = np.zeros((k, 6))
    q_c = per_joint("redundancy_center", config.redundancy_center, dofs) if config.redundancy_center else nominal_q
    m_h = per_joint("redundancy_weight", config.redundancy_weight, dofs)
    starts = np.cumsum([0] + list(dofs))
    M_h = [np.diag(m_h[starts[i]: starts[i + 1]]) for i in range(k)]
    lo = np.asarray(config.load_damping if config.load_damping else _derived("load_damping", derived_load_damping),
                    dtype=float)
    if lo.shape != (6,):
        raise GainError(f"controller.load_damping: 6 values are required, got {lo.size}")
    joint_damping = (per_joint("joint_damping", config.joint_damping, dofs) if config.joint_damping
                     else _derived("joint_damping", derived_joint_damping))
    by_yaml_key: dict[str, Any] = {  # each value of its own type: passed by keyword to build()
        "gamma": config.gamma,
        "mu": config.mu,
        "joint_damping": joint_damping,
        "load_damping": lo,
        "robot_adaptation": adaptation_r,
        "load_adaptation": adaptation_o,
        "force_integral_gain": K_f,
        "internal_force": F_Id,
        "redundancy_center": q_c,
        "redundancy_weight": M_h,
        "weighting": config.weighting.schedule(),
        "singularity_threshold": config.singularity_threshold,
        "singularity_damping": config.singularity_damping,
        "robust_adaptation": config.robust_adaptation.settings(integration_step),
        "composite": config.composite.settings(integration_step),
    }
    return ControllerGains.build(
        dofs=dofs,
        num_robot_parameters=layout.size,
        grasp_offsets_load=grasp_offsets_load,
        names={GAINS_FIELD[key]: _yaml_name(key) for key in by_yaml_key},
        **{GAINS_FIELD[key]: value for key, value in by_yaml_key.items()},
    )


def _robot_parameter_layout(dofs, bodies, parameter_layouts) -> RobotParameterLayout:
    """The stacked P_r's layout from the per-arm layouts, or from body counts (bodies only)."""
    if parameter_layouts is None:
        if bodies is None:
            raise GainError("make_gains needs the arms' bodies or parameter_layouts")
        if len(bodies) != len(dofs):
            raise GainError(f"make_gains: {len(bodies)} body counts for {len(dofs)} arms")
        parameter_layouts = [ArmParameterLayout([f"body{j}" for j in range(b)], [f"joint{j}" for j in range(d)])
                             for b, d in zip(bodies, dofs)]
    layouts = list(parameter_layouts)
    if len(layouts) != len(dofs) or any(len(a.joint_names) != d for a, d in zip(layouts, dofs)):
        raise GainError(f"make_gains: the parameter layouts describe arms of {[len(a.joint_names) for a in layouts]} "
                        f"joints, the gains are for {list(dofs)}")
    if bodies is not None and list(bodies) != [a.num_bodies for a in layouts]:
        raise GainError(f"make_gains: bodies {list(bodies)} disagree with the parameter layouts' "
                        f"{[a.num_bodies for a in layouts]}")
    return RobotParameterLayout(layouts)
