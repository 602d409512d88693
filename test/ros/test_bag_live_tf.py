"""
The recorder beside the plant's live /tf: one writer of the frames in a bag, never two.

Two recorders listen to one running plant: one records the states (its /tf is derived from
them, as before the plant published /tf), the other also names ``/tf`` and ``/tf_static``,
which it then records from the plant instead of deriving them. Truths: each bag has one /tf
and one /tf_static connection, never two messages of a frame for one stamp, and its frames
equal `Robot.fk` (the DH formulation) of the recorded state of the same stamp to 1e-9, read
back with rosbags (an independent CDR reader); the derived /tf has one message for every
recorded state; the named one is what the plant sent (its writers' QoS).
"""

from __future__ import annotations

import signal
from collections import Counter

import numpy as np
import pinocchio as pin
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from biped_control import load_robot
from helpers.ros_harness import processes

pytestmark = pytest.mark.timeout(120)

RECORDER = 'biped_control.cli.bag_recorder'
PLANT = 'biped_sim.plant_node'
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TOLERANCE = 1e-9
END_TIME = 1.0      # s of sim time: 1000 states at real time


def read(bag) -> tuple[dict[str, int], dict[str, list], dict[str, list]]:
    """Return the bag's connections per topic, its messages per topic and their QoS."""
    connections: Counter = Counter()
    messages: dict[str, list] = {}
    qos: dict[str, list] = {}
    with Reader(bag) as reader:
        for connection in reader.connections:
            connections[connection.topic] += 1
            qos[connection.topic] = connection.ext.offered_qos_profiles
        for connection, _, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                TYPESTORE.deserialize_cdr(raw, connection.msgtype))
    return dict(connections), messages, qos


def stamp_ns(stamp) -> int:
    """Return the integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def matrix(transform) -> np.ndarray:
    """Return the 4x4 matrix of a geometry_msgs/Transform."""
    r, t = transform.rotation, transform.translation
    out = np.eye(4)
    out[:3, :3] = pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix()
    out[:3, 3] = [t.x, t.y, t.z]
    return out


def check_bag_frames(messages: dict[str, list]) -> set[int]:
    """Check each /tf of the bag against Robot.fk of its state; return the /tf stamps."""
    robot = load_robot()
    states = {stamp_ns(m.header.stamp): np.array(m.position) for m in messages['/joint_states']}
    (static,) = messages['/tf_static']
    fixed = {t.child_frame_id: (t.header.frame_id, matrix(t.transform)) for t in static.transforms}
    frames_per_stamp = Counter()
    for msg in messages['/tf']:
        (stamp,) = {stamp_ns(t.header.stamp) for t in msg.transforms}
        frames_per_stamp.update((stamp, t.child_frame_id) for t in msg.transforms)
        edges = {t.child_frame_id: (t.header.frame_id, matrix(t.transform))
                 for t in msg.transforms} | fixed
        q = states[stamp]
        for leg in ('right', 'left'):
            pose, frame = np.eye(4), f'{leg}_toe'
            while frame != 'torso':
                parent, transform = edges[frame]
                pose, frame = transform @ pose, parent
            np.testing.assert_allclose(pose, robot.fk(q[robot.leg_slice(leg)], leg=leg),
                                       rtol=0, atol=TOLERANCE)
    doubled = [key for key, count in frames_per_stamp.items() if count > 1]
    assert not doubled, f'frames written twice for one stamp: {doubled[:3]}'
    return {stamp for stamp, _ in frames_per_stamp}


def test_a_bag_has_one_writer_of_the_frames_derived_or_named(tmp_path):
    derived_bag, named_bag = tmp_path / 'derived', tmp_path / 'named'
    with processes(tmp_path) as start:
        derived = start(RECORDER, '-o', str(derived_bag), 'joint_states')
        named = start(RECORDER, '-o', str(named_bag), 'joint_states', '/tf', '/tf_static')
        derived.wait_for_log('recording 1 topics to')
        named.wait_for_log('waiting for topic /tf_static')
        plant = start(PLANT, '--ros-args', '--params-file', 'config/biped.yaml',
                      '-p', 'controller_wait:=2.0', '-p', f'end_time:={END_TIME}')
        named.wait_for_log('recording 3 topics to')
        plant.wait_for_log('end_time reached', timeout=60.0)
        assert named.stop(signal.SIGINT) == 0, named.log()
        assert derived.stop(signal.SIGINT) == 0, derived.log()
    assert 'never appeared' not in named.log()
    for bag in (derived_bag, named_bag):
        connections, messages, _ = read(bag)
        assert connections['/tf'] == 1 and connections['/tf_static'] == 1, (bag, connections)
        assert len(messages['/tf_static']) == 1
        stamps = check_bag_frames(messages)
        states = {stamp_ns(m.header.stamp) for m in messages['/joint_states']}
        assert len(states) == round(END_TIME / 0.001) + 1
        if bag == derived_bag:
            assert stamps == states
        else:
            assert stamps <= states and len(stamps) >= 100
    _, _, qos = read(named_bag)     # as the graph shows the plant's writers (depth unknown)
    assert [(p.reliability.name, p.durability.name) for p in qos['/tf'] + qos['/tf_static']] == [
        ('RELIABLE', 'VOLATILE'), ('RELIABLE', 'TRANSIENT_LOCAL')]
