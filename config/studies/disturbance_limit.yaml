# How much disturbance partitioned PD takes before PID is needed, per gain: the disturbance
# amplitude on a log grid x natural frequency x PD/PID, exact model. 31 x 5 x 2 = 310 trials.
#   biped_study config/studies/disturbance_limit.yaml -o runs/disturbance_limit
name: disturbance_limit
description: >-
  The nonlinear disturbance tau_d = a (1 + 0.5 sin q) on every joint, a from 1e-6 to 0.1 N m,
  under PD and PID (K_i = 1e5 1/s^3) at five natural frequencies (zeta = 1, 1 kHz), exact
  model.
axes:
  disturbance_amplitude: {low: 1.0e-6, high: 0.1, num: 31, log: true}   # N m
  natural_frequency_hz: [5.0, 10.0, 20.0, 40.0, 65.0]                   # Hz
  integral_gain: [0.0, 1.0e5]                                           # 1/s^3
