"""Batch identification of the load's inertial parameters P_o from its measured wrench
and motion (issue 26): a filtered momentum regression, weighted least squares, its
excitation analysis and a physically consistent projection. Plain numpy.

The measurement. The arms' wrist sensors give F_e (eq. 4); the net wrench on the load at
its centre of mass is F_o = G F_e (eqs. 9, 13). The load's Newton-Euler equations (5),
(6), written with its momentum ``h = [m v; I_W ω]`` (world frame, ``I_W = R I_B Rᵀ``)::

    F_o = dh/dt + G_l,        G_l = [-m g; 0]   (g: the gravity vector)          (M1)

(``d(I_W ω)/dt = I_W ω̇ + ω × I_W ω``: eq. (7) with eq. (8)'s N). The momentum is linear
in P_o (eq. 18's parameters ``[m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``)::

    h = Φ(R, ω, v) P_o,   Φ = [[v, 0], [0, R L(Rᵀω)]]                             (M2)

with ``L(x) θ_I = I_B x``. Differentiating (M2) needs the measured velocities' derivative;
instead both sides of (M1) pass through the same stable filter H(s) = λ/(s + λ) (zero
initial state). With ``Φ_f = H Φ`` started at ``Φ(t_0)``, ``H[dΦ/dt] = λ (Φ − Φ_f)``
(d/dt Φ_f = λ (Φ − Φ_f), so λ(Φ − Φ_f) obeys the filter's equation driven by dΦ/dt, from 0)::

    H F_o = W P_o,    W = λ (Φ − Φ_f) + [[−H g, 0], [0, 0]]                        (M3)

No velocity is differentiated: W holds the measured velocities and their filtered copy.
W equals H applied to eq. (18)'s regressor Y_o(R, ω, ẋ, ẍ) (whose N is eq. 8's), which
the tests check on an analytic motion.

Sampled records. The filter runs on the samples with the exact discretisation for a
signal linear between samples (first-order hold), the same for every column and for F_o.

The estimate. Weighted least squares over every sample of (M3), rows weighted by
1/σ_a² per axis a (force x, y, z, torque x, y, z), σ_a the axis's residual spread of a
first unweighted fit (then refitted once more). Its standard errors come from a
heteroscedasticity-and-autocorrelation-consistent covariance (Newey-West, Bartlett
weights): the filter makes consecutive residuals correlated for ~1/λ, so the white-noise
formula would be optimistic. The excitation: the SVD of the weighted regressor with
columns scaled to unit norm; its condition number; the combinations whose singular
value is below :data:`WEAK_EXCITATION` σ_max are named "not excited".

Physical consistency: m > 0 and the density's second moment ``Σ = ½ tr(I_B) 1 − I_B ⪰ 0``
(the load block of the pseudo-inertia J of :mod:`coop_drake.law.adaptation_modifications`
with h = 0; equivalent to I_B ⪰ 0 with the triangle inequalities). An LS estimate outside
is projected onto it in the metric of the LS information matrix B = WᵀΛW: the LS cost is
(P − P̂)ᵀ B (P − P̂) + const, so that projection IS the constrained weighted LS estimate,
and a consistent P̂ is returned unchanged. Why a projection and not a log-Cholesky
parameterisation of the fit: with the fit linear in P_o the projection is a convex problem
with one answer (ADMM: a linear solve and an eigenvalue clip per iteration), and the
estimate on the boundary (a flat body, Σ singular) is reached exactly, where log-Cholesky
coordinates would run to −∞ (tried first: 2 % off the minimum after 2000 iterations).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from coop_drake.dynamics.load_regressor import LOAD_PARAMETER_COUNT, LOAD_PARAMETER_NAMES
from coop_drake.numerics.array_types import ArrayLike, FloatArray

__all__ = [
    "AXIS_NAMES", "WEAK_EXCITATION", "LoadIdentification", "momentum_regressor", "first_order_filter",
    "filtered_regression", "identify_load", "is_consistent", "second_moment", "project_consistent",
    "weak_combinations", "principal_moments", "growing_estimates",
]

#: The rows of (M3): force then torque on the load, world frame.
AXIS_NAMES = ("fx", "fy", "fz", "tx", "ty", "tz")
#: A combination with singular value < WEAK_EXCITATION · σ_max (columns scaled to unit
#: norm) is named "not excited" (the excitation experiment's "well excited" floor).
WEAK_EXCITATION = 1e-2
#: Below RANK_TOLERANCE · σ_max a direction carries no information: the LS estimate is
#: the minimum-norm one there and its standard error is infinite. 1e-7: P_o's information
#: with a bias marginalised comes from normal equations, whose singular values carry a
#: round-off of √ε σ_max ≈ 1.5e-8 σ_max (the same floor for the regressor's own SVD).
RANK_TOLERANCE = 1e-7
NORMAL_RANK_TOLERANCE = RANK_TOLERANCE


def _L(x: FloatArray) -> FloatArray:
    """(N, 3, 6) with ``I_B x = L(x) [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` for x (N, 3)."""
    out = np.zeros(x.shape[:-1] + (3, 6))
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    out[..., 0, 0], out[..., 0, 3], out[..., 0, 4] = x0, x1, x2
    out[..., 1, 1], out[..., 1, 3], out[..., 1, 5] = x1, x0, x2
    out[..., 2, 2], out[..., 2, 4], out[..., 2, 5] = x2, x0, x1
    return out


def momentum_regressor(R: ArrayLike, omega: ArrayLike, v: ArrayLike) -> FloatArray:
    """Φ (N, 6, 7) with ``Φ P_o = [m v; R I_B Rᵀ ω]``, the load's momentum (M2).

    Args:
        R: (N, 3, 3) orientations; omega: (N, 3) angular velocities; v: (N, 3) velocities
            of the centre of mass (world frame).
    """
    R = np.asarray(R, float)
    omega = np.asarray(omega, float)
    v = np.asarray(v, float)
    n = v.shape[0]
    if R.shape != (n, 3, 3) or omega.shape != (n, 3) or v.shape != (n, 3):
        raise ValueError(f"R, omega, v must be (N, 3, 3), (N, 3), (N, 3), got {R.shape}, {omega.shape}, {v.shape}")
    Phi = np.zeros((n, 6, LOAD_PARAMETER_COUNT))
    Phi[:, :3, 0] = v  # m v
    wB = np.einsum("nji,nj->ni", R, omega)  # Rᵀ ω
    Phi[:, 3:, 1:] = np.einsum("nij,njk->nik", R, _L(wB))  # R L(Rᵀω) θ_I = I_W ω
    return Phi


def first_order_filter(times: ArrayLike, x: ArrayLike, lam: float, initial: ArrayLike | None = None) -> FloatArray:
    """H(s) = λ/(s + λ) applied to the samples ``x`` (N, ...) at ``times`` (N,), exact for a
    signal linear between samples (first-order hold); state ``initial`` at times[0]
    (default 0). Uneven sample spacing is allowed.

    For a step Δ, with a = e^{-λΔ} and c = (1 − a)/(λΔ):
    ``y_n = a y_{n-1} + (1 − c) x_n + (c − a) x_{n-1}``.
    """
    t = np.asarray(times, float)
    x = np.asarray(x, float)
    if t.ndim != 1 or x.shape[0] != t.size:
        raise ValueError(f"times must be (N,) and x (N, ...), got {t.shape} and {x.shape}")
    if not (math.isfinite(lam) and lam > 0):
        raise ValueError(f"the filter's bandwidth lambda must be finite and > 0 (1/s), got {lam}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise ValueError("times must increase strictly")
    a = np.exp(-lam * dt)
    c = -np.expm1(-lam * dt) / (lam * dt)
    y = np.empty_like(x)
    y[0] = 0.0 if initial is None else np.asarray(initial, float)
    flat_x = x.reshape(t.size, -1)
    flat_y = y.reshape(t.size, -1)
    b0, b1 = 1.0 - c, c - a
    for n in range(1, t.size):  # a recursion: N steps on (…) arrays
        flat_y[n] = a[n - 1] * flat_y[n - 1] + b0[n - 1] * flat_x[n] + b1[n - 1] * flat_x[n - 1]
    return y


def filtered_regression(times: ArrayLike, R: ArrayLike, omega: ArrayLike, v: ArrayLike, wrench: ArrayLike,
                        gravity: ArrayLike, lam: float, *, bias: bool | ArrayLike = False,
                        known: tuple[ArrayLike, ArrayLike] | None = None) -> tuple[FloatArray, FloatArray]:
    """``(W, y)`` of (M3): W (N, 6, 7 + q) (q bias columns) and y = H F_o (N, 6).

    Args:
        times: (N,) sample times; R, omega, v: the load's motion (see :func:`momentum_regressor`).
        wrench: (N, 6) F_o = G F_e (eq. 13), the net wrench on the load at its COM.
        gravity: (3,) the gravity vector.
        lam: the filter's bandwidth λ (1/s).
        bias: False; True for 6 columns H·1, a constant offset of F_o (world frame); or an
            (N, 6, q) regressor C(t) of an offset C(t) b of F_o with b constant (e.g. each
            arm's sensor bias b_i reaches F_o as T_i(R) b_i, eq. 9), filtered as H C.
        known: (h_k, e_k), each (N, 6): a part of ``wrench`` known to be dh_k/dt + e_k (e.g.
            the inertial forces of tools a wrist sensor leaves in), removed in the filtered
            domain as H F_o − λ(h_k − H h_k) − H e_k (H h_k started at h_k(t₀)): no
            differentiation.
    """
    t = np.asarray(times, float)
    Phi = momentum_regressor(R, omega, v)
    W = lam * (Phi - first_order_filter(t, Phi, lam, initial=Phi[0]))  # H[dΦ/dt]
    ones = first_order_filter(t, np.ones(t.size), lam)  # H·1 (zero initial state)
    g = np.asarray(gravity, float)
    W[:, :3, 0] -= ones[:, None] * g[None, :]  # H[-g] m (M1)
    if isinstance(bias, bool):
        if bias:
            W = np.concatenate((W, ones[:, None, None] * np.eye(6)[None]), axis=2)
    else:
        C = np.asarray(bias, float)
        if C.ndim != 3 or C.shape[:2] != (t.size, 6):
            raise ValueError(f"the bias regressor must be (N, 6, q) = ({t.size}, 6, q), got {C.shape}")
        W = np.concatenate((W, first_order_filter(t, C, lam)), axis=2)
    y = first_order_filter(t, np.asarray(wrench, float), lam)
    if known is not None:
        h_k, e_k = (np.asarray(a, float) for a in known)
        if h_k.shape != (t.size, 6) or e_k.shape != (t.size, 6):
            raise ValueError(f"the known wrench terms must be (N, 6) = ({t.size}, 6), got {h_k.shape}, {e_k.shape}")
        y = y - lam * (h_k - first_order_filter(t, h_k, lam, initial=h_k[0])) - first_order_filter(t, e_k, lam)
    return W, y


def second_moment(P_o: ArrayLike) -> FloatArray:
    """Σ = ½ tr(I_B) 1 − I_B (3, 3): the second moment of the load's mass about its COM."""
    p = np.asarray(P_o, float)
    I_B = np.array([[p[1], p[4], p[5]], [p[4], p[2], p[6]], [p[5], p[6], p[3]]])
    out: FloatArray = 0.5 * np.trace(I_B) * np.eye(3) - I_B
    return out


def _from_second_moment(m: float, S: FloatArray) -> FloatArray:
    I_B = np.trace(S) * np.eye(3) - S
    return np.array([m, I_B[0, 0], I_B[1, 1], I_B[2, 2], I_B[0, 1], I_B[0, 2], I_B[1, 2]])


def is_consistent(P_o: ArrayLike) -> bool:
    """m > 0 and Σ ⪰ 0 (I_B positive semidefinite with the triangle inequalities), Σ's
    eigenvalues to round-off (−1e-12 of the largest)."""
    p = np.asarray(P_o, float)
    eig = np.linalg.eigvalsh(second_moment(p))
    return bool(p[0] > 0 and eig[0] >= -1e-12 * max(float(np.abs(eig).max()), 1e-300))


def principal_moments(P_o: ArrayLike) -> FloatArray:
    """The eigenvalues of I_B, ascending (3,)."""
    p = np.asarray(P_o, float)
    eig: FloatArray = np.linalg.eigvalsh(np.trace(second_moment(p)) * np.eye(3) - second_moment(p))
    return eig


def _moment_map() -> FloatArray:
    """K (7, 7): P_o -> z = [m, Σ11, Σ22, Σ33, √2 Σ12, √2 Σ13, √2 Σ23] (|z| = √(m² + |Σ|_F²))."""
    K = np.zeros((LOAD_PARAMETER_COUNT, LOAD_PARAMETER_COUNT))
    for j in range(LOAD_PARAMETER_COUNT):
        e = np.zeros(LOAD_PARAMETER_COUNT)
        e[j] = 1.0
        S = second_moment(e)
        K[:, j] = [e[0], S[0, 0], S[1, 1], S[2, 2], math.sqrt(2) * S[0, 1], math.sqrt(2) * S[0, 2],
                   math.sqrt(2) * S[1, 2]]
    return K


def _cone_projection(z: FloatArray, d_m: float, d_s: float, m_floor: float) -> FloatArray:
    """The Euclidean projection of the scaled z (m = d_m z_0, Σ = d_s Σ(z)) onto m ≥ m_floor, Σ ⪰ 0."""
    r2 = math.sqrt(2)
    S = np.array([[z[1], z[4] / r2, z[5] / r2], [z[4] / r2, z[2], z[6] / r2], [z[5] / r2, z[6] / r2, z[3]]])
    lam, V = np.linalg.eigh(S)
    S = (V * np.maximum(lam, 0.0)) @ V.T
    return np.array([max(z[0], m_floor / d_m), S[0, 0], S[1, 1], S[2, 2], r2 * S[0, 1], r2 * S[0, 2], r2 * S[1, 2]])


def project_consistent(P_hat: ArrayLike, information: ArrayLike, *, tolerance: float = 1e-12,
                       iterations: int = 20000) -> FloatArray:
    """The consistent P_o nearest ``P_hat`` in the metric ``information`` B (7, 7): P̂ itself
    when it is consistent, else argmin (P − P̂)ᵀ B (P − P̂) over m ≥ m_floor, Σ ⪰ 0 — a
    convex problem (Σ is linear in P_o), solved by ADMM (Boyd et al. 2011, §5): a linear
    solve in B's metric, then the Euclidean projection onto the cone (m clipped, Σ's
    eigenvalues clipped at 0), with the mass and Σ blocks scaled to unit information.

    m_floor = 1e-9 |m̂| (1e-12 kg at least): a negative LS mass becomes a tiny positive one.
    A direction B does not weigh (an unexcited one) is held by a ridge of 1e-9 of B's
    largest diagonal entry.
    """
    p_hat = np.asarray(P_hat, float)
    if is_consistent(p_hat):
        return p_hat.copy()
    B = np.asarray(information, float)
    lam_B, V_B = np.linalg.eigh(0.5 * (B + B.T))  # PSD to round-off (a Schur complement may dip below 0)
    B = (V_B * np.maximum(lam_B, 0.0)) @ V_B.T
    B = B + 1e-9 * max(float(np.abs(np.diag(B)).max()), 1e-300) * np.eye(LOAD_PARAMETER_COUNT)
    K = _moment_map()
    Kinv = np.linalg.inv(K)
    Bz = Kinv.T @ B @ Kinv  # the metric in z
    d_m = 1.0 / math.sqrt(Bz[0, 0])
    d_s = 1.0 / math.sqrt(float(np.mean(np.diag(Bz)[1:])))
    D = np.diag([d_m] + [d_s] * 6)
    Bw = D @ Bz @ D  # the metric in w, z = D w: unit diagonal blocks
    w_hat = np.linalg.solve(D, K @ p_hat)
    m_floor = 1e-9 * max(abs(float(p_hat[0])), 1e-3)
    rho = 1.0
    solve = np.linalg.inv(Bw + rho * np.eye(LOAD_PARAMETER_COUNT))
    y = _cone_projection(w_hat, d_m, d_s, m_floor)
    u = np.zeros(LOAD_PARAMETER_COUNT)
    for _ in range(iterations):
        x = solve @ (Bw @ w_hat + rho * (y - u))
        y_old = y
        y = _cone_projection(x + u, d_m, d_s, m_floor)
        u = u + x - y
        scale = max(float(np.linalg.norm(y)), 1e-300)
        primal, dual = float(np.linalg.norm(x - y)), rho * float(np.linalg.norm(y - y_old))
        if primal < tolerance * scale and dual < tolerance * scale:
            break
        if primal > 10.0 * dual or dual > 10.0 * primal:  # residual balancing (Boyd et al. 2011, §3.4.1)
            factor = 2.0 if primal > dual else 0.5
            rho *= factor
            u = u / factor
            solve = np.linalg.inv(Bw + rho * np.eye(LOAD_PARAMETER_COUNT))
    out: FloatArray = Kinv @ (D @ y)
    return out


def weak_combinations(Vt: FloatArray, sv: FloatArray, scale: FloatArray, names: tuple[str, ...],
                      floor: float = WEAK_EXCITATION) -> list[dict[str, object]]:
    """The combinations of parameters with σ_k < floor · σ_max, each as
    ``{"relative_singular_value", "direction" (unit, physical coordinates), "combination"}``
    (its dominant terms: e.g. ``"0.71 Ixx - 0.70 Iyy"``)."""
    out = []
    smax = sv[0] if sv.size and sv[0] > 0 else 1.0
    for k in range(sv.size):
        if sv[k] >= floor * smax:
            continue
        d = Vt[k] / scale  # the direction in physical coordinates (the SVD's are P_o ⊙ scale)
        d = d / np.linalg.norm(d)
        d = d * (1.0 if d[np.argmax(np.abs(d))] > 0 else -1.0)
        keep = np.abs(d) >= 0.2 * np.abs(d).max()
        terms = [f"{'-' if d[i] < 0 else '+'} {abs(d[i]):.2f} {names[i]}" for i in np.flatnonzero(keep)]
        text = " ".join(terms).lstrip("+ ")
        out.append({"relative_singular_value": float(sv[k] / smax), "direction": d.tolist(), "combination": text})
    return out


@dataclasses.dataclass
class LoadIdentification:
    """The result of :func:`identify_load`.

    Attributes:
        estimate: P_o (7,), physically consistent (``least_squares`` projected if needed).
        least_squares: the weighted LS estimate (7,) before the projection.
        projected: True if the LS estimate was not consistent and was projected.
        standard_errors: (7,) of the LS estimate (HAC; inf along unexcited directions).
        covariance: (7, 7) (the first 7 parameters; with a bias, its block).
        bias: (q,) the estimated bias parameters, or None.
        bias_standard_errors: (q,) or None (inf for a bias combination the record cannot tell).
        bias_unidentified: the combinations of bias parameters alone the record cannot tell
            (as in ``weak``; e.g. two arms' opposite torque biases, which cancel in F_o).
        noise_std: (6,) σ_a per axis of the filtered residual (N, N·m).
        residuals: (N, 6) y − W P̂ of the consistent estimate.
        filtered_wrench: (N, 6) y = H F_o.
        condition_number: σ_max/σ_min of the weighted regressor of P_o, columns scaled to
            unit norm (with a bias: its columns projected out first); inf below
            :data:`RANK_TOLERANCE`.
        singular_values: (7,) those singular values over σ_max.
        weak: :func:`weak_combinations` of P_o (not excited), from the same SVD.
        names: the parameter names (P_o's, then the bias's if any).
    """

    estimate: FloatArray
    least_squares: FloatArray
    projected: bool
    standard_errors: FloatArray
    covariance: FloatArray
    bias: FloatArray | None
    bias_standard_errors: FloatArray | None
    noise_std: FloatArray
    residuals: FloatArray
    filtered_wrench: FloatArray
    condition_number: float
    singular_values: FloatArray
    weak: list[dict[str, object]]
    bias_unidentified: list[dict[str, object]]
    names: tuple[str, ...]


def _hac_covariance(A: FloatArray, r: FloatArray, w: FloatArray, Binv: FloatArray, lags: int) -> FloatArray:
    """Newey-West covariance Binv S Binv of the weighted LS: A (N, 6, p), r (N, 6), w (6,)."""
    scores = np.einsum("nap,na->np", A, r * w[None, :])  # per sample Aᵀ Λ r
    S = scores.T @ scores
    for lag in range(1, min(lags, scores.shape[0] - 1) + 1):
        G = scores[lag:].T @ scores[:-lag]
        S += (1.0 - lag / (lags + 1.0)) * (G + G.T)
    out: FloatArray = Binv @ S @ Binv
    return out


def identify_load(times: ArrayLike, R: ArrayLike, omega: ArrayLike, v: ArrayLike, wrench: ArrayLike,
                  gravity: ArrayLike, lam: float = 20.0, *, bias: bool | ArrayLike = False,
                  bias_names: tuple[str, ...] | None = None, known: tuple[ArrayLike, ArrayLike] | None = None,
                  correlation_times: float = 10.0) -> LoadIdentification:
    """Weighted batch LS of (M3) over the whole record, its excitation and a consistent estimate.

    Args:
        times, R, omega, v, wrench, gravity, lam, bias: see :func:`filtered_regression`.
        bias_names: the bias parameters' names (default ``bias_fx`` … or ``bias_0`` …).
        known: see :func:`filtered_regression`.
        correlation_times: the HAC covariance's lag window in filter time constants 1/λ.

    Raises:
        ValueError: fewer samples than parameters, or non-finite entries.
    """
    t = np.asarray(times, float)
    for name, a in (("times", t), ("R", R), ("omega", omega), ("v", v), ("wrench", wrench), ("gravity", gravity)):
        if not np.all(np.isfinite(np.asarray(a, float))):
            raise ValueError(f"{name} contains NaN or infinite entries")
    W, y = filtered_regression(t, R, omega, v, wrench, gravity, lam, bias=bias, known=known)
    p = W.shape[2]
    if t.size * 6 < 2 * p:
        raise ValueError(f"{t.size} samples are too few to estimate {p} parameters")
    q = p - LOAD_PARAMETER_COUNT
    if bias_names is None:
        bias_names = tuple(f"bias_{a}" for a in AXIS_NAMES) if q == 6 else tuple(f"bias_{j}" for j in range(q))
    if len(bias_names) != q:
        raise ValueError(f"{len(bias_names)} bias names for {q} bias parameters")
    names = LOAD_PARAMETER_NAMES + tuple(bias_names)
    has_bias = q > 0
    w = np.ones(6)
    for _ in range(3):  # unweighted, then weighted by the residual spread per axis, twice
        Aw = W * np.sqrt(w)[None, :, None]
        yw = y * np.sqrt(w)[None, :]
        A2 = Aw.reshape(-1, p)
        scale = np.linalg.norm(A2, axis=0)
        scale[scale == 0] = 1.0
        U, sv, Vt = np.linalg.svd(A2 / scale, full_matrices=False)
        keep = sv > RANK_TOLERANCE * sv[0] if sv[0] > 0 else np.zeros(sv.size, bool)
        z = (U[:, keep].T @ yw.reshape(-1)) / sv[keep]
        theta = (Vt[keep].T @ z) / scale
        res = y - np.einsum("nap,p->na", W, theta)
        spread = np.sqrt(np.mean(res ** 2, axis=0))
        # An exact record leaves round-off (1e-65 N seen): no axis is weighted more than 1e12 x
        # another, nor below 1e-12 of the wrench's rms.
        floor = max(1e-6 * float(spread.max()), 1e-12 * float(np.sqrt(np.mean(y ** 2))), 1e-300)
        spread = np.maximum(spread, floor)
        w = 1.0 / spread ** 2
    # The scaled SVD of the final weighted fit (the loop's last one) gives B's inverse.
    Binv_scaled = np.zeros((p, p))
    Binv_scaled[:] = (Vt[keep].T / sv[keep] ** 2) @ Vt[keep]
    Binv = Binv_scaled / np.outer(scale, scale)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    lags = int(math.ceil(correlation_times / (lam * dt)))
    cov = _hac_covariance(W, res, w, Binv, lags)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    for d in Vt[~keep]:  # directions with no information (unit vectors, scaled coordinates): infinite errors
        se[np.abs(d) > 1e-6] = math.inf
    B = (A2.T @ A2)  # the information matrix WᵀΛW
    P_ls = theta[:LOAD_PARAMETER_COUNT]
    n7 = LOAD_PARAMETER_COUNT
    if has_bias:  # the P_o block's information with the bias marginalised (Schur complement)
        B_o = B[:n7, :n7] - B[:n7, n7:] @ np.linalg.pinv(B[n7:, n7:], rcond=RANK_TOLERANCE, hermitian=True) \
            @ B[n7:, :n7]
        B_o = 0.5 * (B_o + B_o.T)
    else:
        B_o = B
    estimate = project_consistent(P_ls, B_o)
    theta_c = theta.copy()
    theta_c[:n7] = estimate
    if has_bias and not np.array_equal(estimate, P_ls):  # the bias refitted with the projected P_o
        cross = B[n7:, :n7] @ (estimate - P_ls)
        theta_c[n7:] = theta[n7:] - np.linalg.lstsq(B[n7:, n7:], cross, rcond=None)[0]
    residuals = y - np.einsum("nap,p->na", W, theta_c)
    # The excitation of P_o (with any bias marginalised): B_o with P_o's columns scaled to unit
    # norm is the Gram matrix of the (projected) scaled regressor; its singular values are √eig.
    s_o = scale[:n7]
    eig, vec = np.linalg.eigh(B_o / np.outer(s_o, s_o))
    sv_o = np.sqrt(np.maximum(eig[::-1], 0.0))
    vec_o = vec[:, ::-1].T
    for k in np.flatnonzero(sv_o <= NORMAL_RANK_TOLERANCE * max(float(sv_o[0]), 1e-300)):
        # a direction of P_o the record (with the bias) does not determine (scaled coordinates)
        se[:n7][np.abs(vec_o[k]) > 1e-6] = math.inf
    weak_all = weak_combinations(Vt, sv, scale, names)
    return LoadIdentification(
        estimate=estimate, least_squares=P_ls, projected=not np.array_equal(estimate, P_ls),
        standard_errors=se[:n7], covariance=cov[:n7, :n7], bias=theta_c[n7:] if has_bias else None,
        bias_standard_errors=se[n7:] if has_bias else None, noise_std=spread, residuals=residuals, filtered_wrench=y,
        condition_number=float(sv_o[0] / sv_o[-1]) if sv_o[-1] > RANK_TOLERANCE * sv_o[0] else math.inf,
        singular_values=sv_o / sv_o[0] if sv_o[0] > 0 else sv_o,
        weak=weak_combinations(vec_o, sv_o, s_o, LOAD_PARAMETER_NAMES),
        bias_unidentified=[w for w in weak_all if not _involves_load(w)], names=names)


def _involves_load(w: dict[str, object]) -> bool:
    """True if a weak direction has a P_o component ≥ 0.2 of its largest."""
    d = np.abs(np.asarray(w["direction"], float))
    return bool(d[:LOAD_PARAMETER_COUNT].max() >= 0.2 * d.max())


def growing_estimates(times: ArrayLike, R: ArrayLike, omega: ArrayLike, v: ArrayLike, wrench: ArrayLike,
                      gravity: ArrayLike, lam: float, noise_std: ArrayLike, at: ArrayLike, *,
                      bias: bool | ArrayLike = False, known: tuple[ArrayLike, ArrayLike] | None = None
                      ) -> tuple[FloatArray, FloatArray]:
    """The batch estimate of the record up to each time of ``at``: what the same weighted LS
    (axis weights 1/``noise_std``², e.g. :attr:`LoadIdentification.noise_std`) knew by then,
    projected onto the consistent set (:func:`project_consistent`). The filter runs forward, so
    the rows up to t are exactly the record up to t; the normal equations are cumulated once,
    block by block (``at`` ascending).

    Returns:
        (K, 7) the consistent estimates and (K, 7) the LS ones (NaN before the record
        determines every parameter, i.e. while its information matrix is singular).
    """
    t = np.asarray(times, float)
    W, y = filtered_regression(t, R, omega, v, wrench, gravity, lam, bias=bias, known=known)
    wgt = 1.0 / np.maximum(np.asarray(noise_std, float), 1e-300) ** 2
    idx = np.searchsorted(t, np.asarray(at, float), side="right") - 1
    if np.any(np.diff(idx) < 0):
        raise ValueError("the times of 'at' must not decrease")
    n7, p = LOAD_PARAMETER_COUNT, W.shape[2]
    ls = np.full((idx.size, n7), np.nan)
    out = np.full((idx.size, n7), np.nan)
    B, rhs, done = np.zeros((p, p)), np.zeros(p), 0  # the normal equations of the rows [0, done)
    for j, i in enumerate(idx):
        if i < 0:
            continue
        Wb, yb = W[done:i + 1], y[done:i + 1]
        B = B + np.einsum("nap,a,naq->pq", Wb, wgt, Wb)
        rhs = rhs + np.einsum("nap,a,na->p", Wb, wgt, yb)
        done = i + 1
        d = np.sqrt(np.maximum(np.diag(B), 0.0))
        if np.any(d == 0):
            continue
        Bs = B / np.outer(d, d)
        eig = np.linalg.eigvalsh(Bs)
        if eig[0] <= 1e-10 * eig[-1]:
            continue
        theta = np.linalg.solve(Bs, rhs / d) / d
        ls[j] = theta[:n7]
        B_o = B[:n7, :n7] - B[:n7, n7:] @ np.linalg.solve(B[n7:, n7:], B[n7:, :n7]) if B.shape[0] > n7 else B
        out[j] = project_consistent(theta[:n7], B_o)
    return out, ls
