"""
The floating base (``base: floating``): parameters, and its three models against each other.

The code-built Pinocchio model (free-flyer root), the MJCF (free joint, feet, ground) and the
URDF loaded with a free flyer describe the same multibody system: mass matrices, bias forces,
masses and frames agree at random states; on the ground, MuJoCo's contacts carry the robot's
weight. MuJoCo's free-joint velocity is (linear in world axes, angular in torso axes),
Pinocchio's is the torso twist in torso axes: every comparison converts explicitly with
:mod:`biped_control.floating.free_joint` (``qvel = T v``, ``T = diag(R, I)``).
"""

from __future__ import annotations

import copy
import dataclasses
import subprocess
import sys

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from biped_control import load_config
from biped_control.config import LEGS, ConfigError, robot_from_parameters, read_parameter_file
from biped_control.floating.contact import support_margin, support_polygon, zero_moment_point
from biped_control.floating.free_joint import (
    mujoco_to_pinocchio, pinocchio_to_mujoco, quaternion_to_rotation, velocity_map)
from biped_control.model import build_model
from biped_control.robot import Robot
from biped_control.structure import biped_structure, foot_structure, standing_height
from biped_control.urdf import build_urdf
from biped_sim.mjcf import build_mjcf, load_model
from helpers import REPO

N_SAMPLES = 25          # random states per check
REL = 1e-9              # relative to the largest entry of the quantity compared
HOLD_STIFFNESS = 100.0  # N*m/rad, joint PD spring of the standing test (through ctrl)
HOLD_DAMPING = 2.0      # N*m*s/rad, its damper (MuJoCo joint damping: implicit in Euler)
STAND_TIME = 3.0        # s


@pytest.fixture(scope='module')
def config():
    return load_config()


@pytest.fixture(scope='module')
def floating(config):
    return dataclasses.replace(config.robot, base='floating')


@pytest.fixture(scope='module')
def pin_model(floating) -> pin.Model:
    return build_model(floating)


@pytest.fixture(scope='module')
def mj_model(config, floating) -> mujoco.MjModel:
    return load_model(floating, timestep=config.plant.timestep,
                      hard_stop_margin_deg=config.plant.hard_stop_margin_deg)


def _random_states(model: pin.Model, seed: int, n: int = N_SAMPLES):
    """Yield Pinocchio (q, v): torso anywhere in the air, any attitude, joints within limits."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        quat = rng.normal(size=4)
        q = np.concatenate((rng.uniform((-1.0, -1.0, 0.5), (1.0, 1.0, 1.5)),
                            quat / np.linalg.norm(quat),
                            rng.uniform(model.lowerPositionLimit[7:],
                                        model.upperPositionLimit[7:])))
        yield q, np.concatenate((rng.normal(0.0, 1.0, 6), rng.normal(0.0, 2.0, model.nv - 6)))


def _close(got: np.ndarray, expected: np.ndarray) -> None:
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=REL * np.abs(expected).max())


# -- parameters ----------------------------------------------------------------------------
def test_default_base_is_fixed(config):
    """The installed file keeps the paper's fixed torso; its floating numbers are valid."""
    assert config.robot.base == 'fixed'
    values = dict(read_parameter_file()['/**'], base='floating')
    assert robot_from_parameters(values) == dataclasses.replace(config.robot, base='floating')


@pytest.mark.parametrize('key, value, message', [
    ('base', 'flying', r"base: must be one of fixed, floating, got 'flying'"),
    ('foot_size', [0.05, 0.0, 0.01], r'foot_size\[1\]: must be > 0, got 0.0'),
    ('foot_size', [-0.05, 0.03, 0.01], r'foot_size\[0\]: must be > 0'),
    ('foot_size', [5.0, 0.03, 0.01], r'foot_size\[0\]: must be <= 1.0, got 5.0'),
    ('foot_size', [0.05, 0.03], r'foot_size: expected 3 values, got 2'),
    ('foot_mass', 0.0, r'foot_mass: must be > 0'),
    ('torso_mass', -1.0, r'torso_mass: must be > 0'),
    ('torso_size', [0.06, float('inf'), 0.06], r'torso_size\[1\]: must be finite'),
    ('ground_friction', 0.0, r'ground_friction: must be > 0'),
])
def test_bad_floating_values_name_the_field(key, value, message):
    """Each bad value is refused in one line that names the field (the ConfigError path)."""
    values = dict(read_parameter_file()['/**'], base='floating')
    values[key] = value
    with pytest.raises(ConfigError, match=message):
        robot_from_parameters(values)


def test_feet_wider_than_their_spacing_are_refused():
    """Floating: a foot as wide as the feet are apart (2 l1) is refused; fixed ignores feet."""
    values = dict(read_parameter_file()['/**'], foot_size=[0.05, 0.1, 0.01])
    assert robot_from_parameters(values).base == 'fixed'
    with pytest.raises(ConfigError, match=r'foot_size\[1\]: foot width 0.1 m must be below '
                                          r'the distance between the feet .* = 0.1 m'):
        robot_from_parameters(dict(values, base='floating'))
    narrower = dict(values, base='floating', foot_size=[0.05, 0.0999, 0.01])
    assert robot_from_parameters(narrower).foot_size[1] == 0.0999


@pytest.mark.parametrize('rule, line', [
    ('base:=flying', "base: must be one of fixed, floating, got 'flying'"),
    ('foot_size:=[0.05,0.0,0.01]', 'foot_size[1]: must be > 0, got 0.0'),
    ('foot_size:=[0.05,0.12,0.01]', 'foot_size[1]: foot width 0.12 m must be below'),
], ids=['base', 'zero-width', 'too-wide'])
def test_bad_floating_values_end_a_node_at_start_up(rule, line):
    """A node started with a bad base or foot ends with exit 2 and one line naming it."""
    proc = subprocess.run(
        [sys.executable, '-m', 'biped_control.ros.planner_node', '--ros-args',
         '-p', 'base:=floating', '-p', rule], cwd=REPO, capture_output=True, text=True,
        timeout=60)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert len(lines) == 1 and lines[0].startswith('[FATAL] parameter error: '), lines
    assert line in lines[0]


def test_joint_space_robot_refuses_the_floating_base(floating):
    """The fixed-torso joint-space dynamics are not silently used for a free torso."""
    with pytest.raises(ConfigError, match=r"base: the joint-space Robot needs the fixed "
                                          r"torso, got 'floating'"):
        Robot(floating)


# -- the models ----------------------------------------------------------------------------
def test_model_layouts(pin_model, mj_model, floating):
    """Free joint first (7 + 10 positions, 6 + 10 velocities), then the joints in order."""
    assert (pin_model.nq, pin_model.nv) == (mj_model.nq, mj_model.nv) == (17, 16)
    assert list(pin_model.names)[1:] == ['root_joint', *floating.joint_names]
    assert pin_model.joints[1].shortname() == 'JointModelFreeFlyer'
    assert mj_model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE and mj_model.nu == 10
    assert [mj_model.joint(k).name for k in range(mj_model.njnt)] == \
        ['root_joint', *floating.joint_names]
    assert not mj_model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_total_mass(pin_model, mj_model, floating):
    """Torso + 2 (links + foot), in both models."""
    expected = floating.torso_mass + 2.0 * (sum(floating.link_masses) + floating.foot_mass)
    assert pin.computeTotalMass(pin_model) == pytest.approx(expected, rel=1e-15)
    assert mj_model.body_mass.sum() == pytest.approx(expected, rel=1e-15)
    assert mj_model.body('torso').mass[0] == floating.torso_mass
    for leg in LEGS:
        assert mj_model.body(f'{leg}_foot').mass[0] == floating.foot_mass


def test_state_conversion_round_trip(pin_model):
    """The state maps MuJoCo <-> Pinocchio invert each other; the rotation is Pinocchio's."""
    for q, v in _random_states(pin_model, seed=20, n=10):
        qpos, qvel = pinocchio_to_mujoco(q, v)
        np.testing.assert_allclose(quaternion_to_rotation(qpos[3:7]),
                                   pin.Quaternion(q[3:7]).toRotationMatrix(), atol=1e-15)
        back_q, back_v = mujoco_to_pinocchio(qpos, qvel)
        np.testing.assert_allclose(back_q, q, rtol=0.0, atol=1e-15)
        np.testing.assert_allclose(back_v, v, rtol=0.0, atol=1e-14)
        np.testing.assert_array_equal(qvel[3:], v[3:])


def _mujoco_at(mj_model, q, v):
    data = mujoco.MjData(mj_model)
    data.qpos[:], data.qvel[:] = pinocchio_to_mujoco(q, v)
    mujoco.mj_forward(mj_model, data)
    return data


def test_mass_matrix_equals_crba(pin_model, mj_model):
    """T^T M_mujoco T (mj_fullM) equals Pinocchio's CRBA at random states (1e-9)."""
    data = pin_model.createData()
    m_mj = np.zeros((mj_model.nv, mj_model.nv))
    for q, v in _random_states(pin_model, seed=21):
        mj_data = _mujoco_at(mj_model, q, v)
        mujoco.mj_fullM(mj_model, mj_data, m_mj)
        t = velocity_map(mj_data.qpos[3:7], mj_model.nv)
        m_pin = pin.crba(pin_model, data, q)
        _close(t.T @ m_mj @ t, np.triu(m_pin) + np.triu(m_pin, 1).T)


def test_bias_forces_equal_nonlinear_effects(pin_model, mj_model):
    """
    qfrc_bias, in Pinocchio's coordinates, equals nle = rnea(q, v, 0) at random states (1e-9).

    With ``qvel = T v`` MuJoCo's acceleration is ``T a + c``, ``c = (R (w x v_lin), 0)``
    (the world-axes velocity turns with the torso), so ``T^T (M_mj (T a + c) + b_mj)`` is
    Pinocchio's ``M a + nle``: ``nle = T^T (b_mj + M_mj c)``.
    """
    data = pin_model.createData()
    m_mj = np.zeros((mj_model.nv, mj_model.nv))
    for q, v in _random_states(pin_model, seed=22):
        mj_data = _mujoco_at(mj_model, q, v)
        mujoco.mj_fullM(mj_model, mj_data, m_mj)
        t = velocity_map(mj_data.qpos[3:7], mj_model.nv)
        c = np.zeros(mj_model.nv)
        c[:3] = t[:3, :3] @ np.cross(v[3:6], v[:3])
        expected = pin.nonLinearEffects(pin_model, data, q, v)
        _close(t.T @ (mj_data.qfrc_bias + m_mj @ c), expected)
        gravity = pin.computeGeneralizedGravity(pin_model, data, q)
        _close(t.T @ _mujoco_at(mj_model, q, np.zeros_like(v)).qfrc_bias, gravity)


def test_forward_dynamics_in_the_air_equals_aba(pin_model, mj_model):
    """
    Off the ground, MuJoCo's qacc under random torques is Pinocchio's ABA: qacc = T a + c.

    No constraint is active: the robot is high above the ground, its joints inside their
    stops, and contacts are off in this copy (at random poses the feet may touch each other).
    """
    mj_model = copy.copy(mj_model)
    mj_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    data = pin_model.createData()
    rng = np.random.default_rng(26)
    for q, v in _random_states(pin_model, seed=27):
        tau = rng.uniform(-5.0, 5.0, 10)
        mj_data = mujoco.MjData(mj_model)
        mj_data.qpos[:], mj_data.qvel[:] = pinocchio_to_mujoco(q, v)
        mj_data.ctrl[:] = tau
        mujoco.mj_forward(mj_model, mj_data)
        assert mj_data.nefc == 0
        a = pin.aba(pin_model, data, q, v, np.concatenate((np.zeros(6), tau)))
        t = velocity_map(mj_data.qpos[3:7], mj_model.nv)
        c = np.zeros(mj_model.nv)
        c[:3] = t[:3, :3] @ np.cross(v[3:6], v[:3])
        _close(mj_data.qacc, t @ a + c)


def test_models_follow_a_changed_floating_description(config):
    """Other torso, feet, links and gravity: the models still agree, masses and height follow."""
    changed = dataclasses.replace(
        config.robot, base='floating', torso_size=(0.1, 0.2, 0.15), torso_mass=3.7,
        foot_size=(0.09, 0.05, 0.02), foot_mass=0.31, ground_friction=0.4,
        link_lengths=(0.071, 0.033, 0.047, 0.129, 0.061), link_masses=(1.7, 2.9, 0.31, 4.3, 0.77),
        gravity=3.71)
    pin_model = build_model(changed)
    mj_model = load_model(changed, timestep=0.002, hard_stop_margin_deg=2.0)
    expected = 3.7 + 2.0 * (sum(changed.link_masses) + 0.31)
    assert pin.computeTotalMass(pin_model) == pytest.approx(expected, rel=1e-15)
    assert mj_model.body_mass.sum() == pytest.approx(expected, rel=1e-15)
    np.testing.assert_array_equal(mj_model.opt.gravity, [0.0, 0.0, -3.71])
    assert mj_model.geom('ground').friction[0] == 0.4
    assert mj_model.qpos0[2] == standing_height(changed)
    assert standing_height(changed) == pytest.approx(0.033 + 0.047 + 0.129 + 0.061 + 0.02,
                                                     rel=1e-15)
    data = pin_model.createData()
    m_mj = np.zeros((mj_model.nv, mj_model.nv))
    for q, v in _random_states(pin_model, seed=28, n=10):
        mj_data = _mujoco_at(mj_model, q, v)
        mujoco.mj_fullM(mj_model, mj_data, m_mj)
        t = velocity_map(mj_data.qpos[3:7], mj_model.nv)
        m_pin = pin.crba(pin_model, data, q)
        _close(t.T @ m_mj @ t, np.triu(m_pin) + np.triu(m_pin, 1).T)
        c = np.zeros(mj_model.nv)
        c[:3] = t[:3, :3] @ np.cross(v[3:6], v[:3])
        _close(t.T @ (mj_data.qfrc_bias + m_mj @ c), pin.nonLinearEffects(pin_model, data, q, v))


def test_sole_sites_equal_pinocchio_frames(pin_model, mj_model):
    """The MuJoCo `{leg}_sole` sites and foot bodies sit on Pinocchio's frames (world)."""
    data = pin_model.createData()
    for q, v in _random_states(pin_model, seed=23, n=10):
        mj_data = _mujoco_at(mj_model, q, v)
        pin.framesForwardKinematics(pin_model, data, q)
        for leg in LEGS:
            sole = data.oMf[pin_model.getFrameId(f'{leg}_sole')]
            site = mj_data.site(f'{leg}_sole')
            np.testing.assert_allclose(site.xpos, sole.translation, rtol=0.0, atol=1e-14)
            np.testing.assert_allclose(site.xmat.reshape(3, 3), sole.rotation, atol=1e-14)
            foot = data.oMf[pin_model.getFrameId(f'{leg}_foot')]
            np.testing.assert_allclose(mj_data.body(f'{leg}_foot').xpos, foot.translation,
                                       rtol=0.0, atol=1e-14)


def test_starts_standing_level_on_the_ground(pin_model, mj_model, floating):
    """qpos0: torso upright at standing_height, both soles level on z = 0, feet 2 l1 apart."""
    height = standing_height(floating)
    np.testing.assert_array_equal(mj_model.qpos0[:7], [0.0, 0.0, height, 1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(mj_model.qpos0[7:], 0.0)
    q, _ = mujoco_to_pinocchio(mj_model.qpos0, np.zeros(mj_model.nv))
    data = pin_model.createData()
    pin.framesForwardKinematics(pin_model, data, q)
    for leg, side in zip(LEGS, (-1.0, 1.0)):
        sole = data.oMf[pin_model.getFrameId(f'{leg}_sole')]
        np.testing.assert_allclose(sole.translation,
                                   [0.0, side * floating.link_lengths[0], 0.0], atol=1e-15)
        np.testing.assert_allclose(sole.rotation, np.eye(3), atol=1e-15)
    assert height == pytest.approx(sum(floating.link_lengths[1:]) + floating.foot_size[2],
                                   rel=1e-15)


def test_urdf_with_a_free_flyer_equals_the_code_model(pin_model, floating):
    """buildModelFromXML(urdf, JointModelFreeFlyer()): same crba, rnea and sole frames."""
    urdf = pin.buildModelFromXML(build_urdf(floating), pin.JointModelFreeFlyer())
    urdf.gravity = pin_model.gravity
    assert urdf.names[1] == 'root_joint' and (urdf.nq, urdf.nv) == (17, 16)
    # urdfdom orders the legs by name (left first): map by joint name.
    iq = np.arange(17)
    iv = np.arange(16)
    for name in floating.joint_names:
        iq[pin_model.joints[pin_model.getJointId(name)].idx_q] = \
            urdf.joints[urdf.getJointId(name)].idx_q
        iv[pin_model.joints[pin_model.getJointId(name)].idx_v] = \
            urdf.joints[urdf.getJointId(name)].idx_v
    data, ref = urdf.createData(), pin_model.createData()
    rng = np.random.default_rng(24)
    for q, v in _random_states(pin_model, seed=25, n=10):
        qu, vu, au = np.empty(17), np.empty(16), np.empty(16)
        a = rng.normal(0.0, 5.0, 16)
        qu[iq], vu[iv], au[iv] = q, v, a
        m = pin.crba(urdf, data, qu)
        m_ref = pin.crba(pin_model, ref, q)
        _close((np.triu(m) + np.triu(m, 1).T)[np.ix_(iv, iv)],
               np.triu(m_ref) + np.triu(m_ref, 1).T)
        _close(pin.rnea(urdf, data, qu, vu, au)[iv], pin.rnea(pin_model, ref, q, v, a))
        pin.framesForwardKinematics(urdf, data, qu)
        pin.framesForwardKinematics(pin_model, ref, q)
        for leg in LEGS:
            np.testing.assert_allclose(
                data.oMf[urdf.getFrameId(f'{leg}_sole')].homogeneous,
                ref.oMf[pin_model.getFrameId(f'{leg}_sole')].homogeneous, rtol=0.0, atol=1e-14)


def test_mjcf_only_the_feet_and_the_ground_collide(mj_model, floating):
    """Colliding geoms: the ground plane and the two foot boxes, all with ground_friction."""
    colliding = [mj_model.geom(k).name for k in range(mj_model.ngeom)
                 if mj_model.geom_contype[k] or mj_model.geom_conaffinity[k]]
    assert sorted(colliding) == ['ground', 'left_foot_geom', 'right_foot_geom']
    for name in colliding:
        assert mj_model.geom(name).friction[0] == floating.ground_friction
    for leg in biped_structure(floating):
        foot = foot_structure(floating, leg)
        np.testing.assert_array_equal(mj_model.geom(f'{leg.leg}_foot_geom').size,
                                      foot.half_size)
    assert 'freejoint' in build_mjcf(floating, timestep=0.001, hard_stop_margin_deg=5.0)


def _ground_forces(model: mujoco.MjModel, data: mujoco.MjData) -> list[tuple]:
    """(foot geom name, force (3,) [N] on the robot in world axes, point (3,)) per contact."""
    ground = model.geom('ground').id
    local = np.zeros(6)
    forces = []
    for i in range(data.ncon):
        contact = data.contact[i]
        mujoco.mj_contactForce(model, data, i, local)
        force = contact.frame.reshape(3, 3).T @ local[:3]   # rows of frame: contact axes
        sign = 1.0 if contact.geom1 == ground else -1.0     # the force geom1 exerts on geom2
        other = contact.geom2 if contact.geom1 == ground else contact.geom1
        forces.append((model.geom(other).name, sign * force, contact.pos.copy()))
    return forces


def test_stands_on_its_feet_and_the_ground_carries_its_weight(mj_model, floating):
    """
    Joints held by a stiff PD at the zero pose, the robot stands for 3 s under gravity.

    It stays upright at its standing height (less the contacts' sink), comes to rest, each
    sole touches at its four corners, the contact forces sum to m g (vertical, each foot
    half of it), and the ZMP they give lies under the centre of mass, inside the support
    polygon by half a foot length.
    """
    model = copy.copy(mj_model)
    model.dof_damping[6:] = HOLD_DAMPING
    data = mujoco.MjData(model)
    q0 = model.qpos0[7:].copy()
    height = standing_height(floating)
    lowest = height
    for _ in range(round(STAND_TIME / model.opt.timestep)):
        data.ctrl[:] = HOLD_STIFFNESS * (q0 - data.qpos[7:])
        mujoco.mj_step(model, data)
        lowest = min(lowest, data.qpos[2])
    assert height - 1e-3 < lowest and data.qpos[2] <= height
    tilt = np.arccos(np.clip(quaternion_to_rotation(data.qpos[3:7])[2, 2], -1.0, 1.0))
    assert tilt < 1e-6
    assert np.abs(data.qvel).max() < 1e-5
    assert data.ncon == 8
    weight = model.body_mass.sum() * floating.gravity
    contacts = _ground_forces(model, data)
    total = sum(force for _, force, _ in contacts)
    np.testing.assert_allclose(total, [0.0, 0.0, weight], rtol=0.0, atol=1e-6 * weight)
    for foot in ('left_foot_geom', 'right_foot_geom'):
        on_foot = [force for name, force, _ in contacts if name == foot]
        assert len(on_foot) == 4
        assert sum(on_foot)[2] == pytest.approx(0.5 * weight, rel=1e-6)
    zmp = zero_moment_point([(force, np.zeros(3), point) for _, force, point in contacts])
    np.testing.assert_allclose(zmp[:2], data.subtree_com[0][:2], rtol=0.0, atol=1e-6)
    polygon = support_polygon(np.array([point for _, _, point in contacts]))
    assert support_margin(zmp, polygon) == pytest.approx(0.5 * floating.foot_size[0], abs=1e-5)
