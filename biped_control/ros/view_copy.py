"""
The plant's copy of its newest state for live viewers, a few dozen a second.

A viewer that read `joint_states` itself would receive every step's state (3,500 a second in
lockstep) even if it keeps only the newest: on two cores that reception alone took 6 % of a
core and 9 % of the loop's rate (bench/RESULTS.md §11). The plant instead writes the state it
has just published again on `view/joint_states` (and `view/base_state`), at most `rate` times
a second of wall time and only while some viewer reads it: the loop pays one clock read per
step. The copy is best effort and one message deep, as a viewer wants it.
"""

from __future__ import annotations

import math
import time
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from biped_control.contracts.topics import VIEW_PREFIX

#: The newest message only, acknowledged to no one: the plant never waits for a viewer.
VIEW_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


class ViewCopy:
    """Publishers of `view/<topic>` for the plant's topics, and when the next copy is due."""

    def __init__(self, node: Node, rate: float, types: dict[str, type]) -> None:
        """Copy the `types` (topic -> message class) at most `rate` times a second (0: none)."""
        self._period = 1.0 / rate if rate > 0.0 else math.inf
        self._next = 0.0
        self._publishers = {topic: node.create_publisher(kind, VIEW_PREFIX + topic, VIEW_QOS)
                            for topic, kind in types.items()} if rate > 0.0 else {}

    def due(self) -> bool:
        """Tell whether a copy is to be published now: its period is over and a viewer reads."""
        if not self._publishers:
            return False
        now = time.monotonic()
        if now < self._next:
            return False
        self._next = now + self._period
        return any(publisher.get_subscription_count()
                   for publisher in self._publishers.values())

    def publish(self, topic: str, message: Any) -> None:
        """Publish `message` (a message, or its serialized bytes) as the copy of `topic`."""
        self._publishers[topic].publish(message)
