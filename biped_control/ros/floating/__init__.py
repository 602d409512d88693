"""
The floating base's ROS layer: its messages and the nodes that run it.

:mod:`.messages` (base state, IMU, foot wrenches and pushes to and from numpy),
:mod:`.motion_plan` (the motion on `motion_reference`), :mod:`.controller_step` (the
whole-body controller's per-state work, rclpy-free), and the nodes :mod:`.controller_node`
and :mod:`.planner_node`, which the runner starts instead of the fixed base's for
``base: floating``.
"""
