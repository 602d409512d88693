"""
Bad files end in one line, never a traceback: parameter files and bags.

A binary `--params-file` given to every node, to `bag_recorder` and to `biped_launch`; a
bag whose MCAP file was cut short beside its metadata.yaml, whose MCAP file was overwritten in
the middle, or whose metadata.yaml is random bytes or lacks a field, given to `biped_bag info`
and `play`. Truths: the processes' exit status and stderr, and the file names. Fails on the
code that let UnicodeDecodeError and mcap's RecordLengthLimitExceeded through as tracebacks
(and on a `biped_launch` whose line did not name the file).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest
from helpers.ros_harness import REPO

from biped_control.yaml_file import YamlFileError, read_yaml
from test_bag_tool import write_bag

pytestmark = pytest.mark.timeout(120)

#: Every executable that takes --params-file, as `python -m` modules.
NODES = {
    'trajectory_planner': 'biped_control.ros.planner_node',
    'computed_torque_controller': 'biped_control.ros.controller_node',
    'mujoco_plant': 'biped_sim.plant_node',
    'bag_recorder': 'biped_control.cli.bag_recorder',
}
#: Bytes that are not UTF-8 from the first one (0xa9 cannot start a character).
BINARY = bytes([0xa9]) + os.urandom(4000)


def _run(module: str, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', module, *args], cwd=REPO,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=timeout)


def _one_line(proc: subprocess.CompletedProcess) -> str:
    """Return the one stderr line of a failed run (no traceback anywhere)."""
    assert 'Traceback' not in proc.stdout + proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


# -- read_yaml ------------------------------------------------------------------------------

def test_read_yaml_names_the_file_and_the_problem(tmp_path):
    binary, nul, broken = tmp_path / 'binary.yaml', tmp_path / 'nul.yaml', tmp_path / 'b.yaml'
    binary.write_bytes(BINARY)
    nul.write_bytes(b'a: 1\nb: \x00\n')
    broken.write_text('a: [1,\n')
    cases = [
        (tmp_path / 'missing.yaml', 'missing.yaml: cannot read parameter file (No such file or '
                                    'directory)'),
        (tmp_path, f'{tmp_path}: cannot read parameter file (Is a directory)'),
        (binary, 'binary.yaml: not a parameter file: not UTF-8 text (byte 0xa9 at offset 0)'),
        (nul, 'nul.yaml: not valid YAML at character 8 (special characters are not allowed)'),
        (broken, 'b.yaml: not valid YAML at line 2 ('),
    ]
    for path, words in cases:
        with pytest.raises(YamlFileError) as caught:
            read_yaml(path, 'parameter file')
        message = str(caught.value)
        assert words in message and message.startswith(str(path)), message
        assert '\n' not in message


# -- parameter files ------------------------------------------------------------------------

@pytest.mark.parametrize('name', sorted(NODES))
def test_a_binary_params_file_is_one_line_and_exit_2_in_every_node(tmp_path, name):
    path = tmp_path / 'binary.yaml'
    path.write_bytes(BINARY)
    extra = ['-o', str(tmp_path / 'bag')] if name == 'bag_recorder' else []
    proc = _run(NODES[name], *extra, '--ros-args', '--params-file', str(path))
    assert proc.returncode == 2, proc.stderr
    assert _one_line(proc) == (f'[FATAL] parameter error: {path}: not a parameter file: not '
                               'UTF-8 text (byte 0xa9 at offset 0)')


def test_a_binary_params_file_is_one_line_naming_it_in_biped_launch(tmp_path):
    path = tmp_path / 'binary.yaml'
    path.write_bytes(BINARY)
    proc = _run('biped_control.cli.launch', '--params-file', str(path))
    assert proc.returncode == 2, proc.stderr
    line = _one_line(proc)
    assert line.startswith('biped_launch: error: ') and (
        f'{path}: not a parameter file: not UTF-8 text (byte 0xa9 at offset 0)' in line), line
    assert proc.stdout == ''                      # nothing was started


def test_the_recorder_names_a_bad_ros_argument_in_one_line(tmp_path):
    proc = _run(NODES['bag_recorder'], '-o', str(tmp_path / 'bag'), '--ros-args', '-r',
                'not a rule')
    assert proc.returncode == 2, proc.stderr
    assert _one_line(proc).startswith('[FATAL] bad ROS arguments: ')


# -- bags -----------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def good_bag(tmp_path_factory):
    """Give a finished bag of 400 states and 400 strings (the writer the recorder uses)."""
    path = tmp_path_factory.mktemp('bags') / 'good'
    write_bag(path)
    return path


def _copy(good_bag, tmp_path, name: str):
    bag = tmp_path / name
    shutil.copytree(good_bag, bag)
    return bag, next(bag.glob('*.mcap'))


def _bag(*args: str) -> subprocess.CompletedProcess:
    return _run('biped_control.cli.bag', *args, timeout=90.0)


def test_play_refuses_a_cut_mcap_beside_its_metadata_and_info_warns(good_bag, tmp_path):
    bag, mcap = _copy(good_bag, tmp_path, 'cut')
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    played = _bag('play', str(bag))
    assert played.returncode == 1, played.stderr
    assert _one_line(played) == (
        f'biped_bag: error: {mcap}: not a finished MCAP file (no footer: cut short, or its '
        f'recorder was killed); `biped_bag reindex {bag}` keeps its complete chunks and '
        'rewrites metadata.yaml')
    info = _bag('info', str(bag))
    assert info.returncode == 0 and 'Messages:          800' in info.stdout, info.stderr
    assert _one_line(info).startswith(f'biped_bag: warning: {mcap}: not a finished MCAP file')
    # What the line says to do works: the reindexed bag plays.
    assert _bag('reindex', str(bag)).returncode == 0
    assert _bag('play', str(bag), '--rate', '100').returncode == 0


def test_play_names_an_mcap_overwritten_in_the_middle(good_bag, tmp_path):
    bag, mcap = _copy(good_bag, tmp_path, 'overwritten')
    data = bytearray(mcap.read_bytes())
    third = len(data) // 3
    data[third:third + 2000] = b'\xff' * 2000
    mcap.write_bytes(bytes(data))
    played = _bag('play', str(bag), '--rate', '100')
    assert played.returncode == 1, played.stderr
    assert 'Traceback' not in played.stderr, played.stderr
    # Found while playing: after the line that says what plays, one line says what broke.
    *_, playing, error = played.stderr.strip().splitlines()
    assert '[biped_bag_play]: playing 800 messages' in playing, played.stderr
    assert error.startswith(f'biped_bag: error: {mcap}: not a readable MCAP file ('), error


@pytest.mark.parametrize('content, problem', [
    (BINARY, 'not a bag metadata.yaml: not UTF-8 text (byte 0xa9 at offset 0)'),
    (b'rosbag2_bagfile_information: [1, 2', 'not valid YAML at line 1'),
    (b'just text', "no 'rosbag2_bagfile_information' in the file"),
    (b'rosbag2_bagfile_information: {starting_time: {nanoseconds_since_epoch: 0}, '
     b'duration: {nanoseconds: 1}, message_count: many}',
     'message_count: expected an integer, got str'),
])
def test_a_bad_metadata_yaml_is_one_line_in_info_and_play(good_bag, tmp_path, content, problem):
    bag, _ = _copy(good_bag, tmp_path, 'bad_metadata')
    (bag / 'metadata.yaml').write_bytes(content)
    for command in ('info', 'play'):
        proc = _bag(command, str(bag))
        assert proc.returncode == 1, proc.stderr
        line = _one_line(proc)
        assert line.startswith(f'biped_bag: error: {bag / "metadata.yaml"}: {problem}'), line
        assert line.endswith(f'run `biped_bag reindex {bag}`'), line
