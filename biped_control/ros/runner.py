"""
The body of every node's `main`: one way to start, spin and stop a node process.

:func:`run_node` sets up the process (the package's Fast DDS profile, rclpy without its signal
handlers, the graceful stop of :mod:`biped_control.ros.graceful_stop`), reports a bad
parameter in one line (exit 2), and on Ctrl-C or SIGTERM stops the node's own threads, waits
for its readers to acknowledge what it published, and destroys it.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Callable

import rclpy
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from biped_control.ros.dds_profile import use_package_dds_profile
from biped_control.ros.graceful_stop import STOP
from biped_control.ros.parameters import ParameterError

#: Longest wait of the main loop before it looks at the stop request [s].
STOP_POLL = 0.1
#: Longest a stopping node waits for its readers to acknowledge what it published [s].
FLUSH_TIMEOUT = 3.0


def create_executor(context: Any = None) -> Executor:
    """Create the executor that spins a node (the choice: :class:`.lockstep.SubscriptionPump`)."""
    return SingleThreadedExecutor(context=context)


def run_node(factory: Callable[[], Node], node_name: str,
             args: list[str] | None = None) -> int:
    """
    Create the node and spin it until Ctrl-C or SIGTERM; the body of every node's `main`.

    A parameter error ends the process with status 2 and one line on stderr naming the
    parameter, without a traceback. Plain ``-p name:=value`` rules win over the parameter
    file's section of node `node_name` (see :func:`command_line_wins`). On a stop
    request the node's own threads are stopped first (its ``stop_work()``, if it has one),
    then its publishers wait up to FLUSH_TIMEOUT for their readers' acknowledgements (see
    :mod:`biped_control.ros.graceful_stop`), so nothing it published is lost to a reader that was
    still catching up.
    """
    use_package_dds_profile()
    rclpy.init(args=command_line_wins(args, node_name),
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
