# Where the sampled loop goes unstable, at 1 kHz and at 500 Hz, against Jury's analytic limit
# (biped_control.control.gain_limit_hz): f_n drawn log-uniformly, 120 draws per timestep and
# damping ratio. 120 x 2 x 5 = 1,200 trials.
#   biped_study config/studies/stability_boundary.yaml -o runs/stability_boundary
name: stability_boundary
description: >-
  Stability of the closed loop on the paper's sweep over the natural frequency (30..400 Hz,
  drawn log-uniformly), at timesteps of 1 ms and 2 ms and five damping ratios, exact model.
axes:
  natural_frequency_hz: {low: 30.0, high: 400.0, log: true}   # Hz
  timestep: [0.001, 0.002]                                     # s, the plant's and the law's
  damping_ratio: [0.5, 0.7, 1.0, 1.5, 2.0]
samples: 120
