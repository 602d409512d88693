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
  we read) from a recorder or an echo tool on the same topics;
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

from biped_control.ros.graceful_stop import STOP
from biped_control.ros.messages import type_name

#: Longest run of messages a callback handles itself before it returns to the executor [s].
BURST = 0.02
#: How long a single-threaded pump polls for the next message before it blocks [s].
POLL = 0.002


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


def _participant(info: Any) -> tuple[int, ...]:
    """Return the DDS participant of a graph endpoint: the 12-byte prefix of its GUID."""
    return tuple(info.endpoint_gid[:12])


class PeerMatch:
    """
    Tell whether a peer reads what `writer` publishes and publishes topic `peer_writes`.

    For a lockstep pair whose readers are volatile: a message sent before the other side's
    reader is matched never reaches it, and the loop stalls at its first step. A reader of
    `writer`'s topic is not necessarily the peer (`bag_recorder` and `topic_echo` read the
    same topics), so a process that publishes `peer_writes` must also read `writer`'s topic
    in the graph, and every reader of the same type that the graph knows must be matched by
    `writer` (and, with `reader`, every such writer of `peer_writes` by `reader`). Processes
    are told apart by their DDS participant, not by node name: the graph reports endpoints
    whose node it has not learnt yet under one placeholder name. (A reader of the same type
    with a QoS that can never match would hold it False; the graph's QoS of remote endpoints
    reports infinite durations in a form that `qos_check_compatible` misreads, so it is not
    filtered on.)

    Asking the graph walks every endpoint it knows, too slow for every step, so while the
    match counts stay the same the answer is reused for up to REFRESH seconds; no reader or no
    writer matched is answered at once.
    """

    REFRESH = 0.02     # s (wall)

    def __init__(self, node: Node, writer: Any, peer_writes: str, reader: Any = None) -> None:
        """Watch `writer` (and `reader`, whose topic is `peer_writes`) of `node`."""
        self._node, self._writer, self._reader = node, writer, reader
        self._peer_writes = peer_writes
        self._type = type_name(writer.msg_type)
        self._peer_type = None if reader is None else type_name(reader.msg_type)
        self._counts: tuple[int, int] | None = None
        self._checked = -math.inf
        self._answer = False

    def __call__(self) -> bool:
        """Return True when the peer is matched both ways."""
        counts = (self._writer.get_subscription_count(),
                  1 if self._reader is None else self._reader.get_publisher_count())
        if 0 in counts:
            return False
        now = time.monotonic()
        if counts != self._counts or now - self._checked > self.REFRESH:
            self._counts, self._checked = counts, now
            self._answer = self._ask_graph(counts)
        return self._answer

    def _ask_graph(self, counts: tuple[int, int]) -> bool:
        writer, reader = self._writer, self._reader
        readers = [info for info in self._node.get_subscriptions_info_by_topic(writer.topic_name)
                   if info.topic_type == self._type]
        writers = self._node.get_publishers_info_by_topic(self._peer_writes)
        if reader is not None:
            writers = [info for info in writers if info.topic_type == self._peer_type]
            if counts[1] < len(writers):
                return False
        if counts[0] < len(readers):
            return False
        reading = {_participant(info) for info in readers}
        return any(_participant(info) in reading for info in writers)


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
    (:data:`~biped_control.ros.graceful_stop.STOP`) ends a burst at its next take. Messages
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
                 engage: float = 0.0005) -> None:
        """Prepare a wait set for `subscription` of `node`; poll up to `poll` [s] per take."""
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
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
        `poll` False: block at once (see the class). A `timeout` <= 0 makes one try.
        """
        subscription = self._subscription
        handle, msg_type, raw = subscription.handle, subscription.msg_type, subscription.raw
        if STOP.is_set() or not self._context.ok():
            return None
        with handle:
            taken = handle.take_message(msg_type, raw)
            if taken is not None:
                return taken[0]
            if timeout <= 0.0:
                return None
            clock = time.perf_counter
            start = clock()
            if poll and self._polling:
                end = start + min(self.poll, timeout)
                while clock() < end:
                    taken = handle.take_message(msg_type, raw)
                    if taken is not None:
                        self._polling = clock() - start < self.engage
                        return taken[0]
                    os.sched_yield()    # let this core's DDS receive thread run
            if not self._context.ok():
                return None
            wait_set = self._wait_set
            wait_set.clear_entities()
            wait_set.add_subscription(handle)
            wait_set.wait(max(0, int((timeout - (clock() - start)) * 1e9)))
            if not wait_set.is_ready('subscription', 0):
                return None
            taken = handle.take_message(msg_type, raw)
            if self.poll > 0.0:
                self._polling = clock() - start < self.engage
        return None if taken is None else taken[0]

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
        """Release the wait set (call before the node is destroyed)."""
        self._wait_set.destroy_when_not_in_use()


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
