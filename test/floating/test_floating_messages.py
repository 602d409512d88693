"""The floating base's messages: fields where ROS puts them, exact round trips, refusals."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped

from biped_control.ros.floating.messages import (
    base_state_arrays, base_state_message, imu_arrays, imu_message, push_force,
    wrench_arrays, wrench_message)
from biped_control.ros.messages import MessageError

STAMP = 12_345_678_901    # ns


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def test_base_state_puts_pinocchio_q_and_v_in_the_odometry_fields(rng):
    q = rng.normal(size=7)
    v = rng.normal(size=6)
    msg = base_state_message(STAMP, q, v)
    assert (msg.header.frame_id, msg.child_frame_id) == ('world', 'torso')
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345_678_901)
    pose, twist = msg.pose.pose, msg.twist.twist
    assert [pose.position.x, pose.position.y, pose.position.z] == q[:3].tolist()
    # Pinocchio's quaternion is (x, y, z, w), as geometry_msgs/Quaternion.
    assert [pose.orientation.x, pose.orientation.y, pose.orientation.z,
            pose.orientation.w] == q[3:].tolist()
    assert [twist.linear.x, twist.linear.y, twist.linear.z] == v[:3].tolist()
    assert [twist.angular.x, twist.angular.y, twist.angular.z] == v[3:].tolist()
    assert not any(msg.pose.covariance) and not any(msg.twist.covariance)
    stamp, q_back, v_back = base_state_arrays(msg)
    assert stamp == STAMP
    np.testing.assert_array_equal(q_back, q)
    np.testing.assert_array_equal(v_back, v)


def test_base_state_takes_the_free_flyer_part_of_a_whole_state(rng):
    q, v = rng.normal(size=17), rng.normal(size=16)
    _, q_base, v_base = base_state_arrays(base_state_message(0, q, v))
    np.testing.assert_array_equal(q_base, q[:7])
    np.testing.assert_array_equal(v_base, v[:6])


def test_base_state_refuses_other_frames_and_non_finite_values():
    msg = base_state_message(0, np.r_[0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0], np.zeros(6))
    msg.child_frame_id = 'base_link'
    with pytest.raises(MessageError, match="expected frame 'torso', got 'base_link'"):
        base_state_arrays(msg)
    msg = base_state_message(0, np.r_[0.0, 0.0, math.nan, 0.0, 0.0, 0.0, 1.0], np.zeros(6))
    with pytest.raises(MessageError, match='NaN'):
        base_state_arrays(msg)


def test_imu_fields_and_round_trip(rng):
    orientation, gyro, accel = rng.normal(size=4), rng.normal(size=3), rng.normal(size=3)
    msg = imu_message(STAMP, orientation, gyro, accel)
    assert msg.header.frame_id == 'torso'
    assert msg.orientation.w == orientation[3]
    assert msg.angular_velocity.z == gyro[2]
    assert msg.linear_acceleration.x == accel[0]
    stamp, *arrays = imu_arrays(msg)
    assert stamp == STAMP
    for back, sent in zip(arrays, (orientation, gyro, accel)):
        np.testing.assert_array_equal(back, sent)
    msg.header.frame_id = 'world'
    with pytest.raises(MessageError, match="imu: expected frame 'torso'"):
        imu_arrays(msg)


def test_wrench_fields_and_round_trip(rng):
    wrench = rng.normal(size=6)
    msg = wrench_message(STAMP, wrench)
    assert msg.header.frame_id == 'world'
    assert [msg.wrench.force.z, msg.wrench.torque.x] == [wrench[2], wrench[3]]
    stamp, back = wrench_arrays(msg)
    assert stamp == STAMP
    np.testing.assert_array_equal(back, wrench)
    msg.wrench.torque.y = math.inf
    with pytest.raises(MessageError, match='Inf'):
        wrench_arrays(msg)


def _push(frame: str = 'world', force=(5.0, -2.0, 0.0), torque=(0.0, 0.0, 0.0)):
    msg = WrenchStamped()
    msg.header.frame_id = frame
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = force
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = torque
    return msg


@pytest.mark.parametrize('frame', ['world', ''])
def test_a_push_in_world_axes_is_taken(frame):
    np.testing.assert_array_equal(push_force(_push(frame), limit=100.0), [5.0, -2.0, 0.0])


@pytest.mark.parametrize('msg, words', [
    (_push('torso'), r"push: expected frame 'world' \(or empty\), got 'torso'"),
    (_push(force=(math.nan, 0.0, 0.0)), 'push force: contains NaN'),
    (_push(force=(0.0, 0.0, -101.0)), r'within \+-100 N'),
    (_push(torque=(0.0, 1.0, 0.0)), 'its torque must be zero'),
])
def test_bad_pushes_are_refused(msg, words):
    with pytest.raises(MessageError, match=words):
        push_force(msg, limit=100.0)
