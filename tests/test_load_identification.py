"""The math of the batch load identification (:mod:`coop_drake.dynamics.load_identification`):
the momentum regressor, the filtered regressor against eq. (18)'s, the consistency
projection, and the weighted LS on an analytic motion with known truth."""

from __future__ import annotations

import numpy as np
import pytest
from identify_logs import BOX, GRAVITY, analytic_motion, exact_wrench

from coop_drake.dynamics.load_change import mass_change
from coop_drake.dynamics.load_identification import (
    filtered_regression,
    first_order_filter,
    growing_estimates,
    identify_load,
    is_consistent,
    momentum_regressor,
    principal_moments,
    project_consistent,
    second_moment,
)
from coop_drake.dynamics.load_regressor import load_regressor

RNG_SEED = 26


def _I_B(P):
    return np.array([[P[1], P[4], P[5]], [P[4], P[2], P[6]], [P[5], P[6], P[3]]])


def test_momentum_regressor_is_the_momentum():
    t = np.linspace(0.0, 3.0, 50)
    m = analytic_motion(t)
    P = np.array([2.0, 0.03, 0.05, 0.06, 0.004, -0.002, 0.001])
    h = np.einsum("nap,p->na", momentum_regressor(m["R"], m["w"], m["v"]), P)
    I_W = m["R"] @ _I_B(P) @ np.transpose(m["R"], (0, 2, 1))
    np.testing.assert_allclose(h[:, :3], P[0] * m["v"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(h[:, 3:], np.einsum("nij,nj->ni", I_W, m["w"]), rtol=0, atol=1e-15)


def test_first_order_filter_is_exact_for_a_ramp():
    # λ/(s+λ) of x = t from 0: y = t − (1 − e^{−λt})/λ, exactly (the first-order hold is exact on a line).
    t = np.sort(np.random.default_rng(RNG_SEED).uniform(0.0, 2.0, 200))
    t[0] = 0.0
    lam = 7.0
    y = first_order_filter(t, t, lam)
    np.testing.assert_allclose(y, t + np.expm1(-lam * t) / lam, rtol=0, atol=1e-14)


@pytest.mark.parametrize("lam", [5.0, 40.0])
def test_filtered_regressor_is_the_filtered_eq18_regressor(lam):
    """W of (M3), built from the measured velocities only, equals H[Y_o(R, ω, ẋ, ẍ)] (eq. 18, with the
    analytic accelerations) on an analytic motion. Both are filtered on the same samples; the
    first-order hold's error is O(Δt²): at Δt = 1 ms the largest difference measured is
    2.6e-5 (λ = 5) and 2.3e-5 (λ = 40) of the largest entry, at Δt = 0.5 ms a quarter of that."""
    dt = 1e-3
    t = np.arange(0.0, 2.0 + dt / 2, dt)
    m = analytic_motion(t)
    W, _ = filtered_regression(t, m["R"], m["w"], m["v"], np.zeros((t.size, 6)), GRAVITY, lam)
    Y = np.stack([load_regressor(m["R"][n], m["w"][n], np.r_[m["v"][n], m["w"][n]], np.r_[m["a"][n], m["alpha"][n]],
                                 GRAVITY) for n in range(t.size)])
    HY = first_order_filter(t, Y, lam)
    err = np.abs(W - HY).max() / np.abs(HY).max()
    assert err < 5e-5, err
    half = np.arange(0.0, 2.0 + dt / 4, dt / 2)
    m2 = analytic_motion(half)
    W2, _ = filtered_regression(half, m2["R"], m2["w"], m2["v"], np.zeros((half.size, 6)), GRAVITY, lam)
    Y2 = np.stack([load_regressor(m2["R"][n], m2["w"][n], np.r_[m2["v"][n], m2["w"][n]],
                                  np.r_[m2["a"][n], m2["alpha"][n]], GRAVITY) for n in range(half.size)])
    err2 = np.abs(W2 - first_order_filter(half, Y2, lam)).max() / np.abs(HY).max()
    assert err2 < 0.35 * err, (err, err2)  # second order in Δt (a quarter, with round-off)


def test_projection_keeps_a_consistent_estimate_unchanged():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        I_B = Q @ np.diag(rng.uniform(0.01, 0.1, 3)) @ Q.T
        # keep the triangle inequalities: principal moments from a solid's second moments
        S = Q @ np.diag(rng.uniform(0.001, 0.05, 3)) @ Q.T
        I_B = np.trace(S) * np.eye(3) - S
        P = np.array([rng.uniform(0.5, 10), I_B[0, 0], I_B[1, 1], I_B[2, 2], I_B[0, 1], I_B[0, 2], I_B[1, 2]])
        assert is_consistent(P)
        A = rng.normal(size=(7, 7))
        out = project_consistent(P, A @ A.T + np.eye(7))
        assert np.array_equal(out, P)


def test_projection_of_an_inconsistent_estimate_is_the_nearest_consistent_point():
    """The projected point is consistent and no consistent point sampled around it is nearer in
    the metric B (it is the constrained weighted LS estimate)."""
    rng = np.random.default_rng(RNG_SEED + 1)
    A = rng.normal(size=(7, 7))
    B = A @ A.T + 0.1 * np.eye(7)
    P_hat = np.array([5.0, 0.01, 0.05, 0.07, 0.0, 0.0, 0.0])  # Ixx + Iyy < Izz: no solid has it
    assert not is_consistent(P_hat)
    P = project_consistent(P_hat, B)
    assert is_consistent(P) or np.linalg.eigvalsh(second_moment(P))[0] > -1e-12
    cost = (P - P_hat) @ B @ (P - P_hat)
    assert cost > 0
    worse = 0
    for _ in range(2000):
        Q = P + rng.normal(scale=2e-3, size=7) * np.r_[1.0, np.full(6, 0.01)]
        if is_consistent(Q):
            worse += (Q - P_hat) @ B @ (Q - P_hat) >= cost * (1 - 1e-9)
        else:
            worse += 1
    assert worse == 2000
    # a negative mass is projected to a small positive one, the rest as close as possible
    P_neg = np.array([-1.0, 0.03, 0.05, 0.06, 0.0, 0.0, 0.0])
    out = project_consistent(P_neg, np.eye(7))
    assert out[0] > 0 and out[0] < 1e-3
    np.testing.assert_allclose(out[1:], P_neg[1:], atol=1e-6)


def _record(duration=8.0, dt=0.005, noise=(0.0, 0.0), bias=None, seed=RNG_SEED, rotate=True):
    t = np.arange(0.0, duration + dt / 2, dt)
    m = analytic_motion(t, rotate=rotate)
    F = exact_wrench(m, BOX)
    rng = np.random.default_rng(seed)
    F = F + np.r_[[noise[0]] * 3, [noise[1]] * 3] * rng.normal(size=F.shape)
    if bias is not None:
        F = F + np.asarray(bias)
    return t, m, F


def test_exact_record_gives_the_true_parameters():
    t, m, F = _record()
    r = identify_load(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0)
    # The first-order hold's error on 5 ms samples: measured 2e-7 (mass), 1.6e-4 (moments).
    assert abs(r.estimate[0] / BOX[0] - 1) < 1e-5
    np.testing.assert_allclose(principal_moments(r.estimate), principal_moments(BOX), rtol=1e-3)
    assert not r.projected and not r.weak and r.condition_number < 10


def test_noisy_record_within_its_standard_errors():
    """White noise of the faults study's level (1 N, 0.1 N·m per component) on F_o: each
    estimate within 4 of its own standard errors of the truth (measured: at most 2.95), and
    the spread over these 8 noise seeds over the mean standard error in (0.5, 2.5) (measured
    0.97–1.92 here; over 100 seeds 1.00–1.24: the HAC errors are up to ~25 % optimistic, and
    an 8-seed spread has a sampling error of ~27 %, whence 2.5)."""
    estimates, ses = [], []
    t, m, F0 = _record()
    for seed in range(8):
        F = F0 + np.r_[[1.0] * 3, [0.1] * 3] * np.random.default_rng(seed).normal(size=F0.shape)
        r = identify_load(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0)
        assert np.all(np.abs(r.least_squares - BOX) < 4 * r.standard_errors), (r.least_squares, r.standard_errors)
        assert is_consistent(r.estimate)
        estimates.append(r.least_squares)
        ses.append(r.standard_errors)
    ratio = np.std(estimates, axis=0, ddof=1) / np.mean(ses, axis=0)
    assert np.all((ratio > 0.5) & (ratio < 2.5)), ratio


def test_bias_is_estimated_and_removed():
    bias = np.array([2.0, 0.0, -2.0, 0.1, 0.0, 0.0])
    t, m, F = _record(bias=bias)
    plain = identify_load(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0)
    r = identify_load(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0, bias=True)
    # −2 N of bias in z reads as −2/9.81 kg = −4.08 % (measured −4.06 %); with the bias
    # estimated: mass 1.1e-5, the bias within 5.6e-4 (measured).
    assert plain.estimate[0] / BOX[0] - 1 < -0.03
    assert abs(r.estimate[0] / BOX[0] - 1) < 1e-4
    np.testing.assert_allclose(r.bias, bias, atol=1e-3)


def test_a_motion_without_rotation_names_the_inertia_not_excited():
    t, m, F = _record(rotate=False)
    r = identify_load(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0)
    assert abs(r.estimate[0] / BOX[0] - 1) < 1e-5  # measured 1.9e-7
    assert np.all(np.isinf(r.standard_errors[1:])) and np.isfinite(r.standard_errors[0])
    named = " ".join(w["combination"] for w in r.weak)
    for name in ("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz"):
        assert name in named
    assert len(r.weak) == 6 and is_consistent(r.estimate)


def test_a_hold_cannot_tell_the_mass_from_a_bias():
    """A load held still: with a bias estimated, the weight and the bias's vertical force are the
    same column (H·1), so the mass is named not excited and its standard error is infinite
    (an exact record: the residual is round-off, which must not be read as information)."""
    t = np.arange(0.0, 4.0, 0.005)
    m = analytic_motion(t, rotate=False, translate=False)
    F = exact_wrench(m, BOX)
    plain = identify_load(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0)
    assert abs(plain.estimate[0] / BOX[0] - 1) < 1e-9 and np.isfinite(plain.standard_errors[0])
    r = identify_load(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0, bias=True)
    assert np.all(np.isinf(r.standard_errors)) and np.all(np.isinf(r.bias_standard_errors[[2]]))
    assert "1.00 m" in [w["combination"] for w in r.weak] and is_consistent(r.estimate)


def test_mass_change_is_found_where_it_happens():
    """+50 % at 6 s on the exact record: split at 6.035 s (the filter's lag), each segment exact
    (measured: 5.00 and 7.50 kg to 5e-6), the growing window within 5 % of 7.5 kg at once."""
    t, m, F = _record(duration=12.0)
    after = t >= 6.0
    F[after] = exact_wrench({k: x[after] for k, x in m.items()}, 1.5 * BOX)
    r = mass_change(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0, reference=7.5)
    assert r.detected and 6.0 <= r.time <= 6.05
    assert abs(r.before.estimate[0] / 5.0 - 1) < 1e-4 and abs(r.after.estimate[0] / 7.5 - 1) < 1e-4
    np.testing.assert_allclose(principal_moments(r.after.estimate), 1.5 * principal_moments(BOX), rtol=2e-3)
    assert r.settle_time < 0.02
    none = mass_change(t, m["R"], m["w"], m["v"], _record(duration=12.0)[2], GRAVITY, 20.0)
    assert not none.detected


def test_growing_estimates_end_at_the_batch_estimate_and_stay_consistent():
    t, m, F = _record()
    F = F + np.r_[[1.0] * 3, [0.1] * 3] * np.random.default_rng(7).normal(size=F.shape)
    r = identify_load(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0)
    at = np.linspace(0.5, t[-1], 8)
    grow, ls = growing_estimates(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0, r.noise_std, at)
    # The same equations, weighted by the last fit's spread (identify_load's last fit used the
    # spread of the fit before it): measured 5e-7 apart.
    np.testing.assert_allclose(ls[-1], r.least_squares, rtol=5e-6)
    np.testing.assert_allclose(grow[-1], r.estimate, rtol=5e-6)
    assert all(is_consistent(g) for g in grow if np.all(np.isfinite(g)))
    assert np.all(np.isfinite(grow[1:]))


def test_bad_record_is_refused():
    t, m, F = _record(duration=0.5)
    F[3, 2] = np.nan
    with pytest.raises(ValueError, match="wrench contains NaN"):
        identify_load(t, m["R"], m["w"], m["v"], F, GRAVITY, 20.0)
    with pytest.raises(ValueError, match="lambda"):
        first_order_filter(t, t, -1.0)
