"""
Which robot a report is of: the paper's biped, or the robot whose URDF its bag holds.

Truths: a run whose `joint_states` name the biped's joints is the biped's; any other is the
robot of the bag's `robot_description` (the reduced URDF the plant published and the
recorder kept), with that URDF's joints and effort limits; a bag that has no
robot_description, or one whose joints are not those of the states, is refused in one line
naming the bag. Runs are built here as the bag reader returns them (no bag, no simulator).
"""

from __future__ import annotations

import numpy as np
import pytest

from biped_control.any_robot import load_urdf
from biped_control.bag.analysis import JointSeries, RecordedRun
from biped_control.config import load_config
from biped_control.report.build import bag_robot, robot_section
from biped_control.report.errors import ReportError
from helpers.example_robots import EXAMPLES

CONFIG = load_config()
UR5 = EXAMPLES[0]


def recorded(names, urdf: str | None) -> RecordedRun:
    """Return a two-state run of joints `names` whose bag holds `urdf` (None: no URDF)."""
    n = len(names)
    series = JointSeries(tuple(names), np.array([0.0, 0.001]), np.zeros((2, n)),
                         np.zeros((2, n)), np.zeros((2, n)))
    return RecordedRun(path='bag', state=series, desired=series,
                       terms_receive_t=np.zeros(2), terms=np.zeros((2, 4, n)),
                       plan_rows=None, message_counts={}, robot_description=urdf)


def test_the_bipeds_run_is_the_bipeds_whatever_its_bag_holds():
    ur5 = load_urdf(UR5.path)
    assert bag_robot(recorded(CONFIG.robot.joint_names, None), CONFIG) is None
    assert bag_robot(recorded(CONFIG.robot.joint_names, ur5.urdf), CONFIG) is None


def test_another_robots_run_is_the_robot_of_its_bags_urdf():
    ur5 = load_urdf(UR5.path)
    robot = bag_robot(recorded(ur5.joint_names, ur5.urdf), CONFIG)
    assert robot.name == 'ur5' and robot.joint_names == ur5.joint_names
    assert [j.effort for j in robot.joints] == [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
    section = robot_section(robot)
    assert [j['effort_limit'] for j in section['joints']] == [j.effort for j in ur5.joints]


def test_a_run_of_unknown_joints_without_a_urdf_is_refused_in_one_line():
    ur5 = load_urdf(UR5.path)
    with pytest.raises(ReportError) as err:
        bag_robot(recorded(ur5.joint_names, None), CONFIG)
    assert str(err.value) == (
        "bag: joint_states name shoulder_pan_joint, shoulder_lift_joint, elbow_joint, "
        "wrist_1_joint, wrist_2_joint, wrist_3_joint, not the paper's biped's joints, and "
        'the bag has no robot_description to say which robot they are')


def test_a_urdf_that_is_not_the_states_robot_is_refused_in_one_line():
    ur5 = load_urdf(UR5.path)
    with pytest.raises(ReportError) as err:
        bag_robot(recorded(ur5.joint_names[::-1], ur5.urdf), CONFIG)
    assert "the bag's robot_description moves shoulder_pan_joint" in str(err.value)
    with pytest.raises(ReportError, match='bag: robot_description: not a URDF'):
        bag_robot(recorded(ur5.joint_names, '<robot'), CONFIG)


def test_a_bag_of_robot_state_publishers_full_urdf_holds_the_joints_the_states_do_not_name():
    """robot_description_topic: the bag holds the URDF as published, Panda's fingers and all."""
    panda = EXAMPLES[1]
    arm = load_urdf(panda.path, hold=panda.hold)
    robot = bag_robot(recorded(arm.joint_names, panda.path.read_text()), CONFIG)
    assert robot.joint_names == arm.joint_names
    assert set(robot.held) == {'panda_finger_joint1', 'panda_finger_joint2'}
