"""
Gains per joint: `natural_frequency_hz` and `damping_ratio` as one value or one per joint.

Truths: the poles of each joint's error dynamics (K_p, K_v against wn_j and zeta_j); the
exact-model law decouples the joints, so in MuJoCo's closed loop each joint's error under
per-joint gains is the error that joint has when every joint has its gains (a second run);
and that error is its own sampled error dynamics (the one-step map of the law under MuJoCo's
semi-implicit Euler) and, within wn h, the critically damped e0 (1 + wn t) exp(-wn t).
Each joint is checked against its own sampled-loop limit (Jury), a list of another length
than the joints is refused naming them, and the parameter's kinds are checked as a file's.
"""

import dataclasses
import math

import numpy as np
import pytest

from biped_control import load_config
from biped_control.config import ConfigError, ControllerConfig, build_section, with_changes
from biped_control.control import (
    GAIN_MARGIN, check_controller_gains, gain_limit_hz, gain_words, joint_gains)
from biped_sim.closed_loop import run_closed_loop

pytestmark = pytest.mark.unit

CONFIG = load_config()
NAMES = CONFIG.robot.joint_names
FREQUENCIES = (4.0, 6.0, 8.0, 10.0, 12.0, 5.0, 7.0, 9.0, 11.0, 13.0)     # Hz, per joint
OFFSET = 0.01           # rad: every joint starts this far from its held reference


def _controller(**changes) -> ControllerConfig:
    return with_changes(CONFIG.controller, integral_gain=0.0, **changes)


def test_each_joint_gets_its_own_poles():
    zetas = tuple(0.3 + 0.05 * k for k in range(10))      # underdamped: two distinct poles
    gains = joint_gains(_controller(natural_frequency_hz=FREQUENCIES, damping_ratio=zetas),
                        NAMES)
    for k, (f, zeta) in enumerate(zip(FREQUENCIES, zetas)):
        poles = np.roots([1.0, gains.kv[k], gains.kp[k]])
        np.testing.assert_allclose(np.abs(poles), 2 * math.pi * f, rtol=1e-12)
        np.testing.assert_allclose(-poles.real / np.abs(poles), zeta, rtol=1e-12)


def test_one_value_is_every_joints():
    gains = joint_gains(_controller(natural_frequency_hz=10.0, damping_ratio=(1.0,) * 10),
                        NAMES)
    np.testing.assert_array_equal(gains.kp, (2 * math.pi * 10.0) ** 2)
    assert 'per joint' in gain_words(_controller(natural_frequency_hz=FREQUENCIES), gains)
    assert 'per joint' not in gain_words(_controller(), gains)


def test_a_list_of_another_length_is_refused_naming_the_joints():
    with pytest.raises(ConfigError, match=r'natural_frequency_hz: 3 values for the 10 joints '
                                          r'\(right_hip_pitch, '):
        joint_gains(_controller(natural_frequency_hz=(10.0, 10.0, 10.0)), NAMES)
    with pytest.raises(ConfigError, match='damping_ratio: 2 values per joint, '
                                          'natural_frequency_hz 3'):
        _controller(natural_frequency_hz=(10.0,) * 3, damping_ratio=(1.0, 1.0))


@pytest.mark.parametrize('value, words', [
    ([], 'expected a number or a list of one per joint'),
    ('10', 'expected a number or a list of one per joint'),
    ([10.0, -1.0], r'natural_frequency_hz\[1\]: must be > 0'),
    ([10.0, 'x'], r'natural_frequency_hz\[1\]: expected a number'),
])
def test_bad_values_are_refused_as_a_files(value, words):
    values = {f.name: getattr(CONFIG.controller, f.name)
              for f in dataclasses.fields(ControllerConfig)}
    with pytest.raises(ConfigError, match=words):
        build_section(ControllerConfig, {**values, 'natural_frequency_hz': value}, 'c')


def test_each_joint_is_checked_against_its_own_limit():
    """30 Hz is within the margin at zeta 1 (65.9 Hz) and past it at zeta 5 (15.8 Hz)."""
    assert GAIN_MARGIN * gain_limit_hz(1e-3, 1.0) > 30.0 > GAIN_MARGIN * gain_limit_hz(1e-3, 5.0)
    zetas = [1.0] * 10
    check_controller_gains(_controller(natural_frequency_hz=(30.0,) * 10,
                                       damping_ratio=tuple(zetas)), NAMES)
    zetas[3] = 5.0
    with pytest.raises(ValueError, match=r'natural_frequency_hz\[3\] \(right_knee\): 30 Hz is '
                                         r'not below 15\.\d\d Hz.* damping_ratio\[3\] '
                                         r'\(right_knee\) 5'):
        check_controller_gains(_controller(natural_frequency_hz=(30.0,) * 10,
                                           damping_ratio=tuple(zetas)), NAMES)


def test_the_integral_gain_must_pass_every_joints_limit():
    """K_i < 0.5 * 2 zeta wn^3 of the slowest joint (4 Hz: 7.9e3 1/s^3), not the fastest."""
    slowest = GAIN_MARGIN * 2.0 * (2 * math.pi * 4.0) ** 3
    controller = with_changes(CONFIG.controller, natural_frequency_hz=FREQUENCIES,
                              damping_ratio=1.0, integral_gain=0.9 * slowest)
    check_controller_gains(controller, NAMES)
    with pytest.raises(ValueError, match=r'integral_gain: .* at natural_frequency_hz\[0\] '
                                         r'\(right_hip_pitch\) 4 Hz'):
        check_controller_gains(dataclasses.replace(controller, integral_gain=1.1 * slowest),
                               NAMES)


class _Hold:
    """The reference held at `q` (10,): zero speed and acceleration."""

    def __init__(self, q: np.ndarray) -> None:
        self.q = q

    def sample(self, t):
        shape = np.shape(t) + (len(self.q),)
        return np.broadcast_to(self.q, shape).copy(), np.zeros(shape), np.zeros(shape)


def _error_step(natural_frequency_hz: float, damping_ratio: float, h: float) -> np.ndarray:
    """One step (e, e') -> (e, e') of the exact-model error dynamics, torque held over it."""
    wn = 2 * math.pi * natural_frequency_hz
    kp, kv = wn ** 2, 2 * damping_ratio * wn
    return np.array([[1 - kp * h ** 2, h * (1 - kv * h)], [-kp * h, 1 - kv * h]])


def _errors(controller: ControllerConfig, duration: float = 0.3):
    q = 0.5 * (np.tile(CONFIG.robot.lower_limits, 2) + np.tile(CONFIG.robot.upper_limits, 2))
    run = run_closed_loop(_Hold(q), duration, config=CONFIG, controller=controller,
                          initial_q=q + OFFSET, terms=False)
    return run.t, run.error


def test_the_closed_loop_gives_each_joint_the_error_dynamics_of_its_own_gains():
    t, per_joint = _errors(_controller(natural_frequency_hz=FREQUENCIES, damping_ratio=1.0))
    for k in (0, 3, 9):
        _, uniform = _errors(_controller(natural_frequency_hz=FREQUENCIES[k],
                                         damping_ratio=1.0))
        # Decoupled: joint k's error is the one it has when every joint has its gains.
        assert np.abs(per_joint[:, k] - uniform[:, k]).max() < 1e-3 * OFFSET, k
    # Each joint's error is its own sampled error dynamics: the one-step map of
    # e'' = -K_p e - K_v e' under MuJoCo's semi-implicit Euler (control.py), from (e0, 0).
    h = CONFIG.plant.timestep
    predicted = np.empty_like(per_joint)
    for k, f in enumerate(FREQUENCIES):
        step, x = _error_step(f, 1.0, h), np.array([per_joint[0, k], 0.0])
        for i in range(len(t)):
            predicted[i, k] = x[0]
            x = step @ x
    worst = np.abs(per_joint - predicted).max(axis=0)
    print('largest departure from the sampled error dynamics per joint [rad]:', worst)
    assert np.all(worst < 1e-12), worst
    # And, as h -> 0, the critically damped e0 (1 + wn t) exp(-wn t): within wn h of e0.
    wn = 2 * math.pi * np.array(FREQUENCIES)
    analytic = per_joint[0] * (1 + wn * t[:, None]) * np.exp(-wn * t[:, None])
    assert np.all(np.abs(per_joint - analytic).max(axis=0) < wn * h * OFFSET)
