"""
The nodes' parameters as the command line and the parameter files give them, free of rclpy.

:mod:`.sources` (every source of a parameter with its precedence: launch arguments, ``-p``
rules, parameter files), :mod:`.node_set` (which nodes the launchers start, with which
arguments, and what they record) and :mod:`.usage` (each node's ``--help``). The ROS side,
declaring them on a node, is :mod:`biped_control.ros.parameters`.
"""
