"""
Every setting takes effect, from every source, in one order, or the node refuses to start.

The pure resolution (:mod:`biped_control.params.sources`) against hand-written files and
command lines; then real nodes over Fast DDS, their effective parameters read back through
their own parameter services, and the real `ros2 param describe` and `ros2 run`.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from biped_control.config import NODE_SECTIONS, RobotDescription, default_config_path
from biped_control.params.sources import (
    ParameterError, Rule, build_checked, matches, parse_command_line, resolve)
from biped_control.contracts.topics import TERM_NAMES
from helpers import REPO
from helpers.ros_harness import probe_node, processes
from helpers.ros_params import node_parameters

CONTROLLER = 'computed_torque_controller'
MODULES = {'trajectory_planner': 'biped_control.ros.planner_node',
           CONTROLLER: 'biped_control.ros.controller_node',
           'mujoco_plant': 'biped_sim.plant_node'}
INSTALLED = default_config_path()


def _file(tmp_path: Path, name: str, sections: dict) -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(
        {key: {'ros__parameters': body} for key, body in sections.items()}))
    return path


def _resolve(argv: list[str], kind: str = CONTROLLER, fqn: str | None = None) -> dict:
    return resolve(parse_command_line(['exe', *argv]), kind, fqn or f'/{kind}').values


# -- the command line -----------------------------------------------------------------------

def test_parameter_sources_are_taken_out_and_the_rest_left_to_rcl():
    line = parse_command_line(['exe', '--help', '--ros-args', '-r', '__ns:=/r1',
                               '--params-file', 'a.yaml', '-p', 'x:=1.5', '--param',
                               'ctc:mode:=[1, 2]', '--log-level', 'debug', '--', '-p', 'y'])
    assert line.params_files == (Path('a.yaml'),)
    assert line.rules == (Rule(None, 'x', 1.5, 'x:=1.5'),
                          Rule('ctc', 'mode', [1, 2], 'ctc:mode:=[1, 2]'))
    assert line.rcl_args == ('exe', '--help', '--ros-args', '-r', '__ns:=/r1',
                             '--log-level', 'debug', '--', '-p', 'y')
    assert line.help
    assert not parse_command_line(['exe', '--ros-args', '--help']).help


@pytest.mark.parametrize('argv, message', [
    (['-p', 'natural_frequency_hz'], 'expected NAME:=VALUE'),
    (['-p', 'natural_frequency_hz:='], 'natural_frequency_hz: no value given'),
    (['-p'], '-p: expected a value'),
    (['--params-file'], '--params-file: expected a value'),
])
def test_malformed_rules_are_one_line(argv, message):
    with pytest.raises(ParameterError, match=message):
        parse_command_line(['exe', '--ros-args', *argv])


@pytest.mark.parametrize('name, fqn, expected', [
    ('/**', '/computed_torque_controller', True),
    ('/**', '/r1/a/computed_torque_controller', True),
    ('computed_torque_controller', '/computed_torque_controller', True),
    ('computed_torque_controller', '/r1/computed_torque_controller', False),
    ('/r1/computed_torque_controller', '/r1/computed_torque_controller', True),
    ('/r1/*', '/r1/computed_torque_controller', True),
    ('/*', '/r1/computed_torque_controller', False),
    ('/**/computed_torque_controller', '/r1/computed_torque_controller', True),
    ('/**/computed_torque_controller', '/computed_torque_controller', True),
    ('/r1/computed_*', '/r1/computed_torque_controller', True),
    ('/r2/computed_torque_controller', '/r1/computed_torque_controller', False),
])
def test_section_names_match_as_in_rcl(name, fqn, expected):
    assert matches(name, fqn) is expected


# -- the order of the sources ---------------------------------------------------------------

def test_without_any_source_the_installed_file_holds():
    values = _resolve([])
    installed = yaml.safe_load(INSTALLED.read_text())
    assert values['use_sim_time'] is installed['/**']['ros__parameters']['use_sim_time'] is False
    assert values['natural_frequency_hz'] == installed[CONTROLLER]['ros__parameters'][
        'natural_frequency_hz']


def test_a_later_file_wins_even_under_the_wildcard(tmp_path):
    """The launch_ros case: biped.yaml's node section, then launch arguments under `/**`."""
    launch_args = _file(tmp_path, 'launch_params.yaml',
                        {'/**': {'mode': 'realtime', 'end_time': 2.0}})
    values = _resolve(['--ros-args', '--params-file', str(INSTALLED), '--params-file',
                       str(launch_args)], 'mujoco_plant')
    assert values['mode'] == 'realtime' and values['end_time'] == 2.0


def test_within_a_file_the_node_section_beats_the_wildcard(tmp_path):
    one = _file(tmp_path, 'one.yaml', {CONTROLLER: {'damping_ratio': 0.7},
                                       '/**': {'damping_ratio': 0.5}})
    assert _resolve(['--ros-args', '--params-file', str(one)])['damping_ratio'] == 0.7


def test_rules_beat_files_under_any_name_and_namespace(tmp_path):
    ns = _file(tmp_path, 'ns.yaml', {'/r1/computed_torque_controller': {'damping_ratio': 0.7}})
    argv = ['--ros-args', '-r', '__ns:=/r1', '--params-file', str(INSTALLED),
            '--params-file', str(ns), '-p', 'natural_frequency_hz:=5.0']
    values = _resolve(argv, fqn='/r1/computed_torque_controller')
    assert values['natural_frequency_hz'] == 5.0 and values['damping_ratio'] == 0.7
    aimed = _resolve(['--ros-args', '-p', 'ctc2:natural_frequency_hz:=4.0', '-p',
                      'other:natural_frequency_hz:=3.0'], fqn='/ctc2')
    assert aimed['natural_frequency_hz'] == 4.0
    later = _resolve(['--ros-args', '-p', 'natural_frequency_hz:=4.0', '-p',
                      'natural_frequency_hz:=6'])
    assert later['natural_frequency_hz'] == 6


def test_unknown_names_are_refused_with_the_nearest_known_one(tmp_path):
    with pytest.raises(ParameterError, match=r'^natural_frequncy_hz: unknown parameter .*'
                       r'did you mean natural_frequency_hz\?$'):
        _resolve(['--ros-args', '-p', 'natural_frequncy_hz:=5.0'])
    # A wildcard rule may name another node's parameter; a rule aimed at this node may not.
    assert _resolve(['--ros-args', '-p', 'mode:=realtime'])['natural_frequency_hz'] == 10.0
    with pytest.raises(ParameterError, match='mode: unknown parameter of /computed_torque_'
                                             'controller'):
        _resolve(['--ros-args', '-p', 'computed_torque_controller:mode:=realtime'])
    section = _file(tmp_path, 'typo.yaml', {CONTROLLER: {'dampingratio': 1.0}})
    with pytest.raises(ParameterError, match='dampingratio: .*did you mean damping_ratio'):
        _resolve(['--ros-args', '--params-file', str(section)])


def test_bad_values_name_the_parameter_the_value_and_the_source(tmp_path):
    resolved = resolve(parse_command_line(
        ['exe', '--ros-args', '--params-file', str(INSTALLED), '-p',
         'natural_frequency_hz:=abc']), CONTROLLER, f'/{CONTROLLER}')
    with pytest.raises(ParameterError, match=r"^natural_frequency_hz: expected a number or a "
                       r"list of one per joint, got 'abc' \(from -p natural_frequency_hz:=abc\)$"):
        build_checked(NODE_SECTIONS[CONTROLLER], CONTROLLER, resolved)
    robot = _file(tmp_path, 'robot.yaml', {'/**': {'link_masses': [1.0, 2.0]}})
    resolved = resolve(parse_command_line(['exe', '--ros-args', '--params-file', str(robot)]),
                       CONTROLLER, f'/{CONTROLLER}')
    with pytest.raises(ParameterError, match=rf'link_masses: expected 5 values, got 2 \(from '
                       rf'{robot}, section /\*\*\)'):
        build_checked(RobotDescription, '/**', resolved)


@pytest.mark.parametrize('text, message', [
    (None, 'cannot read parameter file (No such file or directory)'),
    ('a: [1,\n', 'not valid YAML at line 2'),
    ('- 1\n', 'expected a mapping of node names, got list'),
    ('ctc:\n  ros__parameters: 3\n', "section ctc must hold exactly one 'ros__parameters'"),
])
def test_bad_files_are_one_line(tmp_path, text, message):
    path = tmp_path / 'p.yaml'
    if text is not None:
        path.write_text(text)
    with pytest.raises(ParameterError) as caught:
        _resolve(['--ros-args', '--params-file', str(path)])
    assert str(caught.value).startswith(f'{path}: ') and message in str(caught.value)
    assert '\n' not in str(caught.value)


# -- real nodes -----------------------------------------------------------------------------

def _run(module: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', module, *args], cwd=REPO, capture_output=True,
                          text=True, timeout=60)


@pytest.mark.parametrize('rules, expected', [
    (['-r', '__ns:=/r1', '-p', 'natural_frequency_hz:=5.0'], '/r1/computed_torque_controller'),
    (['-r', '__node:=ctc2', '-p', 'natural_frequency_hz:=5.0'], '/ctc2'),
], ids=['namespace', 'node-name'])
def test_a_rule_next_to_the_file_takes_effect_whatever_the_name(tmp_path, rules, expected):
    with processes(tmp_path) as start, probe_node('parameter_probe') as probe:
        start(MODULES[CONTROLLER], '--ros-args', '--params-file', str(REPO / 'config' /
              'biped.yaml'), *rules, '-p', 'plan_timeout:=0.0')
        values = node_parameters(probe, expected)
    assert values['natural_frequency_hz'] == 5.0
    assert values['damping_ratio'] == 1.0 and values['plan_timeout'] == 0.0


@pytest.mark.parametrize('kind, rule, line', [
    (CONTROLLER, 'natural_frequency_hz:=abc', "natural_frequency_hz: expected a number or a "
                                              "list of one per joint, got 'abc' (from -p "
                                              "natural_frequency_hz:=abc)"),
    ('mujoco_plant', 'timestep:=abc', "timestep: expected a number, got 'abc'"),
    (CONTROLLER, 'natural_frequncy_hz:=5.0', 'did you mean natural_frequency_hz?'),
    ('trajectory_planner', 'move_durration:=1.0', 'did you mean move_duration?'),
], ids=['gain', 'timestep', 'typo', 'planner-typo'])
def test_a_bad_rule_next_to_the_file_ends_the_node_in_one_line(kind, rule, line):
    proc = _run(MODULES[kind], '--ros-args', '--params-file', str(INSTALLED), '-p', rule)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert len(lines) == 1 and lines[0].startswith('[FATAL] parameter error: '), lines
    assert line in lines[0]


@pytest.mark.parametrize('text', [None, 'a: [1,\n'], ids=['missing', 'malformed'])
def test_a_bad_params_file_ends_the_node_in_one_line(tmp_path, text):
    path = tmp_path / 'params.yaml'
    if text is not None:
        path.write_text(text)
    proc = _run(MODULES['trajectory_planner'], '--ros-args', '--params-file', str(path))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith(f'[FATAL] parameter error: {path}: '), lines


@pytest.mark.parametrize('kind', sorted(MODULES))
def test_help_lists_every_parameter_and_exits_0(kind):
    proc = _run(MODULES[kind], '--help')
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    assert text.startswith(f'usage: {kind}')
    fields = [*NODE_SECTIONS[kind].__dataclass_fields__.values(),
              *RobotDescription.__dataclass_fields__.values()]
    installed = yaml.safe_load(INSTALLED.read_text())
    for field in fields:
        line = next((row for row in text.splitlines()
                     if row.startswith(f'  {field.name}  ')), None)
        assert line is not None, f'{field.name} missing from --help'
        if field.metadata['unit']:
            assert f"[{field.metadata['unit']}]" in line, line
        if field.metadata['high'] is not None:
            assert f"<= {field.metadata['high']:g}" in line, line
        sections = installed['/**']['ros__parameters'] | installed.get(kind, {}).get(
            'ros__parameters', {})
        default = sections[field.name]
        if isinstance(default, (int, float)) and not isinstance(default, bool):
            assert f'default {default}' in line, line
    if kind == CONTROLLER:
        rows = next(row for row in text.splitlines() if row.startswith('Topic torque_terms'))
        assert ', '.join(f'{i} {name}' for i, name in enumerate(TERM_NAMES)) in rows
    assert 'Exit status: 0' in text


# -- the real ROS 2 tools -------------------------------------------------------------------

@pytest.mark.slow
def test_ros2_param_describe_shows_the_range_and_ros2_run_uses_the_installed_file(
        ros2_env, tmp_path):
    """`ros2 run` with no file: use_sim_time is the installed file's (false); ranges shown."""
    from helpers.ros2_processes import commands
    with commands(tmp_path, ros2_env) as start:
        node = start('ros2', 'run', 'biped_control', CONTROLLER, '--ros-args', '-p',
                     'plan_timeout:=0.0')
        node.wait_for_log('ready', timeout=60)
        describe = subprocess.run(
            ['ros2', 'param', 'describe', f'/{CONTROLLER}', 'natural_frequency_hz',
             'realtime_priority'], env=ros2_env, capture_output=True, text=True, timeout=60)
        log = node.log()
    assert describe.returncode == 0, describe.stderr
    natural, priority = describe.stdout.split('Parameter name: realtime_priority')
    assert 'Min value: 0.0' in natural and 'Max value: 1000.0' in natural, describe.stdout
    assert 'Min value: 0' in priority and 'Max value: 98' in priority, describe.stdout
    # The installed file's use_sim_time (false): the node's clock stays on system time, with
    # no line about following /clock.
    assert 'use_sim_time:' not in log, log
