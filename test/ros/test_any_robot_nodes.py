"""
The nodes run any robot from its URDF over DDS: `biped_launch --robot FILE.urdf`, lockstep.

Truths: on example-robot-data's UR5, Panda (fingers held), Solo12 (base fixed) and Talos's
legs, the planner, the controller and the plant started by `biped_launch --robot` run the
robot of the file (their ``joint_names`` are its moving joints), the recorded bag reads back
with the independent `rosbags` reader with that robot's joint names on `joint_states` and
its URDF on `/robot_description`, the run ends at `end_time`, and the states track the plan
within 1 mrad (the controller's model is the plant's, exactly). On UR5 and Panda a
`joint_trajectory` in that robot's joint names (all of them, in reverse order) replaces the
sweep mid-run and is tracked to its last point, and `biped_report` of their bags is the
robot's report (its name, joints, effort limits, its motion.html; nothing of the paper's
biped); Panda's `--video` replays its run, the robot drawn from its model's links. The
``robot`` launch argument
(``biped_launch --robot``) sets the file on every node and the recorder. A URDF the pipeline
cannot drive, a `joint_names` that is not the file's or a `start_posture` outside the ranges
ends a node in one line, exit 2.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import imageio.v2 as imageio
import numpy as np
import pytest
from PIL import Image
from rclpy.qos import QoSProfile
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from biped_control.any_robot import load_urdf
from biped_control.any_robot.motions import home_posture
from biped_control.bag.analysis import read_run
from biped_control.contracts.topics import JOINT_TRAJECTORY, TERM_NAMES
from biped_control.params.node_set import (
    NODES, node_ros_arguments, parse_launch_arguments, recorder_arguments)
from helpers import REPO
from helpers.example_robots import EXAMPLES, ExampleRobot
from helpers.node_args import refusal
from helpers.ros2_processes import commands
from helpers.ros_harness import probe_node, processes, wait_until
from helpers.view_pixels import hue_mask, hue_pixels
from biped_sim.any_robot_render import MESH_RGBA
from biped_sim.render import STILL_FILE, STILL_SIZE, VIDEO_FILE, VIDEO_SIZE

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]

LAUNCH = 'biped_control.cli.launch'
END_TIME = 2.0              # s (sim)
SWEEP = 2.0                 # s: within UR5's velocity limits (3.15 rad/s)
TRACKED = 1e-3              # rad: the exact model tracks within 1 mrad
#: The robots whose sweep a joint_trajectory replaces mid-run.
WITH_TRAJECTORY = ('ur5', 'panda')
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TRAJECTORY_START = 0.5     # s (sim): when the joint_trajectory replaces the sweep
VIDEO_FPS = 10.0            # frames a second of the robot's video (fewer frames to render)
ROBOT_PIXELS = 500          # at least this many of the robot's colours in each frame


def selection(example: ExampleRobot) -> list[str]:
    """Return the launch arguments that select the example's moving joints."""
    args = []
    if example.joints:
        args.append(f"robot_joints:={','.join(example.joints)}")
    if example.hold:
        args.append(f"robot_hold:={','.join(example.hold)}")
    return args


def trajectory_goal(example: ExampleRobot) -> tuple[tuple[str, ...], np.ndarray]:
    """Return the robot's joint names, reversed, and a goal a tenth of each range from home."""
    robot = load_urdf(example.path, joints=example.joints, hold=example.hold)
    span = np.array([joint.upper - joint.lower for joint in robot.joints])
    goal = home_posture(robot) - 0.05 * span
    return robot.joint_names[::-1], goal[::-1]


def send_trajectory(launch, names: tuple[str, ...], goal: np.ndarray) -> None:
    """
    Publish one joint_trajectory to `goal`, from TRAJECTORY_START for 1 s, once the run began.

    Its start is a stamp (sim time), not "now": in lockstep the loop runs faster than the
    wall clock, so a plan stamped "now" reached the controller 60 ms of sim time after the
    planner's now (on a loaded machine), and the controller then jumped onto a plan that had
    begun without it (a saturated shoulder on UR5). A future start keeps the sweep until
    then and joins it there.
    """
    with probe_node('any_robot_probe') as probe:
        publisher = probe.create_publisher(JointTrajectory, JOINT_TRAJECTORY, QoSProfile(depth=1))
        wait_until(lambda: publisher.get_subscription_count() >= 1, 60.0,
                   'the planner to subscribe joint_trajectory')
        launch.wait_for_log('starting at', timeout=90.0)
        point = JointTrajectoryPoint(positions=list(goal))
        point.time_from_start.sec = 1
        trajectory = JointTrajectory(joint_names=list(names), points=[point])
        trajectory.header.stamp.nanosec = int(TRAJECTORY_START * 1e9)
        publisher.publish(trajectory)
        launch.wait_for_log('accepted joint_trajectory', timeout=30.0)


def bag_topics(bag) -> dict[str, list]:
    """Return the decoded messages of /joint_states' first state and /robot_description."""
    found: dict[str, list] = {'/joint_states': [], '/robot_description': []}
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            if connection.topic in found and not found[connection.topic]:
                found[connection.topic].append(
                    TYPESTORE.deserialize_cdr(raw, connection.msgtype))
    return found


@pytest.mark.parametrize('example', EXAMPLES, ids=[e.name for e in EXAMPLES])
def test_the_nodes_run_a_robot_from_its_urdf(example, tmp_path):
    robot = load_urdf(example.path, joints=example.joints, hold=example.hold)
    bag = tmp_path / 'bag'
    with processes(tmp_path) as start:
        launch = start(LAUNCH, '--robot', str(example.path), '--duration', f'{END_TIME}',
                       '--record', str(bag), f'sweep_duration:={SWEEP}', *selection(example))
        if example.name in WITH_TRAJECTORY:
            names, goal = trajectory_goal(example)
            send_trajectory(launch, names, goal)
        assert launch.proc.wait(180.0) == 0, launch.log()
    log = launch.log()
    assert f'end_time reached at t = {END_TIME:.3f} s' in log, log
    run = read_run(bag)
    assert run.state.names == robot.joint_names
    assert run.state.t[-1] == pytest.approx(END_TIME, abs=1e-9)
    worst = max(peak for _, _, peak, _ in run.joint_errors())
    assert worst < TRACKED, f'{example.name}: tracking error {worst} rad'
    decoded = bag_topics(bag)
    assert tuple(decoded['/joint_states'][0].name) == robot.joint_names
    # The reduced URDF with its meshes' files, which the report draws (and RViz shows).
    assert decoded['/robot_description'][0].data == robot.described_urdf
    assert robot.meshes and 'file://' in robot.described_urdf
    if example.name in WITH_TRAJECTORY:
        final = dict(zip(names, goal))
        expected = np.array([final[name] for name in robot.joint_names])
        np.testing.assert_allclose(run.state.position[-1], expected, atol=TRACKED)
        assert run.message_counts['joint_trajectory'] == 1
        assert_the_report_is_the_robots(robot, run, bag, tmp_path / 'report')
    if example.name == 'panda':
        assert_the_video_is_the_robots(bag, tmp_path / 'video')


def report(bag, out, *options: str) -> subprocess.CompletedProcess:
    """Run `biped_report BAG -o OUT` with `options`; return the finished process."""
    return subprocess.run([sys.executable, '-m', 'biped_sim.cli.report', str(bag), '-o', str(out),
                           *options], cwd=REPO, stdin=subprocess.DEVNULL, capture_output=True,
                          text=True, timeout=120)


def assert_the_report_is_the_robots(robot, run, bag, out) -> None:
    """
    `biped_report` of a robot's bag is that robot's: its name, joints and effort limits.

    No word of the paper's biped (its 20 N*m torque limit, its DH frames, the paper's
    claims); saturation counted against each joint's URDF effort limit; `--animation`
    writes its motion.html with its plots; the biped's workspace asked of it is refused in
    one line, exit 2, nothing written.
    """
    done = report(bag, out)
    assert done.returncode == 0, done.stdout + done.stderr
    text = (out / 'report.md').read_text()
    summary = json.loads((out / 'summary.json').read_text())
    assert text.startswith(f'# biped_control report: {robot.name}\n'), text[:200]
    for biped_word in ('Bharadwaj', '20 N·m', '(paper Fig. 4, Table 2)', 'Claim (fig. 12)',
                       'left − right', 'Static joint torques'):
        assert biped_word not in text, biped_word
    assert [j['name'] for j in summary['robot']['joints']] == list(robot.joint_names)
    effort = np.array([joint.effort for joint in robot.joints])
    assert summary['run']['torque_limit_Nm'] == dict(zip(robot.joint_names, effort))
    total = np.abs(run.terms[:, TERM_NAMES.index('total')])
    assert np.all(total <= effort + 1e-9), 'a torque past its joint\'s effort limit'
    assert summary['run']['saturated_samples'] == int(np.sum(total >= effort * (1 - 1e-12)))
    assert (out / 'fig12_actual_trajectory.png').is_file()
    assert not (out / 'frames.png').exists(), "the biped's DH frames drawn for another robot"
    page = report(bag, out.parent / 'page', '--animation')
    assert page.returncode == 0, page.stdout + page.stderr
    animation = json.loads((out.parent / 'page' / 'summary.json').read_text())['motion'][
        'animation']
    assert animation['file'] == 'motion.html' and animation['plots'], animation
    refused = report(bag, tmp := out.parent / 'workspace', '--workspace')
    assert refused.returncode == 2, refused.stdout + refused.stderr
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and "--workspace: the paper's biped only" in lines[0], lines
    assert f"robot is {robot.name}, {len(robot.joints)} joints" in lines[0], lines
    assert not tmp.exists()


def assert_the_video_is_the_robots(bag, out) -> None:
    """
    `biped_report --video` of a robot's bag replays it: a frame per tick, the robot moving.

    Each frame shows the robot's meshes (their colour, above the legend: the bag's URDF names
    their files, as the recorder wrote it) and the robot moves between the first frame and
    the last; the still is written.
    """
    done = report(bag, out, '--video', '--fps', f'{VIDEO_FPS:g}')
    assert done.returncode == 0, done.stdout + done.stderr
    reader = imageio.get_reader(out / VIDEO_FILE, format='FFMPEG')
    try:
        meta, video = reader.get_meta_data(), np.stack(list(reader.iter_data()))
    finally:
        reader.close()
    assert len(video) == math.floor(END_TIME * VIDEO_FPS + 1e-9) + 1
    assert video.shape[1:] == (VIDEO_SIZE[1], VIDEO_SIZE[0], 3) and meta['codec'] == 'h264'
    scene = video[:, :int(0.85 * VIDEO_SIZE[1])]        # above the legend
    for frame in scene:
        assert hue_pixels(frame, MESH_RGBA[:3]) > ROBOT_PIXELS
    first, last = (hue_mask(scene[k], MESH_RGBA[:3]) for k in (0, -1))
    assert np.sum(first ^ last) > ROBOT_PIXELS, 'the robot does not move in the video'
    assert Image.open(out / STILL_FILE).size == STILL_SIZE
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['motion']['video']['frames'] == len(video)


def test_the_robot_argument_sets_the_file_on_every_node_and_the_recorder():
    values = parse_launch_arguments(['robot:=/r/ur5.urdf', 'robot_hold:=finger*',
                                     'record:=true'])
    for spec in NODES:
        rules = node_ros_arguments(spec.executable, values)
        assert 'robot_description_file:=/r/ur5.urdf' in rules, spec.executable
        assert 'robot_hold:=finger*' in rules, spec.executable
    recorder = recorder_arguments(values)
    assert 'robot_description_file:=/r/ur5.urdf' in recorder
    assert 'robot_hold:=finger*' in recorder


def test_ros2_launch_runs_a_robot_from_its_urdf(ros2_env, tmp_path):
    example = EXAMPLES[0]
    with commands(tmp_path, ros2_env) as start:
        launch = start('ros2', 'launch', 'biped_control', 'biped.launch.py',
                       f'robot:={example.path}', 'end_time:=1.0', f'sweep_duration:={SWEEP}')
        assert launch.proc.wait(150.0) == 0, launch.log()[-4000:]
    log = launch.log()
    assert 'end_time reached at t = 1.000 s' in log, log[-4000:]
    assert 'joints shoulder_pan_joint, shoulder_lift_joint' in log, log[-4000:]


def write(tmp_path, name: str, text: str) -> str:
    """Write `text` to the file `name` in `tmp_path`; return its path."""
    path = tmp_path / name
    path.write_text(text)
    return str(path)


_CONTINUOUS = '''<robot name="wheel">
  <link name="base"/>
  <link name="wheel"><inertial><mass value="1"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <joint name="spin" type="continuous"><parent link="base"/><child link="wheel"/>
    <axis xyz="0 0 1"/><limit effort="1" velocity="1"/></joint>
</robot>'''


def test_a_urdf_that_does_not_parse_is_refused_in_one_line(tmp_path):
    path = write(tmp_path, 'broken.urdf', '<robot name="x"><link name="a">')
    line = refusal('biped_control.ros.controller_node', robot_description_file=path)
    assert f'robot_description_file: {path}: not a URDF: the XML does not parse' in line


def test_an_unsupported_joint_is_refused_in_one_line(tmp_path):
    path = write(tmp_path, 'wheel.urdf', _CONTINUOUS)
    line = refusal('biped_sim.plant_node', robot_description_file=path)
    assert "joint 'spin' is continuous" in line, line


def test_joint_names_that_are_not_the_urdfs_are_refused(tmp_path):
    example = EXAMPLES[0]
    line = refusal('biped_control.ros.planner_node', robot_description_file=str(example.path),
                   joint_names=('a', 'b'))
    assert 'joint_names: a, b are not the moving joints of' in line, line


def test_a_start_posture_outside_the_range_is_refused_by_the_planner(tmp_path):
    path = write(tmp_path, 'home.yaml', 'elbow_joint: 9.0\n')
    line = refusal('biped_control.ros.planner_node', robot_description_file=str(EXAMPLES[0].path),
                   start_posture=path)
    assert f'start_posture: {path}: elbow_joint: 9 is outside its range' in line, line


def test_biped_launch_refuses_a_bad_urdf_before_starting_anything(tmp_path):
    path = write(tmp_path, 'wheel.urdf', _CONTINUOUS)
    proc = subprocess.run([sys.executable, '-m', LAUNCH, '--robot', path, '--duration', '1'],
                          cwd=REPO, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "joint 'spin' is continuous" in lines[0], lines
    assert proc.stdout == ''
