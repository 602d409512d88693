"""Sim time on demand: the newest `/clock` time, read only when a node asks for it."""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from biped_control.ros.lockstep import NeverExecuted


class SimTimeOnDemand:
    """
    The latest `/clock` time, read when asked: for a node that needs sim time now and then.

    rclpy's time source follows `/clock` with a callback per message, which in the lockstep
    loop is one executor wake-up per step in a node that otherwise idles, and on a small
    machine those wake-ups take a large share of the loop's rate. This keeps a `/clock`
    reader (best effort, depth 1, like rclpy's time source) in a callback group that the
    executor never runs, and takes its newest message when :meth:`now_ns` is called. Switch
    the node's own ``use_sim_time`` off, or the time source subscribes `/clock` as well.
    """

    def __init__(self, node: Node, topic: str = '/clock') -> None:
        """Subscribe `topic` (rosgraph_msgs/Clock) for `node`, outside its executor."""
        # rclpy's time source profile: it matches every /clock writer.
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._subscription = node.create_subscription(
            Clock, topic, lambda _msg: None, qos, callback_group=NeverExecuted())
        self._latest: int | None = None

    def now_ns(self) -> int | None:
        """Return the newest `/clock` time [ns], or None if none has been received yet."""
        handle = self._subscription.handle
        with handle:
            while (taken := handle.take_message(self._subscription.msg_type, False)) is not None:
                stamp = taken[0].clock
                self._latest = stamp.sec * 1_000_000_000 + stamp.nanosec
        return self._latest
