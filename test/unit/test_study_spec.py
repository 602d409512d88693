"""
Study specs and rows without Ray: the trial list a spec expands to, bad specs, a row's figures.

The trial list is the contract of reproducibility (the same spec gives the same trials), so
it is checked against its definition: the grid is itertools.product of the lists in spec
order, the drawn axes come from one generator of the sampler seed, every trial repeats per
seed. A row's figures are checked against hand-made error series with known answers.
"""

import itertools
import math

import numpy as np
import pytest
import yaml

from biped_control import load_config
from biped_sim.study.results import ResultsWriter, finish_table, read_table
from biped_sim.study.spec import (
    AXIS_NAMES, SpecError, load_spec, parse_spec, trial_config)
from biped_sim.study.trials import initial_state, pipeline_parameters, tracking_metrics
from helpers import REPO

GRID = {'model_mass_scale': [0.8, 1.0, 1.2], 'integral_gain': [0.0, 1.0e5]}


def test_a_grid_is_every_combination_in_spec_order_repeated_per_seed():
    spec = parse_spec({'axes': GRID, 'seeds': [3, 7]})
    expected = [(m, k, seed) for m, k in itertools.product(*GRID.values()) for seed in (3, 7)]
    assert [(t.value('model_mass_scale'), t.value('integral_gain'), t.seed)
            for t in spec.trials] == expected
    assert [t.index for t in spec.trials] == list(range(len(expected)))
    assert spec.axis_names == ('model_mass_scale', 'integral_gain')


def test_drawn_axes_are_reproducible_within_their_range_and_log_uniform():
    data = {'axes': {'natural_frequency_hz': {'low': 1.0, 'high': 100.0, 'log': True},
                     'damping_ratio': [0.7, 1.0]}, 'samples': 400, 'sampler_seed': 5}
    first, again = parse_spec(data), parse_spec(data)
    assert first.trials == again.trials and first.digest() == again.digest()
    other = parse_spec({**data, 'sampler_seed': 6})
    assert other.trials != first.trials and other.digest() != first.digest()
    fn = np.array([t.value('natural_frequency_hz') for t in first.trials])
    assert len(fn) == 800 and np.all((fn >= 1.0) & (fn <= 100.0))
    # Log-uniform: about half of the draws below the geometric middle, 10 Hz.
    assert 0.45 < np.mean(fn < 10.0) < 0.55
    assert len(set(fn)) == 800      # drawn anew for every sample and grid point


def test_a_range_with_num_is_a_grid_of_spaced_values():
    spec = parse_spec({'axes': {'model_mass_scale': {'low': 0.5, 'high': 1.5, 'num': 11},
                                'natural_frequency_hz': {'low': 1, 'high': 100, 'num': 3,
                                                         'log': True}}})
    masses, gains = spec.axes[0].values, spec.axes[1].values
    assert masses[5] == 1.0 and masses[1] == 0.6
    np.testing.assert_allclose(gains, [1.0, 10.0, 100.0], rtol=1e-12)
    assert len(spec.trials) == 33


def test_every_numeric_controller_and_plant_field_is_an_axis():
    for name in ('natural_frequency_hz', 'damping_ratio', 'integral_gain', 'model_mass_scale',
                 'plant_mass_scale', 'disturbance_amplitude', 'timestep', 'torque_limit',
                 'initial_error'):
        assert name in AXIS_NAMES
    assert 'mode' not in AXIS_NAMES and 'viewer' not in AXIS_NAMES


def test_a_trial_sets_its_sections_timestep_in_both_and_an_amplitude_on_every_joint():
    spec = parse_spec({'axes': {'timestep': [0.002], 'disturbance_amplitude': [0.01],
                                'model_mass_scale': [1.2]}})
    config = trial_config(spec.config, spec.trials[0])
    assert config.plant.timestep == config.controller.timestep == 0.002
    assert config.plant.disturbance_amplitude == (0.01,) * 10
    assert config.controller.model_mass_scale == 1.2
    assert config.robot == load_config().robot
    sections = pipeline_parameters(spec, spec.trials[0])
    assert sections['mujoco_plant']['ros__parameters']['timestep'] == 0.002
    assert sections['computed_torque_controller']['ros__parameters']['timestep'] == 0.002
    assert sections['computed_torque_controller']['ros__parameters']['model_mass_scale'] == 1.2
    assert sections['mujoco_plant']['ros__parameters']['disturbance_amplitude'] == [0.01] * 10


def test_the_initial_offset_depends_on_the_seed_alone():
    spec = parse_spec({'axes': {'initial_error': [0.01], 'damping_ratio': [0.7, 1.0]},
                       'seeds': 2})
    q0 = np.zeros(10)
    by_seed = {}
    for trial in spec.trials:
        offset = initial_state(spec, trial, q0)
        assert np.all(np.abs(offset) <= 0.01) and np.any(offset != 0.0)
        by_seed.setdefault(trial.seed, []).append(offset)
    for offsets in by_seed.values():
        np.testing.assert_array_equal(offsets[0], offsets[1])
    assert not np.array_equal(by_seed[0][0], by_seed[1][0])
    assert initial_state(parse_spec({'axes': GRID}), spec.trials[0].__class__(
        0, (('initial_error', 0.0),), 0), q0) is None


@pytest.mark.parametrize('data, message', [
    ({'axes': {'natural_frequncy_hz': [1.0]}},
     'axes.natural_frequncy_hz: not a numeric setting of the controller or plant section; '
     'did you mean natural_frequency_hz?'),
    ({'axes': {'mode': ['lockstep']}},
     'axes.mode: not a numeric setting of the controller or plant section'),
    ({'axes': {'natural_frequency_hz': [10.0, -1.0]}},
     'axes.natural_frequency_hz[1]: must be > 0, got -1.0'),
    ({'axes': {'damping_ratio': [1.0, 'high']}},
     "axes.damping_ratio[1]: expected a number, got 'high'"),
    ({'axes': {'model_mass_scale': {'low': 1.2, 'high': 0.8}}},
     'axes.model_mass_scale.high: must be above low (1.2), got 0.8'),
    ({'axes': {'model_mass_scale': {'low': 0.8}}},
     'axes.model_mass_scale.high: missing (a range needs low and high)'),
    ({'axes': {'integral_gain': {'low': 0.0, 'high': 1e5, 'log': True}}},
     'axes.integral_gain.low: must be > 0 for a log range, got 0'),
    ({'axes': {'model_mass_scale': {'low': 0.8, 'high': 1.2, 'step': 0.1}}},
     'axes.model_mass_scale.step: unknown key (a range has low, high, log, num)'),
    ({'axes': {'model_mass_scale': []}}, 'axes.model_mass_scale: the list of values is empty'),
    ({'axes': {'model_mass_scale': [1.0, 1.0]}}, 'axes.model_mass_scale: a value is repeated'),
    ({'axes': {'initial_error': [1.0]}}, 'axes.initial_error[0]: must be within 0..0.5 rad, '
                                         'got 1.0'),
    ({'axes': GRID, 'engine': 'pipeline', 'seeds': 1, 'duration': 1.0,
      'samples': 1, 'max_retries': 0} | {'axes': {'initial_error': [0.01]}},
     'axes.initial_error: the pipeline engine starts every trial on the plan'),
    ({'axes': {}}, 'axes: expected a mapping of at least one axis to its values'),
    ({'axes': GRID, 'engine': 'cluster'},
     "engine: must be one of closed_loop, pipeline, got 'cluster'"),
    ({'axes': GRID, 'seeds': 0}, 'seeds: must be >= 1, got 0'),
    ({'axes': GRID, 'seeds': [1, 1]}, 'seeds: a seed is repeated'),
    ({'axes': GRID, 'samples': 3}, 'samples: needs a range axis {low, high} to draw (the axes '
                                   'are lists)'),
    ({'axes': GRID, 'duration': -1}, 'duration: must be > 0, got -1'),
    ({'axes': GRID, 'duration': 5.4}, 'duration: must hold the end of the sweep (5 s) for the '
                                      'settle_window (0.5 s), got 5.4'),
    ({'axes': GRID, 'timout': 3}, 'timout: unknown setting of a study spec; did you mean '
                                  'timeout?'),
    ({'axes': GRID, 'max_retries': 1.5}, 'max_retries: expected a whole number, got 1.5'),
    ({'axes': GRID, 'params_file': 'missing.yaml'}, 'params_file: '),
    ([1, 2], 'spec: expected a mapping of settings, got list'),
])
def test_bad_specs_are_refused_in_one_line_naming_the_field(data, message, tmp_path):
    with pytest.raises(SpecError) as caught:
        parse_spec(data, base_dir=tmp_path)
    text = str(caught.value)
    assert text.startswith(message) and '\n' not in text, text


def test_a_spec_file_that_is_not_yaml_is_refused_in_one_line(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('axes: [unclosed\n')
    with pytest.raises(SpecError) as caught:
        load_spec(path)
    assert str(caught.value).startswith(f'{path}: not valid YAML') \
        and '\n' not in str(caught.value)


def test_the_example_specs_are_valid_and_the_maps_have_a_thousand_trials():
    studies = REPO / 'config' / 'studies'
    specs = {path.stem: load_spec(path) for path in studies.glob('*.yaml')}
    assert {'paper_grid', 'gain_mass_map', 'stability_boundary', 'pipeline_check'} <= set(specs)
    assert 200 <= len(specs['paper_grid'].trials) <= 400
    assert len(specs['gain_mass_map'].trials) >= 1000
    assert len(specs['stability_boundary'].trials) >= 1000
    assert specs['pipeline_check'].engine == 'pipeline'
    for name, spec in specs.items():
        assert yaml.safe_load((studies / f'{name}.yaml').read_text())['name'] == spec.name


def _series(final_error, wobble=0.0):
    """Make a 2 s run at 1 kHz whose error decays to `final_error`, wobbling at the end."""
    t = np.arange(2001) * 1e-3
    err = 0.01 * np.exp(-t / 0.05)[:, None] * np.ones(10) + final_error
    err[t > 1.6] += wobble * np.sin(2 * np.pi * 20 * t[t > 1.6])[:, None]
    q_ref = np.full((len(t), 10), 0.3)
    return t, q_ref - err, q_ref


def test_a_settled_run_is_stable_and_its_figures_are_its_errors():
    t, q, q_ref = _series(2e-4)
    applied = np.linspace(-3.0, 2.0, 2000)[:, None] * np.ones(10)
    names = tuple(f'j{k}' for k in range(10))
    row = tracking_metrics(t, q, q_ref, applied, names, 0.5, 1e-3)
    assert row['stable'] is True
    assert row['worst_final_mrad'] == pytest.approx(0.2 + 10 * math.exp(-40), rel=1e-9)
    assert row['worst_max_mrad'] == pytest.approx(10.2, rel=1e-12)
    err = q_ref - q
    assert row['rms_mrad_j3'] == pytest.approx(1e3 * np.sqrt(np.mean(err[:, 3] ** 2)))
    assert row['peak_torque_Nm'] == 3.0


def test_a_run_still_moving_or_not_finite_is_unstable():
    names = tuple(f'j{k}' for k in range(10))
    t, q, q_ref = _series(0.0, wobble=2e-3)
    assert tracking_metrics(t, q, q_ref, np.zeros((2000, 10)), names, 0.5, 1e-3)['stable'] \
        is False
    t, q, q_ref = _series(0.0)
    q[-5:, 2] = np.nan
    row = tracking_metrics(t, q, q_ref, np.zeros((2000, 10)), names, 0.5, 1e-3)
    assert row['stable'] is False and math.isnan(row['worst_final_mrad'])


def test_rows_read_back_are_the_numbers_written_and_a_cut_line_is_dropped(tmp_path):
    header = ['trial', 'x', 'seed', 'status', 'stable', 'worst_final_mrad', 'error']
    path = tmp_path / 'results.csv'
    rows = [{'trial': 2, 'x': 0.1 + 0.2, 'seed': 0, 'status': 'ok', 'stable': True,
             'worst_final_mrad': 1e-300, 'error': ''},
            {'trial': 0, 'x': math.pi, 'seed': 1, 'status': 'failed', 'stable': None,
             'worst_final_mrad': None, 'error': 'ValueError: a, b (x.py:3)'}]
    writer = ResultsWriter(path, header)
    writer.write(rows)
    writer.close()
    with open(path, 'a') as stream:
        stream.write('1,0.5,0,ok,tr')          # a kill in the middle of a row
    writer = ResultsWriter(path, header)
    writer.write([{'trial': 1, 'x': 0.5, 'seed': 0, 'status': 'ok', 'stable': False,
                   'worst_final_mrad': float('nan'), 'error': ''}])
    writer.close()
    back = finish_table(path, header)
    assert [r['trial'] for r in back] == [0, 1, 2]
    assert back[2]['x'] == 0.1 + 0.2 and back[2]['worst_final_mrad'] == 1e-300
    assert back[0]['x'] == math.pi and back[0]['stable'] is None
    assert back[0]['error'] == 'ValueError: a, b (x.py:3)'
    assert back[1]['stable'] is False and math.isnan(back[1]['worst_final_mrad'])
    text = path.read_text()
    assert len(read_table(path, header)) == 3
    finish_table(path, header)
    assert path.read_text() == text        # finished once is finished
