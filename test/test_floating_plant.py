"""
The floating plant (:class:`biped_sim.floating_plant.FloatingPlant`) in process.

Truths: MuJoCo's own ``mj_step`` on a copy of the model (the plant's split step must be the
same physics bit for bit), the in-process loop's recorded run (the plant stepped alone with
its torques reproduces it), Newton's second law on Pinocchio's centre of mass (a push and
the measured contact forces change the linear momentum by their impulse; in free fall the
IMU reads zero, at rest +g up, the ZMP of the foot wrenches lies under the centre of mass)
and Pinocchio's placement of the start posture.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from biped_control import load_config
from biped_control.config import LEGS
from biped_control.motions import MotionError, make_motion, place_on_ground
from biped_control.wholebody import WholeBodyController
from biped_sim.floating_loop import run_floating
from biped_sim.floating_plant import FloatingPlant, Push

CONFIG = load_config()
FLOATING = dataclasses.replace(CONFIG.robot, base='floating')
DT = CONFIG.plant.timestep                  # s
G = CONFIG.robot.gravity                    # m/s^2


@pytest.fixture(scope='module')
def pin_model():
    return WholeBodyController(FLOATING).model


def momentum(pin_model, plant: FloatingPlant) -> np.ndarray:
    """Return the linear momentum m v_com [N s] (3,) of the plant's state, by Pinocchio."""
    data = pin_model.createData()
    q, v = plant.pinocchio_state()
    pin.centerOfMass(pin_model, data, q, v)
    return pin.computeTotalMass(pin_model) * data.vcom[0].copy()


class Stand:
    """The whole-body QP of the `stand` motion, stepping a plant from its start at rest."""

    def __init__(self, plant: FloatingPlant) -> None:
        self.plant, self.k = plant, 0
        self.motion = make_motion('stand', FLOATING)
        self.controller = WholeBodyController(FLOATING)
        plant.reset(self.motion.start.q[7:])

    def run(self, steps: int, each=None) -> None:
        """Take `steps` steps; call `each()` after each of them."""
        for _ in range(steps):
            t = self.k * DT
            q, v = self.plant.pinocchio_state()
            report = self.controller.step(t, q, v, self.motion.reference(t))
            assert report.fall is None, report.fall
            self.plant.step(report.tau)
            self.k += 1
            if each is not None:
                each()


def airborne(plant: FloatingPlant, height: float = 0.5) -> None:
    """Lift the plant's zero-pose start `height` m off the ground, at rest."""
    q = place_on_ground(FLOATING, np.zeros(10))
    q[2] += height
    plant.reset_floating(q)


def test_a_step_is_mujocos_mj_step_bit_for_bit():
    """The split step (mj_step2, measure, mj_step1) is MuJoCo's mj_step on the same model."""
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    motion = make_motion('squat', FLOATING)
    plant.reset(motion.start.q[7:])
    model = plant.model
    data = mujoco.MjData(model)
    data.qpos[:] = plant.data.qpos
    rng = np.random.default_rng(5)
    for k in range(300):
        tau = rng.normal(0.0, 0.3, 10)
        plant.step(tau)
        data.ctrl[:] = tau
        mujoco.mj_step(model, data)
        np.testing.assert_array_equal(plant.data.qpos, data.qpos, err_msg=f'step {k}')
        np.testing.assert_array_equal(plant.data.qvel, data.qvel, err_msg=f'step {k}')
    assert plant.time == data.time


def test_the_plant_alone_reproduces_the_in_process_loop():
    """Stepped with a run_floating run's torques, the plant gives its states and wrenches."""
    motion = make_motion('sway', FLOATING)
    push = Push(np.array([0.0, 15.0, 0.0]), start=0.15, duration=0.05)
    result = run_floating(motion, duration=0.3, push=push)
    assert result.fall is None
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    plant.reset(motion.start.q[7:])
    plant.schedule(push)
    np.testing.assert_array_equal(plant.data.qpos, result.qpos[0])
    for k, tau in enumerate(result.tau[:-1]):
        plant.step(tau)
        np.testing.assert_array_equal(plant.data.qpos, result.qpos[k + 1], err_msg=f'step {k}')
        np.testing.assert_array_equal(plant.sole_wrenches, result.wrenches[k])


def test_standing_wrenches_carry_the_weight_under_the_com_and_the_imu_reads_g(pin_model):
    """At rest under the QP: foot forces sum to m g, their ZMP is under the CoM, IMU +g up."""
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    standing = Stand(plant)
    # At t = 0 no step has led to the state: no wrench, the specific force of rest.
    np.testing.assert_array_equal(plant.foot_wrenches, np.zeros((2, 6)))
    np.testing.assert_allclose(plant.imu()[2], [0.0, 0.0, G], atol=1e-12)
    standing.run(500)
    weight = pin.computeTotalMass(pin_model) * G
    force = plant.foot_wrenches[:, :3].sum(axis=0)
    moment = plant.foot_wrenches[:, 3:].sum(axis=0)     # about the world origin
    np.testing.assert_allclose(force, [0.0, 0.0, weight], atol=1e-3 * weight)
    np.testing.assert_allclose(plant.foot_wrenches[:, 2], weight / 2, rtol=0.05)  # both feet
    zmp = np.array([-moment[1], moment[0]]) / force[2]
    data = pin_model.createData()
    com = pin.centerOfMass(pin_model, data, plant.pinocchio_state()[0])
    np.testing.assert_allclose(zmp, com[:2], atol=1e-4)             # m
    orientation, gyro, specific_force = plant.imu()
    np.testing.assert_array_equal(orientation, plant.base_state()[0][3:])
    np.testing.assert_allclose(specific_force, [0.0, 0.0, G], atol=0.01)
    np.testing.assert_allclose(gyro, np.zeros(3), atol=1e-3)        # rad/s


def test_in_free_fall_the_imu_reads_zero_and_no_foot_carries_anything():
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    airborne(plant)
    for _ in range(50):
        plant.step(np.zeros(10))
    np.testing.assert_allclose(plant.imu()[2], np.zeros(3), atol=1e-9)
    np.testing.assert_array_equal(plant.foot_wrenches, np.zeros((2, 6)))
    assert plant.contacts == []
    _, twist = plant.base_state()
    np.testing.assert_allclose(twist[:3], [0.0, 0.0, -G * 50 * DT], rtol=1e-9, atol=1e-12)


def test_a_push_changes_the_momentum_by_its_impulse_in_the_air(pin_model):
    """Airborne: a push F for T and gravity change m v_com by (F + m g) T, T in whole steps."""
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    airborne(plant)
    force, start, duration = np.array([12.0, -7.0, 3.0]), 0.02, 0.05
    plant.schedule(Push(force, start, duration))
    before = momentum(pin_model, plant)
    steps = 100
    for _ in range(steps):
        plant.step(np.zeros(10))
    change = momentum(pin_model, plant) - before
    mass = pin.computeTotalMass(pin_model)
    expected = force * duration + np.array([0.0, 0.0, -mass * G]) * steps * DT
    # Exact without the push (free fall); the push swings the limp legs, and the momentum of
    # a step's new velocities in its old posture is what the integration conserves: 2e-5.
    # One step more or less of the push would be 2 %.
    np.testing.assert_allclose(change, expected, rtol=1e-4)


def test_a_push_while_standing_is_balanced_by_the_measured_contact_forces(pin_model):
    """On the ground: d(m v_com) = (push + foot forces + m g) dt, the forces as measured."""
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    standing = Stand(plant)
    standing.run(200)
    mass = pin.computeTotalMass(pin_model)
    before = momentum(pin_model, plant)
    force = np.array([20.0, 0.0, 0.0])
    plant.push_now(force, duration=0.05)
    impulses = []
    standing.run(50, lambda: impulses.append(
        DT * (plant.foot_wrenches[:, :3].sum(axis=0) + [0.0, 0.0, -mass * G])))
    change = momentum(pin_model, plant) - before
    push_impulse = force * 0.05
    np.testing.assert_allclose(change, push_impulse + np.sum(impulses, axis=0),
                               atol=1e-4 * push_impulse[0])
    assert change[0] > 0.1 * push_impulse[0]        # the push did move the robot forward


def test_pushes_act_in_their_window_and_a_reset_ends_the_requested_ones():
    settings = dataclasses.replace(CONFIG.plant, push_force=(5.0, 0.0, 0.0), push_start=0.01,
                                   push_duration=0.02)
    plant = FloatingPlant(FLOATING, settings)
    assert [plant.push_force(t)[0] for t in (0.0, 0.01, 0.029, 0.03)] == [0.0, 5.0, 5.0, 0.0]
    for _ in range(5):
        plant.step(np.zeros(10))
    push = plant.push_now([0.0, 2.0, 0.0])          # from the next step, for push_duration
    assert (push.start, push.duration) == (5 * DT, 0.02)
    np.testing.assert_array_equal(plant.push_force(0.012), [5.0, 2.0, 0.0])
    np.testing.assert_array_equal(plant.data.xfrc_applied[plant.model.body('torso').id, :3],
                                  [0.0, 0.0, 0.0])     # the last step had none
    plant.step(np.zeros(10))
    np.testing.assert_array_equal(plant.data.xfrc_applied[plant.model.body('torso').id, :3],
                                  [0.0, 2.0, 0.0])
    plant.reset(np.zeros(10))
    np.testing.assert_array_equal(plant.push_force(0.012), [5.0, 0.0, 0.0])  # schedule stays


def test_reset_stands_the_posture_on_the_ground_at_rest():
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    motion = make_motion('squat', FLOATING)
    plant.step(np.full(10, 1.0))
    plant.reset(motion.start.q[7:])
    pose, twist = plant.base_state()
    np.testing.assert_array_equal(pose, motion.start.q[:7])
    np.testing.assert_array_equal(plant.q, motion.start.q[7:])
    np.testing.assert_array_equal(twist, np.zeros(6))
    np.testing.assert_array_equal(plant.qd, np.zeros(10))
    assert plant.time == 0.0
    soles = [plant.data.site(f'{leg}_sole').xpos[2] for leg in LEGS]
    np.testing.assert_allclose(soles, 0.0, atol=1e-12)
    with pytest.raises(MotionError, match='the soles are not level'):
        plant.reset(np.radians([10.0, 0, 0, 0, 0, 0, 0, 0, 0, 0]))


def test_commands_are_clamped_to_the_effort_limit():
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    limit = FLOATING.joint_effort_limit
    tau = np.array([0.5, 100.0, -100.0, 0, 0, 0, 0, 0, 0, limit])
    clamped = plant.step(tau)
    np.testing.assert_array_equal(plant.command, np.clip(tau, -limit, limit))
    assert clamped.tolist() == [False, True, True] + [False] * 7


def test_the_fixed_base_is_refused():
    with pytest.raises(ValueError, match="needs base 'floating', got 'fixed'"):
        FloatingPlant(CONFIG.robot, CONFIG.plant)
