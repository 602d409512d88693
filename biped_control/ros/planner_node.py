"""
The `trajectory_planner` node: publishes the plan that the controller samples.

At start-up it publishes the paper's joint sweep (eqs. 11-15: a quintic over every joint's
range, from sim time `sweep_start_time`) on `joint_reference` (reliable, transient-local, so
a late controller still gets it); after the last knot the controller holds the last one.

A `joint_goal` (sensor_msgs/JointState: names and positions) replans: a quintic Hermite
from the current reference (q, qd, qdd of the current plan at the node's sim time) to the
goal at rest after `move_duration`, i.e. the two-knot plan [now: (q, qd, qdd)],
[now + move_duration: (goal, 0, 0)]. Joints the goal does not name keep their current
reference position. Goals that are malformed or leave the joint limits are refused with the
reason in the log, and the current motion goes on. With ``use_sim_time`` "now" is the newest
`/clock` time, read only when a goal arrives (:mod:`biped_control.ros.sim_time`): rclpy's time
source would wake this otherwise idle node for every step of the plant::

    ros2 topic pub --once joint_goal sensor_msgs/JointState "{name: [right_knee], position: [1.0]}"
"""

from __future__ import annotations

import math
import sys

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control.ros.lockstep import stamps_are_sim_time
from biped_control.ros.parameters import declare_node_config, declare_robot
from biped_control.ros.runner import run_node
from biped_control.ros.sim_time import SimTimeOnDemand
from biped_control.ros.interface import (
    GOAL_QOS, JOINT_GOAL, JOINT_REFERENCE, PLAN_QOS, plan_message)
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import (
    LIMIT_TOLERANCE, KnotTable, TrajectoryLimitError, check_limits)

NODE_NAME = SECTION = 'trajectory_planner'


class GoalError(ValueError):
    """A joint_goal cannot be planned; the message says why."""


def _degrees(value: float) -> str:
    return f'{math.degrees(value):.2f} deg'


class TrajectoryPlannerNode(Node):
    """Publish the sweep at start-up, then a new plan for every valid joint_goal."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        description = declare_robot(self)
        self._config = declare_node_config(self, SECTION)
        self._sim_time = (SimTimeOnDemand(self) if stamps_are_sim_time(
            self, 'sim time is the newest /clock, read when a goal comes') else None)
        self._names = description.joint_names
        self._index = {name: i for i, name in enumerate(self._names)}
        self._lower = np.tile(description.lower_limits, 2)
        self._upper = np.tile(description.upper_limits, 2)

        sweep = paper_sweep(description, self._config).to_knots()

        self._publisher = self.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS)
        self._goal_sub = self.create_subscription(JointState, JOINT_GOAL, self._on_goal,
                                                  GOAL_QOS)
        self._plan = sweep
        self._publisher.publish(plan_message(sweep))
        start = ', '.join(f'{v:g}' for v in description.joint_lower_limits_deg)
        goal = ', '.join(f'{v:g}' for v in description.joint_upper_limits_deg)
        self.get_logger().info(
            f'published the sweep on {self._publisher.topic_name}: ({start}) deg to '
            f'({goal}) deg, t = {sweep.start_time:g} .. {sweep.end_time:g} s; listening for '
            f'goals on {self._goal_sub.topic_name} (move_duration '
            f'{self._config.move_duration:g} s)')

    def _now(self) -> float:
        """Return the node's current time [s]: sim time (0 before any /clock) or system time."""
        if self._sim_time is None:
            return self.get_clock().now().nanoseconds / 1e9
        return (self._sim_time.now_ns() or 0) / 1e9

    def _on_goal(self, msg: JointState) -> None:
        now = self._now()
        try:
            table, moved = self._plan_goal(msg, now)
        except GoalError as err:
            self.get_logger().error(f'refused {JOINT_GOAL}: {err}; keeping the current motion')
            return
        self._plan = table
        self._publisher.publish(plan_message(table))
        self.get_logger().info(
            f'accepted {JOINT_GOAL}: {moved}; moving from t = {table.start_time:.3f} s to '
            f'{table.end_time:.3f} s')

    def _plan_goal(self, msg: JointState, now: float) -> tuple[KnotTable, str]:
        """Plan the two-knot move from the current reference at `now` [s] to the goal of `msg`."""
        names, positions = list(msg.name), list(msg.position)
        if not names:
            raise GoalError('the goal names no joint')
        if len(names) != len(positions):
            raise GoalError(f'{len(names)} names but {len(positions)} positions')
        seen = set()
        for name in names:
            if name in seen:
                raise GoalError(f"joint '{name}' is named twice")
            seen.add(name)
            if name not in self._index:
                raise GoalError(f"unknown joint '{name}' (known: {', '.join(self._names)})")
        for name, value in zip(names, positions):
            if not math.isfinite(value):
                raise GoalError(f'{name}: goal position {value} is not finite')
            i = self._index[name]
            low, high = self._lower[i], self._upper[i]
            if value > high + LIMIT_TOLERANCE:
                raise GoalError(f'{name}: goal {value:.4f} rad ({_degrees(value)}) is above '
                                f'the upper limit {high:.4f} rad ({_degrees(high)})')
            if value < low - LIMIT_TOLERANCE:
                raise GoalError(f'{name}: goal {value:.4f} rad ({_degrees(value)}) is below '
                                f'the lower limit {low:.4f} rad ({_degrees(low)})')
        q, qd, qdd = self._plan.sample(now)
        goal = q.copy()
        for name, value in zip(names, positions):
            goal[self._index[name]] = value
        rest = np.zeros_like(q)
        table = KnotTable([now, now + self._config.move_duration], np.stack([q, goal]),
                          np.stack([qd, rest]), np.stack([qdd, rest]))
        try:
            check_limits(table, self._lower, self._upper, joint_names=self._names)
        except TrajectoryLimitError as err:
            raise GoalError(f'the planned motion leaves the joint limits: {err}') from err
        moved = ', '.join(f'{name} {value:.4f} rad ({_degrees(value)})'
                          for name, value in zip(names, positions))
        return table, moved


def main(args: list[str] | None = None) -> int:
    """Run the planner until Ctrl-C or SIGTERM."""
    return run_node(TrajectoryPlannerNode, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
