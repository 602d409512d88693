"""
The body of every node's `main`: one way to start, spin and stop a node process.

:func:`run_node` sets up the process (the package's Fast DDS profile, rclpy without its signal
handlers, the graceful stop of :mod:`biped_control.process.graceful_stop`), resolves the node's
parameters itself (:mod:`biped_control.params.sources`), reports a bad parameter in one line
(exit 2), freezes what start-up made out of the collector's reach
(:mod:`biped_control.process.collector`), and on Ctrl-C or SIGTERM stops the node's own
threads, waits for its readers to acknowledge what it published, and destroys it.
"""

from __future__ import annotations

import importlib
import sys
import time
from typing import Any, Callable

import rclpy
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from biped_control.contracts.exit_codes import EXIT_OK, EXIT_USAGE
from biped_control.config import NODE_SECTIONS
from biped_control.process.collector import freeze_start_up_objects
from biped_control.process.dds_profile import use_package_dds_profile
from biped_control.process.graceful_stop import STOP
from biped_control.params.usage import node_usage
from biped_control.params.sources import ParameterError, parse_command_line
from biped_control.ros.parameters import startup_base, use_command_line

#: Longest wait of the main loop before it looks at the stop request [s].
STOP_POLL = 0.1
#: Longest a stopping node waits for its readers to acknowledge what it published [s].
FLUSH_TIMEOUT = 3.0


def create_executor(context: Any = None) -> Executor:
    """Create the executor that spins a node (the choice: :class:`.pump.SubscriptionPump`)."""
    return SingleThreadedExecutor(context=context)


def run_node(factory: Callable[[], Node], node_name: str,
             args: list[str] | None = None, floating: str | None = None,
             repeat_ends: bool = True) -> int:
    """
    Create the node and spin it until Ctrl-C or SIGTERM; the body of every node's `main`.

    `node_name` is the node's kind. A pipeline node with a floating-base variant names it in
    `floating` (``'module:Class'``): the base the node is started with (its `base` parameter,
    :func:`biped_control.ros.parameters.startup_base`) chooses between `factory` and that
    class, here and nowhere else; the floating class is imported only when chosen, so the
    fixed base never loads the floating base's stack. For the pipeline's nodes (a section of the
    parameter file) ``--help`` prints the usage (every parameter with its unit, range and default)
    and returns 0, and the parameters are resolved from the command line by
    :mod:`biped_control.params.sources` (rcl gets the rest of the ROS arguments); other
    nodes (the recorder) leave their parameters to rcl. A bad parameter, parameter file or
    ROS argument ends the process with status 2 and one line on stderr, without a traceback.
    On a stop request the node's own threads are stopped first (its ``stop_work()``, if it
    has one), then its publishers wait up to FLUSH_TIMEOUT for their readers' acknowledgements (see
    :mod:`biped_control.process.graceful_stop`), so nothing it published is lost to a reader that
    was still catching up. `repeat_ends` False (the recorder): a second SIGINT or SIGTERM
    does not end the process at once, so that it finishes what it closes.
    """
    argv = list(sys.argv if args is None else args)
    rcl_args = argv
    if node_name in NODE_SECTIONS:
        try:
            command_line = parse_command_line(argv)
        except ParameterError as err:
            return _fatal(f'parameter error: {err}')
        if command_line.help:
            print(node_usage(node_name))
            return EXIT_OK
        use_command_line(command_line, node_name)
        rcl_args = list(command_line.rcl_args)
    use_package_dds_profile()
    STOP.install(repeat_ends)
    node = None
    try:
        rclpy.init(args=rcl_args, signal_handler_options=SignalHandlerOptions.NO)
        node = _create(factory, node_name, floating)
        executor = create_executor()
        executor.add_node(node)
        freeze_start_up_objects()       # no full collection pass stops the loop for tens of ms
        while not STOP.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=STOP_POLL)
    except ParameterError as err:
        return _fatal(f'parameter error: {err}')
    except _rclpy.RCLError as err:
        return _fatal(f'bad ROS arguments: {str(err).split(", at /")[0]}')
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
    return EXIT_OK


def _create(factory: Callable[[], Node], node_name: str, floating: str | None) -> Node:
    """Create the node of the process's base: `factory`'s, or the `floating` class."""
    if floating is None or startup_base(node_name) != 'floating':
        return factory()
    module, _, name = floating.partition(':')
    return getattr(importlib.import_module(module), name)()


def _fatal(message: str) -> int:
    """Print `message` as the one [FATAL] line of a configuration error; return exit 2."""
    print(f'[FATAL] {message}', file=sys.stderr, flush=True)
    return EXIT_USAGE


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
