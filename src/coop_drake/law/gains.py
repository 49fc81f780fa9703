"""Validated gains of the adaptive cooperative controller (Theorem 1, eqs. 33–47, 88).

:class:`ControllerGains` is the numeric form the controller uses; every matrix is
checked for size, symmetry and definiteness when it is built, so that a wrong gain
fails at construction with a message naming it, never deep inside a simulation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from coop_drake.errors import GainError
from coop_drake.geometry.grasp import grasp_matrix
from coop_drake.law.adaptation_modifications import AdaptationModifications
from coop_drake.law.composite_adaptation import CompositeAdaptation
from coop_drake.law.weighting import WeightingSchedule
from coop_drake.numerics.array_types import ArrayLike, FloatArray

#: The defaults of the singular-posture fallback (assumption A4): the threshold on σ_min(J_i)
#: and the damping reached at σ_min = 0 (also the scenario's, ``controller.singularity_*``).
DEFAULT_SINGULARITY_THRESHOLD = 0.02
DEFAULT_SINGULARITY_DAMPING = 0.05


def _called(text: str) -> dict[str, str]:
    """The metadata of a :class:`ControllerGains` field that error messages call ``text``
    (unless :meth:`ControllerGains.build` is told otherwise)."""
    return {"called": text}


def _finite(name: str, x: FloatArray) -> FloatArray:
    if not np.all(np.isfinite(x)):
        where = np.argwhere(~np.isfinite(np.atleast_1d(x)))[0].tolist()
        raise GainError(f"{name} contains NaN or Inf (first at entry {where}: {np.atleast_1d(x)[tuple(where)]})")
    return x


def as_matrix(name: str, value: ArrayLike, size: int, *, definite: str = "pd") -> FloatArray:
    """Return ``value`` as a symmetric ``size x size`` matrix, checked.

    Args:
        name: the gain's name, used in error messages.
        value: a scalar (times identity), a vector (a diagonal) or a full matrix.
        size: the required dimension.
        definite: ``"pd"`` (positive definite) or ``"psd"`` (positive semi-definite).

    Raises:
        GainError: wrong size, not symmetric, not (semi-)definite, NaN.
    """
    a: FloatArray = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = float(a) * np.eye(size)
    elif a.ndim == 1:
        if a.shape != (size,):
            raise GainError(f"{name}: a diagonal of length {size} is required, got length {a.shape[0]}")
        a = np.diag(a)
    elif a.shape != (size, size):
        raise GainError(f"{name}: a {size}x{size} matrix is required, got shape {a.shape}")
    _finite(name, a)
    if not np.allclose(a, a.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(a).max())):
        raise GainError(f"{name} must be symmetric")
    eig = np.linalg.eigvalsh(0.5 * (a + a.T)) if size else np.zeros(0)
    scale = max(1.0, float(np.abs(a).max())) if size else 1.0
    if definite == "pd" and size and eig.min() <= 0.0:
        raise GainError(f"{name} must be positive definite (smallest eigenvalue {eig.min():.3g})")
    if definite == "psd" and size and eig.min() < -1e-12 * scale:
        raise GainError(f"{name} must be positive semi-definite (smallest eigenvalue {eig.min():.3g})")
    return a


@dataclasses.dataclass(frozen=True)
class ControllerGains:
    """All gains of eqs. (33)–(47) and the redundancy cost (88), validated.

    The scenario's YAML key of each field (``joint_damping`` for ``K_r``, …), its
    paper symbol, unit and shape are listed in ONE table,
    ``coop_drake.config.controller_config.GAIN_NAMES`` (docs/scenarios.md, "Gain names").

    Attributes:
        gamma: γ > 0, the load pose error rate in v_o = ẋ_d − γe (eq. 34).
        mu: (k,) μ_i ≤ 0 of the null-space term of v_r (eq. 33). The paper asks for
            μ_i < 0 (Proposition 5); μ_i = 0 switches redundancy resolution off for
            that arm (used by the ablation), μ_i > 0 is refused (it climbs H_i).
        K_r: (n, n) positive definite joint damping of eq. (44).
        K_o: (6, 6) positive definite load damping of eq. (44).
        adaptation_r: (s_r, s_r) Γ_r⁻¹ of eq. (46), positive semi-definite
            (zero freezes the robot estimates; the paper's Γ_r positive definite
            corresponds to a positive definite Γ_r⁻¹).
        adaptation_o: (7, 7) Γ_o⁻¹ of eq. (47), as above.
        K_f: (6k,) the diagonal of K_f ≥ 0 of eq. (45).
        internal_force_load: (k, 6) F_I,d per arm as [f; η] in the LOAD frame; it is
            rotated with the load into the world, so G F_I,d = 0 holds at every
            orientation (checked at construction with the load-frame grasp offsets).
        q_c: (n,) the centre of the redundancy cost (88) per arm, stacked.
        M_h: list of k (n_i, n_i) positive definite weights of the cost (88).
        weighting: the schedule of w_t with its λ ≥ 0 (eq. 36: exact exponential
            e^{λt}, or capped); λ = 0 is the plain Slotine–Li weighting.
        singularity_threshold: σ_min(J_i) below which J_i⁺ is damped (the fallback
            when assumption A4 fails; see
            :func:`coop_drake.dynamics.redundancy.singularity_robust_pinv_and_dot`); 0 disables it.
        singularity_damping: the damping factor reached at σ_min = 0.
        modifications: robustness modifications of (46)–(47) that the paper does not
            have (σ-modification, dead zone on ρ, projection;
            :mod:`coop_drake.law.adaptation_modifications`); the default is all off.
        composite: composite adaptation of the load's parameters, a prediction-error term
            of the measured wrist wrenches added to (47) that the paper does not have
            (:mod:`coop_drake.law.composite_adaptation`); the default is off.
    """

    gamma: float
    mu: FloatArray
    K_r: FloatArray
    K_o: FloatArray
    adaptation_r: FloatArray = dataclasses.field(metadata=_called("adaptation gain Gamma_r^-1"))
    adaptation_o: FloatArray = dataclasses.field(metadata=_called("adaptation gain Gamma_o^-1"))
    K_f: FloatArray
    internal_force_load: FloatArray = dataclasses.field(metadata=_called("desired internal force F_Id"))
    q_c: FloatArray
    M_h: tuple[FloatArray, ...]
    weighting: WeightingSchedule
    singularity_threshold: float = 0.0
    singularity_damping: float = 0.0
    modifications: AdaptationModifications = dataclasses.field(default=AdaptationModifications(),
                                                               metadata=_called("robust_adaptation"))
    composite: CompositeAdaptation = dataclasses.field(default=CompositeAdaptation(), metadata=_called("composite"))


    @staticmethod
    def build(
        *,
        dofs: list[int],
        num_robot_parameters: int,
        grasp_offsets_load: ArrayLike,
        gamma: float,
        mu: ArrayLike,
        K_r: ArrayLike,
        K_o: ArrayLike,
        adaptation_r: ArrayLike,
        adaptation_o: ArrayLike,
        K_f: ArrayLike,
        internal_force_load: ArrayLike,
        q_c: ArrayLike,
        M_h: Sequence[ArrayLike],
        weighting: WeightingSchedule,
        singularity_threshold: float = DEFAULT_SINGULARITY_THRESHOLD,
        singularity_damping: float = DEFAULT_SINGULARITY_DAMPING,
        internal_force_tol: float = 1e-9,
        names: dict[str, str] | None = None,
        modifications: AdaptationModifications | None = None,
        composite: CompositeAdaptation | None = None,
    ) -> ControllerGains:
        """Checks every gain and returns the validated set.

        Args:
            dofs: n_i of each arm, in order.
            num_robot_parameters: s_r, the length of P_r (10 per moving body, plus the armature and
                friction parameters: :mod:`coop_drake.dynamics.robot_parameters`).
            grasp_offsets_load: (k, 3) r_i in the load frame (contact point minus
                load centre of mass), used to check G F_I,d = 0.
            internal_force_tol: tolerance of ‖G F_I,d‖ relative to ‖F_I,d‖.
            modifications: validated :class:`AdaptationModifications` (None: all off).
            composite: validated :class:`CompositeAdaptation` (None: off).
            names: field name -> how error messages call it (default
                :data:`DEFAULT_FIELD_NAMES`; fields not given keep their default).
            Other arguments: see the class attributes; matrices may be given as a
            scalar (times identity), a diagonal vector or a full matrix.

        Raises:
            GainError: naming the gain that is wrong and why.
        """
        name = {**DEFAULT_FIELD_NAMES, **(names or {})}
        k = len(dofs)
        n = int(sum(dofs))
        gamma = float(gamma)
        if not np.isfinite(gamma) or gamma <= 0.0:
            raise GainError(f"{name['gamma']} must be > 0 and finite, got {gamma}")
        mu = np.broadcast_to(np.asarray(mu, dtype=float), (k,)).copy() if np.ndim(mu) == 0 else np.asarray(mu, float)
        if mu.shape != (k,):
            raise GainError(f"{name['mu']}: one value per arm ({k}) is required, got shape {mu.shape}")
        _finite(name["mu"], mu)
        if np.any(mu > 0.0):
            raise GainError(f"{name['mu']} must be <= 0 for every arm (Proposition 5 needs mu < 0), got {mu}")
        K_r = as_matrix(name["K_r"], K_r, n)
        K_o = as_matrix(name["K_o"], K_o, 6)
        adaptation_r = as_matrix(name["adaptation_r"], adaptation_r, num_robot_parameters, definite="psd")
        adaptation_o = as_matrix(name["adaptation_o"], adaptation_o, 7, definite="psd")
        K_f = np.asarray(K_f, dtype=float)
        if K_f.ndim == 2:
            if K_f.shape != (6 * k, 6 * k) or np.any(K_f - np.diag(np.diag(K_f))):
                raise GainError(f"{name['K_f']} must be a diagonal {6 * k}x{6 * k} matrix")
            K_f = np.diag(K_f).copy()
        K_f = np.broadcast_to(K_f, (6 * k,)).copy() if K_f.ndim == 0 else K_f
        if K_f.shape != (6 * k,):
            raise GainError(f"{name['K_f']}: a diagonal of length 6k = {6 * k} is required, got shape {K_f.shape}")
        _finite(name["K_f"], K_f)
        if np.any(K_f < 0.0):
            raise GainError(f"{name['K_f']} must be positive semi-definite (all diagonal entries >= 0)")
        F_Id = np.asarray(internal_force_load, dtype=float)
        if F_Id.size != 6 * k:
            raise GainError(
                f"{name['internal_force_load']}: 6 values per arm ({6 * k}) are required, got {F_Id.size}"
            )
        F_Id = F_Id.reshape(k, 6)
        _finite(name["internal_force_load"], F_Id)
        r = np.asarray(grasp_offsets_load, dtype=float).reshape(k, 3)
        residual = grasp_matrix(r) @ F_Id.reshape(-1)
        if np.linalg.norm(residual) > internal_force_tol * max(1.0, float(np.linalg.norm(F_Id))):
            raise GainError(
                f"{name['internal_force_load']} is not internal: G F_Id = "
                f"{np.array2string(residual, precision=4)} (it must be 0; eq. 16)"
            )
        q_c = np.asarray(q_c, dtype=float)
        if q_c.shape != (n,):
            raise GainError(
                f"{name['q_c']}: {n} values (all arms' joints, stacked) are required, got shape {q_c.shape}"
            )
        _finite(name["q_c"], q_c)
        if len(M_h) != k:
            raise GainError(f"{name['M_h']}: one matrix per arm ({k}) is required, got {len(M_h)}")
        M_h_checked = tuple(as_matrix(f"{name['M_h']}[{i}]", m, dofs[i]) for i, m in enumerate(M_h))
        if not isinstance(weighting, WeightingSchedule):
            raise GainError(f"{name['weighting']} must be a WeightingSchedule")
        singularity_values = (("singularity_threshold", singularity_threshold),
                              ("singularity_damping", singularity_damping))
        for field, val in singularity_values:
            if not (np.isfinite(val) and val >= 0.0):
                raise GainError(f"{name[field]} must be >= 0, got {val}")
        modifications = AdaptationModifications() if modifications is None else modifications
        if not isinstance(modifications, AdaptationModifications):
            raise GainError(f"{name['modifications']} must be an AdaptationModifications")
        if modifications.enabled and (np.any(adaptation_r - np.diag(np.diag(adaptation_r)))
                                      or np.any(adaptation_o - np.diag(np.diag(adaptation_o)))):
            raise GainError(f"{name['modifications']} needs diagonal adaptation gains "
                            f"({name['adaptation_r']}, {name['adaptation_o']})")
        composite = CompositeAdaptation() if composite is None else composite
        if not isinstance(composite, CompositeAdaptation):
            raise GainError(f"{name['composite']} must be a CompositeAdaptation")
        return ControllerGains(
            gamma=gamma, mu=mu, K_r=K_r, K_o=K_o, adaptation_r=adaptation_r,
            adaptation_o=adaptation_o, K_f=K_f, internal_force_load=F_Id, q_c=q_c, M_h=M_h_checked,
            weighting=weighting, singularity_threshold=float(singularity_threshold),
            singularity_damping=float(singularity_damping), modifications=modifications, composite=composite,
        )


#: How :meth:`ControllerGains.build` names each field in its error messages unless told
#: otherwise (``names=``; :func:`coop_drake.config.controller_config.make_gains` passes the
#: scenario's YAML keys): the field's name, or what its metadata calls it.
DEFAULT_FIELD_NAMES = {f.name: f.metadata.get("called", f.name) for f in dataclasses.fields(ControllerGains)}
