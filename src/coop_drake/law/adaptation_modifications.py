"""Robustness modifications of the update laws (46)–(47) — NOT in the paper, off by default.

The paper's update laws Ṗ̂ = −Γ⁻¹Yᵀρ w_t (46)–(47) integrate everything that reaches ρ,
noise included, and nothing keeps P̂ a set of rigid bodies. Three classical remedies
(Ioannou & Sun, *Robust Adaptive Control*, ch. 8; Wensing, Kim & Slotine, "Linear
matrix inequalities for physically consistent inertial parameter identification",
RA-L 2018) can be switched on in the scenario's ``controller.robust_adaptation``
(:class:`AdaptationModifications`); they are applied in this order to the rate the
paper's law gives:

1. **dead zone on ρ** — the Y-driven part −Γ⁻¹Yᵀρw is multiplied by
   f(‖ρ‖) = 0 for ‖ρ‖ ≤ δ_ρ, 1 for ‖ρ‖ ≥ δ_ρ + width, a C¹ smoothstep between
   (width 0: a hard switch), with ‖ρ‖ = w_t ‖[q̇ − v_r; ẋ − v_o]‖ (eqs. 36–37);
2. **σ-modification** — Ṗ̂ gains −σΓ⁻¹(P̂ − P̂(0)) (Γ⁻¹ the gains of eqs. 46–47, so
   V̇ of eq. (54) gains −σP̃ᵀ(P̂ − P̂(0)));
3. **projection** onto the physically consistent set with a margin: per moving body
   (10 parameters), for the load (7) and for each armature or friction parameter.

Projection. A body's parameters π are a rigid body's exactly when its pseudo-inertia
J(π) = [[½tr(I_O)·1 − I_O, h], [hᵀ, m]] (4 × 4, linear in π) is positive definite
(Wensing et al.); the load's (about its COM) has h = 0. The set used is
J̃(π) = L₀⁻¹J(π)L₀⁻ᵀ ⪰ ε·1 with L₀ the Cholesky factor of J(π̂(0)) (so J̃(π̂(0)) = 1,
and the margin ε is relative to the initial estimate, unit-free); an armature or
friction a ≥ ε a(0) (a ≥ 0 when a(0) = 0). λ = λ_min(J̃(π̂)) is concave in π. Two parts:

* a smooth projection in the Γ-metric (Pomet & Praly 1992): in the zone
  ε ≤ λ < ε + δ and when the rate decreases λ (λ̇ = ∇λᵀṖ̂ < 0), the rate loses
  c·λ̇/(∇λᵀΓ⁻¹∇λ)·Γ⁻¹∇λ with c = (ε + δ − λ)/δ ∈ [0, 1], ∇λ_i = uᵀ(∂J̃/∂π_i)u (u the
  unit eigenvector of λ). If the TRUE parameters satisfy λ ≥ ε + δ, concavity gives
  P̃ᵀ∇λ ≤ 0 where the correction acts, so the correction only makes V̇ of eq. (54) more
  negative: Theorem 1's argument is unchanged.
* a step guard for the explicit Euler step h that integrates P̂ (the plant step,
  docs/performance.md): with A = J̃(π̂) − ε·1 ≻ 0 written A = W⁻ᵀW⁻¹ and
  μ = λ_min(WᵀJ̃(Ṗ̂)W), A + αhJ̃(Ṗ̂) ⪰ (1 + αhμ)A; the body's rate is scaled by
  α = min(1, (1 − KEEP)/(−hμ)) when μ < 0, so one step keeps J̃ − ε·1 ⪰ KEEP·A ≻ 0,
  whatever the gain: the estimate never leaves the set (also for any step shorter
  than h). α < 1 only when a single step would take away half of A in some direction.

A body whose initial estimate is all zero (massless in the model) has no pseudo-inertia
to keep positive: under projection its rate is zero (it stays massless).

:func:`modify_rates_numpy` (numpy only, for :mod:`coop_drake.law.reference_law`) and
:func:`modify_rates_kernel` (numba, for :mod:`coop_drake.law.compiled_law`) are the two
implementations, tested against each other; :class:`AdaptationModifier` binds the
settings to P̂(0) and the layout of P̂ and calls either.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numba
import numpy as np

from coop_drake.dynamics.robot_parameters import BODY_PARAMETER_COUNT, RobotParameterLayout
from coop_drake.errors import GainError, ParameterEstimateError
from coop_drake.numerics.array_types import ArrayLike, FloatArray, IntArray
from coop_drake.numerics.dense import jacobi_eigen
from coop_drake.numerics.kernel_types import KernelDecorator

if TYPE_CHECKING:  # gains imports this module
    from coop_drake.law.gains import ControllerGains

__all__ = [
    "KEEP",
    "AdaptationModifications",
    "AdaptationModifier",
    "adaptation_modifier",
    "body_pseudo_inertia_basis",
    "load_pseudo_inertia_basis",
    "pseudo_inertia",
    "dead_zone_factor",
    "modify_rates_numpy",
    "modify_rates_kernel",
]

_jit: KernelDecorator = numba.njit(cache=True, nogil=True, error_model="numpy")

#: The fraction of J̃ − ε·1 (in the matrix order) that one Euler step must keep.
KEEP = 0.5
#: The smallest λ_i − ε the step guard divides by (only reached by an estimate already on the margin).
TINY = 1e-30


def body_pseudo_inertia_basis() -> FloatArray:
    """(10, 4, 4) E_i with J(π) = Σ π_i E_i for a body's ``[m, hx, hy, hz, Ixx, Iyy, Izz,
    Ixy, Ixz, Iyz]`` (inertia about the body origin): J = [[½tr(I)·1 − I, h], [hᵀ, m]]."""
    E = np.zeros((BODY_PARAMETER_COUNT, 4, 4))
    E[0, 3, 3] = 1.0
    for a in range(3):
        E[1 + a, a, 3] = E[1 + a, 3, a] = 1.0
        E[4 + a, :3, :3] = 0.5 * np.eye(3)
        E[4 + a, a, a] = -0.5
    for i, (a, b) in enumerate(((0, 1), (0, 2), (1, 2))):
        E[7 + i, a, b] = E[7 + i, b, a] = -1.0
    return E


def load_pseudo_inertia_basis() -> FloatArray:
    """(7, 4, 4) E_i for the load's ``[m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` about its COM (h = 0)."""
    return body_pseudo_inertia_basis()[[0, 4, 5, 6, 7, 8, 9]]


def pseudo_inertia(pi: ArrayLike) -> FloatArray:
    """J(π) (4, 4) of a body's 10 parameters or of the load's 7."""
    p: FloatArray = np.asarray(pi, dtype=float)
    E = body_pseudo_inertia_basis() if p.size == BODY_PARAMETER_COUNT else load_pseudo_inertia_basis()
    J: FloatArray = np.einsum("i,ijk->jk", p, E)
    return J


def _nonnegative(what: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise GainError(f"{what} must be a finite number >= 0, got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class AdaptationModifications:
    """The settings of the modifications (all off by default: the paper's law).

    Attributes:
        sigma: σ ≥ 0 of Ṗ̂ −= σΓ⁻¹(P̂ − P̂(0)); 0: off. σΓ⁻¹ is a leak rate (1/s).
        dead_zone: δ_ρ ≥ 0, the ‖ρ‖ below which the Y-driven adaptation stops; with
            ``dead_zone_width`` 0 as well: off.
        dead_zone_width: ≥ 0, width of the C¹ ramp above δ_ρ (0: a hard switch).
        projection: keep every body's estimate (and the load's, armatures, frictions)
            in the physically consistent set with a margin.
        projection_margin: ε ∈ (0, 1): λ_min(J̃) ≥ ε (relative to the initial estimate).
        projection_zone: δ > 0 with ε + δ ≤ 1: the width of the zone where the
            outward rate is removed smoothly.
        projection_step: h > 0 (s), an upper bound of the integrator's step (the plant
            step, with the simulator of :mod:`coop_drake.app.simulation`).
    """

    sigma: float = 0.0
    dead_zone: float = 0.0
    dead_zone_width: float = 0.0
    projection: bool = False
    projection_margin: float = 0.05
    projection_zone: float = 0.25
    projection_step: float = 0.0

    @property
    def has_dead_zone(self) -> bool:
        return self.dead_zone > 0.0 or self.dead_zone_width > 0.0

    @property
    def enabled(self) -> bool:
        """True if any modification is on (False: the law is exactly the paper's)."""
        return self.sigma > 0.0 or self.has_dead_zone or self.projection

    @staticmethod
    def build(*, sigma: float = 0.0, dead_zone: float = 0.0, dead_zone_width: float = 0.0, projection: bool = False,
              projection_margin: float = 0.05, projection_zone: float = 0.25, projection_step: float = 0.0,
              name: str = "robust_adaptation") -> AdaptationModifications:
        """The validated settings.

        Raises:
            GainError: naming ``<name>.<field>`` and the allowed values.
        """
        if not isinstance(projection, bool):
            raise GainError(f"{name}.projection must be true or false, got {projection!r}")
        values = {key: _nonnegative(f"{name}.{key}", value) for key, value in (
            ("sigma", sigma), ("dead_zone", dead_zone), ("dead_zone_width", dead_zone_width),
            ("projection_margin", projection_margin), ("projection_zone", projection_zone),
            ("projection_step", projection_step))}
        if projection:
            eps, zone = values["projection_margin"], values["projection_zone"]
            if not 0.0 < eps < 1.0:
                raise GainError(f"{name}.projection_margin must be in (0, 1) (a fraction of the initial estimate's "
                                f"pseudo-inertia), got {eps:g}")
            if not (zone > 0.0 and eps + zone <= 1.0):
                raise GainError(f"{name}.projection_zone must be > 0 with projection_margin + projection_zone <= 1, "
                                f"got {zone:g} (margin {eps:g})")
            if not values["projection_step"] > 0.0:
                raise GainError(f"{name}.projection_step must be > 0 s with projection on: the step guard needs an "
                                "upper bound of the integrator's step (build_simulation gives the plant step)")
        return AdaptationModifications(projection=projection, **values)


# --------------------------------------------------------------------------------------
# numpy (the reference law's path: numpy only)
# --------------------------------------------------------------------------------------


def dead_zone_factor(norm_rho: float, threshold: float, width: float) -> float:
    """f(‖ρ‖): 0 up to ``threshold``, 1 from ``threshold + width``, a C¹ smoothstep between (floats)."""
    if norm_rho <= threshold:
        return 0.0
    if norm_rho >= threshold + width:
        return 1.0
    x = (norm_rho - threshold) / width
    return x * x * (3.0 - 2.0 * x)


def modify_rates_numpy(mod: AdaptationModifier, P: FloatArray, rates: ArrayLike, s_r: FloatArray, s_o: FloatArray,
                       w: float) -> FloatArray:
    """The modified [Ṗ̂_r; Ṗ̂_o] (a new array) at P = [P̂_r; P̂_o] from the paper's ``rates``
    (eqs. 46–47), s_r = q̇ − v_r, s_o = ẋ − v_o and w = w_t; numpy only."""
    s = mod.settings
    out: FloatArray = np.array(rates, dtype=float)
    if s.has_dead_zone:
        out *= dead_zone_factor(w * math.sqrt(float(s_r @ s_r) + float(s_o @ s_o)), s.dead_zone, s.dead_zone_width)
    if s.sigma > 0.0:
        out -= s.sigma * mod.gain * (P - mod.P0)
    if not s.projection:
        return out
    # Matrix groups (bodies, load): J̃ = Σ π_i Ẽ_i, λ, u = its smallest eigenpair.
    idx, E, gain = mod.group_index, mod.group_basis, mod.group_gain
    valid = idx < P.size
    pi = np.where(valid, np.concatenate((P, [0.0]))[idx], 0.0)
    ev, vec = np.linalg.eigh(np.einsum("gi,gijk->gjk", pi, E))
    lam, u = ev[:, 0], vec[:, :, 0]
    grad = np.einsum("gj,gijk,gk->gi", u, E, u)
    rate = np.where(valid, np.concatenate((out, [0.0]))[idx], 0.0)
    lam_dot = (grad * rate).sum(axis=1)
    floor, top = mod.settings.projection_margin, mod.settings.projection_margin + mod.settings.projection_zone
    c = np.clip((top - lam) / mod.settings.projection_zone, 0.0, 1.0)
    den = (gain * grad * grad).sum(axis=1)
    act = (lam_dot < 0.0) & (c > 0.0) & (den > 0.0)
    coef = np.where(act, c * lam_dot / np.where(den > 0.0, den, 1.0), 0.0)
    rate = rate - coef[:, None] * gain * grad
    # Step guard: with A = J̃ − ε1 = W⁻ᵀW⁻¹ (W = V diag((λ_i − ε)^-½)), A + αhM ⪰ (1 + αhμ)A for
    # μ = λ_min(WᵀMW), M = J̃(Ṗ̂).
    W = vec / np.sqrt(np.maximum(ev - floor, TINY))[:, None, :]
    N = np.einsum("gji,gjk,gkl->gil", W, np.einsum("gi,gijk->gjk", rate, E), W)
    alpha = _step_scale_numpy(1.0, np.linalg.eigvalsh(N)[:, 0], s.projection_step)
    rate = rate * alpha[:, None]
    out[idx[valid]] = rate[valid]
    # Scalar groups (armatures, frictions): x = a / scale ≥ floor.
    j = mod.scalar_index
    if j.size:
        x, xd = P[j] * mod.scalar_scale, out[j] * mod.scalar_scale
        sf, sz = mod.scalar_floor, mod.scalar_zone
        c = np.where(sz > 0.0, np.clip((sf + sz - x) / np.where(sz > 0.0, sz, 1.0), 0.0, 1.0),
                     (x <= sf).astype(float))
        keep = np.where(xd < 0.0, 1.0 - c, 1.0)  # Γ⁻¹-metric projection of one coordinate
        out[j] *= keep * _step_scale_numpy(x - sf, keep * xd, s.projection_step)
    out[mod.frozen_index] = 0.0
    return out


def _step_scale_numpy(distance: ArrayLike, mu: ArrayLike, h: float) -> FloatArray:
    """α = min(1, (1 − KEEP)·distance / (−h μ)) where μ < 0, else 1 (0 if distance ≤ 0)."""
    d: FloatArray = np.asarray(distance, float)
    m: FloatArray = np.asarray(mu, float)
    limited = m < 0.0
    bound = (1.0 - KEEP) * np.maximum(d, 0.0) / np.where(limited, -h * m, 1.0)
    alpha: FloatArray = np.where(limited, np.minimum(1.0, bound), 1.0)
    return alpha


# --------------------------------------------------------------------------------------
# numba (the compiled law's path)
# --------------------------------------------------------------------------------------


#: :func:`dead_zone_factor` compiled (the numpy path calls the Python function itself).
_dead_zone_factor_kernel = _jit(dead_zone_factor)


@_jit
def _step_scale_kernel(distance: float, mu: float, h: float) -> float:
    if mu >= 0.0:
        return 1.0
    return min(1.0, (1.0 - KEEP) * max(distance, 0.0) / (-h * mu))


@_jit
def _combine_kernel(values: FloatArray, idx: IntArray, E: FloatArray, out: FloatArray) -> None:
    """out = Σ_i values[idx_i] E_i over the entries with idx_i < len(values) (J̃ of a group)."""
    out[:, :] = 0.0
    for i in range(idx.shape[0]):
        if idx[i] < values.shape[0]:
            for a in range(4):
                for b in range(4):
                    out[a, b] += values[idx[i]] * E[i, a, b]


@_jit
def modify_rates_kernel(P: FloatArray, P0: FloatArray, rates: FloatArray, s_r: FloatArray, s_o: FloatArray, w: float,
                        gain: FloatArray, sigma: float, dead_zone: float, dead_zone_width: float, projection: bool,
                        margin: float, zone: float, step: float, group_index: IntArray, group_basis: FloatArray,
                        scalar_index: IntArray, scalar_scale: FloatArray, scalar_floor: FloatArray,
                        scalar_zone: FloatArray, frozen_index: IntArray) -> None:
    """Modifies ``rates`` = [Ṗ̂_r; Ṗ̂_o] in place (see :func:`modify_rates_numpy`, same steps)."""
    total = P.shape[0]
    if dead_zone > 0.0 or dead_zone_width > 0.0:
        ss = 0.0
        for v in s_r:
            ss += v * v
        for v in s_o:
            ss += v * v
        f = _dead_zone_factor_kernel(w * math.sqrt(ss), dead_zone, dead_zone_width)
        for i in range(total):
            rates[i] *= f
    if sigma > 0.0:
        for i in range(total):
            rates[i] -= sigma * gain[i] * (P[i] - P0[i])
    if not projection:
        return
    top = margin + zone
    Jt = np.empty((4, 4))
    M = np.empty((4, 4))
    N = np.empty((4, 4))
    grad = np.empty(group_index.shape[1])
    for g in range(group_index.shape[0]):
        idx = group_index[g]
        E = group_basis[g]
        _combine_kernel(P, idx, E, Jt)
        # Gershgorin: lower ≤ λ_min(J̃). Where it shows λ ≥ ε + δ (c = 0) the eigen-solve is skipped.
        lower = np.inf
        for a in range(4):
            x = Jt[a, a]
            for b in range(4):
                if b != a:
                    x -= abs(Jt[a, b])
            lower = min(lower, x)
        solved = lower < top
        if solved:
            ev, V = jacobi_eigen(Jt)
            best = 0
            for a in range(1, 4):
                if ev[a] < ev[best]:
                    best = a
            lam = ev[best]
            lower = lam
            u = V[:, best]
            lam_dot = 0.0
            den = 0.0
            for i in range(idx.shape[0]):
                x = 0.0
                for a in range(4):
                    for b in range(4):
                        x += u[a] * E[i, a, b] * u[b]
                grad[i] = x
                if idx[i] < total:
                    lam_dot += x * rates[idx[i]]
                    den += gain[idx[i]] * x * x
            c = min(1.0, max(0.0, (top - lam) / zone))
            if lam_dot < 0.0 and c > 0.0 and den > 0.0:
                coef = c * lam_dot / den
                for i in range(idx.shape[0]):
                    if idx[i] < total:
                        rates[idx[i]] -= coef * gain[idx[i]] * grad[i]
        _combine_kernel(rates, idx, E, M)
        # ‖WᵀMW‖₂ ≤ ‖M‖_F / (λ_min − ε): where h times that is ≤ 1 − KEEP, α = 1 without solving.
        fro = 0.0
        for a in range(4):
            for b in range(4):
                fro += M[a, b] * M[a, b]
        if lower > margin and step * math.sqrt(fro) <= (1.0 - KEEP) * (lower - margin):
            continue
        if not solved:
            ev, V = jacobi_eigen(Jt)
        for b in range(4):  # W = V diag((λ_b − ε)^-½), N = WᵀMW (see modify_rates_numpy)
            scale = 1.0 / math.sqrt(max(ev[b] - margin, TINY))
            for a in range(4):
                V[a, b] *= scale
        for a in range(4):
            for b in range(4):
                x = 0.0
                for c in range(4):
                    for d in range(4):
                        x += V[c, a] * M[c, d] * V[d, b]
                N[a, b] = x
        ev_N, _ = jacobi_eigen(N)
        alpha = _step_scale_kernel(1.0, ev_N.min(), step)
        for i in range(idx.shape[0]):
            if idx[i] < total:
                rates[idx[i]] *= alpha
    for g in range(scalar_index.shape[0]):
        j = scalar_index[g]
        x = P[j] * scalar_scale[g]
        xd = rates[j] * scalar_scale[g]
        sf, sz = scalar_floor[g], scalar_zone[g]
        if sz > 0.0:
            c = min(1.0, max(0.0, (sf + sz - x) / sz))
        else:
            c = 1.0 if x <= sf else 0.0
        keep = 1.0 - c if xd < 0.0 else 1.0
        rates[j] *= keep * _step_scale_kernel(x - sf, keep * xd, step)
    for j in frozen_index:
        rates[j] = 0.0


# --------------------------------------------------------------------------------------
# Binding to one controller
# --------------------------------------------------------------------------------------


class AdaptationModifier:
    """The modifications bound to one controller: its P̂(0), the diagonal of Γ⁻¹ and the
    groups of P̂ = [P̂_r; P̂_o] that projection keeps physical.

    Args:
        settings: the validated :class:`AdaptationModifications` (enabled).
        adaptation_r, adaptation_o: Γ_r⁻¹ (s_r, s_r), Γ_o⁻¹ (7, 7) of eqs. (46)–(47);
            diagonal (what :func:`coop_drake.config.controller_config.make_gains` builds).
        P_r0, P_o0: the initial estimates P̂_r(0), P̂_o(0).
        parameter_layout: the :class:`coop_drake.dynamics.robot_parameters.RobotParameterLayout` of P̂_r.

    Raises:
        GainError: Γ⁻¹ not diagonal.
        ParameterEstimateError: wrong sizes, or an initial body estimate whose
            pseudo-inertia is not positive definite (a limiting body, e.g. a perfectly
            thin rod: no margin can be relative to it).
    """

    def __init__(self, settings: AdaptationModifications, adaptation_r: ArrayLike, adaptation_o: ArrayLike,
                 P_r0: ArrayLike, P_o0: ArrayLike, parameter_layout: RobotParameterLayout) -> None:
        self.settings = settings
        Gr: FloatArray = np.asarray(adaptation_r, float)
        Go: FloatArray = np.asarray(adaptation_o, float)
        for what, G in (("robot", Gr), ("load", Go)):
            if np.any(G - np.diag(np.diag(G))):
                raise GainError(f"robust_adaptation needs a diagonal {what} adaptation gain Γ⁻¹ (eqs. 46–47)")
        P_r0_: FloatArray = np.asarray(P_r0, float).reshape(-1)
        P_o0_: FloatArray = np.asarray(P_o0, float).reshape(-1)
        s_r = parameter_layout.size
        if P_r0_.shape != (s_r,) or P_o0_.shape != (7,) or Gr.shape != (s_r, s_r):
            raise ParameterEstimateError(f"robust_adaptation: P̂_r(0) must have {s_r} entries "
                                         f"({parameter_layout.description()}) and P̂_o(0) 7")
        self.P0: FloatArray = np.ascontiguousarray(np.concatenate((P_r0_, P_o0_)))
        self.gain: FloatArray = np.ascontiguousarray(np.concatenate((np.diag(Gr), np.diag(Go))))
        total = self.P0.size
        index: list[IntArray] = []
        basis: list[FloatArray] = []
        scalars: list[int] = []
        scales: list[float] = []
        frozen: list[int] = []
        E_body, E_load = body_pseudo_inertia_basis(), load_pseudo_inertia_basis()

        def add_group(what: str, start: int, count: int, E: FloatArray) -> None:
            block = self.P0[start:start + count]
            if not np.any(block):
                frozen.extend(range(start, start + count))
                return
            try:
                L = np.linalg.cholesky(np.einsum("i,ijk->jk", block, E))
            except np.linalg.LinAlgError:
                raise ParameterEstimateError(
                    f"robust_adaptation.projection: {what}'s initial estimate has a pseudo-inertia that is not "
                    "positive definite (a limiting rigid body): the margin is relative to it") from None
            Li = np.linalg.inv(L)
            Et = np.zeros((BODY_PARAMETER_COUNT, 4, 4))
            Et[:count] = np.einsum("ab,ibc,dc->iad", Li, E, Li)
            index.append(np.concatenate((np.arange(start, start + count),
                                         np.full(BODY_PARAMETER_COUNT - count, total))))
            basis.append(Et)

        for i, (arm, sl) in enumerate(zip(parameter_layout.arms, parameter_layout.arm_slices)):
            for j, body in enumerate(arm.body_names):
                add_group(f"arm {i}, body {body!r}", sl.start + BODY_PARAMETER_COUNT * j, BODY_PARAMETER_COUNT, E_body)
            first = sl.start + BODY_PARAMETER_COUNT * arm.num_bodies
            for j in range(first, sl.stop):
                scalars.append(j)
                scales.append(1.0 / self.P0[j] if self.P0[j] > 0.0 else 1.0)
        add_group("the load", s_r, 7, E_load)
        self.group_index: IntArray = np.array(index, dtype=np.int64).reshape(-1, BODY_PARAMETER_COUNT)
        self.group_basis: FloatArray = np.ascontiguousarray(np.array(basis).reshape(-1, BODY_PARAMETER_COUNT, 4, 4))
        self.group_gain: FloatArray = np.where(self.group_index < total,
                                               np.concatenate((self.gain, [0.0]))[self.group_index], 0.0)
        self.scalar_index: IntArray = np.array(scalars, dtype=np.int64)
        self.scalar_scale: FloatArray = np.array(scales, dtype=float)
        positive = self.P0[self.scalar_index] > 0.0 if scalars else np.zeros(0, bool)
        self.scalar_floor: FloatArray = np.where(positive, settings.projection_margin, 0.0)
        self.scalar_zone: FloatArray = np.where(positive, settings.projection_zone, 0.0)
        self.frozen_index: IntArray = np.array(frozen, dtype=np.int64)

    def apply_numpy(self, P: ArrayLike, rates: ArrayLike, s_r: ArrayLike, s_o: ArrayLike, w: float) -> FloatArray:
        """The modified rates (new array), numpy only (:func:`modify_rates_numpy`)."""
        return modify_rates_numpy(self, np.asarray(P, float), rates, np.asarray(s_r, float), np.asarray(s_o, float),
                                  float(w))

    def apply_compiled(self, P: FloatArray, rates: FloatArray, s_r: FloatArray, s_o: FloatArray, w: float) -> None:
        """Modifies ``rates`` in place with the numba kernel (:func:`modify_rates_kernel`)."""
        s = self.settings
        modify_rates_kernel(P, self.P0, rates, s_r, s_o, float(w), self.gain, s.sigma, s.dead_zone,
                            s.dead_zone_width, s.projection, s.projection_margin, s.projection_zone,
                            s.projection_step, self.group_index, self.group_basis, self.scalar_index,
                            self.scalar_scale, self.scalar_floor, self.scalar_zone, self.frozen_index)

    def estimate_margins(self, P: ArrayLike) -> dict[str, FloatArray]:
        """λ_min(J̃) of every body group and the load, x = a / a(0) of every armature/friction
        (for tests and reports): ``{"groups": (G,), "scalars": (S,)}``."""
        Pa: FloatArray = np.asarray(P, float)
        pi = np.where(self.group_index < Pa.size, np.concatenate((Pa, [0.0]))[self.group_index], 0.0)
        lam: FloatArray = np.linalg.eigvalsh(np.einsum("gi,gijk->gjk", pi, self.group_basis))[:, 0]
        return {"groups": lam, "scalars": Pa[self.scalar_index] * self.scalar_scale}


def adaptation_modifier(gains: ControllerGains, parameter_layout: RobotParameterLayout,
                        initial_estimates: tuple[ArrayLike, ArrayLike] | None) -> AdaptationModifier | None:
    """The :class:`~coop_drake.law.adaptation_modifications.AdaptationModifier` of
    ``gains.modifications`` bound to P̂(0) = ``initial_estimates``, or None when they are off.

    Raises:
        GainError: modifications on but no initial estimates given.
    """
    if not gains.modifications.enabled:
        return None
    if initial_estimates is None:
        raise GainError("robust_adaptation is on: the law needs the initial estimates (initial_estimates="
                        "(P_r0, P_o0)) for σ-modification and projection")
    P_r0, P_o0 = initial_estimates
    return AdaptationModifier(gains.modifications, gains.adaptation_r, gains.adaptation_o, P_r0, P_o0,
                              parameter_layout)
