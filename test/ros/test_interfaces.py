"""
tf2_msgs and control_msgs, generated into the venv by tools/build_interfaces.sh, act as ROS's own.

PyPI has no wheel of either, so `make venv` generates them from interfaces/. Their definitions
are the wire format: a field renamed or retyped is a different type to every other ROS node
(the type hash differs and DDS does not match the endpoints), so the hashes are checked
against those of the Jazzy packages. Each package is then used between two processes over
Fast DDS: a TFMessage on /tf, and a FollowJointTrajectory goal sent to a minimal action server.
The helper processes get a bare environment (nothing sourced, no LD_LIBRARY_PATH, no
AMENT_PREFIX_PATH), as from a user's fresh shell that runs only the venv's python.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys
from typing import Any

from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance
from rclpy.action import ActionClient
from tf2_msgs.msg import TFMessage
from trajectory_msgs.msg import JointTrajectoryPoint

from helpers import REPO
from helpers.ros2_processes import commands
from helpers.ros_harness import on_executor, probe_node, wait_until

HELPERS = REPO / 'test' / 'helpers'
# The Jazzy packages' type hashes (RIHS01). TFMessage's is the one Jazzy systems announce for
# /tf; FollowJointTrajectory's is what rosidl generates from control_msgs' definitions, whose
# fields are the same from 3.0 to 6.2 (5.x is the Jazzy line). The action's hash covers its
# goal, result and feedback; FeedbackMessage is the type of its feedback topic.
TF_MESSAGE_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
FOLLOW_JOINT_TRAJECTORY_HASH = (
    'RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6')
FEEDBACK_MESSAGE_HASH = 'RIHS01_80398fcb9674a79081a9906e2ccf0c804dd7cb15e22e362e606ee87186beab71'
# What a user's shell has, and the DDS isolation of this test run; nothing of a ROS setup.
BARE_ENV_KEYS = ('PATH', 'HOME', 'PYTHONPATH', 'ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                 'RMW_IMPLEMENTATION')
START_TIMEOUT = 30.0  # s, a helper process up and matched


def _bare_env() -> dict[str, str]:
    """Return the environment of a shell that has sourced nothing, with this run's DDS."""
    return {key: os.environ[key] for key in BARE_ENV_KEYS if key in os.environ}


def _type_hash(package: str, kind: str, name: str) -> str:
    """Return the hash rosidl generated for `package/kind/name` (its installed description)."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in (*prefixes, sys.prefix):
        path = Path(prefix, 'share', package, kind, f'{name}.json')
        if path.is_file():
            hashes = json.loads(path.read_text())['type_hashes']
            return next(h['hash_string'] for h in hashes
                        if h['type_name'] == f'{package}/{kind}/{name}')
    raise AssertionError(f'no type description of {package}/{kind}/{name} installed')


def test_both_packages_import_with_the_venv_python_alone():
    script = ('from tf2_msgs.msg import TFMessage\n'
              'from control_msgs.action import FollowJointTrajectory\n'
              'print(TFMessage.__name__, FollowJointTrajectory.__name__)\n')
    result = subprocess.run([sys.executable, '-c', script], cwd='/', env=_bare_env(),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ['TFMessage', 'FollowJointTrajectory']


def test_type_hashes_are_those_of_jazzy():
    assert _type_hash('tf2_msgs', 'msg', 'TFMessage') == TF_MESSAGE_HASH
    assert _type_hash('control_msgs', 'action', 'FollowJointTrajectory') == (
        FOLLOW_JOINT_TRAJECTORY_HASH)


def test_tf_message_reaches_another_process(tmp_path):
    received: list[TFMessage] = []
    with probe_node('tf_listener') as node, commands(tmp_path, _bare_env()) as start:
        node.create_subscription(TFMessage, '/tf', received.append, 10)
        publisher = start(sys.executable, '-u', str(HELPERS / 'tf_publisher.py'),
                          'world', 'pelvis', '0.1', '0.2', '0.3')
        wait_until(lambda: bool(received) or publisher.proc.poll() is not None,
                   START_TIMEOUT, 'a TFMessage on /tf')
        assert received, publisher.log()
        # A writer's node name comes on ros_discovery_info, apart from the writer itself:
        # until it has come, the graph names the writer's node '_NODE_NAME_UNKNOWN_'.
        wait_until(lambda: all(e.node_name != '_NODE_NAME_UNKNOWN_'
                               for e in node.get_publishers_info_by_topic('/tf')),
                   START_TIMEOUT, "the /tf writer's node name")
        endpoints = node.get_publishers_info_by_topic('/tf')
    transform = received[0].transforms[0]
    assert (transform.header.frame_id, transform.child_frame_id) == ('world', 'pelvis')
    t = transform.transform.translation
    assert (t.x, t.y, t.z) == (0.1, 0.2, 0.3)
    assert transform.header.stamp.sec > 0
    assert [(e.node_name, str(e.topic_type_hash)) for e in endpoints] == [
        ('tf_publisher', TF_MESSAGE_HASH)]


def _goal() -> FollowJointTrajectory.Goal:
    """Return a goal: a two-joint, two-point trajectory with a path tolerance."""
    goal = FollowJointTrajectory.Goal()
    goal.trajectory.joint_names = ['left_hip', 'left_knee']
    goal.trajectory.points = [
        JointTrajectoryPoint(positions=[0.0, 0.0], time_from_start=Duration(sec=0)),
        JointTrajectoryPoint(positions=[0.2, -0.4], time_from_start=Duration(sec=1))]
    goal.path_tolerance = [JointTolerance(name='left_knee', position=0.05)]
    return goal


def _wait_for(future: Any, what: str) -> Any:
    """Wait for an rclpy future that the probe node's executor completes; return its result."""
    wait_until(future.done, START_TIMEOUT, what)
    return future.result()


def test_follow_joint_trajectory_goal_gets_its_result_from_another_process(tmp_path):
    action = 'biped/follow_joint_trajectory'
    feedback: list[FollowJointTrajectory.Feedback] = []
    with probe_node('trajectory_client') as node, commands(tmp_path, _bare_env()) as start:
        client = ActionClient(node, FollowJointTrajectory, action)
        server = start(sys.executable, '-u', str(HELPERS / 'trajectory_action_server.py'),
                       action)
        wait_until(lambda: client.server_is_ready() or server.proc.poll() is not None,
                   START_TIMEOUT, f'the action server of {action}')
        assert client.server_is_ready(), server.log()
        handle = _wait_for(on_executor(node, lambda: client.send_goal_async(
            _goal(), lambda msg: feedback.append(msg.feedback))), 'the goal to be answered')
        assert handle.accepted
        response = _wait_for(on_executor(node, handle.get_result_async), 'the result')
        # Feedback and result travel on different channels: either may come first.
        wait_until(lambda: bool(feedback), START_TIMEOUT, 'the feedback')
        endpoints = node.get_publishers_info_by_topic(f'/{action}/_action/feedback')
        client.destroy()
    assert response.result.error_code == FollowJointTrajectory.Result.SUCCESSFUL
    assert response.result.error_string == 'left_hip,left_knee: 2 points'
    assert [list(f.desired.positions) for f in feedback] == [[0.2, -0.4]]
    assert [(e.node_name, str(e.topic_type_hash)) for e in endpoints] == [
        ('trajectory_action_server', FEEDBACK_MESSAGE_HASH)]
