"""
Live frames: the plant's `/tf` and `/tf_static` while it runs, as robot_state_publisher's.

The plant runs as a real process over Fast DDS (lone: no controller, so the legs swing under
gravity and every state differs); the test process listens with rclpy. Truths: Pinocchio's
forward kinematics (`data.oMf`, each frame's placement in the root) of the state with the same
stamp as the plant published it on `joint_states` (and, on the floating base, `base_state`),
and the DH forward kinematics `Robot.fk` of the toes, a formulation apart from the model the
frames come from; the link names of the URDF on `robot_description` (`build_urdf`), which is
what RViz's RobotModel looks the frames up by. `/tf_static` is read by a subscriber created
after the run started (transient-local). Two robots in namespaces with frame prefixes share
the one global `/tf` without a frame of one in the tree of the other.
"""

from __future__ import annotations

import dataclasses
import threading
import xml.etree.ElementTree as ET
from collections import defaultdict

import numpy as np
import pinocchio as pin
import pytest
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage

from biped_control import load_config
from biped_control.model import build_model
from biped_control.robot import Robot
from biped_control.ros.floating.messages import base_state_arrays
from biped_control.ros.messages import ns_from_time
from biped_control.urdf import build_urdf
from helpers.ros_harness import probe_node, processes, wait_until

pytestmark = pytest.mark.timeout(120)

PLANT = 'biped_sim.plant_node'
CONFIG = load_config()
TOLERANCE = 1e-9
STATES = 200            # states with their /tf that a run collects
WAIT = 60.0             # s (wall), generous: the machine is shared
#: Readers deep enough that nothing is dropped while the test process is busy.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def description(base: str):
    """Return the package's robot description on `base`."""
    return dataclasses.replace(CONFIG.robot, base=base)


def urdf_links(base: str) -> set[str]:
    """Return the link names of the URDF of `base` (what RViz's RobotModel looks up)."""
    return {link.get('name') for link in ET.fromstring(build_urdf(description(base))).iter('link')}


def plant_args(base: str, *rules: str) -> list[str]:
    """
    Return a lone plant's command line: no wait for a controller, until stopped.

    At a quarter of real time, so that the probe's one thread keeps up with every message
    even when the machine is loaded.
    """
    args = ['--ros-args', '--params-file', 'config/biped.yaml', '-p', f'base:={base}',
            '-p', 'controller_wait:=0.0', '-p', 'real_time_factor:=0.25']
    for rule in rules:
        args += ['-p', rule]
    return args


class Listener:
    """Everything the probe hears on /tf, and the states of the robots in `namespaces`."""

    def __init__(self, node, namespaces: tuple[str, ...] = ('',)) -> None:
        self._lock = threading.Lock()
        #: /tf messages as they came.
        self.tf: list[TFMessage] = []
        #: namespace -> stamp [ns] -> joint positions (10,), and the base pose (7,).
        self.states: dict[str, dict[int, np.ndarray]] = {ns: {} for ns in namespaces}
        self.bases: dict[str, dict[int, np.ndarray]] = {ns: {} for ns in namespaces}
        node.create_subscription(TFMessage, '/tf', self._on_tf, STREAM_QOS)
        for ns in namespaces:
            node.create_subscription(JointState, f'{ns}/joint_states',
                                     lambda msg, ns=ns: self._on_state(ns, msg), STATE_QOS)
            node.create_subscription(Odometry, f'{ns}/base_state',
                                     lambda msg, ns=ns: self._on_base(ns, msg), STATE_QOS)

    def _on_tf(self, msg: TFMessage) -> None:
        with self._lock:
            self.tf.append(msg)

    def _on_state(self, ns: str, msg: JointState) -> None:
        with self._lock:
            self.states[ns][ns_from_time(msg.header.stamp)] = np.array(msg.position)

    def _on_base(self, ns: str, msg: Odometry) -> None:
        stamp, pose, _ = base_state_arrays(msg)
        with self._lock:
            self.bases[ns][stamp] = pose

    def tf_count(self, prefix: str = '') -> int:
        """Return how many /tf messages came with frames of `prefix`."""
        with self._lock:
            return sum(msg.transforms[0].child_frame_id.startswith(prefix) for msg in self.tf)

    def snapshot(self) -> tuple[list[TFMessage], dict, dict]:
        """Return copies of what came: /tf messages, states and base poses."""
        with self._lock:
            return (list(self.tf), {ns: dict(s) for ns, s in self.states.items()},
                    {ns: dict(b) for ns, b in self.bases.items()})


def late_static(node, count: int = 1) -> list[TFMessage]:
    """Subscribe to /tf_static now (transient-local) and return the `count` messages latched."""
    got: list[TFMessage] = []
    node.create_subscription(TFMessage, '/tf_static', got.append, LATCHED_QOS)
    wait_until(lambda: len(got) >= count, 20.0, f'{count} latched /tf_static message(s)')
    return got


def stamp_of(msg: TFMessage) -> int:
    """Return the one stamp [ns] of every transform of `msg` (fail if they differ)."""
    stamps = {ns_from_time(t.header.stamp) for t in msg.transforms}
    assert len(stamps) == 1, f'a TFMessage with several stamps: {sorted(stamps)}'
    return stamps.pop()


def matrix(transform) -> np.ndarray:
    """Return the 4x4 matrix of a geometry_msgs/Transform."""
    r, t = transform.rotation, transform.translation
    out = np.eye(4)
    out[:3, :3] = pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix()
    out[:3, 3] = [t.x, t.y, t.z]
    return out


def edges(messages: list[TFMessage], prefix: str) -> dict[str, tuple[str, np.ndarray]]:
    """Return child -> (parent, transform) of `messages`, names without `prefix` (checked)."""
    out = {}
    for msg in messages:
        for t in msg.transforms:
            for name in (t.header.frame_id, t.child_frame_id):
                assert name.startswith(prefix), f'{name!r} lacks the prefix {prefix!r}'
            out[t.child_frame_id[len(prefix):]] = (t.header.frame_id[len(prefix):],
                                                   matrix(t.transform))
    return out


def poses(tree: dict[str, tuple[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Compose the tree: every frame's pose in its root (the one frame with no parent)."""
    out: dict[str, np.ndarray] = {}

    def pose(frame: str) -> np.ndarray:
        if frame not in out:
            parent, transform = tree.get(frame, (None, np.eye(4)))
            out[frame] = transform if parent is None else pose(parent) @ transform
        return out[frame]
    for frame in tree:
        pose(frame)
    return out


def check_frames(base: str, tf: list[TFMessage], static: TFMessage, states: dict[int, np.ndarray],
                 bases: dict[int, np.ndarray], prefix: str = '') -> int:
    """
    Check every state's /tf against Pinocchio and Robot.fk; return how many states it checked.

    One TFMessage per state for the joints (and, floating, one more for world -> torso), all
    with the state's stamp; from the first /tf on, every state has its frames.
    """
    floating = base == 'floating'
    by_stamp: dict[int, list[TFMessage]] = defaultdict(list)
    for msg in tf:
        by_stamp[stamp_of(msg)].append(msg)
    # The probe's readers match the plant's writers one at a time: /tf may have matched before
    # joint_states did, so its first messages can be of states this probe never heard.
    heard = min(states) if not floating else max(min(states), min(bases))
    by_stamp = {stamp: msgs for stamp, msgs in by_stamp.items() if stamp >= heard}
    assert set(by_stamp) <= set(states), 'a /tf stamp that is no state of this robot'
    first, last = min(by_stamp), max(by_stamp)
    missing = [s for s in states if first <= s <= last and s not in by_stamp]
    assert not missing, f'states without /tf: {missing[:5]}'
    model = build_model(description(base))
    data = model.createData()
    robot = Robot(CONFIG.robot)
    root = 'world' if floating else 'torso'
    fixed = edges([static], prefix)
    assert all(ns_from_time(t.header.stamp) == 0 for t in static.transforms)
    # The newest stamp may lack its second message (floating) when the probe took its copy.
    for stamp, messages in sorted(by_stamp.items())[:-1]:
        assert len(messages) == (2 if floating else 1), f'{len(messages)} TFMessages at {stamp}'
        q = states[stamp]
        q_pin = np.concatenate([bases[stamp], q]) if floating else q
        pin.framesForwardKinematics(model, data, q_pin)
        composed = poses(edges(messages, prefix) | fixed)
        assert set(composed) == urdf_links(base) | ({root} if floating else set())
        for frame, pose in composed.items():
            expected = (np.eye(4) if frame == root else
                        data.oMf[model.getFrameId(frame)].homogeneous)
            np.testing.assert_allclose(pose, expected, rtol=0, atol=TOLERANCE,
                                       err_msg=f'{frame} at {stamp} ns')
        for leg in ('right', 'left'):
            toe = np.linalg.inv(composed['torso']) @ composed[f'{leg}_toe']
            np.testing.assert_allclose(toe, robot.fk(q[robot.leg_slice(leg)], leg=leg),
                                       rtol=0, atol=TOLERANCE)
    return len(by_stamp) - 1


def collect(listener: Listener, messages: int = STATES, prefixes: tuple[str, ...] = ('',)
            ) -> None:
    """Wait until `messages` /tf messages of each robot (by frame prefix) came."""
    wait_until(lambda: all(listener.tf_count(prefix) >= messages for prefix in prefixes), WAIT,
               f'{messages} /tf messages of each of {prefixes}')


@pytest.mark.parametrize('base', ['fixed', 'floating'])
def test_live_tf_is_the_forward_kinematics_of_each_state(base, tmp_path):
    with probe_node('tf_listener') as node, processes(tmp_path) as start:
        listener = Listener(node)
        start(PLANT, *plant_args(base))
        collect(listener, STATES * (2 if base == 'floating' else 1))
        static = late_static(node)
        tf, states, bases = listener.snapshot()
    assert len(static) == 1
    assert check_frames(base, tf, static[0], states[''], bases['']) >= STATES


@pytest.mark.parametrize('base', ['fixed', 'floating'])
def test_frame_prefix_goes_before_every_frame_id(base, tmp_path):
    with probe_node('tf_listener') as node, processes(tmp_path) as start:
        listener = Listener(node)
        start(PLANT, *plant_args(base, 'frame_prefix:=r1/'))
        collect(listener)
        static = late_static(node)
        tf, states, bases = listener.snapshot()
    names = {name for msg in tf + static for t in msg.transforms
             for name in (t.header.frame_id, t.child_frame_id)}
    expected = urdf_links(base) | ({'world'} if base == 'floating' else set())
    assert names == {f'r1/{name}' for name in expected}
    check_frames(base, tf, static[0], states[''], bases[''], prefix='r1/')


def test_two_namespaced_robots_with_prefixes_do_not_collide(tmp_path):
    robots = {'/r1': 'timeout_damping:=0.05', '/r2': 'timeout_damping:=2.0'}   # two motions
    with probe_node('tf_listener') as node, processes(tmp_path) as start:
        listener = Listener(node, tuple(robots))
        for ns, damping in robots.items():
            start(PLANT, *plant_args('fixed', f'frame_prefix:={ns[1:]}/', damping),
                  '-r', f'__ns:={ns}')
        collect(listener, prefixes=tuple(f'{ns[1:]}/' for ns in robots))
        static = late_static(node, count=2)
        tf, states, bases = listener.snapshot()
    parents: dict[str, set[str]] = defaultdict(set)
    for msg in tf + static:
        for t in msg.transforms:
            parents[t.child_frame_id].add(t.header.frame_id)
    assert all(len(p) == 1 for p in parents.values()), 'a frame with two parents'
    for ns in robots:
        prefix = f'{ns[1:]}/'
        own = [msg for msg in tf if msg.transforms[0].child_frame_id.startswith(prefix)]
        own_static = [msg for msg in static if msg.transforms[0].child_frame_id.startswith(prefix)]
        assert len(own_static) == 1
        assert check_frames('fixed', own, own_static[0], states[ns], bases[ns], prefix) >= 100
    common = max(set(states['/r1']) & set(states['/r2']))
    assert not np.allclose(states['/r1'][common], states['/r2'][common]), 'the same motion twice'
