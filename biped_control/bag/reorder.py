"""
Messages put in log-time order before they reach the file, and their log time chosen.

A recorder takes each topic's pending messages in one batch, so batches of different topics
reach the writer out of receive order; MCAP readers that check the order (`mcap doctor
--strict-message-order`, rosbags on an unindexed file) want a file whose log times never go
back. :class:`LogTimeOrder` holds messages for a short window of wall time and releases
them sorted by receive time. The log time is the receive time (as `ros2 bag record`), or
with sim time the newest `/clock` value received before the message (as `ros2 bag record
--use-sim-time`, 0 before the first). A message that arrives after later ones were already
released gets the last released log time, so the file order still holds; those are
counted in :attr:`LogTimeOrder.late`. Pure: no rclpy.
"""

from __future__ import annotations

import heapq
import itertools
from typing import Any

#: How long messages wait for older ones that a batch of another topic may still bring [s].
REORDER_WINDOW = 0.2


class LogTimeOrder:
    """Hold (topic, receive time, publish time, data) for a window; release in order."""

    def __init__(self, window_ns: int, sim_time: bool = False) -> None:
        """Hold messages `window_ns` [ns of wall time]; with `sim_time` log /clock time."""
        self.window_ns = int(window_ns)
        self.sim_time = sim_time
        self._heap: list[tuple[int, int, Any]] = []
        self._sequence = itertools.count()
        self._sim_now = 0
        self._last_log: int | None = None
        #: Messages logged later than their own time to keep the file in order.
        self.late = 0

    def __len__(self) -> int:
        """Messages and clock samples held."""
        return len(self._heap)

    def add(self, topic: str, received: int, published: int, data: bytes) -> None:
        """Hold one message received at `received` [ns, wall]."""
        heapq.heappush(self._heap, (received, next(self._sequence),
                                    (topic, published, data)))

    def add_clock(self, received: int, sim_ns: int) -> None:
        """Note a /clock sample `sim_ns` received at `received` [ns, wall] (sim time only)."""
        heapq.heappush(self._heap, (received, next(self._sequence), sim_ns))

    def release(self, now: int | None) -> list[tuple[str, int, int, bytes]]:
        """
        Release, in order, the messages received before ``now - window`` [ns, wall].

        Returns (topic, log time, publish time, data) of each; with `now` None, of every
        message held.
        """
        limit = None if now is None else now - self.window_ns
        out = []
        heap = self._heap
        while heap and (limit is None or heap[0][0] <= limit):
            received, _, item = heapq.heappop(heap)
            if isinstance(item, int):
                self._sim_now = item
                continue
            topic, published, data = item
            log = self._sim_now if self.sim_time else received
            if self._last_log is not None and log < self._last_log:
                log = self._last_log
                self.late += 1
            self._last_log = log
            out.append((topic, log, published, data))
        return out
