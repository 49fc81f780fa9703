import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RotationMatrix

from coop_drake.geometry.rotation import (
    hat,
    left_jacobian,
    left_jacobian_inverse,
    orientation_error,
    orientation_error_and_rate,
    orientation_error_rate,
    quaternion_multiply,
    quaternion_to_rotation_matrix,
    rotation_exp,
    rotation_log,
    rotation_matrix_to_quaternion,
)

RANDOM_SEED = 0  # each test draws from its own stream of it (conftest._own_random_stream)
rng = np.random.default_rng(RANDOM_SEED)


def random_quats(n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def random_phis(n, max_angle=np.pi):
    ax = rng.normal(size=(n, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    return ax * rng.uniform(0, max_angle, size=(n, 1))


def test_quaternion_to_matrix_matches_drake():
    for q in random_quats(20):
        R = quaternion_to_rotation_matrix(q)
        Rd = RotationMatrix(Quaternion(q)).matrix()
        np.testing.assert_allclose(R, Rd, atol=1e-14)
    Q = random_quats(7)
    Rb = quaternion_to_rotation_matrix(Q)
    assert Rb.shape == (7, 3, 3)
    np.testing.assert_allclose(Rb[3], quaternion_to_rotation_matrix(Q[3]))


def test_matrix_to_quaternion_matches_drake_and_roundtrips():
    for q in random_quats(50):
        R = RotationMatrix(Quaternion(q))
        qq = rotation_matrix_to_quaternion(R.matrix())
        qd = R.ToQuaternion().wxyz()
        qd = qd if qd[0] >= 0 else -qd
        np.testing.assert_allclose(qq, qd, atol=1e-12)
        assert qq[0] >= 0
    # near-pi rotations (w ~ 0) use a different Shepperd pivot
    for axis in np.eye(3):
        R = AngleAxis(np.pi - 1e-9, axis).rotation()
        q = rotation_matrix_to_quaternion(R)
        np.testing.assert_allclose(quaternion_to_rotation_matrix(q), R, atol=1e-14)
    Q = random_quats(9)
    np.testing.assert_allclose(
        np.abs(np.sum(rotation_matrix_to_quaternion(quaternion_to_rotation_matrix(Q)) * Q, -1)),
        1.0, atol=1e-13)


def test_quaternion_validation():
    with pytest.raises(ValueError, match="unit"):
        quaternion_to_rotation_matrix([1.0, 0.1, 0, 0])
    np.testing.assert_allclose(quaternion_to_rotation_matrix([2.0, 0, 0, 0], normalize=True),
                               np.eye(3))
    with pytest.raises(ValueError, match="NaN"):
        quaternion_to_rotation_matrix([np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="shape"):
        quaternion_to_rotation_matrix([1.0, 0, 0])
    with pytest.raises(ValueError, match="zero"):
        quaternion_to_rotation_matrix([0.0, 0, 0, 0], normalize=True)
    with pytest.raises(ValueError, match="orthonormal"):
        rotation_matrix_to_quaternion(2 * np.eye(3))
    with pytest.raises(ValueError, match="det"):
        rotation_matrix_to_quaternion(-np.eye(3))


def test_quaternion_multiply_composes():
    a, b = random_quats(2)
    np.testing.assert_allclose(quaternion_to_rotation_matrix(quaternion_multiply(a, b)),
                               quaternion_to_rotation_matrix(a) @ quaternion_to_rotation_matrix(b),
                               atol=1e-14)


def test_exp_matches_drake_angle_axis():
    for phi in np.concatenate([random_phis(20), [[1e-9, 0, 0], [0, 0, 0], [0.05, -0.02, 0.01]]]):
        th = np.linalg.norm(phi)
        ax = phi / th if th > 0 else np.array([1.0, 0, 0])
        np.testing.assert_allclose(rotation_exp(phi), AngleAxis(th, ax).rotation(), atol=1e-15)


def test_log_inverts_exp_including_near_zero_and_pi():
    phis = np.concatenate([random_phis(50),
                           [[1e-12, 0, 0], [0, 0, 0], [0, 1e-7, -3e-7], [1e-3, 2e-3, 0]],
                           [[np.pi - 1e-7, 0, 0], [0, 0, -(np.pi - 1e-10)]],
                           np.array([[1, 1, 1]]) / np.sqrt(3) * (np.pi - 1e-6)])
    R = rotation_exp(phis)
    back = rotation_log(R)
    np.testing.assert_allclose(back, phis, atol=1e-12, rtol=1e-9)
    # Exactly pi: either sign is fine; exp(log R) == R.
    Rpi = AngleAxis(np.pi, [0.0, 0.6, 0.8]).rotation()
    phi = rotation_log(Rpi)
    np.testing.assert_allclose(np.linalg.norm(phi), np.pi, atol=1e-12)
    np.testing.assert_allclose(rotation_exp(phi), Rpi, atol=1e-14)
    # Against Drake's AngleAxis.
    for q in random_quats(10):
        aa = RotationMatrix(Quaternion(q)).ToAngleAxis()
        phi_d = aa.angle() * aa.axis()
        if np.linalg.norm(phi_d) > np.pi:
            phi_d = phi_d - 2 * np.pi * phi_d / np.linalg.norm(phi_d)
        np.testing.assert_allclose(rotation_log(quaternion_to_rotation_matrix(q)), phi_d,
                                   atol=1e-12)


def _jl_numeric(phi, h=1e-6):
    """Columns j: vee(d/deps exp(phi + eps e_j) exp(phi)^T)."""
    R = rotation_exp(phi)
    J = np.empty((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        D = (rotation_exp(phi + e) - rotation_exp(phi - e)) / (2 * h) @ R.T
        J[:, j] = [D[2, 1], D[0, 2], D[1, 0]]
    return J


@pytest.mark.parametrize("scale", [0.0, 1e-8, 1e-3, 0.09, 0.11, 1.0, 3.0])
def test_left_jacobian_vs_finite_difference_and_inverse(scale):
    phi = np.array([0.3, -0.5, 0.8])
    phi = phi / np.linalg.norm(phi) * scale
    Jl = left_jacobian(phi)
    np.testing.assert_allclose(Jl, _jl_numeric(phi), atol=1e-8)
    np.testing.assert_allclose(left_jacobian_inverse(phi) @ Jl, np.eye(3), atol=1e-13)
    np.testing.assert_allclose(Jl @ phi, phi, atol=1e-15)
    np.testing.assert_allclose(left_jacobian_inverse(phi) @ phi, phi, atol=1e-15)


def test_left_jacobian_batched():
    P = random_phis(6)
    np.testing.assert_allclose(left_jacobian(P)[2], left_jacobian(P[2]))
    np.testing.assert_allclose(left_jacobian_inverse(P)[4], left_jacobian_inverse(P[4]))
    with pytest.raises(ValueError, match="2\\*pi"):
        left_jacobian_inverse([2 * np.pi, 0, 0])


def test_hat():
    a, b = rng.normal(size=(2, 3))
    np.testing.assert_allclose(hat(a) @ b, np.cross(a, b))


def test_orientation_error_rate_vs_finite_difference():
    omega = np.array([0.4, -0.7, 0.2])
    omega_d = np.array([-0.3, 0.1, 0.9])
    R0 = rotation_exp([0.9, -1.2, 0.4])
    Rd0 = rotation_exp([0.2, 0.5, -0.3])

    def err(t):
        R = rotation_exp(t * omega) @ R0
        Rd = rotation_exp(t * omega_d) @ Rd0
        return orientation_error(R, Rd), R, Rd

    for t in [0.0, 0.7, 1.9]:
        phi, R, Rd = err(t)
        h = 1e-6
        fd = (err(t + h)[0] - err(t - h)[0]) / (2 * h)
        rate = orientation_error_rate(phi, omega, R @ Rd.T @ omega_d)
        np.testing.assert_allclose(rate, fd, atol=1e-7)
        phi2, rate2 = orientation_error_and_rate(R, Rd, omega, omega_d)
        np.testing.assert_allclose(phi2, phi)
        np.testing.assert_allclose(rate2, rate)


def test_orientation_error_batched_and_validation():
    R = rotation_exp(random_phis(4))
    Rd = rotation_exp(random_phis(4))
    phi = orientation_error(R, Rd)
    assert phi.shape == (4, 3)
    np.testing.assert_allclose(phi[1], orientation_error(R[1], Rd[1]))
    np.testing.assert_allclose(rotation_exp(phi) @ Rd, R, atol=1e-13)
    with pytest.raises(ValueError, match="R_d"):
        orientation_error(np.eye(3), np.ones((3, 3)))
    with pytest.raises(ValueError, match="omega"):
        orientation_error_rate(np.zeros(3), [np.inf, 0, 0], np.zeros(3))


def test_single_fast_paths_equal_batched():
    from coop_drake.geometry.rotation import cross

    phis = np.concatenate([random_phis(40, max_angle=2 * np.pi - 0.1),
                           [[0, 0, 0], [1e-9, 0, 0], [0.0999, 0, 0], [0.1, 0, 0], [0, 0.1001, 0]]])
    for phi in phis:
        for validate in (True, False):
            np.testing.assert_allclose(left_jacobian_inverse(phi, validate=validate),
                                       left_jacobian_inverse(phi[None], validate=validate)[0],
                                       rtol=1e-14, atol=1e-15)
    for q in random_quats(40):
        for kw in ({}, {"validate": False}, {"normalize": True}):
            np.testing.assert_allclose(quaternion_to_rotation_matrix(q, **kw),
                                       quaternion_to_rotation_matrix(q[None], **kw)[0],
                                       rtol=1e-15, atol=1e-16)
        np.testing.assert_allclose(quaternion_to_rotation_matrix(3.0 * q, normalize=True),
                                   quaternion_to_rotation_matrix(q), atol=1e-15)
    assert quaternion_to_rotation_matrix(np.array([1, 0, 0, 0])).dtype == np.float64
    a, b = rng.normal(size=(2, 3))
    A, B = rng.normal(size=(2, 5, 2, 3))
    np.testing.assert_array_equal(cross(a, b), np.cross(a, b))
    np.testing.assert_array_equal(cross(A, B), np.cross(A, B))
    np.testing.assert_array_equal(cross(a, B), np.cross(a, B))  # broadcasting
    np.testing.assert_array_equal(cross(np.arange(3), np.arange(3, 6)),
                                  np.cross(np.arange(3), np.arange(3, 6)))  # ints
    with np.errstate(invalid="ignore"):
        bad = np.array([[np.inf, 0, 0], [1.0, 2, 3]])
        np.testing.assert_array_equal(cross(bad, B[0]), np.cross(bad, B[0]))


def test_single_fast_path_validation():
    with pytest.raises(ValueError, match="2\\*pi"):
        left_jacobian_inverse(np.array([0.0, 0, 2 * np.pi]))
    with pytest.raises(ValueError, match="NaN"):
        left_jacobian_inverse(np.array([0.0, np.nan, 0]))
    with pytest.raises(ValueError, match="shape"):
        left_jacobian_inverse(np.zeros(4))
    with np.errstate(invalid="ignore"):
        assert np.isnan(left_jacobian_inverse(np.array([np.inf, 0, 0]), validate=False)).all()
    with pytest.raises(ValueError, match="NaN"):
        quaternion_to_rotation_matrix(np.array([1.0, 0, np.inf, 0]), normalize=True)
    with pytest.raises(ValueError, match="unit"):
        quaternion_to_rotation_matrix(np.array([1.0, 0, 0, 1e-2]), tol=1e-6)
    quaternion_to_rotation_matrix(np.array([1.0, 0, 0, 1e-2]), tol=1e-3)


def _angles_near_zero_and_pi():
    """Random rotation vectors of every angle in [0, pi], plus angles near 0, near the
    series switch (0.1) and near pi, in random directions."""
    special = np.array([0.0, 1e-300, 1e-15, 1e-12, 1e-9, 1e-6, 1e-3, 0.0999, 0.1, 0.1001, 1.0,
                        np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-9, np.pi - 1e-12])
    angles = np.concatenate((rng.uniform(0, np.pi, 200), special))
    axes = rng.normal(size=(angles.size, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    axes[-3:] = np.eye(3)  # coordinate axes near pi (other Shepperd pivots)
    return axes * angles[:, None]


def test_compiled_rotation_kernels_equal_the_numpy_functions():
    """The compiled kernels of the compiled law and the numpy functions of the numpy law
    are separate implementations (neither calls the other); they agree to rounding:
    Shepperd quaternion, log, J_l^{-1}(phi) u and R(q), at angles near 0 and near pi."""
    from coop_drake.geometry.rotation import (
        left_jacobian_inverse_apply_kernel,
        quaternion_from_rotation_kernel,
        rotation_from_unit_quaternion_kernel,
        rotation_log_kernel,
    )

    phis = _angles_near_zero_and_pi()
    Rs = rotation_exp(phis)
    for phi, R in zip(phis, Rs):
        q = rotation_matrix_to_quaternion(R, validate=False)
        np.testing.assert_allclose(quaternion_from_rotation_kernel(R), q, rtol=0, atol=5e-16)
        log = rotation_log(R, validate=False)
        np.testing.assert_allclose(log, phi, rtol=0, atol=1e-9 if np.linalg.norm(phi) > 3 else 1e-14)
        np.testing.assert_allclose(rotation_log_kernel(R), log, rtol=0, atol=1e-15 * max(1.0, np.linalg.norm(log)))
        out = np.empty((3, 3))
        rotation_from_unit_quaternion_kernel(*q, out)
        np.testing.assert_allclose(out, quaternion_to_rotation_matrix(q, validate=False), rtol=0, atol=5e-16)
        u = rng.normal(size=3)
        ref = left_jacobian_inverse(phi, validate=False) @ u
        np.testing.assert_allclose(orientation_error_rate(phi, u, np.zeros(3), validate=False), ref, rtol=0,
                                   atol=1e-13 * np.abs(ref).max())
        np.testing.assert_allclose(left_jacobian_inverse_apply_kernel(*phi, *u), ref, rtol=0,
                                   atol=1e-13 * np.abs(ref).max())
    # Exactly pi: either sign of the axis; both give back R.
    for axis in (np.eye(3)[1], np.array([0.0, 0.6, 0.8])):
        R = AngleAxis(np.pi, axis).rotation()
        for phi in (np.array(rotation_log_kernel(R)), rotation_log(R)):
            assert np.linalg.norm(phi) == pytest.approx(np.pi, abs=1e-12)
            np.testing.assert_allclose(rotation_exp(phi), R, atol=1e-14)
