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
