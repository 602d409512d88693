"""
The robot in the bag: /tf, /tf_static and /robot_description, and `biped_urdf`.

Truths: the toe pose composed from the recorded /tf and /tf_static (read back with rosbags,
an independent CDR reader) equals the numpy DH forward kinematics `Robot.fk` (a formulation
apart from the Pinocchio model the frames come from) for random states within the limits,
published with the joints in a shuffled order; each joint's transform equals Pinocchio's
own forward kinematics (`data.liMi`); the /tf stamps are the joint states' stamps; the
recorded URDF is `build_urdf` of the recorder's parameter file, which `biped_urdf` writes.
"""

from __future__ import annotations

import signal
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from helpers.ros_harness import probe_node, processes, wait_until
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState

from biped_control import load_robot
from biped_control.robot_frames import RobotFrames
from biped_control.config import load_config
from biped_control.ros import interface as ri
from biped_control.urdf import build_urdf

pytestmark = pytest.mark.timeout(60)

MODULE = 'biped_control.cli.bag_recorder'
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                 reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def random_states(robot, n: int, seed: int = 3) -> np.ndarray:
    """Return n joint vectors (n, 10) drawn uniformly within the joint limits."""
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.lower_limits, robot.upper_limits, size=(n, 10))


def matrix(transform) -> np.ndarray:
    """Return the 4x4 matrix of a geometry_msgs/Transform."""
    r = transform.rotation
    t = np.eye(4)
    t[:3, :3] = pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix()
    t[:3, 3] = [transform.translation.x, transform.translation.y, transform.translation.z]
    return t


def toe_pose(edges: dict[str, tuple[str, np.ndarray]], leg: str) -> np.ndarray:
    """Compose child->parent transforms from the leg's toe up to the torso."""
    pose, frame = np.eye(4), f'{leg}_toe'
    while frame != 'torso':
        parent, transform = edges[frame]
        pose, frame = transform @ pose, parent
    return pose


def test_joint_transforms_are_pinocchios_forward_kinematics():
    robot = load_robot()
    frames = RobotFrames(robot.model)
    data = robot.model.createData()
    for q in random_states(robot, 20):
        values = frames.joint_values(q[None])[0]
        pin.forwardKinematics(robot.model, data, q)
        for j, value in enumerate(values, start=1):
            expected = data.liMi[j]
            np.testing.assert_allclose(value[:3], expected.translation, atol=1e-15)
            rotation = pin.Quaternion(value[6], *value[3:6]).toRotationMatrix()
            np.testing.assert_allclose(rotation, expected.rotation, atol=1e-15)


def test_tf_in_the_bag_is_the_models_forward_kinematics(tmp_path):
    robot = load_robot()
    names = list(robot.joint_names)
    order = np.random.default_rng(7).permutation(10)   # published in a shuffled order
    q = random_states(robot, 50)
    bag = tmp_path / 'bag'
    with probe_node('tf_probe') as node, processes(tmp_path) as start:
        recorder = start(MODULE, '-o', str(bag), 'joint_states')
        recorder.wait_for_log('recording 1 topics to')
        states = node.create_publisher(JointState, ri.JOINT_STATES, QOS)
        wait_until(lambda: states.get_subscription_count() >= 1, 10.0, 'the recorder')
        recorder.wait_for_log('publisher matched')
        for k, qk in enumerate(q):
            msg = ri.joint_state([names[i] for i in order], 1_000_000 * (k + 1), qk[order],
                                 np.zeros(10), np.zeros(10))
            states.publish(msg)
        assert states.wait_for_all_acked(Duration(seconds=15.0))
        assert recorder.stop(signal.SIGINT) == 0, recorder.log()

    read: dict[str, list] = {'/tf': [], '/tf_static': [], '/robot_description': []}
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            if connection.topic in read:
                read[connection.topic].append(
                    TYPESTORE.deserialize_cdr(raw, connection.msgtype))
    tf, static, urdf = read.values()
    assert len(tf) == len(q) and len(static) == 1
    assert [u.data for u in urdf] == [build_urdf(load_config().robot)]
    fixed = {t.child_frame_id: (t.header.frame_id, matrix(t.transform))
             for t in static[0].transforms}
    for k, (msg, qk) in enumerate(zip(tf, q)):
        assert {t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
                for t in msg.transforms} == {1_000_000 * (k + 1)}
        edges = {t.child_frame_id: (t.header.frame_id, matrix(t.transform))
                 for t in msg.transforms} | fixed
        for leg in ('right', 'left'):
            expected = robot.fk(qk[robot.leg_slice(leg)], leg=leg, frame='torso')
            np.testing.assert_allclose(toe_pose(edges, leg), expected, atol=1e-12)


def test_biped_urdf_writes_the_urdf_of_a_parameter_file(tmp_path):
    out = tmp_path / 'biped.urdf'
    done = subprocess.run([sys.executable, '-m', 'biped_control.cli.urdf', '-o', str(out),
                           '--params-file', 'config/biped.yaml'],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert out.read_text() == build_urdf(load_config('config/biped.yaml').robot)
    bad = subprocess.run([sys.executable, '-m', 'biped_control.cli.urdf', '--params-file',
                          str(tmp_path / 'missing.yaml')], capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode == 2
    assert len(bad.stderr.strip().splitlines()) == 1 and 'missing.yaml' in bad.stderr
