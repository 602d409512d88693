"""
The plant's live frames through the real ROS 2 tools, as the README's RViz recipe uses them.

The plant runs with the real `ros2 run` from a colcon install space; the real `ros2 topic list
-t` must show `/tf` and `/tf_static` with tf2_msgs' type, and `ros2 topic echo --once` must
print a TFMessage of the running plant on `/tf` (every moving joint's parent and child link,
one stamp) and, started after the plant, the fixed joints' on `/tf_static` (transient-local,
as RViz gets them when it starts late). The truth for the frame names is the robot's model
(:class:`biped_control.robot_frames.RobotFrames`, the URDF's links).
"""

from __future__ import annotations

import subprocess

import pytest
import yaml

from biped_control import load_robot
from biped_control.robot_frames import RobotFrames
from helpers.ros2_processes import commands
from helpers.ros_harness import wait_until

pytestmark = [pytest.mark.timeout(300), pytest.mark.slow]

CLI_TIMEOUT = 60.0      # s (wall), per command


def ros2(env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    """Run one `ros2` command to its end; return what it printed."""
    return subprocess.run(['ros2', *args], env=env, capture_output=True, text=True,
                          timeout=CLI_TIMEOUT, stdin=subprocess.DEVNULL)


def echoed_once(env: dict[str, str], topic: str) -> dict:
    """Return the message that ``ros2 topic echo TOPIC --once`` prints, as YAML."""
    done = ros2(env, 'topic', 'echo', topic, '--once')
    assert done.returncode == 0, done.stdout + done.stderr
    return yaml.safe_load(done.stdout.split('\n---')[0])


def pairs(message: dict) -> tuple[tuple[str, str], ...]:
    """Return the (parent, child) frames of an echoed TFMessage."""
    return tuple((t['header']['frame_id'], t['child_frame_id']) for t in message['transforms'])


def test_ros2_topic_echo_prints_the_running_plants_frames(ros2_env, tmp_path):
    frames = RobotFrames(load_robot().model)
    with commands(tmp_path, ros2_env) as start:
        plant = start('ros2', 'run', 'biped_control', 'mujoco_plant', '--ros-args',
                      '-p', 'controller_wait:=0.0')
        plant.wait_for_log('passive dynamics', timeout=CLI_TIMEOUT)

        def listed() -> bool:
            shown = ros2(ros2_env, 'topic', 'list', '-t').stdout.splitlines()
            return {'/tf [tf2_msgs/msg/TFMessage]',
                    '/tf_static [tf2_msgs/msg/TFMessage]'} <= set(shown)
        wait_until(listed, CLI_TIMEOUT, '/tf and /tf_static in ros2 topic list -t')
        tf = echoed_once(ros2_env, '/tf')
        static = echoed_once(ros2_env, '/tf_static')
        assert plant.proc.poll() is None, plant.log()
    assert pairs(tf) == frames.moving
    stamps = {(t['header']['stamp']['sec'], t['header']['stamp']['nanosec'])
              for t in tf['transforms']}
    assert len(stamps) == 1 and stamps != {(0, 0)}, stamps    # one state's, while it runs
    assert pairs(static) == frames.fixed
