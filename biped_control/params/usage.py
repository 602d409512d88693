"""
The ``--help`` of the node executables: usage, every parameter from the schema, exit codes.

Pure (no rclpy): the text is built from :mod:`biped_control.config` (description, unit, range
of every field), the installed `biped.yaml` (the defaults) and the topic layouts of
:mod:`biped_control.contracts.topics`, so it cannot drift from what the node declares.
"""

from __future__ import annotations

import dataclasses
import textwrap
from typing import Any

from biped_control.config import (
    NODE_SECTIONS, SHARED_SECTION, RobotDescription, default_config_path, read_parameter_file)
from biped_control.params.sources import describe_range
from biped_control.contracts import topics as t
from biped_control.contracts.topics import FLOATING_TERM_NAMES, TERM_NAMES, TORQUE_TERMS

_WIDTH = 99
_ROLES = {
    'trajectory_planner': 'publishes the plan (the paper\'s sweep, then a quintic move for '
                          'every joint_goal) on joint_reference',
    'computed_torque_controller': 'answers every joint_states with the computed-torque '
                                  'command on effort_commands',
    'mujoco_plant': 'MuJoCo physics: publishes /clock and joint_states, applies '
                    'effort_commands',
}
#: Every topic a node of the set publishes or subscribes, and its type.
_TYPES = {**t.PIPELINE_TOPICS, **t.FLOATING_TOPICS, t.JOINT_GOAL: 'sensor_msgs/msg/JointState',
          t.JOINT_TRAJECTORY: 'trajectory_msgs/msg/JointTrajectory',
          t.PUSH: 'geometry_msgs/msg/WrenchStamped', t.ROBOT_DESCRIPTION: 'std_msgs/msg/String',
          t.TF: 'tf2_msgs/msg/TFMessage', t.TF_STATIC: 'tf2_msgs/msg/TFMessage',
          t.DIAGNOSTICS: t.DIAGNOSTICS_TYPE, t.VIEW_JOINT_STATES: 'sensor_msgs/msg/JointState',
          t.VIEW_BASE_STATE: 'nav_msgs/msg/Odometry'}
_PLANT_FIXED = ((t.CLOCK, t.JOINT_STATES, t.ROBOT_DESCRIPTION, t.TF, t.TF_STATIC,
                 t.DIAGNOSTICS, t.VIEW_JOINT_STATES),
                (t.EFFORT_COMMANDS, t.JOINT_REFERENCE))
#: Per node and base (the shared parameter `base`): (published, subscribed) topics.
TOPICS: dict[str, dict[str, tuple[tuple[str, ...], tuple[str, ...]]]] = {
    'trajectory_planner': {
        'fixed': ((t.JOINT_REFERENCE,), (t.JOINT_GOAL, t.JOINT_TRAJECTORY, t.JOINT_STATES)),
        # Goals and trajectories are refused on the floating base, in one line each.
        'floating': ((t.JOINT_REFERENCE, t.MOTION_REFERENCE), (t.JOINT_GOAL, t.JOINT_TRAJECTORY)),
    },
    'computed_torque_controller': {
        'fixed': ((t.EFFORT_COMMANDS, t.DESIRED_JOINT_STATES, t.TORQUE_TERMS),
                  (t.JOINT_REFERENCE, t.JOINT_STATES)),
        'floating': ((t.EFFORT_COMMANDS, t.TORQUE_TERMS, t.ZMP, t.SUPPORT_POLYGON),
                     (t.MOTION_REFERENCE, t.JOINT_STATES, t.BASE_STATE, *t.FOOT_WRENCHES)),
    },
    'mujoco_plant': {
        'fixed': _PLANT_FIXED,
        'floating': ((*_PLANT_FIXED[0], t.BASE_STATE, t.IMU, *t.FOOT_WRENCHES,
                      t.VIEW_BASE_STATE),
                     (*_PLANT_FIXED[1], t.PUSH)),
    },
}
_BASE_WORDS = {'fixed': 'fixed base (base: fixed, the paper: the torso welded to the world)',
               'floating': 'floating base (base: floating: the robot on its own feet)'}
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
        meta['kind'].replace('float_per_joint', 'float or float[joints]')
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


def _topics(kind: str, base: str) -> list[str]:
    """Return the lines of the topics node `kind` publishes and subscribes on `base`."""
    published, subscribed = TOPICS[kind][base]
    width = max(len(name) for name in (*published, *subscribed))
    lines = [f'  {_BASE_WORDS[base]}:']
    for verb, names in (('publishes', published), ('subscribes', subscribed)):
        lines += [f'    {verb:<10}  {name:<{width}}  {_TYPES[name]}' for name in names]
    return lines


def _terms_line(names: tuple[str, ...], base: str) -> str:
    rows = ', '.join(f'{i} {name}' for i, name in enumerate(names))
    return (f'Topic {TORQUE_TERMS} (std_msgs/Float64MultiArray, {len(names)} x joints, dims '
            f'term x joint, {base} base): rows {rows} (total = applied).')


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
    lines += [''] + textwrap.wrap(
        'Topics (relative names, but tf2\'s absolute /tf and /tf_static; types as ros2 topic '
        'list -t prints them; with use_sim_time true a node also subscribes /clock, for '
        'rclpy\'s time source):', _WIDTH)
    for base in ('fixed', 'floating'):
        lines += _topics(kind, base)
    if kind == 'computed_torque_controller':
        lines += ['', _terms_line(TERM_NAMES, 'fixed'),
                  _terms_line(FLOATING_TERM_NAMES, 'floating')]
    lines += ['', _EXIT]
    return '\n'.join(lines)
