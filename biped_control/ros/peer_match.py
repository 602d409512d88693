"""
The lockstep peer: which process is the other end of the loop, and whether it still lives.

The plant obeys only its controller's commands and the controller answers only its plant's
states, but a recorder or an echo tool reads the same topics and a foreign node may write
them. :class:`PeerMatch` tells the peer (the process that reads what we write *and* writes
what we read) from those by DDS participant, the GUID prefix of the graph's endpoints and of
the writer GID each message comes with, and notices within a liveliness lease that the peer
died; each side holds its lease on a quiet topic of its own (:func:`liveliness_topic`). A
:class:`~biped_control.ros.pump.SubscriptionPump` given a peer returns the peer's messages
only.

The lease is on a quiet topic, not on the per-step endpoints: on those Fast DDS renews it
with every sample it delivers, which cost the loop a large share of its rate
(bench/RESULTS.md).
"""

from __future__ import annotations

import math
import time
from typing import Any

from rclpy.node import Node
from std_msgs.msg import Empty

from biped_control.process.graceful_stop import STOP
from biped_control.ros.interface import LIVELINESS_LEASE, LIVELINESS_QOS
from biped_control.ros.messages import type_name
from biped_control.ros.pump import NeverExecuted
from biped_control.contracts.topics import LIVELINESS
from biped_control.ros.writer_take import gid_text

#: The graph's node name of an endpoint whose node it has not learnt yet.
_UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
#: Bytes of a GID that name its DDS participant (the GUID prefix).
_PREFIX = 12


def liveliness_topic(topic: str) -> str:
    """
    Return the quiet topic on which the lockstep writers of `topic` hold their lease.

    `topic` is a resolved name (a publisher's ``topic_name``), so the liveliness topics follow
    the per-step topics' namespaces and remappings.
    """
    return f'{topic}/{LIVELINESS}'


def _participant(info: Any) -> bytes:
    """Return the DDS participant of a graph endpoint: the 12-byte prefix of its GUID."""
    return bytes(info.endpoint_gid[:_PREFIX])


def _node(info: Any) -> str | None:
    """Return the full name of a graph endpoint's node, None while the graph does not know it."""
    if info.node_name == _UNKNOWN_NODE:
        return None
    namespace = info.node_namespace.rstrip('/')
    return f'{namespace}/{info.node_name}'


class PeerMatch:
    """
    Tell the lockstep peer from every other endpoint, and notice within a lease that it died.

    The peer is the process that reads what `writer` publishes and publishes what `reader`
    takes: for the plant, its controller; for the controller, its plant. A reader of
    `writer`'s topic is not necessarily the peer (`bag_recorder` and `topic_echo` read the
    same topics), and a writer of `reader`'s topic is not either (a foreign node publishing
    commands, a fake plant publishing states). Processes are told apart by their DDS
    participant, not by node name: the graph reports endpoints whose node it has not learnt
    yet under one placeholder name.

    - :meth:`__call__`: the peer is matched both ways, so a message sent now reaches it
      (every reader of the same type that the graph knows must be matched by `writer`, and
      every such writer of the peer's topic by `reader`: the loop's readers are volatile,
      and a state sent before the controller's reader matched would stall lockstep at step
      0). A reader of the same type with a QoS that can never match would hold it False;
      the graph's QoS of remote endpoints reports infinite durations in a form that
      ``qos_check_compatible`` misreads, so it is not filtered on.
    - :meth:`accepts`: a message taken from `reader`
      (:class:`~biped_control.ros.pump.SubscriptionPump`) comes from the peer, by the writer
      GID it came with (:class:`~biped_control.ros.writer_take.WriterTake`), whose first 12
      bytes name the writer's participant. A foreign writer gets one warning naming its
      node; its messages are dropped.
    - Liveliness: each peer holds a writer with a short lease
      (:data:`~biped_control.ros.interface.LIVELINESS_QOS`) on the quiet topic of its
      per-step writer's topic (:func:`liveliness_topic`) and a reader asking for that lease
      on the one of `reader`'s topic; nothing is published there. Fast DDS renews the lease
      by itself while the process lives. One topic per side, because rmw counts the
      writers alive and not alive on a topic, not which ones they are: on a topic shared
      by both sides, a second controller killed next to the pipeline counted against the
      first controller's plant, which was then taken as dead. A killed peer's
      endpoints stay in the graph until its participant's lease ends (about 20 s), but its
      liveliness writer is reported not alive one lease after its last renewal: from then
      on it is no longer the peer. A writer is counted alive only from its first renewal,
      which Fast DDS sends one announcement period (2/3 of the lease) after it starts, so a
      peer killed right after it matched is never reported not alive: a liveliness writer
      that counts neither as alive nor as not alive is taken as not alive one lease after
      its participant was first seen in the graph (by its writer of `reader`'s topic or its
      liveliness writer, whichever came first; a reader does not count the writers of its
      own participant). The liveliness writer's own first sight would come too late: a
      peer creates it after its per-step endpoints, so the graph may show it only after
      this side took the peer, and while lockstep runs nothing asks the graph, so for a
      peer killed right after it was taken it was first seen only after the kill. No live
      peer is taken as dead by this: its liveliness writer is first renewed one
      announcement period (2/3 of the lease) after it starts, before its participant's
      first sight is a lease old, as long as the peer creates it within a third of a lease
      of its per-step writer. rmw reports the number of writers alive and not alive, not
      which ones; the participants heard from on `reader` (or, never heard, seen) least
      recently are taken as the ones not alive.

    The peer, once chosen, stays the peer while a writer of it is alive and in the graph, so
    a second node of the same kind is foreign; among new candidates the participant with the
    smallest GID prefix is chosen. Asking the graph walks every endpoint it knows, too slow
    for every step, so while the match counts stay the same the answer is reused for up to
    REFRESH seconds.
    """

    REFRESH = 0.02     # s (wall)
    _NAME_WAIT = 1.0   # s (wall), wait this long for a foreign writer's node name to warn

    def __init__(self, node: Node, writer: Any, reader: Any, role: str,
                 settle: float = 0.0) -> None:
        """
        Watch `writer` and `reader` of `node`; `role` names the peer in the log ("controller").

        `settle` [s, wall]: while there is no peer, how long :meth:`accepts` waits for the
        graph to show a new writer as the peer before it drops its first message (the
        controller's first state may come before the plant's command reader is known).
        """
        from rclpy.event_handler import QoSSubscriptionEventType
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        self._node, self._writer, self._reader = node, writer, reader
        self._role, self._settle = role, settle
        self._type = type_name(writer.msg_type)
        self._peer_type = type_name(reader.msg_type)
        self._alive_writer = node.create_publisher(
            Empty, liveliness_topic(writer.topic_name), LIVELINESS_QOS)
        self._alive_reader = node.create_subscription(
            Empty, liveliness_topic(reader.topic_name), lambda _msg: None, LIVELINESS_QOS,
            callback_group=NeverExecuted())
        with self._alive_reader.handle:
            self._liveliness = _rclpy.EventHandle(
                self._alive_reader.handle,
                QoSSubscriptionEventType.RCL_SUBSCRIPTION_LIVELINESS_CHANGED)
        self._counts: tuple[int, int] | None = None
        self._checked = -math.inf
        self._ready = False
        #: The peer's DDS participant (GUID prefix), None without a peer.
        self.peer: bytes | None = None
        self._names: dict[bytes, str] = {}
        #: Writer GID: monotonic time of its last message on `reader`.
        self._heard: dict[bytes, float] = {}
        #: Participant: monotonic time it was first seen in the graph (a writer of `reader`'s
        #: topic or a liveliness writer).
        self._seen: dict[bytes, float] = {}
        self._first_heard: dict[bytes, float] = {}
        self._warned: set[bytes] = set()
        self._settled: set[bytes] = set()
        self._candidates: set[bytes] = set()    # participants that read `writer`'s topic
        self._lost = False

    def __call__(self) -> bool:
        """
        Return True when the peer is alive and matched both ways.

        After the peer was lost (even if it came back since), the next call answers False
        once: the plant then runs its protocol for a controller that left and one that came
        (drain, then lockstep from a fresh state), which also covers a message of the peer
        dropped while it was taken as not alive.
        """
        self._refresh()
        if self._lost:
            self._lost = False
            return False
        return self.peer is not None and self._ready

    def accepts(self, gid: bytes) -> bool:
        """Tell whether a message from writer `gid` comes from the peer (else drop it)."""
        now = time.monotonic()
        self._heard[gid] = now
        participant = gid[:_PREFIX]
        if participant == self.peer:
            return True
        self._refresh()
        if participant != self.peer and participant in self._candidates:
            self._refresh(force=True)       # a message proves its writer alive
        if self.peer is None and gid not in self._settled and self._settle > 0.0:
            self._settled.add(gid)
            deadline = now + self._settle
            while not STOP.is_set() and time.monotonic() < deadline and (
                    self.peer is None or (self.peer == participant and not self._ready)):
                time.sleep(0.001)
                self._refresh(force=True)
        if participant == self.peer:
            return True
        first = self._first_heard.setdefault(gid, now)
        if gid not in self._warned and (gid in self._names or now - first > self._NAME_WAIT):
            self._warned.add(gid)
            name = self._names.get(gid, 'a node the graph does not know yet')
            peer = 'none matched' if self.peer is None else f'it is {self._name(self.peer)}'
            self._node.get_logger().warning(
                f'ignoring {self._reader.topic_name} from {name} (writer {gid_text(gid)}): '
                f'not the matched {self._role} ({peer})')
        return False

    def _refresh(self, force: bool = False) -> None:
        counts = (self._writer.get_subscription_count(), self._reader.get_publisher_count())
        now = time.monotonic()
        if force or counts != self._counts or now - self._checked > self.REFRESH:
            self._counts, self._checked = counts, now
            self._ask_graph(counts)

    def _ask_graph(self, counts: tuple[int, int]) -> None:
        node = self._node
        readers = [info for info in node.get_subscriptions_info_by_topic(
            self._writer.topic_name) if info.topic_type == self._type]
        writers = [info for info in node.get_publishers_info_by_topic(
            self._reader.topic_name) if info.topic_type == self._peer_type]
        self._ready = counts[0] >= len(readers) and counts[1] >= len(writers)
        now = time.monotonic()
        for info in writers:
            self._seen.setdefault(_participant(info), now)
            name = _node(info)
            if name is not None:
                self._names[bytes(info.endpoint_gid)] = name
                self._names[_participant(info)] = name
        dead = self._not_alive(writers)
        self._candidates = reading = {_participant(info) for info in readers}
        alive = sorted({_participant(info) for info in writers if _participant(info) in reading
                        and _participant(info) not in dead})
        if self.peer in alive:
            return
        if self.peer is not None:
            reason = ('it left the graph' if self.peer not in map(_participant, writers)
                      else 'its liveliness lease ran out')
            node.get_logger().warning(f'{self._role} {self._name(self.peer)} lost: {reason}')
            self._lost = True
        self.peer = alive[0] if alive else None
        if self.peer is not None:
            node.get_logger().info(f'{self._role}: {self._name(self.peer)} (participant '
                                   f'{gid_text(self.peer)})')

    def _name(self, key: bytes) -> str:
        """Return the node name of a writer GID or participant, else the bytes in hex."""
        return self._names.get(key, gid_text(key))

    def _not_alive(self, writers: list[Any]) -> set[bytes]:
        """Return the participants taken as not alive (see the class docstring)."""
        with self._alive_reader.handle:
            status = self._liveliness.take_event()
        alive, not_alive = (0, 0) if status is None else (status.alive_count,
                                                          status.not_alive_count)
        node, topic = self._node, self._alive_reader.topic_name
        if not_alive <= 0 and alive >= node.count_publishers(topic):
            return set()                # every liveliness writer renews its lease
        now = time.monotonic()
        infos = node.get_publishers_info_by_topic(topic)
        me = node.get_fully_qualified_name()
        own = {_participant(info) for info in infos if _node(info) == me}
        remote = [_participant(info) for info in infos if _participant(info) not in own]
        for participant in remote:
            self._seen.setdefault(participant, now)
        young = sum(now - self._seen[participant] <= LIVELINESS_LEASE for participant in remote)
        never_renewed = max(0, len(remote) - alive - not_alive - young)
        leased = set(remote) & {_participant(info) for info in writers}
        return set(sorted(leased, key=self._last_heard)[:not_alive + never_renewed])

    def _last_heard(self, participant: bytes) -> float:
        """Return when `participant` was last heard on `reader` (never heard: first seen)."""
        return max((when for gid, when in self._heard.items() if gid[:_PREFIX] == participant),
                   default=self._seen.get(participant, -math.inf))

    def destroy(self) -> None:
        """Release the liveliness event (call before the node is destroyed)."""
        self._liveliness.destroy_when_not_in_use()
