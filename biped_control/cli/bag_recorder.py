"""
Record topics to a rosbag2 bag (MCAP storage, metadata version 9), like `ros2 bag record`.

The command line of :class:`biped_control.ros.recorder_node.BagRecorder`, whose module says
what is recorded and how.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import fields
from pathlib import Path

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.utilities import remove_ros_args

from biped_control.bag import writer as bag_writer
from biped_control.config import (
    SHARED_SECTION, RobotDescription, build_section, read_parameter_file)
from biped_control.params.sources import (
    ParameterError, matches, parse_command_line, read_params_file)
from biped_control.ros.recorder_node import NODE_NAME, BagRecorder, default_topics
from biped_control.ros.runner import run_node


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    """Parse the command line without its ROS arguments (argv[0] is the program name)."""
    parser = argparse.ArgumentParser(
        prog='bag_recorder', description='Record topics to a rosbag2 bag (MCAP storage).')
    parser.add_argument('topics', nargs='*', metavar='TOPIC',
                        help='topics to record (default: the pipeline topics, diagnostics, '
                             'joint_goal, joint_trajectory and the planner action\'s feedback '
                             'and status)')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='bag directory to create (default: rosbag2_YYYY_MM_DD-HH_MM_SS); '
                             'it must not exist')
    parser.add_argument('--use-sim-time', action='store_true',
                        help='log each message at the sim time of the newest /clock received '
                             'before it (as ros2 bag record --use-sim-time), not its receive '
                             'time')
    parser.add_argument('--no-robot', action='store_true',
                        help='do not add /robot_description, /tf_static and /tf (computed from '
                             'joint_states) to the bag')
    return parser.parse_args(remove_ros_args(argv)[1:])


def recorded_robot(argv: list[str]) -> RobotDescription:
    """
    Return the robot the recorder puts in the bag, from its ROS arguments in `argv`.

    Resolved as every node resolves the robot description: the installed file's `/**`,
    then each ``--params-file``'s sections that apply to this node (`/**` and the other
    wildcards, a ``bag_recorder`` section) in command-line order, then every
    ``-p [NODE:]NAME:=VALUE`` rule of the robot description aimed at all nodes or at this one,
    in order. A file needs no node section: one with only `/**` is a valid parameter file.
    Other parameters in those sections are the nodes' (or rcl's) business, not checked here.
    With ``robot_description_file`` it is that URDF's robot (the nodes check its joint
    names). A bad file or value raises ConfigError, a URDF the pipeline cannot drive
    UrdfError.
    """
    names = {f.name for f in fields(RobotDescription)}
    fqn = f'/{NODE_NAME}'
    command_line = parse_command_line(argv)
    values = dict(read_parameter_file()[SHARED_SECTION])
    for path in command_line.params_files:
        sections = [(name, body) for name, body in read_params_file(path) if matches(name, fqn)]
        sections.sort(key=lambda item: '*' not in item[0])   # stable: wildcards first
        for _, body in sections:
            values.update((name, value) for name, value in body.items() if name in names)
    for rule in command_line.rules:
        if rule.name in names and (rule.node is None or matches(rule.node, fqn)):
            values[rule.name] = rule.value
    description = build_section(RobotDescription, {name: values[name] for name in names
                                                   if name in values}, SHARED_SECTION)
    if not description.from_urdf:
        return description
    from biped_control.any_robot.selection import described
    return described(description, joint_names_given=False)


def main(args: list[str] | None = None) -> int:
    """
    Record until Ctrl-C or SIGTERM; exit 1 if the output exists or a write fails.

    A bad parameter file (unreadable, binary, not YAML) or ROS argument is one line and exit
    2, checked before rcl parses the arguments (its own error is a traceback).
    """
    argv = sys.argv if args is None else args
    try:
        for path in parse_command_line(argv).params_files:    # before rcl parses them
            read_params_file(path)
        options = parse_arguments(argv)
    except ParameterError as err:
        print(f'[FATAL] parameter error: {err}', file=sys.stderr, flush=True)
        return 2
    except _rclpy.RCLError as err:
        print(f'[FATAL] bad ROS arguments: {str(err).split(", at /")[0]}', file=sys.stderr,
              flush=True)
        return 2
    output = options.output or Path(time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S'))
    if output.exists():
        print(f"[ERROR] bag_recorder: output directory '{output}' exists already; "
              'not overwriting it', file=sys.stderr, flush=True)
        return 1
    topics = options.topics or default_topics()
    robot = None
    if not options.no_robot:
        try:
            robot = recorded_robot(argv)
        except (ValueError, OSError) as err:     # a ConfigError, or a URDF's UrdfError
            print(f'[FATAL] parameter error: {err}', file=sys.stderr, flush=True)
            return 2
    recorders: list[BagRecorder] = []

    def create() -> BagRecorder:
        recorders.append(BagRecorder(output, topics, sim_time=options.use_sim_time,
                                     robot=robot))
        return recorders[-1]

    try:
        # A second SIGINT (ros2 launch without a terminal sends one on top of the process
        # group's) must not cut the closing of the bag short.
        code = run_node(create, NODE_NAME, argv, repeat_ends=False)
    except OSError as err:
        print(f'[ERROR] bag_recorder: {bag_writer.describe_error(err, output)}',
              file=sys.stderr, flush=True)
        return 1
    return 1 if code == 0 and recorders and recorders[0].failure else code


if __name__ == '__main__':
    sys.exit(main())
