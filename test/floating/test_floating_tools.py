"""
The ROS tools on the floating base: /tf of a floating bag, the nodes' --help, torque_terms.

The bag is recorded once per module by the real pipeline (`biped_launch -p base:=floating -p
motion:=sway --record`: planner, whole-body controller, MuJoCo plant and recorder as processes
over Fast DDS, in the test run's own domain). Truths: the sole poses composed from the
recorded /tf and /tf_static (read back with rosbags, an independent CDR reader) equal
Pinocchio's frame placements of the recorded state (`base_state` + `joint_states`) in the model
Pinocchio builds from the recorded URDF with its own parser; the recorded torque_terms' total
row is the effort_commands sent and its gravity row Pinocchio's generalized gravity of the
state answered; the topics each node's --help lists for a base are those the ROS graph shows
the running node publishing and subscribing.
"""

from __future__ import annotations

import dataclasses
import re
import signal
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from rclpy.node import NodeNameNonExistentError
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from biped_control.config import load_config
from biped_control.ros.messages import MessageError, torque_terms_array
from biped_control.params.usage import node_usage
from biped_control.params.node_set import NODES
from biped_control.contracts.topics import FLOATING_TERM_NAMES
from biped_control.urdf import build_urdf
from helpers.floating_runs import floating_description, record_floating_run
from helpers.ros_harness import probe_node, processes

DURATION = 0.3            # s of sim time recorded: the sway's hold
GRAPH_TIMEOUT = 60.0      # s (wall) for the launched nodes' topics to show in the graph
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
LEGS = ('right', 'left')

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope='module')
def floating_bag(tmp_path_factory) -> Path:
    """Record the real floating pipeline for DURATION s of sim time (fails if it breaks)."""
    return record_floating_run(tmp_path_factory.mktemp('floating_tools'), DURATION,
                               ['motion:=sway'])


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
    assert urdf.data == build_urdf(floating_description())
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


def test_torque_terms_of_a_floating_bag_read_as_five_rows(recorded):
    model = pin.buildModelFromXML(build_urdf(floating_description()), pin.JointModelFreeFlyer())
    data = model.createData()
    names = list(load_config().robot.joint_names)
    columns = [model.joints[model.getJointId(name)].idx_v for name in names]
    limit = load_config().robot.joint_effort_limit
    bases = {_stamp(m.header): m for m in recorded['base_state']}
    states = sorted(recorded['joint_states'], key=lambda m: _stamp(m.header))
    terms, efforts = recorded['torque_terms'], recorded['effort_commands']
    assert len(terms) == len(efforts) == len(states)
    for joints, wire, effort in zip(states, terms, efforts):
        msg = Float64MultiArray(data=wire.data.tolist(), layout=_rclpy_layout(wire.layout))
        array = torque_terms_array(msg)
        assert array.shape == (len(FLOATING_TERM_NAMES), len(names))
        rows = dict(zip(FLOATING_TERM_NAMES, array))
        np.testing.assert_array_equal(rows['total'], effort.data)
        q = _state(model, bases[_stamp(joints.header)], joints)
        gravity = pin.computeGeneralizedGravity(model, data, q)[columns]
        np.testing.assert_allclose(rows['gravity'], gravity, atol=1e-9)
        split = sum(rows[name] for name in FLOATING_TERM_NAMES[:4])
        free = np.abs(rows['total']) < limit
        np.testing.assert_allclose(split[free], rows['total'][free], atol=1e-9)


def _rclpy_layout(layout):
    """Return rosbags' MultiArrayLayout as std_msgs' (the reader's objects are not rclpy's)."""
    return MultiArrayLayout(dim=[MultiArrayDimension(label=d.label, size=d.size,
                                                     stride=d.stride) for d in layout.dim],
                            data_offset=layout.data_offset)


def _terms(rows: int, cols: int, values: int | None = None) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='term', size=rows, stride=rows * cols),
                      MultiArrayDimension(label='joint', size=cols, stride=cols)]
    msg.data = [float(i) for i in range(rows * cols if values is None else values)]
    return msg


def test_torque_terms_array_takes_four_or_five_rows_and_refuses_other_shapes():
    for rows in (4, 5):
        np.testing.assert_array_equal(torque_terms_array(_terms(rows, 10)),
                                      np.arange(rows * 10.0).reshape(rows, 10))
    for bad in (_terms(3, 10), _terms(6, 10), _terms(5, 10, values=40)):
        with pytest.raises(MessageError):
            torque_terms_array(bad)
    flat = Float64MultiArray(data=[0.0] * 50)
    flat.layout.dim = [MultiArrayDimension(label='term', size=50, stride=50)]
    with pytest.raises(MessageError):
        torque_terms_array(flat)


_TOPIC_LINE = re.compile(r'^    (publishes|subscribes)\s+(\S+)\s+(\S+)$')


def help_topics(kind: str) -> dict[str, set[tuple[str, str, str]]]:
    """Return base -> {(publishes | subscribes, topic, type)} the --help of `kind` lists."""
    out: dict[str, set[tuple[str, str, str]]] = {}
    base = None
    for line in node_usage(kind).splitlines():
        heading = re.match(r'^  (fixed|floating) base \(', line)
        if heading:
            base = heading.group(1)
            out[base] = set()
        elif (found := _TOPIC_LINE.match(line)) and base is not None:
            out[base].add(found.groups())
    return out


def _graph(node, kind: str, known: set[str]) -> set[tuple[str, str, str]]:
    """Return what the graph shows node `kind` publishing and subscribing, of `known`."""
    out = set()
    for verb, query in (('publishes', node.get_publisher_names_and_types_by_node),
                        ('subscribes', node.get_subscriber_names_and_types_by_node)):
        try:
            found = query(kind, '/')
        except NodeNameNonExistentError:   # not in the graph yet
            return set()
        # /clock is subscribed by rclpy's time source (use_sim_time), which --help says.
        # Relative names in the root namespace lose their slash; /tf and /tf_static keep it.
        found = [(name if name in known else name.lstrip('/'), types) for name, types in found]
        out |= {(verb, name, types[0]) for name, types in found
                if name in known and (verb, name) != ('subscribes', 'clock')}
    return out


@pytest.mark.parametrize('base', ['fixed', 'floating'])
def test_help_lists_the_topics_the_running_nodes_use(base, tmp_path):
    listed = {spec.executable: help_topics(spec.executable) for spec in NODES}
    assert all(set(topics) == {'fixed', 'floating'} for topics in listed.values()), listed
    known = {topic for topics in listed.values() for entries in topics.values()
             for _, topic, _ in entries}
    args = ['--duration', '60', '-p', f'base:={base}']
    args += ['-p', 'motion:=sway'] if base == 'floating' else []
    with probe_node('help_probe') as node, processes(tmp_path) as start:
        launch = start('biped_control.cli.launch', *args)
        deadline = time.monotonic() + GRAPH_TIMEOUT
        while True:
            seen = {kind: _graph(node, kind, known) for kind in listed}
            if all(seen[kind] == listed[kind][base] for kind in listed):
                break
            if time.monotonic() > deadline or launch.proc.poll() is not None:
                said = {kind: sorted(topics[base]) for kind, topics in listed.items()}
                shown = {kind: sorted(topics) for kind, topics in seen.items()}
                pytest.fail(f'on the {base} base, --help lists {said}, the graph shows '
                            f'{shown}; launch output:\n{launch.log()[-4000:]}')
            time.sleep(0.2)
        # The topics can all be in the graph while a node is still starting: stop a running set.
        launch.wait_for_log('controller matched', GRAPH_TIMEOUT)
        assert launch.stop(signal.SIGINT, grace=10.0) == 0, launch.log()[-4000:]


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
