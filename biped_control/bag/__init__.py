"""
Bags as files: rosbag2 bags (metadata version 9, MCAP storage), free of rclpy.

The recorder node (:mod:`biped_control.ros.recorder_node`), `biped_bag`
(:mod:`biped_control.cli.bag`) and the reports share one reading of the format:
:mod:`.writer` (the threaded MCAP bag writer) with :mod:`.message_types` (the message
definitions a bag carries), :mod:`.mcap_file` writes, finishes and reindexes the MCAP file in
place, :mod:`.metadata` writes and reads `metadata.yaml`, :mod:`.reorder` puts messages in
log-time order, :mod:`.info`, :mod:`.reindex` and :mod:`.playback` (a bag's summary, repair
and replay schedule), :mod:`.stamps` reads header stamps from the recorded bytes
and counts their gaps, :mod:`.qos_match` is the QoS rule of `ros2 bag record` (shared with
`topic_echo`), and :mod:`.analysis` reads a recorded run back for the reports. Kept apart
from :mod:`biped_control.ros` (the live graph) because none of it needs a graph.
"""
