"""
The planner's FollowJointTrajectory action with the real `ros2 action`, as a ROS user uses it.

The three nodes start with the real `ros2 run` from a colcon install space; `ros2 action
list -t` must show the action with its type, `ros2 action send_goal --feedback` (the README's
example) must print feedback and end with the goal succeeded, the knee at the goal, and Ctrl-C
in `send_goal` must cancel the goal: the planner holds.
"""

from __future__ import annotations

import signal
import subprocess
import time

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from biped_control.config import load_config
from biped_control.ros.interface import JOINT_STATES, ns_from_time
from helpers.ros2_processes import commands
from helpers.ros_harness import probe_node, wait_until

pytestmark = [pytest.mark.timeout(600), pytest.mark.slow]

ACTION = '/trajectory_planner/follow_joint_trajectory'
TYPE = 'control_msgs/action/FollowJointTrajectory'
KNEE = load_config().robot.joint_names.index('right_knee')
SWEEP = 1.0             # s, the planner's sweep_duration here: the goal comes after it
WAIT = 180.0            # s (wall): generous, the machine is shared
#: The README's example: the right knee to 1.0 rad in 1 s, within 0.01 rad.
GOAL = ('{trajectory: {joint_names: [right_knee], points: [{positions: [1.0], '
        'time_from_start: {sec: 1}}]}, goal_tolerance: [{name: right_knee, position: 0.01}]}')
#: A slow move back, to be canceled on the way.
SLOW = ('{trajectory: {joint_names: [right_knee], points: [{positions: [2.0], '
        'time_from_start: {sec: 30}}]}}')


def _ros2(env, *args: str) -> subprocess.CompletedProcess:
    """Run `ros2 ARGS...` to its end; return what it printed."""
    return subprocess.run(['ros2', *args], env=env, capture_output=True, text=True,
                          timeout=WAIT, stdin=subprocess.DEVNULL)


def test_ros2_action_lists_the_action_and_sends_a_goal_with_feedback(ros2_env, tmp_path):
    newest = [(0.0, 0.0)]               # (stamp [s], right knee [rad]) of the newest state
    with commands(tmp_path, ros2_env) as start, probe_node('action_cli_watch') as node:
        node.create_subscription(
            JointState, JOINT_STATES,
            lambda msg: newest.__setitem__(0, (ns_from_time(msg.header.stamp) / 1e9,
                                               msg.position[KNEE])),
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        start('ros2', 'run', 'biped_control', 'mujoco_plant')
        start('ros2', 'run', 'biped_control', 'computed_torque_controller')
        planner = start('ros2', 'run', 'biped_control', 'trajectory_planner', '--ros-args',
                        '-p', f'sweep_duration:={SWEEP}')
        planner.wait_for_log('published the sweep', timeout=WAIT)
        wait_until(lambda: newest[0][0] > SWEEP + 0.5, WAIT, 'the sweep over')

        listed = ''
        deadline = time.monotonic() + WAIT
        while ACTION not in listed and time.monotonic() < deadline:
            listed = _ros2(ros2_env, 'action', 'list', '-t').stdout
        assert f'{ACTION} [{TYPE}]' in listed.splitlines(), listed

        sent_at = newest[0][0]
        sent = _ros2(ros2_env, 'action', 'send_goal', '--feedback', ACTION, TYPE, GOAL)
        ended_at, knee = newest[0]

        slow = start('ros2', 'action', 'send_goal', '--feedback', ACTION, TYPE, SLOW)
        slow.wait_for_log('Feedback:', timeout=WAIT)
        slow.stop(signal.SIGINT)
        canceled = slow.log()
        assert 'Canceling goal...' in canceled, canceled[-3000:]
        planner.wait_for_log('Goal canceled: holding the current position.', timeout=WAIT)
    out = sent.stdout
    assert sent.returncode == 0, out + sent.stderr
    assert 'Goal accepted with ID' in out and 'Feedback:' in out, out[-3000:]
    assert 'error_code: 0' in out and 'Goal successfully reached!' in out, out[-3000:]
    assert out.rstrip().endswith('Goal finished with status: SUCCEEDED'), out[-3000:]
    assert ended_at >= sent_at + 1.0 and abs(knee - 1.0) < 0.01, (sent_at, ended_at, knee)
