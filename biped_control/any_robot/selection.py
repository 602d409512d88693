"""
Which robot the nodes run: the paper's biped, or a URDF's robot.

The URDF is ``robot_description_file`` (a path) or ``robot_description`` (its text, as
robot_state_publisher takes it, which a node given ``robot_description_topic`` fills with what
it read there: :func:`biped_control.ros.robot_topic.wait_for_urdf`).

The one place that turns the shared parameters into "the robot": every node, the launchers'
check and the recorder call :func:`described` on the robot description they resolved, and
then :func:`selected_robot` (the URDF robot, or None for the biped) and :func:`joint_limits`
(the joints' names and limits that the planner plans in and the controller checks plans
against), :func:`start_sweep` (the planner's first plan) and :func:`robot_urdf` (the URDF the
plant publishes and the recorder puts in a bag). An empty ``robot_description_file`` leaves
the description as it is: the biped, bit for bit. A URDF is read once per process
(:func:`biped_control.any_robot.load_urdf`, with ``robot_joints`` and ``robot_hold`` as its
selection); the description's ``joint_names`` become its moving joints, in the pipeline's
order. Pure: no rclpy.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from biped_control.any_robot.description import UrdfError, UrdfRobot, load_urdf, parse_urdf
from biped_control.any_robot.motions import read_posture, sweep
from biped_control.config import PlannerConfig, RobotDescription
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import Quintic
from biped_control.urdf import build_urdf


@dataclass(frozen=True)
class JointLimits:
    """The joints a plan moves, in plan order, and the limits every plan keeps within."""

    names: tuple[str, ...]
    lower: np.ndarray                       # rad or m
    upper: np.ndarray                       # rad or m
    velocity: float | np.ndarray            # rad/s or m/s: one for all, or per joint
    acceleration: float                     # rad/s^2 or m/s^2


def _patterns(text: str) -> tuple[str, ...]:
    """Split a comma-separated list of shell patterns (blanks around each ignored)."""
    return tuple(part.strip() for part in text.split(',') if part.strip())


@functools.lru_cache(maxsize=8)
def _loaded(path: str, joints: str, hold: str) -> UrdfRobot:
    """Read and reduce the URDF at `path` once (every node reads it at start-up only)."""
    return load_urdf(path, joints=_patterns(joints) or None, hold=_patterns(hold))


@functools.lru_cache(maxsize=8)
def _parsed(text: str, source: str, joints: str, hold: str) -> UrdfRobot:
    """Check and reduce the URDF `text` once (a parameter's or a topic's)."""
    return parse_urdf(text, source=source, joints=_patterns(joints) or None,
                      hold=_patterns(hold))


def selected_robot(description: RobotDescription) -> UrdfRobot | None:
    """Return the robot of ``robot_description_file`` or ``robot_description`` (None: biped)."""
    if description.robot_description_file:
        return _loaded(description.robot_description_file, description.robot_joints,
                       description.robot_hold)
    if description.robot_description:
        source = description.robot_description_topic or 'the URDF text'
        return _parsed(description.robot_description, source, description.robot_joints,
                       description.robot_hold)
    return None


def urdf_parameter(description: RobotDescription) -> str:
    """Return the name of the parameter that gives `description`'s URDF."""
    if description.robot_description_file:
        return 'robot_description_file'
    return 'robot_description_topic' if description.robot_description_topic else (
        'robot_description')


def described(description: RobotDescription, *, joint_names_given: bool) -> RobotDescription:
    """
    Return `description` with the URDF's joint names; the biped's description unchanged.

    `joint_names_given`: ``joint_names`` is not the installed file's (the biped's); then it
    must be the URDF's moving joints, in their order. A ``robot_description_topic`` whose URDF
    is not read yet (a launcher's check, before any node waits for it) leaves `description`
    as it is. Raises UrdfError, in one line naming
    the parameter, for a URDF the pipeline cannot drive, a floating base, or joint names
    that disagree.
    """
    try:
        robot = selected_robot(description)
    except UrdfError as err:
        raise UrdfError(f'{urdf_parameter(description)}: {err}') from None
    if robot is None:
        if description.robot_description_topic:
            return description          # its URDF not read yet (the launchers' check)
        if description.robot_joints or description.robot_hold:
            raise UrdfError('robot_joints and robot_hold select the joints of '
                            'robot_description_file, which is empty (the paper\'s biped)')
        return description
    if description.base != 'fixed':
        raise UrdfError(f'base: {description.base} with robot_description_file '
                        f'{robot.source}: a robot from its URDF runs on the fixed base only')
    if joint_names_given and tuple(description.joint_names) != robot.joint_names:
        raise UrdfError(f'joint_names: {", ".join(description.joint_names)} are not the '
                        f'moving joints of {robot.source}: {", ".join(robot.joint_names)} '
                        '(leave joint_names out: they come from the URDF)')
    return dataclasses.replace(description, joint_names=robot.joint_names)


def joint_limits(description: RobotDescription) -> JointLimits:
    """
    Return the joints and limits of the robot `description` runs.

    The biped: its description's limits, each leg's per DH joint, one speed and one
    acceleration limit for all. A URDF robot: each joint's URDF range and velocity limit,
    and the description's ``joint_acceleration_limit`` (a URDF has none).
    """
    robot = selected_robot(description)
    if robot is None:
        return JointLimits(tuple(description.joint_names),
                           np.tile(description.lower_limits, 2),
                           np.tile(description.upper_limits, 2),
                           description.joint_velocity_limit,
                           description.joint_acceleration_limit)
    return JointLimits(robot.joint_names, np.array([j.lower for j in robot.joints]),
                       np.array([j.upper for j in robot.joints]),
                       np.array([j.velocity for j in robot.joints]),
                       description.joint_acceleration_limit)


def start_sweep(description: RobotDescription, planner: PlannerConfig) -> Quintic:
    """
    Return the sweep a planner publishes at a fresh start, over ``sweep_duration``.

    The biped: the paper's (:func:`biped_control.scenarios.paper_sweep`). A URDF robot: from
    ``start_posture`` (default its home posture, the middle of each range), a quarter of
    each range up (:func:`biped_control.any_robot.motions.sweep`; TrajectoryLimitError if
    that is faster than a joint's velocity limit). Raises UrdfError for a bad
    ``start_posture``, or one given for the biped.
    """
    robot = selected_robot(description)
    if robot is None:
        if planner.start_posture:
            raise UrdfError(f"start_posture: {planner.start_posture}: the paper's sweep "
                            "starts on the biped's lower limits; start_posture is for a robot "
                            'from robot_description_file')
        return paper_sweep(description, planner)
    try:
        start = read_posture(robot, planner.start_posture) if planner.start_posture else None
    except UrdfError as err:
        raise UrdfError(f'start_posture: {err}') from None
    return sweep(robot, planner.sweep_duration, start_time=planner.sweep_start_time,
                 start=start)


def robot_urdf(description: RobotDescription) -> str:
    """
    Return the URDF of the robot `description` runs: the biped's, or the reduced file's.

    The reduced one with its meshes as ``file://`` visuals (:attr:`UrdfRobot.described_urdf`),
    which a bag's report draws and RViz shows.
    """
    robot = selected_robot(description)
    return build_urdf(description) if robot is None else robot.described_urdf
