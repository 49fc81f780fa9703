# Default scenario: two KUKA iiwa 14 facing each other on the x axis (bases 1.2 m
# apart) hold a 5 kg box (0.30 x 0.20 x 0.15 m) at its two end faces, tool z axes
# pointing into the faces, tool x axes pointing down. In the nominal posture
# (elbow up, q4 = -70 deg, wrist q6 = 25 deg) the box can be moved +-0.15 m and
# +-20 deg about every axis within the joint limits (margin >= 0.4 rad).
name: two_iiwa_box
description: two iiwa14 facing each other holding a 5 kg box at its end faces
time_step: 0.001
gravity: [0.0, 0.0, -9.81]
load:
  model: box_load.sdf
  body: load
  initial_pose: {xyz: [0.0, 0.0, 0.95], rpy_deg: [0.0, 0.0, 0.0]}
arms:
  - name: left
    model: iiwa14.sdf
    base_pose: {xyz: [-0.6, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
    grasp_pose: {xyz: [-0.15, 0.0, 0.0], rpy_deg: [0.0, 90.0, 0.0]}
    nominal_q: [0.0, -0.089, 0.0, -1.216, 0.0, 0.443, 0.0]
  - name: right
    model: iiwa14.sdf
    base_pose: {xyz: [0.6, 0.0, 0.0], rpy_deg: [0.0, 0.0, 180.0]}
    grasp_pose: {xyz: [0.15, 0.0, 0.0], rpy_deg: [0.0, 90.0, 180.0]}
    nominal_q: [0.0, -0.089, 0.0, -1.216, 0.0, 0.443, 0.0]
duration: 6.0
# The adaptive law (eqs. 33-47, 88). Per-joint lists apply to each arm.
controller:
  gamma: 2.0                     # 1/s, v_o = xdot_d - gamma e (34)
  mu: -2.0                       # null-space gain of v_r (33); < 0 descends H (Prop. 5)
  joint_damping: [40.0, 40.0, 20.0, 20.0, 8.0, 4.0, 2.0]   # K_r diagonal, N m s/rad
  load_damping: [60.0, 60.0, 60.0, 6.0, 6.0, 6.0]         # K_o diagonal
  robot_adaptation: [0.5, 0.05, 0.005]   # Gamma_r^-1 per [mass, first moment, inertia]
  load_adaptation: [2.0, 0.02]           # Gamma_o^-1 per [mass, inertia]
  force_integral_gain: [0.5, 0.5, 0.5, 0.0, 0.0, 0.0]     # K_f diagonal per arm (45)
  internal_force:                # F_I,d per arm, [f; eta] in the load frame: a 10 N squeeze
    - [10.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    - [-10.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  redundancy_weight: [1.0]       # M_h diagonal (88); q_c defaults to nominal_q
  weighting: {kind: capped, lam: 1.0, cap_time: 3.0, blend_time: 1.0}
  initial_estimate: {arm_error: 0.3, load_mass_error: -0.5, load_inertia_error: 0.5}
  model_armature: auto           # armature I_a,j in P_r for the joints whose model declares a rotor inertia
  model_friction: auto           # viscous friction b_j in P_r for the joints whose model declares damping
# Desired load motion relative to the initial pose: a minimum-jerk move, then a hold.
trajectory:
  kind: point_to_point
  displacement: [0.08, 0.05, 0.06]   # m, world
  rotation_deg: [8.0, -6.0, 10.0]    # world rotation vector, degrees
  move_time: 2.5
