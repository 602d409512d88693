"""Straight-line toe trajectories through IK: the toe stays on the line, also in closed loop."""

import numpy as np
import pytest

from biped_control import load_robot
from biped_control.cartesian import CartesianPlanError, cartesian_line
from biped_control.trajectory import check_limits
from biped_sim import run_closed_loop


@pytest.fixture(scope='module')
def robot():
    return load_robot()


@pytest.fixture(scope='module')
def start(robot):
    return np.tile(np.radians([10.0, 5.0, 10.0, 40.0, 10.0]), 2)


def _distance_to_line(points, a, b):
    direction = (b - a) / np.linalg.norm(b - a)
    rel = points - a
    return np.linalg.norm(rel - np.outer(rel @ direction, direction), axis=1)


def test_toe_follows_the_line_with_quintic_timing(robot, start):
    p0 = robot.fk(start[:5], 'right')[:3, 3]
    goal = p0 + np.array([0.01, -0.005, 0.008])
    plan = cartesian_line(robot, 'right', start, goal, 1.0, t0=0.5)
    t = np.linspace(0.5, 1.5, 2001)
    q, _, _ = plan.sample(t)
    toes = np.array([robot.fk(row[:5], 'right')[:3, 3] for row in q])
    assert np.max(_distance_to_line(toes, p0, goal)) < 1e-6
    np.testing.assert_allclose(toes[0], p0, atol=1e-12)
    np.testing.assert_allclose(toes[-1], goal, atol=1e-7)
    # Progress along the line follows s(t) = 10 s^3 - 15 s^4 + 6 s^5.
    s = (t - 0.5) / 1.0
    progress = (toes - p0) @ (goal - p0) / np.sum((goal - p0) ** 2)
    np.testing.assert_allclose(progress, 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5, atol=1e-4)
    # The other leg holds, the moving leg stays inside its limits.
    np.testing.assert_allclose(q[:, 5:], np.tile(start[5:], (len(t), 1)), rtol=0, atol=1e-15)
    check_limits(plan, robot.lower_limits, robot.upper_limits)


def test_unreachable_line_names_the_time(robot, start):
    with pytest.raises(CartesianPlanError, match=r't=\d+\.\d{3} s: toe point'):
        cartesian_line(robot, 'left', start, np.array([0.0, 0.05, -0.2]), 1.0)


def test_closed_loop_toe_tracks_the_line(robot, start):
    p0 = robot.fk(start[5:], 'left')[:3, 3]
    goal = p0 + np.array([-0.008, 0.004, 0.006])
    plan = cartesian_line(robot, 'left', start, goal, 1.0)
    result = run_closed_loop(plan, 1.2)
    toes = np.array([robot.fk(row[5:], 'left')[:3, 3] for row in result.q])
    assert np.max(_distance_to_line(toes, p0, goal)) < 1e-5
    np.testing.assert_allclose(toes[-1], goal, atol=1e-5)
