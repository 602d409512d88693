"""
The floating base, pure computation: the biped on its own feet.

:mod:`.free_joint` (the free-flyer's state conventions), :mod:`.contact` (the soles' contact
points, centre of pressure, support polygon), :mod:`.wholebody` (the whole-body QP controller)
and :mod:`.motions` (the motions it runs: stand, sway, squat). No rclpy, no simulator; the
floating plant is :mod:`biped_sim.floating`, its nodes :mod:`biped_control.ros.floating`.
"""
