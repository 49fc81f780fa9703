"""The scenario's ``controller:`` section: gains, weighting and the initial estimate.

These dataclasses are read from YAML by ``yaml_load_typed`` (unknown keys fail) and
turned into a validated :class:`coop_drake.law.gains.ControllerGains` by
:func:`make_gains`. The YAML keys are not the code's names (``joint_damping`` is
``K_r``): :data:`GAIN_NAMES` is the one table between them, with each gain's paper
symbol, unit and shape; :func:`make_gains` maps the keys through it and docs/scenarios.md's
"Gain names" table is :func:`gain_table_markdown` (checked by a test).
"""


import dataclasses
import math
import typing
from collections.abc import Sequence

import numpy as np

from coop_drake.dynamics.inertial_parameters import load_parameter_violation, robot_parameter_violations
from coop_drake.dynamics.robot_parameters import (
    BODY_PARAMETER_COUNT,
    PARAMETER_KINDS,
    ArmParameterLayout,
    RobotParameterLayout,
    checked_joint_term_rule,
)
from coop_drake.errors import ParameterEstimateError
from coop_drake.law.adaptation_modifications import AdaptationModifications
from coop_drake.law.baseline_laws import CONTROLLER_KINDS
from coop_drake.law.gains import ControllerGains, GainError
from coop_drake.law.weighting import WeightingSchedule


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


#: The one table of names: YAML key → ControllerGains field → paper symbol → unit → shape.
#: n_i joints of arm i, n = Σ n_i, k arms, s_r = Σ (10·b_i + n_a,i + n_f,i) robot parameters
#: (b_i bodies, n_a,i armature and n_f,i friction joints; :mod:`coop_drake.dynamics.robot_parameters`).
GAIN_NAMES = (
    GainName("gamma", "gamma", "γ (34)", "1/s", "one value > 0", "float"),
    GainName("mu", "mu", "μ_i (33)", "1/s (per unit M_h)", "one value ≤ 0, all arms", "(k,)"),
    GainName("joint_damping", "K_r", "K_r (44)", "N·m·s/rad (N·s/m prismatic)",
             "diagonal: 1, n_i (each arm) or n values; empty: derived", "(n, n)"),
    GainName("load_damping", "K_o", "K_o (44)", "N·s/m ×3, N·m·s/rad ×3", "diagonal: 6 values; empty: derived",
             "(6, 6)"),
    GainName("robot_adaptation", "adaptation_r", "Γ_r⁻¹ (46)",
             "kg²/J, (kg·m)²/J, (kg·m²)²/J; armature (kg·m²)²/J, friction (N·m·s)²/J (revolute joints)",
             "3 values [mass, first moment, inertia], each body, or 5: […, armature, friction] (with 3 "
             "these take the inertia value)", "(s_r, s_r) diagonal"),
    GainName("load_adaptation", "adaptation_o", "Γ_o⁻¹ (47)", "kg²/J, (kg·m²)²/J",
             "2 values [mass, inertia]", "(7, 7) diagonal"),
    GainName("force_integral_gain", "K_f", "K_f (45)", "1/s", "diagonal: 1, 6 (each arm) or 6k values",
             "(6k,) the diagonal"),
    GainName("internal_force", "internal_force_load", "F_I,d (45), load frame", "N, N·m",
             "k rows [f (3); η (3)]; empty: zero", "(k, 6)"),
    GainName("redundancy_weight", "M_h", "M_h (88)", "1", "diagonals: 1, n_i (each arm) or n values",
             "k matrices (n_i, n_i)"),
    GainName("redundancy_center", "q_c", "q_c (88)", "rad (m prismatic)",
             "1, n_i (each arm) or n values; empty: nominal_q", "(n,)"),
    GainName("singularity_threshold", "singularity_threshold", "σ_min(J_i) below which J_i⁺ is damped (A4)",
             "as σ(J_i)", "one value ≥ 0; 0: off", "float"),
    GainName("singularity_damping", "singularity_damping", "damping of J_i⁺ at σ_min = 0 (A4)", "as σ(J_i)",
             "one value ≥ 0", "float"),
    GainName("weighting", "weighting", "w_t, λ (36)", "λ 1/s; times s",
             "{kind, lam, cap_time, blend_time}", "WeightingSchedule"),
    GainName("initial_estimate", "", "P̂_r(0), P̂_o(0) (46), (47)", "1 (relative errors)",
             "{arm_error, load_mass_error, load_inertia_error}", "not a gain: the controller's initial state"),
    GainName("model_armature", "", "armatures I_a,j in P_r: columns a_j of Y_r (17)", "—",
             "auto (joints whose model declares a reflected inertia), all or none; each arm",
             "not a gain: the layout of P_r"),
    GainName("model_friction", "", "viscous frictions b_j in P_r: columns v_j of Y_r (17)", "—",
             "auto (joints whose model declares damping), all or none; each arm", "not a gain: the layout of P_r"),
    GainName("kind", "", "which controller: the law (44)–(47) or a baseline", "—",
             "adaptive (default), pd_gravity, computed_torque_integral or cartesian_impedance",
             "not a gain: selects the controller system"),
    GainName("baseline", "", "the baselines' gains (not the paper's)", "rad/s, 1/s, 1/s², N/m, N·m/rad, …",
             "{joint_frequency, ik_gain, integral_gain, cartesian_stiffness, cartesian_damping, null_stiffness}",
             "not a gain of the law: BaselineConfig"),
    GainName("robust_adaptation", "modifications",
             "NOT in the paper: σ-modification, dead zone on ρ, projection of P̂ (46)–(47)",
             "σ: 1/s per unit of Γ⁻¹; dead zone: as ρ; margin, zone: 1; step: s",
             "{sigma, dead_zone, dead_zone_width, projection, projection_margin, projection_zone, "
             "projection_step}; default: all off", "AdaptationModifications"),
)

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


#: The open interval of ``initial_estimate.arm_error``: each arm body's factor
#: 1 ± arm_error must stay positive (an arm has >= 6 moving bodies, so both signs occur).
ARM_ERROR_RANGE = (-1.0, 1.0)
#: ``load_mass_error`` and ``load_inertia_error`` must be above this (factor 1 + error > 0).
LOAD_ERROR_LOWER_BOUND = -1.0


@dataclasses.dataclass
class InitialEstimateConfig:
    """How wrong the controller's initial parameter estimates are.

    The estimates start from the true values scaled per body: arm body j gets the
    factor 1 + arm_error·(−1)^j (all 10 parameters of the body, so each estimated
    body is a uniformly scaled copy: mass, COM and inertia stay those of a rigid
    body as long as the factor is positive); likewise the armature of the j-th
    armature joint and the friction of the j-th friction joint get the factor
    1 + arm_error·(−1)^j; the load's mass is scaled by
    1 + load_mass_error and its inertia by 1 + load_inertia_error.

    Allowed values (:meth:`check`): −1 < arm_error < 1 (a factor ≤ 0 would make a
    body's mass and inertia zero or negative), load_mass_error > −1 and
    load_inertia_error > −1. :meth:`robot_parameters` and :meth:`load_parameters`
    also check that every estimated body is physically valid (mass > 0, inertia
    about the COM positive definite and satisfying the triangle inequality,
    :mod:`coop_drake.dynamics.inertial_parameters`).

    Attributes:
        arm_error: relative error of every arm body, armature and friction (e.g. 0.3 for ±30 %).
        load_mass_error: relative error of the load mass (e.g. -0.5).
        load_inertia_error: relative error of the load inertia (e.g. 0.5).
    """

    arm_error: float = 0.3
    load_mass_error: float = -0.5
    load_inertia_error: float = 0.5

    def check(self) -> None:
        """Raises ParameterEstimateError, naming the field and its allowed range, for a
        value that cannot give physically valid estimates (see the class docstring)."""
        lo, hi = ARM_ERROR_RANGE
        if not math.isfinite(self.arm_error):
            raise ParameterEstimateError(
                f"controller.initial_estimate.arm_error must be a finite number in ({lo:g}, {hi:g}), "
                f"got {self.arm_error}")
        if not lo < self.arm_error < hi:
            raise ParameterEstimateError(
                f"controller.initial_estimate.arm_error must be in ({lo:g}, {hi:g}), got {self.arm_error:g}: "
                f"arm body j "
                f"is scaled by 1 + arm_error·(−1)^j, which would be {1 - abs(self.arm_error):g} for every "
                f"{'odd' if self.arm_error > 0 else 'even'}-numbered body of every arm (its mass and inertia ≤ 0)"
            )
        for name in ("load_mass_error", "load_inertia_error"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > LOAD_ERROR_LOWER_BOUND):
                what = "mass" if name == "load_mass_error" else "inertia"
                raise ParameterEstimateError(
                    f"controller.initial_estimate.{name} must be > {LOAD_ERROR_LOWER_BOUND:g}, got {value:g}: "
                    f"the load's "
                    f"{what} is scaled by 1 + {name} = {1 + value:g}, and a rigid body's {what} must stay positive"
                )

    def arm_factors(self, bodies: int) -> np.ndarray:
        """The (bodies,) factors 1 + arm_error·(−1)^j of an arm's bodies j = 0, 1, …"""
        signs = np.where(np.arange(bodies) % 2 == 0, 1.0, -1.0)
        return 1.0 + self.arm_error * signs

    def robot_parameters(self, true_per_arm: list[np.ndarray], layouts: Sequence[ArmParameterLayout] | None = None,
                         arm_names=None, body_names=None) -> np.ndarray:
        """P̂_r(0) from the true per-arm parameter vectors.

        Args:
            true_per_arm: each arm's true parameters, in the layout of ``layouts[i]``.
            layouts: each arm's :class:`~coop_drake.dynamics.robot_parameters.ArmParameterLayout`;
                default: 10 per body, nothing else.
            arm_names: the arms' names, for messages (default ``arm 0``, …).
            body_names: per arm, its bodies' names, for messages (default ``body j``).

        Raises:
            ParameterEstimateError: an estimated body is not a rigid body (mass ≤ 0,
                inertia not positive definite or violating the triangle inequality);
                the message names the arm, the body, its factor and the allowed range
                of ``controller.initial_estimate.arm_error``.
        """
        out = []
        for i, pi in enumerate(true_per_arm):
            pi = np.asarray(pi, dtype=float)
            if layouts is None or not layouts[i].has_joint_terms:
                b = pi.size // BODY_PARAMETER_COUNT
                estimate = (pi.reshape(b, BODY_PARAMETER_COUNT) * self.arm_factors(b)[:, None]).reshape(-1)
            else:
                layout = layouts[i]
                layout.split(pi)  # checks the size
                b = layout.num_bodies
                signs = np.where(layout.alternating_index() % 2 == 0, 1.0, -1.0)
                estimate = pi * (1.0 + self.arm_error * signs)
            factors = self.arm_factors(b)
            bodies = slice(0, b * BODY_PARAMETER_COUNT)
            massless = ~np.any(pi[bodies].reshape(b, BODY_PARAMETER_COUNT), axis=1)
            for j, reason in robot_parameter_violations(estimate[bodies], massless=massless):
                arm = f"arm {arm_names[i]!r}" if arm_names is not None else f"arm {i}"
                body = f"body {body_names[i][j]!r} (body {j})" if body_names is not None else f"body {j}"
                if factors[j] > 0:  # a positive factor keeps a valid body valid: the model's own is not
                    raise ParameterEstimateError(f"{arm}, {body}: the model's inertial parameters are not a rigid "
                                                 f"body's: {reason}")
                lo, hi = ARM_ERROR_RANGE
                raise ParameterEstimateError(
                    f"controller.initial_estimate.arm_error = {self.arm_error:g} gives {arm}, {body} the factor "
                    f"{factors[j]:g} and a physically invalid estimate: {reason}; allowed: {lo:g} < arm_error < {hi:g}"
                )
            out.append(estimate)
        return np.concatenate(out)

    def load_parameters(self, true_load: np.ndarray) -> np.ndarray:
        """P̂_o(0) from the true [m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz].

        Raises:
            ParameterEstimateError: the estimate is not a rigid body; the message
                names the field (load_mass_error or load_inertia_error) and its range.
        """
        est = np.array(true_load, dtype=float)
        est[0] *= 1.0 + self.load_mass_error
        est[1:] *= 1.0 + self.load_inertia_error
        reason = load_parameter_violation(est)
        if reason:
            name = "load_mass_error" if not est[0] > 0 else "load_inertia_error"
            raise ParameterEstimateError(
                f"controller.initial_estimate.{name} = {getattr(self, name):g} gives the load a physically invalid "
                f"estimate: {reason}; allowed: {name} > {LOAD_ERROR_LOWER_BOUND:g}"
            )
        return est


def _robust_adaptation_settings(self, integration_step=None) -> AdaptationModifications:
    """The validated :class:`AdaptationModifications`; ``integration_step`` (s) is used when
    ``projection_step`` is 0.

    Raises:
        GainError: naming ``controller.robust_adaptation.<key>`` and what is allowed.
    """
    fields = dataclasses.asdict(self)
    if self.projection and fields["projection_step"] == 0 and integration_step is not None:
        fields["projection_step"] = float(integration_step)
    return AdaptationModifications.build(name="controller.robust_adaptation", **fields)


_MODIFICATION_TYPES = typing.get_type_hints(AdaptationModifications)
#: The ``controller.robust_adaptation`` section: the fields of
#: :class:`~coop_drake.law.adaptation_modifications.AdaptationModifications` (same names,
#: types and defaults), as a mutable dataclass the YAML loader fills.
RobustAdaptationConfig = dataclasses.make_dataclass(
    "RobustAdaptationConfig",
    [(f.name, _MODIFICATION_TYPES[f.name], dataclasses.field(default=f.default))
     for f in dataclasses.fields(AdaptationModifications)],
    namespace={"__module__": __name__, "settings": _robust_adaptation_settings, "__doc__": (
        """Robustness modifications of the update laws (46)–(47) that the paper does NOT have;
all off by default (docs/design.md, "Robust adaptation (beyond the paper)").

Its fields are those of :class:`coop_drake.law.adaptation_modifications.AdaptationModifications`
(sigma, dead_zone, dead_zone_width, projection, projection_margin, projection_zone,
projection_step); ``projection_step`` 0 means the plant's time step (:meth:`settings`).
""")},
)


@dataclasses.dataclass
class BaselineConfig:
    """Gains of the non-adaptive baselines (``controller.kind`` other than ``adaptive``;
    :mod:`coop_drake.systems.baseline_controllers`). All use the nominal parameters,
    i.e. ``initial_estimate``. How the defaults were tuned: docs/results.md, "Baselines".

    Attributes:
        joint_frequency: PD (``pd_gravity``): ω (rad/s); per joint
            K_p = ω² M_jj and K_d = 2ω M_jj with M_jj the diagonal of the arm's mass
            matrix at its nominal posture (critically damped joint by joint).
        ik_gain: PD: k_ik (1/s) of the resolved-rate IK that gives q_d.
        integral_gain: ``computed_torque_integral``: K_I (1/s²) of v_o = ẋ_d − γe − K_I ∫e.
        cartesian_stiffness: ``cartesian_impedance``: [N/m, N·m/rad] of each tool's spring.
        cartesian_damping: [N·s/m, N·m·s/rad] of each tool's damper.
        null_stiffness: impedance: the null-space posture spring (N·m/rad) toward q_c;
            its damper is ``joint_damping`` (K_r, the scenario's or derived).
    """

    joint_frequency: float = 30.0
    ik_gain: float = 20.0
    integral_gain: float = 4.0
    cartesian_stiffness: list[float] = dataclasses.field(default_factory=lambda: [24000.0, 1200.0])
    cartesian_damping: list[float] = dataclasses.field(default_factory=lambda: [700.0, 28.0])
    null_stiffness: float = 10.0

    def check(self) -> None:
        """Raises GainError naming the ``controller.baseline.<key>`` that is not finite and
        positive (or ≥ 0 where 0 is allowed) or has the wrong number of values."""
        for key in ("joint_frequency", "ik_gain"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise GainError(f"controller.baseline.{key} must be a finite number > 0, got {value!r}")
        for key in ("integral_gain", "null_stiffness"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise GainError(f"controller.baseline.{key} must be a finite number >= 0, got {value!r}")
        for key in ("cartesian_stiffness", "cartesian_damping"):
            v = np.asarray(getattr(self, key), dtype=float).reshape(-1)
            if v.shape != (2,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise GainError(f"controller.baseline.{key} must be 2 finite values > 0 [translation, rotation], "
                                f"got {getattr(self, key)!r}")

    def cartesian_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(K_x, D_x) diagonals (6,) each: [translation ×3, rotation ×3]."""
        K, D = (np.repeat(np.asarray(v, dtype=float), 3) for v in (self.cartesian_stiffness, self.cartesian_damping))
        return K, D


@dataclasses.dataclass
class ControllerConfig:
    """Gains of the adaptive law (44)–(47) and of the redundancy cost (88).

    Diagonal gains are lists; a per-joint list has either n_i entries (applied to
    every arm, when all arms have n_i joints) or n = Σ n_i entries (all arms).
    :data:`GAIN_NAMES` maps each field to its ``ControllerGains`` name, paper symbol,
    unit and shape.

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
        initial_estimate: see :class:`InitialEstimateConfig`.
        model_armature: which joints of each arm get an armature (reflected rotor
            inertia) parameter I_a,j in P_r: ``auto`` — the joints whose model declares
            a nonzero one (Drake's ``drake:rotor_inertia`` × ``drake:gear_ratio``²),
            ``all`` or ``none``.
        model_friction: likewise for a viscous friction parameter b_j (``auto``: the
            joints whose model declares damping, ``<dynamics damping=…>``).
        kind: which controller the closed loop uses: ``adaptive`` (the default, the
            paper's law) or a baseline, ``pd_gravity``, ``computed_torque_integral`` or
            ``cartesian_impedance`` (:data:`coop_drake.law.baseline_laws.CONTROLLER_KINDS`).
        baseline: the baselines' own gains (:class:`BaselineConfig`).
        robust_adaptation: modifications of (46)–(47) beyond the paper, off by default
            (:class:`RobustAdaptationConfig`).
    """

    gamma: float = 2.0
    mu: float = -2.0
    joint_damping: list[float] = dataclasses.field(default_factory=list)
    load_damping: list[float] = dataclasses.field(default_factory=list)
    robot_adaptation: list[float] = dataclasses.field(default_factory=lambda: [0.5, 0.05, 0.005])
    load_adaptation: list[float] = dataclasses.field(default_factory=lambda: [2.0, 0.02])
    force_integral_gain: list[float] = dataclasses.field(default_factory=lambda: [0.5, 0.5, 0.5, 0.0, 0.0, 0.0])
    internal_force: list[list[float]] = dataclasses.field(default_factory=list)
    redundancy_weight: list[float] = dataclasses.field(default_factory=lambda: [1.0])
    redundancy_center: list[float] = dataclasses.field(default_factory=list)
    singularity_threshold: float = 0.02
    singularity_damping: float = 0.05
    weighting: WeightingConfig = dataclasses.field(default_factory=WeightingConfig)
    initial_estimate: InitialEstimateConfig = dataclasses.field(default_factory=InitialEstimateConfig)
    model_armature: str = "auto"
    model_friction: str = "auto"
    kind: str = "adaptive"
    baseline: BaselineConfig = dataclasses.field(default_factory=BaselineConfig)
    robust_adaptation: RobustAdaptationConfig = dataclasses.field(default_factory=RobustAdaptationConfig)

    def check_kind(self) -> str:
        """``kind``, checked; with a baseline also its gains (:meth:`BaselineConfig.check`).

        Raises:
            GainError: ``controller.kind`` is not one of :data:`CONTROLLER_KINDS`, naming them.
        """
        if self.kind not in CONTROLLER_KINDS:
            raise GainError(f"controller.kind must be one of {', '.join(CONTROLLER_KINDS)}; got {self.kind!r}")
        if self.kind != "adaptive":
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
    by_yaml_key = {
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
