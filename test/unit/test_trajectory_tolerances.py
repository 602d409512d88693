"""
FollowJointTrajectory's tolerances and outcomes (biped_control.trajectory_tolerances), no DDS.

Real control_msgs goals go in. The truths are JointTrajectoryController's rules (tolerances.hpp,
its update loop): 0 takes the default, -1 erases, a tolerance of 0 is not checked, path
tolerances before the trajectory's end, goal tolerances from it on, a goal_time_tolerance of 0
waiting for ever; and the codes of the refused requests, from the planner's own rules.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from biped_control.config import load_config
from biped_control.plan_requests import JointSpace, plan_hold, plan_trajectory
from biped_control.trajectory import KnotTable
from biped_control.trajectory_tolerances import (
    Result, ToleranceError, Tolerances, Tracking, backward_accelerations, default_tolerances,
    goal_tolerances, judge, refusal_code, resolve, track)

CONFIG = load_config()
NAMES = CONFIG.robot.joint_names
N = len(NAMES)
RK, LA = NAMES.index('right_knee'), NAMES.index('left_ankle')
LOWER = np.tile(CONFIG.robot.lower_limits, 2)
UPPER = np.tile(CONFIG.robot.upper_limits, 2)
SPACE = JointSpace(tuple(NAMES), LOWER, UPPER)
DEFAULTS = default_tolerances(N, stopped_velocity=0.01, goal_time=0.0)
REST = KnotTable([0.0], UPPER[None, :], np.zeros((1, N)), np.zeros((1, N)))


def duration(seconds):
    ns = round(seconds * 1e9)
    return Duration(sec=ns // 10**9, nanosec=ns % 10**9)


def request(path=(), at_goal=(), goal_time=0.0):
    """Return a goal with JointTolerance (name, position, velocity, acceleration) tuples."""
    return FollowJointTrajectory.Goal(
        path_tolerance=[JointTolerance(name=n, position=p, velocity=v, acceleration=a)
                        for n, p, v, a in path],
        goal_tolerance=[JointTolerance(name=n, position=p, velocity=v, acceleration=a)
                        for n, p, v, a in at_goal],
        goal_time_tolerance=duration(goal_time))


# -- tolerances -------------------------------------------------------------------------------

@pytest.mark.parametrize('value, expected', [
    (0.2, 0.2), (0.0, 0.7), (-1.0, 0.0), (-1.0 + 1e-9, 0.0)])
def test_a_tolerance_is_itself_the_default_or_erased(value, expected):
    assert resolve(0.7, value, 'x') == expected


@pytest.mark.parametrize('value, reason', [
    (-0.5, 'x -0.5 is negative (only -1, "erase", may be)'), (math.nan, 'x nan is not finite'),
    (math.inf, 'x inf is not finite')])
def test_other_negative_or_non_finite_tolerances_are_refused(value, reason):
    with pytest.raises(ToleranceError) as err:
        resolve(0.7, value, 'x')
    assert str(err.value) == reason
    assert err.value.code == Result.INVALID_GOAL


def test_the_defaults_are_the_controllers():
    """No path tolerance; at the goal only a stopped velocity on every joint; no time limit."""
    assert not DEFAULTS.path.any()
    np.testing.assert_array_equal(DEFAULTS.goal, [np.zeros(N), np.full(N, 0.01), np.zeros(N)])
    assert DEFAULTS.goal_time == 0.0


def test_a_goals_tolerances_apply_to_its_joints_over_the_defaults():
    tolerances = goal_tolerances(NAMES, DEFAULTS, request(
        path=[('right_knee', 0.1, 0.0, 2.0)], at_goal=[('left_ankle', 0.02, -1.0, 0.0)],
        goal_time=0.5))
    expected_path = np.zeros((3, N))
    expected_path[:, RK] = [0.1, 0.0, 2.0]
    np.testing.assert_array_equal(tolerances.path, expected_path)
    expected_goal = DEFAULTS.goal.copy()
    expected_goal[:, LA] = [0.02, 0.0, 0.0]        # -1 erased the stopped velocity
    np.testing.assert_array_equal(tolerances.goal, expected_goal)
    assert tolerances.goal_time == 0.5


@pytest.mark.parametrize('goal_time, expected', [(0.0, 2.5), (-1.0, 0.0), (0.25, 0.25)])
def test_goal_time_tolerance_zero_is_the_default_minus_one_none(goal_time, expected):
    defaults = default_tolerances(N, 0.01, goal_time=2.5)
    assert goal_tolerances(NAMES, defaults, request(goal_time=goal_time)).goal_time == expected


def test_a_tolerance_of_an_unknown_joint_is_refused_with_invalid_joints():
    with pytest.raises(ToleranceError, match="goal_tolerance names unknown joint 'nose'") as err:
        goal_tolerances(NAMES, DEFAULTS, request(at_goal=[('nose', 0.1, 0.0, 0.0)]))
    assert err.value.code == Result.INVALID_JOINTS
    assert refusal_code(err.value) == Result.INVALID_JOINTS


def test_a_bad_tolerance_value_is_refused_with_invalid_goal():
    with pytest.raises(ToleranceError, match='path_tolerance right_knee velocity -2 is negative'):
        goal_tolerances(NAMES, DEFAULTS, request(path=[('right_knee', 0.1, -2.0, 0.0)]))


def test_a_multi_dof_part_is_refused():
    goal = request()
    goal.multi_dof_trajectory.joint_names = ['base']
    with pytest.raises(ToleranceError, match='only single-DOF joints') as err:
        goal_tolerances(NAMES, DEFAULTS, goal)
    assert err.value.code == Result.INVALID_GOAL


# -- refusal codes, from the planner's own rules ----------------------------------------------

def trajectory(names, points, stamp=0.0):
    """Return a JointTrajectory of (time_from_start, positions) points, stamp [s]."""
    ns = round(stamp * 1e9)
    msg = JointTrajectory(joint_names=list(names))
    msg.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
    msg.points = [JointTrajectoryPoint(positions=list(p), time_from_start=duration(t))
                  for t, p in points]
    return msg


NOW = 20.0


@pytest.mark.parametrize('msg, code', [
    (trajectory(['nose'], [(1.0, [0.0])]), Result.INVALID_JOINTS),
    (trajectory([], [(1.0, [])]), Result.INVALID_JOINTS),
    (trajectory(['right_knee', 'right_knee'], [(1.0, [1.0, 1.0])]), Result.INVALID_JOINTS),
    (trajectory(['right_knee'], [(1.0, [1.0])], stamp=NOW - 2.0), Result.OLD_HEADER_TIMESTAMP),
    (trajectory(['right_knee'], [(1.0, [3.0])]), Result.INVALID_GOAL),
    (trajectory(['right_knee'], [(1.0, [math.nan])]), Result.INVALID_GOAL),
    (trajectory(['right_knee'], [(1.0, [1.0]), (0.5, [1.2])]), Result.INVALID_GOAL),
    (trajectory(['right_knee'], []), Result.INVALID_GOAL),
], ids=['unknown', 'none', 'twice', 'old_stamp', 'limit', 'nan', 'order', 'empty'])
def test_a_refused_trajectory_gets_the_code_of_its_kind(msg, code):
    with pytest.raises(ValueError) as err:
        plan_trajectory(SPACE, REST, NOW, msg)
    assert refusal_code(err.value) == code


def test_a_stamp_in_the_past_within_the_first_point_is_no_old_header():
    """The stamp may be past as long as the first point is still to come (it counts from it)."""
    table, _ = plan_trajectory(SPACE, REST, NOW, trajectory(['right_knee'], [(1.0, [1.0])],
                                                            stamp=NOW - 0.5))
    assert table.end_time == pytest.approx(NOW + 0.5)


# -- holding ----------------------------------------------------------------------------------

def test_a_hold_is_one_knot_at_rest_where_the_robot_is_within_the_limits():
    measured = UPPER.copy()
    measured[RK] -= 0.3
    measured[LA] += 0.01                # pressed a little past its upper limit
    table, described = plan_hold(SPACE, NOW, measured)
    expected = measured.copy()
    expected[LA] = UPPER[LA]
    np.testing.assert_array_equal(table.t, [NOW])
    np.testing.assert_array_equal(table.q, [expected])
    assert not table.qd.any() and not table.qdd.any()
    for t in (NOW - 1.0, NOW, NOW + 100.0):
        q, qd, qdd = table.sample(t)
        np.testing.assert_array_equal(q, expected)
        assert not qd.any() and not qdd.any()
    assert described == 'holding at t = 20.000 s'


# -- measured accelerations -------------------------------------------------------------------

def test_accelerations_are_the_backward_difference_of_consecutive_velocities():
    t = np.arange(1, 6) * 1e-3
    qd = 2.0 * t[:, None] * np.ones((1, 3))              # constant 2 rad/s^2
    first = backward_accelerations(t, qd, None, max_gap=0.02)
    assert np.isnan(first[0]).all()
    np.testing.assert_allclose(first[1:], 2.0, rtol=1e-9)
    joined = backward_accelerations(t, qd, (0.0, np.zeros(3)), max_gap=0.02)
    np.testing.assert_allclose(joined, 2.0, rtol=1e-9)
    gap = backward_accelerations(t + 1.0, qd, (t[-1], qd[-1]), max_gap=0.02)
    assert np.isnan(gap[0]).all() and np.isfinite(gap[1:]).all()


# -- outcomes ---------------------------------------------------------------------------------

END = 2.0


def tracking(t, error_q=0.0, error_qd=0.0, error_qdd=math.nan, joint=RK):
    """States at times `t` whose `joint` has the given errors (desired - actual), others none."""
    t = np.asarray(t, dtype=float)
    desired = np.zeros((3, t.size, N))
    actual = np.zeros((3, t.size, N))
    for row, value in enumerate((error_q, error_qd, error_qdd)):
        actual[row, :, joint] = -np.broadcast_to(value, t.shape)
    return Tracking(t, actual, desired)


def tolerances(path=(0.0, 0.0, 0.0), goal=(0.0, 0.01, 0.0), goal_time=0.0, joint=RK):
    """Tolerances of `joint` only: (position, velocity, acceleration) on the path, at the goal."""
    path_array, goal_array = np.zeros((3, N)), np.zeros((3, N))
    path_array[:, joint], goal_array[:, joint] = path, goal
    return Tolerances(path_array, goal_array, goal_time)


def test_a_path_tolerance_exceeded_before_the_end_aborts_at_that_state():
    t = [0.5, 1.0, 1.5, 1.9]
    outcome = judge(tracking(t, error_q=[0.001, 0.002, 0.02, 0.001]), END,
                    tolerances(path=(0.01, 0.0, 0.0)), NAMES)
    assert (outcome.code, outcome.index) == (Result.PATH_TOLERANCE_VIOLATED, 2)
    assert outcome.message == ('Aborted due to path tolerance violation: right_knee position '
                               'error +0.02 rad exceeds the path tolerance 0.01 rad at '
                               't = 1.500 s')


def test_velocity_and_acceleration_path_tolerances_are_checked_too():
    velocity = judge(tracking([1.0], error_qd=-0.3), END, tolerances(path=(0.0, 0.2, 0.0)),
                     NAMES)
    assert velocity.code == Result.PATH_TOLERANCE_VIOLATED
    assert 'right_knee velocity error -0.3 rad/s exceeds the path tolerance 0.2 rad/s' in (
        velocity.message)
    acceleration = judge(tracking([1.0], error_qdd=5.0), END, tolerances(path=(0.0, 0.0, 4.0)),
                         NAMES)
    assert 'right_knee acceleration error +5 rad/s^2 exceeds' in acceleration.message


def test_an_unmeasured_acceleration_and_a_zero_tolerance_are_not_checked():
    assert judge(tracking([1.0], error_qdd=math.nan), END, tolerances(path=(0.0, 0.0, 4.0)),
                 NAMES) is None
    assert judge(tracking([1.0], error_q=1.0, error_qd=10.0), END, tolerances(), NAMES) is None


def test_within_the_goal_tolerances_from_the_end_on_succeeds():
    t = [1.9, 2.0, 2.1]
    # Before the end a goal tolerance does not count; from it on the first state within wins.
    outcome = judge(tracking(t, error_q=[0.0, 0.05, 0.001]), END,
                    tolerances(goal=(0.01, 0.01, 0.0)), NAMES)
    assert (outcome.code, outcome.index) == (Result.SUCCESSFUL, 2)
    assert outcome.message == 'Goal successfully reached! at t = 2.100 s'


def test_a_path_tolerance_does_not_count_after_the_end():
    outcome = judge(tracking([2.0], error_q=0.5), END, tolerances(path=(0.01, 0.0, 0.0),
                                                                  goal=(1.0, 0.01, 0.0)), NAMES)
    assert outcome.code == Result.SUCCESSFUL


def test_outside_the_goal_tolerances_past_goal_time_aborts():
    t = [2.0, 2.05, 2.09, 2.11]
    outcome = judge(tracking(t, error_q=0.02), END, tolerances(goal=(0.01, 0.0, 0.0),
                                                               goal_time=0.1), NAMES)
    assert (outcome.code, outcome.index) == (Result.GOAL_TOLERANCE_VIOLATED, 3)
    assert outcome.message == (
        'Aborted due to goal_time_tolerance exceeding: 0.110 s after the end '
        '(goal_time_tolerance 0.1 s), right_knee position error +0.02 rad exceeds the goal '
        'tolerance 0.01 rad at t = 2.110 s')


def test_with_no_goal_time_tolerance_an_unreached_goal_waits_for_ever():
    """Why GOAL_TOLERANCE_VIOLATED needs a goal_time_tolerance (or a default) > 0."""
    t = END + np.array([0.0, 1.0, 100.0, 1e6])
    assert judge(tracking(t, error_q=0.02), END, tolerances(goal=(0.01, 0.0, 0.0)),
                 NAMES) is None


def test_the_stopped_velocity_of_every_joint_is_a_goal_tolerance_by_default():
    moving = tracking([END], error_qd=0.02, joint=LA)
    defaults = Tolerances(DEFAULTS.path, DEFAULTS.goal, 0.0)
    assert judge(moving, END, defaults, NAMES) is None
    assert judge(tracking([END], error_qd=0.005, joint=LA), END, defaults,
                 NAMES).code == Result.SUCCESSFUL


def test_tracking_samples_the_plan_at_the_stamps():
    plan = KnotTable([0.0, 1.0], [np.zeros(N), np.ones(N)], np.zeros((2, N)), np.zeros((2, N)))
    t = np.array([0.25, 0.5])
    q = np.full((2, N), 0.1)
    states = track(plan, t, q, np.zeros((2, N)), np.full((2, N), math.nan))
    desired = np.stack(plan.sample(t))
    np.testing.assert_array_equal(states.desired, desired)
    np.testing.assert_array_equal(states.error[0], desired[0] - q)
    assert np.isnan(states.error[2]).all()
