"""
A study trial in this process: what a worker keeps between trials, and what a task is sent.

Truth: the same trial run from scratch (a new sweep, run_closed_loop, tracking_metrics), bit
for bit. No Ray here: the engine's tests run the studies end to end.
"""

import dataclasses

import numpy as np
import pytest
import yaml

from biped_control import load_config
from biped_control.scenarios import paper_sweep
from biped_sim import run_closed_loop
from biped_sim.study.engine import task_spec
from biped_sim.study.spec import load_spec, trial_config
from biped_sim.study.trials import (
    SampledSweep, closed_loop_metrics, initial_state, pipeline_parameters, tracking_metrics)

from helpers import REPO

SWEEP = 0.5        # s: a short sweep, then the spec's duration holds its end


@pytest.fixture(scope='module')
def spec(tmp_path_factory):
    """Load a study of PD and PID at two timesteps, with and without a start offset."""
    directory = tmp_path_factory.mktemp('trials')
    text = (REPO / 'config' / 'biped.yaml').read_text()
    (directory / 'short.yaml').write_text(
        text.replace('sweep_duration: 5.0', f'sweep_duration: {SWEEP}'))
    path = directory / 'spec.yaml'
    path.write_text(yaml.safe_dump({
        'params_file': 'short.yaml', 'duration': SWEEP + 0.6,
        'axes': {'timestep': [0.001, 0.002], 'integral_gain': [0.0, 1.0e5],
                 'disturbance_amplitude': [0.0, 0.01], 'initial_error': [0.0, 0.001]}}))
    return load_spec(path)


def _from_scratch(spec, trial):
    """Return the trial's figures from a sweep of its own, run directly (no kept samples)."""
    config = trial_config(spec.config, trial)
    sweep = paper_sweep(config.robot, config.planner)
    start = initial_state(spec, trial, sweep.sample(0.0)[0])
    with np.errstate(all='ignore'):
        run = run_closed_loop(sweep, spec.duration, config=config, initial_q=start,
                              terms=False)
    return tracking_metrics(run.t, run.q, run.q_ref, run.terms[:-1, 3],
                            config.robot.joint_names, spec.settle_window,
                            spec.settle_tolerance)


def test_a_sampled_sweep_keeps_each_grid_s_samples_read_only():
    config = load_config()
    plan = paper_sweep(config.robot, config.planner)
    sweep = SampledSweep(plan)
    grid = np.arange(3001) * 2_000_000 / 1e9
    first = sweep.sample(grid)
    for kept, fresh in zip(first, plan.sample(grid)):
        np.testing.assert_array_equal(kept, fresh)
        assert not kept.flags.writeable
    again = sweep.sample(grid.copy())
    assert all(a is b for a, b in zip(again, first))
    for other_grid in (grid[:1000], grid + 1e-3):        # shorter; as long, other times
        other = sweep.sample(other_grid)
        assert other[0] is not first[0]
        np.testing.assert_array_equal(other[0], plan.sample(other_grid)[0])
    np.testing.assert_array_equal(sweep.sample(0.7)[1], plan.sample(0.7)[1])
    with pytest.raises(ValueError):
        first[0][0, 0] = 1.0


def test_trials_in_one_worker_give_the_figures_of_trials_run_from_scratch(spec):
    """The kept samples across PD, PID, both timesteps, offsets: the same rows bit for bit."""
    assert len(spec.trials) == 16
    for trial in spec.trials:            # the two grids alternate: both are kept
        assert closed_loop_metrics(spec, trial, None) == _from_scratch(spec, trial), trial


def test_a_task_s_spec_has_no_trials_and_runs_them_as_the_whole_spec(spec):
    sent = task_spec(spec)
    assert sent.trials == () and len(spec.trials) == 16
    assert dataclasses.replace(sent, trials=spec.trials) == spec
    for trial in spec.trials[::5]:
        assert closed_loop_metrics(sent, trial, None) == closed_loop_metrics(spec, trial, None)
        assert pipeline_parameters(sent, trial) == pipeline_parameters(spec, trial)
