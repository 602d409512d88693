"""
End to end: the three nodes as separate processes over Fast DDS, launched and recorded.

The bag is read back with the independent `mcap` reader and ROS's own deserializer; the
pipeline must reproduce the in-process closed loop, give one `joint_states` per step and be
deterministic. Every process is ended, also when a test fails.
"""

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control import load_config
from biped_control.ros.interface import PIPELINE_TOPICS
from biped_control.scenarios import paper_sweep
from biped_sim import run_closed_loop
from helpers import REPO
from helpers.ros_harness import processes

DURATION = 6.0   # s of sim time: the 5 s sweep and 1 s of hold
STEPS = 6000
MESSAGE_TYPES = {'sensor_msgs/msg/JointState': JointState,
                 'std_msgs/msg/Float64MultiArray': Float64MultiArray,
                 'rosgraph_msgs/msg/Clock': Clock}


def _launch(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Run biped_launch; past `timeout` it gets Ctrl-C (it stops its nodes), then fail."""
    proc = subprocess.Popen([sys.executable, '-m', 'biped_control.cli.launch', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        raise AssertionError(f'biped_launch {" ".join(args)} did not end within {timeout} s:\n'
                             f'{out[-3000:]}{err[-3000:]}')
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _read_bag(bag: Path) -> dict[str, list]:
    """Topic (relative name) -> [(schema name, raw CDR bytes)] via the mcap library only."""
    files = list(bag.glob('*.mcap'))
    assert len(files) == 1, f'expected one MCAP file in {bag}, found {files}'
    out: dict[str, list] = {}
    with open(files[0], 'rb') as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            out.setdefault(channel.topic.lstrip('/'), []).append((schema.name, message.data))
    return out


def _decode(messages: list) -> list:
    return [deserialize_message(data, MESSAGE_TYPES[schema]) for schema, data in messages]


def _stamp(msg: JointState) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """Two lockstep runs of the paper's sweep, each recorded: (result, bag topics) x 2."""
    runs = []
    for k in range(2):
        bag = tmp_path_factory.mktemp(f'run{k}') / 'bag'
        result = _launch('--duration', str(DURATION), '--record', str(bag))
        assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
        runs.append((result, _read_bag(bag)))
    return runs


def test_every_pipeline_topic_is_recorded_with_its_type(recorded):
    _, topics = recorded[0]
    for topic, msgtype in PIPELINE_TOPICS.items():
        topic = topic.lstrip('/')
        assert topic in topics, f'{topic} missing from the bag: {sorted(topics)}'
        assert {schema for schema, _ in topics[topic]} == {msgtype}


def test_one_joint_state_per_step(recorded):
    _, topics = recorded[0]
    states = _decode(topics['joint_states'])
    stamps = np.array([_stamp(m) for m in states])
    assert len(states) == STEPS + 1
    np.testing.assert_allclose(stamps, np.arange(STEPS + 1) * 1e-3, atol=1e-9)
    assert len(topics['desired_joint_states']) == STEPS + 1
    assert len(topics['effort_commands']) >= STEPS
    assert len(topics['torque_terms']) == len(topics['desired_joint_states'])


def test_tracking_error_from_the_bag(recorded):
    _, topics = recorded[0]
    states = {_stamp(m): np.array(m.position) for m in _decode(topics['joint_states'])}
    desired = _decode(topics['desired_joint_states'])
    err = np.array([np.array(m.position) - states[_stamp(m)] for m in desired])
    max_err = np.max(np.abs(err), axis=0)
    assert np.all(max_err < 1e-3), max_err


def test_pipeline_reproduces_the_in_process_loop(recorded):
    _, topics = recorded[0]
    q = np.array([m.position for m in _decode(topics['joint_states'])])
    config = load_config()
    reference = run_closed_loop(paper_sweep(config.robot, config.planner), DURATION, config=config)
    np.testing.assert_allclose(q, reference.q, rtol=0, atol=1e-12)


def test_lockstep_runs_are_deterministic(recorded):
    (_, first), (_, second) = recorded
    assert [data for _, data in first['joint_states']] == \
        [data for _, data in second['joint_states']]


def test_launch_reports_the_real_time_factor_and_the_bag(recorded):
    result, _ = recorded[0]
    assert re.search(r'real-time factor \d+\.\d+', result.stdout), result.stdout[-2000:]
    assert 'bag written to' in result.stdout


@pytest.mark.serial
def test_realtime_mode_holds_real_time(tmp_path):
    bag = tmp_path / 'bag'
    start = time.monotonic()
    result = _launch('-p', 'mode:=realtime', '--duration', '2.0', '--record', str(bag))
    wall = time.monotonic() - start
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert wall > 2.0
    factors = [float(x) for x in re.findall(r'real-time factor (\d+\.\d+)', result.stdout)]
    # Paced on the wall clock: near 1 (four processes share two cores here, so a loaded
    # machine lags a little; a stall longer than 0.5 s is slipped and logged).
    assert factors and factors[-1] < 1.1, result.stdout[-2000:]
    assert factors[-1] > 0.75 or 'slipping' in result.stdout, result.stdout[-2000:]
    topics = _read_bag(bag)
    states = {_stamp(m): np.array(m.position) for m in _decode(topics['joint_states'])}
    desired = _decode(topics['desired_joint_states'])
    err = np.array([np.array(m.position) - states[_stamp(m)] for m in desired
                    if _stamp(m) in states])
    # Realtime applies the latest command: the plant stepped at 1 kHz on its own clock and
    # the controller answered states while it ran (the freshest one when it fell behind).
    # How well that tracks depends on the loop's latency on this machine (a benchmark's
    # figure, not a test's); here the loop must only stay closed and stable.
    assert len(states) == 2001
    assert len(err) > 200
    assert np.all(np.isfinite(err)) and np.max(np.abs(err)) < 2.0, np.max(np.abs(err), axis=0)


def test_a_bad_parameter_ends_the_launch_before_anything_starts():
    result = _launch('-p', 'mode:=fast', '--duration', '1.0', timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "biped_launch: error: mujoco_plant: mode: must be one of lockstep, realtime, got "
        "'fast' (from -p mode:=fast)"]
    assert result.stdout == ''


def test_bad_launch_arguments_exit_2(tmp_path):
    broken = tmp_path / 'broken.yaml'
    broken.write_text((REPO / 'config' / 'biped.yaml').read_text().replace(
        'link_masses: [5.0, 3.0, 2.0, 1.0, 0.5]', 'link_masses: [5.0, 3.0, 2.0, 1.0]'))
    result = _launch('--params-file', str(broken))
    assert result.returncode == 2 and 'link_masses' in result.stderr
    assert _launch('--duration', '-1').returncode == 2
    assert _launch('-p', 'mode=realtime').returncode == 2


def test_topic_echo_prints_a_joint_state_from_the_plant(tmp_path):
    with processes(tmp_path) as start:
        start('biped_sim.plant_node', '--ros-args', '--params-file',
              str(REPO / 'config' / 'biped.yaml'), '-p', 'controller_wait:=0.0')
        echo = subprocess.run([sys.executable, '-m', 'biped_control.cli.topic_echo',
                               'joint_states', '--once', '--timeout', '20'],
                              capture_output=True, text=True, timeout=60, cwd=REPO)
    assert echo.returncode == 0, echo.stderr
    assert re.search(r'^name:\n- right_hip_pitch\n', echo.stdout, re.MULTILINE), echo.stdout
    assert 'position:' in echo.stdout and 'stamp:' in echo.stdout
    assert echo.stdout.rstrip().endswith('---')


def test_stopping_the_controller_and_restarting_it_resumes_tracking(tmp_path):
    params = ['--ros-args', '--params-file', str(REPO / 'config' / 'biped.yaml')]
    with processes(tmp_path) as start:
        start('biped_control.ros.planner_node', *params)
        controller = start('biped_control.ros.controller_node', *params)
        plant = start('biped_sim.plant_node', *params, '-p', 'command_timeout:=0.05',
                      '-p', 'controller_loss:=passive')
        plant.wait_for_log('real-time factor', timeout=30)
        assert controller.stop() == 0
        plant.wait_for_log('no controller matched: passive dynamics (zero torque + damping)',
                           timeout=20)
        start('biped_control.ros.controller_node', *params)
        plant.wait_for_log('controller matched: lockstep', timeout=30)
        # After the restart the controller tracks the plan's final hold again.
        time.sleep(3.0)
        state = subprocess.run(
            [sys.executable, '-m', 'biped_control.cli.topic_echo', 'joint_states', '--once',
             '--field', 'position', '--timeout', '20'],
            capture_output=True, text=True, timeout=60, cwd=REPO)
    config = load_config()
    goal = paper_sweep(config.robot, config.planner).goal
    position = np.array([float(v) for v in re.findall(r'-?\d+\.\d+(?:e-?\d+)?', state.stdout)])
    assert position.shape == (10,), state.stdout
    np.testing.assert_allclose(position, goal, atol=1e-3)


def test_launch_file_names_installed_executables():
    from biped_control.params.node_set import NODES, RECORDER
    source = (REPO / 'launch' / 'biped.launch.py').read_text()
    executables = {spec.executable for spec in (*NODES, RECORDER)}
    setup = (REPO / 'setup.py').read_text()
    declared = set(re.findall(r"'(\w+) = [\w.]+:\w+'", setup))
    assert executables == {'trajectory_planner', 'computed_torque_controller', 'mujoco_plant',
                           'bag_recorder'}
    assert executables <= declared
    assert 'biped_control.params.node_set' in source
    compile(source, 'biped.launch.py', 'exec')
