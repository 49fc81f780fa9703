"""Drake's own dynamics as the exact reference for the regressor of eq. (17).

* :func:`drake_dynamics` -- ``D(q) a + C(q, qdot) v + G_r(q)`` evaluated directly with
  Drake (``CalcMassMatrix``, polarised ``CalcBiasTerm``,
  ``CalcGravityGeneralizedForces``), for one plant.
* :func:`autodiff_regressor` -- the slow exact reference: ``Y_r`` obtained by
  differentiating Drake's dynamics with respect to the inertial parameters (AutoDiff).

``C`` is the Christoffel factorisation: ``C(q, qdot) v = 1/4 [c(q, qdot + v) -
c(q, qdot - v)]`` with ``c(q, qdot) = C(q, qdot) qdot`` Drake's bias term, so that
``Ddot - 2 C`` is skew symmetric (property P2).
"""

from __future__ import annotations

import numpy as np

from coop_drake.plant.arm_model import arm_chain_from_plant
from coop_drake.numerics.checks import finite_vector

__all__ = ["drake_dynamics", "autodiff_regressor"]


def _vec(name, x, n):
    if isinstance(x, np.ndarray) and x.dtype == object:  # AutoDiff vectors
        if x.shape != (n,):
            raise ValueError(f"{name} must be a vector of size {n}, got shape {x.shape}")
        return x
    return finite_vector(name, x, n)


_AD_CACHE: dict = {}


def _set_state(plant, context, q, qdot):
    n = plant.num_positions()
    if plant.num_velocities() != n:
        raise ValueError("plants with quaternion joints (num_positions != num_velocities) "
                         "are not supported")
    q = _vec("q", q, n)
    qdot = _vec("qdot", qdot, n)
    plant.SetPositions(context, q)
    plant.SetVelocities(context, qdot)
    return n, q, qdot


def drake_dynamics(plant, context, q, qdot, v, a) -> np.ndarray:
    """``D(q) a + C(q, qdot) v + G_r(q)`` computed with Drake for one plant.

    Works for double and AutoDiffXd plants (the return has the plant's scalar type).
    The context is modified (its positions and velocities are set to ``q``, ``qdot``).

    Args:
        plant: Finalized ``MultibodyPlant`` (all generalized coordinates).
        context: A context of ``plant``.
        q, qdot, v, a: ``(n,)`` vectors, ``n = plant.num_positions()``.

    Returns:
        ``(n,)`` generalized forces.
    """
    n, q, qdot = _set_state(plant, context, q, qdot)
    v = _vec("v", v, n)
    a = _vec("a", a, n)
    D = plant.CalcMassMatrix(context)
    plant.SetVelocities(context, qdot + v)
    cp = plant.CalcBiasTerm(context)
    plant.SetVelocities(context, qdot - v)
    cm = plant.CalcBiasTerm(context)
    plant.SetVelocities(context, qdot)
    Cv = 0.25 * (cp - cm)  # polarisation of c(q, qdot) = C(q, qdot) qdot
    G_r = -plant.CalcGravityGeneralizedForces(context)  # Drake returns tau_g = -G_r
    return D @ a + Cv + G_r  # left-hand side of eq. (17)


def autodiff_regressor(plant, context, q, qdot, v, a, model_instance=None,
                       tool_body: str = "tool", parameters=None) -> np.ndarray:
    """Exact (slow) reference regressor of one arm by AutoDiff over its parameters.

    Every moving body of the arm gets its spatial inertia from an AutoDiff
    10-vector ``[m, m c, I_origin]`` seeded with the identity; ``D a + C v + G_r`` is
    evaluated with Drake (:func:`drake_dynamics`) and its gradient is ``Y_r``.

    Args:
        plant: Finalized double ``MultibodyPlant`` containing the arm (it may contain
            only that arm; joints outside the arm must not be moving).
        context: A context of ``plant`` (its parameters provide the point of
            linearisation; the result does not depend on it since ``Y_r`` is exact).
        q, qdot, v, a: the arm's ``(n,)`` vectors (plant coordinates if the plant holds
            only that arm).
        model_instance: Arm instance; default: the only instance with positions.
        tool_body: Name of the tool body (only used to build the ArmChain).
        parameters: ``(10 b,)`` point at which to seed the inertias (default: the
            plant's). Masses must be nonzero.

    Returns:
        ``(n, 10 b)`` regressor, columns in ArmChain body order.
    """
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
    from pydrake.multibody.tree import SpatialInertia_, UnitInertia_

    if model_instance is None:
        from pydrake.multibody.tree import ModelInstanceIndex

        cands = [ModelInstanceIndex(i) for i in range(plant.num_model_instances())
                 if plant.num_positions(ModelInstanceIndex(i)) > 0]
        if len(cands) != 1:
            raise ValueError("plant has several arms; pass model_instance")
        model_instance = cands[0]
    if plant.num_positions() != plant.num_positions(model_instance):
        raise ValueError("autodiff_regressor needs a plant whose only moving joints are the arm's")
    chain = arm_chain_from_plant(plant, model_instance, tool_body, context)
    pi0 = chain.inertia.reshape(-1) if parameters is None else np.asarray(parameters, float)
    if pi0.shape != (10 * chain.b,):
        raise ValueError(f"parameters must have size {10 * chain.b}, got shape {pi0.shape}")
    if np.any(pi0.reshape(-1, 10)[:, 0] == 0):
        raise ValueError("autodiff_regressor needs nonzero masses (a zero mass gives NaN)")
    key = id(plant)
    if key not in _AD_CACHE or _AD_CACHE[key][0] is not plant:
        plant_ad = plant.ToAutoDiffXd()
        _AD_CACHE.clear()
        _AD_CACHE[key] = (plant, plant_ad, plant_ad.CreateDefaultContext())
    _, plant_ad, ctx_ad = _AD_CACHE[key]
    ctx_ad.SetTimeStateAndParametersFrom(context)
    P = 10 * chain.b
    seeded = [AutoDiffXd(float(pi0[i]), np.eye(P)[i]) for i in range(P)]
    from pydrake.multibody.tree import BodyIndex

    for bb in range(chain.b):
        m, hx, hy, hz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz = seeded[10 * bb:10 * bb + 10]
        com = np.array([hx / m, hy / m, hz / m], dtype=object)
        G = UnitInertia_[AutoDiffXd](Ixx / m, Iyy / m, Izz / m, Ixy / m, Ixz / m, Iyz / m)
        M = SpatialInertia_[AutoDiffXd](m, com, G, skip_validity_check=True)
        plant_ad.get_body(BodyIndex(chain.body_indices[bb])).SetSpatialInertiaInBodyFrame(ctx_ad, M)
    ad = lambda x: np.array([AutoDiffXd(float(xi)) for xi in x], dtype=object)  # noqa: E731
    tau = drake_dynamics(plant_ad, ctx_ad, ad(q), ad(qdot), ad(v), ad(a))
    Y = ExtractGradient(tau)
    if Y.shape != (chain.n, P):  # all-zero derivatives collapse to an empty gradient
        Y2 = np.zeros((chain.n, P))
        Y2[:, :Y.shape[1]] = Y
        Y = Y2
    _ = ExtractValue  # value equals Y @ pi0 (checked in the tests)
    return np.asarray(Y, dtype=float)

