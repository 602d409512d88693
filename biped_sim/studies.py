"""
The paper's discussion, measured: disturbance, model mismatch, PD against PID, gain limit.

Section VII and VIII of the paper claim, without numbers, that under a nonlinear disturbance
some joints miss their targets with PD, that an integral term brings them back, and that too
high a gain destabilises the loop. These studies run the in-process closed loop (the same
plant and law as the pipeline) over those scenarios and find the gain limit.

Gain limit, analytically: with an exact model the law leaves the error dynamics
``e'' = -K_p e - K_v e'``; sampled with the torque held over each step and MuJoCo's
semi-implicit Euler, one step maps (e, e') by ``A = [[1 - K_p h^2, h (1 - K_v h)],
[-K_p h, 1 - K_v h]]`` (h the timestep). With ``K_p = wn^2``, ``K_v = 2 zeta wn`` and
``x = wn h``: det A = 1 - 2 zeta x and trace A = 2 - 2 zeta x - x^2, and Jury's test gives
stability iff ``x < 1 / zeta`` and ``4 - 4 zeta x - x^2 > 0``. For zeta = 1 that is
``wn h < 2 (sqrt 2 - 1) = 0.828``, i.e. f_n < 131.8 Hz at 1 kHz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from biped_control.config import BipedConfig, with_changes
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import KnotTable
from biped_sim.closed_loop import ClosedLoopResult, run_closed_loop

#: Integral gain of the PID runs [1/s^3]; stable for K_i < K_v K_p (5e5 at 10 Hz, zeta 1).
STUDY_INTEGRAL_GAIN = 1e5
#: Disturbance amplitude of the disturbed runs [N m] on every joint.
STUDY_DISTURBANCE = 0.01
#: Hold after the sweep, so that final errors are settled values [s].
STUDY_HOLD = 2.0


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


def analytic_gain_limit_hz(timestep: float, damping_ratio: float) -> float:
    """Highest stable natural frequency [Hz] of the sampled exact-model loop (Jury's test)."""
    zeta = damping_ratio
    # 4 - 4 zeta x - x^2 = 0  ->  x = -2 zeta + 2 sqrt(zeta^2 + 1); and x < 1 / zeta.
    x = min(-2.0 * zeta + 2.0 * math.sqrt(zeta ** 2 + 1.0), 1.0 / zeta)
    return x / (2.0 * math.pi * timestep)


def is_stable(config: BipedConfig, natural_frequency_hz: float, duration: float = 0.5,
              offset: float = 1e-3) -> bool:
    """
    Tell whether the closed loop at `natural_frequency_hz` rejects a small initial error.

    The plant starts `offset` rad away from a held posture; a stable loop shrinks the error,
    an unstable one grows it (or overflows). Torque saturation is lifted so that it does not
    mask the instability.
    """
    controller = with_changes(config.controller, natural_frequency_hz=natural_frequency_hz,
                              torque_limit=1e4)
    mid = 0.5 * (np.tile(config.robot.lower_limits, 2) + np.tile(config.robot.upper_limits, 2))
    hold = KnotTable([0.0], [mid], [np.zeros(10)], [np.zeros(10)])
    with np.errstate(all='ignore'):
        run = run_closed_loop(hold, duration, config=config, controller=controller,
                              initial_q=mid + offset, terms=False)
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
