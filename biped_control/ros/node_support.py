"""
rclpy plumbing shared by the nodes: parameters from the config schema, and `main`.

Parameters are declared from the dataclass schema of :mod:`biped_control.config` (one
description, unit and range per field), with defaults read from the installed
`config/biped.yaml`, so `--params-file` and `-p` override exactly what the file holds. The
declared values are then validated by the same schema; a bad value ends the node at start-up
with one line naming the parameter.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from typing import Any, Callable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.callback_groups import CallbackGroup
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from biped_control.config import (
    NODE_SECTIONS, SHARED_SECTION, ConfigError, RobotDescription, build_section,
    default_config_path, read_parameter_file)
from biped_control.ros.graceful_stop import STOP
from biped_control.ros.messages import type_name
from biped_control.ros.scheduling import CPU_LATENCY_DEVICE, CpuLatencyRequest, use_fifo_priority

#: Longest wait of the main loop before it looks at the stop request [s].
STOP_POLL = 0.1
#: Longest a stopping node waits for its readers to acknowledge what it published [s].
FLUSH_TIMEOUT = 3.0


class ParameterError(ConfigError):
    """A node's parameter is invalid; raised at start-up and reported in one line."""


def _descriptor(name: str, meta: dict[str, Any], read_only: bool) -> ParameterDescriptor:
    unit = f" [{meta['unit']}]" if meta['unit'] else ''
    descriptor = ParameterDescriptor(name=name, description=f"{meta['description']}{unit}",
                                     read_only=read_only, dynamic_typing=True)
    if meta['kind'] == 'float' and meta['low'] is not None and meta['high'] is not None:
        low = 0.0 if meta['positive'] else meta['low']
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(low), to_value=float(meta['high']), step=0.0)]
    if meta['kind'] == 'int':
        descriptor.integer_range = [IntegerRange(
            from_value=int(meta['low']), to_value=int(meta['high']), step=1)]
    if meta['choices']:
        descriptor.additional_constraints = f"one of: {', '.join(meta['choices'])}"
    return descriptor


def declare_section(node: Node, cls: type, section: str, *,
                    dynamic: tuple[str, ...] = ()) -> Any:
    """
    Declare every field of config dataclass `cls` on `node` and return the validated value.

    Defaults come from the package's parameter file, section `section`; fields named in
    `dynamic` may be changed at run time (the caller validates them), the rest are read-only.
    """
    defaults = read_parameter_file()[section]
    values = {}
    for field in dataclasses.fields(cls):
        descriptor = _descriptor(field.name, field.metadata, field.name not in dynamic)
        default = defaults[field.name]
        try:
            parameter = node.declare_parameter(field.name, default, descriptor)
        except ParameterException as err:
            raise ParameterError(f'{field.name}: {err}') from err
        values[field.name] = parameter.value
    try:
        return build_section(cls, values, section)
    except ConfigError as err:
        raise ParameterError(str(err)) from err


def declare_robot(node: Node) -> RobotDescription:
    """Declare the shared robot description parameters (read-only) and validate them."""
    return declare_section(node, RobotDescription, SHARED_SECTION)


def declare_node_config(node: Node, section: str, *, dynamic: tuple[str, ...] = ()) -> Any:
    """Declare and validate the settings of node `section` (a key of NODE_SECTIONS)."""
    return declare_section(node, NODE_SECTIONS[section], section, dynamic=dynamic)


def use_package_dds_profile() -> None:
    """
    Point Fast DDS at the package's `config/fastdds.xml` unless the user chose a profile.

    It shortens the participant announcement and heartbeat periods so that late-matching
    readers and lost samples are repaired within milliseconds (see the file). Must run before
    the first participant of the process is created.
    """
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'):
        if os.environ.get(name):
            return
    profile = default_config_path().parent / 'fastdds.xml'
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)


def use_cpu_latency(node: Node, microseconds: int) -> CpuLatencyRequest | None:
    """Hold a CPU wake-up latency request for `node`; log the outcome, None if refused."""
    try:
        request = CpuLatencyRequest(microseconds)
    except OSError as err:
        node.get_logger().warning(
            f'cannot request a CPU wake-up latency of {microseconds} us ({CPU_LATENCY_DEVICE}: '
            f'{err.strerror}; needs root): CPUs idle as usual')
        return None
    node.get_logger().info(f'CPU wake-up latency bounded to {microseconds} us while this node '
                           f'runs ({CPU_LATENCY_DEVICE})')
    return request


def use_realtime_priority(node: Node, priority: int) -> bool:
    """Run `node`'s process under SCHED_FIFO at `priority`; log the outcome, True if done."""
    error = use_fifo_priority(priority)
    if error is None:
        node.get_logger().info(f'realtime scheduling: SCHED_FIFO priority {priority}')
    else:
        node.get_logger().warning(f'{error}: normal scheduling')
    return error is None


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

    Asking the graph costs ~60 us, so while the match counts stay the same the answer is
    reused for up to REFRESH seconds; no reader or no writer matched is answered at once.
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
    that timers and services run; a stop request (:data:`~biped_control.ros.graceful_stop.STOP`)
    ends a burst at its next take. Messages are still taken one
    at a time, in order, from the same subscription: nothing is skipped or reordered.

    Polling. On a small virtual machine a thread that blocks and is woken again pays for two
    context switches and a cold cache, more than a step's work. With `poll` > 0 the pump
    first polls the subscription for up to `poll` seconds (yielding the core between tries,
    so that the DDS receive thread that delivers the message can run), and blocks only then.
    It polls only while the previous message came within `engage` seconds (lockstep: the
    answer comes back in ~0.2-0.4 ms); after a slower one (a paced stream such as the
    realtime mode's 1 kHz, a paused plant) it blocks at once until a message comes quickly
    again, so that a paced stream does not keep a core busy. Only a single-threaded caller
    should poll: the polling thread keeps the GIL between its tries.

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

    def destroy(self) -> None:
        """Release the wait set (call before the node is destroyed)."""
        self._wait_set.destroy_when_not_in_use()


class NeverExecuted(CallbackGroup):
    """
    A callback group whose entities the executor never waits for nor runs.

    For a subscription that a thread of the node takes from itself (SubscriptionPump) or
    that is read on demand (SimTimeOnDemand).
    """

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass


class SimTimeOnDemand:
    """
    The latest `/clock` time, read when asked: for a node that needs sim time now and then.

    rclpy's time source follows `/clock` with a callback per message, which in the lockstep
    loop is one executor wake-up per step (a few hundred microseconds of Python) in a node
    that otherwise idles: on two cores the trajectory planner's `/clock` callbacks cost the
    loop about a third of its rate. This keeps a `/clock` reader (best effort, depth 1, like
    rclpy's time source) in a callback group that the executor never runs, and takes its
    newest message when :meth:`now_ns` is called. Switch the node's own ``use_sim_time`` off,
    or the time source subscribes `/clock` as well.
    """

    def __init__(self, node: Node, topic: str = '/clock') -> None:
        """Subscribe `topic` (rosgraph_msgs/Clock) for `node`, outside its executor."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        # rclpy's time source profile: it matches every /clock writer.
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._subscription = node.create_subscription(
            Clock, topic, lambda _msg: None, qos, callback_group=NeverExecuted())
        self._latest: int | None = None

    def now_ns(self) -> int | None:
        """Return the newest `/clock` time [ns], or None if none has been received yet."""
        handle = self._subscription.handle
        with handle:
            while (taken := handle.take_message(self._subscription.msg_type, False)) is not None:
                stamp = taken[0].clock
                self._latest = stamp.sec * 1_000_000_000 + stamp.nanosec
        return self._latest


def create_executor(context: Any = None) -> Executor:
    """Create the executor that spins a node (see :class:`SubscriptionPump` for the choice)."""
    return SingleThreadedExecutor(context=context)


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             node_name: str | None = None) -> int:
    """
    Create the node and spin it until Ctrl-C or SIGTERM; the body of every node's `main`.

    A parameter error ends the process with status 2 and one line on stderr naming the
    parameter, without a traceback. With `node_name`, plain ``-p name:=value`` rules win over
    the parameter file's section of that node (see :func:`command_line_wins`). On a stop
    request the node's own threads are stopped first (its ``stop_work()``, if it has one),
    then its publishers wait up to FLUSH_TIMEOUT for their readers' acknowledgements (see
    :mod:`biped_control.ros.graceful_stop`), so nothing it published is lost to a reader that was
    still catching up.
    """
    use_package_dds_profile()
    rclpy.init(args=args if node_name is None else command_line_wins(args, node_name),
               signal_handler_options=SignalHandlerOptions.NO)
    STOP.install()
    node = None
    try:
        node = factory()
        executor = create_executor()
        executor.add_node(node)
        while not STOP.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=STOP_POLL)
    except ParameterError as err:
        print(f'[FATAL] parameter error: {err}', file=sys.stderr, flush=True)
        return 2
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            if hasattr(node, 'stop_work'):
                node.stop_work()
            if rclpy.ok():
                flush_publishers(node, FLUSH_TIMEOUT)
            node.destroy_node()
        rclpy.try_shutdown()
        STOP.uninstall()
    return 0


def flush_publishers(node: Node, timeout: float) -> bool:
    """Wait up to `timeout` [s] in all for every reliable reader to acknowledge `node`'s data."""
    deadline = time.monotonic() + timeout
    acknowledged = True
    for publisher in node.publishers:
        remaining = max(0.0, deadline - time.monotonic())
        acknowledged &= publisher.wait_for_all_acked(Duration(seconds=remaining))
    if not acknowledged:
        node.get_logger().warning(
            f'stopping: not every reader acknowledged the last messages within {timeout:g} s')
    return acknowledged


def command_line_wins(args: list[str] | None, node_name: str) -> list[str]:
    """
    Return `args` (default `sys.argv`) with plain `-p name:=value` rules aimed at `node_name`.

    rcl files a plain `-p` rule under the `/**` wildcard, and rclpy lays a parameter file's
    node section over `/**`, so `--params-file biped.yaml -p mode:=fast` would silently keep
    the file's `mode` of section `mujoco_plant`. Prefixing each plain rule with the node's
    name (`-p mujoco_plant:mode:=fast`, which rcl supports) makes the command line win, as
    ROS users expect. A `-r __node:=other` remap in `args` is honoured.
    """
    args = list(sys.argv if args is None else args)
    for i, arg in enumerate(args[:-1]):
        if arg in ('-r', '--remap') and args[i + 1].startswith('__node:='):
            node_name = args[i + 1].split(':=', 1)[1]
    out, in_ros_args = [], False
    for i, arg in enumerate(args):
        previous = args[i - 1] if i > 0 else ''
        if in_ros_args and previous in ('-p', '--param') and ':=' in arg:
            name = arg.split(':=', 1)[0]
            if ':' not in name:
                arg = f'{node_name}:{arg}'
        if arg == '--ros-args':
            in_ros_args = True
        elif arg == '--':
            in_ros_args = False
        out.append(arg)
    return out
