"""
The ``--help`` of the node executables: usage, every parameter from the schema, exit codes.

Pure (no rclpy): the text is built from :mod:`biped_control.config` (description, unit, range
of every field), the installed `biped.yaml` (the defaults) and the topic layouts of
:mod:`biped_control.ros.topics`, so it cannot drift from what the node declares.
"""

from __future__ import annotations

import dataclasses
import textwrap
from typing import Any

from biped_control.config import (
    NODE_SECTIONS, SHARED_SECTION, RobotDescription, default_config_path, read_parameter_file)
from biped_control.ros.param_sources import describe_range
from biped_control.ros.topics import TERM_NAMES, TORQUE_TERMS

_WIDTH = 99
_ROLES = {
    'trajectory_planner': 'publishes the plan (the paper\'s sweep, then a quintic move for '
                          'every joint_goal) on joint_reference',
    'computed_torque_controller': 'answers every joint_states with the computed-torque '
                                  'command on effort_commands',
    'mujoco_plant': 'MuJoCo physics: publishes /clock and joint_states, applies '
                    'effort_commands',
}
_PRECEDENCE = (
    'Sources, later wins: the installed biped.yaml (/** and this node\'s section), each '
    '--params-file in order (its wildcard sections, then the sections naming this node), '
    'each -p [NODE:]NAME:=VALUE in order, then ros2 param set at run time (the dynamic '
    'parameters). A bad name or value from any source ends the node at start-up (exit 2).')
_EXIT = 'Exit status: 0 stopped, 1 failure at run time, 2 bad parameter or argument, ' \
        '130 interrupted during start-up.'


def _describe(meta: dict[str, Any]) -> str:
    """Return a field's kind, unit and range, e.g. ``float [Hz], > 0 and <= 1000``."""
    kind = meta['kind'].replace('_list', f"[{meta['length']}]") if meta['length'] else \
        meta['kind']
    unit = f" [{meta['unit']}]" if meta['unit'] else ''
    words = describe_range(meta)
    return f'{kind}{unit}' + (f', {words}' if words else '')


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list):
        return '[' + ', '.join(_value(v) for v in value) + ']'
    return f'{value}'


def _section(title: str, cls: type, defaults: dict[str, Any]) -> list[str]:
    lines = [f'{title}:']
    for field in dataclasses.fields(cls):
        meta = field.metadata
        head = f'  {field.name}  {_describe(meta)}, default {_value(defaults.get(field.name))}'
        lines.append(head)
        lines += textwrap.wrap(meta['description'], _WIDTH, initial_indent=' ' * 6,
                               subsequent_indent=' ' * 6)
    return lines


def node_usage(kind: str) -> str:
    """Return the ``--help`` text of the node executable of `kind` (a key of NODE_SECTIONS)."""
    installed = default_config_path()
    sections = read_parameter_file(installed)
    shared = sections.get(SHARED_SECTION, {})
    lines = [f'usage: {kind} [-h] [--ros-args [--params-file FILE] [-p [NODE:]NAME:=VALUE] '
             '[-r __ns:=/NS] [-r __node:=NAME] ...]', '',
             f'{kind}: {_ROLES[kind]}.', '']
    lines += textwrap.wrap(_PRECEDENCE, _WIDTH) + ['', f'Defaults from {installed}.', '']
    lines += _section(f'Parameters of {kind}', NODE_SECTIONS[kind], sections.get(kind, {}))
    lines += ['']
    lines += _section('Robot description (shared, read-only)', RobotDescription, shared)
    lines += [f"  use_sim_time  bool, default {_value(shared.get('use_sim_time', False))}",
              '      ROS time from /clock; the plan is in the sim time of the joint_states '
              'stamps either way']
    if kind == 'computed_torque_controller':
        rows = ', '.join(f'{i} {name}' for i, name in enumerate(TERM_NAMES))
        lines += ['', f'Topic {TORQUE_TERMS} (std_msgs/Float64MultiArray, {len(TERM_NAMES)} x '
                  f'joints, dims term x joint): rows {rows} (total = applied).']
    lines += ['', _EXIT]
    return '\n'.join(lines)
