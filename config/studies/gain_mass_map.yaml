# Where computed torque holds 1 mrad: natural frequency x controller model mass error,
# partitioned PD as in the paper. 30 x 41 = 1,230 trials.
#   biped_study config/studies/gain_mass_map.yaml -o runs/gain_mass_map
name: gain_mass_map
description: >-
  Tracking error of the paper's sweep over the closed-loop natural frequency (2..120 Hz,
  zeta = 1, 1 kHz: Jury's limit is 131.85 Hz) and the error of the controller's link masses
  (x0.7..x1.3), PD.
axes:
  natural_frequency_hz: {low: 2.0, high: 120.0, num: 30, log: true}   # Hz
  model_mass_scale: {low: 0.7, high: 1.3, num: 41}
