"""
A goal moves the robot however the nodes were started: the README's example with real tools.

The three nodes start one by one with the real `ros2 run` from a colcon install space, with
no parameter file, and the goal goes out with the real `ros2 topic pub`. The truth is the
plant's own `joint_states`: the right knee must be at the goal `move_duration` + 1 s of sim
time after the goal was sent. A planner that timed its plan by the wall clock (the old one,
without ``use_sim_time``) plans a move decades ahead and the knee never moves. The same goal
must move the knee in a set started by the real `ros2 launch` or by `biped_launch`, and a
JointTrajectory sent with `ros2 topic pub` must be followed point by point.
"""

from __future__ import annotations

import re
import threading

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from biped_control.config import load_config
from biped_control.ros.interface import JOINT_STATES, ns_from_time
from helpers.ros2_processes import commands
from helpers.ros_harness import probe_node, wait_until

pytestmark = [pytest.mark.timeout(240), pytest.mark.slow]

CONFIG = load_config()
KNEE = CONFIG.robot.joint_names.index('right_knee')
MOVE = CONFIG.planner.move_duration
SWEEP_END = CONFIG.planner.sweep_start_time + CONFIG.planner.sweep_duration
GOAL = 1.0              # rad, the README's example
TOLERANCE = 1e-3        # rad
WAIT = 120.0            # s (wall), generous: the machine is shared and lockstep runs at its pace


class KneeWatch:
    """The plant's states as the probe sees them: the newest stamp, knee angles by stamp."""

    def __init__(self, node):
        self.lock = threading.Lock()
        self.stamp_ns = None
        self.knee = {}
        node.create_subscription(JointState, JOINT_STATES, self._on_state,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))

    def _on_state(self, msg):
        with self.lock:
            self.stamp_ns = ns_from_time(msg.header.stamp)
            self.knee[self.stamp_ns] = msg.position[KNEE]

    def now(self):
        with self.lock:
            return None if self.stamp_ns is None else self.stamp_ns / 1e9

    def knee_after(self, seconds):
        """Return (stamp [s], knee [rad]) of the first state at or after `seconds`, or None."""
        with self.lock:
            later = [s for s in self.knee if s >= seconds * 1e9]
            if not later:
                return None
            first = min(later)
            return first / 1e9, self.knee[first]


#: The ways to start the set: three `ros2 run` without a params file, or one launcher.
STARTERS = {
    'ros2 run': [['ros2', 'run', 'biped_control', 'mujoco_plant'],
                 ['ros2', 'run', 'biped_control', 'computed_torque_controller'],
                 ['ros2', 'run', 'biped_control', 'trajectory_planner']],
    'ros2 launch': [['ros2', 'launch', 'biped_control', 'biped.launch.py']],
    'biped_launch': [['ros2', 'run', 'biped_control', 'biped_launch']],
}


def _start_the_set(start, watch, starter='ros2 run', plant_args=()):
    """
    Start the set one of the STARTERS' ways; wait until the sweep is over.

    Returns the process whose output holds the planner's log.
    """
    started = [start(*argv, *(plant_args if 'mujoco_plant' in argv else ()))
               for argv in STARTERS[starter]]
    planner = started[-1]
    planner.wait_for_log('published the sweep', timeout=60.0)
    # Goals during the sweep may be refused (the move from mid-sweep can leave the limits);
    # after it every joint rests on its upper limit.
    wait_until(lambda: (watch.now() or 0.0) > SWEEP_END + 0.5, WAIT,
               f'the plant past the sweep (t > {SWEEP_END + 0.5} s)')
    return planner


def _goal_moves_the_knee(start, watch, planner):
    """Send the README's goal with ros2 topic pub; check the knee T + 1 s of sim time later."""
    sent_after = watch.now()
    pub = start('ros2', 'topic', 'pub', '--once', '/joint_goal',
                'sensor_msgs/msg/JointState', '{name: [right_knee], position: [1.0]}')
    assert pub.proc.wait(60.0) == 0, pub.log()
    sent_before = watch.now()
    planner.wait_for_log('accepted joint_goal: right_knee 1.0000 rad', timeout=10.0)
    due = sent_before + MOVE + 1.0
    wait_until(lambda: watch.knee_after(due) is not None, WAIT, f'a state at t >= {due:.3f} s')
    stamp, knee = watch.knee_after(due)
    assert abs(knee - GOAL) < TOLERANCE, (
        f'right_knee {knee:.4f} rad at t = {stamp:.3f} s, the goal {GOAL} rad was sent at '
        f't = {sent_after:.3f}..{sent_before:.3f} s; planner:\n{planner.log()}')


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_a_goal_from_ros2_topic_pub_moves_the_knee(ros2_env, tmp_path, mode):
    """ros2 run x3 (no params file), ros2 topic pub: the knee at 1.0 rad by T + 1 s of sim time."""
    plant_args = [] if mode == 'lockstep' else ['--ros-args', '-p', 'mode:=realtime']
    with commands(tmp_path, ros2_env) as start, probe_node('knee_watch') as node:
        watch = KneeWatch(node)
        _goal_moves_the_knee(start, watch, _start_the_set(start, watch, plant_args=plant_args))


@pytest.mark.parametrize('starter', ['ros2 launch', 'biped_launch'])
def test_a_goal_moves_the_knee_under_either_launcher(ros2_env, tmp_path, starter):
    """The same goal moves the knee in a set started by the real ros2 launch or biped_launch."""
    with commands(tmp_path, ros2_env) as start, probe_node('knee_watch') as node:
        watch = KneeWatch(node)
        _goal_moves_the_knee(start, watch, _start_the_set(start, watch, starter))


def test_a_joint_trajectory_from_ros2_topic_pub_is_followed(ros2_env, tmp_path):
    """A JointTrajectory sent with the real ros2 topic pub: the knee at each of its points."""
    points = [(1.0, 1.5), (2.0, 1.0)]           # (time_from_start [s], right_knee [rad])
    message = ('{joint_names: [right_knee], points: ['
               + ', '.join(f'{{positions: [{q}], time_from_start: {{sec: {int(t)}}}}}'
                           for t, q in points) + ']}')
    with commands(tmp_path, ros2_env) as start, probe_node('knee_watch') as node:
        watch = KneeWatch(node)
        planner = _start_the_set(start, watch)
        pub = start('ros2', 'topic', 'pub', '--once', '/joint_trajectory',
                    'trajectory_msgs/msg/JointTrajectory', message)
        assert pub.proc.wait(60.0) == 0, pub.log()
        log = planner.wait_for_log('accepted joint_trajectory: right_knee: 2 points',
                                   timeout=10.0)
        begin = float(re.search(r'joint_trajectory: .* from t = ([0-9.]+) s', log).group(1))
        # Positions only: the motion stops at each point, so the knee rests there.
        for offset, goal in [*points, (points[-1][0] + 1.0, points[-1][1])]:
            due = begin + offset
            wait_until(lambda: watch.knee_after(due) is not None, WAIT,
                       f'a state at t >= {due:.3f} s')
            stamp, knee = watch.knee_after(due)
            assert abs(knee - goal) < TOLERANCE, (
                f'right_knee {knee:.4f} rad at t = {stamp:.3f} s, {goal} rad due at '
                f'{due:.3f} s; planner:\n{planner.log()}')
