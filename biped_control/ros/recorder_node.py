"""
The recorder node: topics to a rosbag2 bag (MCAP storage), like `ros2 bag record`.

    bag_recorder -o DIR [TOPIC ...] [--use-sim-time] [--no-robot] [--ros-args ...]

Without topics it records the pipeline (`PIPELINE_TOPICS`), the plant's outages
(`diagnostics`), `joint_goal`, `joint_trajectory` and the planner action's feedback and goal
statuses (`ACTION_TOPICS`, whose types come from the `.action` file,
:mod:`biped_control.bag.message_types`); a floating run names its topics,
:func:`biped_control.params.node_set.recorded_topics`.
Subscriptions are raw: the serialized CDR bytes go into the bag as they arrived, never decoded
or re-encoded. Pipeline topics are subscribed at once, with a deep history and the QoS
their publishers offer, as `ros2 bag record` adapts it (:func:`biped_control.bag.qos_match.
recording_policies`: volatile and transient-local writers are heard alike), or, with no
publisher yet, RELIABLE and the contract's durability (VOLATILE for the streams and the
requests, which `ros2 topic pub` offers too; TRANSIENT_LOCAL for the plan, so a plan latched
before the recorder started is recorded); a later publisher the subscription cannot hear
(a volatile writer of a latched topic, a best-effort one) is named in a warning. Other
topics are waited for in the graph and subscribed with the type and QoS their publishers
offer. Since the streams are volatile, a recorder hears a run from its first step only if it
matched before: the launchers name it to the plant (``recorder``), which starts stepping
once it reads its streams (:mod:`biped_control.ros.reader_wait`). Each message is logged at its
receive time (system clock, ns), as `ros2 bag record` does, or with ``--use-sim-time`` at the
sim time of the newest `/clock` received before it (as `ros2 bag record --use-sim-time`);
the file is in log-time order (:mod:`biped_control.bag.reorder`). `offered_qos_profiles` are
those of the publishers seen at the first message, each writer's (the contract's profile
when none is known).

The robot in the bag: with `joint_states` recorded, the bag also gets `/robot_description`
(the URDF, :mod:`biped_control.urdf`, of the robot in the recorder's ``--params-file``, the
same file the launchers give every node, else the installed one, with the recorder's own
``-p NAME:=VALUE`` rules of the robot description laid over it: a floating run's launcher
passes ``-p base:=floating``), `/tf_static` and one `/tf` per joint state, the transforms
robot_state_publisher would publish (:mod:`biped_control.robot_frames`), so Foxglove shows
the robot moving (``--no-robot``: not). On the floating base each recorded `base_state` also
gives a `/tf` of ``world`` -> ``torso`` with its stamp, so the legs move with the torso. These
are derived even though the plant publishes the same frames live (why:
:mod:`biped_control.ros.recorder_tf`); one of them named on the command line (``/tf``) is
recorded from the graph instead, not both.

Nothing is dropped silently: the executor takes every pending message of a topic in one
callback and hands it to a writer thread (file I/O never blocks the executor), and the
`joint_states` stamps are checked for gaps (a step > 1.5x the smallest step), per writer
(:class:`biped_control.bag.stamps.WriterGaps`), which are logged as they happen and counted in
the summary. SIGINT or SIGTERM: the remaining received messages are taken, the bag is closed
(MCAP summary and footer, `metadata.yaml`) and the per-topic counts and the gap count are
logged. Chunks are written at least every `flush_period`, so a killed recorder loses only the
last fraction of a second and `biped_bag reindex` makes its bag whole again. A write error (a
full disk) stops the recording at once with one line naming the file and the reason; the bag
keeps what was written and the recorder exits with status 1.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType)
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rosbags.typesys import TypesysError

from biped_control.bag import qos_match, stamps, writer as bag_writer
from biped_control.config import RobotDescription
from biped_control.contracts.topics import (
    ACTION_TOPICS, DIAGNOSTICS, DIAGNOSTICS_TYPE, FLOATING_TOPICS, JOINT_TRAJECTORY, PUSH, TF)
from biped_control.params.node_set import recorded_topics
from biped_control.ros import interface as ros_interface
from biped_control.ros.parameters import ParameterError
from biped_control.ros.recorder_tf import RobotInBag

NODE_NAME = 'bag_recorder'
#: Reader history per topic [messages]: seconds of buffering at the pipeline's rates.
HISTORY_DEPTH = 10000
#: At most this many messages are taken per callback, so one busy topic cannot starve others.
TAKE_BATCH = 2000
#: A callback that found fewer messages than this pauses COALESCE_PAUSE [s] before returning,
#: which bounds the executor's wake-ups at high rates (CPU use) at a small cost in latency.
SMALL_BATCH = 16
COALESCE_PAUSE = 0.002  # s
#: How often the graph is searched for topics still missing [s].
DISCOVERY_PERIOD = 0.2
#: Time allowed at shutdown to take what DDS received but the executor did not [s]: well
#: within the 5 s that biped_launch (like ros2 launch) grants before SIGKILL.
DRAIN_TIMEOUT = 3.0


def default_topics() -> list[str]:
    """Return the topics recorded when none are named: the fixed base's pipeline."""
    return recorded_topics('fixed')


def _known_topics() -> dict[str, str]:
    return {**ros_interface.PIPELINE_TOPICS,
            ros_interface.JOINT_GOAL: 'sensor_msgs/msg/JointState',
            JOINT_TRAJECTORY: 'trajectory_msgs/msg/JointTrajectory', **FLOATING_TOPICS,
            PUSH: 'geometry_msgs/msg/WrenchStamped', DIAGNOSTICS: DIAGNOSTICS_TYPE,
            **ACTION_TOPICS}


def message_class(msgtype: str) -> type:
    """
    Import the Python class of 'pkg/msg/Name' (ImportError/AttributeError if absent).

    Also of a type an action generates, 'pkg/action/Name_FeedbackMessage' and the like, which
    rosidl puts in the module of the action's class.
    """
    package, _, rest = msgtype.partition('/')
    kind, _, name = rest.partition('/')
    module = importlib.import_module(f'{package}.{kind}')
    if kind == 'action':
        action = getattr(module, name.split('_', 1)[0])
        module = importlib.import_module(action.__module__)
    return getattr(module, name)


def subscription_qos(reliability: str, durability: str) -> QoSProfile:
    """Build a deep-history reader profile with the given reliability and durability."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=HISTORY_DEPTH,
                      reliability=ReliabilityPolicy[reliability],
                      durability=DurabilityPolicy[durability])


def _seconds(nanoseconds: int) -> str:
    return f'{nanoseconds / 1e9:.6f} s'


@dataclass
class _Recorded:
    """One recorded topic: its subscription, what was received, the stamp-gap check."""

    name: str
    msgtype: str
    contract_qos: QoSProfile | None
    subscription: Subscription | None = None
    received: int = 0
    announced: bool = False
    gaps: stamps.WriterGaps | None = None
    offered: list[Any] = field(default_factory=list)
    lost: int = 0
    record: bool = True      # False: /clock read for sim time only
    new_writers: list[int] = field(default_factory=list)   # not yet reported
    qos: QoSProfile | None = None           # the subscription's
    incompatible: bool = False              # DDS reported a writer it cannot hear
    unheard: set[bytes] = field(default_factory=set)      # writers named in a warning


class BagRecorder(Node):
    """Subscribes raw to the requested topics and writes every message to an MCAP bag."""

    def __init__(self, output: Path, topics: list[str], *, sim_time: bool = False,
                 robot: RobotDescription | None = None) -> None:
        """
        Open the bag in `output` (must not exist) and subscribe to `topics`.

        With `robot`, recorded joint states also give /tf, /tf_static and the URDF.
        """
        super().__init__(NODE_NAME)
        chunk_bytes = self._declare(
            'chunk_size', bag_writer.CHUNK_BYTES, ParameterDescriptor(
                type=ParameterType.PARAMETER_INTEGER, read_only=True,
                description='write an MCAP chunk once it holds this many bytes [bytes]',
                integer_range=[IntegerRange(from_value=4096, to_value=64 * 2**20, step=1)]))
        flush_period = self._declare(
            'flush_period', bag_writer.FLUSH_PERIOD, ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE, read_only=True,
                description='write the open chunk at least this often: with the 0.2 s '
                            'reorder window, the most a killed recorder loses [s]',
                floating_point_range=[FloatingPointRange(from_value=0.01, to_value=60.0)]))
        known = {self.resolve_topic_name(name): (msgtype, ros_interface.TOPIC_QOS.get(name))
                 for name, msgtype in _known_topics().items()}
        states_topic = self.resolve_topic_name(ros_interface.JOINT_STATES)
        requested = list(dict.fromkeys(self.resolve_topic_name(t) for t in topics))
        self._robot = (RobotInBag(self, robot, requested)
                       if robot is not None and states_topic in requested else None)
        self._output = output
        self._bag = bag_writer.BagWriter(output, chunk_bytes=chunk_bytes,
                                         flush_period=flush_period, sim_time=sim_time)
        self._sim_time = sim_time
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._topics: dict[str, _Recorded] = {}
        self._waiting: list[str] = []
        #: The first write error, reported once; the recorder then stops with status 1.
        self.failure: str | None = None
        clock = self.resolve_topic_name(ros_interface.CLOCK)
        if sim_time and clock not in requested:
            self._subscribe_known(clock, *known[clock], record=False)
        # The states last: a plant waiting for this node (its ``recorder``) learns our readers
        # in the order they are created, so once it sees this one it knows them all
        # (biped_control.ros.reader_wait).
        for name in sorted(requested, key=lambda name: name == states_topic):
            if name in self._topics or name in self._waiting:
                continue
            if name in known:
                self._subscribe_known(name, *known[name])
            else:
                self._waiting.append(name)
                self.get_logger().info(f'waiting for topic {name}')
        order = {name: index for index, name in enumerate(requested)}     # for the summary
        self._topics = dict(sorted(self._topics.items(),
                                   key=lambda item: order.get(item[0], -1)))
        if self._robot is not None:
            for name, msgtype, qos in self._robot.topics():
                self._bag.add_topic(name, msgtype, qos)
        self._check_timer = self.create_timer(DISCOVERY_PERIOD, self._check,
                                              clock=self._wall)
        self._announce()

    # -- set-up ---------------------------------------------------------------------------
    def _declare(self, name: str, default: Any, descriptor: ParameterDescriptor) -> Any:
        try:
            return self.declare_parameter(name, default, descriptor).value
        except ParameterException as err:
            raise ParameterError(f'{name}: {err}') from err

    def _subscribe_known(self, name: str, msgtype: str, contract: QoSProfile | None,
                         record: bool = True) -> None:
        """Subscribe a topic of the contract at once, adapted to the publishers there are."""
        durability = contract.durability.name if contract is not None else 'VOLATILE'
        reliability, durability, warnings = qos_match.recording_policies(
            durability, [p.qos_profile for p in self.get_publishers_info_by_topic(name)])
        for warning in warnings:
            self.get_logger().warn(f'{name}: {warning}')
        self._subscribe(name, msgtype, subscription_qos(reliability, durability), contract,
                        record)

    def _subscribe(self, name: str, msgtype: str, qos: QoSProfile,
                   contract: QoSProfile | None, record: bool = True) -> None:
        try:
            cls = message_class(msgtype)
            self._bag.check_type(msgtype)
        except (ImportError, AttributeError, ValueError, TypesysError) as err:
            self.get_logger().error(f'cannot record {name} ({msgtype}): {err}')
            return
        topic = _Recorded(name, msgtype, contract, record=record, qos=qos)
        if name.rsplit('/', 1)[-1] == ros_interface.JOINT_STATES:
            topic.gaps = stamps.WriterGaps()
        events = SubscriptionEventCallbacks(
            matched=lambda status: self._on_matched(topic, status),
            message_lost=lambda status: self._on_lost(topic, status),
            incompatible_qos=lambda _status: setattr(topic, 'incompatible', True))
        topic.subscription = self.create_subscription(
            cls, name, lambda data, info: self._on_message(topic, data, info), qos, raw=True,
            event_callbacks=events)
        self._topics[name] = topic
        self.get_logger().debug(
            f'subscribed {name} ({msgtype}, {qos.reliability.name}, {qos.durability.name})')

    def _on_matched(self, topic: _Recorded, status: Any) -> None:
        if status.current_count_change > 0:
            self.get_logger().info(f'{topic.name}: publisher matched '
                                   f'({status.current_count} in all)')

    def _on_lost(self, topic: _Recorded, status: Any) -> None:
        topic.lost += status.total_count_change
        self.get_logger().warn(f'{topic.name}: DDS reports {status.total_count_change} '
                               f'message(s) lost ({topic.lost} in all)',
                               throttle_duration_sec=1.0)

    def _announce(self) -> None:
        if not self._waiting:
            recorded = sum(t.record for t in self._topics.values())
            self.get_logger().info(f'recording {recorded} topics to {self._output}')

    def _check(self) -> None:
        """Wall-clock timer: stop on a write error; subscribe topics that appeared."""
        if self._bag.error is not None:
            self._fail()
        for topic in self._topics.values():
            if topic.new_writers:
                self._report_writers(topic)
            if topic.incompatible:
                self._report_unheard(topic)
        for topic in self._topics.values():
            if not topic.announced:  # remember who publishes, for a topic still silent
                self._offered_profiles(topic)
        if not self._waiting:
            return
        types = dict(self.get_topic_names_and_types())
        for name in list(self._waiting):
            publishers = self.get_publishers_info_by_topic(name)
            if name not in types or not publishers:
                continue
            msgtypes = types[name]
            if len(msgtypes) > 1:
                self.get_logger().warn(f'{name} has several types {msgtypes}: recording '
                                       f'{msgtypes[0]}')
            reliability, durability, warnings = qos_match.adapted_policies(
                [p.qos_profile for p in publishers])
            for warning in warnings:
                self.get_logger().warn(f'{name}: {warning}')
            self._waiting.remove(name)
            self._subscribe(name, msgtypes[0], subscription_qos(reliability, durability), None)
            if not self._waiting:
                self._announce()

    def _report_writers(self, topic: _Recorded) -> None:
        """Warn that another writer publishes `topic`, naming the publishers DDS knows."""
        names = ', '.join(sorted(
            f'{p.node_namespace.rstrip("/")}/{p.node_name}'
            for p in self.get_publishers_info_by_topic(topic.name)
            if not p.node_name.startswith('_NODE_NAME_UNKNOWN')))
        names = names or 'not yet known'
        for writer in topic.new_writers:
            self.get_logger().warn(f'{topic.name}: writer {writer} appeared (publishers: '
                                   f'{names}); its stamps are counted apart')
        topic.new_writers.clear()

    def _report_unheard(self, topic: _Recorded) -> None:
        """Warn once per writer of `topic` whose QoS the subscription cannot hear."""
        topic.incompatible = False
        qos = topic.qos
        for info in self.get_publishers_info_by_topic(topic.name):
            gid = bytes(info.endpoint_gid)
            offered = info.qos_profile
            if gid in topic.unheard or qos_match.can_hear(
                    qos.reliability.name, qos.durability.name, offered):
                continue
            topic.unheard.add(gid)
            node = f'{info.node_namespace.rstrip("/")}/{info.node_name}'
            self.get_logger().warn(
                f'{topic.name}: {node} offers {offered.reliability.name} '
                f'{offered.durability.name}, which this recording (subscribed '
                f'{qos.reliability.name} {qos.durability.name}) cannot hear: its messages are '
                'not recorded')

    def _fail(self) -> None:
        """Report the write error in one line and end the node (exit status 1)."""
        bag = self._bag
        line = f'writing the bag failed: {bag.error_text()}; stopped recording'
        if bag.salvaged:
            line += f'; {bag.path} holds the {sum(bag.counts.values())} messages written'
        else:
            line += f'; run `biped_bag reindex {bag.path}` once there is room'
        self.failure = line
        self.get_logger().error(line)
        raise ExternalShutdownException()

    # -- recording ------------------------------------------------------------------------
    def _offered_profiles(self, topic: _Recorded) -> list[Any]:
        """Return the publishers' profiles (last seen if the graph is gone) or the contract's."""
        if self.context.ok():  # after a signal the graph cannot be queried any more
            topic.offered = [p.qos_profile for p in
                             self.get_publishers_info_by_topic(topic.name)] or topic.offered
        offered = topic.offered
        if not offered and topic.contract_qos is not None:
            offered = [topic.contract_qos]
        return [bag_writer.rosbags_qos(p) for p in offered]

    def _announce_topic(self, topic: _Recorded) -> None:
        """Queue the bag connection of `topic` (once, before its first message)."""
        if not topic.announced:
            topic.announced = True
            if topic.record:
                self._bag.add_topic(topic.name, topic.msgtype, self._offered_profiles(topic))

    def _on_message(self, topic: _Recorded, data: bytes, info: dict) -> None:
        """Take this message and every other one pending on the topic; queue them."""
        self._announce_topic(topic)
        batch = [self._received(topic, data, info)]
        subscription = topic.subscription
        with subscription.handle:
            for _ in range(TAKE_BATCH - 1):
                taken = subscription.handle.take_message(subscription.msg_type, True)
                if taken is None:
                    break
                batch.append(self._received(topic, *taken))
        self._queue(topic, batch)
        if len(batch) < SMALL_BATCH:
            # A steady high-rate stream would wake the executor for every message (~0.1 ms
            # of Python each); a short pause lets the next messages gather into one batch.
            time.sleep(COALESCE_PAUSE)

    def _queue(self, topic: _Recorded, batch: list[tuple[str, int, int, bytes]]) -> None:
        """Hand a batch to the writer, with its sim times and what derives from it."""
        if self._bag.error is not None or not batch:
            return   # stopped: nothing more is kept
        if self._sim_time and topic.name == self.resolve_topic_name(ros_interface.CLOCK):
            self._bag.clock([(received, stamps.header_stamp_ns(data) or 0)
                             for _, received, _, data in batch])
        if topic.record:
            self._bag.write_batch(batch)
        if self._robot is not None:
            if topic.gaps is not None:
                self._bag.write_batch(self._robot.derive(batch))
            elif topic.name == self._robot.base_topic:
                self._bag.write_batch(self._robot.derive_base(batch))

    def _received(self, topic: _Recorded, data: bytes,
                  info: dict) -> tuple[str, int, int, bytes]:
        topic.received += 1
        received = info.get('received_timestamp') or time.time_ns()
        if topic.gaps is not None:
            stamp = stamps.header_stamp_ns(data)
            if stamp is not None:
                writers = len(topic.gaps.writers)
                writer, step = topic.gaps.add(stamp, info.get('publication_sequence_number', 0))
                if len(topic.gaps.writers) > writers and writers:
                    topic.new_writers.append(writer + 1)   # reported by the timer
                if step is not None and self.context.ok():  # at shutdown: the summary counts
                    gaps = topic.gaps.writers[writer].gaps
                    self.get_logger().warn(
                        f'{topic.name}: stamp gap of {_seconds(step)} before '
                        f'{_seconds(stamp)} (typical step {_seconds(gaps.min_step)}): a '
                        'message was dropped', throttle_duration_sec=1.0)
        return topic.name, received, info.get('source_timestamp') or received, data

    def _drain(self) -> None:
        """Take what DDS received but the executor did not dispatch (at shutdown)."""
        deadline = time.monotonic() + DRAIN_TIMEOUT
        for topic in self._topics.values():
            subscription = topic.subscription
            batch = []
            with subscription.handle:
                while (taken := subscription.handle.take_message(
                        subscription.msg_type, True)) is not None:
                    self._announce_topic(topic)
                    batch.append(self._received(topic, *taken))
                    if time.monotonic() > deadline:
                        break
            self._queue(topic, batch)
            if time.monotonic() > deadline:
                self.get_logger().error(
                    f'gave up taking the last messages after {DRAIN_TIMEOUT:g} s (at '
                    f'{topic.name}); some may not be recorded')
                return

    def summary(self, counts: dict[str, int]) -> list[str]:
        """Lines reporting messages per topic and the stamp gaps."""
        lines = [f'bag {self._output} closed: {sum(counts.values())} messages']
        for name, topic in self._topics.items():
            if not topic.record:
                continue
            line = f'  {name} ({topic.msgtype}): {counts.get(name, 0)} messages'
            if counts.get(name, 0) != topic.received:
                line += f' (received {topic.received})'
            if topic.gaps is not None:
                line += _writers_summary(topic.gaps)
            if topic.lost:
                line += f', {topic.lost} reported lost by DDS'
            lines.append(line)
        if self._robot is not None:
            for name, msgtype, _ in self._robot.topics():
                source = ('joint_states and base_state'
                          if name == TF and self._robot.base_topic else 'joint_states')
                lines.append(f'  {name} ({msgtype}, from {source}): '
                             f'{counts.get(name, 0)} messages')
        for name in self._waiting:
            lines.append(f'  {name}: never appeared, not recorded')
        if self._bag.late:
            lines.append(f'{self._bag.late} messages came later than the reorder window and '
                         'were logged at the time of the message before them')
        gaps = sum(t.gaps.gaps for t in self._topics.values() if t.gaps is not None)
        lines.append(f'gaps: {gaps}')
        return lines

    def destroy_node(self) -> None:
        """Take the last messages, close the bag and log the counts, then destroy the node."""
        try:
            self._drain()
            # Topics without messages still go into the bag (message_count 0).
            for topic in self._topics.values():
                self._announce_topic(topic)
        finally:
            counts = self._bag.close()
            super().destroy_node()
        # The node (and maybe the context) is gone: log to the console only, not to /rosout.
        logger = get_logger(NODE_NAME)
        for line in self.summary(counts):
            logger.info(line)
        if self._bag.error is not None and self.failure is None:
            self.failure = f'the bag is incomplete: {self._bag.error_text()}'
            logger.error(self.failure)


def _writers_summary(gaps: stamps.WriterGaps) -> str:
    def one(writer: Any) -> str:
        text = (f'{writer.gaps.gaps} stamp gaps (~{writer.gaps.missing} messages missing)')
        if writer.first_stamp is not None:
            text += f', stamps {_seconds(writer.first_stamp)} to {_seconds(writer.last_stamp)}'
        return text
    if len(gaps.writers) <= 1:
        return ''.join(f', {one(w)}' for w in gaps.writers) or (
            ', 0 stamp gaps (~0 messages missing)')
    return f', {len(gaps.writers)} writers, counted apart: ' + '; '.join(
        f'writer {i + 1}: {w.messages} messages, {one(w)}' for i, w in enumerate(gaps.writers))
