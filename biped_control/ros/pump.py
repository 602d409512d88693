"""
Taking a subscription's messages in the control loop, without the executor's cost per message.

In lockstep one message in each direction makes a step, so the per-message costs of rclpy's
executor and of an idle-then-woken thread dominate the loop. The plant and the controller
therefore share these pieces:

- :class:`SubscriptionPump` takes one subscription's messages directly (a wait set of that
  subscription alone), polling briefly before it blocks; given a peer
  (:class:`~biped_control.ros.peer_match.PeerMatch`) it returns the peer's messages only;
- :meth:`SubscriptionPump.burst`: after the executor dispatched one message, the callback
  handles the next ones through the pump for a bounded time, then returns to the executor so
  that timers and services run;
- :class:`PumpDispatch` is the executor's way in to a pump given a peer;
- :class:`NeverExecuted`, the callback group of a subscription that only a pump (or an
  on-demand reader) takes from.

The timing figures behind these choices are in bench/RESULTS.md.
"""

from __future__ import annotations

import os
import time
from typing import Any, Callable, Protocol

from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.waitable import NumberOfEntities, Waitable

from biped_control.process.graceful_stop import STOP
from biped_control.ros.writer_take import WriterTake


#: Longest run of messages a callback handles itself before it returns to the executor [s].
BURST = 0.02
#: How long a single-threaded pump polls for the next message before it blocks [s].
POLL = 0.002


class Peer(Protocol):
    """What the pump asks of its peer: whether a writer (by GID) is the peer's (a PeerMatch)."""

    def accepts(self, gid: bytes) -> bool:
        """Return True if messages of the writer with this GID are the peer's."""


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
                 engage: float = 0.0005, peer: Peer | None = None) -> None:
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
    that is read on demand (:class:`~biped_control.ros.sim_time.StateStampOnDemand`).
    """

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass
