"""
The URDF path: a robot read from its URDF, its Pinocchio model and its MuJoCo plant model.

Truths: closed forms (a pendulum's and a two-link arm's mass matrix and gravity torques,
written for URDFs made here); MuJoCo's own compilation of the same URDF, a second reader and
a second dynamics code (mass, M(q) by `mj_fullM`, bias forces at random states, to 1e-9 of
their size); the paper's biped through its DH path (`build_model`), which the URDF path must
reproduce from `build_urdf` to 1e-12; and, for every refusal, a URDF written to have the
fault, answered by one line naming it.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from biped_control import load_config
from biped_control.any_robot import UrdfError, load_urdf, parse_urdf
from biped_control.any_robot.pinocchio_model import build_urdf_model
from biped_control.model import build_model
from biped_control.urdf import build_urdf
from biped_sim.any_robot_mjcf import build_urdf_plant
from helpers.example_robots import EXAMPLES, ExampleRobot

TIMESTEP = 0.001
MARGIN_DEG = 5.0
G = 9.81


def plant(robot):
    """Return the robot's plant model at the test's settings."""
    return build_urdf_plant(robot, timestep=TIMESTEP, hard_stop_margin_deg=MARGIN_DEG)


def pin_terms(model, q, v):
    """Return Pinocchio's M(q) (full) and bias C(q, v) v + g(q)."""
    data = model.createData()
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    return mass, pin.rnea(model, data, q, v, np.zeros(model.nv))


def mujoco_terms(model, q, v):
    """Return MuJoCo's M(q) and qfrc_bias (qpos, qvel in the robot's joint order)."""
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = q, v
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return full, data.qfrc_bias.copy()


def random_states(robot, count=10, seed=0):
    """Yield (q, v): positions uniform in the URDF's ranges, velocities N(0, 1)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (np.array([rng.uniform(j.lower, j.upper) for j in robot.joints]),
               rng.normal(size=len(robot.joints)))


# -- closed forms ----------------------------------------------------------------------------

def link(name, mass=None, com=(0.0, 0.0, 0.0), inertia=(0.01, 0.01, 0.01)):
    """Return a URDF <link>; with `mass`, an inertial of diagonal `inertia` at `com`."""
    if mass is None:
        return f'<link name="{name}"/>'
    xx, yy, zz = inertia
    return (f'<link name="{name}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/>'
            f'<mass value="{mass}"/><inertia ixx="{xx}" iyy="{yy}" izz="{zz}" ixy="0" ixz="0"'
            ' iyz="0"/></inertial></link>')


def joint(name, parent, child, kind='revolute', xyz=(0.0, 0.0, 0.0), axis=(0, 1, 0),
          limit='<limit lower="-3" upper="3" effort="10" velocity="5"/>', extra=''):
    """Return a URDF <joint>."""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/>'
            f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>{limit}{extra}</joint>')


def urdf(*elements, name='test_robot'):
    """Return a URDF of `elements`."""
    return f'<robot name="{name}">{"".join(elements)}</robot>'


#: Two links hanging along -z, turning about y: masses m1, m2 at distances c1, c2 from
#: their joints; the second joint at l1 below the first.
M1, M2, C1, C2, L1, I1, I2 = 1.3, 0.7, 0.21, 0.17, 0.4, 0.011, 0.006
TWO_LINK = urdf(
    link('base'),
    link('upper', M1, (0.0, 0.0, -C1), (I1, I1, I1)),
    link('lower', M2, (0.0, 0.0, -C2), (I2, I2, I2)),
    joint('shoulder', 'base', 'upper'),
    joint('elbow', 'upper', 'lower', xyz=(0.0, 0.0, -L1)))


def two_link_closed_form(q, gravity=G):
    """Return M(q) and g(q) of TWO_LINK (angles from hanging straight down)."""
    q1, q2 = q
    m11 = I1 + I2 + M1 * C1**2 + M2 * (L1**2 + C2**2 + 2 * L1 * C2 * math.cos(q2))
    m12 = I2 + M2 * (C2**2 + L1 * C2 * math.cos(q2))
    m22 = I2 + M2 * C2**2
    # Gravity along -z, links hanging along -z: torque about +y of the weights.
    g1 = gravity * ((M1 * C1 + M2 * L1) * math.sin(q1) + M2 * C2 * math.sin(q1 + q2))
    g2 = gravity * M2 * C2 * math.sin(q1 + q2)
    return np.array([[m11, m12], [m12, m22]]), np.array([g1, g2])


@pytest.mark.parametrize('gravity', [G, 1.62])
def test_a_two_link_arm_has_its_closed_form_mass_matrix_and_gravity_in_both_models(gravity):
    robot = parse_urdf(TWO_LINK)
    assert robot.joint_names == ('shoulder', 'elbow')
    model = build_urdf_model(robot, gravity)
    compiled = build_urdf_plant(robot, timestep=TIMESTEP, hard_stop_margin_deg=MARGIN_DEG,
                                gravity=gravity)
    for q, _ in random_states(robot):
        mass, torques = two_link_closed_form(q, gravity)
        for m_q, g_q in (pin_terms(model, q, np.zeros(2)),
                         mujoco_terms(compiled, q, np.zeros(2))):
            np.testing.assert_allclose(m_q, mass, rtol=0, atol=1e-12)
            np.testing.assert_allclose(g_q, torques, rtol=0, atol=1e-12)


def test_a_prismatic_joint_carries_its_mass_against_gravity():
    robot = parse_urdf(urdf(link('base'), link('slider', 2.5),
                            joint('lift', 'base', 'slider', 'prismatic', axis=(0, 0, 1),
                                  limit='<limit lower="-0.2" upper="0.3" effort="40" '
                                        'velocity="1"/>')))
    compiled = plant(robot)
    for m_q, g_q in (pin_terms(build_urdf_model(robot, G), np.array([0.1]), np.zeros(1)),
                     mujoco_terms(compiled, np.array([0.1]), np.zeros(1))):
        np.testing.assert_allclose(m_q, [[2.5]], rtol=0, atol=1e-12)
        np.testing.assert_allclose(g_q, [2.5 * G], rtol=0, atol=1e-12)
    # A prismatic joint's stops sit at its limits (the margin is an angle).
    np.testing.assert_allclose(compiled.jnt_range[0], (-0.2, 0.3), rtol=0, atol=0)


# -- the four robots of example-robot-data ---------------------------------------------------

@pytest.fixture(params=EXAMPLES, ids=lambda example: example.name)
def example(request) -> ExampleRobot:
    return request.param


def test_each_example_robot_loads_with_the_joints_that_move(example):
    robot = load_urdf(example.path, joints=example.joints, hold=example.hold)
    assert len(robot.joints) == example.dof
    assert len(set(robot.joint_names)) == example.dof
    for spec in robot.joints:
        assert spec.kind == 'revolute' and spec.lower < spec.upper
        assert spec.effort > 0 and spec.velocity > 0
    model = build_urdf_model(robot)
    assert tuple(model.names[1:]) == robot.joint_names
    np.testing.assert_array_equal(model.lowerPositionLimit, [j.lower for j in robot.joints])
    np.testing.assert_array_equal(model.effortLimit, [j.effort for j in robot.joints])
    assert any('mesh geometries not loaded' in note for note in robot.notes)
    assert all(held not in robot.joint_names for held in robot.held)


def test_each_example_robot_has_equal_dynamics_in_pinocchio_and_mujoco(example):
    robot = load_urdf(example.path, joints=example.joints, hold=example.hold)
    model, compiled = build_urdf_model(robot), plant(robot)
    mass = sum(inertia.mass for inertia in model.inertias)
    assert compiled.body_subtreemass[0] == pytest.approx(mass, rel=1e-12)
    for q, v in random_states(robot):
        m_pin, b_pin = pin_terms(model, q, v)
        m_mj, b_mj = mujoco_terms(compiled, q, v)
        np.testing.assert_allclose(m_mj, m_pin, rtol=0, atol=1e-9 * np.abs(m_pin).max())
        np.testing.assert_allclose(b_mj, b_pin, rtol=0, atol=1e-9 * max(1.0, np.abs(b_pin).max()))
        eigenvalues = np.linalg.eigvalsh(m_pin)
        assert eigenvalues.min() > 0.0, eigenvalues


def test_each_example_plant_has_a_motor_and_widened_stops_per_joint_in_the_robots_order(
        example):
    robot = load_urdf(example.path, joints=example.joints, hold=example.hold)
    model = plant(robot)
    assert model.nu == len(robot.joints)
    margin = math.radians(MARGIN_DEG)
    for k, spec in enumerate(robot.joints):
        joint_id = model.actuator_trnid[k, 0]
        assert model.joint(joint_id).name == spec.name == model.joint(k).name
        assert model.jnt_qposadr[joint_id] == model.jnt_dofadr[joint_id] == k
        assert model.actuator_gear[k, 0] == 1.0 and model.actuator_ctrllimited[k]
        np.testing.assert_array_equal(model.actuator_ctrlrange[k], (-spec.effort, spec.effort))
        np.testing.assert_allclose(model.jnt_range[joint_id],
                                   (spec.lower - margin, spec.upper + margin), rtol=0,
                                   atol=1e-15)
        dof = model.jnt_dofadr[joint_id]
        assert model.dof_damping[dof] == model.dof_armature[dof] == 0.0
        assert model.dof_frictionloss[dof] == 0.0
    assert model.opt.timestep == TIMESTEP
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_panda_holds_its_fingers_and_says_what_it_dropped():
    panda = next(e for e in EXAMPLES if e.name == 'panda')
    robot = load_urdf(panda.path, hold=panda.hold)
    assert robot.held == ('panda_finger_joint1', 'panda_finger_joint2')
    assert robot.joint_names == tuple(f'panda_joint{k}' for k in range(1, 8))
    assert any(note.startswith('damping and friction of 7 joint(s) ignored')
               for note in robot.notes), robot.notes
    # Unheld, the fingers are refused by name: the second mimics the first.
    with pytest.raises(UrdfError, match=r"'panda_finger_joint2' mimics 'panda_finger_joint1'"):
        load_urdf(panda.path)


def test_the_paper_biped_through_its_urdf_equals_its_dh_model():
    description = load_config().robot
    robot = parse_urdf(build_urdf(description))
    # The same joints; Pinocchio's URDF parser orders a link's children by name (left first).
    assert sorted(robot.joint_names) == sorted(description.joint_names)
    order = [description.joint_names.index(name) for name in robot.joint_names]
    dh, from_urdf = build_model(description), build_urdf_model(robot, description.gravity)
    for q, v in random_states(robot, seed=1):
        m_urdf, b_urdf = pin_terms(from_urdf, q, v)
        q_dh, v_dh = np.empty(len(q)), np.empty(len(q))
        q_dh[order], v_dh[order] = q, v
        m_dh, b_dh = pin_terms(dh, q_dh, v_dh)
        np.testing.assert_allclose(m_urdf, m_dh[np.ix_(order, order)], rtol=0, atol=1e-12)
        np.testing.assert_allclose(b_urdf, b_dh[order], rtol=0, atol=1e-12)


# -- refusals, one line each -----------------------------------------------------------------

GOOD_LIMIT = '<limit lower="-1" upper="1" effort="5" velocity="2"/>'
REFUSALS = {
    'not XML': ('<robot name="x"><link name="a">', 'the XML does not parse'),
    'not a robot': ('<mujoco/>', 'the root element is <mujoco>'),
    'no inertial': (urdf(link('base'), link('arm'), joint('j', 'base', 'arm')),
                    "link 'arm' (moved by 'j'): no <inertial>"),
    'zero mass': (urdf(link('base'), link('arm', 0.0), joint('j', 'base', 'arm')),
                  'mass 0 (a moving link needs a mass > 0)'),
    'zero inertia': (urdf(link('base'), link('arm', 1.0, inertia=(0.0, 0.0, 0.0)),
                          joint('j', 'base', 'arm')), 'inertia not positive definite'),
    'triangle': (urdf(link('base'), link('arm', 1.0, inertia=(0.01, 0.01, 0.05)),
                      joint('j', 'base', 'arm')), 'break the triangle inequality'),
    'planar': (urdf(link('base'), link('arm', 1.0), joint('j', 'base', 'arm', 'planar')),
               "joint 'j' is planar"),
    'floating': (urdf(link('base'), link('arm', 1.0), joint('j', 'base', 'arm', 'floating')),
                 "joint 'j' is floating"),
    'continuous': (urdf(link('base'), link('arm', 1.0),
                        joint('j', 'base', 'arm', 'continuous')), "joint 'j' is continuous"),
    'unknown type': (urdf(link('base'), link('arm', 1.0), joint('j', 'base', 'arm', 'ball')),
                     "the type 'ball', which URDF does not define"),
    'no effort': (urdf(link('base'), link('arm', 1.0),
                       joint('j', 'base', 'arm',
                             limit='<limit lower="-1" upper="1" velocity="2"/>')),
                  'effort limit 0 (give it one > 0'),
    'no limit': (urdf(link('base'), link('arm', 1.0), joint('j', 'base', 'arm', limit='')),
                 "joint 'j': no <limit>"),
    'no velocity': (urdf(link('base'), link('arm', 1.0),
                         joint('j', 'base', 'arm',
                               limit='<limit lower="-1" upper="1" effort="3"/>')),
                    'velocity limit 0 (give it one > 0'),
    'empty range': (urdf(link('base'), link('arm', 1.0),
                         joint('j', 'base', 'arm',
                               limit='<limit lower="1" upper="1" effort="3" velocity="2"/>')),
                    'empty range [1, 1]'),
    'mimic': (urdf(link('base'), link('a', 1.0), link('b', 1.0), joint('j', 'base', 'a'),
                   joint('k', 'a', 'b', extra='<mimic joint="j"/>')), "'k' mimics 'j'"),
    'nothing moves': (urdf(link('base'), link('a', 1.0), joint('j', 'base', 'a', 'fixed')),
                      'no joint moves'),
    'two trees': (urdf(link('base'), link('a', 1.0), link('other'), joint('j', 'base', 'a')),
                  'Pinocchio cannot read it'),
}


@pytest.mark.parametrize('case', sorted(REFUSALS))
def test_a_urdf_the_pipeline_cannot_drive_is_refused_in_one_line(case):
    text, expected = REFUSALS[case]
    with pytest.raises(UrdfError) as raised:
        parse_urdf(text, source='my.urdf')
    message = str(raised.value)
    assert expected in message and message.startswith('my.urdf: '), message
    assert '\n' not in message


def test_a_selection_that_names_no_joint_is_refused_naming_the_joints():
    with pytest.raises(UrdfError, match=r"no joint that can move matches 'knee\*' "
                                        r"\(joints: shoulder, elbow\)"):
        parse_urdf(TWO_LINK, joints=['knee*'])
    robot = parse_urdf(TWO_LINK, hold=['elbow'])
    assert robot.joint_names == ('shoulder',) and robot.held == ('elbow',)


def test_an_unreadable_file_is_refused_naming_it(tmp_path):
    binary = tmp_path / 'robot.urdf'
    binary.write_bytes(bytes(range(256)))
    with pytest.raises(UrdfError, match=f'{binary}: cannot read it as a URDF'):
        load_urdf(binary)
    with pytest.raises(UrdfError, match='cannot read it as a URDF'):
        load_urdf(tmp_path / 'missing.urdf')


def test_the_reduced_urdf_drops_foreign_elements_and_held_joints_move_no_more():
    text = TWO_LINK.replace('</robot>', '<gazebo><plugin name="p"/></gazebo>'
                            '<transmission name="t"/></robot>')
    robot = parse_urdf(text, hold=['elbow'])
    assert '<gazebo' not in robot.urdf and '<transmission' not in robot.urdf
    model = build_urdf_model(robot, G)
    assert model.nv == 1
    # Held straight: the two links are one rigid pendulum about the shoulder.
    mass, _ = pin_terms(model, np.zeros(1), np.zeros(1))
    expected = I1 + I2 + M1 * C1**2 + M2 * (L1 + C2)**2
    assert mass[0, 0] == pytest.approx(expected, rel=1e-12)


def test_a_robot_description_is_not_changed_by_a_second_reading():
    robot = parse_urdf(TWO_LINK)
    again = parse_urdf(robot.urdf)
    assert dataclasses.replace(again, source=robot.source) == robot


def test_the_reduced_urdf_gives_mujoco_pinocchios_joint_order_where_the_document_differs():
    talos = next(e for e in EXAMPLES if e.name == 'talos_legs')
    document = [j.get('name') for j in ET.parse(talos.path).getroot().findall('joint')
                if j.get('type') != 'fixed']
    robot = load_urdf(talos.path)           # all 32 joints: torso, head, arms, legs
    assert sorted(robot.joint_names) == sorted(document)
    assert list(robot.joint_names) != document, 'this URDF no longer tests the reordering'
    model = plant(robot)
    assert [model.joint(k).name for k in range(model.njnt)] == list(robot.joint_names)
    assert tuple(build_urdf_model(robot).names[1:]) == robot.joint_names
