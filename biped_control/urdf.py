"""
URDF export of the biped for RViz, robot_state_publisher and URDF-based tools.

Generated from :func:`biped_control.structure.biped_structure` (the tree the Pinocchio and
MuJoCo models are built from): a fixed root link ``torso`` (the torso frame: x forward, y
left, z up), one link per body with its explicit inertial (centre of mass, mass, full inertia
tensor about the com in body axes), one revolute joint per DH joint, named as in DESIGN.md,
and a fixed joint to a frame-only link ``{leg}_toe`` (DH frame 5) at each foot. Numbers are
written with ``repr`` (the shortest string that round-trips a double).

URDF gives a joint's pose as ``xyz`` plus fixed-axis roll-pitch-yaw,
``R = Rz(yaw) Ry(pitch) Rx(roll)``. Several body placements of this robot have a pitch of
exactly +-90 deg (gimbal lock), where roll and yaw are not separately determined;
:func:`rotation_to_rpy` then fixes yaw = 0 and takes roll from what is left, so the angles
still reproduce the rotation to rounding (the inverse map is ill-conditioned, the forward map
is not).

Joint order: urdfdom (and so ``pinocchio.buildModelFromXML`` and robot_state_publisher)
orders a link's child joints by joint name, not by document order, so a model loaded from
this URDF puts the ``left_`` leg first. ROS users address joints by name (JointState), so
this is harmless there; index-based users must map by name. Pure: no rclpy, no Pinocchio.

Floating base: URDF's ``floating`` joint type is not one its users agree on (Pinocchio reads
it as a free flyer, KDL and so robot_state_publisher turn it into a fixed joint), so, as is
usual for legged robots, the root link ``torso`` simply has no joint to a world link, and
the loader adds the free joint:
``pinocchio.buildModelFromXML(text, pinocchio.JointModelFreeFlyer())`` gives the model of
:func:`biped_control.model.build_model` (root joint ``root_joint``). The root link then
carries the torso's inertial; KDL-based tools (robot_state_publisher) warn that they ignore
a root link's inertia, which changes none of the frames they publish.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from biped_control.config import RobotDescription
from biped_control.structure import (
    FootSpec, LinkSpec, biped_structure, box_inertia, foot_structure, torso_half_size,
    xml_number, xml_vector)

_ROBOT_NAME = 'biped_lower_body'
_ROOT_LINK = 'torso'
#: Below this |cos(pitch)| (rounding level) the rotation is gimbal-locked: yaw is set to 0.
#: Forcing yaw = 0 moves the rotation by at most ~|cos(pitch)|, so the round trip stays at
#: rounding level; above it yaw = atan2(R10, R00), however noisy, is compensated by roll.
_GIMBAL_TOLERANCE = 1e-15
_PARALLEL_TOLERANCE = 1e-12             # |sin| below which a visual segment is along +-z


def rpy_to_rotation(rpy: np.ndarray) -> np.ndarray:
    """Return the rotation (3, 3) of URDF roll-pitch-yaw [rad]: Rz(yaw) Ry(pitch) Rx(roll)."""
    roll, pitch, yaw = (float(v) for v in rpy)
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def rotation_to_rpy(rotation: np.ndarray) -> np.ndarray:
    """
    Return the URDF roll-pitch-yaw (3,) [rad] of a rotation (3, 3): R = Rz(y) Ry(p) Rx(r).

    pitch lies in [-pi/2, pi/2]. At gimbal lock (|cos pitch| < 1e-15) yaw is set to 0. In
    every case roll is read off the residual ``Ry(p)^T Rz(y)^T R = Rx(roll)``, so the angles
    reproduce the matrix to rounding even where they are not unique: near gimbal lock yaw
    is ill-conditioned (its error ~ eps / |cos pitch|), but roll absorbs it.
    """
    r = np.asarray(rotation, dtype=float)
    if r.shape != (3, 3):
        raise ValueError(f'expected a (3, 3) rotation matrix, got shape {r.shape}')
    cos_pitch = math.hypot(r[0, 0], r[1, 0])
    pitch = math.atan2(-r[2, 0], cos_pitch)
    yaw = math.atan2(r[1, 0], r[0, 0]) if cos_pitch > _GIMBAL_TOLERANCE else 0.0
    residual = rpy_to_rotation((0.0, pitch, yaw)).T @ r
    roll = math.atan2(residual[2, 1] - residual[1, 2], residual[1, 1] + residual[2, 2])
    return np.array([roll, pitch, yaw])


def _origin(parent: ET.Element, transform: np.ndarray) -> ET.Element:
    """Add ``<origin xyz rpy>`` [m, rad] of a 4x4 homogeneous transform."""
    return ET.SubElement(parent, 'origin', xyz=xml_vector(transform[:3, 3]),
                         rpy=xml_vector(rotation_to_rpy(transform[:3, :3])))


def _segment_cylinder_pose(segment: np.ndarray) -> np.ndarray:
    """
    Return the 4x4 pose of a URDF cylinder (axis z, centred) along `segment` [m].

    The rotation is the smallest one that turns z onto the segment (Rodrigues' formula).
    """
    direction = segment / np.linalg.norm(segment)
    axis = np.cross((0.0, 0.0, 1.0), direction)
    sin, cos = float(np.linalg.norm(axis)), float(direction[2])
    if sin < _PARALLEL_TOLERANCE:
        rotation = np.eye(3) if cos > 0.0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = axis / sin
        cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        rotation = np.eye(3) + sin * cross + (1.0 - cos) * cross @ cross
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = 0.5 * segment
    return pose


def _add_inertial(link: ET.Element, com: np.ndarray, mass: float,
                  inertia: np.ndarray) -> None:
    """Add ``<inertial>``: com [m], mass [kg], inertia about the com in link axes [kg m^2]."""
    inertial = ET.SubElement(link, 'inertial')
    ET.SubElement(inertial, 'origin', xyz=xml_vector(com), rpy='0 0 0')
    ET.SubElement(inertial, 'mass', value=xml_number(mass))
    i = inertia
    ET.SubElement(inertial, 'inertia', ixx=xml_number(i[0, 0]), ixy=xml_number(i[0, 1]),
                  ixz=xml_number(i[0, 2]), iyy=xml_number(i[1, 1]), iyz=xml_number(i[1, 2]),
                  izz=xml_number(i[2, 2]))


def _add_link(robot: ET.Element, link: LinkSpec, radius: float) -> None:
    """Add the link of `link`: inertial [kg, m, kg m^2] and a cylinder visual of `radius`."""
    element = ET.SubElement(robot, 'link', name=link.body_name)
    _add_inertial(element, link.com, link.mass, link.inertia)
    visual = ET.SubElement(element, 'visual')
    _origin(visual, _segment_cylinder_pose(link.segment))
    geometry = ET.SubElement(visual, 'geometry')
    ET.SubElement(geometry, 'cylinder', radius=xml_number(radius),
                  length=xml_number(np.linalg.norm(link.segment)))


def _fixed_joint(robot: ET.Element, name: str, parent: str, child: str,
                 placement: np.ndarray) -> None:
    """Add a fixed joint placing link `child` at `placement` (4, 4) in link `parent`."""
    joint = ET.SubElement(robot, 'joint', name=name, type='fixed')
    ET.SubElement(joint, 'parent', link=parent)
    ET.SubElement(joint, 'child', link=child)
    _origin(joint, placement)


def _add_foot(robot: ET.Element, foot: FootSpec, parent: str) -> None:
    """Add the foot link (inertial, box visual and collision) and its sole frame link."""
    element = ET.SubElement(robot, 'link', name=foot.body_name)
    _add_inertial(element, foot.com, foot.mass, foot.inertia)
    for kind in ('visual', 'collision'):
        shape = ET.SubElement(element, kind)
        ET.SubElement(shape, 'origin', xyz=xml_vector(foot.com), rpy='0 0 0')
        ET.SubElement(ET.SubElement(shape, 'geometry'), 'box',
                      size=xml_vector(2.0 * foot.half_size))
    _fixed_joint(robot, f'{foot.body_name}_joint', parent, foot.body_name, foot.placement)
    sole = f'{foot.leg}_sole'
    ET.SubElement(robot, 'link', name=sole)
    _fixed_joint(robot, f'{sole}_joint', foot.body_name, sole, foot.sole_placement)


def build_urdf(description: RobotDescription) -> str:
    """
    Return the URDF XML text of the biped.

    Every revolute joint's ``<limit>`` is the description's: position limits [rad],
    ``effort`` = ``joint_effort_limit`` [N m] (the torque the plant clamps commands to) and
    ``velocity`` = ``joint_velocity_limit`` [rad/s]. Floating base: the root link ``torso``
    carries the torso's inertial and each leg a ``{leg}_foot`` link (inertial, box visual and
    collision) and a frame-only ``{leg}_sole`` link, both on fixed joints.
    """
    torque_limit = description.joint_effort_limit
    velocity_limit = description.joint_velocity_limit
    floating = description.base == 'floating'
    robot = ET.Element('robot', name=_ROBOT_NAME)
    torso = ET.SubElement(robot, 'link', name=_ROOT_LINK)
    if floating:
        _add_inertial(torso, np.zeros(3), description.torso_mass,
                      box_inertia(description.torso_mass, np.array(description.torso_size)))
    visual = ET.SubElement(torso, 'visual')
    ET.SubElement(visual, 'origin', xyz='0 0 0', rpy='0 0 0')
    geometry = ET.SubElement(visual, 'geometry')
    ET.SubElement(geometry, 'box', size=xml_vector(2.0 * torso_half_size(description)))
    joint_names = []
    for leg in biped_structure(description):
        parent = _ROOT_LINK
        for link in leg.links:
            _add_link(robot, link, description.link_radius)
            joint = ET.SubElement(robot, 'joint', name=link.joint_name, type='revolute')
            ET.SubElement(joint, 'parent', link=parent)
            ET.SubElement(joint, 'child', link=link.body_name)
            _origin(joint, link.placement)
            ET.SubElement(joint, 'axis', xyz=xml_vector(link.axis))
            ET.SubElement(joint, 'limit', lower=xml_number(link.lower),
                          upper=xml_number(link.upper), effort=xml_number(torque_limit),
                          velocity=xml_number(velocity_limit))
            joint_names.append(link.joint_name)
            parent = link.body_name
        toe = f'{leg.leg}_toe'
        ET.SubElement(robot, 'link', name=toe)
        _fixed_joint(robot, f'{toe}_joint', parent, toe, leg.toe_placement)
        if floating:
            _add_foot(robot, foot_structure(description, leg), parent)
    if tuple(joint_names) != tuple(description.joint_names):
        raise RuntimeError(f'URDF joints {joint_names} differ from the description '
                           f'{list(description.joint_names)}')
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding='unicode') + '\n'
