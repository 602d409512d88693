"""
A long `joint_trajectory` is bounded: `max_trajectory_points`, refused above it in one line.

Truths: real trajectory_msgs/JointTrajectory messages and their bytes from rclpy's own
serializer, the reasons a point-by-point check gives (the first bad point wins, whatever
comes after it), the planner process's log, the plans it publishes and its peak RSS
(VmHWM). Fails on the planner that took a valid 10^5-point trajectory (37 s while the loop
held, 893 MB).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from rclpy.serialization import serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from biped_control.config import load_config
from biped_control.plan_requests import (
    JointSpace, PlanRequestError, plan_trajectory, serialized_point_count)
from biped_control.scenarios import paper_sweep
from helpers.ros_harness import probe_node, processes
from test_planner_node import MODULE, ProbeUser, args

CONFIG = load_config()
ROBOT = CONFIG.robot
NAMES = ROBOT.joint_names
SPACE = JointSpace(tuple(NAMES), np.tile(ROBOT.lower_limits, 2), np.tile(ROBOT.upper_limits, 2),
                   ROBOT.joint_velocity_limit, ROBOT.joint_acceleration_limit)
SWEEP = paper_sweep(ROBOT, CONFIG.planner).to_knots()
AFTER = SWEEP.end_time + 1.0          # every joint rests on its upper limit
MAX = CONFIG.planner.max_trajectory_points
UPPER = np.tile(ROBOT.upper_limits, 2)

pytestmark = pytest.mark.timeout(120)


def long_trajectory(points: int, spacing: float = 1e-3) -> JointTrajectory:
    """All joints down from their upper limits by 0.1 rad and back, a point every `spacing`."""
    omega = 2.0 * math.pi / (points * spacing)
    msg = JointTrajectory(joint_names=list(NAMES))
    for k in range(1, points + 1):
        t = k * spacing
        ns = round(t * 1e9)
        msg.points.append(JointTrajectoryPoint(
            positions=(UPPER - 0.1 * (1.0 - math.cos(omega * t))).tolist(),
            velocities=[-0.1 * omega * math.sin(omega * t)] * len(NAMES),
            time_from_start=Duration(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)))
    return msg


# -- the count in the bytes -----------------------------------------------------------------

@pytest.mark.parametrize('frame_id, names, points', [
    ('', [], 0), ('', ['a'], 1), ('base', ['right_knee', 'left_knee'], 3),
    ('x' * 7, ['ab', 'abc', 'abcd', 'abcde'], 17), ('torso_frame', list(NAMES), 1000)])
def test_the_point_count_is_read_from_the_bytes(frame_id, names, points):
    msg = JointTrajectory(joint_names=names)
    msg.header.frame_id = frame_id
    msg.header.stamp = Time(sec=12, nanosec=345)
    msg.points = [JointTrajectoryPoint(positions=[0.1] * len(names)) for _ in range(points)]
    data = serialize_message(msg)
    assert serialized_point_count(data) == points
    assert serialized_point_count(data[:12]) is None        # cut inside the header


# -- the bound ------------------------------------------------------------------------------

def test_the_default_maximum_and_its_refusal():
    assert MAX == 10_000
    table, _ = plan_trajectory(SPACE, SWEEP, AFTER, long_trajectory(MAX), MAX)
    assert table.n_knots == MAX + 1
    with pytest.raises(PlanRequestError) as refused:
        plan_trajectory(SPACE, SWEEP, AFTER, long_trajectory(MAX + 1), MAX)
    assert str(refused.value) == (f'it has {MAX + 1} points, more than max_trajectory_points '
                                  f'({MAX})')


# -- checked as arrays, refused as a loop would ---------------------------------------------

def _with(msg: JointTrajectory, k: int, **fields) -> JointTrajectory:
    for name, value in fields.items():
        setattr(msg.points[k], name, value)
    return msg


@pytest.mark.parametrize('faults, reason', [
    ({6000: {'positions': [math.nan] * 10}, 7000: {'velocities': [0.0]}},
     'point 6000: positions[0] = nan is not finite'),
    ({7000: {'velocities': [0.0]}, 8000: {'positions': [math.nan] * 10}},
     'point 7000: 1 velocities, expected 10 (one per joint name) or none'),
    ({9999: {'accelerations': [math.inf] + [0.0] * 9}},
     'point 9999: accelerations[0] = inf is not finite'),
    ({4321: {'time_from_start': Duration(sec=1)}},
     "point 4321: time_from_start 1 s must be after point 4320's 4.321 s"),
    ({5000: {'positions': [3.0] * 10}},
     'right_hip_pitch: point 5000 position 3.0000 rad (171.89 deg) is above the upper limit'),
])
def test_the_first_bad_point_of_many_is_the_reason(faults, reason):
    msg = long_trajectory(MAX)
    for k, fields in faults.items():
        _with(msg, k, **fields)
    with pytest.raises(PlanRequestError) as refused:
        plan_trajectory(SPACE, SWEEP, AFTER, msg, MAX)
    assert str(refused.value).startswith(reason), str(refused.value)


def test_a_motion_too_fast_between_valid_points_is_refused_by_the_planner():
    """Speed and acceleration are the planner's own checks now, not only the controller's."""
    msg = long_trajectory(10)
    _with(msg, 5, positions=(UPPER - 0.5).tolist())          # 0.5 rad in 1 ms and back
    with pytest.raises(PlanRequestError) as refused:
        plan_trajectory(SPACE, SWEEP, AFTER, msg)
    assert 'right_hip_pitch at t=' in str(refused.value)
    assert 'exceeds limit' in str(refused.value)


# -- the planner process ---------------------------------------------------------------------

def _peak_rss_mb(pid: int) -> float:
    with open(f'/proc/{pid}/status') as status:
        line = next(line for line in status if line.startswith('VmHWM:'))
    return int(line.split()[1]) / 1024


def test_the_planner_refuses_a_long_trajectory_in_one_line_and_takes_the_maximum(tmp_path):
    """10^5 points: refused at once, nothing published, memory flat; 10^4: the new plan."""
    too_long, longest = long_trajectory(10 * MAX), long_trajectory(MAX)
    with processes(tmp_path) as start, probe_node('probe_user') as node:
        user = ProbeUser(node)
        user.subscribe_plans()
        planner = start(MODULE, *args())
        user.wait_plans(1)
        user.set_sim_time(AFTER)
        before = _peak_rss_mb(planner.proc.pid)
        sent = time.monotonic()
        user.send_trajectory(too_long)
        planner.wait_for_log('refused joint_trajectory: it has 100000 points, more than '
                             'max_trajectory_points (10000); keeping the current motion',
                             timeout=30)
        refused_after = time.monotonic() - sent
        grown = _peak_rss_mb(planner.proc.pid) - before
        assert user.count() == 1, 'a refused trajectory produced a plan'
        user.send_trajectory(longest)
        planner.wait_for_log('accepted joint_trajectory: ' + ', '.join(NAMES)
                             + ': 10000 points', timeout=30)
        new = user.wait_plans(2)[1]
    print(f'refused 10^5 points after {refused_after:.2f} s (wall, with the probe\'s '
          f'publication); planner peak RSS +{grown:.1f} MB')
    assert new.n_knots == MAX + 1
    assert grown < 200.0, f'the refused trajectory grew the planner by {grown:.0f} MB'
