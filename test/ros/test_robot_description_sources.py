"""
The URDF as robot_state_publisher shares it: its text as a parameter, or from its topic.

Truths, over DDS in lockstep with real processes: with ``robot_description_topic`` every node
(planner, controller, plant, recorder) waits for the URDF, saying so, until a foreign
publisher with robot_state_publisher's QoS (std_msgs/String, reliable, transient local,
depth 1) publishes Panda's full URDF, fingers and all; the run is then Panda's (its seven
arm joints on `joint_states`, the fingers held by ``robot_hold``), tracked within 1 mrad, the
plant leaves the topic to its writer (one writer, one text), and `biped_report` of the bag
reads the robot from that full URDF; `biped_view` with the same parameters waits too, and
then serves Panda's page (its joints, and its meshes: their ``package://`` files found
through ``AMENT_PREFIX_PATH``, as a ROS install finds them). With the URDF's text as the
``robot_description`` parameter (a parameter file, as a launch file hands
robot_state_publisher its xacro output) the run is UR5's. Two sources of the URDF at once, or
a text that is no URDF, end a node in one line, exit 2.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import urllib.request

import pytest
import yaml
from std_msgs.msg import String

from biped_control.any_robot import load_urdf
from biped_control.bag.analysis import read_run
from biped_control.ros.interface import ROBOT_DESCRIPTION_QOS
from helpers import REPO
from helpers.browser import page_data
from helpers.example_robots import EXAMPLES, robots_dir
from helpers.node_args import refusal
from helpers.ros_harness import probe_node, processes, wait_until

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]

LAUNCH = 'biped_control.cli.launch'
END_TIME = 1.5              # s (sim)
SWEEP = 2.0                 # s: within the arms' velocity limits
TRACKED = 1e-3              # rad: the exact model tracks within 1 mrad
UR5, PANDA = EXAMPLES[0], EXAMPLES[1]
WAITING = 'robot_description_topic: waiting for the URDF on /robot_description'


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def _launch(start, bag, *args: str):
    return start(LAUNCH, '--duration', f'{END_TIME}', '--record', str(bag),
                 f'sweep_duration:={SWEEP}', *args)


def _assert_tracked(bag, robot) -> None:
    run = read_run(bag)
    assert run.state.names == robot.joint_names
    assert run.state.t[-1] == pytest.approx(END_TIME, abs=1e-9)
    worst = max(peak for _, _, peak, _ in run.joint_errors())
    assert worst < TRACKED, f'tracking error {worst} rad'


def test_every_node_waits_for_the_urdf_on_robot_description_and_runs_that_robot(tmp_path):
    text = PANDA.path.read_text()
    robot = load_urdf(PANDA.path, hold=PANDA.hold)
    bag = tmp_path / 'bag'
    with processes(tmp_path) as start, probe_node('robot_state_publisher_stand_in') as probe:
        launch = _launch(start, bag, 'robot_description_topic:=robot_description',
                         "robot_hold:=panda_finger_joint*")
        # Nothing runs before the URDF comes: every node (and the recorder) says it waits.
        wait_until(lambda: launch.log().count(WAITING) >= 4, 90.0,
                   'the four nodes to wait for the URDF')
        publisher = probe.create_publisher(String, 'robot_description', ROBOT_DESCRIPTION_QOS)
        publisher.publish(String(data=text))
        assert launch.proc.wait(180.0) == 0, launch.log()[-4000:]
    log = launch.log()
    assert f'end_time reached at t = {END_TIME:.3f} s' in log, log[-4000:]
    assert log.count(f'the URDF from /robot_description ({len(text)} characters)') == 4, log
    assert 'not publishing /robot_description: the URDF came from it' in log
    _assert_tracked(bag, robot)
    out = tmp_path / 'report'
    done = subprocess.run([sys.executable, '-m', 'biped_sim.cli.report', str(bag), '-o',
                           str(out)], cwd=REPO, stdin=subprocess.DEVNULL, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert [j['name'] for j in summary['robot']['joints']] == list(robot.joint_names)


def test_the_live_view_waits_for_the_urdf_on_robot_description_and_draws_that_robot(tmp_path):
    robot = load_urdf(PANDA.path, hold=PANDA.hold)
    port = _free_port()
    # The wheel's prefix holds share/example-robot-data: package://example-robot-data/...
    prefix = str(robots_dir().parents[2])
    env = {**os.environ, 'AMENT_PREFIX_PATH': os.pathsep.join(
        filter(None, [prefix, os.environ.get('AMENT_PREFIX_PATH')]))}
    with processes(tmp_path) as start, probe_node('robot_state_publisher_stand_in') as probe:
        view = start('biped_control.cli.view', '--port', str(port), '--ros-args',
                     '-p', 'robot_description_topic:=robot_description',
                     '-p', 'robot_hold:=panda_finger_joint*', env=env)
        wait_until(lambda: WAITING in view.log(), 60.0, 'the view to wait for the URDF')
        assert 'live view on' not in view.log()
        publisher = probe.create_publisher(String, 'robot_description', ROBOT_DESCRIPTION_QOS)
        publisher.publish(String(data=PANDA.path.read_text()))
        wait_until(lambda: 'live view on' in view.log(), 60.0, 'the view to serve')
        with urllib.request.urlopen(f'http://127.0.0.1:{port}/', timeout=10) as reply:
            (tmp_path / 'live.html').write_bytes(reply.read())
    data = page_data(tmp_path / 'live.html')
    assert data['joints'] == list(robot.joint_names) and data['live']
    assert len(data['scene']['meshes']) == len(robot.meshes) > 0
    assert len(data['poses'][0]) == 7 * len(robot.joints)


def test_the_urdf_as_the_robot_description_parameter_runs_that_robot(tmp_path):
    robot = load_urdf(UR5.path)
    params = tmp_path / 'ur5.yaml'
    params.write_text(yaml.safe_dump(
        {'/**': {'ros__parameters': {'robot_description': UR5.path.read_text()}}}))
    bag = tmp_path / 'bag'
    with processes(tmp_path) as start:
        launch = _launch(start, bag, f'params_file:={params}')
        assert launch.proc.wait(180.0) == 0, launch.log()[-4000:]
    log = launch.log()
    assert f'end_time reached at t = {END_TIME:.3f} s' in log, log[-4000:]
    assert 'joints shoulder_pan_joint, shoulder_lift_joint' in log, log[-4000:]
    _assert_tracked(bag, robot)


def test_a_urdf_given_twice_is_refused_in_one_line():
    line = refusal('biped_sim.plant_node', robot_description_file=str(UR5.path),
                   robot_description='<robot name="ur5"/>')
    assert 'a URDF is given both as a file (robot_description_file) and as text' in line, line
    line = refusal('biped_control.ros.controller_node', robot_description_file=str(UR5.path),
                   robot_description_topic='robot_description')
    assert ("robot_description_topic: 'robot_description' and robot_description_file "
            '(from ') in line, line


def test_a_robot_description_that_is_no_urdf_is_refused_in_one_line():
    line = refusal('biped_control.ros.planner_node', robot_description='<robot name="x"><link>')
    assert 'robot_description: the URDF text: not a URDF: the XML does not parse' in line, line
