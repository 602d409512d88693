"""
The floating controller's messages read and written in place, as its node does.

:class:`~biped_control.ros.floating.fixed_layout.FixedLayout` against rclpy's serialization,
and :class:`~biped_control.ros.floating.controller_step.WholeBodyStep`'s bytes path
(:meth:`read_state`, :meth:`read_side`, :meth:`command`, :meth:`complete`) against its
message-object path (:meth:`answer`) on a closed-loop sway: the same numbers, bit for bit,
and the same refusals.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from geometry_msgs.msg import Point32, PointStamped, PolygonStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from biped_control.config import load_config
from biped_control.contracts.topics import BASE_STATE, FOOT_WRENCHES
from biped_control.floating.motions import make_motion
from biped_control.ros.floating.controller_step import (
    SIDE_TOPICS, InPlace, WholeBodyStep, stamp_ns)
from biped_control.ros.floating.fixed_layout import FixedLayout
from biped_control.ros.floating.messages import base_state_message, imu_message, wrench_message
from biped_control.ros.floating.state_layouts import FloatingStateBytes
from biped_control.ros.messages import MessageError, joint_state
from biped_control.ros.serialized import cdr_bytes
from biped_sim.floating.plant import FloatingPlant, Push

CONFIG = load_config()
FLOATING = dataclasses.replace(CONFIG.robot, base='floating')
NAMES = list(FLOATING.joint_names)
WRENCH_BLOCK = {'wrench': tuple(f'wrench.{part}.{axis}' for part in ('force', 'torque')
                                for axis in 'xyz')}
STEPS = 300


def test_a_fixed_layout_reads_what_rclpy_serializes_and_ignores_the_padding():
    layout = FixedLayout(wrench_message(0, np.zeros(6)), WRENCH_BLOCK)
    wrench = np.random.default_rng(4).normal(size=6)
    data = bytearray(serialize_message(wrench_message(1_234_567_890_123, wrench)))
    # After the frame id ('world' and its NUL end at byte 22) the float64s start at 28:
    # Fast DDS leaves those six bytes of padding as its buffer held them.
    data[22:28] = b'\xab' * 6
    assert deserialize_message(bytes(data), WrenchStamped).wrench.force.x == wrench[0]
    stamp, blocks = layout.read(bytes(data))
    assert stamp == 1_234_567_890_123
    np.testing.assert_array_equal(blocks['wrench'], wrench)


@pytest.mark.parametrize('frame', ['wxrld', 'torso', 'worlds', ''])
def test_a_fixed_layout_refuses_other_strings(frame):
    layout = FixedLayout(wrench_message(0, np.zeros(6)), WRENCH_BLOCK)
    assert layout.read(serialize_message(wrench_message(5, np.ones(6), frame))) is None


def test_fixed_layouts_write_what_the_message_objects_serialize_to():
    point = PointStamped()
    point.header.frame_id = 'world'
    zmp = FixedLayout(point, {'point': ('point.x', 'point.y', 'point.z')})
    zmp.set_stamp_ns(3_000_000_007)
    zmp.blocks['point'][:] = [0.25, float('nan'), 0.0]
    point.header.stamp.sec, point.header.stamp.nanosec = 3, 7
    point.point.x, point.point.y, point.point.z = 0.25, float('nan'), 0.0
    assert zmp.data == cdr_bytes(point)
    corners = np.random.default_rng(5).normal(size=(6, 2))
    polygon = PolygonStamped()
    polygon.header.frame_id = 'world'
    polygon.polygon.points = [Point32() for _ in corners]
    layout = FixedLayout(polygon, {'points': tuple(f'polygon.points.{i}.{axis}'
                                                   for i in range(len(corners))
                                                   for axis in 'xyz')})
    layout.blocks['points'].reshape(-1, 3)[:, :2] = corners
    polygon.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in corners]
    assert layout.data == cdr_bytes(polygon)
    with pytest.raises(TypeError, match='only written'):
        layout.read(layout.data)


def test_the_plants_side_messages_written_in_place_are_the_message_objects_bytes():
    """On a pushed stand, every state's bytes written in place are those of the objects."""
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    plant.reset(make_motion('stand', FLOATING).start.q[7:])
    plant.schedule(Push(np.array([30.0, -20.0, 0.0]), 0.02, 0.05))
    side = FloatingStateBytes(len(FOOT_WRENCHES))
    rng = np.random.default_rng(7)
    for k in range(100):
        plant.step(rng.normal(0.0, 0.02, 10))
        stamp = 1_000_000_007 * k + 3
        q_base, v_base = plant.base_state()
        side.write(stamp, q_base, v_base, plant.imu(), plant.foot_wrenches)
        assert side.base_state == cdr_bytes(base_state_message(stamp, q_base, v_base))
        assert side.imu == cdr_bytes(imu_message(stamp, *plant.imu()))
        assert side.wrenches == [cdr_bytes(wrench_message(stamp, wrench))
                                 for wrench in plant.foot_wrenches]
    # And rclpy reads them back as the same numbers.
    odometry = deserialize_message(side.base_state, Odometry)
    assert odometry.pose.pose.orientation.w == q_base[6]
    assert odometry.twist.twist.angular.z == v_base[5]
    assert deserialize_message(side.wrenches[1], WrenchStamped).wrench.torque.y == \
        plant.foot_wrenches[1, 4]


def _state_bytes(stamp, plant):
    """Return the plant's four messages of one state as a subscriber takes them, by topic."""
    q_base, v_base = plant.base_state()
    return {BASE_STATE: serialize_message(base_state_message(stamp, q_base, v_base)),
            **{topic: serialize_message(wrench_message(stamp, wrench))
               for topic, wrench in zip(FOOT_WRENCHES, plant.foot_wrenches)},
            'joint_states': serialize_message(joint_state(NAMES, stamp, plant.q, plant.qd,
                                                          plant.command))}


def _objects(sent):
    return {BASE_STATE: deserialize_message(sent[BASE_STATE], Odometry),
            **{topic: deserialize_message(sent[topic], WrenchStamped)
               for topic in FOOT_WRENCHES}}


def test_the_bytes_path_gives_the_message_objects_of_answer_bit_for_bit():
    """On a closed-loop sway: commands, terms, ZMP and polygon of both paths are equal."""
    from sensor_msgs.msg import JointState
    motion = make_motion('sway', FLOATING)
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    plant.reset(motion.start.q[7:])
    by_bytes = WholeBodyStep(FLOATING, deserialize=deserialize_message)
    by_objects = WholeBodyStep(FLOATING)
    by_bytes.reference = by_objects.reference = motion.reference
    in_place = 0
    for k in range(STEPS):
        sent = _state_bytes(k * 1_000_000, plant)
        stamp, state = by_bytes.read_state(sent['joint_states'])
        side = {}
        for topic in SIDE_TOPICS:
            side_stamp, side[topic] = by_bytes.read_side(topic, sent[topic])
            assert side_stamp == stamp
            in_place += isinstance(side[topic], InPlace)
        report = by_bytes.command(state, side)
        by_bytes.complete()
        joints = deserialize_message(sent['joint_states'], JointState)
        expected = by_objects.answer(joints, _objects(sent))
        assert stamp == stamp_ns(joints)
        np.testing.assert_array_equal(report.tau, expected.report.tau)
        effort = deserialize_message(by_bytes.effort.data, Float64MultiArray)
        assert list(effort.data) == list(expected.effort.data)
        assert effort.layout == expected.effort.layout
        terms = deserialize_message(by_bytes.terms.data, Float64MultiArray)
        assert list(terms.data) == list(expected.terms.data)
        assert by_bytes.zmp.data == cdr_bytes(expected.zmp)
        assert by_bytes.polygon_data == cdr_bytes(expected.polygon)
        assert len(expected.polygon.polygon.points) >= 4     # both soles down
        plant.step(report.tau)
    assert in_place == 3 * STEPS        # the plant's layouts are read in place


def test_other_layouts_are_deserialized_and_bad_values_refused_alike():
    motion = make_motion('sway', FLOATING)
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    plant.reset(motion.start.q[7:])
    sent = _state_bytes(0, plant)
    # Another writer's joint order: deserialized and reordered, the same command.
    order = NAMES[::-1]
    shuffled = joint_state(order, 0, plant.q[::-1], plant.qd[::-1], plant.command[::-1])
    by_bytes = WholeBodyStep(FLOATING, deserialize=deserialize_message)
    by_objects = WholeBodyStep(FLOATING)
    by_bytes.reference = by_objects.reference = motion.reference
    _, state = by_bytes.read_state(serialize_message(shuffled))
    assert not isinstance(state, InPlace)
    side = {topic: by_bytes.read_side(topic, sent[topic])[1] for topic in SIDE_TOPICS}
    expected = by_objects.answer(shuffled, _objects(sent))
    np.testing.assert_array_equal(by_bytes.command(state, side).tau, expected.report.tau)
    # A non-finite pose in the plant's layout: the same refusal as the message's.
    q_base, v_base = plant.base_state()
    q_base = np.array(q_base)
    q_base[0] = np.nan
    bad = serialize_message(base_state_message(0, q_base, v_base))
    assert isinstance(by_bytes.read_side(BASE_STATE, bad)[1], InPlace)
    with pytest.raises(MessageError) as from_bytes:
        by_bytes.command(state, {**side, BASE_STATE: by_bytes.read_side(BASE_STATE, bad)[1]})
    with pytest.raises(MessageError) as from_objects:
        by_objects.answer(shuffled, {**_objects(sent),
                                     BASE_STATE: deserialize_message(bad, Odometry)})
    assert str(from_bytes.value) == str(from_objects.value) == \
        'base_state pose: contains NaN or Inf'
    with pytest.raises(MessageError, match='^not a JointState: '):
        by_bytes.read_state(b'\x00\x01\x00\x00garbage')
