# The ROS pipeline (planner, controller, plant in lockstep, one ROS_DOMAIN_ID per trial)
# against the in-process loop: run this spec, then the same with --engine closed_loop, and
# compare the tables. Four trials of the paper's discussion.
#   biped_study config/studies/pipeline_check.yaml -o runs/pipeline_check
#   biped_study config/studies/pipeline_check.yaml -o runs/pipeline_check_ref --engine closed_loop
name: pipeline_check
description: >-
  Mass mismatch and PD against PID on the ROS pipeline, for comparison with the in-process
  loop.
engine: pipeline
axes:
  model_mass_scale: [0.8, 1.2]
  integral_gain: [0.0, 1.0e5]   # 1/s^3
