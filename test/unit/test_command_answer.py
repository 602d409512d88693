"""
The state a command answers: its label, written in place by the controller, read by the plant.

Truths: the stamps put in (integers of ns), ROS's own (de)serializer, and the layout rule of
std_msgs/MultiArrayLayout (the dims' sizes multiply to the data's length).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from biped_control import load_config
from biped_control.control import ComputedTorqueController
from biped_control.robot import Robot
from biped_control.ros.controller_step import ControllerStep
from biped_control.ros.messages import (
    MessageError, answer_label, command_answer, effort_command, effort_values)
from biped_control.scenarios import paper_sweep

CONFIG = load_config()


@pytest.mark.parametrize('stamp', [0, 1, 999_999_999, 1_000_000_000, 12_345_678_901_234,
                                   2**31 * 1_000_000_000 - 1])
def test_a_labelled_command_says_which_state_it_answers(stamp):
    tau = np.linspace(-1.0, 1.0, 10)
    msg = deserialize_message(serialize_message(effort_command(tau, stamp)), Float64MultiArray)
    assert command_answer(msg) == stamp
    np.testing.assert_array_equal(effort_values(msg, 10), tau)
    assert [dim.label for dim in msg.layout.dim][0] == 'joint'
    assert np.prod([dim.size for dim in msg.layout.dim]) == len(msg.data)
    assert len(answer_label(stamp)) == len(answer_label(0)), 'not fixed width'


def test_a_command_of_ones_own_says_nothing_and_a_garbled_label_is_refused():
    assert command_answer(effort_command(np.zeros(10))) is None
    plain = Float64MultiArray(data=[0.0] * 10)
    assert command_answer(plain) is None
    garbled = effort_command(np.zeros(10), 5)
    for label in ('answers t = 12.5 s', 'answers t = 0000000001.234 s',
                  'answers t = x000000001.234000000 s', 'answers t = 0000000001.234000000'):
        garbled.layout.dim[1] = MultiArrayDimension(label=label, size=1, stride=1)
        with pytest.raises(MessageError, match='unreadable answer label'):
            command_answer(garbled)


def test_the_controller_step_labels_every_command_with_the_stamp_it_answers():
    law = ComputedTorqueController.from_config(Robot(CONFIG.robot), CONFIG.controller)
    step = ControllerStep(law, CONFIG.robot.joint_names,
                          functools.partial(deserialize_message, message_type=JointState))
    step.plan = paper_sweep(CONFIG.robot, CONFIG.planner).to_knots()
    q = np.tile(CONFIG.robot.lower_limits, 2)
    for stamp in (0, 1_000_000, 7_654_321_000, 1_000_000):
        step.command(stamp, q, np.zeros(10), 0.001)
        msg = deserialize_message(step.effort.data, Float64MultiArray)
        assert command_answer(msg) == stamp
