"""
One node set for both launchers, and a launcher that never loses a bag or hides a failure.

`biped_launch` and the launch file under the real `ros2 launch` start the set from the same
launch arguments; every node's effective parameters, read through its own parameter services,
must be the same both ways and must carry the launch arguments. Faults are injected from
outside: SIGKILL of the launcher (the bag must still be closed, read back by the independent
`rosbags` reader), a recorder that cannot write its bag's metadata, a node killed mid-run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

from biped_control.params.node_set import NODES, RECORDER
from helpers import REPO
from helpers.ros2_processes import commands
from helpers.ros_harness import probe_node, processes, wait_until
from helpers.ros_params import node_parameters

pytestmark = pytest.mark.slow
LAUNCH = 'biped_control.cli.launch'
#: Launch arguments that differ from every file's values: today's files say lockstep, 0.
ARGUMENTS = ('mode:=realtime', 'end_time:=1000.0')
START_TIMEOUT = 90.0    # s (wall): three nodes importing on a shared 2-core machine


def _effective_parameters(probe) -> dict[str, dict]:
    """Every node's parameters, once all three answer."""
    return {spec.executable: node_parameters(probe, f'/{spec.executable}') for spec in NODES}


def _wait_for_nodes(probe) -> None:
    names = {f'/{spec.executable}' for spec in NODES}

    def up() -> bool:
        found = {f"{ns.rstrip('/')}/{name}" for name, ns in probe.get_node_names_and_namespaces()}
        return names <= found
    wait_until(up, START_TIMEOUT, f'the nodes {sorted(names)}')


def test_both_launchers_give_every_node_the_same_parameters(ros2_env, tmp_path):
    runs = {}
    with probe_node('launch_probe') as probe:
        for way, argv in (('ros2 launch', ['ros2', 'launch', 'biped_control',
                                           'biped.launch.py', *ARGUMENTS]),
                          ('biped_launch', [sys.executable, '-m', LAUNCH, *ARGUMENTS])):
            with commands(tmp_path, ros2_env) as start:
                launched = start(*argv)
                _wait_for_nodes(probe)
                runs[way] = _effective_parameters(probe)
                assert launched.proc.poll() is None, launched.log()
            wait_until(lambda: not {f'/{s.executable}' for s in NODES} & {
                f"{ns.rstrip('/')}/{n}" for n, ns in probe.get_node_names_and_namespaces()},
                30.0, 'the first set to leave the graph')
    plant = runs['ros2 launch']['mujoco_plant']
    assert plant['mode'] == 'realtime' and plant['end_time'] == 1000.0
    for spec in NODES:
        assert runs['ros2 launch'][spec.executable] == runs['biped_launch'][spec.executable], (
            spec.executable)


def test_ros2_launch_arguments_take_effect(ros2_env, tmp_path):
    """The issue's command: the plant runs realtime and stops stepping at 2 s of sim time."""
    with commands(tmp_path, ros2_env) as start:
        launched = start('ros2', 'launch', 'biped_control', 'biped.launch.py',
                         'mode:=realtime', 'end_time:=2.0')
        log = launched.wait_for_log('end_time reached at t = 2.000 s', timeout=START_TIMEOUT)
    assert 'realtime mode, timestep' in log, log


def test_robot_state_publisher_where_it_is_missing_is_said(ros2_env, tmp_path):
    """robot_state_publisher has no wheel: asked for, the launch says so and runs the set."""
    prefixes = ros2_env['AMENT_PREFIX_PATH'].split(os.pathsep)
    if any((Path(p) / 'share' / 'robot_state_publisher').is_dir() for p in prefixes):
        pytest.skip('robot_state_publisher is installed here: this checks the case without')
    with commands(tmp_path, ros2_env) as start:
        launched = start('ros2', 'launch', 'biped_control', 'biped.launch.py',
                         'robot_state_publisher:=true', 'end_time:=0.5')
        log = launched.wait_for_log('end_time reached', timeout=START_TIMEOUT)
    assert 'robot_state_publisher is not installed: not started' in log, log


@pytest.mark.parametrize('rule, line', [
    ('natural_frequncy_hz:=5.0', 'natural_frequncy_hz: unknown parameter of the package '
                                 '(-p natural_frequncy_hz:=5.0); did you mean '
                                 'natural_frequency_hz?'),
    ('natural_frequency_hz:=abc', "computed_torque_controller: natural_frequency_hz: expected "
                                  "a number or a list of one per joint, got 'abc' (from -p "
                                  "natural_frequency_hz:=abc)"),
    ('timestep:=abc', "timestep: expected a number, got 'abc' (from -p timestep:=abc)"),
], ids=['typo', 'gain', 'timestep'])
def test_biped_launch_refuses_a_bad_parameter_before_starting(rule, line):
    proc = subprocess.run([sys.executable, '-m', LAUNCH, '-p', rule], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('biped_launch: error: '), lines
    assert line in lines[0] and proc.stdout == ''


def test_a_node_refusing_its_parameters_at_start_up_makes_the_launch_exit_2():
    """Gains the schema allows but the controller's stability check refuses (exit 2)."""
    proc = subprocess.run([sys.executable, '-m', LAUNCH, '--duration', '1', '-p',
                           'natural_frequency_hz:=500.0'], cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert 'computed_torque_controller died (exit code 2)' in proc.stderr, proc.stderr


def _children(pid: int) -> list[int]:
    """Return the pids of the direct children of `pid` (every thread's)."""
    found = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        found += [int(c) for c in (task / 'children').read_text().split()]
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = Path(f'/proc/{pid}/status')
    return status.exists() and 'State:\tZ' not in status.read_text()


def _describe(pid: int) -> str:
    """Return a process's command line, signal masks and each thread's wait channel."""
    proc = Path(f'/proc/{pid}')
    lines = [proc.joinpath('cmdline').read_text().replace('\0', ' ')]
    lines += [line for line in proc.joinpath('status').read_text().splitlines()
              if line.startswith(('State', 'SigBlk', 'SigIgn', 'SigCgt', 'SigPnd', 'ShdPnd'))]
    for task in sorted(proc.glob('task/*')):
        lines.append(f"  {task.joinpath('comm').read_text().strip()}: "
                     f"{task.joinpath('wchan').read_text().strip()}")
    return '\n'.join(lines)


def test_a_killed_launcher_still_leaves_a_closed_bag(tmp_path):
    bag = tmp_path / 'bag'
    children: list[int] = []
    with processes(tmp_path) as start:
        launch = start(LAUNCH, '--duration', '1000', '--record', str(bag))
        try:
            launch.wait_for_log('real-time factor', timeout=START_TIMEOUT)
            children = _children(launch.proc.pid)
            assert len(children) == 1 + len(NODES), children
            launch.proc.kill()
            try:
                wait_until(lambda: not any(_alive(pid) for pid in children), 30.0,
                           'every child to end after its launcher was killed')
            except AssertionError as err:
                raise AssertionError(f'{err}; still running:\n' + '\n'.join(
                    _describe(pid) for pid in children if _alive(pid))) from None
        finally:
            for pid in children:
                if _alive(pid):
                    os.kill(pid, signal.SIGKILL)
    assert (bag / 'metadata.yaml').is_file(), sorted(p.name for p in bag.iterdir())
    with Reader(bag) as reader:
        counts = {c.topic.lstrip('/'): c.msgcount for c in reader.connections}
    assert counts.get('joint_states', 0) > 100, counts


def test_a_recorder_that_fails_is_named_and_its_bag_not_reported(tmp_path):
    """The bag's metadata.yaml cannot be written (a directory is in the way): exit 1, named."""
    bag = tmp_path / 'bag'
    proc = subprocess.Popen([sys.executable, '-m', LAUNCH, '--duration', '3', '--record',
                             str(bag)], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        wait_until(bag.is_dir, START_TIMEOUT, 'the recorder to create its bag')
        metadata = bag / 'metadata.yaml'
        metadata.unlink(missing_ok=True)
        metadata.mkdir()
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1, out[-2000:] + err[-2000:]
    assert 'bag written' not in out
    lines = [line for line in err.splitlines() if line.startswith('biped_launch: error:')]
    assert len(lines) == 1 and RECORDER.executable in lines[0], err[-2000:]
    assert not (bag / 'run.json').exists()


def test_a_node_killed_mid_run_stops_the_launch_with_its_last_lines(tmp_path):
    with processes(tmp_path) as start:
        launch = start(LAUNCH, '--duration', '1000')
        launch.wait_for_log('real-time factor', timeout=START_TIMEOUT)
        plant = next(pid for pid in _children(launch.proc.pid)
                     if 'plant_node' in Path(f'/proc/{pid}/cmdline').read_text())
        os.kill(plant, signal.SIGKILL)
        deadline = time.monotonic() + 30.0
        while launch.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        log = launch.log()
    assert launch.proc.returncode == 1, log[-2000:]
    assert f'mujoco_plant died (exit code {-signal.SIGKILL})' in log


def _installed(env: dict[str, str], executable: str) -> Path:
    """Return the colcon-installed script `executable` of the package (what ros2 run runs)."""
    for prefix in env['AMENT_PREFIX_PATH'].split(os.pathsep):
        script = Path(prefix) / 'lib' / 'biped_control' / executable
        if script.is_file():
            return script
    raise AssertionError(f'{executable} is not installed under AMENT_PREFIX_PATH')


def _loaded(pid: int, library: str) -> bool:
    """Return whether process `pid` has mapped a file whose path contains `library`."""
    try:
        return library in Path(f'/proc/{pid}/maps').read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False


#: When Ctrl-C comes: once the process has loaded this (it is then importing the heavy
#: stack, or in rclpy's start-up), or for the launcher once it has started this many
#: children (they are importing). Not earlier: the script wrapper colcon generates spends
#: its first moments in importlib.metadata, before any code of the package runs.
STAGES = {'numpy': '_multiarray_umath', 'rclpy': '_rclpy_pybind11'}


@pytest.mark.parametrize('stage', sorted(STAGES))
@pytest.mark.parametrize('executable', [spec.executable for spec in NODES])
def test_ctrl_c_while_a_node_starts_is_quiet(ros2_env, tmp_path, executable, stage):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) while still starting."""
    code, output = _interrupt(ros2_env, tmp_path, executable,
                              lambda pid: _loaded(pid, STAGES[stage]))
    assert 'Traceback' not in output and 'KeyboardInterrupt' not in output, output
    assert code in (0, 130), output


@pytest.mark.parametrize('children', [1, len(NODES)])
def test_ctrl_c_while_the_launcher_starts_is_quiet(ros2_env, tmp_path, children):
    """
    Ctrl-C while the launcher starts its children: they end quietly, it says 130.

    The run had not begun (the plant's t = 0 comes after its imports), however many of the
    children were started when the signal landed.
    """
    code, output = _interrupt(ros2_env, tmp_path, 'biped_launch',
                              lambda pid: len(_children(pid)) >= children)
    assert 'Traceback' not in output and 'KeyboardInterrupt' not in output, output
    assert 'did not end cleanly' not in output and 'died' not in output, output
    assert code == 130, output


def _default_sigint() -> None:
    """Give SIGINT its default disposition (in the child, before exec)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt(env: dict[str, str], tmp_path: Path, executable: str, ready) -> tuple[int, str]:
    """Start the installed `executable`, SIGINT its group once `ready(pid)`; (code, output)."""
    log = tmp_path / 'out.log'
    with open(log, 'wb') as out:
        # SIGINT at its default, as in a terminal's foreground job: a background job of a
        # non-interactive shell (``make test &`` in a script) starts with SIGINT ignored, and
        # a process keeps what it inherits (the tests would see a node that rightly ignores
        # the signal).
        proc = subprocess.Popen([str(_installed(env, executable))], env=env, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True,
                                preexec_fn=_default_sigint)
        try:
            wait_until(lambda: ready(proc.pid) or proc.poll() is not None, START_TIMEOUT,
                       f'{executable} to reach the stage')
            os.killpg(proc.pid, signal.SIGINT)
            code = proc.wait(30)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    return code, log.read_text(errors='replace')
