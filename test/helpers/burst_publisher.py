"""
A node run by `run_node` that publishes a burst and then idles until it is stopped.

`python burst_publisher.py COUNT BYTES`: once a reader of `/burst` is matched, publish COUNT
`std_msgs/UInt8MultiArray` messages of BYTES bytes each (reliable, keep all; the message's
`layout.data_offset` numbers them), print ``published`` and idle. A burst far larger than
the transport's buffers needs repairs from the writer, so a reader only gets all of it if
the stopping process waits for the acknowledgements (test_graceful_stop.py).
"""

import sys

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt8MultiArray

from biped_control.ros.runner import run_node

TOPIC = 'burst'
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


class BurstPublisher(Node):
    """Publishes COUNT messages of BYTES bytes once a reader is matched."""

    def __init__(self, count: int, size: int) -> None:
        """Wait (on a 10 ms timer) for a reader of TOPIC, then publish the burst."""
        super().__init__('burst_publisher')
        self._count, self._size = count, size
        self._publisher = self.create_publisher(UInt8MultiArray, TOPIC, QOS)
        self._timer = self.create_timer(0.01, self._publish_when_matched)

    def _publish_when_matched(self) -> None:
        if self._publisher.get_subscription_count() == 0:
            return
        self._timer.cancel()
        msg = UInt8MultiArray(data=bytes(self._size))
        for number in range(self._count):
            msg.layout.data_offset = number
            self._publisher.publish(msg)
        print('published', flush=True)


if __name__ == '__main__':
    count, size = int(sys.argv[1]), int(sys.argv[2])
    sys.exit(run_node(lambda: BurstPublisher(count, size), 'burst_publisher', sys.argv[:1]))
