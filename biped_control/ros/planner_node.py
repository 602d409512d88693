"""
The `trajectory_planner` node: publishes the plan that the controller samples.

At start-up it publishes the paper's joint sweep (eqs. 11-15: a quintic over every joint's
range, from sim time `sweep_start_time`) on `joint_reference` (reliable, transient-local, so
a late controller still gets it); after the last knot the controller holds the last one.

Two topics replan from the current reference (the current plan's q, qd, qdd "now"), by the
rules of :mod:`biped_control.ros.plan_requests`; a refused request leaves the current motion
going and says why in one line of the log:

- `joint_goal` (sensor_msgs/JointState: names and positions): a quintic to the goal at rest
  after `move_duration`; joints the goal does not name keep their reference position::

    ros2 topic pub --once joint_goal sensor_msgs/JointState "{name: [right_knee], position: [1.0]}"

- `joint_trajectory` (trajectory_msgs/JointTrajectory, as ros2_control's
  JointTrajectoryController takes it): any subset of the joints, points with positions and
  optional velocities and accelerations at ``header.stamp + time_from_start`` (stamp zero:
  now).

"Now" is the stamp of the newest `joint_states` of the plant in this node's namespace, read
only when a request arrives (:mod:`biped_control.ros.sim_time`): the plan's times are in the
time base of the states the controller samples it at, whatever ``use_sim_time`` says and
however the nodes were started. Before the first state a request is refused.

Started with ``base: floating`` it publishes the motion named by `motion` instead
(:class:`FloatingPlannerNode`).
"""

from __future__ import annotations

import sys
from typing import Callable

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from biped_control.config import RobotDescription
from biped_control.control import check_plan
from biped_control.motions import Motion, MotionError, make_motion
from biped_control.ros.pump import stamps_are_sim_time
from biped_control.ros.motion_plan import motion_message
from biped_control.ros.throttle import LogThrottle
from biped_control.ros.topics import MOTION_REFERENCE
from biped_control.ros.parameters import (
    ParameterError, declare_node_config, declare_robot, startup_base)
from biped_control.ros.plan_requests import (
    JointSpace, PlanRequestError, plan_goal, plan_trajectory)
from biped_control.ros.runner import run_node
from biped_control.ros.sim_time import StateStampOnDemand
from biped_control.ros.interface import (
    GOAL_QOS, JOINT_GOAL, JOINT_REFERENCE, JOINT_TRAJECTORY, PLAN_QOS, plan_message)
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import KnotTable, TrajectoryLimitError

NODE_NAME = SECTION = 'trajectory_planner'


class TrajectoryPlannerNode(Node):
    """Publish the sweep at start-up, then a new plan for every valid goal or trajectory."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self._description = description = declare_robot(self)
        self._config = declare_node_config(self, SECTION)
        sweep = paper_sweep(description, self._config).to_knots()
        try:
            check_plan(sweep, description)
        except TrajectoryLimitError as err:
            raise ParameterError(f'sweep_duration: {self._config.sweep_duration:g} s is too '
                                 f'short for the joint limits: {err}') from None
        stamps_are_sim_time(self, "a plan's times are the stamps of the plant's joint_states")
        self._stamps = StateStampOnDemand(self)
        self._space = JointSpace(tuple(description.joint_names),
                                 np.tile(description.lower_limits, 2),
                                 np.tile(description.upper_limits, 2))

        self._publisher = self.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS)
        self._goal_sub = self.create_subscription(JointState, JOINT_GOAL, self._on_goal,
                                                  GOAL_QOS)
        self._trajectory_sub = self.create_subscription(
            JointTrajectory, JOINT_TRAJECTORY, self._on_trajectory, GOAL_QOS)
        self._plan: KnotTable = sweep
        self._publisher.publish(plan_message(sweep))
        start = ', '.join(f'{v:g}' for v in description.joint_lower_limits_deg)
        goal = ', '.join(f'{v:g}' for v in description.joint_upper_limits_deg)
        self.get_logger().info(
            f'published the sweep on {self._publisher.topic_name}: ({start}) deg to '
            f'({goal}) deg, t = {sweep.start_time:g} .. {sweep.end_time:g} s; listening for '
            f'goals on {self._goal_sub.topic_name} (move_duration '
            f'{self._config.move_duration:g} s) and {self._trajectory_sub.topic_name}; '
            f'now is the newest stamp of {self._stamps.topic_name}')

    def _on_goal(self, msg: JointState) -> None:
        self._replan(JOINT_GOAL, lambda now: plan_goal(
            self._space, self._plan, now, msg.name, msg.position, self._config.move_duration))

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        self._replan(JOINT_TRAJECTORY,
                     lambda now: plan_trajectory(self._space, self._plan, now, msg))

    def _replan(self, topic: str,
                planner: Callable[[float], tuple[KnotTable, str]]) -> None:
        """Publish the plan `planner(now)` returns, or log why the request was refused."""
        now_ns = self._stamps.now_ns()
        try:
            if now_ns is None:
                raise PlanRequestError(
                    f'no state on {self._stamps.topic_name} yet, and the plan\'s times are '
                    'its stamps (is mujoco_plant running in this namespace?)')
            table, described = planner(now_ns / 1e9)
            check_plan(table, self._description)
        except (PlanRequestError, TrajectoryLimitError) as err:
            self.get_logger().error(f'refused {topic}: {err}; keeping the current motion')
            return
        self._plan = table
        self._publisher.publish(plan_message(table))
        self.get_logger().info(
            f'accepted {topic}: {described}; moving from t = {table.start_time:.3f} s to '
            f'{table.end_time:.3f} s')


#: Motions of the issue that this leg cannot do, and why (docs/floating_base.md).
NOT_POSSIBLE = {
    name: 'not possible with this leg: it has no ankle roll, and with both soles flat the '
          'CoM stays 8.7 mm or more outside a sole, so the weight cannot go over one foot'
    for name in ('stand_on_one_foot', 'step_in_place')}
_REQUEST_LOG_PERIOD = 5.0      # s (wall), throttle of the refused requests' line


def floating_motion(name: str, description: RobotDescription) -> Motion:
    """Return the motion `name` of the floating base; ParameterError (one line) if none."""
    if name in NOT_POSSIBLE:
        raise ParameterError(f'motion: {name!r} is {NOT_POSSIBLE[name]}')
    try:
        return make_motion(name, description)
    except MotionError as err:
        raise ParameterError(f'motion: {err}') from None


class FloatingPlannerNode(Node):
    """
    Publish the floating base's motion for the whole-body controller, and its start posture.

    `motion_reference` carries the motion (:mod:`biped_control.ros.motion_plan`), and
    `joint_reference` a one-knot plan of its start joints at t = 0, which the plant takes as
    its start posture (torso placed so that both soles stand on the ground). Both are
    latched and published once: the motion is fixed at start-up by the `motion` parameter.
    `joint_goal` and `joint_trajectory` requests are refused in one throttled line: joint
    moves are not tasks of the whole-body controller.
    """

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        description = declare_robot(self)
        config = declare_node_config(self, SECTION)
        motion = floating_motion(config.motion, description)
        stamps_are_sim_time(self, "the motion's times are the stamps of the plant's "
                                  'joint_states')
        self._motion = motion.name
        self._throttled = LogThrottle(self.get_logger(), _REQUEST_LOG_PERIOD)
        self._posture_pub = self.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS)
        self._motion_pub = self.create_publisher(Float64MultiArray, MOTION_REFERENCE, PLAN_QOS)
        self._goal_sub = self.create_subscription(
            JointState, JOINT_GOAL, lambda _msg: self._refuse(JOINT_GOAL), GOAL_QOS)
        self._trajectory_sub = self.create_subscription(
            JointTrajectory, JOINT_TRAJECTORY, lambda _msg: self._refuse(JOINT_TRAJECTORY),
            GOAL_QOS)
        joints = motion.start.q[7:]
        zeros = np.zeros((1, joints.size))
        self._posture_pub.publish(plan_message(KnotTable([0.0], joints[None, :], zeros, zeros)))
        self._motion_pub.publish(motion_message(motion))
        start = ', '.join(f'{value:g}' for value in np.degrees(joints[:5]).round(6))
        self.get_logger().info(
            f'published the motion {motion.name} on {self._motion_pub.topic_name} (t = 0 .. '
            f'{motion.duration:g} s) and its start posture ({start}) deg per leg on '
            f'{self._posture_pub.topic_name}')

    def _refuse(self, topic: str) -> None:
        self._throttled.error(
            f'refused {topic}: on the floating base the whole-body controller runs the motion '
            f'{self._motion}, not joint moves', key=topic)


def _create() -> Node:
    """Create the node of this process's `base`: the joint plans, or a motion on its feet."""
    if startup_base(NODE_NAME) == 'floating':
        return FloatingPlannerNode()
    return TrajectoryPlannerNode()


def main(args: list[str] | None = None) -> int:
    """Run the planner until Ctrl-C or SIGTERM."""
    return run_node(_create, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
