import numpy as np
import pytest

from coop_drake.geometry.grasp import (
    decompose_wrenches,
    grasp_block,
    grasp_blocks,
    grasp_gram,
    grasp_matrix,
    grasp_pinv,
    grasp_pinv_from_offsets,
    internal_force_projector,
    is_internal,
    project_internal_force,
    skew,
)

RANDOM_SEED = 1  # each test draws from its own stream of it (conftest._own_random_stream)
rng = np.random.default_rng(RANDOM_SEED)


def offsets(k):
    return rng.normal(scale=0.4, size=(k, 3))


def test_skew_and_block():
    r, f = rng.normal(size=(2, 3))
    np.testing.assert_allclose(skew(r) @ f, np.cross(r, f))
    T = grasp_block(r)
    eta = rng.normal(size=3)
    # T maps the contact wrench to the wrench about the CoM: [f; eta + r x f] (eqs. 5-6)
    np.testing.assert_allclose(T @ np.concatenate([f, eta]),
                               np.concatenate([f, eta + np.cross(r, f)]))


def test_grasp_matrix_shapes_and_list_input():
    r = offsets(3)
    G = grasp_matrix(r)
    assert G.shape == (6, 18)
    np.testing.assert_array_equal(G, grasp_matrix([r[0], r[1], r[2]]))
    np.testing.assert_array_equal(G[:, 6:12], grasp_block(r[1]))
    np.testing.assert_array_equal(grasp_blocks(r)[2], grasp_block(r[2]))


def test_velocity_duality():
    # G^T xdot gives each contact's twist [v + w x r_i; w] (eq. 14)
    r = offsets(2)
    v, w = rng.normal(size=(2, 3))
    vc = grasp_matrix(r).T @ np.concatenate([v, w])
    for i in range(2):
        np.testing.assert_allclose(vc[6 * i:6 * i + 6], np.concatenate([v + np.cross(w, r[i]), w]))


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_pinv_properties(k):
    r = offsets(k)
    G = grasp_matrix(r)
    Gp = grasp_pinv(G)
    np.testing.assert_allclose(G @ Gp, np.eye(6), atol=1e-12)  # eq. (16)
    np.testing.assert_allclose(grasp_pinv_from_offsets(r), Gp, atol=1e-12)
    np.testing.assert_allclose(grasp_gram(r), G @ G.T, atol=1e-14)
    np.testing.assert_allclose(Gp, np.linalg.pinv(G), atol=1e-12)
    if k == 1:
        np.testing.assert_allclose(Gp, np.linalg.inv(G), atol=1e-12)
    P = internal_force_projector(G)
    np.testing.assert_allclose(G @ P, 0, atol=1e-12)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    F_e = rng.normal(size=6 * k)
    F_o, F_I = decompose_wrenches(G, F_e)
    np.testing.assert_allclose(F_o, G @ F_e)
    np.testing.assert_allclose(Gp @ F_o + F_I, F_e, atol=1e-12)  # eq. (16)
    np.testing.assert_allclose(F_I, P @ F_e, atol=1e-12)
    np.testing.assert_allclose(G @ F_I, 0, atol=1e-12)


def test_internal_force_helpers():
    r = np.array([[0.3, 0, 0], [-0.3, 0, 0]])
    G = grasp_matrix(r)
    squeeze = np.array([-5.0, 0, 0, 0, 0, 0, 5.0, 0, 0, 0, 0, 0])  # opposing forces
    assert is_internal(G, squeeze)
    F = squeeze + np.array([0, 0, 1.0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0])  # plus lifting
    assert not is_internal(G, F)
    Fp = project_internal_force(G, F)
    assert is_internal(G, Fp)
    np.testing.assert_allclose(Fp, squeeze, atol=1e-12)
    np.testing.assert_allclose(project_internal_force(G, Fp), Fp, atol=1e-12)


def test_errors():
    with pytest.raises(ValueError, match="G must have shape"):
        grasp_pinv(np.ones((6, 7)))
    with pytest.raises(ValueError, match="G must have shape"):
        grasp_pinv(np.ones((5, 12)))
    with pytest.raises(ValueError, match="rank deficient"):
        grasp_pinv(np.zeros((6, 12)))
    G = grasp_matrix(offsets(2))
    G_bad = G.copy()
    G_bad[3] = G_bad[4]
    with pytest.raises(ValueError, match="rank deficient"):
        grasp_pinv(G_bad)
    with pytest.raises(ValueError, match="NaN"):
        grasp_matrix([[np.nan, 0, 0]])
    with pytest.raises(ValueError, match="r must"):
        grasp_matrix(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="r must"):
        grasp_matrix(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="F_e"):
        decompose_wrenches(G, np.zeros(6))
    with pytest.raises(ValueError, match="F_Id"):
        is_internal(G, np.full(12, np.inf))
    with pytest.raises(ValueError, match="tol"):
        is_internal(G, np.zeros(12), tol=-1)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_fast_grasp_matrix_equals_blocks(k):
    r = offsets(k)
    G = grasp_matrix(r)
    np.testing.assert_array_equal(G, np.hstack(list(grasp_blocks(r))))
    np.testing.assert_array_equal(grasp_matrix(r, validate=False), G)
    np.testing.assert_allclose(grasp_pinv(G, validate=False), grasp_pinv(G), atol=0)
    np.testing.assert_allclose(grasp_pinv(G, validate=False), np.linalg.solve(G @ G.T, G).T,
                               atol=1e-15)
    G2 = grasp_matrix(r)
    G2[0, 0] = 5.0
    assert grasp_matrix(r)[0, 0] == 1.0  # fresh array, template untouched


def test_grasp_matrix_validation_fast_path():
    with pytest.raises(ValueError, match="NaN"):
        grasp_matrix(np.array([[0.0, 0, 0], [np.inf, 0, 0]]))
    G = grasp_matrix(np.array([[1e308, 0, 0], [1e308, 0, 0]]))  # sum overflows, still finite
    assert G[5, 1] == 1e308
    np.testing.assert_array_equal(grasp_matrix(np.array([0.1, 0.2, 0.3])),
                                  grasp_block(np.array([0.1, 0.2, 0.3])))


def test_compiled_grasp_kernels_match_the_numpy_functions():
    """grasp_matrix_and_pinv_kernel, wrenches_to_world_kernel and internal_force_kernel
    (used by the compiled law and the estimator) against grasp_matrix, grasp_pinv and
    eqs. (13), (16) written with them."""
    from coop_drake.geometry.grasp import grasp_matrix_and_pinv_kernel, internal_force_kernel, wrenches_to_world_kernel
    from coop_drake.geometry.rotation import rotation_exp
    from coop_drake.law.reference_law import internal_force_world

    rng = np.random.default_rng(12)
    for k in (1, 2, 4):
        r = rng.normal(0, 0.4, (k, 3))
        G, G_pinv = np.empty((6, 6 * k)), np.empty((6 * k, 6))
        assert grasp_matrix_and_pinv_kernel(r, G, G_pinv)
        np.testing.assert_array_equal(G, grasp_matrix(r))
        np.testing.assert_allclose(G_pinv, grasp_pinv(grasp_matrix(r)), atol=1e-13)
        R = rotation_exp(rng.normal(size=3))
        F_load = rng.normal(0, 5, (k, 6))
        F_Id = np.empty(6 * k)
        wrenches_to_world_kernel(R, F_load, F_Id)
        np.testing.assert_allclose(F_Id, internal_force_world(R, F_load), atol=1e-13)
        F_e = rng.normal(0, 10, 6 * k)
        F_o, F_I, e_f = np.empty(6), np.empty(6 * k), np.empty(6 * k)
        internal_force_kernel(G, G_pinv, F_e, F_Id, F_o, F_I, e_f)
        np.testing.assert_allclose(F_o, G @ F_e, atol=1e-12)
        np.testing.assert_allclose(F_I, F_e - grasp_pinv(G) @ (G @ F_e), atol=1e-12)
        np.testing.assert_allclose(G @ F_I, 0, atol=1e-12)
        np.testing.assert_allclose(e_f, F_I - F_Id, atol=1e-15)
    r[0, 0] = np.nan
    assert not grasp_matrix_and_pinv_kernel(r, G, G_pinv)
