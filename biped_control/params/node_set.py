"""
The pipeline's node set: which nodes run, with which arguments — for both launchers (no rclpy).

`biped_launch` and `launch/biped.launch.py` both build their processes from here, so they
cannot diverge: the same nodes, in the same order, each with the ROS arguments
:func:`node_ros_arguments` gives for the same launch arguments (:data:`LAUNCH_ARGUMENTS`,
``name:=value`` on either command line). Every node parameter is a launch argument of its
name (:func:`parameter_arguments`); given, it becomes a ``-p`` rule of each node that has
it, after the parameter file, so it wins over every file
(:mod:`biped_control.params.sources`); left empty, the files decide. :func:`check_node_set`
resolves and validates every node's parameters from those arguments without starting
anything, as each node will.
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from biped_control.config import NODE_SECTIONS, RobotDescription
from biped_control.params.sources import (
    ParameterError, build_checked, build_robot, check_ros_parameters, parse_command_line,
    resolve)
from biped_control.contracts.topics import (
    ACTION_TOPICS, DIAGNOSTICS, FLOATING_TOPICS, JOINT_GOAL, JOINT_TRAJECTORY, PIPELINE_TOPICS,
    PUSH)

PACKAGE = 'biped_control'


@dataclass(frozen=True)
class NodeSpec:
    """One process of the set: its executable (also its node name) and its Python module."""

    executable: str
    module: str


#: The pipeline's nodes in start order.
NODES = (
    NodeSpec('trajectory_planner', 'biped_control.ros.planner_node'),
    NodeSpec('computed_torque_controller', 'biped_control.ros.controller_node'),
    NodeSpec('mujoco_plant', 'biped_sim.plant_node'),
)
#: The recorder, started first (and stopped last) when recording.
RECORDER = NodeSpec('bag_recorder', 'biped_control.cli.bag_recorder')


@dataclass(frozen=True)
class LaunchArgument:
    """A launch argument; `parameter` names the parameter it sets in each of `nodes`."""

    name: str
    default: str
    description: str
    nodes: tuple[str, ...] = ()
    parameter: str | None = None


#: What a parameter's launch argument says when it is left empty.
_FROM_FILES = "(empty: the parameter files' value)"
#: Launch defaults that differ from the files': a launch starts the whole set, so its planner
#: has no plant already running to look for (`start_wait` matters to a planner restarted by
#: hand beside a running plant) and publishes the sweep at once.
LAUNCH_DEFAULTS = {'start_wait': '0.0'}


def parameter_arguments() -> list[LaunchArgument]:
    """
    Return one launch argument per node parameter, named as the parameter, from the schema.

    Every parameter of the shared section, of each node's section and ``use_sim_time``; a
    name that several nodes have (``timestep``) sets it in each of them. The descriptions
    are the schema's (the first node's), with the unit and the nodes it goes to.
    """
    executables = tuple(spec.executable for spec in NODES)
    found: dict[str, tuple[tuple[str, ...], str]] = {'use_sim_time': (
        executables, "true: the nodes' clocks follow /clock (the plan's times are the plant's "
        'stamps either way)')}
    sections = [(RobotDescription, executables)] + [
        (NODE_SECTIONS[name], (name,)) for name in executables]
    for cls, nodes in sections:
        for spec in dataclasses.fields(cls):
            unit = f" [{spec.metadata['unit']}]" if spec.metadata['unit'] else ''
            known, text = found.get(spec.name, ((), f"{spec.metadata['description']}{unit}"))
            found[spec.name] = (known + nodes, text)

    def whose(nodes: tuple[str, ...]) -> str:
        return 'every node' if nodes == executables else ', '.join(nodes)
    return [LaunchArgument(name, LAUNCH_DEFAULTS.get(name, ''),
                           f'{whose(nodes)}: {text} '
                           + ('(a launch starts its own plant)' if name in LAUNCH_DEFAULTS
                              else _FROM_FILES), nodes, name)
            for name, (nodes, text) in found.items()]


LAUNCH_ARGUMENTS = (
    LaunchArgument('params_file', '', 'ROS parameter file laid over the installed '
                   'config/biped.yaml, which every node reads first (empty: none)'),
    *parameter_arguments(),
    LaunchArgument('robot', '', 'every node: path of a URDF, the robot they run (fixed base): '
                   'robot_description_file, which it sets (empty: the parameter files\' '
                   "robot, the paper's biped)", tuple(spec.executable for spec in NODES),
                   'robot_description_file'),
    LaunchArgument('record', 'false', 'true: record every pipeline topic with bag_recorder '
                   '(the plant starts stepping once the recorder reads its streams)'),
    LaunchArgument('bag', 'biped_bag', 'output directory of the recording'),
    LaunchArgument('robot_state_publisher', 'false', 'true: also start robot_state_publisher '
                   'with the URDF (where it is installed)'),
)
_BY_NAME = {argument.name: argument for argument in LAUNCH_ARGUMENTS}
#: The parameters that say which robot runs: the recorder gets them too.
ROBOT_PARAMETERS = ('robot_description_file', 'robot_description', 'robot_description_topic',
                    'robot_joints', 'robot_hold')
_BOOLEANS = ('true', 'false')


def parse_launch_arguments(texts: Sequence[str]) -> dict[str, str]:
    """
    Return every launch argument's value from ``name:=value`` texts (defaults for the rest).

    An unknown name or a bad boolean is a ParameterError naming it (and the nearest name).
    """
    values = {argument.name: argument.default for argument in LAUNCH_ARGUMENTS}
    for text in texts:
        name, sep, value = text.partition(':=')
        if not sep:
            raise ParameterError(f'{text}: expected NAME:=VALUE')
        if name not in _BY_NAME:
            close = difflib.get_close_matches(name, list(_BY_NAME), n=1)
            hint = f'; did you mean {close[0]}?' if close else ''
            raise ParameterError(f"{name}: unknown launch argument (known: "
                                 f"{', '.join(_BY_NAME)}){hint}")
        values[name] = value
    for name in ('record', 'robot_state_publisher'):
        if values[name].lower() not in _BOOLEANS:
            raise ParameterError(f'{name}: expected true or false, got {values[name]!r}')
    return values


def is_true(value: str) -> bool:
    """Return whether a boolean launch argument's text says true."""
    return value.lower() == 'true'


def node_ros_arguments(executable: str, arguments: Mapping[str, str],
                       overrides: Sequence[str] = ()) -> list[str]:
    """
    Return the ROS arguments (after ``--ros-args``) of node `executable` of the set.

    The parameter file first, then the parameters the launch arguments set for this node
    (when recording, the plant's and the controller's ``recorder`` is the recorder's node
    name), then `overrides`
    (``NAME:=VALUE`` rules for every node, ``biped_launch -p``).
    """
    args = []
    if arguments.get('params_file'):
        args += ['--params-file', arguments['params_file']]
    if (executable in ('mujoco_plant', 'computed_torque_controller')
            and is_true(arguments.get('record', 'false'))):
        args += ['-p', f'recorder:={RECORDER.executable}']
    for argument in LAUNCH_ARGUMENTS:
        value = arguments.get(argument.name, argument.default)
        if executable in argument.nodes and value != '':
            args += ['-p', f'{argument.parameter}:={value}']
    for override in overrides:
        args += ['-p', override]
    return args


def check_node_set(arguments: Mapping[str, str],
                   overrides: Sequence[str] = ()) -> dict[str, dict[str, Any]]:
    """
    Resolve and validate every node's parameters as the node will, without starting it.

    Returns {executable: {parameter: value}}; a bad name, value or file anywhere is a
    ParameterError naming the node.
    """
    effective = {}
    for spec in NODES:
        ros_args = node_ros_arguments(spec.executable, arguments, overrides)
        line = parse_command_line([spec.executable, '--ros-args', *ros_args])
        try:
            resolved = resolve(line, spec.executable, f'/{spec.executable}')
            check_ros_parameters(resolved)
            build_robot(resolved)
            build_checked(NODE_SECTIONS[spec.executable], spec.executable, resolved)
        except ParameterError as err:
            raise ParameterError(f'{spec.executable}: {err}') from None
        effective[spec.executable] = resolved.values
    return effective


def recorded_topics(base: str) -> list[str]:
    """
    Return the topics a run of `base` records.

    The pipeline's, the plant's outages (`diagnostics`), the requests to the planner
    (`joint_goal`, `joint_trajectory`) and its action's feedback and goal statuses
    (ACTION_TOPICS); on the floating base also its streams and plan (FLOATING_TOPICS) and the
    pushes requested (`push`).
    """
    topics = [*PIPELINE_TOPICS, DIAGNOSTICS, JOINT_GOAL, JOINT_TRAJECTORY, *ACTION_TOPICS]
    return topics + [*FLOATING_TOPICS, PUSH] if base == 'floating' else topics


def recorder_arguments(arguments: Mapping[str, str], base: str = 'fixed') -> list[str]:
    """
    Return the recorder's arguments: the bag directory, its topics, the parameter file.

    The recorder's default topics are the fixed base's; a floating run names its own and
    tells the recorder its base (``-p base:=...``), and a run of a robot from its URDF its
    file and selection (:data:`ROBOT_PARAMETERS`), so that the robot in the bag (URDF, /tf)
    is the one that runs.
    """
    args = ['-o', arguments['bag']]
    if base != 'fixed':
        args += recorded_topics(base)
    ros_args = []
    if arguments.get('params_file'):
        ros_args += ['--params-file', arguments['params_file']]
    if base != 'fixed':
        ros_args += ['-p', f'base:={base}']
    ros_args += robot_rules(arguments)
    return args + (['--ros-args', *ros_args] if ros_args else [])


def robot_rules(arguments: Mapping[str, str]) -> list[str]:
    """Return the ``-p`` rules of the launch `arguments` that say which robot runs."""
    return [rule for argument in LAUNCH_ARGUMENTS
            if argument.parameter in ROBOT_PARAMETERS and arguments.get(argument.name)
            for rule in ('-p', f'{argument.parameter}:={arguments[argument.name]}')]
