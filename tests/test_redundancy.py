import numpy as np
import pytest

from coop_drake.dynamics.redundancy import (
    check_jacobian,
    jacobian_condition,
    manipulability,
    null_space_term_and_rate,
    nullspace_basis,
    nullspace_projector,
    nullspace_projector_dot,
    pinv_damped,
    pinv_damped_dot,
    pinv_right,
    pinv_right_dot,
    reference_joint_velocity,
    reference_joint_velocity_and_rate,
    reference_joint_velocity_dot,
    singularity_robust_pinv_and_dot,
)
from coop_drake.dynamics.redundancy_cost import quadratic_cost, quadratic_cost_gradient

RANDOM_SEED = 2  # each test draws from its own stream of it (conftest._own_random_stream)
rng = np.random.default_rng(RANDOM_SEED)
N = 7


def J_of_t(t, J0, J1, J2):
    return J0 + t * J1 + t * t * J2, J1 + 2 * t * J2


def random_J(n=N, k=None):
    shape = (6, n) if k is None else (k, 6, n)
    return rng.normal(size=shape), 0.3 * rng.normal(size=shape), 0.2 * rng.normal(size=shape)


def fd(f, t, h=1e-6):
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("n", [6, 7, 9])
def test_static_identities(n):
    J = random_J(n)[0]
    Jp = pinv_right(J, validate=True)
    P = nullspace_projector(J)
    Nb = nullspace_basis(J)
    r = n - 6
    assert Nb.shape == (n, r)
    np.testing.assert_allclose(J @ Jp, np.eye(6), atol=1e-12)
    np.testing.assert_allclose(Jp, np.linalg.pinv(J), atol=1e-12)
    np.testing.assert_allclose(J @ P, 0, atol=1e-12)  # eq. (22)
    np.testing.assert_allclose(J @ Nb, 0, atol=1e-12)  # eq. (23)
    np.testing.assert_allclose(Nb.T @ Jp, 0, atol=1e-12)  # eq. (23)
    np.testing.assert_allclose(Nb.T @ Nb, np.eye(r), atol=1e-12)  # eq. (24)
    np.testing.assert_allclose(Nb @ Nb.T, P, atol=1e-12)  # eq. (24)
    np.testing.assert_allclose(Nb.T @ P, Nb.T, atol=1e-12)  # eq. (24)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    # eq. (26): [J; N^T]^{-1} = [J^+ N]
    np.testing.assert_allclose(np.linalg.inv(np.vstack([J, Nb.T])), np.hstack([Jp, Nb]),
                               atol=1e-10)


def test_derivatives_vs_finite_differences():
    J0, J1, J2 = random_J()
    for t in [0.0, 0.4]:
        J, Jd = J_of_t(t, J0, J1, J2)
        np.testing.assert_allclose(pinv_right_dot(J, Jd, validate=True),
                                   fd(lambda s: pinv_right(J_of_t(s, J0, J1, J2)[0]), t),
                                   atol=1e-7)
        np.testing.assert_allclose(
            nullspace_projector_dot(J, Jd),
            fd(lambda s: nullspace_projector(J_of_t(s, J0, J1, J2)[0]), t), atol=1e-7)
        for lam in [0.0, 0.3]:
            np.testing.assert_allclose(
                pinv_damped_dot(J, Jd, lam, validate=True),
                fd(lambda s: pinv_damped(J_of_t(s, J0, J1, J2)[0], lam), t), atol=1e-7)  # noqa: B023 (called now)


def test_damped():
    J = random_J()[0]
    np.testing.assert_allclose(pinv_damped(J, 0.0, validate=True), pinv_right(J), atol=1e-12)
    Js = J.copy()
    Js[5] = Js[4]  # singular
    Jl = pinv_damped(Js, 0.1, validate=True)
    assert np.all(np.isfinite(Jl))
    np.testing.assert_allclose(Jl, Js.T @ np.linalg.inv(Js @ Js.T + 0.01 * np.eye(6)), atol=1e-10)
    with pytest.raises(ValueError, match="lam"):
        pinv_damped(J, -1.0, validate=True)
    with pytest.raises(ValueError, match="full row rank"):
        pinv_damped(Js, 0.0, validate=True)


def test_conditioning_measures():
    J = random_J()[0]
    np.testing.assert_allclose(manipulability(J), np.sqrt(np.linalg.det(J @ J.T)))
    np.testing.assert_allclose(jacobian_condition(J), np.linalg.cond(J), rtol=1e-8)
    Js = J.copy()
    Js[5] = 0
    assert manipulability(Js) == 0
    assert jacobian_condition(Js) > 1e7
    assert jacobian_condition(np.stack([J, J])).shape == (2,)


def test_batched_equals_unbatched_and_padding():
    k = 3
    J0, J1, J2 = random_J(n=9, k=k)
    n_joints = np.array([7, 9, 8])
    for i in range(k):  # zero-pad columns beyond n_joints[i]
        for M in (J0, J1, J2):
            M[i, :, n_joints[i]:] = 0
    J, Jd = J_of_t(0.3, J0, J1, J2)
    Jp = pinv_right(J, validate=True)
    Jpd = pinv_right_dot(J, Jd)
    P = nullspace_projector(J, n_joints=n_joints)
    Pd = nullspace_projector_dot(J, Jd)
    Nb = nullspace_basis(J, n_joints=n_joints)
    assert Nb.shape == (k, 9, 3)
    for i in range(k):
        ni = n_joints[i]
        Ji, Jdi = J[i, :, :ni], Jd[i, :, :ni]
        np.testing.assert_allclose(Jp[i, :ni], pinv_right(Ji), atol=1e-12)
        np.testing.assert_array_equal(Jp[i, ni:], 0)  # padded -> zero rows
        np.testing.assert_array_equal(Jpd[i, ni:], 0)
        np.testing.assert_allclose(Jpd[i, :ni], pinv_right_dot(Ji, Jdi), atol=1e-12)
        np.testing.assert_allclose(P[i, :ni, :ni], nullspace_projector(Ji), atol=1e-12)
        np.testing.assert_array_equal(P[i, ni:], 0)
        np.testing.assert_array_equal(P[i, :, ni:], 0)
        np.testing.assert_allclose(Pd[i, :ni, :ni], nullspace_projector_dot(Ji, Jdi), atol=1e-12)
        np.testing.assert_array_equal(Pd[i, ni:], 0)
        Ni = Nb[i]
        np.testing.assert_allclose(Ni @ Ni.T, P[i], atol=1e-12)
        NtN = Ni.T @ Ni
        np.testing.assert_allclose(np.sort(np.diag(NtN)), np.sort([1.0] * (ni - 6) + [0.0] * (9 - ni)),
                                   atol=1e-12)
        np.testing.assert_allclose(J[i] @ Ni, 0, atol=1e-12)
        np.testing.assert_allclose(Ni[ni:], 0, atol=1e-12)
    # fused reference velocity: padded entries of grad H are ignored
    v_o, v_od = rng.normal(size=(2, 6))
    g, gd = rng.normal(size=(2, k, 9))
    vr, vrd, _, _ = reference_joint_velocity_and_rate(J, Jd, v_o, v_od, -0.5, g, gd,
                                                      n_joints=n_joints)
    for i in range(k):
        ni = n_joints[i]
        vri, vrdi, _, _ = reference_joint_velocity_and_rate(J[i, :, :ni], Jd[i, :, :ni], v_o, v_od,
                                                            -0.5, g[i, :ni], gd[i, :ni])
        np.testing.assert_allclose(vr[i, :ni], vri, atol=1e-12)
        np.testing.assert_allclose(vrd[i, :ni], vrdi, atol=1e-12)
        np.testing.assert_array_equal(vr[i, ni:], 0)
        np.testing.assert_array_equal(vrd[i, ni:], 0)


def test_quadratic_cost():
    q, q_c = rng.normal(size=(2, N))
    A = rng.normal(size=(N, N))
    M_h = A @ A.T + np.eye(N)
    g = quadratic_cost_gradient(q, q_c, M_h)
    h = 1e-6
    num = np.array([(quadratic_cost(q + h * e, q_c, M_h) - quadratic_cost(q - h * e, q_c, M_h))
                    / (2 * h) for e in np.eye(N)])
    np.testing.assert_allclose(g, num, atol=1e-6)
    Q = rng.normal(size=(2, N))
    np.testing.assert_allclose(quadratic_cost(Q, q_c, M_h)[1], quadratic_cost(Q[1], q_c, M_h))


def test_reference_velocity_and_exact_rate():
    J0, J1, J2 = random_J()
    q0, dq, ddq = rng.normal(size=(3, N))
    q_c = rng.normal(size=N)
    A = rng.normal(size=(N, N))
    M_h = A @ A.T
    mu = -0.7
    vo0, vo1 = rng.normal(size=(2, 6))

    def state(t):
        J, Jd = J_of_t(t, J0, J1, J2)
        q = q0 + t * dq + 0.5 * t * t * ddq
        qd = dq + t * ddq
        v_o = vo0 + np.sin(t) * vo1
        v_od = np.cos(t) * vo1
        return J, Jd, q, qd, v_o, v_od

    def v_r(t):
        J, _, q, _, v_o, _ = state(t)
        return reference_joint_velocity(J, None, None, v_o, mu,
                                        quadratic_cost_gradient(q, q_c, M_h))

    t = 0.35
    J, Jd, q, qd, v_o, v_od = state(t)
    g = quadratic_cost_gradient(q, q_c, M_h)
    vr, vrd, Jp, Jpd = reference_joint_velocity_and_rate(J, Jd, v_o, v_od, mu, g, M_h @ qd,
                                                         validate=True)
    P = nullspace_projector(J)
    np.testing.assert_allclose(Jp, pinv_right(J), atol=1e-12)
    np.testing.assert_allclose(Jpd, pinv_right_dot(J, Jd), atol=1e-12)
    np.testing.assert_allclose(vr, v_r(t), atol=1e-12)
    np.testing.assert_allclose(J @ vr, v_o, atol=1e-12)  # eq. (35)
    np.testing.assert_allclose(vrd, fd(v_r, t), atol=1e-7)
    vrd2 = reference_joint_velocity_dot(Jp, pinv_right_dot(J, Jd), P, nullspace_projector_dot(J, Jd),
                                        v_o, v_od, mu, g, M_h @ qd)
    np.testing.assert_allclose(vrd2, vrd, atol=1e-12)


def test_null_space_term_equals_the_projector_formula_and_its_rate():
    """P_J g and d/dt(P_J g) without P_J (eq. 33's null-space term) equal P_J g and
    Ṗ_J g + P_J ġ with P_J, Ṗ_J formed (eq. 22), batched and padded; for any right
    inverse with its derivative (plain and damped); and the rate is the time derivative."""
    k, m = 3, 9
    n_joints = np.array([7, 9, 6])
    J0, J1, J2 = random_J(m, k)
    cols = np.arange(m) < n_joints[:, None]
    J0, J1, J2 = (X * cols[:, None, :] for X in (J0, J1, J2))
    g0, g1 = rng.normal(size=(2, k, m)) * cols

    def term(t, sigma_threshold, max_damping):
        J, Jd = J_of_t(t, J0, J1, J2)
        Jp, Jpd, _, _ = singularity_robust_pinv_and_dot(J, Jd, sigma_threshold, max_damping)
        return J, Jd, Jp, Jpd, null_space_term_and_rate(J, Jd, Jp, Jpd, g0 + t * g1, g1)

    for sigma_threshold, max_damping in ((0.0, 0.0), (5.0, 0.3)):  # plain J⁺, damped on every arm
        t = 0.2
        J, Jd, Jp, Jpd, (P_g, P_g_dot) = term(t, sigma_threshold, max_damping)
        P = nullspace_projector(J, Jp, n_joints=n_joints)
        P_dot = nullspace_projector_dot(J, Jd, Jp, Jpd)
        g = g0 + t * g1
        np.testing.assert_allclose(P_g, (P @ g[..., None])[..., 0], atol=1e-12)
        np.testing.assert_allclose(P_g_dot, (P_dot @ g[..., None] + P @ g1[..., None])[..., 0], atol=1e-12)
        np.testing.assert_allclose(P_g_dot, fd(lambda s: term(s, sigma_threshold, max_damping)[4][0], t),  # noqa: B023
                                   atol=1e-7)
        np.testing.assert_array_equal(P_g[~cols], 0)
        np.testing.assert_array_equal(P_g_dot[~cols], 0)
        for i in range(k):  # one arm at a time, unpadded
            ni = n_joints[i]
            one = null_space_term_and_rate(J[i, :, :ni], Jd[i, :, :ni], Jp[i, :ni], Jpd[i, :ni], g[i, :ni], g1[i, :ni])
            np.testing.assert_allclose(one[0], P_g[i, :ni], atol=1e-13)
            np.testing.assert_allclose(one[1], P_g_dot[i, :ni], atol=1e-13)


def test_singular_jacobian_without_damping_is_refused_naming_the_arm():
    """J_i J_iᵀ singular (a zero row: rank 5) and no damping to fall back on: a
    SingularJacobianError naming arm i; with damping configured, a finite J⁺."""
    from coop_drake.errors import SingularJacobianError

    J, Jd, _ = random_J(k=3)
    J[2, 4] = 0.0
    for sigma_threshold, max_damping in ((0.0, 0.0), (0.1, 0.0), (0.0, 0.3)):
        with pytest.raises(SingularJacobianError, match=r"^arm 2: J J\^T is singular"):
            singularity_robust_pinv_and_dot(J, Jd, sigma_threshold, max_damping)
    Jp, Jpd, _, damping = singularity_robust_pinv_and_dot(J, Jd, 0.1, 0.3)
    assert np.all(np.isfinite(Jp)) and np.all(np.isfinite(Jpd))
    assert damping[2] == pytest.approx(0.09) and damping[0] == damping[1] == 0.0


def test_reference_velocity_batched():
    k = 2
    J0, J1, _ = random_J(k=k)
    v_o, v_od = rng.normal(size=(2, 6))
    g, gd = rng.normal(size=(2, k, N))
    mu = np.array([-0.5, -1.5])
    vr, vrd, _, _ = reference_joint_velocity_and_rate(J0, J1, v_o, v_od, mu, g, gd)
    for i in range(k):
        vri, vrdi, _, _ = reference_joint_velocity_and_rate(J0[i], J1[i], v_o, v_od, mu[i], g[i],
                                                            gd[i])
        np.testing.assert_allclose(vr[i], vri, atol=1e-12)
        np.testing.assert_allclose(vrd[i], vrdi, atol=1e-12)


def test_validation_errors():
    with pytest.raises(ValueError, match="J must have shape"):
        check_jacobian(np.ones((5, 7)))
    with pytest.raises(ValueError, match="J must have shape"):
        check_jacobian(np.ones((6, 5)))
    with pytest.raises(ValueError, match="NaN"):
        check_jacobian(np.full((6, 7), np.nan))
    with pytest.raises(ValueError, match="full row rank"):
        pinv_right(np.zeros((6, 7)), validate=True)
    J = random_J()[0]
    with pytest.raises(ValueError, match="Jdot"):
        pinv_right_dot(J, np.ones((6, 8)), validate=True)
    with pytest.raises(ValueError, match="n_joints"):
        nullspace_projector(J, n_joints=5)


@pytest.mark.parametrize("k", [None, 2, 4])
def test_fused_pinv_and_dot_and_condition(k):
    from coop_drake.dynamics.redundancy import pinv_right_and_dot

    J0, J1, _ = random_J(k=k)
    Jp, Jpd = pinv_right_and_dot(J0, J1, validate=True)
    np.testing.assert_allclose(Jp, pinv_right(J0), atol=1e-12)
    np.testing.assert_allclose(Jpd, pinv_right_dot(J0, J1), atol=1e-12)
    np.testing.assert_allclose(Jpd, pinv_right_dot(J0, J1, pinv_right(J0)), atol=1e-12)
    Jp3, Jpd3, c = pinv_right_and_dot(J0, J1, with_condition=True)
    np.testing.assert_array_equal(Jp3, Jp)
    np.testing.assert_array_equal(Jpd3, Jpd)
    ref = np.linalg.cond(J0)
    np.testing.assert_allclose(c, ref, rtol=1e-8)
    np.testing.assert_allclose(jacobian_condition(J0, J0 @ np.swapaxes(J0, -1, -2)), ref, rtol=1e-8)
    np.testing.assert_array_equal(jacobian_condition(J0), c)
    # pseudo-inverse is exactly np.linalg.solve based, as before
    np.testing.assert_array_equal(
        pinv_right(J0), np.swapaxes(np.linalg.solve(J0 @ np.swapaxes(J0, -1, -2), J0), -1, -2))


def test_fast_linalg_falls_back_on_singular():
    J = np.zeros((2, 6, 7))
    with pytest.raises(np.linalg.LinAlgError):
        with np.errstate(invalid="ignore"):
            pinv_right(J)
    assert np.all(jacobian_condition(J) == np.inf)
    Js = random_J(k=2)[0]
    Js[1, 5] = 0.0
    c = jacobian_condition(Js)
    assert c[1] > 1e7 and np.isfinite(c[0])



def test_singularity_robust_pinv_is_plain_away_from_singularities_and_exact_near_them():
    from coop_drake.dynamics.redundancy import pinv_right_and_dot, singularity_robust_pinv_and_dot

    rng = np.random.default_rng(11)
    J0, J1, J2 = rng.normal(size=(3, 2, 6, 7))
    Jp, Jpd = pinv_right_and_dot(J0, J1)
    Sp, Spd, A, d = singularity_robust_pinv_and_dot(J0, J1, 1e-3, 0.1)
    np.testing.assert_allclose(Sp, Jp, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Spd, Jpd, rtol=1e-10, atol=1e-10)
    assert np.all(d == 0)
    # Near-singular: scale one row direction down so that sigma_min < threshold.
    U = np.eye(6)
    Jn = J0.copy()
    Jn[0, 5] *= 1e-3
    Jn[1] *= 20.0  # arm 2 far from singular
    assert np.linalg.svd(Jn[1], compute_uv=False).min() > 0.5
    J_of_t = lambda t: Jn + t * J1 + t * t * J2  # noqa: E731
    thr, dmax = 0.5, 0.2
    Sp, Spd, A, d = singularity_robust_pinv_and_dot(Jn, J1, thr, dmax)
    assert d[0] > 0 and d[1] == 0.0
    np.testing.assert_allclose(A, Jn @ np.swapaxes(Jn, 1, 2))
    # The damped inverse is J^T (A + d I)^-1 and its derivative is exact (includes dd/dt).
    np.testing.assert_allclose(Sp[0], Jn[0].T @ np.linalg.inv(A[0] + d[0] * U), rtol=1e-10)
    h = 1e-6
    fd = (singularity_robust_pinv_and_dot(J_of_t(h), J1, thr, dmax)[0]
          - singularity_robust_pinv_and_dot(J_of_t(-h), J1, thr, dmax)[0]) / (2 * h)
    np.testing.assert_allclose(Spd, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
