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
