"""
The computed-torque law against the model it inverts, and the checks of gains and plans.

Also its saturation and integrator; the gain limit against the eigenvalues of the sampled
error dynamics' one-step map, plans and torque limit against the description's limits.
"""

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from biped_control import load_config, load_robot
from biped_control.config import with_changes
from biped_control.control import (
    GAIN_MARGIN, ComputedTorqueController, Gains, check_gains, check_plan, check_torque_limit,
    gain_limit_hz, stack_state)
from biped_control.contracts.topics import TERM_NAMES
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import KnotTable, TrajectoryLimitError


@pytest.fixture(scope='module')
def robot():
    return load_robot()


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def _random_state(robot, rng):
    q = rng.uniform(robot.lower_limits, robot.upper_limits)
    return q, rng.normal(0.0, 1.0, 10)


def test_gains_place_the_error_poles(robot):
    gains = Gains.from_natural_frequency(10.0, 0.7, integral_gain=5.0)
    wn = 2 * math.pi * 10.0
    np.testing.assert_allclose(gains.kp, wn ** 2)
    np.testing.assert_allclose(gains.kv, 2 * 0.7 * wn)
    np.testing.assert_allclose(gains.ki, 5.0)
    # The error dynamics s^2 + kv s + kp have the requested natural frequency and damping.
    poles = np.roots([1.0, gains.kv[0], gains.kp[0]])
    np.testing.assert_allclose(np.abs(poles), wn, rtol=1e-12)
    np.testing.assert_allclose(-poles.real / np.abs(poles), 0.7, rtol=1e-12)


def test_terms_sum_to_rnea_of_the_servo_acceleration(robot, rng):
    law = ComputedTorqueController(robot, Gains.from_natural_frequency(10.0, 1.0), 1e3)
    for _ in range(10):
        q, qd = _random_state(robot, rng)
        q_ref, qd_ref = q + rng.normal(0, 0.01, 10), qd + rng.normal(0, 0.1, 10)
        qdd_ref = rng.normal(0, 1.0, 10)
        terms = law.compute(q, qd, q_ref, qd_ref, qdd_ref, 1e-3)
        servo = qdd_ref + law.gains.kv * (qd_ref - qd) + law.gains.kp * (q_ref - q)
        # Second formulation: one recursive Newton-Euler pass with a = servo.
        np.testing.assert_allclose(terms.total, robot.inverse_dynamics(q, qd, servo),
                                   atol=1e-12, rtol=1e-10)
        np.testing.assert_allclose(terms.gravity, robot.gravity(q), atol=1e-13)
        np.testing.assert_allclose(terms.coriolis_centrifugal,
                                   robot.coriolis_centrifugal(q, qd), atol=1e-13)
        np.testing.assert_allclose(terms.inertial, robot.mass_matrix(q) @ servo, atol=1e-13)
        assert not terms.saturated.any()
        assert terms.as_array().shape == (len(TERM_NAMES), 10)


def test_exact_model_linearises_and_decouples(robot, rng):
    """Under the law, the true forward dynamics give qdd = qdd_d + Kv e_dot + Kp e exactly."""
    law = ComputedTorqueController(robot, Gains.from_natural_frequency(5.0, 0.8), 1e3)
    q, qd = _random_state(robot, rng)
    q_ref, qd_ref, qdd_ref = q + 0.02, qd - 0.3, rng.normal(0, 1.0, 10)
    tau = law.compute(q, qd, q_ref, qd_ref, qdd_ref, 1e-3).total
    qdd = robot.forward_dynamics(q, qd, tau)
    expected = qdd_ref + law.gains.kv * (qd_ref - qd) + law.gains.kp * (q_ref - q)
    np.testing.assert_allclose(qdd, expected, rtol=1e-8, atol=1e-8)


def test_mismatched_model_does_not_decouple(robot, rng):
    config = dataclasses.replace(load_config().controller, model_mass_scale=1.2)
    law = ComputedTorqueController.from_config(robot, config)
    q, qd = _random_state(robot, rng)
    tau = law.compute(q, qd, q, qd, np.zeros(10), 1e-3).total
    # Holding still: the scaled model over-compensates gravity by 20 %.
    np.testing.assert_allclose(tau, 1.2 * robot.gravity(q) + 1.2 *
                               robot.coriolis_centrifugal(q, qd), rtol=1e-9, atol=1e-12)


def test_saturation_clips_and_is_visible(robot):
    law = ComputedTorqueController(robot, Gains.from_natural_frequency(200.0, 1.0), 0.05)
    q = np.zeros(10)
    terms = law.compute(q, np.zeros(10), q + 0.5, np.zeros(10), np.zeros(10), 1e-3)
    unsaturated = terms.inertial + terms.coriolis_centrifugal + terms.gravity
    assert np.all(np.abs(terms.total) <= 0.05)
    assert terms.saturated.any()
    np.testing.assert_array_equal(terms.saturated, np.abs(unsaturated) > 0.05)
    np.testing.assert_allclose(terms.total[terms.saturated],
                               0.05 * np.sign(unsaturated[terms.saturated]))


def test_integral_accumulates_and_is_clamped(robot):
    gains = Gains.from_natural_frequency(10.0, 1.0, integral_gain=100.0)
    law = ComputedTorqueController(robot, gains, torque_limit=1e3, integral_limit=0.002)
    q = np.full(10, 0.1)
    error = np.linspace(-0.01, 0.01, 10)
    law.compute(q, np.zeros(10), q + error, np.zeros(10), np.zeros(10), 0.1)
    np.testing.assert_allclose(law.integral, error * 0.1)
    for _ in range(10):
        law.compute(q, np.zeros(10), q + error, np.zeros(10), np.zeros(10), 0.1)
    np.testing.assert_allclose(law.integral, np.clip(11 * error * 0.1, -0.002, 0.002))
    law.reset()
    assert not law.integral.any()


def test_integral_does_not_wind_up_while_saturated(robot):
    gains = Gains.from_natural_frequency(10.0, 1.0, integral_gain=100.0)
    law = ComputedTorqueController(robot, gains, torque_limit=1e-4, integral_limit=1.0)
    q = np.zeros(10)
    for _ in range(5):
        terms = law.compute(q, np.zeros(10), q + 0.3, np.zeros(10), np.zeros(10), 0.01)
    assert terms.saturated[0]
    assert law.integral[0] == 0.0


def test_torque_is_rnea_of_the_servo_in_its_documented_order(robot, rng):
    """
    Every path (compute, compute_into, torque_into) gives the same bits as the plain formula.

    The node and the in-process loop must produce identical numbers, so the servo's rounding
    is part of the contract: qdd_ref + K_v (qd_ref - qd), then + K_p (q_ref - q).
    """
    law = ComputedTorqueController(robot, Gains.from_natural_frequency(10.0, 1.0), 2.0)
    for _ in range(20):
        q, qd = _random_state(robot, rng)
        q_ref, qd_ref = q + rng.normal(0, 0.01, 10), qd + rng.normal(0, 0.1, 10)
        qdd_ref = rng.normal(0, 1.0, 10)
        servo = (qdd_ref + law.gains.kv * (qd_ref - qd)) + law.gains.kp * (q_ref - q)
        expected = np.clip(pin.rnea(robot.model, robot.model.createData(), q, qd, servo),
                           -2.0, 2.0)
        state, reference = stack_state(q, qd, np.empty(20)), np.concatenate([q_ref, qd_ref])
        rows, torque = np.empty((4, 10)), np.empty(10)
        saturated = law.compute_into(state, reference, qdd_ref, 1e-3, rows).copy()
        law.torque_into(state, reference, qdd_ref, 1e-3, torque)
        np.testing.assert_array_equal(law.compute(q, qd, q_ref, qd_ref, qdd_ref, 1e-3).total,
                                      expected)
        np.testing.assert_array_equal(rows[3], expected)
        np.testing.assert_array_equal(torque, expected)
        np.testing.assert_array_equal(saturated, np.abs(expected) == 2.0)


def _error_step_matrix(natural_frequency_hz, damping_ratio, h):
    """One semi-implicit Euler step of e'' = -K_p e - K_v e' (torque held over the step)."""
    wn = 2 * math.pi * natural_frequency_hz
    kp, kv = wn ** 2, 2 * damping_ratio * wn
    return np.array([[1 - kp * h ** 2, h * (1 - kv * h)], [-kp * h, 1 - kv * h]])


@pytest.mark.parametrize('zeta', [0.3, 0.7, 1.0, 2.0, 5.0])
@pytest.mark.parametrize('h', [1e-3, 5e-4])
def test_gain_limit_is_where_the_sampled_error_dynamics_lose_stability(zeta, h):
    """Truth: the spectral radius of the one-step map, not the closed-form Jury bound."""
    limit = gain_limit_hz(h, zeta)
    radius = [max(abs(np.linalg.eigvals(_error_step_matrix(f, zeta, h))))
              for f in (0.999 * limit, 1.001 * limit)]
    assert radius[0] < 1.0 < radius[1]


def test_gain_limit_at_one_kilohertz_critically_damped():
    jury = 2 * (math.sqrt(2) - 1) / (2 * math.pi * 1e-3)      # wn h < 2 (sqrt 2 - 1)
    assert gain_limit_hz(1e-3, 1.0) == pytest.approx(jury)
    assert round(gain_limit_hz(1e-3, 1.0), 2) == 131.85


def test_gains_beyond_the_margin_are_refused_naming_the_limit():
    check_gains(10.0, 1.0, 1e-3)
    check_gains(0.99 * GAIN_MARGIN * 131.85, 1.0, 1e-3)
    with pytest.raises(ValueError, match=r"natural_frequency_hz: 1000 Hz is not below "
                                         r"65\.92 Hz, 0\.5 of the sampled loop's stability "
                                         r"limit 131\.85 Hz"):
        check_gains(1000.0, 1.0, 1e-3)
    with pytest.raises(ValueError, match='not below'):
        check_gains(70.0, 1.0, 1e-3)


def test_plans_leaving_the_limits_are_refused():
    config = load_config()
    check_plan(paper_sweep(config.robot, config.planner).to_knots(), config.robot)
    zero = np.zeros((2, 10))
    at_3_rad = KnotTable([0.0, 1.0], np.full((2, 10), 3.0), zero, zero)
    with pytest.raises(TrajectoryLimitError, match='right_hip_pitch at t=0.000 s: position '
                                                   r'3\.0000 rad above upper limit 0\.7854'):
        check_plan(at_3_rad, config.robot)
    start = np.zeros(10)
    goal = start.copy()
    goal[3] = 2.0                           # the knee's full range in 0.2 s: too fast
    fast = KnotTable([0.0, 0.2], np.stack([start, goal]), zero, zero)
    with pytest.raises(TrajectoryLimitError, match='right_knee.*velocity .* exceeds limit '
                                                   r'10\.0000 rad/s'):
        check_plan(fast, with_changes(config.robot, joint_acceleration_limit=1e4))
    slow = KnotTable([0.0, 0.5], np.stack([start, goal]), zero, zero)
    with pytest.raises(TrajectoryLimitError,
                       match=r'acceleration .* exceeds limit 10\.0000 rad/s\^2'):
        check_plan(slow, with_changes(config.robot, joint_acceleration_limit=10.0))
    check_plan(slow, config.robot)


def test_torque_limit_above_the_effort_limit_is_refused():
    description = load_config().robot
    check_torque_limit(description.joint_effort_limit, description)
    with pytest.raises(ValueError, match=r"torque_limit: 25 N\*m exceeds the joints' effort "
                                         r'limit 20 N\*m \(joint_effort_limit\)'):
        check_torque_limit(25.0, description)
