"""
The URDF from a topic, as robot_state_publisher publishes it: read once, at start-up.

robot_state_publisher publishes its ``robot_description`` parameter on the topic of that name
(std_msgs/String, reliable, transient local, depth 1), and Jazzy's controller_manager reads
its robot from that topic rather than from a parameter. A node of this package given
``robot_description_topic`` does the same: it waits for the first message there before it
builds its robot, saying once every :data:`WAIT_NOTICE` seconds that it still waits (as
controller_manager does), and the text becomes its ``robot_description`` parameter. The
subscription is polled, never executed (the node has no executor yet), and dropped once the
URDF is in.
"""

from __future__ import annotations

import time

from rclpy.node import Node
from std_msgs.msg import String

from biped_control.ros.interface import ROBOT_DESCRIPTION_QOS
from biped_control.ros.pump import NeverExecuted

#: Seconds (wall) between the lines that say a node still waits for its URDF.
WAIT_NOTICE = 5.0
_POLL = 0.02            # s (wall) between looks at the topic


def wait_for_urdf(node: Node, topic: str) -> tuple[str, str]:
    """
    Return the first URDF text published on `topic` and the topic's resolved name.

    Waits as long as it takes (a Ctrl-C ends the wait), with a line on `node`'s logger when
    it begins and every :data:`WAIT_NOTICE` s after.
    """
    subscription = node.create_subscription(String, topic, lambda _msg: None,
                                            ROBOT_DESCRIPTION_QOS,
                                            callback_group=NeverExecuted())
    name = subscription.topic_name
    logger = node.get_logger()
    started = time.monotonic()
    noticed = started - WAIT_NOTICE
    try:
        while True:
            with subscription.handle:
                taken = subscription.handle.take_message(String, False)
            if taken is not None:
                logger.info(f'robot_description_topic: the URDF from {name} '
                            f'({len(taken[0].data)} characters)')
                return taken[0].data, name
            now = time.monotonic()
            if now - noticed >= WAIT_NOTICE:
                noticed = now
                logger.info(f'robot_description_topic: waiting for the URDF on {name} '
                            f'(std_msgs/String, transient local, as robot_state_publisher '
                            f'publishes it) for {now - started:.0f} s')
            time.sleep(_POLL)
    finally:
        node.destroy_subscription(subscription)
