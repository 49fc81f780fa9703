# A 2-D gain grid on two_iiwa_box: the load-pose gain gamma of v_o = xdot_d - gamma e (34)
# against the null-space gain mu of v_r (33), 4 x 4 = 16 trials of 3 s.
#   coop-drake sweep gain_grid --plot          (heat map of the RMS position error)
#   coop-drake tune gain_grid --trials 30      (the tune: section below)
description: gamma x mu grid on two_iiwa_box (3 s runs)
scenario: two_iiwa_box
duration: 3.0
axes:
  controller.gamma: [1.0, 2.0, 4.0, 8.0]
  controller.mu: {grid: [-4.0, -0.5], num: 4}
timeout_s: 300
plot: {metric: rms_position_error_m, x: controller.gamma, y: controller.mu}
tune:
  metric: rms_position_error_m
  direction: minimize
  parameters:
    controller.gamma: {low: 0.5, high: 8.0, log: true}
    controller.mu: {low: -4.0, high: -0.1}
    controller.force_integral_gain[0]: {low: 0.0, high: 2.0}
  constraints:
    completed: true
    no_torque_saturation: true
    below: {max_internal_force_error_N: 20.0}
  seed: 0
