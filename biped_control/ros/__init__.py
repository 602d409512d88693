"""
The ROS 2 layer: what needs ROS 2 (rclpy or its message packages) to wire the core to topics.

Wire formats, on the message packages only: :mod:`.messages` (layouts and numpy
conversions), :mod:`.serialized` (per-step messages written in place as CDR bytes) and the
controller's per-state work (:mod:`.controller_step`). On rclpy: :mod:`.interface` (QoS
profiles and the topic contract of :mod:`biped_control.contracts.topics`), the node plumbing
(:mod:`.runner`, which also chooses the base, :mod:`.parameters`, :mod:`.peer_match`, :mod:`.pump`,
:mod:`.controller_wiring`, :mod:`.sim_time`, :mod:`.writer_take`) and the nodes
:mod:`.planner_node`, :mod:`.controller_node` and :mod:`.recorder_node` (with the robot it
adds to a bag, :mod:`.recorder_tf`); the floating base's in :mod:`.floating`. Importing this
package imports none of them.
"""
