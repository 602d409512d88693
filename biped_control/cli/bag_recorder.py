"""
Record topics to a rosbag2 bag (MCAP storage, metadata version 9), like `ros2 bag record`.

    python -m biped_control.cli.bag_recorder -o DIR [TOPIC ...] [--ros-args ...]

Without topics it records the pipeline (`ros_interface.PIPELINE_TOPICS` and `joint_goal`).
Subscriptions are raw: the serialized CDR bytes go into the bag as they arrived, never decoded
or re-encoded. Pipeline topics are subscribed at once with the contract's reliability and
durability (RELIABLE; TRANSIENT_LOCAL for the plan, so a plan latched before the recorder
started is recorded) and a deep history; other topics are waited for in the graph and
subscribed with the type and QoS their publishers offer. Each message is stamped with its
receive time (system clock, ns), as `ros2 bag record` does; `offered_qos_profiles` are those
of the publishers seen at the first message (the contract's profile when none is known).

Nothing is dropped silently: the executor takes every pending message of a topic in one
callback and hands it to a writer thread (file I/O never blocks the executor), and the
`joint_states` stamps are checked for gaps (a step > 1.5x the smallest step), which are
logged as they happen and counted in the summary. SIGINT or SIGTERM: the remaining received
messages are taken, the bag is closed (MCAP summary and footer, `metadata.yaml`) and the
per-topic counts and the gap count are logged. Chunks are closed every `flush_period` so that
a killed recorder loses only the last fraction of a second (see
:mod:`biped_control.ros.bag_writer`).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType)
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.utilities import remove_ros_args
from rosbags.rosbag2 import WriterError
from rosbags.typesys import TypesysError

from biped_control.ros import bag_writer, interface as ros_interface, qos_match, stamps
from biped_control.ros.parameters import ParameterError
from biped_control.ros.runner import run_node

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
    """Return the topics recorded when none are named: the pipeline's and `joint_goal`."""
    return [*ros_interface.PIPELINE_TOPICS, ros_interface.JOINT_GOAL]


def _known_topics() -> dict[str, str]:
    return {**ros_interface.PIPELINE_TOPICS,
            ros_interface.JOINT_GOAL: 'sensor_msgs/msg/JointState'}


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


@dataclass
class _Recorded:
    """One recorded topic: its subscription, what was received, the stamp-gap check."""

    name: str
    msgtype: str
    contract_qos: QoSProfile | None
    subscription: Subscription | None = None
    received: int = 0
    announced: bool = False
    gaps: stamps.StampGaps | None = None
    offered: list[Any] = field(default_factory=list)
    lost: int = 0
    first_stamp: int | None = None
    last_stamp: int | None = None


class BagRecorder(Node):
    """Subscribes raw to the requested topics and writes every message to an MCAP bag."""

    def __init__(self, output: Path, topics: list[str]) -> None:
        """Open the bag in `output` (must not exist) and subscribe to `topics`."""
        super().__init__(NODE_NAME)
        chunk_bytes = self._declare(
            'chunk_size', bag_writer.CHUNK_BYTES, ParameterDescriptor(
                type=ParameterType.PARAMETER_INTEGER, read_only=True,
                description='close an MCAP chunk once it holds this many bytes [bytes]',
                integer_range=[IntegerRange(from_value=4096, to_value=64 * 2**20, step=1)]))
        flush_period = self._declare(
            'flush_period', bag_writer.FLUSH_PERIOD, ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE, read_only=True,
                description='close the open chunk and flush the file at least this often: '
                            'the most a killed recorder loses [s]',
                floating_point_range=[FloatingPointRange(from_value=0.01, to_value=60.0)]))
        self._output = output
        self._bag = bag_writer.BagWriter(output, chunk_bytes=chunk_bytes,
                                         flush_period=flush_period)
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._topics: dict[str, _Recorded] = {}
        self._waiting: list[str] = []
        self._writer_error_logged = False
        known = {self.resolve_topic_name(name): (msgtype, ros_interface.TOPIC_QOS.get(name))
                 for name, msgtype in _known_topics().items()}
        for requested in dict.fromkeys(topics):
            name = self.resolve_topic_name(requested)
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
                   contract: QoSProfile | None) -> None:
        try:
            cls = message_class(msgtype)
            self._bag.check_type(msgtype)
        except (ImportError, AttributeError, ValueError, TypesysError) as err:
            self.get_logger().error(f'cannot record {name} ({msgtype}): {err}')
            return
        topic = _Recorded(name, msgtype, contract)
        if name.rsplit('/', 1)[-1] == ros_interface.JOINT_STATES:
            topic.gaps = stamps.StampGaps()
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
            self.get_logger().info(f'recording {len(self._topics)} topics to {self._output}')

    def _check(self) -> None:
        """Wall-clock timer: subscribe topics that appeared; report writer errors."""
        if self._bag.error is not None and not self._writer_error_logged:
            self._writer_error_logged = True
            self.get_logger().error(f'writing the bag failed: {self._bag.error!r}')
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
        self._bag.write_batch(batch)
        if len(batch) < SMALL_BATCH:
            # A steady high-rate stream would wake the executor for every message (~0.1 ms
            # of Python each); a short pause lets the next messages gather into one batch.
            time.sleep(COALESCE_PAUSE)

    def _received(self, topic: _Recorded, data: bytes, info: dict) -> tuple[str, int, bytes]:
        topic.received += 1
        if topic.gaps is not None:
            stamp = stamps.header_stamp_ns(data)
            step = None
            if stamp is not None:
                if topic.first_stamp is None:
                    topic.first_stamp = stamp
                topic.last_stamp = stamp
                step = topic.gaps.add(stamp)
            if step is not None and self.context.ok():  # at shutdown: the summary counts it
                self.get_logger().warn(
                    f'{topic.name}: stamp gap of {_seconds(step)} before {_seconds(stamp)} '
                    f'(typical step {_seconds(topic.gaps.min_step)}): a message was dropped',
                    throttle_duration_sec=1.0)
        return topic.name, info.get('received_timestamp') or time.time_ns(), data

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
            self._bag.write_batch(batch)
            if time.monotonic() > deadline:
                self.get_logger().error(
                    f'gave up taking the last messages after {DRAIN_TIMEOUT:g} s (at '
                    f'{topic.name}); some may not be recorded')
                return

    def summary(self, counts: dict[str, int]) -> list[str]:
        """Lines reporting messages per topic and the stamp gaps."""
        lines = [f'bag {self._output} closed: {sum(counts.values())} messages']
        for name, topic in self._topics.items():
            line = f'  {name} ({topic.msgtype}): {counts.get(name, 0)} messages'
            if counts.get(name, 0) != topic.received:
                line += f' (received {topic.received})'
            if topic.gaps is not None:
                line += (f', {topic.gaps.gaps} stamp gaps (~{topic.gaps.missing} messages '
                         'missing)')
                if topic.first_stamp is not None:
                    line += (f', stamps {_seconds(topic.first_stamp)} to '
                             f'{_seconds(topic.last_stamp)}')
            if topic.lost:
                line += f', {topic.lost} reported lost by DDS'
            lines.append(line)
        for name in self._waiting:
            lines.append(f'  {name}: never appeared, not recorded')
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
        if self._bag.error is not None:
            logger.error(f'the bag is incomplete: {self._bag.error!r}')


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    """Parse the command line without its ROS arguments (argv[0] is the program name)."""
    parser = argparse.ArgumentParser(
        prog='bag_recorder', description='Record topics to a rosbag2 bag (MCAP storage).')
    parser.add_argument('topics', nargs='*', metavar='TOPIC',
                        help='topics to record (default: the pipeline topics and joint_goal)')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='bag directory to create (default: rosbag2_YYYY_MM_DD-HH_MM_SS); '
                             'it must not exist')
    return parser.parse_args(remove_ros_args(argv)[1:])


def main(args: list[str] | None = None) -> int:
    """Record until Ctrl-C or SIGTERM; exit 1 if the output directory exists."""
    argv = sys.argv if args is None else args
    options = parse_arguments(argv)
    output = options.output or Path(time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S'))
    if output.exists():
        print(f"[ERROR] bag_recorder: output directory '{output}' exists already; "
              'not overwriting it', file=sys.stderr, flush=True)
        return 1
    topics = options.topics or default_topics()
    try:
        return run_node(lambda: BagRecorder(output, topics), NODE_NAME, argv)
    except WriterError as err:
        print(f'[ERROR] bag_recorder: {err}', file=sys.stderr, flush=True)
        return 1


if __name__ == '__main__':
    sys.exit(main())
