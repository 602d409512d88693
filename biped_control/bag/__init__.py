"""
Bags as files: rosbag2 bags (metadata version 9, MCAP storage), free of rclpy.

The recorder (:mod:`biped_control.ros.bag_writer`, :mod:`biped_control.cli.bag_recorder`),
`biped_bag` (:mod:`biped_control.cli.bag`) and the reports share one reading of the format:
:mod:`.mcap_file` writes, finishes and reindexes the MCAP file in place, :mod:`.metadata`
writes and reads `metadata.yaml`, :mod:`.reorder` puts messages in log-time order,
:mod:`.tf_frames` turns joint states into the `/tf` that robot_state_publisher would send,
and :mod:`.playback` schedules a bag's messages for replay. Kept apart from
:mod:`biped_control.ros` (the live graph's wire formats) because none of it needs a graph.
"""
