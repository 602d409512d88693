"""
SerializedMessage: the bytes written in place must be what ROS itself sends.

Truths, for each per-step message of the pipeline: the bytes Fast DDS delivers for the same
message published as an object (a real publisher and a raw subscription in this process):
the same length and the same message once decoded by ROS's own deserializer (alignment
padding is left uninitialised on the wire, so only its bytes may differ; ours are zero);
and rosbags' strict reader, which refuses stray trailing bytes.
"""

import time

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from rclpy.context import Context
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from biped_control import load_config
from biped_control.ros.interface import effort_command, torque_terms_message
from biped_control.ros.serialized import SerializedLayout, SerializedMessage, cdr_bytes

NAMES = list(load_config().robot.joint_names)
RNG = np.random.default_rng(11)
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)


def _joint_state(fields, frame_id='torso'):
    msg = JointState()
    msg.header.frame_id = frame_id
    msg.name = NAMES
    for field in fields:
        setattr(msg, field, [0.0] * len(NAMES))
    return msg


def _wire_bytes(messages):
    """Publish each message object for real; return the raw bytes that arrive, in order."""
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('serialized_wire', context=context)
    received = []
    try:
        topics = {}
        for msg in messages:
            kind = type(msg)
            if kind not in topics:
                topic = f'wire_{kind.__name__.lower()}'
                subscription = node.create_subscription(
                    kind, topic, lambda data: received.append(data), QOS, raw=True)
                topics[kind] = (node.create_publisher(kind, topic, QOS), subscription)
        deadline = time.monotonic() + 10.0
        while any(p.get_subscription_count() == 0 for p, _ in topics.values()):
            assert time.monotonic() < deadline, 'the wire test did not match itself'
            time.sleep(0.01)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        for msg in messages:
            topics[type(msg)][0].publish(msg)
            count = len(received)
            while len(received) == count:
                assert time.monotonic() < deadline, 'a message did not arrive'
                executor.spin_once(timeout_sec=0.1)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return received


def _assert_as_sent(ours, messages):
    """Our bytes decode to `messages` and match what DDS delivers, padding aside."""
    wire = _wire_bytes(messages)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    for data, sent, msg in zip(ours, wire, messages):
        assert len(data) == len(sent)
        assert deserialize_message(data, type(msg)) == msg == deserialize_message(sent, type(msg))
        typestore.deserialize_cdr(data, f'{type(msg).__module__.split(".")[0]}/msg/'
                                        f'{type(msg).__name__}')


def _filled(fields, stamp_ns, values):
    msg = _joint_state(fields)
    msg.header.stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    for field in fields:
        setattr(msg, field, values[field].tolist())
    return msg


@pytest.mark.parametrize('fields', [('position', 'velocity'),
                                    ('position', 'velocity', 'effort')],
                         ids=['desired_joint_states', 'joint_states'])
def test_joint_state_bytes_are_what_ros_sends(fields):
    serialized = SerializedMessage(_joint_state(fields), fields, stamp='header.stamp')
    expected, ours = [], []
    for _ in range(20):
        values = {field: RNG.standard_normal(len(NAMES)) * 10.0 ** RNG.integers(-300, 300)
                  for field in fields}
        stamp_ns = int(RNG.integers(0, 2**31 * 10**9))
        for field in fields:
            serialized.arrays[field][:] = values[field]
        serialized.set_stamp_ns(stamp_ns)
        ours.append(serialized.data)
        expected.append(_filled(fields, stamp_ns, values))
    _assert_as_sent(ours, expected)


def test_multiarray_and_clock_bytes_are_what_ros_sends():
    terms = SerializedMessage(torque_terms_message(np.zeros((4, 10))), ('data',))
    effort = SerializedMessage(effort_command(np.zeros(10)), ('data',))
    clock = SerializedMessage(Clock(), stamp='clock')
    expected, ours = [], []
    for _ in range(10):
        values = RNG.standard_normal((4, 10))
        terms.arrays['data'].reshape(4, 10)[:] = values
        effort.arrays['data'][:] = values[3]
        stamp = Time(sec=int(RNG.integers(0, 2**31)), nanosec=int(RNG.integers(0, 10**9)))
        clock.set_stamp(stamp)
        ours += [terms.data, effort.data, clock.data]
        expected += [torque_terms_message(values), effort_command(values[3]),
                     Clock(clock=stamp)]
    _assert_as_sent(ours, expected)


def test_templates_start_at_zero_and_bad_templates_are_refused():
    template = _joint_state(('position',), frame_id='')
    serialized = SerializedMessage(template, ('position',), stamp='header.stamp')
    assert serialized.data == cdr_bytes(template)
    with pytest.raises(ValueError, match='velocity: the template array is empty'):
        SerializedMessage(template, ('velocity',))


def test_array_views_are_aligned_and_stamps_need_a_stamp_field():
    serialized = SerializedMessage(_joint_state(('position', 'velocity', 'effort')),
                                   ('position', 'velocity', 'effort'), stamp='header.stamp')
    assert all(view.flags.aligned and view.flags.writeable
               for view in serialized.arrays.values())
    effort = SerializedMessage(effort_command(np.zeros(10)), ('data',))
    with pytest.raises(TypeError, match='without a stamp field'):
        effort.set_stamp_ns(0)


def test_layout_reads_its_writers_bytes_and_recognises_no_other():
    """SerializedLayout: what a SerializedMessage wrote is read back; anything else is None."""
    fields = ('position', 'velocity', 'effort')
    layout = SerializedLayout(_joint_state(fields), fields, stamp='header.stamp')
    writer = SerializedMessage(_joint_state(fields), fields, stamp='header.stamp')
    values = {field: RNG.standard_normal(len(NAMES)) for field in fields}
    for field, array in values.items():
        writer.arrays[field][:] = array
    writer.set_stamp_ns(12_345_678_901)
    stamp, arrays = layout.read(writer.data)
    assert stamp == 12_345_678_901
    for field in fields:
        np.testing.assert_array_equal(arrays[field], values[field])
    # Another frame_id, another name of the same length, another length: not this layout.
    other_frame = SerializedMessage(_joint_state(fields, frame_id='torsa'), fields,
                                    stamp='header.stamp')
    renamed = _joint_state(fields)
    renamed.name = NAMES[:-1] + [NAMES[-1][:-1] + 'X']
    shorter = _joint_state(fields)
    shorter.name = NAMES[:-1]
    for field in fields:
        setattr(shorter, field, [0.0] * (len(NAMES) - 1))
    for data in (other_frame.data, cdr_bytes(renamed), cdr_bytes(shorter), b''):
        assert layout.read(data) is None
