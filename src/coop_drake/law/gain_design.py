"""Default damping gains K_r, K_o of eq. (44) from inertia and the plant step, and their check.

Why a bound. The plant is discrete (step h) and holds the actuation over each step,
so the damping terms −K_r(q̇ − v_r) and −J_eᵀG⁺K_o(ẋ − v_o) of eq. (44) act
explicitly: over one step the velocity error of a body with inertia M moves as
s⁺ = (I − h M⁻¹K) s, which is stable only while h·λ_max(M⁻¹K) < 2
(:data:`EXPLICIT_STEP_BOUND`). Above it the error grows by a factor |1 − hλ| > 1 per
step: the joint chatters and the run diverges.

The design (:func:`damping_from_inertia`), for one inertia matrix M (an arm's mass
matrix at its nominal posture, or the load's 6×6 inertia) and its effort limits:

1. per coordinate j, the inertia its own effort meets in one step while the others
   are free, I_j = 1 / (M⁻¹)_jj (≤ M_jj; the diagonal M_jj overstates it when two
   axes are nearly parallel, e.g. joints 1 and 3 of an iiwa with q_2 ≈ 0);
2. a uniform bandwidth: K_j = I_j · min(c_h / h, ω_v), c_h = :data:`STEP_FRACTION`,
   ω_v = :data:`VELOCITY_BANDWIDTH`;
3. the effort limit: K_j · s_nom ≤ f_τ · τ_max,j (s_nom =
   :data:`NOMINAL_VELOCITY_ERROR`, f_τ = :data:`EFFORT_FRACTION`): a velocity error
   of s_nom asks for at most that fraction of the joint's effort;
4. the coupled bound: if h·λ_max(M⁻¹K) > c_h, all K_j are scaled down to meet it
   (h·K_j/I_j ≤ c_h is necessary, not sufficient, for coupled coordinates).

Why per part is enough. If every arm's K_r,i ≼ (c_h/h) M_i and the load's
K_o ≼ (c_h/h) M_o, then on the closed chain (velocities N z on the constraint
manifold, where the K_o term of eq. (44) is the wrench −K_o(ẋ − v_o) on the load,
since G G⁺ = I) NᵀKN ≼ (c_h/h) NᵀMN: the closed chain meets the bound too, for any
grasp. The load's share of the arms' inertia is left out: it only adds inertia, so
the bound holds with margin in the closed chain (and the bandwidth there is lower
than ω_v). For the load, M_o = diag(m, m, m, I_min, I_min, I_min) with I_min the
smallest principal moment (:func:`load_inertia_bound`): K_o acts in the world
frame while the load turns, so the bound must hold at every orientation.

What governs a given pair K_r, K_o is the closed chain itself
(:func:`closed_chain_step_ratio`): per part is sufficient, not necessary. A joint
whose own inertia is small (the iiwa's joint 7, I_eff = 0.001 kg·m²) moves the load's
inertia with it once the load is grasped (the box's 0.026 kg·m² about the tool axis),
so a K_r beyond the arm-alone bound can be well inside the closed chain's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import cast

import numpy as np

from coop_drake.errors import GainError
from coop_drake.law.gains import as_matrix
from coop_drake.numerics.array_types import ArrayLike, FloatArray

__all__ = [
    "EXPLICIT_STEP_BOUND",
    "STEP_FRACTION",
    "VELOCITY_BANDWIDTH",
    "NOMINAL_VELOCITY_ERROR",
    "EFFORT_FRACTION",
    "damping_from_inertia",
    "explicit_step_ratio",
    "closed_chain_step_ratio",
    "load_inertia_bound",
]

#: h·λ_max(M⁻¹K) must stay below this for the explicit damping to be stable.
EXPLICIT_STEP_BOUND = 2.0
#: c_h: the derived gains keep h·λ_max(M⁻¹K) ≤ c_h, well below the bound 2.
STEP_FRACTION = 0.3
#: ω_v (1/s): the velocity-error decay rate K_j/I_j the derived gains aim for.
VELOCITY_BANDWIDTH = 100.0
#: s_nom (rad/s, m/s prismatic): the velocity error the effort-limit rule is stated at.
NOMINAL_VELOCITY_ERROR = 0.5
#: f_τ: a velocity error of s_nom asks for at most this fraction of the effort limit.
EFFORT_FRACTION = 0.25


def _positive(name: str, value: float, *, upper: float = math.inf) -> float:
    value = float(value)
    if not (math.isfinite(value) and 0.0 < value < upper):
        bound = f" and < {upper:g}" if math.isfinite(upper) else ""
        raise GainError(f"{name} must be finite, > 0{bound}; got {value}")
    return value


def _inertia_matrix(name: str, mass_matrix: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(M, L): a symmetric positive definite inertia matrix, checked, and its lower Cholesky factor."""
    M = np.asarray(mass_matrix, dtype=float)
    if M.ndim != 2 or M.shape[0] != M.shape[1] or M.shape[0] == 0:
        raise GainError(f"{name}: a square, non-empty inertia matrix is required, got shape {M.shape}")
    M = as_matrix(name, M, M.shape[0])
    L = cast(FloatArray, np.linalg.cholesky(M))  # numpy's stub: floating[Any] for a float64 M
    return M, L


def explicit_step_ratio(mass_matrix: ArrayLike, damping: ArrayLike, time_step: float, *,
                        name: str = "inertia matrix") -> tuple[float, int, FloatArray]:
    """h·λ_max(M⁻¹K): how close explicit damping K on inertia M is to instability (< 2).

    Args:
        mass_matrix: (n, n) symmetric positive definite M.
        damping: K as a diagonal (n,) or a symmetric (n, n) matrix, ≥ 0.
        time_step: h (s).
        name: how error messages call M.

    Returns:
        (ratio, joint, per_joint): ratio = h·λ_max(M⁻¹K); joint = the index of the
        coordinate that moves most in that mode (its eigenvector); per_joint (n,) =
        h·K_jj·(M⁻¹)_jj, the single-coordinate ratios (each ≤ ratio).

    Raises:
        GainError: M not symmetric positive definite, K of the wrong size or
            negative, h not positive.
    """
    h = _positive("time_step", time_step)
    M, L = _inertia_matrix(name, mass_matrix)
    n = M.shape[0]
    K = as_matrix("damping", damping, n, definite="psd")
    lam, mode = _largest_mode(L, K)
    M_inv_diag: FloatArray = np.diag(np.linalg.inv(M))
    return h * lam, int(np.argmax(np.abs(mode))), h * np.diag(K) * M_inv_diag


def _largest_mode(L: FloatArray, K: FloatArray) -> tuple[float, FloatArray]:
    """(λ_max(M⁻¹K), its eigenvector) for M = L Lᵀ: M⁻¹K is similar to L⁻¹ K L⁻ᵀ
    (symmetric), with the same eigenvalues and eigenvectors v = L⁻ᵀu."""
    A = np.linalg.solve(L, np.linalg.solve(L, K).T)
    lam, U = np.linalg.eigh(0.5 * (A + A.T))
    v: FloatArray = np.linalg.solve(L.T, U[:, -1])
    return float(lam[-1]), v


def closed_chain_step_ratio(mass_matrices: Sequence[ArrayLike], load_jacobians: Sequence[ArrayLike],
                            load_inertia: ArrayLike, joint_damping: ArrayLike, load_damping: ArrayLike,
                            time_step: float) -> tuple[float, FloatArray, FloatArray]:
    """h·λ_max(M⁻¹K) of the closed chain: the arms holding the load, on its constraint manifold.

    The grasped load's twist ẋ (world frame, [v; ω] of its centre of mass) is each arm's
    J_i q̇_i (eq. 21), so the joint velocities of the closed chain are q̇ = N z with N a
    basis of {q̇ : J_1 q̇_1 = J_i q̇_i, i = 2…k} (the load's 6 motions and each arm's
    self-motion). There the kinetic energy is ½ q̇ᵀ(M_r + J_1ᵀ M_o J_1)q̇ and the damping
    of eq. (44) dissipates q̇ᵀ(K_r + J_1ᵀ K_o J_1)q̇ (the K_o term is the wrench
    −K_o(ẋ − v_o) on the load, since G G⁺ = I), so one explicit step moves the velocity
    error z as (I − h M_N⁻¹ K_N) z with M_N = Nᵀ(M_r + J_1ᵀM_oJ_1)N,
    K_N = Nᵀ(K_r + J_1ᵀK_oJ_1)N: stable while h·λ_max(M_N⁻¹K_N) < 2.

    Args:
        mass_matrices: per arm, (n_i, n_i) M_i.
        load_jacobians: per arm, (6, n_i) J_i of the load's centre of mass through the arm
            (rows [v; ω], world frame).
        load_inertia: (6, 6) M_o = diag(m I, I_W) about the centre of mass, world frame.
        joint_damping: K_r, (n,) diagonal or (n, n), stacked arm order.
        load_damping: K_o, (6,) diagonal or (6, 6).
        time_step: h (s).

    Returns:
        (ratio, joint_mode, load_mode): h·λ_max(M_N⁻¹K_N); that mode's joint velocities
        q̇ = N z (n,) and the load twist J_1 q̇_1 (6,), scaled to the largest |q̇_j| = 1.

    Raises:
        GainError: a wrong shape, or the closed chain's inertia is singular.
    """
    h = _positive("time_step", time_step)
    Ms = [np.asarray(M, dtype=float) for M in mass_matrices]
    Js = [np.asarray(J, dtype=float) for J in load_jacobians]
    dofs = [M.shape[0] for M in Ms]
    if len(Js) != len(Ms) or any(J.shape != (6, n) for J, n in zip(Js, dofs)):
        raise GainError(f"closed chain: one (6, n_i) load Jacobian per arm is required, got "
                        f"{[J.shape for J in Js]} for n_i = {dofs}")
    n = sum(dofs)
    starts = np.cumsum([0] + dofs)
    K_r = as_matrix("joint_damping", joint_damping, n, definite="psd")
    K_o = as_matrix("load_damping", load_damping, 6, definite="psd")
    M_o = as_matrix("load inertia", load_inertia, 6)
    M_r = np.zeros((n, n))
    for i, M in enumerate(Ms):
        M_r[starts[i]:starts[i + 1], starts[i]:starts[i + 1]] = M
    first = np.zeros((6, n))  # q̇ ↦ J_1 q̇_1, the load twist on the manifold
    first[:, :dofs[0]] = Js[0]
    constraints = np.zeros((6 * (len(Ms) - 1), n))
    for i in range(1, len(Ms)):
        constraints[6 * (i - 1):6 * i] = first
        constraints[6 * (i - 1):6 * i, starts[i]:starts[i + 1]] -= Js[i]
    if constraints.shape[0]:
        _, sv, Vt = np.linalg.svd(constraints)
        rank = int(np.sum(sv > 1e-10 * max(1.0, sv[0])))
        N = Vt[rank:].T
    else:
        N = np.eye(n)
    M_N = N.T @ (M_r + first.T @ M_o @ first) @ N
    K_N = N.T @ (K_r + first.T @ K_o @ first) @ N
    _, L = _inertia_matrix("closed chain inertia (arms with the load)", 0.5 * (M_N + M_N.T))
    lam, z = _largest_mode(L, 0.5 * (K_N + K_N.T))
    qdot = N @ z
    qdot = qdot / np.abs(qdot).max()
    return h * lam, qdot, first @ qdot


def damping_from_inertia(
    mass_matrix: ArrayLike,
    time_step: float,
    effort_limits: ArrayLike | None = None,
    *,
    name: str = "inertia matrix",
    step_fraction: float = STEP_FRACTION,
    bandwidth: float = VELOCITY_BANDWIDTH,
    velocity_error: float = NOMINAL_VELOCITY_ERROR,
    effort_fraction: float = EFFORT_FRACTION,
) -> FloatArray:
    """The diagonal of a damping gain (K_r or K_o of eq. 44) for inertia M and plant step h.

    K_j = min(I_j · min(c_h/h, ω_v), f_τ · τ_max,j / s_nom) with I_j = 1/(M⁻¹)_jj,
    then scaled down (all j alike) until h·λ_max(M⁻¹K) ≤ c_h (see the module text).
    The result meets h·K_j/I_j ≤ c_h and h·K_j/M_jj ≤ c_h for every j, grows in
    proportion to the inertia while the effort limits do not bind, and never asks
    for more than f_τ·τ_max,j at a velocity error of s_nom.

    Args:
        mass_matrix: (n, n) symmetric positive definite inertia matrix (an arm's
            ``CalcMassMatrix`` at its nominal posture, rotor inertia included; or
            :func:`load_inertia_bound`).
        time_step: the plant step h (s).
        effort_limits: (n,) effort limits τ_max,j > 0 (inf: unlimited), or None.
        name: how error messages call the inertia matrix (e.g. "arm 'left' mass matrix").
        step_fraction: c_h, 0 < c_h < 2.
        bandwidth: ω_v > 0 (1/s).
        velocity_error: s_nom > 0 (rad/s; m/s prismatic).
        effort_fraction: f_τ > 0.

    Returns:
        (n,) the diagonal K_j > 0.

    Raises:
        GainError: naming what is wrong (M not symmetric positive definite, e.g. a
            joint that moves no inertia; h, c_h, ω_v, s_nom or f_τ out of range;
            effort limits of the wrong length, NaN or ≤ 0).
    """
    h = _positive("time_step", time_step)
    c_h = _positive("step_fraction", step_fraction, upper=EXPLICIT_STEP_BOUND)
    omega = _positive("bandwidth", bandwidth)
    s_nom = _positive("velocity_error", velocity_error)
    f_tau = _positive("effort_fraction", effort_fraction)
    M, _ = _inertia_matrix(name, mass_matrix)
    n = M.shape[0]
    inertia = 1.0 / np.diag(np.linalg.inv(M))  # I_j = 1 / (M⁻¹)_jj
    K = inertia * min(c_h / h, omega)
    if effort_limits is not None:
        tau = np.asarray(effort_limits, dtype=float).reshape(-1)
        if tau.shape != (n,):
            raise GainError(f"{name}: {n} effort limits are required, got {tau.size}")
        if np.any(np.isnan(tau)) or np.any(tau <= 0.0):
            raise GainError(f"{name}: effort limits must be > 0 (inf: unlimited), got {tau}")
        K = np.minimum(K, f_tau * tau / s_nom)
    ratio = explicit_step_ratio(M, K, h, name=name)[0]
    if ratio > c_h:
        K = K * (c_h / ratio)
    return K


def load_inertia_bound(mass: float, rotational_inertia: ArrayLike) -> FloatArray:
    """diag(m, m, m, I_min, I_min, I_min): the load's inertia for twists [v; ω], at any orientation.

    K_o of eq. (44) is a world-frame matrix while the load turns; with this isotropic
    bound (I_min the smallest principal moment about the COM) a K_o designed or
    checked against it meets the step bound at every orientation.

    Raises:
        GainError: mass not finite and > 0, inertia not a symmetric positive
            definite 3×3 matrix.
    """
    m = _positive("load mass", mass)
    I = as_matrix("load rotational inertia", rotational_inertia, 3)
    return np.diag([m, m, m] + [float(np.linalg.eigvalsh(I)[0])] * 3)
