"""
The planner's request rules (biped_control.plan_requests), without DDS.

Real trajectory_msgs/JointTrajectory messages go in; the knot tables that come out are
compared with tables written down by hand, and sampled where the points say the joints must
be.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from biped_control.config import load_config
from biped_control.plan_requests import (
    JointSpace, PlanRequestError, plan_goal, plan_trajectory)
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import KnotTable

CONFIG = load_config()
NAMES = CONFIG.robot.joint_names
N = len(NAMES)
SPACE = JointSpace(tuple(NAMES), np.tile(CONFIG.robot.lower_limits, 2),
                   np.tile(CONFIG.robot.upper_limits, 2))
SWEEP = paper_sweep(CONFIG.robot, CONFIG.planner).to_knots()
AFTER = SWEEP.end_time + 1.0        # the sweep is over: every joint rests on its upper limit
RK, LK, LA = NAMES.index('right_knee'), NAMES.index('left_knee'), NAMES.index('left_ankle')


def duration(seconds):
    """Return a builtin_interfaces Duration of `seconds`."""
    ns = round(seconds * 1e9)
    return Duration(sec=ns // 10**9, nanosec=ns % 10**9)


def trajectory(names, points, stamp=0.0):
    """Build a JointTrajectory; points are (time_from_start, positions[, vel[, acc]])."""
    msg = JointTrajectory(joint_names=list(names))
    ns = round(stamp * 1e9)
    msg.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
    for t, *fields in points:
        point = JointTrajectoryPoint(positions=list(fields[0]), time_from_start=duration(t))
        if len(fields) > 1:
            point.velocities = list(fields[1])
        if len(fields) > 2:
            point.accelerations = list(fields[2])
        msg.points.append(point)
    return msg


def test_a_subset_in_any_order_becomes_the_knot_table():
    """Named joints take the points' values in plan order; the others hold at rest."""
    msg = trajectory(['left_ankle', 'right_knee'], [
        (0.5, [0.1, 1.5], [0.2, -0.3], [0.0, 0.4]),
        (2.0, [0.2, 1.0])])
    table, described = plan_trajectory(SPACE, SWEEP, AFTER, msg)
    hold, _, _ = SWEEP.sample(AFTER)
    q = np.stack([hold, hold, hold])
    q[1, [LA, RK]] = [0.1, 1.5]
    q[2, [LA, RK]] = [0.2, 1.0]
    qd, qdd = np.zeros((3, N)), np.zeros((3, N))
    qd[1, [LA, RK]] = [0.2, -0.3]
    qdd[1, [LA, RK]] = [0.0, 0.4]
    np.testing.assert_array_equal(table.t, [AFTER, AFTER + 0.5, AFTER + 2.0])
    np.testing.assert_array_equal(table.q, q)
    np.testing.assert_array_equal(table.qd, qd)
    np.testing.assert_array_equal(table.qdd, qdd)
    # The controller samples exactly the points' values at their times.
    q_at, qd_at, qdd_at = table.sample(AFTER + 0.5)
    np.testing.assert_allclose(q_at[[LA, RK]], [0.1, 1.5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd_at[[LA, RK]], [0.2, -0.3], rtol=0, atol=1e-12)
    assert described == 'left_ankle, right_knee: 2 points from t = 6.000 s to 8.000 s'


def test_order_of_the_names_does_not_matter():
    """The same trajectory with its joints listed the other way round plans the same table."""
    one = trajectory(['right_knee', 'left_knee'], [(1.0, [1.0, 0.5], [0.1, 0.2])])
    other = trajectory(['left_knee', 'right_knee'], [(1.0, [0.5, 1.0], [0.2, 0.1])])
    a, _ = plan_trajectory(SPACE, SWEEP, AFTER, one)
    b, _ = plan_trajectory(SPACE, SWEEP, AFTER, other)
    np.testing.assert_array_equal(a.to_rows(), b.to_rows())


def test_it_starts_from_the_current_reference_mid_motion():
    """Mid-sweep the first knot is the sweep's (q, qd, qdd) now: no jump in the reference."""
    now = 2.0
    msg = trajectory(['right_knee'], [(1.0, [1.0])])
    table, _ = plan_trajectory(SPACE, SWEEP, now, msg)
    for got, expected in zip(table.sample(now), SWEEP.sample(now)):
        np.testing.assert_array_equal(got, expected)


def test_a_stamp_in_the_future_lets_the_current_plan_go_on_until_then():
    """header.stamp > now: the sweep runs unchanged until the stamp, then the points follow."""
    now, start = 1.0, 3.0
    msg = trajectory(['right_knee'], [(1.5, [1.2])], stamp=start)
    table, described = plan_trajectory(SPACE, SWEEP, now, msg)
    assert table.t[0] == now and table.t[-1] == start + 1.5
    times = np.linspace(now, start, 41)
    for got, expected in zip(table.sample(times), SWEEP.sample(times)):
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    q_end, qd_end, _ = table.sample(start + 1.5)
    assert q_end[RK] == pytest.approx(1.2, abs=1e-12)
    np.testing.assert_allclose(qd_end, 0.0, rtol=0, atol=1e-12)
    assert 'from t = 3.000 s to 4.500 s' in described


def test_a_stamp_in_the_past_counts_from_the_stamp():
    """Points are due at stamp + time_from_start even when the stamp has passed."""
    msg = trajectory(['right_knee'], [(2.0, [1.2])], stamp=AFTER - 1.0)
    table, _ = plan_trajectory(SPACE, SWEEP, AFTER, msg)
    np.testing.assert_array_equal(table.t, [AFTER, AFTER + 1.0])


def test_joint_goal_is_the_quintic_to_rest():
    """A joint_goal plans [now: current reference], [now + duration: goal at rest]."""
    now = 1.25
    table, moved = plan_goal(SPACE, SWEEP, now, ['left_knee'], [0.5], 2.0)
    q, qd, qdd = SWEEP.sample(now)
    goal = q.copy()
    goal[LK] = 0.5
    expected = KnotTable([now, now + 2.0], [q, goal], [qd, np.zeros(N)], [qdd, np.zeros(N)])
    np.testing.assert_array_equal(table.to_rows(), expected.to_rows())
    assert moved == 'left_knee 0.5000 rad (28.65 deg)'


@pytest.mark.parametrize('names, points, stamp, reason', [
    ([], [(1.0, [])], 0.0, 'it names no joint'),
    (['nose'], [(1.0, [0.0])], 0.0, "unknown joint 'nose' (known: right_hip_pitch,"),
    (['right_knee', 'right_knee'], [(1.0, [1.0, 1.0])], 0.0,
     "joint 'right_knee' is named twice"),
    (['right_knee'], [], 0.0, 'it has no points'),
    (['right_knee', 'left_knee'], [(1.0, [1.0])], 0.0,
     'point 0: 1 positions, expected 2 (one per joint name)'),
    (['right_knee'], [(1.0, [1.0], [0.0, 0.0])], 0.0,
     'point 0: 2 velocities, expected 1 (one per joint name) or none'),
    (['right_knee'], [(1.0, [1.0], [0.0], [math.inf])], 0.0,
     'point 0: accelerations[0] = inf is not finite'),
    (['right_knee'], [(1.0, [math.nan])], 0.0,
     'point 0: positions[0] = nan is not finite'),
    (['right_knee'], [(0.0, [1.0])], 0.0,
     'point 0: time_from_start 0 s must be after 0 s (the start)'),
    (['right_knee'], [(1.0, [1.0]), (1.0, [1.1])], 0.0,
     "point 1: time_from_start 1 s must be after point 0's 1 s"),
    (['right_knee'], [(1.0, [1.0])], AFTER - 3.0,
     'point 0 is due at t = 4.000 s, not after now (t = 6.000 s)'),
    (['right_knee'], [(1.0, [1.0]), (2.0, [2.5])], 0.0,
     'right_knee: point 1 position 2.5000 rad (143.24 deg) is above the upper limit '
     '2.0944 rad (120.00 deg)'),
    (['left_hip_roll'], [(1.0, [-0.1])], 0.0,
     'left_hip_roll: point 0 position -0.1000 rad (-5.73 deg) is below the lower limit'),
    # On the limit, but still moving up through it: the motion between the points overshoots.
    (['right_knee'], [(0.5, [2.094], [3.0]), (1.0, [1.0])], 0.0,
     'the planned motion leaves the joint limits: right_knee at t='),
])
def test_bad_trajectories_are_refused_with_one_line(names, points, stamp, reason):
    """Each malformed or out-of-limit trajectory is refused, the reason in one line."""
    with pytest.raises(PlanRequestError) as refused:
        plan_trajectory(SPACE, SWEEP, AFTER, trajectory(names, points, stamp))
    message = str(refused.value)
    assert reason in message
    assert '\n' not in message
