"""
ROS parameters from the config schema: declared with descriptors, validated, one line on error.

Parameters are declared from the dataclass schema of :mod:`biped_control.config` (one
description, unit and range per field), with defaults read from the installed
`config/biped.yaml`, so `--params-file` and `-p` override exactly what the file holds. The
declared values are then validated by the same schema; a bad value raises
:class:`ParameterError`, which :func:`biped_control.ros.runner.run_node` reports in one line
naming the parameter.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from biped_control.config import (
    NODE_SECTIONS, SHARED_SECTION, ConfigError, RobotDescription, build_section,
    read_parameter_file)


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
