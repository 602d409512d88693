"""
Sim time on demand: the newest stamp of the plant's `joint_states`, and the node clock.

The plan's times are in the time base of the plant's stamps, whatever ``use_sim_time`` says
and however the nodes were started: the controller samples the plan at each state's stamp,
so "now" for the planner is the stamp of the newest state (:class:`StateStampOnDemand`).
`/clock` would be the same number in a lone root-namespace pipeline, but it is a global topic
that several plants would share, and a node started without ``use_sim_time`` would fall back
on the wall clock.

``use_sim_time`` is honoured all the same: a node's own clock (``get_clock()``, what a user's
code or a tool asks the node for) follows `/clock` when it is true, through rclpy's time
source, read on a timer instead of once per message (:class:`ClockFollower`).
"""

from __future__ import annotations

from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time_source import TimeSource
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


#: How often a node that follows `/clock` hands the newest one to its clock [s, wall].
CLOCK_FOLLOW_PERIOD = 0.02


class ClockFollower:
    """
    The node's clock on `/clock` while ``use_sim_time`` is true, without a callback per step.

    rclpy's time source subscribes `/clock` when ``use_sim_time`` is true and gives the node
    an executor callback for every message: in lockstep one more wake-up per step, several
    hundred us of CPU each, in nodes whose work runs on the states' stamps anyway. This takes
    that subscription of the time source out of the executor (its callback group never runs)
    and hands the time source the newest `/clock` it holds every CLOCK_FOLLOW_PERIOD on the
    steady clock, so the node clock follows `/clock` at most one period behind, at one
    wake-up per period. A change of ``use_sim_time`` at run time (``ros2 param set``) is
    followed the same way.
    """

    def __init__(self, node: Node) -> None:
        """Follow `/clock` in `node`'s clock whenever its ``use_sim_time`` is true."""
        self._node = node
        self._subscription: Any = None
        self._timer = node.create_timer(CLOCK_FOLLOW_PERIOD, self._follow,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME),
                                        autostart=False)
        node.add_post_set_parameters_callback(lambda _parameters: self._adopt())
        self._adopt()

    @property
    def following(self) -> bool:
        """Whether the node clock follows `/clock` (``use_sim_time`` is true)."""
        return self._subscription is not None

    def _adopt(self) -> None:
        """Take the time source's `/clock` subscription, if it has one, out of the executor."""
        from biped_control.ros.pump import NeverExecuted
        self._subscription = next(
            (sub for sub in self._node.subscriptions
             if isinstance(getattr(sub.callback, '__self__', None), TimeSource)), None)
        if self._subscription is None:
            self._timer.cancel()
            return
        self._subscription.callback_group = NeverExecuted()
        self._timer.reset()

    def _follow(self) -> None:
        """Hand the newest `/clock` received to the time source (which sets the clock)."""
        subscription = self._subscription
        if subscription is None:
            return
        newest = None
        with subscription.handle:
            while (taken := subscription.handle.take_message(
                    subscription.msg_type, subscription.raw)) is not None:
                newest = taken[0]
        if newest is not None:
            subscription.callback(newest)


def stamps_are_sim_time(node: Node, reason: str) -> bool:
    """
    Run `node`'s work on the stamps; its own clock follows `/clock` if ``use_sim_time``.

    The node's sim time is the stamp of the message it handles (the plant writes the stamps,
    the controller answers them, the planner reads the newest), and its timers and throttles
    run on the steady clock, so nothing of its work depends on ``use_sim_time``. It is
    honoured for whoever asks the node's clock: that follows `/clock` without an executor
    wake-up per message (:class:`ClockFollower`). `reason` says, in the log, where the node's
    sim time comes from. Returns whether ``use_sim_time`` is
    true.
    """
    if not ClockFollower(node).following:
        return False
    node.get_logger().info(f'use_sim_time: {reason}; the node clock follows /clock (read every '
                           f'{CLOCK_FOLLOW_PERIOD:g} s)')
    return True
