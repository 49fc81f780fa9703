"""Drake's own dynamics as the exact reference for the regressor of eq. (17).

* :func:`drake_dynamics` -- ``D(q) a + C(q, qdot) v + G_r(q) + B v`` evaluated directly
  with Drake (``CalcMassMatrix``, which includes the joints' reflected rotor inertias,
  polarised ``CalcBiasTerm``, ``CalcGravityGeneralizedForces``, and the joints' viscous
  damping from ``CalcForceElementsContribution``), for one plant.
* :func:`autodiff_regressor` -- the slow exact reference: ``Y_r`` obtained by
  differentiating Drake's dynamics with respect to the parameters of P_r (AutoDiff):
  the bodies' inertias, the actuators' rotor inertias and the joints' damping.

``C`` is the Christoffel factorisation: ``C(q, qdot) v = 1/4 [c(q, qdot + v) -
c(q, qdot - v)]`` with ``c(q, qdot) = C(q, qdot) qdot`` Drake's bias term, so that
``Ddot - 2 C`` is skew symmetric (property P2).
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant_
from pydrake.multibody.tree import MultibodyForces_

from coop_drake.dynamics.arm_chain import true_parameters
from coop_drake.numerics.checks import finite_vector
from coop_drake.plant.arm_model import arm_chain_from_plant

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
    """``D(q) a + C(q, qdot) v + G_r(q) + B v`` computed with Drake for one plant.

    ``D`` is Drake's mass matrix, reflected rotor inertias included; ``B v`` is minus the
    generalized force of the plant's force elements at the velocities ``v`` less that at
    zero velocity: the joints' viscous damping ``−B v`` (Drake applies ``−B qdot``, so
    with ``v = qdot`` this is Drake's own damping torque). Hence ``Y_r P_r`` (eq. 17,
    with the armature and friction columns) equals it for the true parameters.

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
    Bv = _damping_torque(plant, context, v)
    plant.SetVelocities(context, qdot)
    Cv = 0.25 * (cp - cm)  # polarisation of c(q, qdot) = C(q, qdot) qdot
    G_r = -plant.CalcGravityGeneralizedForces(context)  # Drake returns tau_g = -G_r
    return D @ a + Cv + G_r + Bv  # left-hand side of eq. (17)


def _damping_torque(plant, context, v):
    """B v: minus the generalized force elements' contribution at velocities v, less that
    at zero velocity (the joints' viscous damping −B v; position-dependent terms cancel).
    Leaves the context's velocities at zero."""
    (scalar,), = MultibodyPlant_.get_param_set(type(plant))
    forces = MultibodyForces_[scalar](plant)
    plant.SetVelocities(context, v)
    plant.CalcForceElementsContribution(context, forces)
    at_v = forces.generalized_forces().copy()
    plant.SetVelocities(context, 0 * v)
    plant.CalcForceElementsContribution(context, forces)
    return forces.generalized_forces() - at_v


def autodiff_regressor(plant, context, q, qdot, v, a, model_instance=None,
                       tool_body: str = "tool", parameters=None, *, armature: str = "auto",
                       friction: str = "auto") -> np.ndarray:
    """Exact (slow) reference regressor of one arm by AutoDiff over its parameters.

    Every moving body of the arm gets its spatial inertia from an AutoDiff
    10-vector ``[m, m c, I_origin]``, every armature joint's actuator the rotor inertia
    I_a,j with gear ratio 1 (so that its reflected inertia is I_a,j), every friction
    joint the damping b_j, all seeded with the identity;
    ``D a + C v + G_r + B v`` is evaluated with Drake (:func:`drake_dynamics`) and its
    gradient is ``Y_r``.

    Args:
        plant: Finalized double ``MultibodyPlant`` containing the arm (it may contain
            only that arm; joints outside the arm must not be moving).
        context: A context of ``plant`` (its parameters provide the point of
            linearisation; the result does not depend on it since ``Y_r`` is exact).
        q, qdot, v, a: the arm's ``(n,)`` vectors (plant coordinates if the plant holds
            only that arm).
        model_instance: Arm instance; default: the only instance with positions.
        tool_body: Name of the tool body (only used to build the ArmChain).
        parameters: the arm's parameter vector (layout of the ArmChain's
            ``parameter_layout``) at which to seed (default: the plant's). Masses must
            be nonzero, frictions nonnegative.
        armature, friction: which joints have armature and friction parameters, as in
            :func:`coop_drake.plant.arm_model.arm_chain_from_plant`.

    Returns:
        ``(n, size)`` regressor, columns in the order of the ArmChain's
        ``parameter_layout`` (bodies in body order, then armatures, then frictions).

    Raises:
        ValueError: several arms and no ``model_instance``, other moving joints, a
            wrong ``parameters`` size, a zero mass, an armature joint without actuator.
    """
    from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
    from pydrake.multibody.tree import BodyIndex, SpatialInertia_, UnitInertia_

    if model_instance is None:
        from pydrake.multibody.tree import ModelInstanceIndex

        cands = [ModelInstanceIndex(i) for i in range(plant.num_model_instances())
                 if plant.num_positions(ModelInstanceIndex(i)) > 0]
        if len(cands) != 1:
            raise ValueError("plant has several arms; pass model_instance")
        model_instance = cands[0]
    if plant.num_positions() != plant.num_positions(model_instance):
        raise ValueError("autodiff_regressor needs a plant whose only moving joints are the arm's")
    chain = arm_chain_from_plant(plant, model_instance, tool_body, context, armature=armature, friction=friction)
    layout = chain.parameter_layout
    P = layout.size
    pi0 = true_parameters(chain) if parameters is None else np.asarray(parameters, float)
    if pi0.shape != (P,):
        raise ValueError(f"parameters must have size {P} ({layout.description()}), got shape {pi0.shape}")
    if np.any(layout.split(pi0)["bodies"][:, 0] == 0):
        raise ValueError("autodiff_regressor needs nonzero masses (a zero mass gives NaN)")
    key = id(plant)
    if key not in _AD_CACHE or _AD_CACHE[key][0] is not plant:
        plant_ad = plant.ToAutoDiffXd()
        _AD_CACHE.clear()
        _AD_CACHE[key] = (plant, plant_ad, plant_ad.CreateDefaultContext())
    _, plant_ad, ctx_ad = _AD_CACHE[key]
    ctx_ad.SetTimeStateAndParametersFrom(context)
    seeded = [AutoDiffXd(float(pi0[i]), np.eye(P)[i]) for i in range(P)]
    block = layout.slices()
    for bb in range(chain.b):
        m, hx, hy, hz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz = seeded[10 * bb:10 * bb + 10]
        com = np.array([hx / m, hy / m, hz / m], dtype=object)
        G = UnitInertia_[AutoDiffXd](Ixx / m, Iyy / m, Izz / m, Ixy / m, Ixz / m, Iyz / m)
        M = SpatialInertia_[AutoDiffXd](m, com, G, skip_validity_check=True)
        plant_ad.get_body(BodyIndex(chain.body_indices[bb])).SetSpatialInertiaInBodyFrame(ctx_ad, M)
    actuators = {int(plant_ad.get_joint_actuator(i).joint().index()): plant_ad.get_joint_actuator(i)
                 for i in plant_ad.GetJointActuatorIndices(model_instance)}
    for entry, j in zip(seeded[block["armature"]], chain.armature_joints):
        joint = plant_ad.GetJointByName(chain.position_names[j], model_instance)
        if int(joint.index()) not in actuators:
            raise ValueError(f"joint {joint.name()!r} has an armature parameter but no actuator (Drake models "
                             "reflected inertia on actuators)")
        actuators[int(joint.index())].SetGearRatio(ctx_ad, AutoDiffXd(1.0))
        actuators[int(joint.index())].SetRotorInertia(ctx_ad, entry)  # reflected inertia I_a,j
    for entry, j in zip(seeded[block["friction"]], chain.friction_joints):
        plant_ad.GetJointByName(chain.position_names[j], model_instance).SetDampingVector(
            ctx_ad, np.array([entry], dtype=object))
    ad = lambda x: np.array([AutoDiffXd(float(xi)) for xi in x], dtype=object)  # noqa: E731
    tau = drake_dynamics(plant_ad, ctx_ad, ad(q), ad(qdot), ad(v), ad(a))
    Y = ExtractGradient(tau)
    if Y.shape != (chain.n, P):  # all-zero derivatives collapse to an empty gradient
        Y2 = np.zeros((chain.n, P))
        Y2[:, :Y.shape[1]] = Y
        Y = Y2
    _ = ExtractValue  # value equals Y @ pi0 (checked in the tests)
    return np.asarray(Y, dtype=float)
