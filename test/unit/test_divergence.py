"""
A MuJoCo warning in a step ends the run in one line: joint, sim time, cause; never a reset.

In process: the plants, the closed loops, a study's trial and `biped_closed_loop`. Truths:
MuJoCo's own warning counters and texts, the model edited here to be unstable at a known
step, and the joint given the absurd load. Each test fails on the plants that let MuJoCo
reset itself and stepped on (the state jumped back to the zero pose, time to 0).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import mujoco
import numpy as np
import pytest
import yaml

from biped_control import load_config
from biped_control.config import N_JOINTS, with_changes
from biped_control.floating.motions import make_motion
from biped_control.scenarios import paper_sweep
from biped_sim.closed_loop import run_closed_loop
from biped_sim.divergence import DIVERGED, PlantDiverged, WarningWatch
from biped_sim.floating.loop import run_floating
from biped_sim.floating.plant import FloatingPlant, Push
from biped_sim.plant import MujocoPlant
from biped_sim.study.discussion import quiet_mujoco
from biped_sim.study.spec import load_spec
from biped_sim.study.trials import EngineOptions, run_trial
from helpers import REPO

CONFIG = load_config()
FLOATING = dataclasses.replace(CONFIG.robot, base='floating')
ANKLE = CONFIG.robot.joint_names.index('right_ankle')
#: An absurd plant: link masses 1e-4 of the robot's and 1000 N m of disturbance on the right
#: ankle, an acceleration of 1e11 rad/s^2 (MuJoCo's bound is 1e10): unstable at once.
ABSURD = {'plant_mass_scale': 1e-4,
          'disturbance_amplitude': tuple(1000.0 if k == ANKLE else 0.0 for k in range(10))}


@pytest.fixture(autouse=True)
def _quiet():
    """Collect MuJoCo's warnings in a list (not on stdout, not in MUJOCO_LOG.TXT)."""
    with quiet_mujoco() as warnings:
        yield warnings


def _edited_gravity(plant, steps: int) -> PlantDiverged:
    """Step `plant` at rest `steps` times, then with gravity of 1e12 m/s^2; return the error."""
    for _ in range(steps):
        plant.step(np.zeros(N_JOINTS))
    plant.model.opt.gravity[:] = (0.0, 0.0, -1e12)
    with pytest.raises(PlantDiverged) as caught:
        for _ in range(10):
            plant.step(np.zeros(N_JOINTS))
    return caught.value


def test_a_model_made_unstable_mid_run_ends_at_that_step_with_joint_time_and_cause(_quiet):
    plant = MujocoPlant(CONFIG.robot, CONFIG.plant)
    plant.reset(np.radians(np.tile([30.0, 0.0, 0.0, 60.0, 0.0], 2)))
    err = _edited_gravity(plant, 50)
    assert err.time == pytest.approx(0.050, abs=1e-12)     # the step from t = 50 ms
    assert err.joint in CONFIG.robot.joint_names
    assert 'QACC' in err.cause and 'mjWARN_BADQACC' in err.cause
    assert str(err) == (f'{DIVERGED} at t = 0.0500 s, joint {err.joint}: {err.cause}; the '
                        'plant stops')
    assert '\n' not in str(err)
    # No reset: the state is where the step left it (not MuJoCo's zero pose at t = 0).
    assert plant.data.time == pytest.approx(0.051, abs=1e-12)
    assert _quiet and 'QACC' in _quiet[0]          # MuJoCo's own text was given once


def test_an_absurd_load_names_the_joint_it_is_on():
    plant = MujocoPlant(CONFIG.robot, with_changes(CONFIG.plant, **ABSURD))
    plant.reset(np.zeros(N_JOINTS))
    with pytest.raises(PlantDiverged, match=f'{DIVERGED} at t = 0.0000 s, joint right_ankle: '
                       r'Nan, Inf or huge value in QACC\. The simulation is unstable\. '
                       r'\(MuJoCo mjWARN_BADQACC\); the plant stops'):
        plant.step(np.zeros(N_JOINTS))


def test_the_floating_plant_ends_the_same_way():
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    err = _edited_gravity(plant, 20)
    # Its step from 20 ms had the forces of t = 20 ms (the first half was done before the
    # edit): the step from 21 ms is the first with the new gravity.
    assert err.time == pytest.approx(0.021, abs=1e-12)
    assert err.joint and 'mjWARN_BADQACC' in err.cause


@pytest.mark.parametrize('warning, joint', [('mjWARN_CNSTRFULL', 'right_hip_yaw'),
                                            ('mjWARN_CONTACTFULL', 'right_hip_yaw'),
                                            ('mjWARN_BADCTRL', 'left_knee')])
def test_every_warning_counter_ends_the_run(warning, joint):
    """An overflow names the joint of the largest acceleration; a bad control its joint."""
    plant = MujocoPlant(CONFIG.robot, CONFIG.plant)
    plant.reset(np.zeros(N_JOINTS))
    plant.step(np.zeros(N_JOINTS))
    plant.data.qacc[:] = 0.0
    plant.data.qacc[1] = 5.0                       # right_hip_yaw
    index = int(getattr(mujoco.mjtWarning, warning))
    plant.data.warning[index].number = 1
    plant.data.warning[index].lastinfo = 8         # BADCTRL: actuator 8, left_knee
    err = WarningWatch(plant.model, plant.data).diverged()
    assert err.joint == joint and warning in err.cause


def test_the_closed_loop_raises_it_with_the_plants_line():
    sweep = paper_sweep(CONFIG.robot, CONFIG.planner)
    with pytest.raises(PlantDiverged, match='joint right_ankle'):
        run_closed_loop(sweep, 1.0, config=CONFIG,
                        plant=with_changes(CONFIG.plant, **ABSURD))


def test_the_floating_loop_raises_it():
    """A push of 1e12 N on the torso: 3e10 m/s^2 on the free joint, from the first step."""
    push = Push(force=np.array([1e12, 0.0, 0.0]), start=0.0, duration=1.0)
    with pytest.raises(PlantDiverged, match=f'{DIVERGED} at t = 0.0000 s, joint ') as caught:
        run_floating(make_motion('stand', FLOATING), duration=0.2, config=CONFIG, push=push)
    assert caught.value.joint in (*CONFIG.robot.joint_names, 'root_joint')


def test_a_study_trial_that_diverges_is_a_diverged_row_not_a_crash(tmp_path):
    """Recorded once (no retries: it would diverge again), unstable, with the plant's line."""
    text = (REPO / 'config' / 'biped.yaml').read_text()
    (tmp_path / 'params.yaml').write_text(text.replace(
        'sweep_duration: 5.0', 'sweep_duration: 0.5').replace(
        'plant_mass_scale: 1.0', 'plant_mass_scale: 0.0001').replace(
        'disturbance_amplitude: [0.0, 0.0, 0.0, 0.0, 0.0,',
        'disturbance_amplitude: [0.0, 0.0, 0.0, 0.0, 1000.0,'))
    (tmp_path / 'spec.yaml').write_text(yaml.safe_dump({
        'params_file': 'params.yaml', 'duration': 1.0, 'max_retries': 2,
        'axes': {'integral_gain': [0.0]}}))
    spec = load_spec(tmp_path / 'spec.yaml')
    row = run_trial(spec, spec.trials[0], EngineOptions())
    assert row['status'] == 'diverged' and row['stable'] is False and row['attempts'] == 1
    assert row['error'].startswith(f'{DIVERGED} at t = 0.0000 s, joint right_ankle: ')


def test_biped_closed_loop_ends_in_one_line_exit_1(tmp_path):
    text = (REPO / 'config' / 'biped.yaml').read_text()
    params = tmp_path / 'params.yaml'
    params.write_text(text.replace('plant_mass_scale: 1.0', 'plant_mass_scale: 0.0001'))
    proc = subprocess.run(
        [sys.executable, '-m', 'biped_sim.cli.closed_loop', '--params-file', str(params),
         '--disturbance', '1000', '--duration', '0.5'], cwd=tmp_path,
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[-1].startswith(f'biped_closed_loop: error: {DIVERGED} at t = 0.0000 s, '
                                'joint '), proc.stderr
    assert 'Traceback' not in proc.stderr
