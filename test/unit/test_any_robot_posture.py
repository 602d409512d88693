"""
The start posture of a robot from its URDF, and the one place that says which robot runs.

Truths: a YAML file of joint positions starts the sweep there (the joints it does not name
at the middle of their range) and each joint goes a quarter of its range up, or down where up
would leave the range; a name that is no moving joint, a value outside the range or a file
that is no mapping is refused in one line naming the file; the description's joint names
become the URDF's, and a given list that differs, a floating base, or a start posture for
the paper's biped are refused; the biped's description passes through unchanged.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from biped_control.any_robot import UrdfError, load_urdf
from biped_control.any_robot.motions import home_posture, read_posture, sweep
from biped_control.any_robot.selection import described, joint_limits, start_sweep
from biped_control.config import load_config
from helpers.example_robots import EXAMPLES

CONFIG = load_config()
UR5 = EXAMPLES[0]


def ur5_description(**changes):
    """Return the installed description with robot_description_file the UR5's."""
    return dataclasses.replace(CONFIG.robot, robot_description_file=str(UR5.path), **changes)


def test_a_start_posture_file_starts_the_sweep_there(tmp_path):
    robot = load_urdf(UR5.path)
    path = tmp_path / 'home.yaml'
    path.write_text('elbow_joint: 3.0\nshoulder_lift_joint: -1.0\n')
    start = read_posture(robot, path)
    expected = home_posture(robot)
    expected[robot.joint_names.index('elbow_joint')] = 3.0
    expected[robot.joint_names.index('shoulder_lift_joint')] = -1.0
    np.testing.assert_array_equal(start, expected)
    plan = sweep(robot, 4.0, start=start)
    q0, q1 = plan.sample(0.0)[0], plan.sample(4.0)[0]
    np.testing.assert_array_equal(q0, start)
    span = np.array([j.upper - j.lower for j in robot.joints])
    elbow = robot.joint_names.index('elbow_joint')      # 3.0 + pi/2 would leave [-pi, pi]
    np.testing.assert_allclose(q1[elbow], 3.0 - 0.25 * span[elbow])
    others = [k for k in range(len(span)) if k != elbow]
    np.testing.assert_allclose(q1[others], start[others] + 0.25 * span[others])


@pytest.mark.parametrize('text, message', [
    ('wrist_9_joint: 0.0\n', "'wrist_9_joint' is no moving joint of"),
    ('elbow_joint: 4.0\n', 'elbow_joint: 4 is outside its range'),
    ('elbow_joint: fast\n', "elbow_joint: 'fast' is not a number"),
    ('[1, 2]\n', 'expected a mapping of joint names to positions, got list'),
])
def test_a_bad_start_posture_is_refused_naming_the_file(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(UrdfError, match='^' + str(path)) as caught:
        read_posture(load_urdf(UR5.path), path)
    assert message in str(caught.value)


def test_the_planners_sweep_starts_at_its_start_posture(tmp_path):
    path = tmp_path / 'home.yaml'
    path.write_text('wrist_1_joint: 0.5\n')
    description = described(ur5_description(), joint_names_given=False)
    planner = dataclasses.replace(CONFIG.planner, start_posture=str(path), sweep_duration=4.0)
    q0 = start_sweep(description, planner).sample(0.0)[0]
    assert q0[description.joint_names.index('wrist_1_joint')] == 0.5


def test_a_start_posture_for_the_biped_is_refused(tmp_path):
    planner = dataclasses.replace(CONFIG.planner, start_posture=str(tmp_path / 'x.yaml'))
    with pytest.raises(UrdfError, match='^start_posture: .*is for a robot from '
                                        'robot_description_file'):
        start_sweep(CONFIG.robot, planner)


def test_the_description_takes_the_urdfs_joints_and_limits():
    description = described(ur5_description(), joint_names_given=False)
    robot = load_urdf(UR5.path)
    assert description.joint_names == robot.joint_names
    limits = joint_limits(description)
    np.testing.assert_array_equal(limits.upper, [j.upper for j in robot.joints])
    np.testing.assert_array_equal(limits.velocity, [j.velocity for j in robot.joints])
    assert limits.acceleration == CONFIG.robot.joint_acceleration_limit


def test_the_biped_passes_through_unchanged():
    assert described(CONFIG.robot, joint_names_given=True) is CONFIG.robot
    limits = joint_limits(CONFIG.robot)
    np.testing.assert_array_equal(limits.lower, np.tile(CONFIG.robot.lower_limits, 2))
    assert limits.names == CONFIG.robot.joint_names


@pytest.mark.parametrize('changes, message', [
    ({'joint_names': ('a', 'b')}, '^joint_names: a, b are not the moving joints of'),
    ({'base': 'floating'}, '^base: floating with robot_description_file'),
])
def test_what_a_urdf_robot_cannot_have_is_refused(changes, message):
    with pytest.raises(UrdfError, match=message):
        described(ur5_description(**changes), joint_names_given=True)


def test_a_selection_without_a_file_is_refused():
    with pytest.raises(UrdfError, match='^robot_joints and robot_hold select'):
        described(dataclasses.replace(CONFIG.robot, robot_hold='x*'), joint_names_given=False)
