"""
`ros2 launch` of the pipeline ends by itself, with launch's exit status; node parameters.

Checked with the real launch tools over a colcon install space. The issue's command
(``mode:=realtime end_time:=2.0``) ends when the plant reaches end_time, exit 0; a rejected
value (``mode:=fast``) or a node that fails at start-up ends the whole launch, exit 1, with no
node left running; the XML launch file does the same. Every node parameter is a launch
argument of its name: given ones reach the nodes, read back through their parameter services.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import pytest

from biped_control.config import NODE_SECTIONS, RobotDescription
from biped_control.params.node_set import (
    LAUNCH_ARGUMENTS, NODES, node_ros_arguments, parse_launch_arguments)
from helpers.ros2_processes import commands
from helpers.ros_harness import probe_node, wait_until
from helpers.ros_params import node_parameters

pytestmark = pytest.mark.timeout(300)

START_TIMEOUT = 90.0    # s (wall): three nodes importing on a shared 2-core machine
LAUNCH_FILES = ('biped.launch.py', 'biped.launch.xml')


def _xml_environment(env: dict[str, str]) -> dict[str, str]:
    """Return `env` with this venv on AMENT_PREFIX_PATH too (launch_xml looks itself up)."""
    return dict(env, AMENT_PREFIX_PATH=f"{env['AMENT_PREFIX_PATH']}{os.pathsep}{sys.prefix}")


def _left_running(session: int) -> list[str]:
    """Return the command lines of the live processes of session `session`."""
    found = []
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
            cmdline = (stat.parent / 'cmdline').read_text().replace('\0', ' ')
        except OSError:
            continue            # ended meanwhile
        if int(fields[3]) == session and fields[0] != 'Z':
            found.append(cmdline)
    return found


def _launch(env: dict[str, str], tmp_path: Path, launch_file: str, *arguments: str):
    """Run `ros2 launch biped_control <launch_file> arguments` to its end; (code, output)."""
    env = _xml_environment(env) if launch_file.endswith('.xml') else env
    with commands(tmp_path, env) as start:
        launch = start('ros2', 'launch', 'biped_control', launch_file, *arguments)
        try:
            code = launch.proc.wait(START_TIMEOUT + 30.0)
        except subprocess.TimeoutExpired:
            pytest.fail(f'ros2 launch {launch_file} {" ".join(arguments)} did not end by '
                        f'itself; output:\n{launch.log()[-4000:]}')
        left = _left_running(launch.proc.pid)
        output = launch.log()
    assert not left, f'left running after the launch ended: {left}\n{output[-3000:]}'
    return code, output


def test_every_node_parameter_is_a_launch_argument():
    names = {argument.name for argument in LAUNCH_ARGUMENTS}
    for cls in (RobotDescription, *NODE_SECTIONS.values()):
        assert {f.name for f in dataclasses.fields(cls)} <= names, cls.__name__
    assert 'use_sim_time' in names
    values = parse_launch_arguments(['base:=floating', 'motion:=sway', 'timestep:=0.002'])
    for spec in NODES:
        rules = node_ros_arguments(spec.executable, values)
        assert 'base:=floating' in rules, spec.executable
        assert ('motion:=sway' in rules) == (spec.executable == 'trajectory_planner')
        assert ('timestep:=0.002' in rules) == (spec.executable != 'trajectory_planner')


def test_a_recording_launch_has_the_plant_and_the_controller_wait_for_the_recorder():
    values = parse_launch_arguments(['record:=true'])
    for node in ('mujoco_plant', 'computed_torque_controller'):
        assert 'recorder:=bag_recorder' in node_ros_arguments(node, values), node
        assert not any('recorder' in rule for rule in node_ros_arguments(
            node, parse_launch_arguments([]))), node
    assert not any('recorder' in rule for rule in node_ros_arguments(
        'trajectory_planner', values))


@pytest.mark.slow
@pytest.mark.parametrize('launch_file', LAUNCH_FILES)
def test_the_launch_ends_at_end_time_with_exit_0(ros2_env, tmp_path, launch_file):
    code, output = _launch(ros2_env, tmp_path, launch_file, 'mode:=realtime', 'end_time:=2.0')
    assert code == 0, output[-4000:]
    assert 'end_time reached at t = 2.000 s' in output, output[-4000:]


@pytest.mark.slow
@pytest.mark.parametrize('launch_file', LAUNCH_FILES)
def test_a_rejected_value_ends_the_whole_launch(ros2_env, tmp_path, launch_file):
    code, output = _launch(ros2_env, tmp_path, launch_file, 'mode:=fast')
    assert code != 0, output[-4000:]
    assert "mode: must be one of lockstep, realtime, got 'fast'" in output, output[-4000:]


@pytest.mark.slow
def test_a_node_failing_at_start_up_ends_the_whole_launch(ros2_env, tmp_path):
    """A gain the schema allows but the controller's stability check refuses (its exit 2)."""
    code, output = _launch(ros2_env, tmp_path, 'biped.launch.py', 'natural_frequency_hz:=500.0')
    assert code != 0, output[-4000:]
    assert 'computed_torque_controller-2 exited with code 2' in output, output[-4000:]


@pytest.mark.slow
def test_launch_arguments_named_as_parameters_reach_their_nodes(ros2_env, tmp_path):
    given = {'computed_torque_controller': {'natural_frequency_hz': 5.0, 'damping_ratio': 0.8,
                                            'integral_gain': 2.0},
             'trajectory_planner': {'move_duration': 3.0},
             'mujoco_plant': {'mode': 'realtime', 'end_time': 1000.0}}
    arguments = [f'{name}:={value}' for values in given.values()
                 for name, value in values.items()]
    with commands(tmp_path, ros2_env) as start, probe_node('launch_arguments') as probe:
        launch = start('ros2', 'launch', 'biped_control', 'biped.launch.py', *arguments)
        names = {f'/{spec.executable}' for spec in NODES}
        wait_until(lambda: names <= {f"{ns.rstrip('/')}/{name}" for name, ns
                                     in probe.get_node_names_and_namespaces()},
                   START_TIMEOUT, f'the nodes {sorted(names)}')
        effective = {node: node_parameters(probe, f'/{node}') for node in given}
        assert launch.proc.poll() is None, launch.log()[-3000:]
    for node, values in given.items():
        assert {name: effective[node][name] for name in values} == values, node
