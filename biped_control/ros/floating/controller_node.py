"""
`computed_torque_controller` on the floating base: whole-body inverse dynamics on ROS.

A thin wrapper over :class:`biped_control.ros.floating.controller_step.WholeBodyStep` (one ProxQP
per state, :mod:`biped_control.floating.wholebody`). Start-up follows the fixed-base node: it
subscribes the motion (`motion_reference`, transient-local,
:mod:`biped_control.ros.floating.motion_plan`) and creates its per-step endpoints once a motion has
come or `plan_timeout` (wall) has passed (then it holds the first state it gets where it stands).

The wiring to the plant is the fixed-base node's
(:class:`~biped_control.ros.controller_wiring.LockstepControllerNode`).

Lockstep. The plant publishes `base_state`, both foot wrenches and then `joint_states`, all
with one stamp; DDS does not order topics, so for each `joint_states` the node takes the
other three of its stamp, waiting up to :data:`SIDE_WAIT` (wall) for them. A stamp still
lacking one is a throttled warning and gets no command (never a hang: the plant's own
`command_timeout` behaviour takes over). For a complete state it publishes
`effort_commands` first, then `torque_terms` (5 x 10, rows
:data:`~biped_control.contracts.topics.FLOATING_TERM_NAMES`), `zmp` and `support_polygon`, each
with the state's stamp. A fall is one error line; the node keeps answering.

As on the fixed base, only the plant's messages are taken (by their writers' GIDs,
:class:`~biped_control.ros.peer_match.PeerMatch`), a dead plant is noticed one liveliness lease
after its death, and the next plant is answered at once. There is no re-engagement blend:
a plant that starts again (its stamps go back, or another plant became the peer) gets a
fresh controller, as in a new run, so identical lockstep runs give identical commands.
"""

from __future__ import annotations

import time

from geometry_msgs.msg import PointStamped, PolygonStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control.ros.controller_wiring import LockstepControllerNode
from biped_control.process.graceful_stop import STOP
from biped_control.ros.interface import (
    EFFORT_COMMANDS, JOINT_STATES, LOOP_PUB_QOS, LOOP_QOS, PLAN_QOS, TORQUE_TERMS, MessageError)
from biped_control.ros.pump import POLL, NeverExecuted
from biped_control.ros.sim_time import stamps_are_sim_time
from biped_control.ros.floating.motion_plan import motion_from_message
from biped_control.ros.parameters import declare_node_config, declare_robot
from biped_control.contracts.topics import MOTION_REFERENCE, SUPPORT_POLYGON, ZMP
from biped_control.ros.floating.controller_step import (
    SIDE_TOPICS, SIDE_TYPES, StampMatcher, WholeBodyStep)

NODE_NAME = SECTION = 'computed_torque_controller'

#: Longest wait for the `base_state` and foot wrenches of a joint state's stamp [s, wall].
SIDE_WAIT = 1.0


class WholeBodyControllerNode(LockstepControllerNode):
    """Answer every floating state with the whole-body controller's torques for the motion."""

    PLAN_WORD = 'motion'
    WITHOUT_PLAN = 'will hold the first state where it stands'

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        description = declare_robot(self)
        self._config = declare_node_config(self, SECTION)
        stamps_are_sim_time(self, 'the motion is sampled at the stamps of the joint states')
        self._step = WholeBodyStep(description, deserialize=deserialize_message)
        self._matcher = StampMatcher(SIDE_TOPICS)
        self._motion_name: str | None = None
        self._previous_stamp: int | None = None
        self._peer: bytes | None = None     # the plant answered so far
        self._fell = False
        self._answered = 0
        self._answer_total = 0.0    # s, time from a state's arrival to its last message sent
        self._answer_max = 0.0      # s

        self._motion_sub = self.create_subscription(
            Float64MultiArray, MOTION_REFERENCE, self._on_motion, PLAN_QOS)
        self.get_logger().info(
            f'floating base: whole-body inverse dynamics (one QP per state, '
            f'{self._step.controller.model.nv} accelerations and the sole corner forces)')
        self._wait_for_plan(self._motion_sub)

    # -- start-up ---------------------------------------------------------------------------
    def _create_endpoints(self, reason: str) -> None:
        """Create the per-step publishers, then the state subscriptions."""
        self._effort_pub = self.create_publisher(Float64MultiArray, EFFORT_COMMANDS,
                                                 LOOP_PUB_QOS)
        self._terms_pub = self.create_publisher(Float64MultiArray, TORQUE_TERMS, LOOP_PUB_QOS)
        self._zmp_pub = self.create_publisher(PointStamped, ZMP, LOOP_PUB_QOS)
        self._polygon_pub = self.create_publisher(PolygonStamped, SUPPORT_POLYGON, LOOP_PUB_QOS)
        never = NeverExecuted()
        side_subs = {topic: self.create_subscription(kind, topic, _ignore, LOOP_QOS, raw=True,
                                                     callback_group=never)
                     for topic, kind in SIDE_TYPES.items()}
        self._state_sub = self.create_subscription(JointState, JOINT_STATES, _ignore, LOOP_QOS,
                                                   raw=True, callback_group=never)
        self._answer_plant(self._effort_pub, self._state_sub, POLL, side_subs)
        self.get_logger().info(
            f'ready ({reason}): subscribed to {self._state_sub.topic_name} with '
            f"{', '.join(sub.topic_name for sub in side_subs.values())}, publishing "
            f'{self._effort_pub.topic_name}, {self._terms_pub.topic_name}, '
            f'{self._zmp_pub.topic_name} and {self._polygon_pub.topic_name}')

    # -- motion -----------------------------------------------------------------------------
    def _on_motion(self, msg: Float64MultiArray) -> None:
        try:
            motion = motion_from_message(msg)
        except MessageError as err:
            kept = 'keeping the current one' if self._motion_name is not None else 'none yet'
            self.get_logger().error(f'refused motion on {MOTION_REFERENCE}: {err} ({kept})')
            return
        replaced = self._motion_name is not None
        self._motion_name = motion.name
        self._step.reference = motion.reference
        self.get_logger().info(
            f"{'new motion' if replaced else 'motion'} received: {motion.name}, "
            f't = 0 .. {motion.duration:g} s')
        if not self._ready:
            self._become_ready('motion received')

    # -- the control step -------------------------------------------------------------------
    def _answer(self, data: bytes) -> None:
        """Publish the command, then the terms, ZMP and support polygon, for the freshest state."""
        began = time.perf_counter()
        while (newer := self._pump.take(0.0)) is not None:
            data = newer        # realtime mode: stale states queued behind a slow step
        step = self._step
        try:
            stamp, state = step.read_state(data)
        except MessageError as err:
            self._throttled.error(f'refused {JOINT_STATES}: {err}')
            return
        self._note_state_arrival()
        self._start_afresh_if_new_plant(stamp)
        side = self._side_messages(stamp)
        if side is None:
            return
        try:
            report = step.command(state, side)
        except MessageError as err:
            self._throttled.error(f'refused the state at t = {stamp / 1e9:.3f} s: {err} '
                                  '(no command sent)')
            return
        if self._await_reader:
            self._wait_for_command_reader()
        # The command and its terms back to back (a bag that ends with the run has both).
        self._effort_pub.publish(step.effort.data)
        self._terms_pub.publish(step.terms.data)
        step.complete()
        self._zmp_pub.publish(step.zmp.data)
        self._polygon_pub.publish(step.polygon_data)
        self._answered += 1
        elapsed = time.perf_counter() - began
        self._answer_total += elapsed
        self._answer_max = max(self._answer_max, elapsed)
        if report.fall is not None and not self._fell:
            self._fell = True
            self.get_logger().error(f'{report.fall}; still answering every state')

    def _side_messages(self, stamp: int) -> dict | None:
        """Return the side messages of `stamp` by topic, or None (warned) when one is late."""
        matcher = self._matcher
        deadline = time.monotonic() + SIDE_WAIT
        while missing := matcher.missing(stamp):
            remaining = deadline - time.monotonic()
            if remaining <= 0.0 or STOP.is_set():
                break
            for topic in missing:
                data = self._side_pumps[topic].take(remaining if topic == missing[0] else 0.0)
                while data is not None:
                    try:
                        side_stamp, message = self._step.read_side(topic, data)
                    except MessageError as err:
                        self._throttled.error(f'refused {topic}: {err}')
                    else:
                        matcher.add(topic, side_stamp, message)
                    data = self._side_pumps[topic].take(0.0)
        missing = matcher.missing(stamp)
        found = matcher.take(stamp)
        if missing:
            self._throttled.warning(
                f"no {', '.join(missing)} with the stamp of {JOINT_STATES} t = "
                f'{stamp / 1e9:.3f} s within {SIDE_WAIT:g} s: no command for it', key='side')
            return None
        return found

    def _start_afresh_if_new_plant(self, stamp: int) -> None:
        """Give a plant that started again (stamps going back, a new peer) a fresh controller."""
        peer = self._plant_matched.peer
        went_back = self._previous_stamp is not None and stamp < self._previous_stamp
        new_peer = self._peer is not None and peer != self._peer
        self._previous_stamp, self._peer = stamp, peer
        if went_back or new_peer:
            self._step.restart()
            self._matcher.reset()
            self._fell = False
            why = 'its stamps went back' if went_back else 'a new plant'
            self.get_logger().info(f'{why}: starting afresh at t = {stamp / 1e9:.3f} s')

    def destroy_node(self) -> None:
        """Release the pumps, destroy the node, then report the cost of its answers."""
        self._release_plant()
        super().destroy_node()
        if self._answered:
            self.get_logger().info(
                f'answered {self._answered} {JOINT_STATES}: mean '
                f'{1e6 * self._answer_total / self._answered:.0f} us, max '
                f'{1e6 * self._answer_max:.0f} us from the state to the last message sent')


def _ignore(_message: object) -> None:
    """Drop a message: the callback of subscriptions that only a pump takes from (never run)."""
