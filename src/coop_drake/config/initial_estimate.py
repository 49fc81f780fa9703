"""The scenario's ``controller.initial_estimate``: how wrong the controller's initial parameter estimates are.

:class:`InitialEstimateConfig` scales the true parameters of the arms and the load into
P̂_r(0) and P̂_o(0) (eqs. 46, 47 start from them) and checks that every estimated body
stays a rigid body (:mod:`coop_drake.dynamics.inertial_parameters`).
"""

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from coop_drake.dynamics.inertial_parameters import load_parameter_violation, robot_parameter_violations
from coop_drake.dynamics.robot_parameters import BODY_PARAMETER_COUNT, ArmParameterLayout
from coop_drake.errors import ParameterEstimateError

#: The open interval of ``initial_estimate.arm_error``: each arm body's factor
#: 1 ± arm_error must stay positive (an arm has >= 6 moving bodies, so both signs occur).
ARM_ERROR_RANGE = (-1.0, 1.0)
#: ``load_mass_error`` and ``load_inertia_error`` must be above this (factor 1 + error > 0).
LOAD_ERROR_LOWER_BOUND = -1.0


@dataclasses.dataclass
class InitialEstimateConfig:
    """How wrong the controller's initial parameter estimates are.

    The estimates start from the true values scaled per body: arm body j gets the
    factor 1 + arm_error·(−1)^j (all 10 parameters of the body, so each estimated
    body is a uniformly scaled copy: mass, COM and inertia stay those of a rigid
    body as long as the factor is positive); likewise the armature of the j-th
    armature joint and the friction of the j-th friction joint get the factor
    1 + arm_error·(−1)^j; the load's mass is scaled by
    1 + load_mass_error and its inertia by 1 + load_inertia_error.

    Allowed values (:meth:`check`): −1 < arm_error < 1 (a factor ≤ 0 would make a
    body's mass and inertia zero or negative), load_mass_error > −1 and
    load_inertia_error > −1. :meth:`robot_parameters` and :meth:`load_parameters`
    also check that every estimated body is physically valid (mass > 0, inertia
    about the COM positive definite and satisfying the triangle inequality,
    :mod:`coop_drake.dynamics.inertial_parameters`).

    Attributes:
        arm_error: relative error of every arm body, armature and friction (e.g. 0.3 for ±30 %).
        load_mass_error: relative error of the load mass (e.g. -0.5).
        load_inertia_error: relative error of the load inertia (e.g. 0.5).
    """

    arm_error: float = 0.3
    load_mass_error: float = -0.5
    load_inertia_error: float = 0.5

    def check(self) -> None:
        """Raises ParameterEstimateError, naming the field and its allowed range, for a
        value that cannot give physically valid estimates (see the class docstring)."""
        lo, hi = ARM_ERROR_RANGE
        if not math.isfinite(self.arm_error):
            raise ParameterEstimateError(
                f"controller.initial_estimate.arm_error must be a finite number in ({lo:g}, {hi:g}), "
                f"got {self.arm_error}")
        if not lo < self.arm_error < hi:
            raise ParameterEstimateError(
                f"controller.initial_estimate.arm_error must be in ({lo:g}, {hi:g}), got {self.arm_error:g}: "
                f"arm body j is scaled by 1 + arm_error·(−1)^j, which would be {1 - abs(self.arm_error):g} for every "
                f"{'odd' if self.arm_error > 0 else 'even'}-numbered body of every arm (its mass and inertia ≤ 0)"
            )
        for name in ("load_mass_error", "load_inertia_error"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > LOAD_ERROR_LOWER_BOUND):
                what = "mass" if name == "load_mass_error" else "inertia"
                raise ParameterEstimateError(
                    f"controller.initial_estimate.{name} must be > {LOAD_ERROR_LOWER_BOUND:g}, got {value:g}: "
                    f"the load's {what} is scaled by 1 + {name} = {1 + value:g}, and a rigid body's {what} "
                    "must stay positive"
                )

    def arm_factors(self, bodies: int) -> np.ndarray:
        """The (bodies,) factors 1 + arm_error·(−1)^j of an arm's bodies j = 0, 1, …"""
        signs = np.where(np.arange(bodies) % 2 == 0, 1.0, -1.0)
        return 1.0 + self.arm_error * signs

    def robot_parameters(self, true_per_arm: list[np.ndarray], layouts: Sequence[ArmParameterLayout] | None = None,
                         arm_names=None, body_names=None) -> np.ndarray:
        """P̂_r(0) from the true per-arm parameter vectors.

        Args:
            true_per_arm: each arm's true parameters, in the layout of ``layouts[i]``.
            layouts: each arm's :class:`~coop_drake.dynamics.robot_parameters.ArmParameterLayout`;
                default: 10 per body, nothing else.
            arm_names: the arms' names, for messages (default ``arm 0``, …).
            body_names: per arm, its bodies' names, for messages (default ``body j``).

        Raises:
            ParameterEstimateError: an estimated body is not a rigid body (mass ≤ 0,
                inertia not positive definite or violating the triangle inequality);
                the message names the arm, the body, its factor and the allowed range
                of ``controller.initial_estimate.arm_error``.
        """
        out = []
        for i, pi in enumerate(true_per_arm):
            pi = np.asarray(pi, dtype=float)
            if layouts is None or not layouts[i].has_joint_terms:
                b = pi.size // BODY_PARAMETER_COUNT
                estimate = (pi.reshape(b, BODY_PARAMETER_COUNT) * self.arm_factors(b)[:, None]).reshape(-1)
            else:
                layout = layouts[i]
                layout.split(pi)  # checks the size
                b = layout.num_bodies
                signs = np.where(layout.alternating_index() % 2 == 0, 1.0, -1.0)
                estimate = pi * (1.0 + self.arm_error * signs)
            factors = self.arm_factors(b)
            bodies = slice(0, b * BODY_PARAMETER_COUNT)
            massless = ~np.any(pi[bodies].reshape(b, BODY_PARAMETER_COUNT), axis=1)
            for j, reason in robot_parameter_violations(estimate[bodies], massless=massless):
                arm = f"arm {arm_names[i]!r}" if arm_names is not None else f"arm {i}"
                body = f"body {body_names[i][j]!r} (body {j})" if body_names is not None else f"body {j}"
                if factors[j] > 0:  # a positive factor keeps a valid body valid: the model's own is not
                    raise ParameterEstimateError(f"{arm}, {body}: the model's inertial parameters are not a rigid "
                                                 f"body's: {reason}")
                lo, hi = ARM_ERROR_RANGE
                raise ParameterEstimateError(
                    f"controller.initial_estimate.arm_error = {self.arm_error:g} gives {arm}, {body} the factor "
                    f"{factors[j]:g} and a physically invalid estimate: {reason}; allowed: {lo:g} < arm_error < {hi:g}"
                )
            out.append(estimate)
        return np.concatenate(out)

    def load_parameters(self, true_load: np.ndarray) -> np.ndarray:
        """P̂_o(0) from the true [m, Ixx, Iyy, Izz, Ixy, Ixz, Iyz].

        Raises:
            ParameterEstimateError: the estimate is not a rigid body; the message
                names the field (load_mass_error or load_inertia_error) and its range.
        """
        est = np.array(true_load, dtype=float)
        est[0] *= 1.0 + self.load_mass_error
        est[1:] *= 1.0 + self.load_inertia_error
        reason = load_parameter_violation(est)
        if reason:
            name = "load_mass_error" if not est[0] > 0 else "load_inertia_error"
            raise ParameterEstimateError(
                f"controller.initial_estimate.{name} = {getattr(self, name):g} gives the load a physically invalid "
                f"estimate: {reason}; allowed: {name} > {LOAD_ERROR_LOWER_BOUND:g}"
            )
        return est

