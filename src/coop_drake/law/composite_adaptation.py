"""Composite adaptation of the load's parameters (issue 26) — NOT in the paper, off by default.

The paper's update law (47), Ṗ̂_o = −Γ_o⁻¹ Y_oᵀ ρ_o w_t, is driven by the tracking error
only: it tracks without identifying. The wrist sensors measure the load's wrench balance
directly (F_o = G F_e, eqs. 9, 13), and with the load's momentum h = Φ(R, ω, v) P_o
(:func:`coop_drake.dynamics.load_identification.momentum_regressor`) the Newton–Euler
equations (5)–(7) are F_o = dh/dt + G_l, G_l = [−m g; 0]. Both sides through the filter
H(s) = λ/(s + λ) give the linear regression (docs/identification.md, (M3))::

    F_f = W_f P_o,   W_f = λ (Φ − Φ_f) + [[−(H·1) g, 0], [0, 0]],   F_f = H F_o

with Φ_f = H Φ, so no measured velocity is differentiated. Composite adaptation (Slotine
and Li, "Composite adaptive control of robot manipulators", Automatica 25(4), 1989) adds
the prediction error e_p = W_f P̂_o − F_f to (47)::

    Ṗ̂_o = −Γ_o⁻¹ (Y_oᵀ ρ_o w_t + W_fᵀ K_p e_p)                                    (47c)

K_p = diag(κ_f 1₃, κ_η 1₃) ⪰ 0 (:class:`CompositeAdaptation`). With F_f = W_f P_o,
e_p = W_f P̃_o and V of eq. (54) gains V̇ = (59) − e_pᵀ K_p e_p ≤ (59): the proof of
Theorem 1 holds as it is, and the estimate is also driven towards the load's true
parameters whenever W_f is persistently exciting (docs/identification.md, "Composite
adaptation").

The filter states [Φ_f; H·1; F_f] (layout :data:`coop_drake.law.layout.COMPOSITE_FILTER_STATE`)
are part of the controller's continuous state, from 0 (exact when the load starts at
rest, Φ(0) = 0; otherwise the mismatch decays as e^{−λt}), with derivative
λ([Φ; 1; G F_e] − state).

:func:`composite_term_numpy` and :func:`filter_rate_numpy` (numpy only, for
:mod:`coop_drake.law.reference_law`) and :func:`composite_term_kernel`,
:func:`filter_rate_kernel` (numba, for :mod:`coop_drake.law.compiled_law`) are the two
implementations, tested against each other and against the batch regression of
:mod:`coop_drake.dynamics.load_identification`.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from coop_drake.dynamics.load_identification import momentum_regressor
from coop_drake.errors import GainError
from coop_drake.law.layout import (
    COMPOSITE_FILTER_STATE,
    LAYOUT_FINGERPRINTS,
    LOAD_PARAMETER_COUNT,
    MEASUREMENT,
    check_cached_layouts,
)
from coop_drake.numerics.array_types import ArrayLike, FloatArray
from coop_drake.numerics.kernel_types import F1, F2, KernelDecorator, f8, i8

__all__ = ["DEFAULT_FILTER_BANDWIDTH", "FILTER_STATE_SIZE", "CompositeAdaptation", "prediction_regressor_numpy",
           "composite_term_numpy", "filter_rate_numpy", "composite_term_kernel", "filter_rate_kernel",
           "COMPOSITE_KERNEL_SIGNATURES"]

_jit: KernelDecorator = numba.njit(cache=True, nogil=True, error_model="numpy")

#: λ of H(s) = λ/(s + λ) (1/s) unless the scenario says otherwise: the batch identification's
#: default too (a 50 ms time constant).
DEFAULT_FILTER_BANDWIDTH = 20.0
#: The size of the filter state [Φ_f (6 × 7); H·1; F_f (6)].
FILTER_STATE_SIZE = COMPOSITE_FILTER_STATE.size()
#: The largest λh the explicit Euler step h of the filter state may take (1: the state would
#: jump to its input in one step, beyond it overshoot).
MAX_FILTER_STEP = 0.5


@dataclasses.dataclass(frozen=True)
class CompositeAdaptation:
    """The settings of composite adaptation (off by default: the paper's law).

    Attributes:
        filter_bandwidth: λ > 0 of H(s) = λ/(s + λ) (1/s).
        prediction_gain: () — off; or (κ_f, κ_η) ≥ 0, K_p = diag(κ_f 1₃, κ_η 1₃) of (47c):
            κ_f on the force rows (m/(N·s)), κ_η on the torque rows (1/(N·m·s)).
    """

    filter_bandwidth: float = DEFAULT_FILTER_BANDWIDTH
    prediction_gain: tuple[float, ...] = ()

    @property
    def enabled(self) -> bool:
        """True if the prediction-error term and its filter states are on."""
        return len(self.prediction_gain) > 0

    @property
    def weights(self) -> FloatArray:
        """(6,) the diagonal of K_p (zeros when off)."""
        if not self.enabled:
            return np.zeros(6)
        return np.repeat(np.asarray(self.prediction_gain, float), 3)

    @staticmethod
    def build(*, filter_bandwidth: float | None = None, prediction_gain: ArrayLike = (), name: str = "composite",
              integration_step: float | None = None) -> CompositeAdaptation:
        """The validated settings; ``integration_step`` (s, the explicit Euler step of the
        controller's state) bounds λ: λh ≤ :data:`MAX_FILTER_STEP`.

        Raises:
            GainError: naming ``<name>.<field>`` and what is allowed.
        """
        gain = np.asarray(prediction_gain, dtype=float).reshape(-1)
        if gain.size == 0:
            if filter_bandwidth is not None:
                raise GainError(f"{name}.filter_bandwidth is given but {name}.prediction_gain is not: composite "
                                f"adaptation needs prediction_gain [force rows, torque rows] (an empty {name} "
                                "means off)")
            return CompositeAdaptation()
        if gain.size != 2 or not np.all(np.isfinite(gain)) or np.any(gain < 0.0):
            raise GainError(f"{name}.prediction_gain must be 2 finite values >= 0 [force rows m/(N·s), torque rows "
                            f"1/(N·m·s)], got {np.asarray(prediction_gain).tolist()}")
        lam = DEFAULT_FILTER_BANDWIDTH if filter_bandwidth is None else filter_bandwidth
        if isinstance(lam, bool) or not isinstance(lam, (int, float)) or not (math.isfinite(lam) and lam > 0):
            raise GainError(f"{name}.filter_bandwidth must be a finite number > 0 (1/s), got {lam!r}")
        if integration_step is not None and lam * integration_step > MAX_FILTER_STEP:
            raise GainError(f"{name}.filter_bandwidth {lam:g} 1/s is too fast for the integration step "
                            f"{integration_step:g} s: λh must be <= {MAX_FILTER_STEP:g} (the filter state is "
                            "integrated by explicit Euler)")
        return CompositeAdaptation(filter_bandwidth=float(lam), prediction_gain=tuple(float(g) for g in gain))


# --------------------------------------------------------------------------------------
# numpy (the reference law's path: numpy only)
# --------------------------------------------------------------------------------------


def prediction_regressor_numpy(R: FloatArray, xdot: FloatArray, state: FloatArray, lam: float,
                               gravity: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(W_f (6, 7), F_f (6,)) of (M3) at the load pose R, twist xdot = [v; ω] and filter state."""
    f = COMPOSITE_FILTER_STATE.slices()
    z = np.asarray(state, float)
    Phi = momentum_regressor(R[None], xdot[None, 3:], xdot[None, :3])[0]  # (M2)
    W: FloatArray = lam * (Phi - z[f["Phi_f"]].reshape(Phi.shape))  # H[dΦ/dt]
    W[:3, 0] -= z[f["unit_f"]][0] * np.asarray(gravity, float)  # H[−g] m (M1)
    return W, z[f["F_f"]].copy()


def composite_term_numpy(settings: CompositeAdaptation, adaptation_o: FloatArray, R: FloatArray, xdot: FloatArray,
                         state: FloatArray, P_o: FloatArray, gravity: FloatArray) -> FloatArray:
    """−Γ_o⁻¹ W_fᵀ K_p (W_f P̂_o − F_f), the term (47c) adds to (47) (7,)."""
    W, F_f = prediction_regressor_numpy(R, xdot, state, settings.filter_bandwidth, gravity)
    e_p = W @ P_o - F_f
    out: FloatArray = -(adaptation_o @ (W.T @ (settings.weights * e_p)))
    return out


def filter_rate_numpy(lam: float, R: FloatArray, xdot: FloatArray, G: FloatArray, F_e: FloatArray,
                      state: FloatArray) -> FloatArray:
    """d/dt [Φ_f; H·1; F_f] = λ([Φ; 1; G F_e] − state) (the layout's size)."""
    Phi = momentum_regressor(R[None], xdot[None, 3:], xdot[None, :3])[0]
    target = np.concatenate((Phi.reshape(-1), [1.0], G @ F_e))
    out: FloatArray = lam * (target - np.asarray(state, float))
    return out


# --------------------------------------------------------------------------------------
# numba (the compiled law's path)
# --------------------------------------------------------------------------------------

_measurement_views = MEASUREMENT.numba_views
_filter_views = COMPOSITE_FILTER_STATE.numba_views


@_jit
def _cached_layout_fingerprints() -> tuple[int, int, int]:
    """The layouts this module's kernels were compiled with (see check_cached_layouts)."""
    return LAYOUT_FINGERPRINTS


check_cached_layouts(_cached_layout_fingerprints, __file__)


@_jit
def _momentum_regressor_kernel(R: FloatArray, xdot: FloatArray) -> FloatArray:
    """Φ (6, 7) of (M2): [[v, 0], [0, R L(Rᵀω)]] with I_B x = L(x) [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]."""
    Phi = np.zeros((6, LOAD_PARAMETER_COUNT))
    for i in range(3):
        Phi[i, 0] = xdot[i]
    x = np.zeros(3)  # Rᵀ ω
    for i in range(3):
        x[i] = R[0, i] * xdot[3] + R[1, i] * xdot[4] + R[2, i] * xdot[5]
    L = np.zeros((3, 6))
    L[0, 0], L[0, 3], L[0, 4] = x[0], x[1], x[2]
    L[1, 1], L[1, 3], L[1, 5] = x[1], x[0], x[2]
    L[2, 2], L[2, 4], L[2, 5] = x[2], x[0], x[1]
    for i in range(3):
        for c in range(6):
            Phi[3 + i, 1 + c] = R[i, 0] * L[0, c] + R[i, 1] * L[1, c] + R[i, 2] * L[2, c]
    return Phi


@_jit
def composite_term_kernel(meas: FloatArray, k: int, m: int, B: int, state: FloatArray, P_o: FloatArray, lam: float,
                          gravity: FloatArray, weights: FloatArray, adaptation_diag: FloatArray,
                          adaptation_T: FloatArray, P_o_dot: FloatArray) -> None:
    """P_o_dot += −Γ_o⁻¹ W_fᵀ K_p (W_f P̂_o − F_f) (47c), from the measurement buffer (layout
    MEASUREMENT: arm 1's load pose and the twist) and the filter state; Γ_o⁻¹ as its
    diagonal or, when that is empty, its transpose (see law_kernels._gain_times)."""
    views = _measurement_views(meas, k, m, B)
    R, xdot = views.R_load_arms[0], views.xdot
    f = _filter_views(state)
    Phi = _momentum_regressor_kernel(R, xdot)
    W = np.empty((6, LOAD_PARAMETER_COUNT))
    for a in range(6):
        for c in range(LOAD_PARAMETER_COUNT):
            W[a, c] = lam * (Phi[a, c] - f.Phi_f[a, c])
    for a in range(3):
        W[a, 0] -= f.unit_f[0] * gravity[a]
    e = np.empty(6)
    for a in range(6):
        x = 0.0
        for c in range(LOAD_PARAMETER_COUNT):
            x += W[a, c] * P_o[c]
        e[a] = weights[a] * (x - f.F_f[a])
    y = np.zeros(LOAD_PARAMETER_COUNT)  # W_fᵀ K_p e_p
    for c in range(LOAD_PARAMETER_COUNT):
        for a in range(6):
            y[c] += W[a, c] * e[a]
    if adaptation_diag.shape[0] > 0:
        for c in range(LOAD_PARAMETER_COUNT):
            P_o_dot[c] -= adaptation_diag[c] * y[c]
        return
    for c in range(LOAD_PARAMETER_COUNT):
        for a in range(LOAD_PARAMETER_COUNT):
            P_o_dot[a] -= adaptation_T[c, a] * y[c]


@_jit
def filter_rate_kernel(meas: FloatArray, k: int, m: int, B: int, F_e: FloatArray, state: FloatArray, lam: float,
                       out: FloatArray) -> None:
    """out = λ([Φ; 1; G F_e] − state) (see :func:`filter_rate_numpy`)."""
    views = _measurement_views(meas, k, m, B)
    Phi = _momentum_regressor_kernel(views.R_load_arms[0], views.xdot)
    G = views.G
    j = 0
    for a in range(6):
        for c in range(LOAD_PARAMETER_COUNT):
            out[j] = lam * (Phi[a, c] - state[j])
            j += 1
    out[j] = lam * (1.0 - state[j])
    j += 1
    for a in range(6):
        x = 0.0
        for c in range(G.shape[1]):
            x += G[a, c] * F_e[c]
        out[j + a] = lam * (x - state[j + a])


#: Kernel name → (dispatcher, numba signature): the argument types CompiledControlLaw passes
#: (compiled with the law's kernels at import, :data:`coop_drake.law.compiled_law.KERNEL_SIGNATURES`,
#: so that a control loop's first cycle does not compile them).
COMPOSITE_KERNEL_SIGNATURES = {
    "composite_term_kernel": (composite_term_kernel, (F1, i8, i8, i8, F1, F1, f8, F1, F1, F1, F2, F1)),
    "filter_rate_kernel": (filter_rate_kernel, (F1, i8, i8, i8, F1, F1, f8, F1)),
}
