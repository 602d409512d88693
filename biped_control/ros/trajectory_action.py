"""
The planner's `control_msgs/action/FollowJointTrajectory` server, as JointTrajectoryController.

`~/follow_joint_trajectory` (under the planner's name, as the controller's): a goal's
trajectory is planned by the rules of `joint_trajectory` (:mod:`biped_control.plan_requests`)
and becomes the plan; its tolerances and outcome follow the controller
(:mod:`biped_control.trajectory_tolerances`, which also gives the semantics).

- A goal that cannot be planned is accepted and at once aborted with its code
  (INVALID_JOINTS, INVALID_GOAL, OLD_HEADER_TIMESTAMP) and the reason in `error_string`. The
  controller rejects such a goal, but a rejected ROS 2 goal carries no result, so its sender
  would never learn why. The goal being executed goes on.
- A goal that can is executed: the previous goal ends aborted with INVALID_GOAL ("Current
  goal preempted by new incoming action.", the controller's words) and the new plan is
  published. An accepted `joint_goal` or `joint_trajectory` request ends the goal the same
  way, its topic named in the reason: one goal is active, "or none if the topic interface is
  used" (the controller's preemption policy), and the request's plan replaces the goal's.
- At `action_feedback_rate` (wall clock, the controller's action_monitor_rate) the server
  takes every `joint_states` message received since its last look (a raw reader the executor
  never runs, so states cost nothing between looks), compares each with the plan at its stamp
  and decides by the tolerances, then sends one feedback: the newest state (or the deciding
  one), stamped with its stamp. `desired` is the plan there, `actual` the state (its
  acceleration the backward difference of the velocities of consecutive states), `error`
  desired - actual, for every joint in plan order; `time_from_start` counts from the
  trajectory's start. The goals' status is published again with each feedback.
- A path or goal-time violation aborts the goal and, like a cancel, holds the robot where it
  is: the plan becomes one knot at rest at the newest measured positions, within the limits.
  A canceled goal ends canceled (result code 0, as the controller leaves it).

Nothing blocks the single-threaded executor: the goal's execute callback is a coroutine that
awaits the goal's outcome (the executor resumes it when it wakes, it never polls), and the
timer and the request callbacks decide that outcome. The planner stays out of the lockstep
loop: it only reads states.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionServer, CancelResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from biped_control.config import PlannerConfig
from biped_control.contracts.topics import FOLLOW_JOINT_TRAJECTORY, JOINT_STATES
from biped_control.plan_requests import (
    JointSpace, PlanRequestError, plan_hold, plan_trajectory)
from biped_control.ros.messages import (
    JOINT_STATE_ARRAYS, MessageError, joint_state_arrays, joint_state_template, time_from_ns)
from biped_control.ros.pump import NeverExecuted
from biped_control.ros.serialized import SerializedLayout
from biped_control.trajectory import KnotTable, TrajectoryLimitError
from biped_control.trajectory_tolerances import (
    Result, ToleranceError, Tolerances, Tracking, backward_accelerations, default_tolerances,
    goal_tolerances, judge, refusal_code, track)

#: States the reader keeps between two looks: 200 ms of a 5 kHz lockstep loop; older ones
#: are dropped unchecked.
STATE_HISTORY = 1000
#: Consecutive states further apart than this [s] give no acceleration (a lost state).
ACCELERATION_GAP = 0.02
_NS_PER_S = 1_000_000_000

#: Plans `planner(now)` (checked against the robot's limits) and returns (table, description).
PlanNow = Callable[[Callable[[float], tuple[KnotTable, str]]], tuple[KnotTable, str]]
#: How a goal handle ends: ServerGoalHandle.succeed, .abort or .canceled.
Ending = Callable[[ServerGoalHandle], None]


@dataclass(frozen=True)
class StateBatch:
    """States in arrival order: stamps (k,) [ns]; q, qd, qdd (k, n) [rad, rad/s, rad/s^2]."""

    stamps: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


class StateBatches:
    """The plant's `joint_states` received since the last :meth:`take`, decoded in one go."""

    def __init__(self, node: Node, names: tuple[str, ...]) -> None:
        """Subscribe `joint_states` of `node`'s namespace for joints `names` (plan order)."""
        qos = QoSProfile(depth=STATE_HISTORY, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._subscription = node.create_subscription(
            JointState, JOINT_STATES, lambda _msg: None, qos, raw=True,
            callback_group=NeverExecuted())
        self._names = names
        self._layout = SerializedLayout(joint_state_template(names), JOINT_STATE_ARRAYS,
                                        stamp='header.stamp')
        self._previous: tuple[float, np.ndarray] | None = None   # (t [s], qd) of the last
        self.newest_q: np.ndarray | None = None

    def _decode(self, data: bytes) -> tuple[int, np.ndarray, np.ndarray] | None:
        """Return (stamp [ns], q, qd) of one state, None for one that is not ours."""
        plant_layout = self._layout.read(data)
        if plant_layout is not None:
            stamp, arrays = plant_layout
            return stamp, arrays['position'].copy(), arrays['velocity'].copy()
        try:
            return joint_state_arrays(deserialize_message(data, JointState), self._names)
        except (MessageError, RuntimeError):     # not a state of these joints: ignored
            return None

    def take(self) -> StateBatch | None:
        """Return the states received since the last call, None if there is none."""
        handle, msg_type = self._subscription.handle, self._subscription.msg_type
        states = []
        with handle:
            while (taken := handle.take_message(msg_type, True)) is not None:
                state = self._decode(taken[0])
                if state is not None:
                    states.append(state)
        if not states:
            return None
        stamps = np.array([s[0] for s in states], dtype=np.int64)
        q, qd = np.stack([s[1] for s in states]), np.stack([s[2] for s in states])
        qdd = backward_accelerations(stamps / _NS_PER_S, qd, self._previous, ACCELERATION_GAP)
        self._previous = (stamps[-1] / _NS_PER_S, qd[-1])
        self.newest_q = q[-1]
        return StateBatch(stamps, q, qd, qdd)


def _duration(seconds: float) -> Duration:
    """builtin_interfaces Duration of `seconds` (negative: sec < 0, nanosec in [0, 1e9))."""
    ns = round(seconds * _NS_PER_S)
    return Duration(sec=ns // _NS_PER_S, nanosec=ns % _NS_PER_S)


def _point(values: np.ndarray, time_from_start: Duration) -> JointTrajectoryPoint:
    """Return the point of `values` (3, n), its accelerations left out where not measured."""
    accelerations = values[2] if np.isfinite(values[2]).all() else np.zeros(0)
    return JointTrajectoryPoint(positions=values[0].tolist(), velocities=values[1].tolist(),
                                accelerations=accelerations.tolist(),
                                time_from_start=time_from_start)


@dataclass
class _Goal:
    """The goal being executed: its plan, the times that judge it, its tolerances."""

    handle: ServerGoalHandle
    plan: KnotTable
    since: float            # s, "now" at acceptance: older states are not its
    start: float            # s, the trajectory's start (time_from_start 0)
    end: float              # s, its last point
    tolerances: Tolerances


class TrajectoryActionServer:
    """FollowJointTrajectory for the fixed-base planner (the module's semantics)."""

    def __init__(self, node: Node, space: JointSpace, config: PlannerConfig,
                 plan: Callable[[float], KnotTable], plan_now: PlanNow,
                 adopt: Callable[[KnotTable], None]) -> None:
        """
        Serve `~/follow_joint_trajectory` on `node` for the joints of `space`.

        `plan(now)` is the plan a request starts from at `now` (the node's, or the robot's
        state where it has none); `plan_now(planner)` plans at the node's "now" (the newest
        state's stamp), raising PlanRequestError if there is none or the plan is refused;
        `adopt(table)` makes a table the plan and publishes it.
        """
        self._node = node
        self._space = space
        self._plan, self._plan_now, self._adopt = plan, plan_now, adopt
        self._max_points = config.max_trajectory_points
        self._defaults = default_tolerances(len(space.names), config.stopped_velocity_tolerance,
                                            config.goal_time_tolerance)
        self._states = StateBatches(node, space.names)
        self._active: _Goal | None = None
        self._outcomes: dict[bytes, Future] = {}
        self._server = ActionServer(
            node, FollowJointTrajectory, FOLLOW_JOINT_TRAJECTORY, self._execute,
            handle_accepted_callback=self._on_accepted, cancel_callback=self._on_cancel)
        self._timer = node.create_timer(1.0 / config.action_feedback_rate, self._monitor)
        self._timer.cancel()

    @property
    def name(self) -> str:
        """The resolved name of the action (under the node's fully qualified name)."""
        return FOLLOW_JOINT_TRAJECTORY.replace('~', self._node.get_fully_qualified_name(), 1)

    def preempt(self, topic: str) -> None:
        """End the goal being executed, if any: a request on `topic` replaced its plan."""
        self._finish(ServerGoalHandle.abort, Result.INVALID_GOAL,
                     f'Current goal preempted by a new request on {topic}.')

    # -- the goal's lifecycle ---------------------------------------------------------------

    def _on_accepted(self, handle: ServerGoalHandle) -> None:
        """Start executing a goal, or end it at once with the code that refuses it."""
        outcome = Future()
        self._outcomes[bytes(handle.goal_id.uuid)] = outcome
        try:
            self._start(handle)
        except (PlanRequestError, TrajectoryLimitError, ToleranceError) as err:
            self._node.get_logger().error(f'refused a {self.name} goal: {err}; keeping the '
                                          'current motion')
            outcome.set_result((ServerGoalHandle.abort, Result(
                error_code=refusal_code(err), error_string=str(err))))
        handle.execute()

    def _start(self, handle: ServerGoalHandle) -> None:
        """Plan the goal, preempt the goal before it, publish its plan and watch it."""
        request = handle.request
        tolerances = goal_tolerances(self._space.names, self._defaults, request)
        table, described = self._plan_now(
            lambda now: plan_trajectory(self._space, self._plan(now), now, request.trajectory,
                                        self._max_points))
        self._finish(ServerGoalHandle.abort, Result.INVALID_GOAL,
                     'Current goal preempted by new incoming action.')
        self._adopt(table)
        last = request.trajectory.points[-1].time_from_start
        end = table.end_time
        start = end - (last.sec * _NS_PER_S + last.nanosec) / _NS_PER_S
        self._active = _Goal(handle, table, table.start_time, start, end, tolerances)
        self._timer.reset()
        self._node.get_logger().info(f'accepted a {self.name} goal: {described}')

    async def _execute(self, handle: ServerGoalHandle) -> FollowJointTrajectory.Result:
        """Wait for the goal's outcome without blocking the executor; end the goal with it."""
        key = bytes(handle.goal_id.uuid)
        ending, result = await self._outcomes[key]
        del self._outcomes[key]
        ending(handle)
        return result

    def _finish(self, ending: Ending, code: int, message: str) -> None:
        """End the goal being executed, if any, with `ending` and the result (code, message)."""
        goal, self._active = self._active, None
        if goal is None:
            return
        self._timer.cancel()
        if code == Result.SUCCESSFUL:
            self._node.get_logger().info(f'{self.name} goal ended: {message}')
        else:
            self._node.get_logger().warning(f'{self.name} goal ended: {message}')
        self._outcomes[bytes(goal.handle.goal_id.uuid)].set_result(
            (ending, Result(error_code=code, error_string=message)))

    def _on_cancel(self, handle: ServerGoalHandle) -> CancelResponse:
        """Cancel the goal being executed and hold where the robot is; refuse any other."""
        active = self._active
        if active is None or bytes(active.handle.goal_id.uuid) != bytes(handle.goal_id.uuid):
            return CancelResponse.REJECT
        self._finish(ServerGoalHandle.canceled, Result.SUCCESSFUL,
                     'Goal canceled: holding the current position.')
        self._hold()
        return CancelResponse.ACCEPT

    def _hold(self) -> None:
        """
        Make the plan a hold at the newest measured positions (else the reference now).

        The states that came since the last look are taken first: the hold's positions are
        then the state of "now" the plan is made at, not one a monitor period older (a knee
        at 3.7 rad/s was held 0.07 rad behind where it was).
        """
        self._states.take()
        q = self._states.newest_q
        try:
            table, described = self._plan_now(lambda now: plan_hold(
                self._space, now, self._plan(now).sample(now)[0] if q is None else q))
        except (PlanRequestError, TrajectoryLimitError) as err:
            self._node.get_logger().error(f'cannot hold: {err}; keeping the current motion')
            return
        self._adopt(table)
        self._node.get_logger().info(described)

    # -- monitoring -------------------------------------------------------------------------

    def _monitor(self) -> None:
        """Judge the states since the last look, send one feedback, end the goal if decided."""
        goal = self._active
        batch = self._states.take()
        if goal is None or batch is None:
            return
        mine = batch.stamps >= round(goal.since * _NS_PER_S)
        if not mine.any():
            return
        stamps = batch.stamps[mine]
        tracking = track(goal.plan, stamps / _NS_PER_S, batch.q[mine], batch.qd[mine],
                         batch.qdd[mine])
        outcome = judge(tracking, goal.end, goal.tolerances, self._space.names)
        k = len(stamps) - 1 if outcome is None else outcome.index
        goal.handle.publish_feedback(self._feedback(tracking, k, int(stamps[k]), goal.start))
        self._republish_status()
        if outcome is None:
            return
        if outcome.code == Result.SUCCESSFUL:
            self._finish(ServerGoalHandle.succeed, outcome.code, outcome.message)
        else:
            self._finish(ServerGoalHandle.abort, outcome.code, outcome.message)
            self._hold()

    def _republish_status(self) -> None:
        """
        Publish the goals' status again (rclpy publishes it only when a goal changes state).

        An rclpy action client learns a goal's status from the status topic only, and drops a
        status of a goal whose response it has not yet had: the response and the status come
        by different DDS readers, in no guaranteed order. A client that had the two statuses
        of a new goal (accepted, executing) before its response believes the goal's status
        unknown until it ends, and `ros2 action send_goal` then sends no cancel on Ctrl-C.
        Published with every feedback, the status reaches it within a feedback period. rclpy
        has no public call for it: this is the one its goal handles make.
        """
        self._server._handle.publish_status()

    def _feedback(self, tracking: Tracking, k: int, stamp_ns: int,
                  start: float) -> FollowJointTrajectory.Feedback:
        """Return the feedback of state `k` of `tracking`: every joint's desired, actual, error."""
        feedback = FollowJointTrajectory.Feedback(joint_names=list(self._space.names))
        feedback.header.stamp = time_from_ns(stamp_ns)
        since_start = _duration(tracking.t[k] - start)
        feedback.desired = _point(tracking.desired[:, k], since_start)
        feedback.actual = _point(tracking.actual[:, k], since_start)
        feedback.error = _point(tracking.error[:, k], since_start)
        return feedback


class RefusingTrajectoryAction:
    """FollowJointTrajectory on a planner that takes no joint moves: every goal is refused."""

    def __init__(self, node: Node, refuse: Callable[[], str]) -> None:
        """Serve `~/follow_joint_trajectory`; `refuse()` logs a refusal and returns its reason."""
        self._refuse = refuse
        self._server = ActionServer(node, FollowJointTrajectory, FOLLOW_JOINT_TRAJECTORY,
                                    self._execute)

    def _execute(self, handle: ServerGoalHandle) -> FollowJointTrajectory.Result:
        """Abort the goal with INVALID_GOAL and the reason."""
        handle.abort()
        return Result(error_code=Result.INVALID_GOAL, error_string=self._refuse())
