# 3 KUKA iiwa 14 at 120 deg around a 4 kg round plate (radius 0.25 m, 0.03 m
# thick): bases on a circle of radius 0.70 m, each facing the centre; each grasps
# the rim with its tool z axis pointing to the plate centre, tool x down.
name: three_iiwa_plate
description: 3 iiwa14 at 120 deg around a 4 kg plate
time_step: 0.001
gravity: [0.0, 0.0, -9.81]
load:
  model: plate_load.sdf
  body: load
  initial_pose: {xyz: [0.0, 0.0, 0.95], rpy_deg: [0.0, 0.0, 0.0]}
arms:
  - name: arm_a
    model: iiwa14.sdf
    base_pose: {xyz: [-0.700000, 0.000000, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
    grasp_pose: {xyz: [-0.250000, 0.000000, 0.0], rpy_deg: [0.0, 90.0, 0.0]}
    nominal_q: [0.0, -0.089, 0.0, -1.216, 0.0, 0.443, 0.0]
  - name: arm_b
    model: iiwa14.sdf
    base_pose: {xyz: [0.350000, -0.606218, 0.0], rpy_deg: [0.0, 0.0, 120.0]}
    grasp_pose: {xyz: [0.125000, -0.216506, 0.0], rpy_deg: [0.0, 90.0, 120.0]}
    nominal_q: [0.0, -0.089, 0.0, -1.216, 0.0, 0.443, 0.0]
  - name: arm_c
    model: iiwa14.sdf
    base_pose: {xyz: [0.350000, 0.606218, 0.0], rpy_deg: [0.0, 0.0, -120.0]}
    grasp_pose: {xyz: [0.125000, 0.216506, 0.0], rpy_deg: [0.0, 90.0, -120.0]}
    nominal_q: [0.0, -0.089, 0.0, -1.216, 0.0, 0.443, 0.0]
duration: 6.0
controller:
  gamma: 2.0
  mu: -2.0
  joint_damping: [40.0, 40.0, 20.0, 20.0, 8.0, 4.0, 2.0]
  load_damping: [60.0, 60.0, 60.0, 6.0, 6.0, 6.0]
  robot_adaptation: [0.5, 0.05, 0.005]
  load_adaptation: [2.0, 0.02]
  force_integral_gain: [0.5, 0.5, 0.5, 0.0, 0.0, 0.0]
  internal_force:                # an 8 N radial squeeze towards the plate centre (load frame)
    - [8.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    - [-4.0, 6.928203, 0.0, 0.0, 0.0, 0.0]
    - [-4.0, -6.928203, 0.0, 0.0, 0.0, 0.0]
  weighting: {kind: capped, lam: 1.0, cap_time: 3.0, blend_time: 1.0}
  initial_estimate: {arm_error: 0.3, load_mass_error: -0.5, load_inertia_error: 0.5}
# One figure-eight in the vertical y-z plane with a wobble about x, then a hold.
trajectory:
  kind: periodic
  shape: figure_eight
  amplitude: 0.06
  period: 4.0
  cycles: 1.0
  plane_axes: [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
  wobble_deg: 8.0
  wobble_axis: [1.0, 0.0, 0.0]
