# The paper's discussion (sections VII-VIII) as a grid: controller model mass error x
# disturbance, PD against PID. 13 x 11 x 2 = 286 trials of the sweep and a 2 s hold
# (`make study`).
#   biped_study config/studies/paper_grid.yaml -o runs/paper_grid
name: paper_grid
description: >-
  Model mismatch (controller link masses x0.7..x1.3) and a nonlinear disturbance
  tau_d = a (1 + 0.5 sin q) on every joint, under partitioned PD and under PID
  (K_i = 1e5 1/s^3), at the configured gains (f_n = 10 Hz, zeta = 1, 1 kHz).
axes:
  model_mass_scale: {low: 0.7, high: 1.3, num: 13}
  disturbance_amplitude: [0.0, 1.0e-4, 2.0e-4, 5.0e-4, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1]   # N m
  integral_gain: [0.0, 1.0e5]   # 1/s^3
