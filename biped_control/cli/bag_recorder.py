"""
Record topics to a rosbag2 bag (MCAP storage, metadata version 9), like `ros2 bag record`.

    bag_recorder -o DIR [TOPIC ...] [--use-sim-time] [--no-robot] [--ros-args ...]

Without topics it records the pipeline (`PIPELINE_TOPICS` and `joint_goal`; a floating run
names its topics, :func:`biped_control.ros.node_set.recorded_topics`).
Subscriptions are raw: the serialized CDR bytes go into the bag as they arrived, never decoded
or re-encoded. Pipeline topics are subscribed at once with the contract's reliability and
durability (RELIABLE; TRANSIENT_LOCAL for the plan, so a plan latched before the recorder
started is recorded) and a deep history; other topics are waited for in the graph and
subscribed with the type and QoS their publishers offer. Each message is logged at its
receive time (system clock, ns), as `ros2 bag record` does, or with ``--use-sim-time`` at the
sim time of the newest `/clock` received before it (as `ros2 bag record --use-sim-time`);
the file is in log-time order (:mod:`biped_control.bag.reorder`). `offered_qos_profiles` are
those of the publishers seen at the first message (the contract's profile when none is
known).

The robot in the bag: with `joint_states` recorded, the bag also gets `/robot_description`
(the URDF, :mod:`biped_control.urdf`, of the robot in the recorder's ``--params-file``, the
same file the launchers give every node, else the installed one, with the recorder's own
``-p NAME:=VALUE`` rules of the robot description laid over it: a floating run's launcher
passes ``-p base:=floating``), `/tf_static` and one `/tf` per joint state, the transforms
robot_state_publisher would publish (:mod:`biped_control.bag.tf_frames`), so Foxglove shows
the robot moving (``--no-robot``: not). On the floating base each recorded `base_state` also
gives a `/tf` of ``world`` -> ``torso`` with its stamp, so the legs move with the torso.

Nothing is dropped silently: the executor takes every pending message of a topic in one
callback and hands it to a writer thread (file I/O never blocks the executor), and the
`joint_states` stamps are checked for gaps (a step > 1.5x the smallest step), per writer
(:class:`biped_control.ros.stamps.WriterGaps`), which are logged as they happen and counted in
the summary. SIGINT or SIGTERM: the remaining received messages are taken, the bag is closed
(MCAP summary and footer, `metadata.yaml`) and the per-topic counts and the gap count are
logged. Chunks are written at least every `flush_period`, so a killed recorder loses only the
last fraction of a second and `biped_bag reindex` makes its bag whole again. A write error (a
full disk) stops the recording at once with one line naming the file and the reason; the bag
keeps what was written and the recorder exits with status 1.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from dataclasses import dataclass, field, fields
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
from rclpy.serialization import deserialize_message
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime
from rosbags.typesys import TypesysError
from sensor_msgs.msg import JointState

from biped_control.ros import bag_writer, interface as ros_interface, qos_match, stamps
from biped_control.config import ConfigError, RobotDescription, load_config, with_changes
from biped_control.ros.parameters import ParameterError
from biped_control.ros.param_sources import matches, parse_command_line
from biped_control.ros.node_set import recorded_topics
from biped_control.ros.runner import run_node
from biped_control.ros.topics import BASE_STATE, FLOATING_TOPICS, PUSH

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
            ros_interface.JOINT_GOAL: 'sensor_msgs/msg/JointState', **FLOATING_TOPICS,
            PUSH: 'geometry_msgs/msg/WrenchStamped'}


def message_class(msgtype: str) -> type:
    """Import the Python class of 'pkg/msg/Name' (ImportError/AttributeError if absent)."""
    package, _, name = msgtype.partition('/msg/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def subscription_qos(reliability: str, durability: str) -> QoSProfile:
    """Build a deep-history reader profile with the given reliability and durability."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=HISTORY_DEPTH,
                      reliability=ReliabilityPolicy[reliability],
                      durability=DurabilityPolicy[durability])


def _seconds(nanoseconds: int) -> str:
    return f'{nanoseconds / 1e9:.6f} s'


#: QoS robot_state_publisher offers on what the recorder derives from joint_states.
_ZERO = QosTime(sec=0, nsec=0)
_INFINITE = QosTime(sec=2147483647, nsec=4294967295)


def _derived_qos(depth: int, durability: QosDurability) -> list[Qos]:
    return [Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=QosReliability.RELIABLE,
                durability=durability, deadline=_INFINITE, lifespan=_INFINITE,
                liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=_INFINITE,
                avoid_ros_namespace_conventions=False)]


TF_TOPIC, TF_STATIC_TOPIC = '/tf', '/tf_static'
ROBOT_DESCRIPTION = 'robot_description'
_DERIVED = {TF_TOPIC: ('tf2_msgs/msg/TFMessage', _derived_qos(100, QosDurability.VOLATILE)),
            TF_STATIC_TOPIC: ('tf2_msgs/msg/TFMessage',
                              _derived_qos(1, QosDurability.TRANSIENT_LOCAL)),
            ROBOT_DESCRIPTION: ('std_msgs/msg/String',
                                _derived_qos(1, QosDurability.TRANSIENT_LOCAL))}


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


class _RobotInBag:
    """Turns batches of recorded joint states into /tf (and once /tf_static, the URDF)."""

    def __init__(self, node: Node, description: RobotDescription, own_description: bool) -> None:
        from biped_control.bag.tf_frames import RobotFrames, string_message
        from biped_control.model import build_model
        from biped_control.urdf import build_urdf

        self.frames = RobotFrames(build_model(description))
        self.urdf = string_message(build_urdf(description))
        self.description_topic = node.resolve_topic_name(ROBOT_DESCRIPTION)
        #: The floating base's `base_state` topic, whose poses give world -> torso (else None).
        self.base_topic = (node.resolve_topic_name(BASE_STATE) if self.frames.floating
                           else None)
        #: False when `robot_description` is recorded from the graph instead.
        self.own_description = own_description
        self._columns: dict[tuple[str, ...], Any] = {}
        self._started = False
        self._logger = node.get_logger()

    def topics(self) -> list[tuple[str, str, list[Qos]]]:
        """(name, type, offered QoS) of the derived topics."""
        topics = [(TF_TOPIC, *_DERIVED[TF_TOPIC]), (TF_STATIC_TOPIC, *_DERIVED[TF_STATIC_TOPIC])]
        if self.own_description:
            topics.append((self.description_topic, *_DERIVED[ROBOT_DESCRIPTION]))
        return topics

    def derive(self, batch: list[tuple[str, int, int, bytes]]
               ) -> list[tuple[str, int, int, bytes]]:
        """Derive the /tf (etc.) messages of a batch of joint states, logged with each state."""
        import numpy as np

        times, stamps_ns, rows = [], [], []
        for _, received, published, data in batch:
            msg = deserialize_message(data, JointState)
            names = tuple(msg.name)
            columns = self._columns.get(names)
            if columns is None:
                try:
                    columns = self._columns[names] = self.frames.order(names)
                except KeyError as err:
                    self._logger.warn(f'no /tf for joint states: {err.args[0]}',
                                      throttle_duration_sec=5.0)
                    continue
            if len(msg.position) != len(names):
                continue
            times.append((received, published))
            stamps_ns.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            rows.append(np.asarray(msg.position)[columns])
        if not rows:
            return []
        out = []
        if not self._started:
            self._started = True
            received, published = times[0]
            out.append((TF_STATIC_TOPIC, received, published,
                        self.frames.tf_static_message(stamps_ns[0])))
            if self.own_description:
                out.append((self.description_topic, received, published, self.urdf))
        messages = self.frames.tf_messages(np.array(stamps_ns), np.array(rows))
        out.extend((TF_TOPIC, r, p, data) for (r, p), data in zip(times, messages))
        return out

    def derive_base(self, batch: list[tuple[str, int, int, bytes]]
                    ) -> list[tuple[str, int, int, bytes]]:
        """Derive the /tf world -> torso of a batch of base states, logged with each state."""
        import numpy as np
        from nav_msgs.msg import Odometry

        from biped_control.ros.floating_messages import base_state_arrays

        times, stamps_ns, poses = [], [], []
        for _, received, published, data in batch:
            try:
                stamp, q_base, _ = base_state_arrays(deserialize_message(data, Odometry))
            except ros_interface.MessageError as err:
                self._logger.warn(f'no /tf for base state: {err}', throttle_duration_sec=5.0)
                continue
            times.append((received, published))
            stamps_ns.append(stamp)
            poses.append(q_base)
        if not poses:
            return []
        messages = self.frames.base_tf_messages(np.array(stamps_ns), np.array(poses))
        return [(TF_TOPIC, r, p, data) for (r, p), data in zip(times, messages)]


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
        description_topic = self.resolve_topic_name(ROBOT_DESCRIPTION)
        self._robot = (_RobotInBag(self, robot, description_topic not in requested)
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
            msgtype, contract = known[clock]
            self._subscribe(clock, msgtype, subscription_qos('RELIABLE', 'TRANSIENT_LOCAL'),
                            contract, record=False)
        for name in requested:
            if name in self._topics or name in self._waiting:
                continue
            if name in known:
                msgtype, contract = known[name]
                durability = (contract.durability.name if contract is not None
                              else 'VOLATILE')
                self._subscribe(name, msgtype, subscription_qos('RELIABLE', durability),
                                contract)
            else:
                self._waiting.append(name)
                self.get_logger().info(f'waiting for topic {name}')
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

    def _subscribe(self, name: str, msgtype: str, qos: QoSProfile,
                   contract: QoSProfile | None, record: bool = True) -> None:
        try:
            cls = message_class(msgtype)
            self._bag.check_type(msgtype)
        except (ImportError, AttributeError, ValueError, TypesysError) as err:
            self.get_logger().error(f'cannot record {name} ({msgtype}): {err}')
            return
        topic = _Recorded(name, msgtype, contract, record=record)
        if name.rsplit('/', 1)[-1] == ros_interface.JOINT_STATES:
            topic.gaps = stamps.WriterGaps()
        events = SubscriptionEventCallbacks(
            matched=lambda status: self._on_matched(topic, status),
            message_lost=lambda status: self._on_lost(topic, status))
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
                          if name == TF_TOPIC and self._robot.base_topic else 'joint_states')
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


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    """Parse the command line without its ROS arguments (argv[0] is the program name)."""
    parser = argparse.ArgumentParser(
        prog='bag_recorder', description='Record topics to a rosbag2 bag (MCAP storage).')
    parser.add_argument('topics', nargs='*', metavar='TOPIC',
                        help='topics to record (default: the pipeline topics and joint_goal)')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='bag directory to create (default: rosbag2_YYYY_MM_DD-HH_MM_SS); '
                             'it must not exist')
    parser.add_argument('--use-sim-time', action='store_true',
                        help='log each message at the sim time of the newest /clock received '
                             'before it (as ros2 bag record --use-sim-time), not its receive '
                             'time')
    parser.add_argument('--no-robot', action='store_true',
                        help='do not add /robot_description, /tf_static and /tf (computed from '
                             'joint_states) to the bag')
    return parser.parse_args(remove_ros_args(argv)[1:])


def recorded_robot(argv: list[str]) -> RobotDescription:
    """
    Return the robot the recorder puts in the bag, from its ROS arguments in `argv`.

    The description of the last ``--params-file`` (else the installed file), with every
    ``-p [NODE:]NAME:=VALUE`` rule that names a parameter of the robot description and aims
    at all nodes or at this one applied in order. A bad file or value raises ConfigError.
    """
    robot = load_config(robot_parameter_file(argv)).robot
    names = {f.name for f in fields(RobotDescription)}
    changes = {rule.name: rule.value for rule in parse_command_line(argv).rules
               if rule.name in names and (rule.node is None
                                          or matches(rule.node, f'/{NODE_NAME}'))}
    return with_changes(robot, **changes) if changes else robot


def robot_parameter_file(argv: list[str]) -> str | None:
    """Return the last ``--params-file`` of the ROS arguments in `argv` (or None)."""
    path, in_ros_args = None, False
    for previous, arg in zip(argv, argv[1:]):
        if previous == '--ros-args':
            in_ros_args = True
        elif previous == '--':
            in_ros_args = False
        if in_ros_args and previous == '--params-file':
            path = arg
    return path


def main(args: list[str] | None = None) -> int:
    """Record until Ctrl-C or SIGTERM; exit 1 if the output exists or a write fails."""
    argv = sys.argv if args is None else args
    options = parse_arguments(argv)
    output = options.output or Path(time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S'))
    if output.exists():
        print(f"[ERROR] bag_recorder: output directory '{output}' exists already; "
              'not overwriting it', file=sys.stderr, flush=True)
        return 1
    topics = options.topics or default_topics()
    robot = None
    if not options.no_robot:
        try:
            robot = recorded_robot(argv)
        except (ConfigError, OSError) as err:
            print(f'[FATAL] parameter error: {err}', file=sys.stderr, flush=True)
            return 2
    recorders: list[BagRecorder] = []

    def create() -> BagRecorder:
        recorders.append(BagRecorder(output, topics, sim_time=options.use_sim_time,
                                     robot=robot))
        return recorders[-1]

    try:
        code = run_node(create, NODE_NAME, argv)
    except OSError as err:
        print(f'[ERROR] bag_recorder: {bag_writer.describe_error(err, output)}',
              file=sys.stderr, flush=True)
        return 1
    return 1 if code == 0 and recorders and recorders[0].failure else code


if __name__ == '__main__':
    sys.exit(main())
