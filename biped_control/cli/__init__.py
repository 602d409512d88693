"""
The command-line tools, one module per executable (its `main`).

`bag_recorder`, `topic_echo`, `biped_launch` (:mod:`.launch`) and `biped_workspace`
(:mod:`.workspace`). They use the core and the ROS layer; nothing imports them.
`biped_report` lives in biped_sim (:mod:`biped_sim.report_cli`): its ``--study`` runs the
simulator, and biped_control does not import biped_sim.
"""
