"""The computed-torque law against the model it inverts, and its saturation and integrator."""

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from biped_control import load_config, load_robot
from biped_control.control import ComputedTorqueController, Gains, stack_state
from biped_control.ros.topics import TERM_NAMES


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
