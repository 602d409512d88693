"""
The planner's FollowJointTrajectory action against the real pipeline, from an rclpy client.

The plant, the controller and the planner run as processes over Fast DDS (lockstep, started
once for the module, the sweep over before the first goal); the test process is the action
client and watches the plant's `joint_states` and the planner's `joint_reference`. The
truths: the result codes and strings JointTrajectoryController gives, feedback at the
planner's `action_feedback_rate`, the knee where the goal put it, the hold after a cancel or
an abort (one knot at rest where the robot was, the robot coming to rest there), preemption
by a new goal or a `joint_trajectory` message. The floating planner refuses every goal.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest
from action_msgs.msg import GoalStatus, GoalStatusArray
from builtin_interfaces.msg import Duration, Time
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance
from rclpy.action import ActionClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from biped_control.config import load_config
from biped_control.ros.interface import (
    GOAL_QOS, JOINT_REFERENCE, JOINT_STATES, JOINT_TRAJECTORY, PLAN_QOS, ns_from_time,
    plan_table)
from helpers import REPO
from helpers.ros_harness import on_executor, probe_node, processes, wait_until

pytestmark = [pytest.mark.timeout(300), pytest.mark.slow]

Result = FollowJointTrajectory.Result
ACTION = '/trajectory_planner/follow_joint_trajectory'
CONFIG = load_config()
NAMES = CONFIG.robot.joint_names
N = len(NAMES)
KNEE = NAMES.index('right_knee')
RATE = CONFIG.planner.action_feedback_rate       # Hz, the documented feedback rate
SWEEP = 1.0             # s, the planner's sweep_duration here: a shorter start
SWEEP_END = CONFIG.planner.sweep_start_time + SWEEP
WAIT = 90.0             # s (wall): generous, the machine is shared and lockstep runs at its pace
ARGS = ('--ros-args', '--params-file', str(REPO / 'config' / 'biped.yaml'))
NODES = {'biped_sim.plant_node': (), 'biped_control.ros.controller_node': (),
         'biped_control.ros.planner_node': ('-p', f'sweep_duration:={SWEEP}')}


def duration(seconds: float) -> Duration:
    """Return a builtin_interfaces Duration of `seconds` >= 0."""
    ns = round(seconds * 1e9)
    return Duration(sec=ns // 10**9, nanosec=ns % 10**9)


def stamp(seconds: float) -> Time:
    """Return a builtin_interfaces Time of `seconds` (sim time)."""
    ns = round(seconds * 1e9)
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def trajectory(names, points, start=0.0) -> JointTrajectory:
    """Return a JointTrajectory of (time_from_start [s], positions) points from `start` [s]."""
    msg = JointTrajectory(joint_names=list(names))
    msg.header.stamp = stamp(start)
    msg.points = [JointTrajectoryPoint(positions=[float(p) for p in positions],
                                       time_from_start=duration(t)) for t, positions in points]
    return msg


def goal(names, points, start=0.0, path=(), at_goal=(), goal_time=0.0):
    """Return a FollowJointTrajectory goal; `path` and `at_goal` hold JointTolerance kwargs."""
    return FollowJointTrajectory.Goal(
        trajectory=trajectory(names, points, start),
        path_tolerance=[JointTolerance(**tolerance) for tolerance in path],
        goal_tolerance=[JointTolerance(**tolerance) for tolerance in at_goal],
        goal_time_tolerance=duration(goal_time))


def knee(position: float, seconds: float, **kwargs) -> FollowJointTrajectory.Goal:
    """Return a goal that moves the right knee to `position` [rad] in `seconds`."""
    return goal(['right_knee'], [(seconds, [position])], **kwargs)


@dataclass
class Sent:
    """A goal sent: its handle, and its feedback with the wall time each arrived."""

    handle: object
    feedback: list = field(default_factory=list)
    arrived: list = field(default_factory=list)


class Robot:
    """The client side of the running pipeline: the action, the plant's states, the plans."""

    def __init__(self, node, planner):
        self.node = node
        self.planner = planner
        self.lock = threading.Lock()
        self.states: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.plans = []
        self.client = ActionClient(node, FollowJointTrajectory, ACTION)
        node.create_subscription(JointState, JOINT_STATES, self._on_state, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        node.create_subscription(Float64MultiArray, JOINT_REFERENCE, self._on_plan, PLAN_QOS)
        self.trajectory_pub = node.create_publisher(JointTrajectory, JOINT_TRAJECTORY,
                                                    GOAL_QOS)

    def _on_state(self, msg):
        with self.lock:
            self.states.append((ns_from_time(msg.header.stamp) / 1e9, np.array(msg.position),
                                np.array(msg.velocity)))
            del self.states[:-20000]

    def _on_plan(self, msg):
        with self.lock:
            self.plans.append(plan_table(msg, N))

    def now(self) -> float:
        """Return the newest state's stamp [s] (sim time), -1 before the first."""
        with self.lock:
            return self.states[-1][0] if self.states else -1.0

    def state_after(self, seconds):
        """Wait for and return the first (t, q, qd) at or after sim time `seconds`."""
        wait_until(lambda: self.now() >= seconds, WAIT, f'sim time {seconds:.3f} s')
        with self.lock:
            return next(s for s in self.states if s[0] >= seconds)

    def states_between(self, begin, end):
        """Return the states received with stamps in [begin, end] [s]."""
        with self.lock:
            return [s for s in self.states if begin <= s[0] <= end]

    def plan_count(self) -> int:
        with self.lock:
            return len(self.plans)

    def last_plan(self):
        with self.lock:
            return self.plans[-1]

    def send(self, request) -> Sent:
        """Send a goal; return it once the server has answered (accepted, here always)."""
        sent = Sent(None)

        def on_feedback(msg):
            sent.feedback.append(msg.feedback)
            sent.arrived.append(time.monotonic())

        future = on_executor(self.node,
                             lambda: self.client.send_goal_async(request, on_feedback))
        wait_until(future.done, WAIT, 'the goal response')
        sent.handle = future.result()
        assert sent.handle.accepted
        return sent

    def result(self, sent: Sent, timeout=WAIT):
        """Wait for and return the goal's (status, result)."""
        future = on_executor(self.node, sent.handle.get_result_async)
        wait_until(future.done, timeout, 'the result')
        response = future.result()
        return response.status, response.result

    def run(self, request):
        """Send a goal and return (sent, status, result) once it has ended."""
        sent = self.send(request)
        status, result = self.result(sent)
        return sent, status, result

    def rest(self, seconds=1.0):
        """Let `seconds` of sim time pass (the robot settles on its plan)."""
        self.state_after(self.now() + seconds)


@pytest.fixture(scope='module')
def robot(tmp_path_factory):
    """Run the pipeline and give its client, once the sweep is over."""
    with processes(tmp_path_factory.mktemp('action')) as start, \
            probe_node('action_client') as node:
        plant, _, planner = (start(module, *ARGS, *extra) for module, extra in NODES.items())
        planner.wait_for_log('published the sweep', timeout=60.0)
        robot = Robot(node, planner)
        wait_until(robot.client.server_is_ready, WAIT, f'the action server {ACTION}')
        robot.state_after(SWEEP_END + 0.5)
        yield robot
        robot.client.destroy()
        assert plant.proc.poll() is None, plant.log()


def test_a_goal_succeeds_with_feedback_at_the_documented_rate(robot):
    start = robot.now()
    sent = robot.send(knee(1.0, 2.0, at_goal=[dict(name='right_knee', position=0.01)]))
    wait_until(lambda: len(sent.feedback) >= 2, WAIT, 'feedback')
    wait_until(lambda: sent.handle.status == GoalStatus.STATUS_EXECUTING, WAIT, 'EXECUTING')
    status, result = robot.result(sent)
    assert (status, result.error_code) == (GoalStatus.STATUS_SUCCEEDED, Result.SUCCESSFUL)
    assert result.error_string.startswith('Goal successfully reached!'), result.error_string
    # Feedback at action_feedback_rate on the wall clock (a loaded machine may delay a tick).
    arrived = np.array(sent.arrived)
    rate = (len(arrived) - 1) / (arrived[-1] - arrived[0])
    assert 0.5 * RATE <= rate <= 1.2 * RATE, (rate, len(arrived))
    # Every joint, in plan order; error = desired - actual; stamped by the states.
    stamps = [seconds(f.header.stamp) for f in sent.feedback]
    assert stamps == sorted(stamps) and start <= stamps[0]
    for fb in sent.feedback:
        assert list(fb.joint_names) == list(NAMES)
        for point in (fb.desired, fb.actual, fb.error):
            assert len(point.positions) == len(point.velocities) == N
        np.testing.assert_allclose(np.subtract(fb.desired.positions, fb.actual.positions),
                                   fb.error.positions, rtol=0, atol=1e-12)
    last = sent.feedback[-1]
    end = stamps[-1]
    assert last.desired.positions[KNEE] == pytest.approx(1.0, abs=1e-12)
    assert abs(last.actual.positions[KNEE] - 1.0) <= 0.01
    assert abs(last.actual.velocities[KNEE]) <= CONFIG.planner.stopped_velocity_tolerance
    # time_from_start counts from the trajectory's start (the goal's acceptance): the
    # same start for every feedback, 2 s from it at its end or later.
    starts = [stamps[k] - seconds(f.desired.time_from_start)
              for k, f in enumerate(sent.feedback)]
    np.testing.assert_allclose(starts, starts[0], rtol=0, atol=1e-9)
    assert start <= starts[0] and seconds(last.desired.time_from_start) >= 2.0
    _, q, _ = robot.state_after(end + 0.5)
    assert abs(q[KNEE] - 1.0) <= 0.01


def test_an_executing_goals_status_is_published_again_with_its_feedback(robot):
    """
    A reader that missed the status messages of a goal's start hears that it executes.

    An rclpy client learns a goal's status only from the status topic and drops statuses that
    come before the goal's response; a volatile reader created while the goal executes is
    such a client: rclpy's server alone publishes nothing more until the goal ends.
    """
    sent = robot.send(knee(0.5, 3.0))
    wait_until(lambda: len(sent.feedback) >= 2, WAIT, 'feedback')
    uuid = bytes(sent.handle.goal_id.uuid)
    heard: list[GoalStatusArray] = []
    reader = robot.node.create_subscription(
        GoalStatusArray, f'{ACTION}/_action/status', heard.append,
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE))
    try:
        wait_until(lambda: any(bytes(s.goal_info.goal_id.uuid) == uuid
                               and s.status == GoalStatus.STATUS_EXECUTING
                               for msg in list(heard) for s in msg.status_list),
                   10.0, 'a status saying the goal executes')
    finally:
        robot.node.destroy_subscription(reader)
    status, result = robot.result(sent)
    assert (status, result.error_code) == (GoalStatus.STATUS_SUCCEEDED, Result.SUCCESSFUL)


def seconds(value) -> float:
    """Seconds of a builtin_interfaces Duration or Time."""
    return value.sec + value.nanosec * 1e-9


def trajectory_start(sent: Sent) -> float:
    """Return the trajectory's start [s]: a feedback's stamp less its time_from_start."""
    fb = sent.feedback[0]
    return seconds(fb.header.stamp) - seconds(fb.desired.time_from_start)


def test_goals_that_cannot_be_planned_end_with_their_code_and_reason(robot):
    """Accepted and at once aborted with the code; the goal being executed goes on."""
    running = robot.send(knee(1.5, 2.0))
    wait_until(lambda: running.feedback, WAIT, 'feedback of the running goal')
    now = robot.now()
    cases = [
        (knee(1.0, 1.0, path=[dict(name='nose', position=0.1)]), Result.INVALID_JOINTS,
         "path_tolerance names unknown joint 'nose'"),
        (goal(['right_knee', 'nose'], [(1.0, [1.0, 0.0])]), Result.INVALID_JOINTS,
         "unknown joint 'nose'"),
        (goal(['right_knee', 'right_knee'], [(1.0, [1.0, 1.1])]), Result.INVALID_JOINTS,
         "joint 'right_knee' is named twice"),
        (knee(2.5, 1.0), Result.INVALID_GOAL,
         'right_knee: point 0 position 2.5000 rad (143.24 deg) is above the upper limit'),
        (knee(float('nan'), 1.0), Result.INVALID_GOAL, 'positions[0] = nan is not finite'),
        (knee(1.0, 1.0, at_goal=[dict(name='right_knee', position=-0.5)]), Result.INVALID_GOAL,
         'goal_tolerance right_knee position -0.5 is negative'),
        (knee(1.0, 1.0, start=now - 5.0), Result.OLD_HEADER_TIMESTAMP,
         'point 0 is due at t = '),
    ]
    for request, code, reason in cases:
        _, status, result = robot.run(request)
        assert (status, result.error_code) == (GoalStatus.STATUS_ABORTED, code), result
        assert reason in result.error_string, result.error_string
    status, result = robot.result(running)
    assert (status, result.error_code) == (GoalStatus.STATUS_SUCCEEDED, Result.SUCCESSFUL)


def test_a_tiny_path_tolerance_aborts_a_fast_move_and_holds(robot):
    robot.run(knee(1.0, 1.0))
    robot.rest()
    plans = robot.plan_count()
    tiny = [dict(name='right_knee', position=1e-5)]
    sent, status, result = robot.run(knee(2.0, 0.5, path=tiny))
    assert (status, result.error_code) == (GoalStatus.STATUS_ABORTED,
                                           Result.PATH_TOLERANCE_VIOLATED)
    assert result.error_string.startswith('Aborted due to path tolerance violation: right_knee '
                                          'position error'), result.error_string
    # The deciding state is the last feedback's: during the move, its error over 1e-5 rad.
    last = sent.feedback[-1]
    assert 0.0 < seconds(last.desired.time_from_start) < 0.5
    assert abs(last.error.positions[KNEE]) > 1e-5
    assert_holds(robot, plans)


def assert_holds(robot, plans_before):
    """Check that the plan after the goal's is one knot at rest and the robot rests on it."""
    wait_until(lambda: robot.plan_count() >= plans_before + 2, WAIT, 'the hold plan')
    hold = robot.last_plan()
    assert len(hold.t) == 1 and not hold.qd.any() and not hold.qdd.any()
    t_hold = hold.t[0]
    _, q_at, _ = robot.state_after(t_hold)
    np.testing.assert_allclose(hold.q[0], q_at, rtol=0, atol=0.05)
    _, q, qd = robot.state_after(t_hold + 1.5)
    assert np.abs(qd).max() < 1e-3, qd
    np.testing.assert_allclose(q, hold.q[0], rtol=0, atol=1e-3)
    return hold


def test_a_cancel_holds_at_the_current_position(robot):
    robot.run(knee(1.0, 1.0))
    plans = robot.plan_count()
    sent = robot.send(knee(2.0, 3.0))
    wait_until(lambda: sent.feedback and seconds(sent.feedback[-1].desired.time_from_start)
               >= 1.0, WAIT, 'the knee halfway')
    moving = sent.feedback[-1]
    assert moving.actual.velocities[KNEE] > 0.1
    cancel = on_executor(robot.node, sent.handle.cancel_goal_async)
    wait_until(cancel.done, WAIT, 'the cancel response')
    assert len(cancel.result().goals_canceling) == 1
    status, result = robot.result(sent)
    assert (status, result.error_code) == (GoalStatus.STATUS_CANCELED, Result.SUCCESSFUL)
    assert result.error_string == 'Goal canceled: holding the current position.'
    hold = assert_holds(robot, plans)
    # Where the knee was when canceled: past the last feedback's, short of the goal.
    assert moving.actual.positions[KNEE] < hold.q[0, KNEE] < 2.0
    # The reference stays frozen there.
    later = robot.states_between(hold.t[0] + 1.5, hold.t[0] + 1.6)
    assert later and all(abs(q[KNEE] - hold.q[0, KNEE]) < 1e-3 for _, q, _ in later)


def test_a_tiny_goal_tolerance_aborts_after_the_goal_time_tolerance(robot):
    robot.run(knee(1.0, 1.0))
    tiny = [dict(name='right_knee', position=1e-15, velocity=1e-15)]
    sent, status, result = robot.run(knee(1.5, 0.5, at_goal=tiny, goal_time=0.05))
    assert (status, result.error_code) == (GoalStatus.STATUS_ABORTED,
                                           Result.GOAL_TOLERANCE_VIOLATED)
    assert result.error_string.startswith('Aborted due to goal_time_tolerance exceeding: '), (
        result.error_string)
    assert '(goal_time_tolerance 0.05 s), right_knee' in result.error_string


def test_with_no_goal_time_tolerance_an_unreached_goal_waits(robot):
    """goal_time_tolerance 0 takes the default, 0: no limit; the goal waits, as JTC's does."""
    tiny = [dict(name='right_knee', position=1e-15, velocity=1e-15)]
    sent = robot.send(knee(1.0, 0.5, at_goal=tiny))
    wait_until(lambda: sent.feedback, WAIT, 'feedback')
    robot.state_after(trajectory_start(sent) + 0.5 + 1.0)
    assert sent.handle.status == GoalStatus.STATUS_EXECUTING
    cancel = on_executor(robot.node, sent.handle.cancel_goal_async)
    wait_until(cancel.done, WAIT, 'the cancel response')
    status, _ = robot.result(sent)
    assert status == GoalStatus.STATUS_CANCELED


def test_a_new_goal_preempts_the_one_executing(robot):
    first = robot.send(knee(1.0, 3.0))
    wait_until(lambda: len(first.feedback) >= 3, WAIT, 'feedback of the first goal')
    second = robot.send(knee(1.5, 1.0))
    status, result = robot.result(first)
    assert (status, result.error_code) == (GoalStatus.STATUS_ABORTED, Result.INVALID_GOAL)
    assert result.error_string == 'Current goal preempted by new incoming action.'
    status, result = robot.result(second)
    assert (status, result.error_code) == (GoalStatus.STATUS_SUCCEEDED, Result.SUCCESSFUL)
    assert abs(second.feedback[-1].actual.positions[KNEE] - 1.5) < 0.01


def test_a_joint_trajectory_message_preempts_the_goal_executing(robot):
    sent = robot.send(knee(1.0, 3.0))
    wait_until(lambda: len(sent.feedback) >= 3, WAIT, 'feedback')
    wait_until(lambda: robot.trajectory_pub.get_subscription_count() >= 1, WAIT,
               "the planner's joint_trajectory subscription")
    robot.trajectory_pub.publish(trajectory(['right_knee'], [(1.0, [0.5])]))
    status, result = robot.result(sent)
    assert (status, result.error_code) == (GoalStatus.STATUS_ABORTED, Result.INVALID_GOAL)
    assert result.error_string == ('Current goal preempted by a new request on '
                                   'joint_trajectory.')
    _, q, _ = robot.state_after(robot.last_plan().end_time + 1.0)
    assert abs(q[KNEE] - 0.5) < 0.01


def test_the_floating_planner_refuses_every_goal_with_the_reason(tmp_path):
    with processes(tmp_path) as start, probe_node('floating_client') as node:
        # In a namespace of its own: no fixed-base planner of another test can answer.
        planner = start('biped_control.ros.planner_node', '--ros-args', '-p', 'base:=floating',
                        '-r', '__ns:=/floating_action')
        planner.wait_for_log('published the motion stand', timeout=60.0)
        action = f'/floating_action{ACTION}'
        client = ActionClient(node, FollowJointTrajectory, action)
        wait_until(client.server_is_ready, WAIT, f'the action server {action}')
        future = on_executor(node, lambda: client.send_goal_async(knee(1.0, 1.0)))
        wait_until(future.done, WAIT, 'the goal response')
        response = on_executor(node, future.result().get_result_async)
        wait_until(response.done, WAIT, 'the result')
        client.destroy()
    result = response.result()
    assert result.status == GoalStatus.STATUS_ABORTED
    assert result.result.error_code == Result.INVALID_GOAL
    assert result.result.error_string == ('on the floating base the whole-body controller runs '
                                          'the motion stand, not joint moves')
