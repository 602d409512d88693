"""
The paper's discussion, measured: disturbance, model mismatch, PD against PID, gain limit.

Section VII and VIII of the paper claim, without numbers, that under a nonlinear disturbance
some joints miss their targets with PD, that an integral term brings them back, and that too
high a gain destabilises the loop. These studies run the in-process closed loop (the same
plant and law as the pipeline) over those scenarios and find the gain limit;
:func:`run_discussion_study` puts it all in the section `biped_report --study` adds to a
report (:func:`biped_control.report.build.build_report` draws and renders it).

Gain limit: analytically by Jury's test of the sampled exact-model error dynamics
(:func:`biped_control.control.gain_limit_hz`, f_n < 131.85 Hz at 1 kHz and zeta = 1), and by
bisection of the simulated closed loop (:func:`find_gain_limit_hz`).
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from typing import Any, Iterator

import mujoco
import numpy as np

from biped_control.config import BipedConfig, with_changes
from biped_control.control import gain_limit_hz
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import KnotTable
from biped_sim.closed_loop import ClosedLoopResult, run_closed_loop
from biped_sim.divergence import PlantDiverged

#: Integral gain of the PID runs [1/s^3]; stable for K_i < K_v K_p (5e5 at 10 Hz, zeta 1).
STUDY_INTEGRAL_GAIN = 1e5
#: Disturbance amplitude of the disturbed runs [N m] on every joint.
STUDY_DISTURBANCE = 0.01
#: Hold after the sweep, so that final errors are settled values [s].
STUDY_HOLD = 2.0
#: A joint "misses its target" when its final |error| exceeds this [rad] (1 mrad = 0.057 deg).
MISS_THRESHOLD = 1e-3


@dataclass(frozen=True)
class Scenario:
    """One run of the study: controller model mass scale, disturbance, integral gain."""

    name: str
    mass_scale: float = 1.0
    disturbance: float = 0.0
    integral_gain: float = 0.0


#: The scenarios of the paper's discussion, PD and PID each.
SCENARIOS = tuple(
    Scenario(f'{label}, {law}', mass, dist, ki)
    for label, mass, dist in (('exact model', 1.0, 0.0),
                              ('disturbance', 1.0, STUDY_DISTURBANCE),
                              ('masses x0.8', 0.8, 0.0),
                              ('masses x1.2', 1.2, 0.0))
    for law, ki in (('PD', 0.0), ('PID', STUDY_INTEGRAL_GAIN)))


@dataclass(frozen=True)
class ScenarioResult:
    """Final and max |tracking error| per joint [rad] of one scenario, with its run."""

    scenario: Scenario
    final: np.ndarray
    max: np.ndarray
    run: ClosedLoopResult


def run_scenario(config: BipedConfig, scenario: Scenario) -> ScenarioResult:
    """Run the paper's sweep plus a hold under `scenario` and collect its errors."""
    controller = with_changes(config.controller, model_mass_scale=scenario.mass_scale,
                              integral_gain=scenario.integral_gain)
    plant = with_changes(config.plant, disturbance_amplitude=(scenario.disturbance,) * 10)
    sweep = paper_sweep(config.robot, config.planner)
    run = run_closed_loop(sweep, sweep.end_time + STUDY_HOLD, config=config,
                          controller=controller, plant=plant)
    err = np.abs(run.error)
    return ScenarioResult(scenario, final=err[-1], max=err.max(axis=0), run=run)


def run_study(config: BipedConfig) -> list[ScenarioResult]:
    """Every scenario of SCENARIOS."""
    return [run_scenario(config, scenario) for scenario in SCENARIOS]


def is_stable(config: BipedConfig, natural_frequency_hz: float, duration: float = 0.5,
              offset: float = 1e-3) -> bool:
    """
    Tell whether the closed loop at `natural_frequency_hz` rejects a small initial error.

    The plant starts `offset` rad away from a held posture; a stable loop shrinks the error,
    an unstable one grows it (or the simulation diverges). Torque saturation is lifted so that
    it does not mask the instability.
    """
    controller = with_changes(config.controller, natural_frequency_hz=natural_frequency_hz,
                              torque_limit=1e4)
    mid = 0.5 * (np.tile(config.robot.lower_limits, 2) + np.tile(config.robot.upper_limits, 2))
    hold = KnotTable([0.0], [mid], [np.zeros(10)], [np.zeros(10)])
    try:
        with np.errstate(all='ignore'):
            run = run_closed_loop(hold, duration, config=config, controller=controller,
                                  initial_q=mid + offset, terms=False)
    except PlantDiverged:
        return False
    final = np.abs(run.error[-1])
    return bool(np.all(np.isfinite(final)) and np.max(final) < offset)


def find_gain_limit_hz(config: BipedConfig, low: float = 10.0, high: float = 400.0,
                       tolerance: float = 0.1) -> float:
    """Bisect the natural frequency [Hz] at which the simulated loop becomes unstable."""
    if not is_stable(config, low) or is_stable(config, high):
        raise ValueError(f'the stability limit is not between {low} and {high} Hz')
    while high - low > tolerance:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if is_stable(config, mid) else (low, mid)
    return 0.5 * (low + high)


@contextlib.contextmanager
def quiet_mujoco() -> Iterator[list[str]]:
    """
    Collect MuJoCo's warnings instead of printing them and writing MUJOCO_LOG.TXT.

    Yields the list the warnings are appended to, through ``mujoco.set_mju_user_warning``
    (as the plant node does); the previous handler is restored on exit.
    """
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


def run_discussion_study(config: BipedConfig) -> dict[str, Any]:
    """
    Run the disturbance / mismatch / PID study and find the gain limit; numbers in SI.

    Per scenario of SCENARIOS the final and max |tracking error| [rad] per joint; the
    analytic (Jury's test) and simulated (bisection) natural frequency [Hz] at which the
    sampled loop goes unstable. Returns the report's study section, as JSON-ready data.
    """
    start = time.perf_counter()
    with quiet_mujoco() as warnings, np.errstate(all='ignore'):
        results = run_study(config)
        study_s = time.perf_counter() - start
        timestep, zeta = config.plant.timestep, config.controller.damping_ratio
        analytic = gain_limit_hz(timestep, zeta)
        gain_start = time.perf_counter()
        simulated = find_gain_limit_hz(config)
        gain_s = time.perf_counter() - gain_start
    scenarios = []
    for result in results:
        scenario = result.scenario
        scenarios.append({
            'name': scenario.name, 'mass_scale': scenario.mass_scale,
            'disturbance_Nm': scenario.disturbance, 'integral_gain_1_s3': scenario.integral_gain,
            'law': 'PID' if scenario.integral_gain > 0.0 else 'PD',
            'final_rad': result.final.tolist(), 'max_rad': result.max.tolist(),
            'duration_s': float(result.run.t[-1] - result.run.t[0]),
        })
    return {
        'joint_names': list(config.robot.joint_names),
        'disturbance': 'tau_d = amplitude * (1 + 0.5 sin q) on every joint, applied by the '
                       'plant on top of the command',
        'hold_after_sweep_s': STUDY_HOLD,
        'miss_threshold_rad': MISS_THRESHOLD,
        'scenarios': scenarios,
        'gain_limit': {
            'timestep_s': timestep, 'damping_ratio': zeta,
            'analytic_hz': analytic, 'simulated_hz': simulated,
            'configured_hz': config.controller.natural_frequency_hz,
            'method': 'analytic: Jury test of the sampled exact-model error dynamics; '
                      'simulated: bisection of the closed loop rejecting a 1 mrad offset',
            'mujoco_warnings': len(warnings),
        },
        'run_s': {'study': study_s, 'gain_search': gain_s},
    }
