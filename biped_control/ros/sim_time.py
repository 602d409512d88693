"""
Sim time on demand: the newest stamp of the plant's `joint_states`, read when a node asks.

The plan's times are in the time base of the plant's stamps, whatever ``use_sim_time`` says
and however the nodes were started: the controller samples the plan at each state's stamp,
so "now" for the planner is the stamp of the newest state. `/clock` would be the same
number in a lone root-namespace pipeline, but it is a global topic that several plants
would share, and a node started without ``use_sim_time`` would fall back on the wall clock.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from biped_control.ros.pump import NeverExecuted
from biped_control.bag.stamps import header_stamp_ns
from biped_control.contracts.topics import JOINT_STATES


class StateStampOnDemand:
    """
    The stamp of the newest `joint_states` message, read when asked.

    A callback per state would be one executor wake-up per step in a node that otherwise
    idles, and on a small machine those wake-ups take a large share of the lockstep loop's
    rate. This keeps a raw reader (best effort, depth 1: only the newest state matters) in a
    callback group that the executor never runs, and takes what it holds when
    :meth:`now_ns` is called, reading the stamp straight from the serialized bytes; the
    newest state's bytes are kept, decoded only when :meth:`newest_state` asks for them.
    """

    def __init__(self, node: Node, topic: str = JOINT_STATES) -> None:
        """Subscribe `topic` (sensor_msgs/JointState, relative: the node's namespace)."""
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._subscription = node.create_subscription(
            JointState, topic, lambda _msg: None, qos, raw=True,
            callback_group=NeverExecuted())
        self._latest: int | None = None
        self._latest_data: bytes | None = None

    @property
    def topic_name(self) -> str:
        """The resolved name of the state topic."""
        return self._subscription.topic_name

    @property
    def writer_count(self) -> int:
        """How many writers of the state topic this reader has matched (discovery so far)."""
        return self._subscription.get_publisher_count()

    def now_ns(self) -> int | None:
        """Return the newest state's stamp [ns], or None if no state was received yet."""
        handle, msg_type = self._subscription.handle, self._subscription.msg_type
        with handle:
            while (taken := handle.take_message(msg_type, True)) is not None:
                stamp = header_stamp_ns(taken[0])
                if stamp is not None:
                    self._latest, self._latest_data = stamp, taken[0]
        return self._latest

    def newest_state(self) -> JointState | None:
        """Return the state whose stamp :meth:`now_ns` last returned, decoded (or None)."""
        if self._latest_data is None:
            return None
        return deserialize_message(self._latest_data, JointState)
