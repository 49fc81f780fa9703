"""The inertias the damping gains K_r, K_o of eq. (44) are designed and checked against.

:func:`nominal_inertia` reads, once per scenario, each arm's mass matrix M_i(q_nominal)
from its controller plant (Drake's ``CalcMassMatrix``, reflected rotor inertia
included), the arm's effort limits and joint names, and the load's isotropic inertia
bound. :meth:`NominalInertia.default_joint_damping` and
:meth:`NominalInertia.default_load_damping` turn them into the derived default
gains (:func:`coop_drake.law.gain_design.damping_from_inertia`);
:meth:`NominalInertia.step_bound_hints` says which arm joint or load axis a given
K_r, K_o puts at or beyond the explicit-step bound h·λ_max(M⁻¹K) < 2.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from coop_drake.errors import GainError
from coop_drake.law.gain_design import (
    EXPLICIT_STEP_BOUND,
    damping_from_inertia,
    explicit_step_ratio,
    load_inertia_bound,
)

__all__ = ["NominalInertia", "nominal_inertia", "arm_effort_limits", "arm_joint_names"]

def _joints_in_position_order(plant: MultibodyPlant) -> list:
    joints = [plant.get_joint(j) for j in plant.GetJointIndices() if plant.get_joint(j).num_velocities() > 0]
    return sorted(joints, key=lambda j: j.velocity_start())


def arm_joint_names(plant: MultibodyPlant) -> list[str]:
    """The names of an arm plant's movable joints, in its velocity order."""
    return [j.name() for j in _joints_in_position_order(plant)]


def arm_effort_limits(plant: MultibodyPlant) -> np.ndarray:
    """(n,) the effort limit of each of an arm plant's velocities (inf: unlimited or unactuated)."""
    limits = np.full(plant.num_velocities(), np.inf)
    for a in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(a)
        limits[actuator.joint().velocity_start()] = actuator.effort_limit()
    return limits


@dataclasses.dataclass(frozen=True)
class NominalInertia:
    """What the damping gains are designed and checked against, for one scenario.

    Attributes:
        arm_names: the arms, in the stacked order.
        joint_names: per arm, its joint names.
        mass_matrices: per arm, M_i(q_nominal) (n_i, n_i) of the arm alone.
        effort_limits: per arm, (n_i,) effort limits (inf: unlimited).
        load_mass: the load's mass (kg).
        load_rotational_inertia: (3, 3) its rotational inertia about its COM.
        time_step: the plant step h (s).
    """

    arm_names: tuple
    joint_names: tuple
    mass_matrices: tuple
    effort_limits: tuple
    load_mass: float
    load_rotational_inertia: np.ndarray
    time_step: float

    @property
    def load_inertia(self) -> np.ndarray:
        """(6, 6) diag(m, m, m, I_min, I_min, I_min): the load's inertia at any orientation
        (:func:`~coop_drake.law.gain_design.load_inertia_bound`; GainError if it is singular)."""
        return load_inertia_bound(self.load_mass, self.load_rotational_inertia)

    def default_joint_damping(self) -> np.ndarray:
        """(n,) the derived K_r diagonal, arm by arm (stacked order).

        Raises:
            GainError: naming the arm whose mass matrix admits no stable explicit
                damping (e.g. a joint that moves no inertia).
        """
        return np.concatenate([
            damping_from_inertia(M, self.time_step, tau, name=f"arm {name!r}: mass matrix at the nominal posture")
            for name, M, tau in zip(self.arm_names, self.mass_matrices, self.effort_limits)
        ])

    def default_load_damping(self) -> np.ndarray:
        """(6,) the derived K_o diagonal: [ω m ×3, ω I_min ×3] with ω = min(c_h/h, ω_v)."""
        return damping_from_inertia(self.load_inertia, self.time_step, name="load inertia")

    def step_bound_hints(self, K_r, K_o) -> list[str]:
        """One sentence per arm (and the load) where h·λ_max(M⁻¹K) ≥ 2; empty when none.

        The arms are taken alone at their nominal postures and the load alone (the
        closed chain has more inertia, so a violation here is a warning, not a proof
        of instability; no violation anywhere means the closed chain meets the bound).

        Args:
            K_r: (n, n) the joint damping in use.
            K_o: (6, 6) the load damping in use.
        """
        hints = []
        K_r = np.asarray(K_r, dtype=float)
        start = 0
        for name, joints, M in zip(self.arm_names, self.joint_names, self.mass_matrices):
            stop = start + len(joints)
            block = K_r[start:stop, start:stop]
            start = stop
            try:
                ratio, j, per_joint = explicit_step_ratio(M, block, self.time_step)
            except GainError:
                hints.append(f"arm {name!r}: its mass matrix at the nominal posture is singular (a joint that "
                             "moves no inertia), so the bound cannot be checked; damping there rests on the load")
                continue
            if ratio >= EXPLICIT_STEP_BOUND:
                hints.append(
                    f"arm {name!r} joint {j + 1} ({joints[j]}): h·λ_max(M⁻¹K_r) = {ratio:.3g} ≥ 2 at the nominal "
                    f"posture (h·K/I_eff = {per_joint[j]:.3g} on that joint): lower controller.joint_damping "
                    "or leave it out to derive it"
                )
        try:
            ratio, j, _ = explicit_step_ratio(self.load_inertia, K_o, self.time_step)
        except GainError:
            return hints + ["load: its rotational inertia is singular, so the bound cannot be checked; "
                            "controller.load_damping's rotation part rests on the arms' inertia"]
        if ratio >= EXPLICIT_STEP_BOUND:
            part = ("translation", f"m = {self.load_inertia[0, 0]:.3g} kg") if j < 3 else (
                "rotation", f"smallest principal inertia {self.load_inertia[3, 3]:.3g} kg·m²")
            hints.append(
                f"load {part[0]}: h·λ_max(M_o⁻¹K_o) = {ratio:.3g} ≥ 2 ({part[1]}, any orientation): lower "
                "controller.load_damping or leave it out to derive it"
            )
        return hints


def nominal_inertia(
    arm_plants: list,
    arm_names: list[str],
    nominal_q: list,
    time_step: float,
    load_mass: float,
    load_rotational_inertia,
) -> NominalInertia:
    """Reads the arms' mass matrices at their nominal postures and the load's inertia bound.

    Args:
        arm_plants: per arm, its controller plant (``arm_controller_plant``).
        arm_names: per arm, its name.
        nominal_q: per arm, (n_i,) its nominal posture.
        time_step: the plant step h (s).
        load_mass: the load's mass (kg).
        load_rotational_inertia: (3, 3) the load's rotational inertia about its COM.
    """
    mass_matrices = []
    for plant, q in zip(arm_plants, nominal_q):
        context = plant.CreateDefaultContext()
        plant.SetPositions(context, np.asarray(q, dtype=float))
        mass_matrices.append(plant.CalcMassMatrix(context))
    return NominalInertia(
        arm_names=tuple(arm_names),
        joint_names=tuple(tuple(arm_joint_names(p)) for p in arm_plants),
        mass_matrices=tuple(mass_matrices),
        effort_limits=tuple(arm_effort_limits(p) for p in arm_plants),
        load_mass=float(load_mass),
        load_rotational_inertia=np.array(load_rotational_inertia, dtype=float),
        time_step=float(time_step),
    )
