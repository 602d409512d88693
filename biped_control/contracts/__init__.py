"""
The contracts every layer shares, free of rclpy and of message packages.

:mod:`.topics` (topic names, their types and the `torque_terms` row labels), :mod:`.frames`
(frame names) and :mod:`.exit_codes` (the exit status of every executable). They sit below
the ROS layer and the tools, so that the pure core, the bag readers and the reports can name
a topic, a frame or an exit code without importing upward.
"""
