"""
The in-process closed loop (MuJoCo + computed torque) on the paper's sweep.

Truths: the issue's error bounds, and the analytic steady-state errors that partitioned PD
must settle to under a constant load or a mass mismatch (derived from the error dynamics,
not from the simulator).
"""

import numpy as np
import pinocchio as pin
import pytest

from biped_control import load_config, load_robot
from biped_control.config import with_changes
from biped_control.control import ComputedTorqueController, Gains, stack_state
from biped_control.scenarios import paper_sweep
from biped_sim import run_closed_loop
from biped_sim.plant import MujocoPlant, disturbance_torque

STUDY_KI = 1e5   # 1/s^3; stable for K_i < K_v K_p ~ 5e5 at f_n = 10 Hz, zeta = 1


@pytest.fixture(scope='module')
def config():
    return load_config()


@pytest.fixture(scope='module')
def sweep(config):
    return paper_sweep(config.robot, config.planner)


@pytest.fixture(scope='module')
def exact(config, sweep):
    return run_closed_loop(sweep, sweep.duration + 1.0, config=config)


def _max_errors(result):
    return np.array([row.max for row in result.joint_errors()])


def test_exact_model_tracks_the_sweep(exact, sweep):
    assert exact.q.shape == (6001, 10) and exact.terms.shape == (6001, 4, 10)
    np.testing.assert_allclose(exact.t[-1], 6.0, atol=1e-9)
    for row in exact.joint_errors():
        assert row.rms < 1e-4, row
        assert row.max < 1e-3, row
    # The reference recorded is the plan, and the sweep ends on the goal.
    q_ref, _, _ = sweep.sample(exact.t[3000])
    np.testing.assert_array_equal(exact.q_ref[3000], q_ref)
    np.testing.assert_allclose(exact.q[-1], sweep.goal, atol=1e-6)


def test_terms_add_up_to_the_applied_torque(exact):
    np.testing.assert_allclose(exact.terms[:, :3].sum(axis=1), exact.terms[:, 3], atol=1e-12)
    assert np.all(np.abs(exact.terms[:, 3]) <= load_config().controller.torque_limit)


def test_torque_only_run_moves_exactly_like_the_full_one(config, sweep):
    """terms=False: one RNEA per step, the same torque and motion bit for bit, PID included."""
    controller = with_changes(config.controller, integral_gain=STUDY_KI, torque_limit=0.5)
    plant = with_changes(config.plant, disturbance_amplitude=(0.05,) * 10)
    full = run_closed_loop(sweep, 1.0, config=config, controller=controller, plant=plant)
    lean = run_closed_loop(sweep, 1.0, config=config, controller=controller, plant=plant,
                           terms=False)
    assert np.any(np.abs(full.terms[:, 3]) == 0.5)          # saturation was exercised
    np.testing.assert_array_equal(lean.q, full.q)
    np.testing.assert_array_equal(lean.qd, full.qd)
    np.testing.assert_array_equal(lean.terms[:, 3], full.terms[:, 3])
    assert np.isnan(lean.terms[:, :3]).all()


def test_runs_are_deterministic(config, sweep, exact):
    again = run_closed_loop(sweep, sweep.duration + 1.0, config=config)
    np.testing.assert_array_equal(again.q, exact.q)
    np.testing.assert_array_equal(again.terms, exact.terms)


@pytest.mark.parametrize('scale', [0.8, 1.2])
def test_mass_mismatch_settles_to_the_analytic_offset(config, sweep, exact, scale):
    controller = with_changes(config.controller, model_mass_scale=scale)
    result = run_closed_loop(sweep, sweep.duration + 1.0, config=config, controller=controller)
    assert np.all(_max_errors(result) > 100 * _max_errors(exact))
    # At rest: scale * (M Kp e + G) = G  =>  e = (1 - scale) / scale * M^-1 G / Kp.
    robot = load_robot()
    q_final = result.q[-1]
    kp = (2 * np.pi * config.controller.natural_frequency_hz) ** 2
    expected = (1 - scale) / scale * np.linalg.solve(robot.mass_matrix(q_final),
                                                     robot.gravity(q_final)) / kp
    np.testing.assert_allclose(result.error[-1], expected, rtol=2e-3, atol=1e-6)


def test_disturbance_leaves_the_analytic_pd_offset(config, sweep, exact):
    plant = with_changes(config.plant, disturbance_amplitude=(0.01,) * 10)
    result = run_closed_loop(sweep, sweep.duration + 1.0, config=config, plant=plant)
    assert np.all(_max_errors(result) > 100 * _max_errors(exact))
    # At rest: M Kp e + G + tau_d = G  =>  e = -M^-1 tau_d / Kp, tau_d at the final pose.
    robot = load_robot()
    q_final = result.q[-1]
    kp = (2 * np.pi * config.controller.natural_frequency_hz) ** 2
    tau_d = disturbance_torque(np.full(10, 0.01), q_final)
    np.testing.assert_allclose(result.disturbance[-1], tau_d)
    expected = -np.linalg.solve(robot.mass_matrix(q_final), tau_d) / kp
    np.testing.assert_allclose(result.error[-1], expected, rtol=2e-3, atol=1e-6)
    # Some joints miss their target by far more than the 1 mrad the exact loop holds.
    assert np.max(np.abs(result.error[-1])) > 1e-2


@pytest.mark.parametrize('scale, amplitude', [(1.0, 0.01), (0.8, 0.0), (1.2, 0.0),
                                              (0.8, 0.01)])
def test_integral_term_brings_the_error_back(config, sweep, scale, amplitude):
    controller = with_changes(config.controller, model_mass_scale=scale,
                              integral_gain=STUDY_KI)
    plant = with_changes(config.plant, disturbance_amplitude=(amplitude,) * 10)
    result = run_closed_loop(sweep, sweep.duration + 2.0, config=config, controller=controller,
                             plant=plant)
    for row in result.joint_errors():
        assert row.final < 1e-3, row


def test_pid_run_is_the_documented_law_step_by_step(config, sweep):
    """
    The loop's PID with anti-windup is the formula of the control module, bit for bit.

    A plain loop on its own plant, written from the documented expressions (new arrays at
    every step, ``np.where`` and ``np.clip``): v = qdd_ref + K_v (qd_ref - qd) + K_p e +
    K_i integral, tau = clip(rnea(q, qd, v)); the integral becomes clip(integral + e dt)
    except on a joint saturated in the direction of its error. Saturation, the integral's
    clamp and its stop while saturated all happen in this run.
    """
    controller = with_changes(config.controller, integral_gain=STUDY_KI, torque_limit=0.5,
                              integral_limit=1e-4)
    plant_config = with_changes(config.plant, disturbance_amplitude=(0.05,) * 10)
    run = run_closed_loop(sweep, 1.0, config=config, controller=controller, plant=plant_config,
                          terms=False)
    plant = MujocoPlant(config.robot, plant_config)
    plant.reset(sweep.sample(0.0)[0])
    model = load_robot().model
    data = model.createData()
    wn = 2 * np.pi * controller.natural_frequency_hz
    kp, kv, ki = wn ** 2, 2 * controller.damping_ratio * wn, controller.integral_gain
    limit, clamp = controller.torque_limit, controller.integral_limit
    q_ref, qd_ref, qdd_ref = sweep.sample(run.t)
    integral = np.zeros(10)
    stopped = clamped = 0
    for k in range(len(run.t)):
        q, qd = plant.q.copy(), plant.qd.copy()
        np.testing.assert_array_equal(q, run.q[k])
        np.testing.assert_array_equal(qd, run.qd[k])
        e = q_ref[k] - q
        servo = qdd_ref[k] + kv * (qd_ref[k] - qd) + kp * e + ki * integral
        law = pin.rnea(model, data, q, qd, servo)
        tau = np.clip(law, -limit, limit)
        np.testing.assert_array_equal(tau, run.terms[k, 3])
        winding = (tau != law) & (np.sign(e) == np.sign(law))
        dt = 0.0 if k == 0 else plant_config.timestep      # no step before the first state
        following = np.clip(integral + e * dt, -clamp, clamp)
        stopped += np.count_nonzero(winding & (following != integral))
        clamped += np.count_nonzero(np.abs(following) == clamp)
        integral = np.where(winding, integral, following)
        plant.step(tau)
    assert np.any(np.abs(run.terms[:, 3]) == limit)
    assert stopped > 0 and clamped > 0


@pytest.mark.parametrize('clamp', [1e-3, 0.0])
def test_the_loop_s_integrator_is_the_documented_formula_to_the_bit(clamp):
    """
    The integral the loop's controller keeps, step by step, has the formula's very bits.

    At random states around a reference, some joints saturated: clip(integral + e dt, +-clamp)
    where no joint winds up, the sign of a zero included (a zero clamp gives signed zeros).
    """
    rng = np.random.default_rng(7)
    robot = load_robot()
    data = robot.model.createData()
    gains = Gains.from_natural_frequency(10.0, 1.0, STUDY_KI)
    law = ComputedTorqueController(robot, gains, torque_limit=0.05, integral_limit=clamp)
    integral, state, torque, zero = np.zeros(10), np.empty(20), np.empty(10), np.zeros(10)
    winding_steps = 0
    for _ in range(300):
        q, qd = rng.uniform(-0.5, 0.5, 10), rng.normal(0.0, 0.5, 10)
        reference = np.concatenate([q + rng.normal(0.0, 2e-3, 10), qd])
        law.torque_into(stack_state(q, qd, state), reference, zero, 1e-3, torque)
        e = reference[:10] - q
        servo = zero + gains.kv * (reference[10:] - qd) + gains.kp * e + gains.ki * integral
        law_torque = pin.rnea(robot.model, data, q, qd, servo)
        np.testing.assert_array_equal(torque, np.clip(law_torque, -0.05, 0.05))
        winding = (torque != law_torque) & (np.sign(e) == np.sign(law_torque))
        winding_steps += bool(winding.any())
        integral = np.where(winding, integral, np.clip(integral + e * 1e-3, -clamp, clamp))
        assert law.integral.tobytes() == integral.tobytes()
    assert winding_steps > 0


def test_the_plant_applies_the_documented_disturbance_to_the_bit(config):
    """The plant's in-place disturbance is disturbance_torque's at every state it steps to."""
    amplitude = np.linspace(-0.05, 0.08, 10)
    plant = MujocoPlant(config.robot, with_changes(config.plant,
                                                   disturbance_amplitude=tuple(amplitude)))
    rng = np.random.default_rng(3)
    plant.reset(rng.uniform(-0.5, 0.5, 10) * np.array([1, 1, 1, 1, -1] * 2),
                rng.normal(0.0, 1.0, 10))
    for _ in range(200):
        q = plant.q.copy()
        plant.step(rng.normal(0.0, 0.5, 10))
        assert plant.data.qfrc_applied.tobytes() == disturbance_torque(amplitude, q).tobytes()
