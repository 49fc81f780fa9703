# Robustness of the shipped gains of two_iiwa_box: the controller's initial load-mass
# estimate error (P_o(0) of (47)) x white noise on the measured wrist forces (N) x 3 seeds
# of that noise, 3 x 3 x 3 = 27 trials of 3 s.
#   coop-drake sweep robustness --plot
description: payload estimate error x wrench noise x seeds on two_iiwa_box (3 s runs)
scenario: two_iiwa_box
duration: 3.0
axes:
  controller.initial_estimate.load_mass_error: [-0.5, 0.0, 0.5]
  faults.wrench_noise_std[0]: [0.0, 1.0, 3.0]
repeats: 3
timeout_s: 300
plot:
  metric: max_internal_force_error_N
  x: faults.wrench_noise_std[0]
  y: controller.initial_estimate.load_mass_error
