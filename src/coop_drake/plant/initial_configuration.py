"""Initial configuration: joint postures that close every grasp chain.

For each arm, solves the inverse kinematics on the arm's own controller plant
(:func:`coop_drake.plant.cooperative_plant.arm_controller_plant`) so that its tool
frame coincides with its grasp frame on the load at the load's initial pose:
Drake ``InverseKinematics`` with position and orientation constraints, a
quadratic cost to the nominal posture and the joint limits; then a few
damped Newton steps on the exact pose error so that the chains close to
< 1e-6 m / 1e-6 rad even when the solver's tolerance is looser.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import Solve

from coop_drake.config.plant_description import PlantDescription, describe_plant
from coop_drake.config.scenario import Scenario, ScenarioError
from coop_drake.errors import ConfigurationError, UnreachableGraspError
from coop_drake.plant.cooperative_plant import CooperativePlant, arm_controller_plant

__all__ = [
    "InitialConfiguration",
    "UnreachableGraspError",
    "solve_arm_ik",
    "solve_tool_ik",
    "solve_initial_configuration",
    "set_initial_configuration",
    "grasp_mismatch",
    "POSITION_TOLERANCE",
    "ORIENTATION_TOLERANCE",
]

POSITION_TOLERANCE = 1e-6  # m
ORIENTATION_TOLERANCE = 1e-6  # rad


@dataclass
class InitialConfiguration:
    """Result of :func:`solve_initial_configuration`.

    Attributes:
        q: stacked arm positions [q_1; ...; q_k] (n).
        q_arms: per-arm positions.
        X_WLoad: the load pose the grasps were solved for.
        position_errors: per arm, |p_WTool - p_WGrasp| (m).
        orientation_errors: per arm, angle of R_WTool^T R_WGrasp (rad).
    """

    q: np.ndarray
    q_arms: list[np.ndarray]
    X_WLoad: RigidTransform
    position_errors: np.ndarray
    orientation_errors: np.ndarray

    @property
    def max_position_error(self) -> float:
        return float(np.max(self.position_errors))

    @property
    def max_orientation_error(self) -> float:
        return float(np.max(self.orientation_errors))


def _pose_error(X_WT: RigidTransform, X_WG: RigidTransform) -> tuple[np.ndarray, float, float]:
    """Returns the 6-vector error [dp; dtheta] (world) taking T to G, and its norms."""
    dp = X_WG.translation() - X_WT.translation()
    R_err = X_WG.rotation() @ X_WT.rotation().inverse()
    aa = R_err.ToAngleAxis()
    dth = aa.axis() * aa.angle()
    return np.concatenate([dp, dth]), float(np.linalg.norm(dp)), float(abs(aa.angle()))


def _newton_refine(plant, context, tool_frame, X_WG, q, lower, upper, iters=20):
    """Damped least-squares Newton steps on the exact tool pose error."""
    for _ in range(iters):
        plant.SetPositions(context, q)
        X_WT = tool_frame.CalcPoseInWorld(context)
        e, ep, eo = _pose_error(X_WT, X_WG)
        if ep < 1e-12 and eo < 1e-12:
            break
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kQDot, tool_frame, np.zeros(3), plant.world_frame(), plant.world_frame()
        )
        J = np.vstack([J[3:], J[:3]])  # [v; w] rows
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(6), e)
        q = np.clip(q + dq, lower, upper)
    plant.SetPositions(context, q)
    _, ep, eo = _pose_error(tool_frame.CalcPoseInWorld(context), X_WG)
    return q, ep, eo


def solve_tool_ik(
    arm_plant,
    X_WTool: RigidTransform,
    q_nominal=None,
    *,
    tool_body: str = "tool",
    name: str | None = None,
    num_restarts: int = 8,
    seed: int = 0,
) -> tuple[np.ndarray, float, float]:
    """Solves an arm's joints so that its tool frame is at X_WTool (any arm plant).

    Drake ``InverseKinematics`` on the arm's own plant (e.g. a controller arm plant
    from :func:`~coop_drake.plant.arm_model.arm_controller_plants`) with position and
    orientation constraints, a quadratic cost to the nominal posture and the joint
    limits, then damped Newton steps on the exact pose error.

    Args:
        arm_plant: a finalized plant holding the arm alone, its base welded.
        X_WTool: the required tool pose in the world.
        q_nominal: (n,) the nominal posture (cost target and first initial guess);
            zeros if None.
        tool_body: the name of the tool body in arm_plant.
        name: the arm's name in messages (default: the model instance's name).
        num_restarts: extra random initial guesses tried if the nominal one fails
            (or to find solutions nearer the nominal posture).
        seed: seed of the restarts.

    Returns:
        (q, position_error, orientation_error), the solution nearest the nominal
        posture among those that close the chain.

    Raises:
        ConfigurationError: q_nominal of the wrong size; no tool body of that name.
        UnreachableGraspError: naming the arm, if no solution closes the chain
            within the tolerances and the joint limits.
    """
    plant = arm_plant
    if not plant.HasBodyNamed(tool_body):
        arm = "" if name is None else f" of arm {name!r}"
        raise ConfigurationError(f"the arm plant{arm} has no tool body {tool_body!r}")
    tool_frame = plant.GetBodyByName(tool_body).body_frame()
    if name is None:
        name = plant.GetModelInstanceName(tool_frame.model_instance())
    n = plant.num_positions()
    q_nom = np.zeros(n) if q_nominal is None else np.asarray(q_nominal, dtype=float)
    if q_nom.shape != (n,):
        raise ConfigurationError(f"arm {name!r}: q_nominal has {q_nom.size} entries but the arm has {n} joints")
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(seed)
    guesses = [np.clip(q_nom, lower, upper)]
    lo_f = np.where(np.isfinite(lower), lower, -np.pi)
    hi_f = np.where(np.isfinite(upper), upper, np.pi)
    for _ in range(num_restarts):
        guesses.append(np.clip(q_nom + 0.5 * rng.uniform(lo_f - q_nom, hi_f - q_nom), lower, upper))

    best, best_err = None, (np.inf, np.inf)
    for attempt, q_guess in enumerate(guesses):
        ik = InverseKinematics(plant, context, with_joint_limits=True)
        qv = ik.q()
        p = X_WTool.translation()
        ik.AddPositionConstraint(tool_frame, np.zeros(3), plant.world_frame(), p - 1e-9, p + 1e-9)
        ik.AddOrientationConstraint(plant.world_frame(), X_WTool.rotation(), tool_frame, RotationMatrix(), 1e-9)
        ik.prog().AddQuadraticErrorCost(np.eye(n), q_nom, qv)
        ik.prog().SetInitialGuess(qv, q_guess)
        result = Solve(ik.prog())
        q = result.GetSolution(qv)
        q, ep, eo = _newton_refine(plant, context, tool_frame, X_WTool, q, lower, upper)
        ok = ep < POSITION_TOLERANCE and eo < ORIENTATION_TOLERANCE
        if ok:
            if best is None or np.linalg.norm(q - q_nom) < np.linalg.norm(best - q_nom) - 1e-9:
                best, best_err = q, (ep, eo)
            if attempt == 0:
                break  # the nominal seed succeeded: nearest to the nominal posture
        elif best is None and (ep, eo) < best_err:
            best_err = (ep, eo)
    if best is None:
        raise UnreachableGraspError(
            f"arm {name!r}: grasp unreachable: tool frame cannot reach {X_WTool.translation().round(4).tolist()} "
            f"with the required orientation within the joint limits (best error {best_err[0]:.3g} m, "
            f"{best_err[1]:.3g} rad after {len(guesses)} attempts)"
        )
    return best, best_err[0], best_err[1]


def solve_arm_ik(
    scenario: Scenario | PlantDescription,
    i: int,
    X_WGrasp: RigidTransform,
    plant=None,
    num_restarts: int = 8,
    seed: int = 0,
) -> tuple[np.ndarray, float, float]:
    """Solves arm i's joints so its tool frame is at X_WGrasp (:func:`solve_tool_ik` on
    the scenario's arm: its controller plant, nominal posture, tool body and name).

    Args:
        scenario: the scenario, or its :class:`~coop_drake.config.plant_description.PlantDescription`.
        i: arm index.
        X_WGrasp: the required tool pose in the world.
        plant: arm i's controller plant (built if None).
        num_restarts: extra random initial guesses tried if the nominal one fails
            (or to find solutions nearer the nominal posture).
        seed: seed of the restarts.

    Returns:
        (q_i, position_error, orientation_error), the solution nearest the
        nominal posture among those that close the chain.

    Raises:
        ScenarioError: nominal_q of the wrong size.
        UnreachableGraspError: naming the arm, if no solution closes the chain
            within the tolerances and the joint limits.
    """
    description = describe_plant(scenario, validate=False)
    arm = description.arms[i]
    if plant is None:
        plant = arm_controller_plant(description, i)
    n = plant.num_positions()
    q_nom = arm.nominal_q if len(arm.nominal_q) else np.zeros(n)
    if q_nom.shape != (n,):
        raise ScenarioError(f"arm {arm.name!r}: nominal_q has {q_nom.size} entries but the arm has {n} joints")
    return solve_tool_ik(plant, X_WGrasp, q_nom, tool_body=arm.tool_body, name=arm.name,
                         num_restarts=num_restarts, seed=seed)


def solve_initial_configuration(scenario: Scenario | PlantDescription, X_WLoad: RigidTransform | None = None,
                                arm_plants=None) -> InitialConfiguration:
    """Solves every arm's joints so each tool frame coincides with its grasp frame.

    Args:
        scenario: the scenario, or its :class:`~coop_drake.config.plant_description.PlantDescription`.
        X_WLoad: load pose; the scenario's ``load.initial_pose`` if None.
        arm_plants: per arm, its controller plant (built if None; a
            :class:`~coop_drake.plant.cooperative_plant.CooperativePlant` holds them).

    Raises:
        UnreachableGraspError: naming the first arm that cannot reach its grasp.
    """
    description = describe_plant(scenario, validate=False)
    if X_WLoad is None:
        X_WLoad = description.X_WLoad
    q_arms, ep, eo = [], [], []
    for i, arm in enumerate(description.arms):
        X_WG = X_WLoad @ arm.X_LoadTool
        q, e_p, e_o = solve_arm_ik(description, i, X_WG, plant=None if arm_plants is None else arm_plants[i])
        q_arms.append(q)
        ep.append(e_p)
        eo.append(e_o)
    return InitialConfiguration(
        q=np.concatenate(q_arms),
        q_arms=q_arms,
        X_WLoad=X_WLoad,
        position_errors=np.asarray(ep),
        orientation_errors=np.asarray(eo),
    )


def set_initial_configuration(handle: CooperativePlant, plant_context, config: InitialConfiguration) -> None:
    """Sets arm and load positions in a plant context, and zero velocities."""
    plant = handle.plant
    plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
    plant.SetFreeBodyPose(plant_context, handle.load_body, config.X_WLoad)
    handle.set_arm_positions(plant_context, config.q)


def grasp_mismatch(handle: CooperativePlant, plant_context) -> tuple[np.ndarray, np.ndarray]:
    """Returns per-arm (position, orientation) mismatch of the closed chains.

    The mismatch between arm i's tool frame and its grasp frame on the load
    (X_WLoad X_LoadTool_i), in m and rad, in the given plant context.
    """
    X_WL = handle.load_pose(plant_context)
    ep, eo = [], []
    for i in range(handle.k):
        _, a, b = _pose_error(handle.tool_pose(plant_context, i), X_WL @ handle.X_LoadTool[i])
        ep.append(a)
        eo.append(b)
    return np.asarray(ep), np.asarray(eo)
