"""Non-adaptive baseline controllers with the ports of the adaptive controller.

A baseline is the :class:`~coop_drake.systems.controller.AdaptiveCooperativeController`
system holding another law (``law=``, a controller kind of
:mod:`coop_drake.law.controller_kinds`; the simulation builds it from ``controller.kind``):
the same input ports (``arm_state``, ``desired_load_state``, ``measured_wrenches``), the
same output ports with the same typed getters (``get_actuation_output_port()`` …), the
same input checks, and the same state-only half of the law (Jacobians, pseudo-inverses,
grasp matrix: the compiled ``measure``). What differs is the torque (the laws are in
:mod:`coop_drake.law.controller_kinds`, their math in :mod:`coop_drake.law.baseline_laws`)
and what some outputs mean:

==========================  =====================================================
output                       in a baseline
==========================  =====================================================
actuation                    the baseline's τ
load_pose_error              e of eq. (29) (arm 1's kinematics), as in the law
reference_velocity           the joint velocity tracked (PD: q̇_d of the IK;
                             impedance: J_e⁺ of the desired tool twists;
                             computed torque: v_r of eq. 33)
velocity_error               q̇ − reference_velocity
weighted_velocity_error      w_t · velocity_error (eq. 36's ρ_r with weight)
load_velocity_error          ẋ − ẋ_d (computed torque: ẋ − v_o)
parameter_estimates          the nominal P̂ (constant: nothing adapts)
internal_force_integral      ∫e_f (integrated but used only by computed torque)
internal_force_error,        as in the adaptive controller (state-only half)
null_space_residual, …
weight                       [1, 0] (computed torque: the law's w_t)
==========================  =====================================================

The continuous state is the adaptive controller's [P̂_r; P̂_o; ∫e_f] (P̂ frozen: its
rate is zero) followed by the baseline's own: q_d (PD), ∫e (computed torque), nothing
(impedance).

The classes below build that system from a baseline's gains directly (as the adaptive
controller is built, plus the baseline's keyword arguments); they add nothing else.
"""


from __future__ import annotations

from coop_drake.law.controller_kinds import CartesianImpedanceLaw, ComputedTorqueIntegralLaw, JointPdGravityLaw
from coop_drake.systems.controller import AdaptiveCooperativeController


class JointPdGravityController(AdaptiveCooperativeController):
    """The controller system running :class:`~coop_drake.law.controller_kinds.JointPdGravityLaw`
    (joint PD toward a resolved-rate IK, nominal gravity compensation).

    Args:
        (as :class:`AdaptiveCooperativeController`), and the law's ``stiffness``,
        ``damping``, ``ik_gain`` and ``initial_posture``.
    """

    def __init__(self, *args, stiffness, damping, ik_gain: float, initial_posture, **kwargs):
        super().__init__(*args, law=JointPdGravityLaw(stiffness=stiffness, damping=damping, ik_gain=ik_gain,
                                                      initial_posture=initial_posture), **kwargs)


class CartesianImpedanceController(AdaptiveCooperativeController):
    """The controller system running :class:`~coop_drake.law.controller_kinds.CartesianImpedanceLaw`
    (per-arm Cartesian impedance, nominal gravity compensation, feed-forward squeeze).

    Args:
        (as :class:`AdaptiveCooperativeController`), and the law's ``stiffness``,
        ``damping``, ``null_stiffness`` and ``null_damping``.
    """

    def __init__(self, *args, stiffness, damping, null_stiffness, null_damping, **kwargs):
        super().__init__(*args, law=CartesianImpedanceLaw(stiffness=stiffness, damping=damping,
                                                          null_stiffness=null_stiffness, null_damping=null_damping),
                         **kwargs)


class ComputedTorqueIntegralController(AdaptiveCooperativeController):
    """The controller system running :class:`~coop_drake.law.controller_kinds.ComputedTorqueIntegralLaw`
    (the law with Γ⁻¹ = 0 and an integral of the load pose error; the gains must have zero
    adaptation, else ValueError).

    Args:
        (as :class:`AdaptiveCooperativeController`), and the law's ``integral_gain``.
    """

    def __init__(self, *args, integral_gain: float, **kwargs):
        super().__init__(*args, law=ComputedTorqueIntegralLaw(integral_gain=integral_gain), **kwargs)
