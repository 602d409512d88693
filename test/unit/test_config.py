"""The parameter file and its validation: the paper's numbers, and errors that name the key."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from biped_control.config import (
    ConfigError, PlantConfig, default_config_path, load_config, node_config_from_parameters,
    read_parameter_file, robot_from_parameters)
from biped_control.scenarios import paper_sweep
from helpers import REPO

# Table 4 of the paper, typed in from the paper (the truth the file must hold).
PAPER_LENGTHS = [0.05, 0.02, 0.01, 0.03, 0.02]
PAPER_MASSES = [5.0, 3.0, 2.0, 1.0, 0.5]


@pytest.fixture
def sections():
    return read_parameter_file()


def _write(tmp_path: Path, sections: dict) -> Path:
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump(
        {name: {'ros__parameters': body} for name, body in sections.items()}))
    return path


def test_default_file_holds_the_papers_numbers():
    config = load_config()
    robot = config.robot
    assert list(robot.link_lengths) == PAPER_LENGTHS
    assert list(robot.link_masses) == PAPER_MASSES
    assert robot.joint_names[:5] == ('right_hip_pitch', 'right_hip_yaw', 'right_hip_roll',
                                     'right_knee', 'right_ankle')
    assert robot.joint_names[5:] == tuple(n.replace('right', 'left')
                                          for n in robot.joint_names[:5])
    # Table 1: d = (l1, l2, 0, 0, 0), a = (0, 0, l3, l4, l5), alpha = (90, -90, 90, 0, 0).
    table = robot.dh_table
    np.testing.assert_allclose(table[:, 1], [0.05, 0.02, 0, 0, 0])
    np.testing.assert_allclose(table[:, 2], [0, 0, 0.01, 0.03, 0.02])
    np.testing.assert_allclose(np.degrees(table[:, 3]), [90, -90, 90, 0, 0])
    np.testing.assert_allclose(np.degrees(table[:, 0]), [0, 90, -90, 0, 0])
    assert robot.gravity == 9.81
    # The paper's sweep travels every joint's full range, on both legs.
    sweep = paper_sweep(robot, config.planner)
    np.testing.assert_array_equal(sweep.start, np.radians([-45, -15, 0, 0, -20] * 2))
    np.testing.assert_array_equal(sweep.goal, np.radians([45, 100, 45, 120, 40] * 2))
    assert (sweep.duration, sweep.t0) == (5.0, 0.0)


def test_default_path_is_the_source_tree_file_outside_an_install():
    assert default_config_path() == REPO / 'config' / 'biped.yaml'


def test_description_is_immutable():
    robot = load_config().robot
    with pytest.raises(dataclasses.FrozenInstanceError):
        robot.link_radius = 1.0


def test_mass_scale_scales_every_mass_only():
    robot = load_config().robot
    scaled = robot.with_mass_scale(0.8)
    np.testing.assert_allclose(scaled.link_masses, 0.8 * np.array(PAPER_MASSES))
    assert scaled.link_lengths == robot.link_lengths
    with pytest.raises(ConfigError, match='mass scale: must be > 0'):
        robot.with_mass_scale(0.0)


@pytest.mark.parametrize('key, value, message', [
    ('link_masses', [5.0, 3.0, 2.0, 1.0], r'link_masses: expected 5 values, got 4'),
    ('link_masses', [5.0, 3.0, -2.0, 1.0, 0.5], r'link_masses\[2\]: must be > 0'),
    ('link_lengths', [0.05, 0.0, 0.01, 0.03, 0.02], r'link_lengths\[1\]: must be > 0'),
    ('link_lengths', [0.05, 'x', 0.01, 0.03, 0.02], r'link_lengths\[1\]: expected a number'),
    ('link_radius', float('nan'), r'link_radius: must be finite'),
    ('link_radius', True, r'link_radius: expected a number'),
    ('gravity', -9.81, r'gravity: must be >= 0'),
    ('joint_lower_limits_deg', [-45.0, 100.0, 0.0, 0.0, -20.0],
     r'joint_lower_limits_deg\[1\]: lower limit 100.0 must be below the upper limit 100.0'),
    ('joint_names', ['a'] * 10, r'joint_names: names must be unique'),
    ('dh_length_axis', ['d', 'd', 'a', 'a', 'z'], r"dh_length_axis\[4\]: must be one of d, a"),
    ('link_mass', [1.0] * 5, r"link_mass: unknown parameter in section '/\*\*'"),
])
def test_bad_robot_values_name_the_key(sections, key, value, message):
    values = dict(sections['/**'], **{key: value})
    with pytest.raises(ConfigError, match=message):
        robot_from_parameters(values)


def test_missing_key_is_named(sections):
    values = dict(sections['/**'])
    del values['link_radius']
    with pytest.raises(ConfigError, match=r"link_radius: missing from section '/\*\*'"):
        robot_from_parameters(values)


def test_node_sections_validate_choices_and_ranges(sections):
    plant = node_config_from_parameters('mujoco_plant', sections['mujoco_plant'])
    assert isinstance(plant, PlantConfig) and plant.mode == 'lockstep'
    bad = dict(sections['mujoco_plant'], mode='fast')
    with pytest.raises(ConfigError, match=r"mode: must be one of lockstep, realtime, got 'fast'"):
        node_config_from_parameters('mujoco_plant', bad)
    bad = dict(sections['mujoco_plant'], timestep=0.0)
    with pytest.raises(ConfigError, match=r'timestep: must be > 0'):
        node_config_from_parameters('mujoco_plant', bad)
    bad = dict(sections['mujoco_plant'], disturbance_amplitude=[0.0] * 9)
    with pytest.raises(ConfigError, match=r'disturbance_amplitude: expected 10 values, got 9'):
        node_config_from_parameters('mujoco_plant', bad)
    bad = dict(sections['computed_torque_controller'], damping_ratio=-1.0)
    with pytest.raises(ConfigError, match=r'damping_ratio: must be > 0'):
        node_config_from_parameters('computed_torque_controller', bad)
    for value, message in ((2.5, r'realtime_priority: expected an integer, got 2.5'),
                           (True, r'realtime_priority: expected an integer'),
                           (99, r'realtime_priority: must be <= 98')):
        bad = dict(sections['computed_torque_controller'], realtime_priority=value)
        with pytest.raises(ConfigError, match=message):
            node_config_from_parameters('computed_torque_controller', bad)


def test_ros_parameter_dicts_may_carry_use_sim_time(sections):
    values = dict(sections['trajectory_planner'], use_sim_time=True)
    planner = node_config_from_parameters('trajectory_planner', values)
    assert (planner.sweep_duration, planner.sweep_start_time) == (5.0, 0.0)


def test_the_sweep_follows_the_joint_limits(sections):
    sections['/**']['joint_lower_limits_deg'] = [-30.0, -10.0, 5.0, 10.0, -15.0]
    sections['/**']['joint_upper_limits_deg'] = [30.0, 90.0, 40.0, 110.0, 35.0]
    robot = robot_from_parameters(sections['/**'])
    planner = node_config_from_parameters('trajectory_planner', sections['trajectory_planner'])
    sweep = paper_sweep(robot, planner)
    np.testing.assert_array_equal(sweep.start, np.tile(robot.lower_limits, 2))
    np.testing.assert_array_equal(sweep.goal, np.tile(robot.upper_limits, 2))
    np.testing.assert_allclose(np.degrees(sweep.goal[8]), 110.0)


def test_another_file_loads_and_is_validated(tmp_path, sections):
    sections['/**']['link_masses'] = [1.0, 1.0, 1.0, 1.0, 1.0]
    config = load_config(_write(tmp_path, sections))
    assert config.robot.link_masses == (1.0,) * 5
    sections['trajectory_planner']['move_durations'] = 1.0
    with pytest.raises(ConfigError, match=r"move_durations: unknown parameter in section "
                                          r"'trajectory_planner'"):
        load_config(_write(tmp_path, sections))


def test_file_level_errors_are_clear(tmp_path, sections):
    with pytest.raises(ConfigError, match=r'cannot read parameter file'):
        load_config(tmp_path / 'missing.yaml')
    broken = tmp_path / 'broken.yaml'
    broken.write_text('/**: [unclosed\n')
    with pytest.raises(ConfigError, match=r'not valid YAML'):
        load_config(broken)
    with pytest.raises(ConfigError, match=r'some_node: unknown section'):
        load_config(_write(tmp_path, dict(sections, some_node={'x': 1})))
    del sections['mujoco_plant']
    with pytest.raises(ConfigError, match=r'mujoco_plant: section missing'):
        load_config(_write(tmp_path, sections))


def test_limits_in_radians():
    robot = load_config().robot
    np.testing.assert_allclose(robot.lower_limits, [math.radians(v) for v in
                                                    (-45, -15, 0, 0, -20)])
    np.testing.assert_allclose(robot.upper_limits, [math.radians(v) for v in
                                                    (45, 100, 45, 120, 40)])
