"""
The hard stops hold a joint driven at the effort limit, on both bases, in MuJoCo directly.

Truths: the description's joint limits, the plant's ``hard_stop_margin_deg`` and the bound the
issue sets, ``hard_stop_margin_deg + 1`` degree past a limit for 10 s of sim time; the drive's
torque-speed line written out from its definition; MuJoCo's own step of the same model for
the commands below the limit. Each test fails on the plant before the tuned stops and drives
(the ankle went 909 deg past its limit within 2 s and MuJoCo reset itself).
"""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np
import pytest

from biped_control import load_config
from biped_control.config import N_JOINTS
from biped_sim.floating.plant import FloatingPlant
from biped_sim.plant import MujocoPlant

CONFIG = load_config()
NAMES = CONFIG.robot.joint_names
LOWER = np.tile(CONFIG.robot.lower_limits, 2)        # rad
UPPER = np.tile(CONFIG.robot.upper_limits, 2)        # rad
LIMIT = CONFIG.robot.joint_effort_limit              # N m
HOLD = 10.0                                          # s of sim time driven into the stop
BOUND = np.radians(CONFIG.plant.hard_stop_margin_deg + 1.0)   # rad past a joint limit
REACHED = np.radians(CONFIG.plant.hard_stop_margin_deg - 0.1)  # rad: at the stop
FLOATING = dataclasses.replace(CONFIG.robot, base='floating')


def past_limits(q: np.ndarray) -> np.ndarray:
    """How far each joint is outside its joint limits (10,) [rad], 0 inside."""
    return np.maximum(np.maximum(q - UPPER, LOWER - q), 0.0)


def drive(plant, tau: np.ndarray, duration: float = HOLD) -> tuple[np.ndarray, float]:
    """Step `plant` with `tau` for `duration`; return the worst excursion (10,) and speed."""
    worst, speed = np.zeros(N_JOINTS), 0.0
    for _ in range(int(round(duration / plant.timestep))):
        plant.step(tau)
        np.maximum(worst, past_limits(plant.q), out=worst)
        speed = max(speed, float(np.max(np.abs(plant.qd))))
    return worst, speed


def _message(worst: np.ndarray) -> str:
    return ', '.join(f'{name} {np.degrees(w):.3f} deg' for name, w in zip(NAMES, worst))


@pytest.fixture(scope='module')
def fixed() -> MujocoPlant:
    return MujocoPlant(CONFIG.robot, CONFIG.plant)


@pytest.fixture(scope='module')
def floating() -> FloatingPlant:
    return FloatingPlant(FLOATING, CONFIG.plant)


@pytest.mark.parametrize('sign', [1.0, -1.0], ids=['upper', 'lower'])
@pytest.mark.parametrize('joint', range(N_JOINTS), ids=NAMES)
def test_a_fixed_base_joint_driven_at_the_effort_limit_stays_at_its_stop(fixed, joint, sign):
    """From the opposite joint limit (the longest run-up), the others at zero torque."""
    q0 = np.zeros(N_JOINTS)
    q0[joint] = LOWER[joint] if sign > 0 else UPPER[joint]
    fixed.reset(q0)
    tau = np.zeros(N_JOINTS)
    tau[joint] = sign * LIMIT
    worst, _ = drive(fixed, tau)
    assert worst[joint] <= BOUND, _message(worst)
    assert worst[joint] > REACHED            # it did reach its stop


@pytest.mark.parametrize('sign', [1.0, -1.0], ids=['upper', 'lower'])
@pytest.mark.parametrize('joint', range(N_JOINTS), ids=NAMES)
def test_a_floating_base_joint_driven_at_the_effort_limit_stays_at_its_stop(floating, joint,
                                                                            sign):
    """Standing at the zero pose, then one joint saturated: the robot falls over on it."""
    floating.reset(np.zeros(N_JOINTS))
    tau = np.zeros(N_JOINTS)
    tau[joint] = sign * LIMIT
    worst, _ = drive(floating, tau)
    assert worst[joint] <= BOUND, _message(worst)
    assert worst[joint] > REACHED


@pytest.mark.parametrize('base', ['fixed', 'floating'])
@pytest.mark.parametrize('command', [1e6, -1e6, 'alternating'])
def test_every_joint_saturated_at_once_stays_at_its_stops(fixed, floating, base, command):
    """The issue's +-1e6 commands on every joint (clamped to the limit), for 10 s."""
    plant = fixed if base == 'fixed' else floating
    plant.reset(np.zeros(N_JOINTS))
    worst = np.zeros(N_JOINTS)
    for k in range(int(round(HOLD / plant.timestep))):
        value = (1e6 if k % 2 else -1e6) if command == 'alternating' else command
        plant.step(np.full(N_JOINTS, value))
        np.maximum(worst, past_limits(plant.q), out=worst)
    assert np.all(worst <= BOUND), _message(worst)


def test_a_saturated_joint_runs_at_most_at_the_no_load_speed(fixed):
    """The ankle, 7e-5 kg m^2 about its axis, driven at +-20 N m across its range."""
    ankle = NAMES.index('right_ankle')
    fixed.reset(np.zeros(N_JOINTS))
    tau = np.zeros(N_JOINTS)
    tau[ankle] = LIMIT
    speeds = []
    for _ in range(120):                    # 120 ms: it crosses its range, then stops
        fixed.step(tau)
        speeds.append(fixed.qd[ankle])
    no_load = CONFIG.plant.no_load_speed
    assert max(speeds) <= no_load * 1.01
    assert max(speeds) >= 0.95 * no_load     # it ran at the line's end, not slower
    assert speeds[-1] == pytest.approx(0.0, abs=0.5)    # and came to rest at its stop


def test_the_drive_gives_the_torque_speed_line_beyond_its_limit(fixed):
    """Beyond the voltage limit the actuator's force is +-L - B qd, below it the command."""
    b = LIMIT / CONFIG.plant.no_load_speed
    fixed.reset(np.zeros(N_JOINTS), np.full(N_JOINTS, 6.0))        # all at 6 rad/s
    tau = np.array([LIMIT, -LIMIT, 5.0, 15.0, -15.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    fixed.step(tau)
    force = fixed.data.actuator_force
    # +L at +6 rad/s: voltage L + 6 B = 30 > L, so L - 6 B = 10; -L at +6 rad/s: braking,
    # voltage -L + 6 B = -10 within the supply: the command; 5 N m: 15 within: the command;
    # 15 N m: 25 beyond: L - 6 B = 10; -15: -5 within. Zero: 6 B = 10 within.
    expected = np.array([LIMIT - 6.0 * b, -LIMIT, 5.0, LIMIT - 6.0 * b, -15.0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(force, expected, rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(fixed.command, np.clip(tau, -LIMIT, LIMIT))


def test_below_its_limit_the_drive_is_mujocos_plain_motor_bit_for_bit(fixed):
    """Commands of a controller's size: the plant's steps are mj_step's on a plain copy."""
    q0 = np.radians(np.tile([10.0, 20.0, 5.0, 30.0, -5.0], 2))
    fixed.reset(q0)
    model = copy.copy(fixed.model)
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    rng = np.random.default_rng(3)
    for k in range(500):
        # The posture hold plus a little noise: moving, far below the drives' limit.
        tau = fixed.hold_torque(q0, 5.0) + rng.normal(0.0, 0.01, N_JOINTS)
        fixed.step(tau)
        data.ctrl[:] = tau
        mujoco.mj_step(model, data)
        np.testing.assert_array_equal(fixed.data.qpos, data.qpos, err_msg=f'step {k}')
        np.testing.assert_array_equal(fixed.data.qvel, data.qvel, err_msg=f'step {k}')
    assert np.max(np.abs(fixed.qd)) > 0.01


def test_a_hold_right_after_a_step_at_the_limit_is_the_plain_robot_s(fixed):
    """The drive's step armature is numerics: M(q) of the posture hold leaves it out."""
    fixed.reset(np.zeros(N_JOINTS))
    drive(fixed, np.full(N_JOINTS, LIMIT), 0.01)
    assert np.any(fixed.model.dof_armature)              # the last step was at the limit
    plain = MujocoPlant(CONFIG.robot, CONFIG.plant)
    plain.reset(fixed.q.copy(), fixed.qd.copy())
    target = np.zeros(N_JOINTS)
    np.testing.assert_allclose(fixed.hold_torque(target, 5.0), plain.hold_torque(target, 5.0),
                               rtol=1e-12, atol=1e-12)


def test_a_reset_after_the_limit_is_a_fresh_plant(fixed):
    """A drive left at its limit by one run does not change the next run after a reset."""
    fixed.reset(np.zeros(N_JOINTS))
    drive(fixed, np.full(N_JOINTS, LIMIT), 0.05)
    fresh = MujocoPlant(CONFIG.robot, CONFIG.plant)
    for plant in (fixed, fresh):
        plant.reset(np.zeros(N_JOINTS))
        drive(plant, np.full(N_JOINTS, 0.3), 0.2)
    np.testing.assert_array_equal(fixed.q, fresh.q)
    np.testing.assert_array_equal(fixed.qd, fresh.qd)
