"""Dynamics: arm chains, their kinematics, the regressors and redundancy resolution.

* ``arm_chain`` — the plain-array description of an arm (:class:`ArmChain`) and of a
  batch of k arms (:class:`ArmSet`).
* ``arm_set_state`` — the batched numpy engine at one state (:class:`ArmSetState`):
  forward kinematics, point Jacobians and their rates, Y_r P̂ and Y_rᵀ s (eq. 17) by a
  Christoffel-polarised Newton–Euler pass. The reference.
* ``spatial_algebra`` — Pluecker transforms, spatial inertia and the engine's constant
  tensors.
* ``compiled_chain`` — the same kinematics and regressor products as numba kernels.
* ``robot_parameters`` — the layout of P_r: 10 per body, then armatures I_a,j and
  viscous frictions b_j of the chosen joints (their columns a_j, v_j of Y_r).
* ``robot_regressor`` (P4, eq. 17), ``load_regressor`` (P3, P5, eqs. 5–8, 18).
* ``redundancy`` — J⁺, P_J, N_J and their rates, H_i (eqs. 21–26, 33, 88).
* ``load_identification`` — batch identification of P_o from the load's measured wrench
  and motion (the momentum form of eqs. 5–8 through a first-order filter, weighted LS,
  its excitation, the consistent projection); ``load_change`` — a change of the load's
  mass within a record (issue 26).

Imports :mod:`coop_drake.numerics` and :mod:`coop_drake.geometry`; no pydrake (arm
chains are read from a plant by :mod:`coop_drake.plant.arm_model`).
"""
