"""
ROS parameters from the config schema: resolved from every source, validated, declared.

The values come from :mod:`biped_control.params.sources` (the installed `biped.yaml`, the
parameter files, the ``-p`` rules, in one documented order), are validated by the schema of
:mod:`biped_control.config`, and are then declared with ``ignore_override``, so rcl's own
merging (which :func:`biped_control.ros.runner.run_node` no longer feeds) plays no part.
Every descriptor carries the field's description, unit and range, so ``ros2 param describe``
and rqt_reconfigure show them. A bad value raises :class:`ParameterError`, which `run_node`
reports in one line naming the parameter, the value and its source.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.parameter import Parameter
from rclpy.node import Node

from biped_control.config import NODE_SECTIONS, SHARED_SECTION, RobotDescription
from biped_control.params.sources import (
    CommandLine, ParameterError, Resolved, build_checked, build_robot, check_ros_parameters,
    describe_range, resolve)
from biped_control.ros.robot_topic import wait_for_urdf

__all__ = ['ParameterError', 'declare_node_config', 'declare_robot', 'startup_base',
           'use_command_line']

#: The command line and the kind (a key of NODE_SECTIONS) of this process's node: set by
#: `run_node` before the node is created; a node created otherwise has only the installed file.
_startup: dict[str, Any] = {'command_line': CommandLine(), 'kind': None}


def use_command_line(command_line: CommandLine, kind: str) -> None:
    """Make `command_line` the parameter sources of this process's node of `kind`."""
    _startup.update(command_line=command_line, kind=kind, key=None)


def _descriptor(name: str, meta: dict[str, Any], read_only: bool) -> ParameterDescriptor:
    unit = f" [{meta['unit']}]" if meta['unit'] else ''
    descriptor = ParameterDescriptor(name=name, description=f"{meta['description']}{unit}",
                                     read_only=read_only, dynamic_typing=True)
    low = 0.0 if meta['positive'] else meta['low']
    # rclpy checks a floating-point range on a double only: a per-joint list is checked here.
    if meta['kind'] in ('float', 'float_per_joint') and (low is not None
                                                         or meta['high'] is not None):
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(-math.inf if low is None else low),
            to_value=float(math.inf if meta['high'] is None else meta['high']), step=0.0)]
    elif meta['kind'] == 'int':
        descriptor.integer_range = [IntegerRange(
            from_value=int(meta['low']), to_value=int(meta['high']), step=1)]
    words = describe_range(meta)
    if meta['length']:
        words = f"{meta['length']} values" + (f', each {words}' if words else '')
    if meta['kind'] == 'float_per_joint':
        words = 'a number, or a list of one per joint' + (f', each {words}' if words else '')
    if words and (meta['positive'] or meta['kind'] not in ('float', 'int')):
        descriptor.additional_constraints = words
    return descriptor


def _resolved(node: Node, kind: str) -> Resolved:
    """Resolve `node`'s parameters once (declare_robot and declare_node_config share it)."""
    key = (id(node), kind)
    if _startup.get('key') != key:
        _startup.update(key=key, resolved=resolve(_startup['command_line'], kind,
                                                  node.get_fully_qualified_name()))
    return _startup['resolved']


def _kind(node: Node) -> str:
    kind = _startup['kind'] or node.get_name()
    if kind not in NODE_SECTIONS:
        raise ParameterError(f'{node.get_name()}: not a node of this package '
                             f"({', '.join(NODE_SECTIONS)})")
    return kind


def _declare(node: Node, cls: type, section: str, resolved: Resolved,
             dynamic: tuple[str, ...]) -> Any:
    return _declared(node, build_checked(cls, section, resolved), dynamic)


def _declared(node: Node, settings: Any, dynamic: tuple[str, ...]) -> Any:
    """Declare every field of the validated `settings` on `node`; return them."""
    for field in dataclasses.fields(type(settings)):
        value = getattr(settings, field.name)
        value = list(value) if isinstance(value, tuple) else value
        node.declare_parameter(field.name, value,
                               _descriptor(field.name, field.metadata,
                                           field.name not in dynamic),
                               ignore_override=True)
    return settings


def declare_robot(node: Node) -> RobotDescription:
    """
    Declare the shared robot description (read-only) from every source and validate it.

    With ``robot_description_file`` or ``robot_description`` set it is that URDF's robot (its
    ``joint_names`` the URDF's moving joints: :func:`biped_control.params.sources.build_robot`);
    with ``robot_description_topic`` the node first waits for the URDF there
    (:func:`biped_control.ros.robot_topic.wait_for_urdf`). Also checks every source of this
    node's parameters (unknown names, bad files), and gives ``use_sim_time`` its resolved
    value (the installed file's without another source).
    """
    resolved = _resolved(node, _kind(node))
    check_ros_parameters(resolved)
    topic = resolved.values['robot_description_topic']
    if topic and not resolved.sources.get('robot_description', '').startswith('topic '):
        for given in ('robot_description_file', 'robot_description'):
            if resolved.values[given]:
                raise ParameterError(
                    f'robot_description_topic: {topic!r} and {given} (from '
                    f'{resolved.sources[given]}) both give the URDF; give one')
        text, name = wait_for_urdf(node, str(topic))
        resolved.set('robot_description', text, f'topic {name}')
    use_sim_time = resolved.values['use_sim_time']
    if node.get_parameter('use_sim_time').value != use_sim_time:
        node.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, use_sim_time)])
    return _declared(node, build_robot(resolved), ())


def _startup_name(kind: str) -> str:
    """Return the node's fully qualified name to be, from the ``__ns`` / ``__node`` remaps."""
    namespace, name = '', kind
    args = list(_startup['command_line'].rcl_args)
    for flag, rule in zip(args, args[1:]):
        left, sep, value = rule.partition(':=')
        target, _, key = left.rpartition(':')
        if flag not in ('-r', '--remap') or not sep or target not in ('', kind):
            continue
        if key == '__ns':
            namespace = '/' + value.strip('/') if value.strip('/') else ''
        elif key in ('__node', '__name'):
            name = value
    return f'{namespace}/{name}'


def startup_base(kind: str) -> str:
    """
    Return the `base` (fixed or floating) the node of `kind` is started with, before it exists.

    The node modules choose their node class by it: one executable, one node name, for both
    bases. A bad value raises ParameterError as :func:`declare_robot` would.
    """
    resolved = resolve(_startup['command_line'], kind, _startup_name(kind))
    return build_checked(RobotDescription, SHARED_SECTION, resolved).base


def declare_node_config(node: Node, section: str, *, dynamic: tuple[str, ...] = ()) -> Any:
    """
    Declare and validate the settings of node `section` (a key of NODE_SECTIONS).

    Fields named in `dynamic` may be changed at run time (the caller validates them), the
    rest are read-only.
    """
    return _declare(node, NODE_SECTIONS[section], section, _resolved(node, section), dynamic)
