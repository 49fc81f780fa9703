"""Tests of the load model (eqs. (5)-(8)), property P3 and the load regressor (18)."""

import numpy as np
import pytest

from coop_drake.dynamics.load_regressor import (
    load_dynamics,
    load_inertia_from_parameters,
    load_matrices,
    load_parameters,
    load_regressor,
)

GRAVITY = np.array([0.0, 0.0, -9.81])


def _skew(x):
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def _expm_so3(w):
    th = np.linalg.norm(w)
    K = _skew(w / th)
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def _random_load(rng):
    m = rng.uniform(0.5, 10.0)
    A = rng.normal(size=(3, 3))
    Q, _ = np.linalg.qr(A)
    I_B = Q @ np.diag(rng.uniform(0.01, 1.0, size=3)) @ Q.T
    I_B = 0.5 * (I_B + I_B.T)
    R = _expm_so3(rng.normal(size=3))
    return m, I_B, R


def test_regressor_matches_direct_newton_euler():
    rng = np.random.default_rng(20)
    for _ in range(50):
        m, I_B, R = _random_load(rng)
        P_o = load_parameters(m, I_B)
        w = rng.normal(size=3)
        v_o, a_o = rng.normal(size=(2, 6))
        Y = load_regressor(R, w, v_o, a_o, GRAVITY)
        ref = load_dynamics(R, w, v_o, a_o, P_o, GRAVITY)
        np.testing.assert_allclose(Y @ P_o, ref, atol=1e-12 * np.abs(ref).max())
        # Along the true motion (v_o = xdot), (7) reduces to Newton-Euler (5), (6).
        xdot = np.r_[rng.normal(size=3), w]
        I_W = R @ I_B @ R.T
        ne = np.r_[m * (a_o[:3] - GRAVITY), I_W @ a_o[3:] + np.cross(w, I_W @ w)]
        np.testing.assert_allclose(load_regressor(R, w, xdot, a_o, GRAVITY) @ P_o, ne,
                                   atol=1e-12 * np.abs(ne).max())


def test_N_omega_and_skew_property():
    rng = np.random.default_rng(21)
    h = 1e-6
    for _ in range(50):
        m, I_B, R = _random_load(rng)
        P_o = load_parameters(m, I_B)
        w = rng.normal(size=3)
        M, N, G = load_matrices(R, w, P_o, GRAVITY)
        I_W = R @ I_B @ R.T
        np.testing.assert_allclose(N[3:, 3:] @ w, np.cross(w, I_W @ w), atol=1e-13)
        assert np.all(N[:3] == 0) and np.all(N[:, :3] == 0)
        np.testing.assert_allclose(G, np.r_[-m * GRAVITY, 0, 0, 0], atol=1e-14)
        # Mdot from R(t) = exp([w] t) R (world-frame angular velocity w).
        Mp = load_matrices(_expm_so3(h * w) @ R, w, P_o, GRAVITY)[0]
        Mm = load_matrices(_expm_so3(-h * w) @ R, w, P_o, GRAVITY)[0]
        Mdot = (Mp - Mm) / (2 * h)
        S = Mdot - 2 * N
        assert np.abs(S + S.T).max() <= 1e-7 * max(1.0, np.abs(Mdot).max())  # P3
        assert np.abs(S).max() > 1e-4


def test_parameter_roundtrip_and_bad_inputs():
    rng = np.random.default_rng(22)
    m, I_B, R = _random_load(rng)
    P_o = load_parameters(m, I_B)
    m2, I2 = load_inertia_from_parameters(P_o)
    assert m2 == m
    np.testing.assert_allclose(I2, I_B, atol=1e-15)
    z3, z6 = np.zeros(3), np.zeros(6)
    with pytest.raises(ValueError, match="v_o must be a vector of size 6"):
        load_regressor(R, z3, np.zeros(5), z6)
    with pytest.raises(ValueError, match="omega contains NaN"):
        load_regressor(R, np.array([0, np.nan, 0]), z6, z6)
    with pytest.raises(ValueError, match="not a rotation"):
        load_regressor(2 * R, z3, z6, z6)
    with pytest.raises(ValueError, match="P_o must be a vector of size 7"):
        load_dynamics(R, z3, z6, z6, np.zeros(6))
    with pytest.raises(ValueError, match="mass must be positive"):
        load_parameters(0.0, I_B)
    with pytest.raises(ValueError, match="symmetric"):
        load_parameters(1.0, np.triu(np.ones((3, 3))))


def test_fast_regressor_equals_matrix_reference():
    from coop_drake.dynamics.load_regressor import load_regressor_reference

    rng = np.random.default_rng(23)
    for _ in range(200):
        _, _, R = _random_load(rng)
        w, g = rng.normal(size=(2, 3))
        v_o, a_o = rng.normal(size=(2, 6)) * rng.uniform(0.1, 10.0)
        for grav in (GRAVITY, g):
            Y = load_regressor(R, w, v_o, a_o, grav)
            ref = load_regressor_reference(R, w, v_o, a_o, grav)
            assert Y.shape == (6, 7) and Y.dtype == np.float64
            np.testing.assert_allclose(Y, ref, atol=1e-13 * max(1.0, np.abs(ref).max()))
        # default gravity and list inputs
        np.testing.assert_allclose(load_regressor(R.tolist(), list(w), list(v_o), list(a_o)),
                                   load_regressor_reference(R, w, v_o, a_o), atol=1e-12)
    # results are fresh arrays
    assert load_regressor(R, w, v_o, a_o) is not load_regressor(R, w, v_o, a_o)


def test_fast_regressor_errors():
    R = np.eye(3)
    z3, z6 = np.zeros(3), np.zeros(6)
    with pytest.raises(ValueError, match="R must be a 3x3"):
        load_regressor(np.eye(4), z3, z6, z6)
    with pytest.raises(ValueError, match="R contains NaN"):
        load_regressor(np.full((3, 3), np.inf), z3, z6, z6)
    with pytest.raises(ValueError, match="not a rotation"):
        load_regressor(-R, z3, z6, z6)  # det -1
    with pytest.raises(ValueError, match="not a rotation"):
        load_regressor(np.full((3, 3), 1e200), z3, z6, z6)  # finite, overflowing
    with pytest.raises(ValueError, match="a_o contains NaN"):
        load_regressor(R, z3, z6, np.r_[0, 0, 0, 0, np.inf, 0])
    with pytest.raises(ValueError, match="gravity must be a vector of size 3"):
        load_regressor(R, z3, z6, z6, np.zeros(2))
    with pytest.raises(ValueError, match="gravity contains NaN"):
        load_regressor(R, z3, z6, z6, [0, np.nan, 0])
    big = np.full(6, 1e308)  # finite but the sum overflows: still accepted
    assert np.isfinite(load_regressor(R, z3, z6, big)[:3, 0]).all()
