"""
The generated MuJoCo (MJCF) and URDF models against the code-built Pinocchio model.

All three come from :func:`biped_control.structure.biped_structure`; these tests check that
they describe the same multibody system: mass matrices, bias forces, forward dynamics, toe
frames, masses, limits, at random states with fixed seeds and explicit tolerances.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from biped_control import RobotDescription, load_config
from biped_control.config import LEGS
from biped_control.robot import Robot
from biped_control.structure import biped_structure
from biped_control.urdf import build_urdf, rotation_to_rpy, rpy_to_rotation
from biped_sim.mjcf import build_mjcf, load_model, rotation_to_quaternion

N_SAMPLES = 25          # random states per check
RTOL = 1e-10            # relative tolerance of dynamics comparisons
ATOL = 1e-12            # absolute floor [SI units of each quantity]


# -- fixtures ------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def config():
    return load_config()


@pytest.fixture(scope='module')
def description(config) -> RobotDescription:
    return config.robot


@pytest.fixture(scope='module')
def robot(description) -> Robot:
    return Robot(description)


@pytest.fixture(scope='module')
def mjcf_options(config) -> dict[str, float]:
    """Return the plant's settings that the MJCF depends on."""
    return {'timestep': config.plant.timestep,
            'hard_stop_margin_deg': config.plant.hard_stop_margin_deg}


@pytest.fixture(scope='module')
def mj_model(config, mjcf_options) -> mujoco.MjModel:
    return load_model(config.robot, **mjcf_options)


@pytest.fixture()
def mj_data(mj_model) -> mujoco.MjData:
    return mujoco.MjData(mj_model)


def _random_states(robot: Robot, seed: int, n: int = N_SAMPLES):
    """Yield (q, qd, tau) with q uniform within the joint limits [rad, rad/s, N m]."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(robot.lower_limits, robot.upper_limits), rng.normal(0.0, 2.0, 10),
               rng.uniform(-5.0, 5.0, 10))


def _mj_forward(model, data, q, qd=None, ctrl=None) -> None:
    data.qpos[:] = q
    data.qvel[:] = 0.0 if qd is None else qd
    data.ctrl[:] = 0.0 if ctrl is None else ctrl
    mujoco.mj_forward(model, data)


def _mj_mass_matrix(model, data) -> np.ndarray:
    m = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, m)     # MuJoCo 4 signature: (m, d, dst)
    return m


def _perturbed(description: RobotDescription) -> RobotDescription:
    """Return a copy with every robot number changed to an unusual value."""
    return dataclasses.replace(
        description, link_lengths=(0.071, 0.033, 0.047, 0.129, 0.061),
        link_masses=(1.7, 2.9, 0.31, 4.3, 0.77), link_radius=0.0113,
        joint_lower_limits_deg=(-30.0, -40.0, -10.0, 5.0, -35.0),
        joint_upper_limits_deg=(60.0, 80.0, 50.0, 100.0, 25.0), gravity=3.71)


# -- MuJoCo --------------------------------------------------------------------------------
def test_mjcf_sizes_and_joint_order(mj_model, description):
    """Sizes nq = nv = nu = 10; joints, dofs and motors k are DESIGN.md joint k."""
    names = list(description.joint_names)
    assert mj_model.nq == mj_model.nv == mj_model.nu == 10
    assert [mj_model.joint(k).name for k in range(mj_model.njnt)] == names
    assert [mj_model.actuator(k).name for k in range(mj_model.nu)] == names
    np.testing.assert_array_equal(mj_model.jnt_qposadr, np.arange(10))
    np.testing.assert_array_equal(mj_model.jnt_dofadr, np.arange(10))
    np.testing.assert_array_equal(mj_model.actuator_trnid[:, 0], np.arange(10))
    assert all(mj_model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)


def test_mjcf_options(mj_model, config):
    """Euler integrator, the plant's timestep, gravity -g z, contacts off, limits on."""
    opt = mj_model.opt
    assert opt.timestep == config.plant.timestep
    np.testing.assert_array_equal(opt.gravity, [0.0, 0.0, -config.robot.gravity])
    assert opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert not opt.disableflags & mujoco.mjtDisableBit.mjDSBL_LIMIT
    assert not opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    # Visual geoms only: nothing collides, everything in group 1.
    assert not np.any(mj_model.geom_contype) and not np.any(mj_model.geom_conaffinity)
    assert np.all(mj_model.geom_group == 1)
    np.testing.assert_array_equal(mj_model.dof_damping, 0.0)
    np.testing.assert_array_equal(mj_model.dof_armature, 0.0)
    np.testing.assert_array_equal(mj_model.dof_frictionloss, 0.0)


def test_mjcf_motors(mj_model, mj_data, robot):
    """Motors apply ctrl as joint torque one to one (gear 1), with no control clamp."""
    assert not np.any(mj_model.actuator_ctrllimited)
    np.testing.assert_array_equal(mj_model.actuator_gear[:, 0], 1.0)
    np.testing.assert_array_equal(mj_model.actuator_gear[:, 1:], 0.0)
    q, _, _ = next(_random_states(robot, seed=1))
    ctrl = np.linspace(-500.0, 500.0, 10)       # far beyond any sensible torque
    _mj_forward(mj_model, mj_data, q, ctrl=ctrl)
    np.testing.assert_array_equal(mj_data.qfrc_actuator, ctrl)


def test_mjcf_body_inertials_equal_structure(mj_model, description):
    """Body masses and com are the description's bits; inertia tensors equal to rounding."""
    for leg in biped_structure(description):
        for i, link in enumerate(leg.links):
            body = mj_model.body(link.body_name)
            assert body.mass[0] == description.link_masses[i] == link.mass
            np.testing.assert_array_equal(body.ipos, link.com)
            np.testing.assert_array_equal(body.pos, link.placement[:3, 3])
            rot = np.empty(9)
            mujoco.mju_quat2Mat(rot, body.iquat)
            rot = rot.reshape(3, 3)
            inertia = rot @ np.diag(body.inertia) @ rot.T
            np.testing.assert_allclose(inertia, link.inertia, rtol=0.0,
                                       atol=1e-14 * np.abs(link.inertia).max())
    assert mj_model.body('torso').mass[0] == 0.0     # fixed to the world, no dynamics


def test_mjcf_mass_matrix_equals_pinocchio(mj_model, mj_data, robot):
    """The MuJoCo M(q) (mj_fullM) equals Pinocchio's CRBA at random q within the limits."""
    for q, _, _ in _random_states(robot, seed=2):
        _mj_forward(mj_model, mj_data, q)
        expected = robot.mass_matrix(q)
        np.testing.assert_allclose(_mj_mass_matrix(mj_model, mj_data), expected, rtol=RTOL,
                                   atol=ATOL * np.abs(expected).max())


def test_mjcf_bias_equals_pinocchio(mj_model, mj_data, robot):
    """qfrc_bias = G(q) + h(q, qd) (gravity + Coriolis/centrifugal) at random states."""
    for q, qd, _ in _random_states(robot, seed=3):
        _mj_forward(mj_model, mj_data, q, qd)
        expected = robot.gravity(q) + robot.coriolis_centrifugal(q, qd)
        np.testing.assert_allclose(mj_data.qfrc_bias, expected, rtol=RTOL,
                                   atol=ATOL * np.abs(expected).max())


def test_mjcf_toe_sites_equal_fk(mj_model, mj_data, robot):
    """The `{leg}_toe` site pose equals the DH forward kinematics (torso frame)."""
    for q, _, _ in _random_states(robot, seed=4):
        _mj_forward(mj_model, mj_data, q)
        for leg in LEGS:
            pose = robot.fk(q[robot.leg_slice(leg)], leg)
            site = mj_data.site(f'{leg}_toe')
            np.testing.assert_allclose(site.xpos, pose[:3, 3], rtol=0.0, atol=1e-15)
            np.testing.assert_allclose(site.xmat.reshape(3, 3), pose[:3, :3], rtol=0.0,
                                       atol=1e-14)


def test_mjcf_forward_dynamics_equals_aba(mj_model, mj_data, robot):
    """The MuJoCo qacc under a random ctrl equals Pinocchio's ABA; no active constraint."""
    for q, qd, tau in _random_states(robot, seed=5):
        _mj_forward(mj_model, mj_data, q, qd, tau)
        assert mj_data.nefc == 0
        expected = robot.forward_dynamics(q, qd, tau)
        np.testing.assert_allclose(mj_data.qacc, expected, rtol=RTOL,
                                   atol=ATOL * np.abs(expected).max())


def test_mjcf_passive_drop_one_euler_step(mj_model, mj_data, robot):
    """From rest with zero torque, one Euler step gives qvel = dt aba, qpos = q + dt qvel."""
    dt = mj_model.opt.timestep
    for q, _, _ in _random_states(robot, seed=6, n=5):
        mj_data.qpos[:] = q
        mj_data.qvel[:] = 0.0
        mj_data.ctrl[:] = 0.0
        mujoco.mj_step(mj_model, mj_data)
        qvel = dt * robot.forward_dynamics(q, np.zeros(10), np.zeros(10))
        np.testing.assert_allclose(mj_data.qvel, qvel, rtol=RTOL,
                                   atol=ATOL * np.abs(qvel).max())
        np.testing.assert_allclose(mj_data.qpos, q + dt * qvel, rtol=0.0, atol=1e-15)
        assert np.linalg.norm(mj_data.qvel) > 0.0   # gravity does move the legs


@pytest.mark.parametrize('margin_deg', [5.0, 1.5, 0.0])
def test_mjcf_hard_stops_outside_limits(description, mjcf_options, margin_deg):
    """Joint ranges = limits widened by the margin; at the limits the stops are not hit."""
    model = load_model(description, **dict(mjcf_options, hard_stop_margin_deg=margin_deg))
    data = mujoco.MjData(model)
    margin = math.radians(margin_deg)
    lower = np.tile(description.lower_limits, 2)
    upper = np.tile(description.upper_limits, 2)
    assert np.all(model.jnt_limited)
    np.testing.assert_allclose(model.jnt_range[:, 0], lower - margin, rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(model.jnt_range[:, 1], upper + margin, rtol=0.0, atol=1e-15)
    if margin_deg > 0.0:
        for q in (lower, upper):            # the sweep's start and goal: no stop force
            _mj_forward(model, data, q)
            assert data.nefc == 0
    _mj_forward(model, data, upper + margin + 0.01)     # beyond the stops: all 10 active
    assert data.nefc == 10
    assert np.all(data.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)


def test_mjcf_xml_attributes(description, mjcf_options):
    """The compiler, option and joint attributes that the plant relies on."""
    root = ET.fromstring(build_mjcf(description, **dict(mjcf_options, timestep=0.002)))
    assert root.find('compiler').attrib == {'angle': 'radian', 'inertiafromgeom': 'false',
                                            'autolimits': 'true'}
    assert root.find('option').get('timestep') == '0.002'
    assert root.find('option/flag').get('contact') == 'disable'
    for joint in root.iter('joint'):
        assert (joint.get('limited'), joint.get('damping'), joint.get('armature')) == \
            ('true', '0', '0')
    assert [s.get('name') for s in root.iter('site')] == ['right_toe', 'left_toe']
    with pytest.raises(ValueError, match='timestep'):
        build_mjcf(description, **dict(mjcf_options, timestep=0.0))


def test_quaternion_conversion():
    """rotation_to_quaternion gives the unit quaternion (w >= 0) of the matrix."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, quat)
        np.testing.assert_allclose(rotation_to_quaternion(rot.reshape(3, 3)),
                                   np.sign(quat[0]) * quat, rtol=0.0, atol=1e-14)


# -- URDF ----------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def urdf_text(config) -> str:
    return build_urdf(config.robot)


@pytest.fixture(scope='module')
def urdf_model(urdf_text) -> pin.Model:
    return pin.buildModelFromXML(urdf_text)


def _urdf_index(model: pin.Model, description: RobotDescription) -> np.ndarray:
    """idx[k] = index in the URDF model's q of DESIGN.md joint k."""
    return np.array([model.joints[model.getJointId(n)].idx_q for n in description.joint_names])


def _check_urdf_model(model: pin.Model, robot: Robot, seed: int) -> float:
    """Compare crba, rnea and gravity with the code-built model; return max relative error."""
    model.gravity = robot.model.gravity     # URDF carries no gravity: the description's
    idx = _urdf_index(model, robot.description)
    data, ref_data = model.createData(), robot.model.createData()
    worst = 0.0
    for q, qd, qdd in _random_states(robot, seed):
        qu, vu, au = np.empty(10), np.empty(10), np.empty(10)
        qu[idx], vu[idx], au[idx] = q, qd, qdd
        m = pin.crba(model, data, qu)
        m = (np.triu(m) + np.triu(m, 1).T)[np.ix_(idx, idx)]
        pairs = ((m, robot.mass_matrix(q)),
                 (pin.rnea(model, data, qu, vu, au)[idx],
                  pin.rnea(robot.model, ref_data, q, qd, qdd)),
                 (pin.computeGeneralizedGravity(model, data, qu)[idx],
                  pin.computeGeneralizedGravity(robot.model, ref_data, q)))
        for got, expected in pairs:
            scale = np.abs(expected).max()
            np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL * scale)
            worst = max(worst, float(np.abs(got - expected).max() / scale))
    return worst


def test_urdf_joints_and_order(urdf_model, description):
    """Same ten revolute joints; each leg's chain in DESIGN order (legs sorted by urdfdom)."""
    names = list(urdf_model.names)[1:]
    assert urdf_model.nq == urdf_model.nv == 10
    assert sorted(names) == sorted(description.joint_names)
    for leg in LEGS:
        assert [n for n in names if n.startswith(f'{leg}_')] == \
            [n for n in description.joint_names if n.startswith(f'{leg}_')]
    # urdfdom keeps a link's child joints in a name-sorted map: 'left_*' < 'right_*'.
    assert names == list(description.joint_names[5:] + description.joint_names[:5])


def test_urdf_dynamics_equal_code_model(urdf_model, robot):
    """crba, rnea and computeGeneralizedGravity equal the code-built model (1e-10)."""
    assert _check_urdf_model(urdf_model, robot, seed=8) < RTOL


def test_urdf_frames_coincide(urdf_model, robot, description):
    """Toe frames and every link's body frame coincide with the code-built model's."""
    idx = _urdf_index(urdf_model, description)
    data, ref_data = urdf_model.createData(), robot.model.createData()
    names = [f'{leg}_toe' for leg in LEGS] + [
        link.body_name for leg in biped_structure(description) for link in leg.links]
    for q, _, _ in _random_states(robot, seed=9, n=10):
        qu = np.empty(10)
        qu[idx] = q
        pin.framesForwardKinematics(urdf_model, data, qu)
        pin.framesForwardKinematics(robot.model, ref_data, q)
        for name in names:
            got = data.oMf[urdf_model.getFrameId(name)]
            expected = ref_data.oMf[robot.model.getFrameId(name)]
            np.testing.assert_allclose(got.homogeneous, expected.homogeneous, rtol=0.0,
                                       atol=1e-15)
        for leg in LEGS:
            toe = data.oMf[urdf_model.getFrameId(f'{leg}_toe')].homogeneous
            np.testing.assert_allclose(toe, robot.fk(q[robot.leg_slice(leg)], leg),
                                       rtol=0.0, atol=1e-15)


def test_urdf_limits(config, description):
    """Position, effort and velocity limits are the description's."""
    changed = dataclasses.replace(description, joint_effort_limit=7.5,
                                  joint_velocity_limit=3.25)
    model = pin.buildModelFromXML(build_urdf(changed))
    idx = _urdf_index(model, description)
    np.testing.assert_array_equal(model.lowerPositionLimit[idx],
                                  np.tile(description.lower_limits, 2))
    np.testing.assert_array_equal(model.upperPositionLimit[idx],
                                  np.tile(description.upper_limits, 2))
    np.testing.assert_array_equal(model.effortLimit, 7.5)
    np.testing.assert_array_equal(model.velocityLimit, 3.25)
    for limit in ET.fromstring(build_urdf(config.robot)).iter('limit'):
        assert (limit.get('effort'), limit.get('velocity')) == (
            repr(config.robot.joint_effort_limit), repr(config.robot.joint_velocity_limit))


def test_urdf_structure(urdf_text, description):
    """A tree rooted at `torso`: every other link is the child of exactly one joint."""
    root = ET.fromstring(urdf_text)
    links = [link.get('name') for link in root.iter('link')]
    children = [joint.find('child').get('link') for joint in root.iter('joint')]
    assert links[0] == 'torso' and sorted(children) == sorted(links[1:])
    assert {'right_toe', 'left_toe'} <= set(links)
    types = {joint.get('name'): joint.get('type') for joint in root.iter('joint')}
    assert all(types[name] == 'revolute' for name in description.joint_names)
    assert types['right_toe_joint'] == types['left_toe_joint'] == 'fixed'


def _random_rotations(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    rotations = []
    for _ in range(n):
        quat = rng.normal(size=4)
        rotations.append(pin.Quaternion(*(quat / np.linalg.norm(quat))).toRotationMatrix())
    return rotations


def test_rpy_round_trip():
    """Map rpy -> R as Pinocchio does; R -> rpy -> R reproduces R, also near gimbal lock."""
    rng = np.random.default_rng(10)
    rotations = _random_rotations(rng, 200)
    # Gimbal lock (pitch = +-90 deg) and its neighbourhood, where roll and yaw are coupled.
    for pitch in (0.5 * math.pi, -0.5 * math.pi):
        for delta in (0.0, 1e-16, -4e-16, 1e-15, -3e-15, 1e-12, -1e-9, 1e-7, -1e-4):
            for roll, yaw in rng.uniform(-math.pi, math.pi, (5, 2)):
                rotations.append(rpy_to_rotation((roll, pitch + delta, yaw)))
    # Every placement of the robot, including their cos(90 deg) = 6e-17 entries.
    description = load_config().robot
    for leg in biped_structure(description):
        rotations += [link.placement[:3, :3] for link in leg.links]
        rotations.append(leg.toe_placement[:3, :3])
    for rot in rotations:
        rpy = rotation_to_rpy(rot)
        assert abs(rpy[1]) <= 0.5 * math.pi
        np.testing.assert_allclose(rpy_to_rotation(rpy), rot, rtol=0.0, atol=1e-15 * 4)
    for rpy in rng.uniform((-math.pi, -1.4, -math.pi), (math.pi, 1.4, math.pi), (200, 3)):
        np.testing.assert_allclose(rpy_to_rotation(rpy), pin.rpy.rpyToMatrix(*rpy),
                                   rtol=0.0, atol=1e-15)
        np.testing.assert_allclose(rotation_to_rpy(rpy_to_rotation(rpy)), rpy, rtol=0.0,
                                   atol=1e-14)


# -- generated from the description, not from copies of its numbers ------------------------
def test_models_follow_a_changed_description(config, description, mjcf_options):
    """Changing masses, lengths, radius, limits and gravity changes every model alike."""
    changed = _perturbed(description)
    robot = Robot(changed)
    model = load_model(changed, **mjcf_options)
    data = mujoco.MjData(model)
    masses = [model.body(link.body_name).mass[0]
              for leg in biped_structure(changed) for link in leg.links]
    np.testing.assert_array_equal(masses, np.tile(changed.link_masses, 2))
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, -3.71])
    for q, qd, tau in _random_states(robot, seed=11, n=10):
        _mj_forward(model, data, q, qd, tau)
        expected = robot.mass_matrix(q)
        np.testing.assert_allclose(_mj_mass_matrix(model, data), expected, rtol=RTOL,
                                   atol=ATOL * np.abs(expected).max())
        expected = robot.forward_dynamics(q, qd, tau)
        np.testing.assert_allclose(data.qacc, expected, rtol=RTOL,
                                   atol=ATOL * np.abs(expected).max())
        for leg in LEGS:
            np.testing.assert_allclose(data.site(f'{leg}_toe').xpos,
                                       robot.fk(q[robot.leg_slice(leg)], leg)[:3, 3],
                                       rtol=0.0, atol=1e-15)
    urdf = build_urdf(changed)
    assert _check_urdf_model(pin.buildModelFromXML(urdf), robot, 12) < RTOL


def test_only_mass_change_changes_only_masses(description, mjcf_options):
    """dataclasses.replace(link_masses) changes exactly the body masses (and inertias)."""
    base = load_model(description, **mjcf_options)
    heavier = load_model(dataclasses.replace(
        description, link_masses=tuple(2.0 * m for m in description.link_masses)),
        **mjcf_options)
    np.testing.assert_array_equal(heavier.body_mass, 2.0 * base.body_mass)
    np.testing.assert_allclose(heavier.body_inertia, 2.0 * base.body_inertia, rtol=1e-14)
    np.testing.assert_array_equal(heavier.body_pos, base.body_pos)
    np.testing.assert_array_equal(heavier.body_ipos, base.body_ipos)
