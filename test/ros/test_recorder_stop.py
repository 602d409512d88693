"""
The recorder under `ros2 launch`: a parameter file with only `/**`, and SIGINT twice.

A valid ROS parameter file needs no node section: with one that has only `/**`, the recorder
writes its bag, the robot of that file in it (it refused the file, "mujoco_plant: section
missing", and ``ros2 launch ... params_file:=my.yaml record:=true`` ran without a bag).
Without a terminal, `ros2 launch` sends SIGINT to its children on top of the one the process
group gets; the recorder takes the second as the same request and finishes closing its bag
(`metadata.yaml`), where it used to end at once. Checked on the recorder alone and under the
real `ros2 launch`.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.duration import Duration
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from biped_control.config import load_config, with_changes
from biped_control.ros import interface as ri
from biped_control.urdf import build_urdf
from helpers.ros2_processes import commands
from helpers.ros_harness import probe_node, processes, wait_until

pytestmark = pytest.mark.timeout(240)

RECORDER = 'biped_control.cli.bag_recorder'
ROBOT = load_config().robot
START_TIMEOUT = 90.0    # s (wall)
REPEAT = 0.005          # s (wall) between SIGINTs


def _shared_only(tmp_path: Path) -> Path:
    """Write a valid ROS parameter file with a `/**` section only (a thicker link)."""
    path = tmp_path / 'shared_only.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': {'link_radius': 0.012}}}))
    return path


def _messages(bag: Path) -> dict[str, list[bytes]]:
    """Every message of `bag` by topic, read with rosbags (which needs metadata.yaml)."""
    out: dict[str, list[bytes]] = {}
    with Reader(bag) as reader:
        for connection, _, data in reader.messages():
            out.setdefault(connection.topic, []).append(bytes(data))
    return out


def _publish_states(node, recorder, count: int) -> None:
    """Publish `count` joint states, 1 ms apart, once both sides matched; wait for the acks."""
    publisher = node.create_publisher(JointState, ri.JOINT_STATES, ri.LOOP_PUB_QOS)
    wait_until(lambda: publisher.get_subscription_count() >= 1, 20, 'the recorder to match')
    recorder.wait_for_log('/joint_states: publisher matched')
    for k in range(count):
        publisher.publish(ri.joint_state(ROBOT.joint_names, k * 1_000_000, np.zeros(10),
                                         np.zeros(10), np.zeros(10)))
    assert publisher.wait_for_all_acked(Duration(seconds=15)), 'states not acknowledged'
    node.destroy_publisher(publisher)


def test_a_params_file_with_only_the_shared_section_gives_a_bag_with_its_robot(tmp_path):
    bag = tmp_path / 'bag'
    with processes(tmp_path) as start, probe_node('shared_only_probe') as node:
        recorder = start(RECORDER, '-o', str(bag), 'joint_states', '--ros-args',
                         '--params-file', str(_shared_only(tmp_path)))
        recorder.wait_for_log('recording 1 topics to')
        _publish_states(node, recorder, 20)
        assert recorder.stop(signal.SIGINT) == 0, recorder.log()
    messages = _messages(bag)
    assert len(messages['/joint_states']) == 20
    [urdf] = messages['/robot_description']
    assert deserialize_message(urdf, String).data == build_urdf(
        with_changes(ROBOT, link_radius=0.012))


def test_sigint_after_sigint_still_leaves_a_closed_bag(tmp_path):
    """
    SIGINT every 5 ms until the recorder ends: it finishes closing its bag all the same.

    (The exit status is not checked: a SIGINT after the bag was closed and the signals were
    given back may end the process's last step differently.)
    """
    bag = tmp_path / 'bag'
    with processes(tmp_path) as start, probe_node('repeated_sigint_probe') as node:
        recorder = start(RECORDER, '-o', str(bag), 'joint_states', '--no-robot')
        recorder.wait_for_log('recording 1 topics to')
        _publish_states(node, recorder, 200)
        deadline = time.monotonic() + 15.0
        while recorder.proc.poll() is None and time.monotonic() < deadline:
            recorder.proc.send_signal(signal.SIGINT)
            time.sleep(REPEAT)
        recorder.stop()
    assert (bag / 'metadata.yaml').is_file(), recorder.log()
    assert len(_messages(bag)['/joint_states']) == 200, recorder.log()


@pytest.mark.slow
def test_ros2_launch_records_with_a_shared_only_params_file_and_ends(ros2_env, tmp_path):
    """params_file:=(only /**) record:=true end_time:=0.5: the run's bag, from t = 0."""
    bag = tmp_path / 'bag'
    with commands(tmp_path, ros2_env) as start:
        launch = start('ros2', 'launch', 'biped_control', 'biped.launch.py', 'record:=true',
                       f'bag:={bag}', f'params_file:={_shared_only(tmp_path)}',
                       'end_time:=0.5')
        code = launch.proc.wait(START_TIMEOUT + 30.0)
        output = launch.log()
    assert code == 0, output[-4000:]
    states = [deserialize_message(data, JointState)
              for data in _messages(bag)['/joint_states']]
    assert [ri.ns_from_time(s.header.stamp) for s in states] == [
        k * 1_000_000 for k in range(501)]


@pytest.mark.slow
def test_ros2_launch_interrupted_without_a_terminal_leaves_a_closed_bag(ros2_env, tmp_path):
    """SIGINT to the launch's process group: every child gets it twice; the bag is closed."""
    bag = tmp_path / 'bag'
    with commands(tmp_path, ros2_env) as start:
        launch = start('ros2', 'launch', 'biped_control', 'biped.launch.py', 'record:=true',
                       f'bag:={bag}')
        launch.wait_for_log('real-time factor', timeout=START_TIMEOUT)   # well into the run
        os.killpg(launch.proc.pid, signal.SIGINT)
        code = launch.proc.wait(30.0)
        output = launch.log()
    assert code == 0, output[-4000:]
    assert (bag / 'metadata.yaml').is_file(), output[-4000:]
    assert len(_messages(bag)['/joint_states']) > 100
