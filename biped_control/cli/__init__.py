"""
The command-line tools, one module per executable (its `main`).

`bag_recorder`, `topic_echo`, `biped_launch` (:mod:`.launch`), `biped_report`
(:mod:`.report`) and `biped_workspace` (:mod:`.workspace`). They use the core and the ROS
layer; nothing imports them.
"""
