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

The action `~/follow_joint_trajectory` (control_msgs/action/FollowJointTrajectory, as
JointTrajectoryController serves it) plans its goals by the rules of `joint_trajectory` and
reports their outcome (:mod:`biped_control.ros.trajectory_action`); an accepted topic request
preempts the goal being executed.

"Now" is the stamp of the newest `joint_states` of the plant in this node's namespace, read
only when a request arrives (:mod:`biped_control.ros.sim_time`): the plan's times are in the
time base of the states the controller samples it at, whatever ``use_sim_time`` says and
however the nodes were started. Before the first state a request is refused.

A planner that starts while a run is under way (restarted after a crash or a ``kill -9``)
does not undo the plan in force. It first looks for the plant's states, for `start_wait` of
wall time (longer while a plant found only just now has said nothing yet), and then:

- no state, or a state at t = 0: the run has not begun (the plant waits for a plan): it
  publishes the sweep, as at any fresh start;
- a state past t = 0: the run is under way with the plan that the controller and the plant
  already hold. It publishes nothing, and says so in one line. Until it publishes a plan of
  its own, a request starts from where the robot is, as JointTrajectoryController starts
  from the current state: the plant's newest state, its position clipped into the joint
  limits and its velocity to ``joint_velocity_limit``, at rest in acceleration. Every new
  plan passes the speed and acceleration limits, so the robot never jumps.

It cannot read back the plan in force: a transient-local plan lives in its writer, and the
killed planner's writer died with it. A plant that published no state for the whole wait
(paused, ended, or held in lockstep by a silent controller) is taken for one that has not
begun.

With ``robot_description_file`` (a URDF: :mod:`biped_control.any_robot.selection`) the sweep
is that robot's, from `start_posture` (default: the middle of each joint's range) a quarter
of the range up, and the requests name its joints, within its URDF ranges and velocity
limits.

Started with ``base: floating`` it publishes the motion named by `motion` instead
(:class:`biped_control.ros.floating.planner_node.FloatingPlannerNode`).
"""

from __future__ import annotations

import sys
import time
from typing import Callable

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from biped_control.any_robot.selection import UrdfError, joint_limits, start_sweep
from biped_control.control import check_plan
from biped_control.ros.parameters import (
    ParameterError, declare_node_config, declare_robot)
from biped_control.plan_requests import (
    JointSpace, PlanRequestError, check_point_count, plan_goal, plan_trajectory,
    serialized_point_count)
from biped_control.ros.messages import MessageError, joint_state_arrays
from biped_control.ros.runner import run_node
from biped_control.ros.sim_time import StateStampOnDemand, stamps_are_sim_time
from biped_control.ros.trajectory_action import TrajectoryActionServer
from biped_control.ros.interface import (
    GOAL_QOS, JOINT_GOAL, JOINT_REFERENCE, JOINT_TRAJECTORY, PLAN_QOS, plan_message)
from biped_control.trajectory import KnotTable, TrajectoryLimitError

NODE_NAME = SECTION = 'trajectory_planner'
#: A writer of the states found this recently [s, wall] may not have delivered its first
#: state yet (discovery names it before the reader matches it, and on a loaded machine the
#: first sample takes a while more): the start waits this long after finding one, past
#: `start_wait` if need be. A plant that runs publishes a state every step; a CI run's
#: restarted planner, on two cores under a lockstep pair, once took the 0.5 s this was for
#: a silent plant and swept.
START_SILENCE = 2.0
_START_POLL = 0.02     # s (wall) between looks at the states while starting


def start_decision(stamp_ns: int | None, waited: float, writer_found: float | None,
                   start_wait: float) -> str | None:
    """
    Return how a starting planner starts: ``'sweep'``, ``'join'`` or None (not known yet).

    `stamp_ns` is the newest plant state's stamp (None: none yet), `waited` the wall time
    since the node started and `writer_found` the wall time since it found a writer of the
    states (None: none) [s]. A state past t = 0 means a run under way (``'join'``); a state
    at t = 0, or none within `start_wait` (and :data:`START_SILENCE` after a writer was
    found), a run that has not begun (``'sweep'``).
    """
    if stamp_ns is not None:
        return 'join' if stamp_ns > 0 else 'sweep'
    if waited < start_wait or (writer_found is not None and writer_found < START_SILENCE):
        return None
    return 'sweep'


class TrajectoryPlannerNode(Node):
    """
    Publish the sweep at a fresh start, then a new plan for every valid goal or trajectory.

    Started while a run is under way it publishes nothing until a request comes (see the
    module docstring).
    """

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self._description = description = declare_robot(self)
        self._config = declare_node_config(self, SECTION)
        try:
            sweep = start_sweep(description, self._config).to_knots()
            check_plan(sweep, description)
        except UrdfError as err:        # a bad start_posture
            raise ParameterError(str(err)) from None
        except TrajectoryLimitError as err:
            raise ParameterError(f'sweep_duration: {self._config.sweep_duration:g} s is too '
                                 f'short for the joint limits: {err}') from None
        self._sweep = sweep
        stamps_are_sim_time(self, "a plan's times are the stamps of the plant's joint_states")
        self._stamps = StateStampOnDemand(self)
        limits = joint_limits(description)
        self._space = JointSpace(limits.names, limits.lower, limits.upper, limits.velocity,
                                 limits.acceleration)

        self._publisher = self.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS)
        self._goal_sub = self.create_subscription(JointState, JOINT_GOAL, self._on_goal,
                                                  GOAL_QOS)
        # Raw: the number of points is read from the bytes before the message is decoded.
        self._trajectory_sub = self.create_subscription(
            JointTrajectory, JOINT_TRAJECTORY, self._on_trajectory, GOAL_QOS, raw=True)
        #: The plan this node published, None while it has published none (then a request
        #: starts from the plant's state).
        self._plan: KnotTable | None = None
        self._started = time.monotonic()
        self._writer_found: float | None = None
        self._start_timer = self.create_timer(
            _START_POLL, self._look_at_the_run, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._action = TrajectoryActionServer(self, self._space, self._config, self._current,
                                              self._plan_now, self._publish)

    # -- start-up ---------------------------------------------------------------------------
    def _look_at_the_run(self) -> None:
        """Timer while starting: start as :func:`start_decision` says, once it knows."""
        now = time.monotonic()
        if self._writer_found is None and (self._stamps.writer_count or self.count_publishers(
                self._stamps.topic_name)):
            self._writer_found = now
        self._start_if_known(self._stamps.now_ns(), now)

    def _start_if_known(self, stamp_ns: int | None, now: float) -> None:
        """Publish the sweep or join the run under way, if the states tell which by now."""
        if self._start_timer is None:
            return
        found = None if self._writer_found is None else now - self._writer_found
        decision = start_decision(stamp_ns, now - self._started, found,
                                  self._config.start_wait)
        if decision is None:
            return
        self.destroy_timer(self._start_timer)
        self._start_timer = None
        if decision == 'sweep':
            self._publish(self._sweep)
            began = (f'published the sweep on {self._publisher.topic_name}: '
                     f'{self._sweep_words()}, t = {self._sweep.start_time:g} .. '
                     f'{self._sweep.end_time:g} s ({self._why_sweep(stamp_ns, found)})')
        else:
            began = (f'a run is under way (the plant is at t = {stamp_ns / 1e9:.3f} s): not '
                     f'publishing the sweep (t = {self._sweep.start_time:g} .. '
                     f'{self._sweep.end_time:g} s), the plan in force stays; a request '
                     "starts from the plant's current state")
        self.get_logger().info(
            f'{began}; listening for goals on {self._goal_sub.topic_name} (move_duration '
            f'{self._config.move_duration:g} s), {self._trajectory_sub.topic_name} (at most '
            f'{self._config.max_trajectory_points} points) and the action {self._action.name}; '
            f'now is the newest stamp of {self._stamps.topic_name}')

    def _why_sweep(self, stamp_ns: int | None, found: float | None) -> str:
        """Return what the states said that made this a fresh start, in a few words."""
        if stamp_ns is not None:
            return 'the plant is at t = 0'
        if found is None:
            return (f'no writer of {self._stamps.topic_name} within start_wait '
                    f'{self._config.start_wait:g} s: no plant yet')
        return (f'a writer of {self._stamps.topic_name} found {found:.1f} s ago has sent no '
                'state: a plant that has not begun')

    def _sweep_words(self) -> str:
        """Return where the sweep goes: the biped's limits [deg], a URDF robot's knots."""
        description = self._description
        if not description.from_urdf:
            start = ', '.join(f'{v:g}' for v in description.joint_lower_limits_deg)
            goal = ', '.join(f'{v:g}' for v in description.joint_upper_limits_deg)
            return f'({start}) deg to ({goal}) deg'
        start, goal = (', '.join(f'{v:.4g}' for v in self._sweep.q[k])
                       for k in (0, -1))
        return f'({start}) to ({goal}) rad or m, joints {", ".join(self._space.names)}'

    # -- requests ---------------------------------------------------------------------------
    def _on_goal(self, msg: JointState) -> None:
        self._replan(JOINT_GOAL, lambda now: plan_goal(
            self._space, self._current(now), now, msg.name, msg.position,
            self._config.move_duration))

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
            self._space, self._current(now), now, msg, limit))

    def _current(self, now: float) -> KnotTable:
        """
        Return the plan a request starts from at `now` [s]: this node's, else the robot's.

        Without a plan of its own (it joined a run under way) the start is the plant's
        newest state as a one-knot plan at `now`: position clipped into the joint limits,
        velocity to the speed limit, zero acceleration.
        """
        if self._plan is not None:
            return self._plan
        state = self._stamps.newest_state()
        try:
            _, q, qd = joint_state_arrays(state, self._space.names)
        except MessageError as err:
            raise PlanRequestError(f'the newest state on {self._stamps.topic_name} is not the '
                                   f"robot's ({err}), and a request starts from it") from None
        q = np.clip(q, self._space.lower, self._space.upper)
        limit = self._space.velocity_limit
        qd = np.clip(qd, -limit, limit)
        return KnotTable([now], q[None, :], qd[None, :], np.zeros((1, q.size)))

    def _replan(self, topic: str,
                planner: Callable[[float], tuple[KnotTable, str]]) -> None:
        """Publish the plan `planner(now)` returns, or log why the request was refused."""
        try:
            table, described = self._plan_now(planner)
        except PlanRequestError as err:
            self._refuse(topic, err)
            return
        self._action.preempt(topic)
        self._publish(table)
        self.get_logger().info(
            f'accepted {topic}: {described}; moving from t = {table.start_time:.3f} s to '
            f'{table.end_time:.3f} s')

    def _plan_now(self, planner: Callable[[float], tuple[KnotTable, str]]
                  ) -> tuple[KnotTable, str]:
        """Return `planner(now)`, a checked plan; raise PlanRequestError if no state or refused."""
        now_ns = self._stamps.now_ns()
        if now_ns is None:
            raise PlanRequestError(
                f'no state on {self._stamps.topic_name} yet, and the plan\'s times are '
                'its stamps (is mujoco_plant running in this namespace?)')
        self._start_if_known(now_ns, time.monotonic())
        return planner(now_ns / 1e9)

    def _refuse(self, topic: str, err: PlanRequestError) -> None:
        self.get_logger().error(f'refused {topic}: {err}; keeping the current motion')

    def _publish(self, table: KnotTable) -> None:
        """Make `table` the plan: this node's own, on `joint_reference`."""
        self._plan = table
        self._publisher.publish(plan_message(table))


def main(args: list[str] | None = None) -> int:
    """Run the planner of this process's `base` until Ctrl-C or SIGTERM."""
    return run_node(TrajectoryPlannerNode, NODE_NAME, args,
                    floating='biped_control.ros.floating.planner_node:FloatingPlannerNode')


if __name__ == '__main__':
    sys.exit(main())
