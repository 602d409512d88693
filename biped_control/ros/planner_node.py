"""
The `trajectory_planner` node: publishes the plan that the controller samples.

At start-up it publishes the paper's joint sweep (eqs. 11-15: a quintic over every joint's
range, from sim time `sweep_start_time`) on `joint_reference` (reliable, transient-local, so
a late controller still gets it); after the last knot the controller holds the last one.

Two topics replan from the current reference (the current plan's q, qd, qdd "now"), by the
rules of :mod:`biped_control.plan_requests`; a refused request leaves the current motion
going and says why in one line of the log:

- `joint_goal` (sensor_msgs/JointState: names and positions): a quintic to the goal at rest
  after `move_duration`; joints the goal does not name keep their reference position::

    ros2 topic pub --once joint_goal sensor_msgs/JointState "{name: [right_knee], position: [1.0]}"

- `joint_trajectory` (trajectory_msgs/JointTrajectory, as ros2_control's
  JointTrajectoryController takes it): any subset of the joints, points with positions and
  optional velocities and accelerations at ``header.stamp + time_from_start`` (stamp zero:
  now); at most `max_trajectory_points` points (counted in the message's bytes, so that a
  longer one is refused before it is decoded).

"Now" is the stamp of the newest `joint_states` of the plant in this node's namespace, read
only when a request arrives (:mod:`biped_control.ros.sim_time`): the plan's times are in the
time base of the states the controller samples it at, whatever ``use_sim_time`` says and
however the nodes were started. Before the first state a request is refused.

Started with ``base: floating`` it publishes the motion named by `motion` instead
(:class:`biped_control.ros.floating.planner_node.FloatingPlannerNode`).
"""

from __future__ import annotations

import sys
from typing import Callable

import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from biped_control.control import check_plan
from biped_control.ros.pump import stamps_are_sim_time
from biped_control.ros.parameters import (
    ParameterError, declare_node_config, declare_robot)
from biped_control.plan_requests import (
    JointSpace, PlanRequestError, check_point_count, plan_goal, plan_trajectory,
    serialized_point_count)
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
                                 np.tile(description.upper_limits, 2),
                                 description.joint_velocity_limit,
                                 description.joint_acceleration_limit)

        self._publisher = self.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS)
        self._goal_sub = self.create_subscription(JointState, JOINT_GOAL, self._on_goal,
                                                  GOAL_QOS)
        # Raw: the number of points is read from the bytes before the message is decoded.
        self._trajectory_sub = self.create_subscription(
            JointTrajectory, JOINT_TRAJECTORY, self._on_trajectory, GOAL_QOS, raw=True)
        self._plan: KnotTable = sweep
        self._publisher.publish(plan_message(sweep))
        start = ', '.join(f'{v:g}' for v in description.joint_lower_limits_deg)
        goal = ', '.join(f'{v:g}' for v in description.joint_upper_limits_deg)
        self.get_logger().info(
            f'published the sweep on {self._publisher.topic_name}: ({start}) deg to '
            f'({goal}) deg, t = {sweep.start_time:g} .. {sweep.end_time:g} s; listening for '
            f'goals on {self._goal_sub.topic_name} (move_duration '
            f'{self._config.move_duration:g} s) and {self._trajectory_sub.topic_name} (at most '
            f'{self._config.max_trajectory_points} points); now is the newest stamp of '
            f'{self._stamps.topic_name}')

    # -- requests ---------------------------------------------------------------------------
    def _on_goal(self, msg: JointState) -> None:
        self._replan(JOINT_GOAL, lambda now: plan_goal(
            self._space, self._plan, now, msg.name, msg.position, self._config.move_duration))

    def _on_trajectory(self, data: bytes) -> None:
        limit = self._config.max_trajectory_points
        count = serialized_point_count(data)
        try:
            if count is not None and count > limit:     # refused before it is decoded
                check_point_count(count, limit)
        except PlanRequestError as err:
            self._refuse(JOINT_TRAJECTORY, err)
            return
        msg = deserialize_message(data, JointTrajectory)
        self._replan(JOINT_TRAJECTORY, lambda now: plan_trajectory(
            self._space, self._plan, now, msg, limit))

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
        except PlanRequestError as err:
            self._refuse(topic, err)
            return
        self._publish(table)
        self.get_logger().info(
            f'accepted {topic}: {described}; moving from t = {table.start_time:.3f} s to '
            f'{table.end_time:.3f} s')

    def _refuse(self, topic: str, err: PlanRequestError) -> None:
        self.get_logger().error(f'refused {topic}: {err}; keeping the current motion')

    def _publish(self, table: KnotTable) -> None:
        """Make `table` the plan, on `joint_reference`."""
        self._plan = table
        self._publisher.publish(plan_message(table))


def main(args: list[str] | None = None) -> int:
    """Run the planner of this process's `base` until Ctrl-C or SIGTERM."""
    return run_node(TrajectoryPlannerNode, NODE_NAME, args,
                    floating='biped_control.ros.floating.planner_node:FloatingPlannerNode')


if __name__ == '__main__':
    sys.exit(main())
