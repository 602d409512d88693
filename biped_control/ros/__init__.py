"""
The ROS 2 layer: the wire formats and the nodes that wire the pure core to topics.

Wire formats, free of rclpy (message packages only): :mod:`.topics` (names, types, the
`torque_terms` row labels), :mod:`.messages` (layouts and numpy conversions),
:mod:`.serialized` (per-step messages written in place as CDR bytes). The recording and echo
tools' helpers, free of rclpy too: :mod:`.qos_match` (the QoS that matches every publisher),
:mod:`.stamps` (header stamps read from CDR bytes, gaps between them), :mod:`.bag_types`
(message definitions for a bag) and :mod:`.bag_writer` (the threaded MCAP bag writer).
Wiring, on rclpy: :mod:`.interface` (QoS profiles), the node plumbing, the per-step logic of
the controller (:mod:`.controller_step`, pure) and the nodes :mod:`.planner_node` and
:mod:`.controller_node`. Importing this package imports none of them.
"""
