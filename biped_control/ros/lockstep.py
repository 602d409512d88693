"""
The lockstep link: how the plant and the controller take each other's messages, step by step.

In lockstep one message in each direction makes a step, so the per-message costs of rclpy's
executor and of an idle-then-woken thread dominate the loop. Both ends therefore share these
pieces:

- :class:`SubscriptionPump` takes one subscription's messages directly (a wait set of that
  subscription alone), polling briefly before it blocks;
- :meth:`SubscriptionPump.burst`: after the executor dispatched one message, the callback
  handles the next ones through the pump for a bounded time, then returns to the executor so
  that timers and services run;
- :class:`NeverExecuted`, the callback group of a subscription that only a pump (or an
  on-demand reader) takes from;
- :class:`PeerMatch` tells the peer (the process that reads what we write *and* writes what
  we read) from a recorder or an echo tool on the same topics, and from a foreign writer of
  the peer's topic; it notices within a liveliness lease that the peer died. A pump given a
  peer returns the peer's messages only, and :class:`PumpDispatch` is the executor's way in
  to such a pump;
- :func:`stamps_are_sim_time` switches a node's own clock off `/clock`: its sim time is the
  stamp of the messages it handles.

The timing figures behind these choices are in bench/RESULTS.md.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any, Callable

from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.waitable import NumberOfEntities, Waitable
from std_msgs.msg import Empty

from biped_control.process.graceful_stop import STOP
from biped_control.ros.interface import LIVELINESS_LEASE, LIVELINESS_QOS
from biped_control.ros.messages import type_name
from biped_control.contracts.topics import LIVELINESS
from biped_control.ros.writer_take import WriterTake, gid_text

#: Longest run of messages a callback handles itself before it returns to the executor [s].
BURST = 0.02
#: How long a single-threaded pump polls for the next message before it blocks [s].
POLL = 0.002
#: The graph's node name of an endpoint whose node it has not learnt yet.
_UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
#: Bytes of a GID that name its DDS participant (the GUID prefix).
_PREFIX = 12


def stamps_are_sim_time(node: Node, reason: str) -> bool:
    """
    Keep `node`'s own clock on system time; return whether ``use_sim_time`` was set.

    rclpy's time source follows `/clock` with a callback per message: in lockstep that is a
    second delivery and executor wake-up per step, in a node whose sim time is already the
    stamp of the message it is handling (the plant writes the stamps, the controller answers
    them). Timers and throttles of these nodes run on the steady clock. `reason` says, in the
    log, where the node's sim time comes from instead.
    """
    if not node.get_parameter('use_sim_time').value:
        return False
    node.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, False)])
    node.get_logger().info(f'use_sim_time: {reason}; the node clock stays on system time')
    return True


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
    - :meth:`accepts`: a message taken from `reader` (:class:`SubscriptionPump`) comes from
      the peer, by the writer GID it came with
      (:class:`~biped_control.ros.writer_take.WriterTake`), whose first 12 bytes name the
      writer's participant. A foreign writer gets one warning naming its node; its messages
      are dropped.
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


class SubscriptionPump:
    """
    Wait for and take the messages of one subscription directly, bypassing the executor.

    The SingleThreadedExecutor rebuilds its wait set in Python (every subscription, timer,
    service and guard condition of the node, parameter services included) before each
    callback it dispatches; in the lockstep loop, where one message in each direction makes a
    step, that costs more than the step itself. A node's per-step callback therefore handles
    its message and then keeps taking the next ones through this pump (a wait set of this one
    subscription, built once) for a bounded burst, after which it returns to the executor so
    that timers and services run (:meth:`burst`); a stop request
    (:data:`~biped_control.process.graceful_stop.STOP`) ends a burst at its next take. Messages
    are still taken one at a time, in order, from the same subscription: nothing is skipped or
    reordered.

    Polling. On a small virtual machine a thread that blocks and is woken again pays for two
    context switches and a cold cache, more than a step's work. With `poll` > 0 the pump
    first polls the subscription for up to `poll` seconds (yielding the core between tries,
    so that the DDS receive thread that delivers the message can run), and blocks only then.
    It polls only while the previous message came within `engage` seconds (a lockstep
    answer comes back within a fraction of a millisecond); after a slower one (a paced stream
    such as the realtime mode's 1 kHz, a paused plant) it blocks at once until a message
    comes quickly again, so that a paced stream does not keep a core busy. Only a
    single-threaded caller should poll: the polling thread keeps the GIL between its tries.

    `rclpy.experimental.EventsExecutor` would cut the per-callback cost too, but the Jazzy
    wheels' version (rclpy 7.1) never fired a timer here and spun a core at 100 % instead,
    ignoring SIGINT; so the nodes keep the SingleThreadedExecutor.
    """

    def __init__(self, node: Node, subscription: Any, poll: float = 0.0,
                 engage: float = 0.0005, peer: PeerMatch | None = None) -> None:
        """
        Prepare a wait set for `subscription` of `node`; poll up to `poll` [s] per take.

        With `peer`, `subscription` must be raw: its messages are taken with their writers'
        GIDs and only the peer's are returned (as bytes).
        """
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        if peer is not None and not subscription.raw:
            raise ValueError('a pump that filters by writer needs a raw subscription')
        self._peer = peer
        self._writer_take = None if peer is None else WriterTake(subscription)
        self.poll = float(poll)
        self.engage = min(float(engage), self.poll)
        self._polling = False
        self._subscription = subscription
        self._context = node.context
        self._wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)

    def take(self, timeout: float, poll: bool = True) -> Any:
        """
        Return the subscription's next message, waiting up to `timeout` [s] (wall) for it.

        None when none came in time, on a stop request or when the context is shut down.
        `poll` False: block at once (see the class). A `timeout` <= 0 makes one try. With a
        `peer`, messages from other writers are taken and dropped: they may end the wait
        early (None).
        """
        handle = self._subscription.handle
        if STOP.is_set() or not self._context.ok():
            return None
        with handle:
            taken = self._take_one()
            if taken is not None or timeout <= 0.0:
                return taken
            clock = time.perf_counter
            start = clock()
            if poll and self._polling:
                end = start + min(self.poll, timeout)
                while clock() < end:
                    taken = self._take_one()
                    if taken is not None:
                        self._polling = clock() - start < self.engage
                        return taken
                    os.sched_yield()    # let this core's DDS receive thread run
            if not self._context.ok():
                return None
            wait_set = self._wait_set
            wait_set.clear_entities()
            wait_set.add_subscription(handle)
            wait_set.wait(max(0, int((timeout - (clock() - start)) * 1e9)))
            if not wait_set.is_ready('subscription', 0):
                return None
            taken = self._take_one()
            if self.poll > 0.0:
                self._polling = clock() - start < self.engage
        return taken

    def _take_one(self) -> Any:
        """Take the next message (of the peer, with one), None when there is none."""
        if self._writer_take is None:
            subscription = self._subscription
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            return None if taken is None else taken[0]
        while (taken := self._writer_take.take()) is not None:
            if self._peer.accepts(taken[1]):
                return taken[0]
        return None

    def burst(self, handle: Callable[[Any], None], keep_going: Callable[[], bool] | None = None,
              duration: float = BURST) -> None:
        """
        Handle the next messages with `handle`, taken here, for up to `duration` [s] (wall).

        Call it from the callback the executor dispatched, after handling that message. It
        ends when no message comes in the time left, when ``keep_going()`` is False (checked
        before each take; None: always), on a stop request, or when the context was shut
        down from outside while a message was being handled. The messages are handled exactly
        as if the executor had dispatched them, in order, none skipped.
        """
        end = time.monotonic() + duration
        while keep_going is None or keep_going():
            remaining = end - time.monotonic()
            if remaining <= 0.0:
                return
            msg = self.take(remaining)
            if msg is None:
                return
            try:
                handle(msg)
            except Exception:
                if self._context.ok():
                    raise
                return

    def destroy(self) -> None:
        """Release the wait set and the take buffer (call before the node is destroyed)."""
        self._wait_set.destroy_when_not_in_use()
        if self._writer_take is not None:
            self._writer_take.destroy()


class PumpDispatch(Waitable):
    """
    The executor's entry into a filtering pump: dispatches the peer's messages to `callback`.

    rclpy's executor takes a subscription's messages without their writers' GIDs, so a
    subscription read through a :class:`SubscriptionPump` with a peer is put in
    :class:`NeverExecuted` and this waitable stands in for it: ready when the subscription
    has a message, it takes the next one of the peer through the pump (dropping the others)
    and calls ``callback(data)`` from the executor, like a subscription callback.
    """

    def __init__(self, node: Node, pump: SubscriptionPump, callback: Callable[[Any], None]
                 ) -> None:
        """Add the waitable to `node` (its default callback group)."""
        super().__init__(node.default_callback_group)
        self._pump, self._callback = pump, callback
        self._handle = pump._subscription.handle
        self._index: int | None = None
        node.add_waitable(self)

    def __enter__(self) -> None:
        self._handle.__enter__()

    def __exit__(self, *exc: Any) -> None:
        self._handle.__exit__(*exc)

    def get_num_entities(self) -> NumberOfEntities:
        return NumberOfEntities(num_subs=1)

    def add_to_wait_set(self, wait_set: Any) -> None:
        self._index = wait_set.add_subscription(self._handle)

    def is_ready(self, wait_set: Any) -> bool:
        return self._index is not None and wait_set.is_ready('subscription', self._index)

    def take_data(self) -> Any:
        return self._pump.take(0.0)

    async def execute(self, taken_data: Any) -> None:
        if taken_data is not None:
            self._callback(taken_data)


class NeverExecuted(CallbackGroup):
    """
    A callback group whose entities the executor never waits for nor runs.

    For a subscription that a thread of the node takes from itself (SubscriptionPump) or
    that is read on demand (:class:`~biped_control.ros.sim_time.SimTimeOnDemand`).
    """

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass
