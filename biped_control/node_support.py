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
import os
import sys
from typing import Any, Callable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from biped_control.config import (
    NODE_SECTIONS, SHARED_SECTION, ConfigError, RobotDescription, build_section,
    default_config_path, read_parameter_file)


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


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             node_name: str | None = None) -> int:
    """
    Create the node and spin it until Ctrl-C or SIGTERM; the body of every node's `main`.

    A parameter error ends the process with status 2 and one line on stderr naming the
    parameter, without a traceback. With `node_name`, plain ``-p name:=value`` rules win over
    the parameter file's section of that node (see :func:`command_line_wins`).
    """
    use_package_dds_profile()
    rclpy.init(args=args if node_name is None else command_line_wins(args, node_name))
    node = None
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except ParameterError as err:
        print(f'[FATAL] parameter error: {err}', file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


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
