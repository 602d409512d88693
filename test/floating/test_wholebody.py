"""
The floating biped under whole-body inverse dynamics: the QP's physics, and the motions in MuJoCo.

The QP's forces are checked against what they must satisfy (friction pyramid, CoP inside each
foot, torque limits) and against Pinocchio's centroidal dynamics, an algorithm the QP does not
use: the contact forces plus gravity equal the rate of change of the centroidal momentum of
the QP's accelerations. The closed-loop runs (1 kHz, a few seconds each) check standing
drift, the measured ZMP against the support polygon and against the planned ZMP, that each
motion ends upright, that a hard push ends in one reported line, and bit-identical reruns.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from biped_control import load_config
from biped_control.config import LEGS
from biped_control.floating.contact import centre_of_pressure
from biped_control.floating.motions import MOTION_NAMES, MotionError, make_motion
from biped_control.floating.wholebody import (
    WholeBodyController, WholeBodySettings, pd_gains, torso_tilt)
from biped_sim.floating.loop import Push, run_floating

STAND_TIME = 5.0        # s
SETTLE_TIME = 0.5       # s, the soles sink into MuJoCo's soft contact meanwhile
TOL_N = 1e-5            # N, the QP's constraint tolerance on a force


@pytest.fixture(scope='module')
def description():
    return dataclasses.replace(load_config().robot, base='floating')


@pytest.fixture(scope='module')
def runs(description):
    """Each motion run once, in full (stand for STAND_TIME)."""
    return {name: run_floating(make_motion(name, description),
                               duration=STAND_TIME if name == 'stand' else None)
            for name in MOTION_NAMES}


def _states(description):
    """Start states of every motion, at rest and moving with both soles still."""
    rng = np.random.default_rng(3)
    model = WholeBodyController(description).model
    data = model.createData()
    for name in MOTION_NAMES:
        motion = make_motion(name, description)
        q = motion.start.q
        yield motion, q, np.zeros(16)
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        soles = np.vstack([pin.getFrameJacobian(model, data, model.getFrameId(f'{leg}_sole'),
                                                pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                           for leg in LEGS])
        still = np.eye(16) - np.linalg.pinv(soles) @ soles
        yield motion, q, still @ rng.normal(0.0, 0.2, 16)


def test_the_equality_optimum_is_proxqps_optimum_and_a_pressed_bound_goes_to_proxqp(
        description, monkeypatch):
    """
    The step's shortcut against the full QP solved by ProxQP, on the same states.

    A sway in MuJoCo under the controller, replayed by a second controller whose shortcut is
    off (every step ProxQP's): the same torques and accelerations to ProxQP's tolerance. Then a
    CoM acceleration no friction cone allows: the shortcut's optimum breaks a bound, so the
    step is ProxQP's, and its forces keep the pyramid.
    """
    from biped_control.floating import wholebody
    shortcut = WholeBodyController(description)
    motion = make_motion('sway', description)
    run = run_floating(motion, duration=1.0)
    assert run.fall is None
    pinocchio_q = np.concatenate([run.base_position, np.roll(run.base_quaternion, -1, axis=1),
                                  run.qpos[:, 7:]], axis=1)
    reports = [shortcut.step(t, q, np.zeros(16), motion.reference(t))
               for t, q in zip(run.t[::50], pinocchio_q[::50])]
    assert {report.status for report in reports} == {wholebody.EQUALITY_OPTIMUM}
    monkeypatch.setattr(wholebody, '_equality_optimum', lambda problem: None)
    full = WholeBodyController(description)
    for t, q, expected in zip(run.t[::50], pinocchio_q[::50], reports):
        report = full.step(t, q, np.zeros(16), motion.reference(t))
        assert report.status == 'PROXQP_SOLVED'
        np.testing.assert_allclose(report.tau, expected.tau, rtol=0.0, atol=1e-5)
        np.testing.assert_allclose(report.acceleration, expected.acceleration, rtol=0.0,
                                   atol=1e-4)
    monkeypatch.undo()
    reference = motion.reference(0.0)
    shove = dataclasses.replace(reference, com_acceleration=np.array([30.0, 0.0, 0.0]))
    pressed = WholeBodyController(description).step(0.0, motion.start.q, np.zeros(16), shove)
    assert pressed.status.startswith('PROXQP_'), pressed.status
    forces = pressed.planned.corner_forces.reshape(-1, 3)
    mu = shortcut.friction
    assert (forces[:, 2] >= -TOL_N).all()
    assert (np.abs(forces[:, :2]) <= mu * forces[:, 2:3] + TOL_N).all()


def test_qp_forces_obey_cones_cop_torque_limits_and_newton_euler(description):
    """Corner forces in the friction pyramid, CoP in each sole; sum = d(momentum)/dt - m g."""
    controller = WholeBodyController(description)
    model = controller.model
    data = model.createData()
    mu = controller.friction
    assert mu < description.ground_friction
    mass = pin.computeTotalMass(model)
    gravity = model.gravity.linear
    for motion, q, v in _states(description):
        report = controller.step(0.0, q, v, motion.reference(0.7))
        assert report.solved and report.fall is None
        f = report.planned.corner_forces
        assert np.all(f[..., 2] >= -TOL_N)
        assert np.all(np.abs(f[..., :2]) <= mu * f[..., 2:3] + TOL_N)
        assert np.all(np.abs(report.tau) <= description.joint_effort_limit)
        for leg in range(2):
            sole = controller.data.oMf[controller.soles[leg]]
            force, moment = report.planned.wrenches[leg, :3], report.planned.wrenches[leg, 3:]
            cop = centre_of_pressure(force, moment, sole.translation, sole.translation[2])
            local = sole.rotation.T @ (cop - sole.translation)
            half = 0.5 * np.array(description.foot_size[:2])
            assert np.all(np.abs(local[:2]) <= half + 1e-9)
        # Newton-Euler on the whole robot, by Pinocchio's centroidal dynamics.
        pin.computeCentroidalMomentumTimeVariation(model, data, q, v, report.acceleration)
        com = data.com[0]
        points = report.planned.corners.reshape(-1, 3)
        forces = f.reshape(-1, 3)
        np.testing.assert_allclose(data.dhg.linear, forces.sum(axis=0) + mass * gravity,
                                   rtol=0.0, atol=1e-6 * mass * 9.81)
        np.testing.assert_allclose(data.dhg.angular,
                                   np.cross(points - com, forces).sum(axis=0),
                                   rtol=0.0, atol=1e-6 * mass * 9.81 * 0.1)
        # And the joint torques are the rest of the same dynamics: M a + h = S^T tau + J^T f.
        rnea = pin.rnea(model, data, q, v, report.acceleration)
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        contact = sum(pin.getFrameJacobian(model, data, frame,
                                           pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).T
                      @ report.planned.wrenches[leg] for leg, frame in enumerate(controller.soles))
        np.testing.assert_allclose(rnea - contact, np.concatenate((np.zeros(6), report.tau)),
                                   rtol=0.0, atol=1e-5)


def test_a_lifted_foot_follows_its_swing_task_and_carries_nothing(description):
    """
    Left foot lifted: no force on it, the stance sole still, the lifted one follows its PD.

    It accelerates towards a target 5 mm above or below it, with at least half of what its
    PD asks. The CoM and torso tasks are weighted down: with the CoM beside the stance foot they
    would rightly win over the swing foot (the stance foot's CoP bounds the whole body's
    moment, so the swing foot gets part of its acceleration only).
    """
    controller = WholeBodyController(description, WholeBodySettings(com_weight=1e-6,
                                                                    torso_weight=1e-6))
    model, data = controller.model, controller.model.createData()
    motion = make_motion('squat', description)
    q, v = motion.start.q, np.zeros(16)
    kp, _ = pd_gains(controller.settings.foot_hz, controller.settings.damping_ratio)
    frames = [model.getFrameId(f'{leg}_sole') for leg in LEGS]
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for offset in (0.005, -0.005):
        reference = motion.reference(0.0)
        left = reference.feet[1]
        target = dataclasses.replace(left, position=left.position + [0.0, 0.0, offset])
        reference = dataclasses.replace(reference, contact=(True, False),
                                        feet=(reference.feet[0], target))
        report = controller.step(0.0, q, v, reference)
        assert report.solved
        np.testing.assert_array_equal(report.planned.wrenches[1], 0.0)
        assert report.planned.wrenches[0, 2] > 0.0
        pin.forwardKinematics(model, data, q, v, report.acceleration)
        pin.updateFramePlacements(model, data)
        lifted = pin.getFrameClassicalAcceleration(model, data, frames[1], world).linear
        standing = pin.getFrameClassicalAcceleration(model, data, frames[0], world).vector
        assert np.sign(lifted[2]) == np.sign(offset)
        assert 0.5 * kp * abs(offset) < abs(lifted[2]) <= 1.01 * kp * abs(offset), lifted
        np.testing.assert_allclose(standing, 0.0, atol=1e-6)


def test_standing_still_drifts_less_than_a_millimetre(runs, description):
    """Standing 5 s: CoM and base move < 1 mm (the soles' sink included); the feet carry m g."""
    run = runs['stand']
    assert run.fall is None and run.t[-1] >= STAND_TIME - 0.002
    for series in (run.com, run.base_position):
        drift = np.linalg.norm(series - series[0], axis=1).max()
        assert drift < 1e-3, drift
    assert np.degrees(run.tilt).max() < 0.1
    # At rest MuJoCo's contacts carry the weight, half on each foot.
    weight = pin.computeTotalMass(WholeBodyController(description).model) * description.gravity
    np.testing.assert_allclose(run.wrenches[-1, :, :3].sum(axis=0), [0.0, 0.0, weight],
                               rtol=0.0, atol=1e-3 * weight)
    np.testing.assert_allclose(run.wrenches[-1, :, 2], 0.5 * weight, rtol=1e-3)


@pytest.mark.parametrize('name', MOTION_NAMES)
def test_each_motion_ends_upright_with_its_zmp_inside(runs, name, description):
    """No fall: height within 10 %, tilt < 10 deg; measured ZMP inside and near the plan."""
    run = runs[name]
    motion = make_motion(name, description)
    assert run.fall is None
    assert len(run.t) == round(motion.duration / 0.001) or name == 'stand'
    assert np.all(np.abs(run.base_position[:, 2] - run.torso_height_ref)
                  < 0.1 * run.torso_height_ref)
    assert np.degrees(run.tilt).max() < 10.0
    # From the first step that loads the soles (they are placed touching, unloaded).
    assert np.all(run.margin[1:] > 0.0), np.nanmin(run.margin)
    assert np.all(run.solved)
    # MuJoCo's contact forces put the ZMP where the QP planned it (once the soles settled).
    settled = np.searchsorted(run.t, SETTLE_TIME)
    gap = np.linalg.norm(run.zmp[settled:, :2] - run.planned_zmp[settled:, :2], axis=1)
    assert gap.max() < 1e-3, gap.max()
    weight = run.wrenches[settled:, :, 2].sum(axis=1)
    np.testing.assert_allclose(weight, weight[0], rtol=0.05)
    assert np.sqrt(np.mean(run.com_error ** 2)) < 1e-3


def test_a_push_beyond_the_bound_ends_in_one_reported_fall(description):
    """A 0.1 s push of 400 N sideways: the run ends early with one line, no exception."""
    motion = make_motion('stand', description)
    run = run_floating(motion, duration=1.5,
                       push=Push(force=np.array([0.0, 400.0, 0.0]), start=0.3))
    assert run.fall is not None and '\n' not in run.fall
    assert run.fall.startswith('fall at t = ')
    assert run.t[-1] < 1.5 - 0.01


def test_two_runs_are_bit_identical(description):
    """Same motion, same push: every recorded series equal bit for bit (wall times aside)."""
    motion = make_motion('sway', description)
    push = Push(force=np.array([5.0, 5.0, 0.0]), start=0.2)
    first, second = (run_floating(motion, duration=0.6, push=push) for _ in range(2))
    for field in dataclasses.fields(first):
        if field.name == 'step_cost':
            continue
        a, b = getattr(first, field.name), getattr(second, field.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=field.name)
        else:
            assert a == b


@pytest.mark.parametrize('name', ['walk', '', 'Stand', 'squat '])
def test_bad_motion_names_are_refused_in_one_line(description, name):
    """An unknown motion names the valid ones."""
    with pytest.raises(MotionError) as error:
        make_motion(name, description)
    message = str(error.value)
    assert '\n' not in message and ', '.join(MOTION_NAMES) in message


def test_controller_and_motions_load_neither_rclpy_nor_mujoco():
    """The QP and the motions are pure: a fresh interpreter imports them without either."""
    script = ('import sys, biped_control.floating.wholebody, biped_control.floating.motions; '
              "print(' '.join(m for m in ('rclpy', 'mujoco') if m in sys.modules))")
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == ''


def test_the_controller_refuses_the_fixed_base():
    """The whole-body QP needs the free torso."""
    with pytest.raises(ValueError, match="needs base 'floating'"):
        WholeBodyController(load_config().robot)


def test_tilt_of_a_rolled_torso(description):
    """torso_tilt reads the quaternion (x, y, z, w) of Pinocchio's q."""
    q = make_motion('stand', description).start.q.copy()
    angle = np.radians(12.0)
    q[3:7] = [np.sin(angle / 2), 0.0, 0.0, np.cos(angle / 2)]
    assert torso_tilt(q) == pytest.approx(angle, rel=1e-12)
