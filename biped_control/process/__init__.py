"""
Process plumbing shared by the nodes and the launchers, free of rclpy.

:mod:`.graceful_stop` (SIGINT and SIGTERM as one stop request), :mod:`.scheduling` (realtime
priority and CPU latency where the system grants them), :mod:`.dds_profile` (the package's
Fast DDS profile) and :mod:`.throttle` (one log line per repeated condition).
"""
