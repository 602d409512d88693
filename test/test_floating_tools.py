"""
The ROS tools on the floating base: /tf of a floating bag.

The bag is recorded once per module by the real pipeline (`biped_launch -p base:=floating -p
motion:=sway --record`: planner, whole-body controller, MuJoCo plant and recorder as processes
over Fast DDS, in the test run's own domain). Truths: the sole poses composed from the
recorded /tf and /tf_static (read back with rosbags, an independent CDR reader) equal
Pinocchio's frame placements of the recorded state (`base_state` + `joint_states`) in the model
Pinocchio builds from the recorded URDF with its own parser.
"""

from __future__ import annotations

import dataclasses
import signal
import subprocess
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from biped_control.config import load_config
from biped_control.urdf import build_urdf
from ros_harness import NodeProcess

DURATION = 0.3            # s of sim time recorded: the sway's hold
LAUNCH_TIMEOUT = 120.0    # s (wall)
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
LEGS = ('right', 'left')

pytestmark = pytest.mark.timeout(300)


def _floating():
    return dataclasses.replace(load_config().robot, base='floating')


@pytest.fixture(scope='module')
def floating_bag(tmp_path_factory) -> Path:
    """Record the real floating pipeline for DURATION s of sim time (fails if it breaks)."""
    root = tmp_path_factory.mktemp('floating_tools')
    bag = root / 'bag'
    launch = NodeProcess('biped_control.cli.launch',
                         ['--duration', str(DURATION), '--record', str(bag), '-p',
                          'base:=floating', '-p', 'motion:=sway'], root / 'launch.log')
    try:
        launch.proc.wait(LAUNCH_TIMEOUT)
    except subprocess.TimeoutExpired:
        launch.stop(signal.SIGINT, grace=15.0)
        pytest.fail(f'the floating pipeline did not finish within {LAUNCH_TIMEOUT:g} s; its '
                    f'output:\n{launch.log()[-6000:]}')
    code = launch.stop()
    if code != 0 or not (bag / 'metadata.yaml').is_file():
        pytest.fail(f'biped_launch --record of the floating base failed (exit code {code}); '
                    f'its output:\n{launch.log()[-6000:]}')
    return bag


@pytest.fixture(scope='module')
def recorded(floating_bag) -> dict[str, list]:
    """Topic (without the leading slash) -> its messages in log order, read with rosbags."""
    out: dict[str, list] = {}
    with Reader(floating_bag) as reader:
        for connection, _, raw in reader.messages():
            out.setdefault(connection.topic.lstrip('/'), []).append(
                TYPESTORE.deserialize_cdr(raw, connection.msgtype))
    return out


def _stamp(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _matrix(transform) -> np.ndarray:
    """Return the 4x4 matrix of a geometry_msgs/Transform."""
    r, p = transform.rotation, transform.translation
    out = np.eye(4)
    out[:3, :3] = pin.Quaternion(r.w, r.x, r.y, r.z).normalized().toRotationMatrix()
    out[:3, 3] = [p.x, p.y, p.z]
    return out


def _in_world(edges: dict[str, tuple[str, np.ndarray]], frame: str) -> np.ndarray:
    """Compose the child -> parent transforms from `frame` up to `world`."""
    pose = np.eye(4)
    while frame != 'world':
        parent, transform = edges[frame]
        pose, frame = transform @ pose, parent
    return pose


def _state(model: pin.Model, base, joints) -> np.ndarray:
    """Return Pinocchio's q of a recorded base_state and joint_states (joints by name)."""
    pose = base.pose.pose
    q = pin.neutral(model)
    q[:7] = [pose.position.x, pose.position.y, pose.position.z, pose.orientation.x,
             pose.orientation.y, pose.orientation.z, pose.orientation.w]
    for name, value in zip(joints.name, joints.position):
        q[model.joints[model.getJointId(name)].idx_q] = value
    return q


def test_tf_of_a_floating_bag_places_the_soles_where_pinocchio_does(recorded):
    (urdf,) = recorded['robot_description']
    assert urdf.data == build_urdf(_floating())
    model = pin.buildModelFromXML(urdf.data, pin.JointModelFreeFlyer())
    data = model.createData()
    (static,) = recorded['tf_static']
    fixed = {t.child_frame_id: (t.header.frame_id, _matrix(t.transform))
             for t in static.transforms}
    assert {f'{leg}_{part}' for leg in LEGS for part in ('toe', 'foot', 'sole')} <= set(fixed)
    by_stamp: dict[int, dict] = {}
    for msg in recorded['tf']:
        (stamp,) = {_stamp(t.header) for t in msg.transforms}
        by_stamp.setdefault(stamp, {}).update(
            {t.child_frame_id: (t.header.frame_id, _matrix(t.transform))
             for t in msg.transforms})
    bases = {_stamp(m.header): m for m in recorded['base_state']}
    states = recorded['joint_states']
    assert len(states) >= int(DURATION * 1000) and set(by_stamp) == set(bases) == {
        _stamp(m.header) for m in states}
    assert by_stamp[_stamp(states[0].header)]['torso'][0] == 'world'
    for joints in states:
        stamp = _stamp(joints.header)
        q = _state(model, bases[stamp], joints)
        pin.framesForwardKinematics(model, data, q)
        edges = by_stamp[stamp] | fixed
        for leg in LEGS:
            for frame in (f'{leg}_sole', f'{leg}_foot', f'{leg}_toe'):
                expected = data.oMf[model.getFrameId(frame)].homogeneous
                np.testing.assert_allclose(_in_world(edges, frame), expected, atol=1e-9,
                                           err_msg=f'{frame} at {stamp} ns')


def test_the_recorder_takes_the_robot_rules_aimed_at_it():
    from biped_control.cli.bag_recorder import recorded_robot
    from biped_control.config import ConfigError
    installed = load_config().robot
    robot = recorded_robot(['bag_recorder', '--ros-args', '-p', 'base:=floating', '-p',
                            'mujoco_plant:link_radius:=0.01', '-p', 'bag_recorder:gravity:=9.5',
                            '-p', 'flush_period:=0.5'])
    assert robot == dataclasses.replace(installed, base='floating', gravity=9.5)
    assert recorded_robot(['bag_recorder', '-p', 'base:=floating']) == installed
    with pytest.raises(ConfigError, match='base'):
        recorded_robot(['bag_recorder', '--ros-args', '-p', 'base:=flying'])
