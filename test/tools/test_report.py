"""
`biped_report` on a real recorded run: every output, its numbers, its figures, bad inputs.

The run is recorded once per module by the real pipeline (`biped_launch --record`); the
summary's numbers are checked against the same numbers computed here straight from the bag
with the independent `mcap` reader and ROS's own deserializer. Bad bags (not a bag, a topic
missing, truncated) must end with one clear line and exit code 1, and leave the files of an
earlier report untouched.
"""

import hashlib
import json
import math
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from mcap.reader import make_reader
from PIL import Image
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control.config import load_config
from biped_control.report.build import build_report, read_inputs, terms_time_base
from biped_control.report.figures import (
    FIG08, FIG10, FIG11, FIG12, FIGURE_SIZES, GAIN_RULE_FIGURE, INERTIAL_FIGURE, RUN_FIGURES,
    STUDY_FIGURE, WORKSPACE_FIGURE, mirror_pairs, run_figures)
from biped_control.report.frames_figure import FRAMES_FIGURE, FRAMES_SIZE_PX
from biped_control.report.files import write_atomic
from biped_control.report.markdown import REPORT_FILE, SUMMARY_FILE
from biped_control.report.run_info import RUN_INFO_FILE, read_run_info, write_run_info
from biped_control.report.static_torques import DEFAULT_TOE_FORCE, table_poses
from biped_control.contracts.topics import TERM_NAMES
from biped_control.robot import Robot
from biped_sim.cli.report import main as report_main
from biped_sim.study.discussion import MISS_THRESHOLD, SCENARIOS
from helpers.ros_harness import NodeProcess

DURATION = 1.5            # s of sim time recorded
LAUNCH_TIMEOUT = 120.0    # s (wall)
REPORT_TIMEOUT = 120.0    # s (wall)
WORKSPACE_SAMPLES = 100_000
TOL = 1e-12


def _report_cli(*args, cwd):
    return subprocess.run([sys.executable, '-m', 'biped_sim.cli.report', *map(str, args)],
                          capture_output=True, text=True, timeout=REPORT_TIMEOUT, cwd=cwd)


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.iterdir())}


# -- the recorded run -----------------------------------------------------------------------
@pytest.fixture(scope='module')
def recorded_bag(tmp_path_factory) -> Path:
    """Record the real pipeline: `biped_launch --duration 1.5 --record` (fails if broken)."""
    root = tmp_path_factory.mktemp('recorded')
    bag = root / 'bag'
    launch = NodeProcess('biped_control.cli.launch',
                         ['--duration', str(DURATION), '--record', str(bag)],
                         root / 'launch.log')
    try:
        launch.proc.wait(LAUNCH_TIMEOUT)
    except subprocess.TimeoutExpired:
        launch.stop(signal.SIGINT, grace=15.0)   # the launcher stops its nodes cleanly
        pytest.fail(f'biped_launch --duration {DURATION} --record did not finish within '
                    f'{LAUNCH_TIMEOUT:g} s; its output:\n{launch.log()[-6000:]}')
    code = launch.stop()
    if code != 0 or not (bag / 'metadata.yaml').is_file():
        pytest.fail(f'biped_launch --record failed (exit code {code}, bag '
                    f"{'complete' if (bag / 'metadata.yaml').is_file() else 'incomplete'}); "
                    f'its output:\n{launch.log()[-6000:]}')
    return bag


def _bag_messages(bag: Path) -> dict[str, list]:
    """Topic (leading '/' removed) -> [(log_time [ns], decoded message)], via mcap only."""
    types = {'sensor_msgs/msg/JointState': JointState,
             'std_msgs/msg/Float64MultiArray': Float64MultiArray}
    (path,) = bag.glob('*.mcap')
    out: dict[str, list] = {}
    with open(path, 'rb') as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            topic = channel.topic.lstrip('/')
            if topic in ('joint_states', 'desired_joint_states', 'torque_terms'):
                msg = deserialize_message(message.data, types[schema.name])
                out.setdefault(topic, []).append((message.log_time, msg))
    return out


def _stamp(msg: JointState) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


@pytest.fixture(scope='module')
def from_bag(recorded_bag) -> dict:
    """Compute the report's numbers here, independently, from the bag."""
    messages = _bag_messages(recorded_bag)
    states = {round(_stamp(m) * 1e9): np.array(m.position) for _, m in messages['joint_states']}
    names = list(messages['joint_states'][0][1].name)
    pairs = [(states[round(_stamp(m) * 1e9)], np.array(m.position))
             for _, m in messages['desired_joint_states'] if round(_stamp(m) * 1e9) in states]
    q = np.array([p[0] for p in pairs])
    q_ref = np.array([p[1] for p in pairs])
    err = q_ref - q
    terms = []
    for _, m in messages['torque_terms']:
        dims = m.layout.dim
        terms.append(np.array(m.data).reshape(dims[0].size, dims[1].size))
    terms = np.array(terms)
    desired_t = [_stamp(m) for _, m in messages['desired_joint_states']]
    receive = [t for t, _ in messages['torque_terms']]
    return {
        'names': names, 'matched': len(pairs), 'terms': terms, 'q': q, 'q_ref': q_ref,
        'rms': np.sqrt(np.mean(err ** 2, axis=0)), 'max': np.max(np.abs(err), axis=0),
        'final': np.abs(err[-1]), 'peaks': np.max(np.abs(terms), axis=0),
        'rtf': (desired_t[-1] - desired_t[0]) / (1e-9 * (receive[-1] - receive[0])),
    }


@pytest.fixture(scope='module')
def report_dir(recorded_bag, tmp_path_factory) -> Path:
    """Write the full report (run, workspace, study) of the recorded run with the CLI."""
    work = tmp_path_factory.mktemp('report')
    out = work / 'out'
    proc = _report_cli(recorded_bag, '-o', out, '--workspace', '--samples', WORKSPACE_SAMPLES,
                       '--study', cwd=work)
    assert proc.returncode == 0, f'biped_report failed:\n{proc.stdout}\n{proc.stderr}'
    assert 'Traceback' not in proc.stderr
    assert not (work / 'MUJOCO_LOG.TXT').exists(), 'the gain search let MuJoCo write its log'
    return out


@pytest.fixture(scope='module')
def summary(report_dir) -> dict:
    return json.loads((report_dir / SUMMARY_FILE).read_text())


def test_report_has_every_file(report_dir):
    expected = {*RUN_FIGURES, WORKSPACE_FIGURE, STUDY_FIGURE, GAIN_RULE_FIGURE, FRAMES_FIGURE,
                SUMMARY_FILE, REPORT_FILE}
    assert expected == {p.name for p in report_dir.iterdir()}


def test_tracking_errors_match_the_bag(summary, from_bag):
    run = summary['run']
    joints = run['tracking_error']['joints']
    assert [j['name'] for j in joints] == from_bag['names']
    assert run['matched_samples'] == from_bag['matched']
    assert run['matched_samples'] >= round(DURATION / load_config().plant.timestep)
    for key in ('rms', 'max', 'final'):
        np.testing.assert_allclose([j[f'{key}_rad'] for j in joints], from_bag[key],
                                   rtol=0, atol=TOL, err_msg=key)


def test_peak_torques_match_the_bag(summary, from_bag):
    peaks = summary['run']['peak_torque_Nm']
    assert list(peaks) == list(TERM_NAMES)
    for k, term in enumerate(TERM_NAMES):
        np.testing.assert_allclose([peaks[term][n] for n in from_bag['names']],
                                   from_bag['peaks'][k], rtol=0, atol=TOL, err_msg=term)
    # Gravity holds the legs up: it is the bulk of the torque of a slow sweep.
    assert max(peaks['gravity'].values()) > 0.1


def test_real_time_factor_and_parameters(summary, from_bag):
    rtf = summary['run']['real_time_factor']
    # The reader keeps receive times as float seconds since 1970 (resolution ~0.2 us).
    assert rtf['value'] == pytest.approx(from_bag['rtf'], rel=1e-5)
    assert rtf['value'] > 0.0
    duration = summary['run']['sim_time_s']['duration']
    assert duration == pytest.approx(DURATION, abs=0.01)
    config = load_config()
    params = summary['parameters']
    assert params['link_masses_kg'] == list(config.robot.link_masses)
    assert params['link_lengths_m'] == list(config.robot.link_lengths)
    assert params['natural_frequency_hz'] == config.controller.natural_frequency_hz
    assert params['kp_1_s2'] == pytest.approx((2 * math.pi * params['natural_frequency_hz']) ** 2)
    assert summary['run']['mode']['value'] == config.plant.mode


@pytest.mark.parametrize('name', [*RUN_FIGURES, WORKSPACE_FIGURE, STUDY_FIGURE,
                                  GAIN_RULE_FIGURE, FRAMES_FIGURE])
def test_figures_have_their_size_and_are_not_blank(report_dir, summary, name):
    size = {**FIGURE_SIZES, FRAMES_FIGURE: FRAMES_SIZE_PX}[name]
    with Image.open(report_dir / name) as image:
        assert image.format == 'PNG'
        assert image.size == size
        pixels = np.asarray(image.convert('L'), dtype=float)
    assert pixels.std() > 10.0, f'{name} looks blank'
    assert np.mean(pixels < 200) > 0.01, f'{name} has almost no ink'
    assert summary['figures'][name] == list(size)


@pytest.fixture(scope='module')
def drawn(recorded_bag):
    """Draw the run figures from the bag: file name -> figure (read back, not rendered)."""
    run = read_inputs(bag=recorded_bag).run
    t_terms, terms, _ = terms_time_base(run)
    return dict(run_figures(run, t_terms, terms, load_config().controller.torque_limit))


def _right(from_bag):
    return [r for r, _ in mirror_pairs(from_bag['names'])]


def _panel_lines(ax, count):
    return np.array([line.get_ydata() for line in ax.get_lines()[:count]]).T


def _assert_drawn(lines, expected, atol):
    """Check the drawn lines equal `expected` row for row (the report drops at most one)."""
    assert len(expected) - 1 <= len(lines) <= len(expected)
    np.testing.assert_allclose(lines, expected[:len(lines)], rtol=0, atol=atol)


@pytest.mark.parametrize('name, row, unit', [(FIG10, 'coriolis_centrifugal', 'mN·m'),
                                             (INERTIAL_FIGURE, 'inertial', 'mN·m')])
def test_small_torque_terms_are_drawn_in_millinewton_metres(drawn, from_bag, name, row, unit):
    ax = drawn[name].axes[0]
    assert unit in ax.get_ylabel()
    right = _right(from_bag)
    expected = 1e3 * from_bag['terms'][:, TERM_NAMES.index(row)][:, right]
    _assert_drawn(_panel_lines(ax, len(right)), expected, 1e-12)


def test_fig11_shows_the_dynamic_part_on_its_own_axis(drawn, from_bag):
    total_ax, dynamic_ax = drawn[FIG11].axes
    right = _right(from_bag)
    terms = from_bag['terms']
    total = terms[:, TERM_NAMES.index('total')]
    gravity = terms[:, TERM_NAMES.index('gravity')]
    _assert_drawn(_panel_lines(total_ax, 5), total[:, right], 1e-15)
    assert 'mN·m' in dynamic_ax.get_ylabel() and 'N·m' in total_ax.get_ylabel()
    _assert_drawn(_panel_lines(dynamic_ax, 5), 1e3 * (total - gravity)[:, right], 1e-12)
    # The dynamic part is what figs. 9 and 11 hide: small against gravity, yet not zero.
    assert 1e-6 < np.max(np.abs(total - gravity)) < 0.01 * np.max(np.abs(gravity))
    # The legs' difference is rounding: one line under the panels instead of a third panel.
    note = drawn[FIG11].get_supxlabel()
    assert 'max |left − right|' in note and note.endswith('N·m (rounding)')


def test_fig12_has_a_panel_per_joint_with_the_error_on_a_twin_axis(drawn, from_bag):
    fig = drawn[FIG12]
    right = _right(from_bag)
    panels = [ax for ax in fig.axes if ax.get_visible() and ax.get_title() in
              [from_bag['names'][j] for j in right]]
    assert len(panels) == len(right)
    twins = [ax for ax in fig.axes if ax.get_ylabel() == 'error [µrad]']
    assert len(twins) == len(right)
    q, q_ref = from_bag['q'], from_bag['q_ref']
    for k, j in enumerate(right):
        np.testing.assert_allclose(panels[k].get_lines()[0].get_ydata(), np.degrees(q[:, j]),
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(twins[k].get_lines()[0].get_ydata(),
                                   1e6 * (q_ref[:, j] - q[:, j]), rtol=0, atol=1e-9)


def test_joint_ranges_and_their_side_effects(summary):
    ranges = summary['joint_ranges']
    config = load_config().robot
    lower, upper = config.joint_lower_limits_deg, config.joint_upper_limits_deg
    assert ranges['hip_yaw_travel_deg'] == pytest.approx(upper[1] - lower[1], abs=1e-12)
    yaw = ranges['joints'][1]
    assert yaw['role'] == 'hip yaw' and yaw['limits_deg'] == [lower[1], upper[1]]
    assert all(j['table2_row'] is not None and j['inside_human_range']
               for j in ranges['joints'])
    # Toe and hip at the goal pose from Pinocchio's model, not the DH code the report uses.
    robot = Robot(config)
    q = np.concatenate([config.upper_limits, config.upper_limits])
    pin.framesForwardKinematics(robot.model, robot.data, q)
    toe = robot.data.oMf[robot.model.getFrameId('right_toe')].translation
    hip = robot.data.oMi[robot.model.getJointId('right_hip_yaw')].translation
    np.testing.assert_allclose(ranges['goal_toe_minus_hip_m'], toe - hip, rtol=0, atol=1e-12)


def test_report_md_embeds_every_figure_and_states_units(report_dir):
    text = (report_dir / REPORT_FILE).read_text()
    assert text.count('**Both legs are mirror images**') == 1
    assert '**Side effects of the reconciled rows.**' in text
    assert "**Does the paper's ½ hold for this plant and controller?**" in text
    for name in [*RUN_FIGURES, WORKSPACE_FIGURE, STUDY_FIGURE, GAIN_RULE_FIGURE,
                 FRAMES_FIGURE]:
        assert f']({name})' in text, name
    for unit in ('[mrad]', '[N·m]', '[deg]', '[mm]', 'Hz'):
        assert unit in text
    for claim in ('**Claim: under a nonlinear disturbance', '**Claim: the integral term',
                  '**Claim: if the gain increases'):
        assert claim in text


def test_study_table_and_gain_limit(summary):
    study = summary['study']
    rows = {s['name']: s for s in study['scenarios']}
    assert list(rows) == [s.name for s in SCENARIOS]
    pd, pid = rows['disturbance, PD'], rows['disturbance, PID']
    assert np.all(np.array(pd['final_rad']) > np.array(pid['final_rad']))
    assert np.any(np.array(pd['final_rad']) > MISS_THRESHOLD)
    gain = study['gain_limit']
    assert abs(gain['simulated_hz'] - gain['analytic_hz']) < 1.0
    assert gain['configured_hz'] < gain['simulated_hz']


def test_workspace_boxes_mirror(summary):
    boxes = summary['workspace']['bounding_box']
    right, left = boxes['right'], boxes['left']
    np.testing.assert_allclose(right['extent_m'], left['extent_m'], atol=1e-12)
    np.testing.assert_allclose(right['min_m'][1], -left['max_m'][1], atol=1e-12)
    assert summary['workspace']['samples_per_leg'] == WORKSPACE_SAMPLES


def _toe_jacobian_fd(robot: Robot, q: np.ndarray, leg: str, h: float = 1e-6) -> np.ndarray:
    """Linear toe Jacobian (3, 5) of one leg by central differences of the DH kinematics."""
    cols = []
    for i in range(5):
        dq = np.zeros(5)
        dq[i] = h
        cols.append((robot.fk(q + dq, leg)[:3, 3] - robot.fk(q - dq, leg)[:3, 3]) / (2 * h))
    return np.array(cols).T


def test_static_torques_hold_the_named_poses(summary):
    static = summary['static_torques']
    assert [p['name'] for p in static['poses']] == [p[0] for p in table_poses(load_config())]
    force = np.array(static['toe_force']['vector_N'])
    np.testing.assert_allclose(force, [0.0, 0.0, DEFAULT_TOE_FORCE])
    robot = Robot(load_config().robot)
    for pose in static['poses']:
        leg_q = np.radians(pose['q_deg'])
        q = np.tile(leg_q, 2)
        np.testing.assert_allclose(pose['gravity_only_Nm'], robot.gravity(q), atol=1e-12)
        # Virtual work: the toe force adds -J^T F, J from finite differences of the DH chain.
        expected = np.concatenate([-_toe_jacobian_fd(robot, leg_q, leg).T @ force
                                   for leg in ('right', 'left')])
        np.testing.assert_allclose(np.array(pose['with_toe_force_Nm'])
                                   - np.array(pose['gravity_only_Nm']), expected, atol=1e-6)


# -- bad bags -------------------------------------------------------------------------------
def _copy_without_torque_terms(source: Path, target: Path) -> None:
    """Write a bag of the recorded run's state topics only (no torque_terms) with rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    (path,) = source.glob('*.mcap')
    with open(path, 'rb') as stream, \
            Writer(target, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for schema, channel, message in make_reader(stream).iter_messages():
            if channel.topic.lstrip('/') not in ('joint_states', 'desired_joint_states'):
                continue
            if channel.topic not in connections:
                connections[channel.topic] = writer.add_connection(
                    channel.topic, schema.name, typestore=store)
            writer.write(connections[channel.topic], message.log_time, message.data)


@pytest.fixture(params=['not a bag', 'missing topic', 'truncated', 'no such path'])
def bad_bag(request, recorded_bag, tmp_path) -> tuple[Path, str]:
    """Make a bad bag of each kind; return it and a word its error message must contain."""
    bag = tmp_path / 'bag'
    if request.param == 'not a bag':
        bag.mkdir()
        (bag / 'notes.txt').write_text('not a bag\n')
        return bag, 'not a rosbag2 bag'
    if request.param == 'missing topic':
        _copy_without_torque_terms(recorded_bag, bag)
        return bag, 'torque_terms'
    if request.param == 'truncated':
        shutil.copytree(recorded_bag, bag)
        (path,) = bag.glob('*.mcap')
        data = path.read_bytes()
        path.write_bytes(data[:len(data) // 2])
        return bag, str(bag)
    return tmp_path / 'missing', 'missing'


def test_bad_bag_gets_one_clear_line_and_keeps_earlier_files(bad_bag, report_dir, tmp_path):
    bag, word = bad_bag
    out = tmp_path / 'out'
    shutil.copytree(report_dir, out)
    before = _digest(out)
    proc = _report_cli(bag, '-o', out, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('biped_report: error: '), proc.stderr
    assert word in lines[0]
    assert 'Traceback' not in proc.stderr + proc.stdout
    assert _digest(out) == before, 'a bad bag changed or removed files of the earlier report'


@pytest.mark.parametrize('argv', [
    ['-o', 'out'],                                   # nothing to do
    ['bag'],                                         # no -o
    ['--workspace', '-o', 'out', '--samples', '0'],  # bad sample count
    ['--study', '-o', 'out', '--frobnicate'],        # unknown option
])
def test_bad_arguments_exit_2(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert report_main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('biped_report: error: ')
    assert not (tmp_path / 'out').exists()


# -- sections on their own ------------------------------------------------------------------
def test_workspace_alone_adds_to_an_existing_report(report_dir, tmp_path, capsys):
    out = tmp_path / 'out'
    shutil.copytree(report_dir, out)
    (out / WORKSPACE_FIGURE).unlink()
    assert report_main(['--workspace', '--samples', '2e4', '--seed', '3', '-o', str(out)]) == 0
    assert (out / WORKSPACE_FIGURE).is_file()
    merged = json.loads((out / SUMMARY_FILE).read_text())
    assert merged['workspace']['samples_per_leg'] == 20_000
    assert 'run' in merged and 'study' in merged, 'earlier sections were dropped'
    assert f']({FIG08})' in (out / REPORT_FILE).read_text()
    assert not [p for p in out.iterdir() if p.name.endswith('.tmp')]

    fresh = tmp_path / 'fresh'
    assert report_main(['--workspace', '--samples', '2e4', '-o', str(fresh)]) == 0
    written = {p.name for p in fresh.iterdir()}
    assert written == {WORKSPACE_FIGURE, FRAMES_FIGURE, SUMMARY_FILE, REPORT_FILE}
    alone = json.loads((fresh / SUMMARY_FILE).read_text())
    assert 'run' not in alone and 'static_torques' in alone


def test_run_info_states_mode_and_overrides(recorded_bag, tmp_path):
    info = tmp_path / 'run.json'
    info.write_text(json.dumps({'mode': 'realtime', 'real_time_factor': 1.0,
                                'duration': DURATION,
                                'overrides': ['torque_limit:=15.0', 'use_sim_time:=true']}))
    summary = build_report(tmp_path / 'out', read_inputs(bag=recorded_bag, run_info=info),
                           log=lambda _: None)
    assert summary['run']['mode'] == {'value': 'realtime', 'source': 'stated in the run info'}
    assert summary['parameters']['torque_limit_Nm'] == 15.0
    assert summary['run']['overrides_ignored'] == ['use_sim_time:=true']
    assert summary['run']['run_info']['real_time_factor'] == 1.0


def test_the_launcher_writes_the_run_info_the_report_reads(recorded_bag, tmp_path):
    info, path = read_run_info(recorded_bag)
    assert path == recorded_bag / RUN_INFO_FILE
    assert set(info) == {'mode', 'duration', 'params_file', 'overrides'}
    assert info['duration'] == DURATION
    again = write_run_info(tmp_path, mode=info['mode'], duration=info['duration'],
                           params_file=Path(info['params_file']), overrides=info['overrides'])
    assert again.read_text() == path.read_text()


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / 'summary.json'
    target.write_text('old')

    def broken(tmp: Path) -> None:
        tmp.write_text('half')
        raise OSError('disk full')

    with pytest.raises(OSError):
        write_atomic(target, broken)
    assert target.read_text() == 'old'
    assert [p.name for p in tmp_path.iterdir()] == ['summary.json']
