"""
The paper's gain rule measured in the real closed loop (MuJoCo plant, computed torque).

Truths, none of them the code under test:
- the sinusoidal reference's derivatives, by central differences;
- the fit of a known sinusoid plus offset (the error-gain estimator recovers its amplitude);
- the error dynamics linearised from the Pinocchio model (`analytic_gains`), against the
  MuJoCo run: within 25 % plus the exact model's own error, the sampling's;
- the second-order theory: with zeta = 1 the loop has no resonance, with zeta = 0.3 and a
  wrong model the error peaks near f_n.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped_control.config import load_config
from biped_sim.study.gain_rule import SinePlan, error_gain, run_gain_rule

RATIOS = (0.1, 0.5, 1.0, 3.0)


@pytest.fixture(scope='module')
def section():
    return run_gain_rule(load_config(), RATIOS)


def test_sine_plan_derivatives_match_finite_differences():
    plan = SinePlan(np.linspace(-0.5, 0.5, 10), 0.03, 7.0)
    t = np.linspace(0.0, 0.3, 31)
    h = 1e-6
    q, qd, qdd = plan.sample(t)
    np.testing.assert_allclose(qd, (plan.sample(t + h)[0] - plan.sample(t - h)[0]) / (2 * h),
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(qdd, (plan.sample(t + h)[1] - plan.sample(t - h)[1]) / (2 * h),
                               rtol=0, atol=1e-4)
    np.testing.assert_allclose(q[0], plan.centre, atol=1e-15)


def test_error_gain_recovers_a_known_sinusoid():
    t = np.arange(0.0, 0.6, 1e-3)
    error = (0.2 + 0.004 * np.sin(2 * math.pi * 5.0 * t + 0.7))[:, None] * np.ones((1, 3))
    np.testing.assert_allclose(error_gain(t, error, 5.0, 0.02), 0.2, rtol=1e-9)


def test_measured_gains_follow_the_linearised_model(section):
    cases = {c['name']: c for c in section['cases']}
    exact = np.array(cases['exact model']['measured_gain'])
    # The exact model has no continuous-time error: what is left is the sampling's, small
    # at low frequency and growing with it.
    assert exact[0] < 1e-3 and np.all(np.diff(exact) > 0)
    for case in section['cases']:
        if case['model_mass_scale'] == 1.0:
            continue
        measured, analytic = np.array(case['measured_gain']), np.array(case['analytic_gain'])
        # Linearised about the rest point at 2° amplitude, without the sampling: within 25 %
        # plus the exact model's own (sampling) error.
        gap = np.abs(measured - analytic)
        assert np.all(gap <= 0.25 * analytic + 1.3 * exact), (case['name'], gap, exact)


def test_resonance_only_for_the_underdamped_gains(section):
    for case in section['cases']:
        if case['damping_ratio'] >= 1.0 / math.sqrt(2.0):
            assert not case['resonance'], case['name']
        else:
            assert case['resonance'] and case['peak_ratio'] == 1.0, case['name']
            gains = dict(zip(RATIOS, case['measured_gain']))
            assert gains[1.0] > 3.0 * gains[0.5]
