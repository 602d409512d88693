"""
A node run by `run_node` that publishes one transform on `/tf` every 50 ms until stopped.

`python tf_publisher.py PARENT CHILD X Y Z`: each `tf2_msgs/TFMessage` holds the transform
PARENT -> CHILD, translated by (X, Y, Z) m with the identity rotation, stamped with the
node's clock (test_interfaces.py checks it field by field on the receiving side).
"""

import sys

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from tf2_msgs.msg import TFMessage

from biped_control.ros.runner import run_node

TOPIC = '/tf'
PERIOD = 0.05  # s


class TfPublisher(Node):
    """Publishes PARENT -> CHILD on /tf, a TFMessage every PERIOD."""

    def __init__(self, parent: str, child: str, translation: tuple[float, float, float]) -> None:
        """Create the publisher and the timer that sends the transform."""
        super().__init__('tf_publisher')
        self._transform = TransformStamped(child_frame_id=child)
        self._transform.header.frame_id = parent
        t = self._transform.transform.translation
        t.x, t.y, t.z = translation
        self._publisher = self.create_publisher(TFMessage, TOPIC, 10)
        self.create_timer(PERIOD, self._publish)

    def _publish(self) -> None:
        self._transform.header.stamp = self.get_clock().now().to_msg()
        self._publisher.publish(TFMessage(transforms=[self._transform]))


if __name__ == '__main__':
    parent, child = sys.argv[1], sys.argv[2]
    x, y, z = (float(value) for value in sys.argv[3:6])
    sys.exit(run_node(lambda: TfPublisher(parent, child, (x, y, z)), 'tf_publisher',
                      sys.argv[:1]))
