"""
The command-line tools, one module per executable (its `main`).

`bag_recorder`, `topic_echo`, `biped_launch` (:mod:`.launch`) and `biped_workspace`
(:mod:`.workspace`). They use the core and the ROS layer; nothing imports them.
`biped_report`, `biped_floating`, `biped_closed_loop` and `biped_study` live in
:mod:`biped_sim.cli`: they run the simulator, and biped_control does not import biped_sim.
Exit codes: :mod:`biped_control.contracts.exit_codes`.
"""
