"""
`biped_report` on a real floating-base pipeline run: its files and its numbers against the bag.

The run is recorded once per module by the real pipeline (`biped_launch -p base:=floating -p
motion:=sway --record`: planner, whole-body controller, MuJoCo plant and recorder as processes
over Fast DDS, in the test run's own domain). The report's numbers are checked against the
same numbers computed here straight from the bag by other means than the report's: the
`mcap` reader and ROS's own deserializer instead of rosbags, MuJoCo's centre of mass of the
recorded state instead of Pinocchio's, the plan rebuilt from the motion's name instead of
read from `motion_reference`, the ZMP's margin as its distance to the published polygon's
edges with the side from a point-in-polygon test. The run is pushed (the plant's push_force),
and the push the momentum balance of the recorded states finds is the one launched; a push
sent on the `push` topic and recorded is reported from the step the plant says it applied it.
"""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, PolygonStamped, WrenchStamped
from matplotlib.path import Path as PlanePath
from mcap.reader import make_reader
from nav_msgs.msg import Odometry
from PIL import Image
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from biped_control.config import load_config
from biped_control.floating.motions import make_motion
from biped_control.report.markdown import REPORT_FILE, SUMMARY_FILE
from biped_control.report.motion_frames import DEFAULT_FPS, frame_times
from biped_control.report.run_info import write_run_info
from biped_control.bag.writer import BagWriter, rosbags_qos
from biped_control.ros.interface import LOOP_QOS, PUSH_QOS
from biped_sim.floating import report
from biped_sim.floating.bag import external_force, read_floating_run
from biped_sim.mjcf import load_model
from helpers import REPO
from helpers.floating_runs import LAUNCH_TIMEOUT, floating_description, record_floating_run
from helpers.ros_harness import probe_node, processes, wait_until

DURATION = 1.5            # s of sim time recorded: the hold and the sway's first move
MOTION = 'sway'
PUSH_FORCE = (20.0, 0.0, 0.0)   # N, forward at the torso: well below the largest survived
PUSH_START = 1.0                # s, for the plant's push_duration (0.1 s)
TOPIC_PUSH_AFTER = 0.5          # s of sim time: a push on the topic once a state this late came
REPORT_TIMEOUT = 120.0    # s (wall)
TYPES = {'sensor_msgs/msg/JointState': JointState, 'nav_msgs/msg/Odometry': Odometry,
         'geometry_msgs/msg/WrenchStamped': WrenchStamped,
         'geometry_msgs/msg/PointStamped': PointStamped,
         'geometry_msgs/msg/PolygonStamped': PolygonStamped}

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope='module')
def recorded_bag(tmp_path_factory) -> Path:
    """Record the real floating pipeline for DURATION s of sim time (fails if it breaks)."""
    return record_floating_run(tmp_path_factory.mktemp('floating_recorded'), DURATION,
                               [f'motion:={MOTION}', f'push_force:={list(PUSH_FORCE)}',
                                f'push_start:={PUSH_START}'])


@pytest.fixture(scope='module')
def report_run(recorded_bag, tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """Write the report of the recorded run with the CLI, as `make demo` asks for it."""
    work = tmp_path_factory.mktemp('floating_report')
    out = work / 'out'
    done = subprocess.run([sys.executable, '-m', 'biped_sim.cli.report', str(recorded_bag),
                           '-o', str(out), '--workspace', '--video', '--animation'],
                          capture_output=True, text=True, timeout=REPORT_TIMEOUT, cwd=work)
    assert done.returncode == 0, f'biped_report failed:\n{done.stdout}\n{done.stderr}'
    return out, done


@pytest.fixture(scope='module')
def summary(report_run) -> dict:
    return json.loads((report_run[0] / SUMMARY_FILE).read_text())


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _bag_messages(bag: Path) -> dict[str, dict[int, object]]:
    """Topic -> {header stamp [ns]: message}, read with mcap and rclpy's deserializer."""
    (path,) = bag.glob('*.mcap')
    out: dict[str, dict[int, object]] = {}
    with open(path, 'rb') as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            if schema.name in TYPES:
                msg = deserialize_message(message.data, TYPES[schema.name])
                out.setdefault(channel.topic.lstrip('/'), {})[_stamp_ns(msg)] = msg
    return out


def _margin(point: np.ndarray, corners: np.ndarray) -> float:
    """Distance [m] of `point` to the polygon's boundary, negative outside it."""
    ends = np.roll(corners, -1, axis=0)
    edges = ends - corners
    along = np.clip(np.einsum('ij,ij->i', point - corners, edges)
                    / np.einsum('ij,ij->i', edges, edges), 0.0, 1.0)
    distance = np.min(np.linalg.norm(corners + along[:, None] * edges - point, axis=1))
    return distance if PlanePath(corners).contains_point(point) else -distance


@pytest.fixture(scope='module')
def from_bag(recorded_bag) -> dict:
    """Compute the report's numbers here, independently, from the bag."""
    messages = _bag_messages(recorded_bag)
    states, bases = messages['joint_states'], messages['base_state']
    feet = [messages['right_foot_wrench'], messages['left_foot_wrench']]
    stamps = sorted(set(states) & set(bases) & set(feet[0]) & set(feet[1]))
    config = load_config()
    description = floating_description()
    model = load_model(description, timestep=config.plant.timestep,
                       hard_stop_margin_deg=config.plant.hard_stop_margin_deg)
    data = mujoco.MjData(model)
    motion = make_motion(MOTION, description)
    t = np.array(stamps) * 1e-9
    com, com_ref, tilt, normal, margins, margin_t = [], [], [], [], [], []
    for stamp, time in zip(stamps, t):
        state, pose = states[stamp], bases[stamp].pose.pose
        order = [list(state.name).index(name) for name in description.joint_names]
        o = pose.orientation
        data.qpos[:] = np.concatenate([[pose.position.x, pose.position.y, pose.position.z,
                                        o.w, o.x, o.y, o.z], np.array(state.position)[order]])
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        com.append(data.subtree_com[0].copy())
        com_ref.append(motion.reference(float(time)).com)
        tilt.append(np.arccos(np.clip(1.0 - 2.0 * (o.x ** 2 + o.y ** 2), -1.0, 1.0)))
        normal.append([foot[stamp].wrench.force.z for foot in feet])
        zmp, polygon = messages['zmp'].get(stamp), messages['support_polygon'].get(stamp)
        if zmp is not None and polygon is not None and len(polygon.polygon.points) >= 3:
            corners = np.array([[p.x, p.y] for p in polygon.polygon.points])
            point = np.array([zmp.point.x, zmp.point.y])
            if np.isfinite(point).all() and time > 0.0:
                margins.append(_margin(point, corners))
                margin_t.append(time)
    error = np.linalg.norm(np.array(com_ref) - np.array(com), axis=1)
    loaded = np.array(normal)[t >= report.LOADED]
    pushed = np.array(margin_t) >= PUSH_START
    return {'t': t, 'rms': np.sqrt(np.mean(error ** 2)), 'max': error.max(),
            'min_margin': min(margins), 'margins': len(margins), 'tilt': max(tilt),
            'min_margin_before_push': np.min(np.array(margins)[~pushed]),
            'min_margin_from_push': np.min(np.array(margins)[pushed]),
            'per_foot': (loaded.min(), loaded.max()),
            'total': (loaded.sum(axis=1).min(), loaded.sum(axis=1).max())}


def test_the_run_is_the_floating_sway_upright_every_step_recorded(summary, from_bag):
    assert summary['base'] == 'floating' and summary['motion'] == MOTION
    assert summary['steps'] == len(from_bag['t'])
    assert from_bag['t'][-1] == pytest.approx(summary['last_step_s'], abs=1e-9)
    assert summary['last_step_s'] >= DURATION - 0.01
    assert summary['upright'] and summary['fall'] is None
    assert from_bag['margins'] >= summary['steps'] - 2   # a ZMP for nearly every state


def test_com_tracking_equals_the_bags(summary, from_bag):
    np.testing.assert_allclose(summary['com_error_mm']['rms'], from_bag['rms'] * 1e3,
                               rtol=1e-9)
    np.testing.assert_allclose(summary['com_error_mm']['max'], from_bag['max'] * 1e3,
                               rtol=1e-9)
    assert summary['com_error_mm']['max'] < 2.0    # the sway is 2 mm to the side


def test_min_zmp_margin_equals_the_bags(summary, from_bag):
    np.testing.assert_allclose(summary['min_zmp_margin_mm'], from_bag['min_margin'] * 1e3,
                               atol=1e-9)
    assert summary['min_zmp_margin_mm'] > 0.0


def test_the_push_launched_is_reported_and_moved_the_zmp(
        report_run, summary, from_bag, recorded_bag):
    duration = load_config().plant.push_duration
    assert summary['push'] == {'force_N': list(PUSH_FORCE), 'start_s': PUSH_START,
                               'duration_s': duration}
    # The momentum balance of the recorded states finds the push the plant was given, alone.
    config = dataclasses.replace(load_config(), robot=floating_description())
    result = read_floating_run(recorded_bag, config).result
    force = external_force(result, summary['mass_kg'], config.robot.gravity)
    start = result.t[:-1] >= report.LOADED
    during = (result.t[:-1] >= PUSH_START - 1e-9) & (result.t[:-1] < PUSH_START + duration)
    np.testing.assert_allclose(force[during], np.tile(PUSH_FORCE, (during.sum(), 1)),
                               atol=0.5)
    np.testing.assert_allclose(force[start & ~during], 0.0, atol=0.5)
    assert f'Push: {list(PUSH_FORCE)} N at the torso from t = {PUSH_START:g} s' in (
        report_run[0] / REPORT_FILE).read_text()
    # The pipeline's plant applied it: the ZMP moved towards an edge under the push.
    assert from_bag['min_margin_from_push'] < from_bag['min_margin_before_push'] - 1e-3


def test_contact_forces_and_tilt_equal_the_bags(summary, from_bag):
    forces = summary['contact_normal_force_N']
    np.testing.assert_allclose([forces['per_foot_min'], forces['per_foot_max']],
                               from_bag['per_foot'], rtol=1e-12)
    np.testing.assert_allclose([forces['total_min'], forces['total_max']],
                               from_bag['total'], rtol=1e-12)
    # Standing, the feet carry the weight.
    assert forces['total_min'] < forces['weight'] < forces['total_max']
    np.testing.assert_allclose(summary['max_tilt_deg'], np.degrees(from_bag['tilt']),
                               atol=1e-9)


def test_every_file_is_written_and_the_report_shows_the_numbers(report_run, summary, from_bag):
    out, done = report_run
    assert summary['figures'] == list(report.RUN_FIGURES)
    for name in report.RUN_FIGURES:
        with Image.open(out / name) as image:
            assert image.format == 'PNG' and image.size == (1400, 800), name
    text = (out / REPORT_FILE).read_text()
    assert f"{summary['com_error_mm']['rms']:.3f}" in text
    assert f"{summary['min_zmp_margin_mm']:.2f}" in text and '**upright**' in text
    assert all(f']({name})' in text for name in report.RUN_FIGURES)
    assert 'apply to the fixed base' in text
    assert 'The `push` topic is not in the bag' not in text    # the launcher records it
    # The fixed-base sections asked for are said to be skipped, and not made; motion.html is
    # the floating base's own.
    assert '--workspace: applies to the fixed base' in done.stderr
    assert not (out / 'workspace.png').exists() and (out / 'motion.html').is_file()
    assert not (out / 'fig12_actual_trajectory.png').exists()


def test_the_video_shows_the_run_at_its_frame_rate(report_run, summary, from_bag):
    out, _ = report_run
    video = summary['video']
    if 'unavailable' in video:
        pytest.skip(video['unavailable'])
    import imageio_ffmpeg
    frames = sum(1 for _ in imageio_ffmpeg.read_frames(str(out / report.VIDEO_FILE))) - 1
    t = from_bag['t']
    assert frames == video['frames'] == len(frame_times(t[0], t[-1], DEFAULT_FPS))


def test_a_floating_run_whose_bag_lacks_the_floating_topics_is_one_line_exit_1(
        tmp_path, capsys):
    """A bag recorded without the floating topics cannot make the floating report."""
    from biped_sim.cli.report import main

    bag = tmp_path / 'bag'
    writer = BagWriter(bag)
    writer.add_topic('joint_states', 'sensor_msgs/msg/JointState', [rosbags_qos(LOOP_QOS)])
    state = JointState(name=list(floating_description().joint_names), position=[0.0] * 10)
    writer.write_batch([('joint_states', 1, 1, bytes(serialize_message(state)))])
    writer.close()
    write_run_info(bag, mode='lockstep', duration=1.0, params_file=REPO / 'config' /
                   'biped.yaml', overrides=['base:=floating'])
    out = tmp_path / 'out'
    assert main([str(bag), '-o', str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "topic 'base_state' is missing" in err[0], err
    assert not (out / SUMMARY_FILE).exists()


#: What the topic-push run records: the floating report's topics and `push`, which the
#: recorder does not record by default.
PUSH_RUN_TOPICS = ('joint_states', 'base_state', 'right_foot_wrench', 'left_foot_wrench',
                   'zmp', 'support_polygon', 'motion_reference', 'push')


def test_a_recorded_push_on_the_topic_is_reported_from_the_step_the_plant_applied_it(tmp_path):
    """A push the plant took from the `push` topic, recorded, is in the report from its start."""
    from biped_sim.cli.report import main

    bag = tmp_path / 'bag'
    overrides = ['base:=floating', f'motion:={MOTION}']
    stamps: list[float] = []
    with processes(tmp_path) as start, probe_node('floating_report_push') as node:
        node.create_subscription(JointState, 'joint_states',
                                 lambda msg: stamps.append(_stamp_ns(msg) * 1e-9),
                                 qos_profile_sensor_data)
        push = node.create_publisher(WrenchStamped, 'push', PUSH_QOS)
        # The recorder starts recording once it knows every topic's type: push's from here.
        recorder = start('biped_control.cli.bag_recorder', '-o', str(bag), *PUSH_RUN_TOPICS)
        recorder.wait_for_log('recording', LAUNCH_TIMEOUT)
        launch = start('biped_control.cli.launch', '--duration', '1.0',
                       *[arg for override in overrides for arg in ('-p', override)])
        wait_until(lambda: push.get_subscription_count() >= 2, LAUNCH_TIMEOUT,
                   'the plant and the recorder on the push topic')
        wait_until(lambda: bool(stamps) and stamps[-1] >= TOPIC_PUSH_AFTER, LAUNCH_TIMEOUT,
                   f'a state at {TOPIC_PUSH_AFTER} s')
        msg = WrenchStamped()
        msg.header.frame_id = 'world'
        msg.wrench.force.x = PUSH_FORCE[0]
        push.publish(msg)
        launch.proc.wait(LAUNCH_TIMEOUT)
        assert launch.stop() == 0, launch.log()[-6000:]
        assert recorder.stop() == 0, recorder.log()[-6000:]
    write_run_info(bag, mode='lockstep', duration=1.0,
                   params_file=REPO / 'config' / 'biped.yaml', overrides=overrides)
    applied = re.search(r'push \[([^]]*)\] N from t = ([0-9.]+) s', launch.log())
    assert applied, launch.log()[-6000:]
    out = tmp_path / 'out'
    assert main([str(bag), '-o', str(out)]) == 0
    summary = json.loads((out / SUMMARY_FILE).read_text())
    assert summary['push']['force_N'] == list(PUSH_FORCE)
    assert 'The `push` topic is not in the bag' not in (out / REPORT_FILE).read_text()
    # Its start, found in the bag by the momentum balance, is the step the plant applied it.
    assert summary['push']['start_s'] == pytest.approx(float(applied.group(2)), abs=1e-9)
