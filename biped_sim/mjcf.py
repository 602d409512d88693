"""
MuJoCo MJCF model of the biped, generated in code from the one robot description.

Every number of the robot comes from :func:`biped_control.structure.biped_structure`, the
same tree the Pinocchio model is assembled from, so MuJoCo and the controller's model agree
by construction: body placements (pos + quat), joint axes, explicit inertials (mass, centre
of mass and the full inertia tensor; ``inertiafromgeom="false"``, so geoms are visual only)
and the joint ranges, widened by ``hard_stop_margin_deg`` so that the hard stops sit outside
the joint limits that the planner's sweep starts and ends on. The stops are as stiff as the
timestep allows (:func:`stop_solref`, :data:`STOP_SOLIMP`). Numbers are written with
``repr`` (the shortest string that round-trips a double), so MuJoCo reads the very bits of
the description.

Fixed base (the paper): the torso is fixed to the world (no free joint). Contacts are
disabled (the legs swing in the air, as in the paper); joint limits stay active. One
``motor`` per joint (gear 1, no control range: the controller saturates its torques itself).
Joints, dofs and actuators are in DESIGN.md joint order, so ``qpos``, ``qvel`` and ``ctrl``
index = joint index.

Floating base: the torso carries a free joint ``root_joint`` (first: ``qpos[:7]`` = torso
position in the world and orientation quaternion (w, x, y, z), ``qvel[:6]`` = torso linear
velocity in world axes and angular velocity in torso axes, MuJoCo's convention; then the
ten hinges in joint order) and its box inertia, and starts standing at the zero pose with
its soles on the ground plane (z = 0). Each leg's last body carries a welded foot body with
a colliding box (the only colliding geoms besides the ground: point contacts with Coulomb
friction ``ground_friction``; box-plane contact puts them at the sole's corners) and a
``{leg}_sole`` site in the middle of the sole.
"""

from __future__ import annotations

import copy
import functools
import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from biped_control.config import RobotDescription
from biped_control.structure import (
    ROOT_JOINT, FootSpec, LegStructure, biped_structure, box_inertia, foot_structure,
    standing_height, torso_half_size, xml_number, xml_vector)

_MODEL_NAME = 'biped_lower_body'
_VISUAL_GROUP = 1                                  # geom group of the visual geoms
_JOINT_MARK_SCALE = 1.6                            # joint cylinder radius / link radius
_TOE_SITE_SCALE = 1.5                              # toe site radius / link radius
_LEG_RGBA = {'right': (0.85, 0.33, 0.10, 1.0),     # visual colour of each leg
             'left': (0.00, 0.45, 0.74, 1.0)}
_TORSO_RGBA = (0.6, 0.6, 0.6, 1.0)
_JOINT_RGBA = (0.2, 0.2, 0.2, 1.0)
_GROUND_RGBA = (0.5, 0.5, 0.5, 1.0)
_GROUND_HALF_SIZE = 20.0                           # drawn half size / l1 (collides anywhere)
_CONDIM = 3                                        # point contacts with sliding friction
_SPIN_ROLL_FRICTION = (0.005, 0.0001)              # MuJoCo's torsional, rolling defaults
#: Hard stops' impedance (MuJoCo's solimp): 0.99 on contact, 0.9999 (MuJoCo's largest) from
#: 1 mrad in. At rest a stop gives way by (1 - d) tau^2 of the unconstrained acceleration:
#: 1e-4 x 4e-6 s^2 x 2.9e5 rad/s^2 (the effort limit on the ankle) = 1.2e-4 rad.
STOP_SOLIMP = (0.99, 0.9999, 0.001, 0.5, 2.0)
#: Hard stops' damping ratio (critical: a joint driven into its stop does not bounce).
_STOP_DAMPING_RATIO = 1.0


def stop_solref(timestep: float) -> tuple[float, float]:
    """
    Return the hard stops' solref (time constant [s], damping ratio) at `timestep` [s].

    The time constant is two timesteps, the stiffest MuJoCo integrates stably (and its floor
    for the (time constant, damping ratio) form): its default, 0.02 s, is 20 steps of this
    plant, far too soft for 20 N m on links of 1e-4 kg m^2, which it lets through by radians.
    """
    return 2.0 * timestep, _STOP_DAMPING_RATIO


def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Return the unit quaternion (4,) [w, x, y, z], w >= 0, of a 3x3 rotation matrix."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=float).reshape(9))
    return -quat if quat[0] < 0.0 else quat


def _pose_attributes(transform: np.ndarray) -> dict[str, str]:
    """MJCF ``pos`` [m] and ``quat`` of a 4x4 homogeneous transform."""
    return {'pos': xml_vector(transform[:3, 3]),
            'quat': xml_vector(rotation_to_quaternion(transform[:3, :3]))}


def _inertial_attributes(com: np.ndarray, mass: float, inertia: np.ndarray) -> dict[str, str]:
    """``inertial`` attributes: com [m], mass [kg], full inertia about the com [kg m^2]."""
    i = inertia
    return {'pos': xml_vector(com), 'mass': xml_number(mass),
            'fullinertia': xml_vector((i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]))}


def _visual(parent: ET.Element, **attributes: str) -> ET.Element:
    """Add a geom that neither collides nor contributes mass (explicit inertials)."""
    return ET.SubElement(parent, 'geom', contype='0', conaffinity='0',
                         group=str(_VISUAL_GROUP), **attributes)


def _add_foot(parent: ET.Element, foot: FootSpec, friction: float, radius: float,
              rgba: str) -> None:
    """Weld the foot body to `parent`: inertial, colliding box, sole site (`radius` [m])."""
    body = ET.SubElement(parent, 'body', name=foot.body_name,
                         **_pose_attributes(foot.placement))
    ET.SubElement(body, 'inertial', **_inertial_attributes(foot.com, foot.mass, foot.inertia))
    ET.SubElement(body, 'geom', name=f'{foot.body_name}_geom', type='box',
                  pos=xml_vector(foot.com), size=xml_vector(foot.half_size),
                  friction=_friction(friction), condim=str(_CONDIM), rgba=rgba)
    ET.SubElement(body, 'site', name=f'{foot.leg}_sole', type='sphere',
                  size=xml_number(radius), rgba=rgba, **_pose_attributes(foot.sole_placement))


def _friction(sliding: float) -> str:
    """MJCF ``friction``: the sliding coefficient, MuJoCo's torsional and rolling defaults."""
    return xml_vector((sliding, *_SPIN_ROLL_FRICTION))


def _add_leg(parent: ET.Element, leg: LegStructure, radius: float, margin: float,
             solref: tuple[float, float]) -> tuple[list[str], ET.Element]:
    """
    Nest the leg's five bodies under `parent`; return the joint names and the last body.

    `radius` [m] is the link radius (visual geoms), `margin` [rad] how far the hard stops
    sit outside the joint limits, `solref` the stops' (:func:`stop_solref`).
    """
    rgba = xml_vector(_LEG_RGBA[leg.leg])
    joints = []
    body = parent
    for link in leg.links:
        body = ET.SubElement(body, 'body', name=link.body_name,
                             **_pose_attributes(link.placement))
        ET.SubElement(body, 'inertial', **_inertial_attributes(link.com, link.mass,
                                                               link.inertia))
        ET.SubElement(body, 'joint', name=link.joint_name, type='hinge',
                      axis=xml_vector(link.axis),
                      range=xml_vector((link.lower - margin, link.upper + margin)),
                      limited='true', damping='0', armature='0',
                      solreflimit=xml_vector(solref), solimplimit=xml_vector(STOP_SOLIMP))
        half_axis = _JOINT_MARK_SCALE * radius * np.asarray(link.axis)
        _visual(body, name=f'{link.body_name}_joint_mark', type='cylinder',
                size=xml_number(_JOINT_MARK_SCALE * radius),
                fromto=xml_vector(np.concatenate((-half_axis, half_axis))),
                rgba=xml_vector(_JOINT_RGBA))
        _visual(body, name=f'{link.body_name}_geom', type='capsule', size=xml_number(radius),
                fromto=xml_vector(np.concatenate((np.zeros(3), link.segment))), rgba=rgba)
        joints.append(link.joint_name)
    ET.SubElement(body, 'site', name=f'{leg.leg}_toe', type='sphere',
                  size=xml_number(_TOE_SITE_SCALE * radius), rgba=rgba,
                  **_pose_attributes(leg.toe_placement))
    return joints, body


def build_mjcf(description: RobotDescription, *, timestep: float,
               hard_stop_margin_deg: float) -> str:
    """
    Return the MJCF XML text of the biped for MuJoCo.

    `timestep` [s] is the physics step (Euler integrator); `hard_stop_margin_deg` [deg] is
    how far outside the description's joint limits the joint ranges (hard stops) sit. Both
    are the plant's settings (:class:`biped_control.config.PlantConfig`).
    """
    if not timestep > 0.0:
        raise ValueError(f'timestep: must be > 0, got {timestep}')
    if not hard_stop_margin_deg >= 0.0:
        raise ValueError(f'hard_stop_margin_deg: must be >= 0, got {hard_stop_margin_deg}')
    margin = math.radians(hard_stop_margin_deg)
    root = ET.Element('mujoco', model=_MODEL_NAME)
    ET.SubElement(root, 'compiler', angle='radian', inertiafromgeom='false',
                  autolimits='true')
    floating = description.base == 'floating'
    option = ET.SubElement(root, 'option', timestep=xml_number(timestep),
                           gravity=xml_vector((0.0, 0.0, -description.gravity)),
                           integrator='Euler')
    if not floating:
        ET.SubElement(option, 'flag', contact='disable')
    world = ET.SubElement(root, 'worldbody')
    hip_offset = description.link_lengths[0]
    ET.SubElement(world, 'light', name='top', pos=xml_vector((0.0, 0.0, 20.0 * hip_offset)),
                  dir='0 0 -1', directional='true')
    if floating:
        ground = _GROUND_HALF_SIZE * hip_offset
        ET.SubElement(world, 'geom', name='ground', type='plane',
                      size=xml_vector((ground, ground, hip_offset)),
                      friction=_friction(description.ground_friction), condim=str(_CONDIM),
                      rgba=xml_vector(_GROUND_RGBA))
        torso = ET.SubElement(world, 'body', name='torso',
                              pos=xml_vector((0.0, 0.0, standing_height(description))))
        ET.SubElement(torso, 'freejoint', name=ROOT_JOINT)
        mass = description.torso_mass
        ET.SubElement(torso, 'inertial', **_inertial_attributes(
            np.zeros(3), mass, box_inertia(mass, np.array(description.torso_size))))
    else:
        torso = ET.SubElement(world, 'body', name='torso')
    _visual(torso, name='torso_geom', type='box',
            size=xml_vector(torso_half_size(description)), rgba=xml_vector(_TORSO_RGBA))
    joints: list[str] = []
    for leg in biped_structure(description):
        leg_joints, last_body = _add_leg(torso, leg, description.link_radius, margin,
                                         stop_solref(timestep))
        joints += leg_joints
        if floating:
            _add_foot(last_body, foot_structure(description, leg), description.ground_friction,
                      _TOE_SITE_SCALE * description.link_radius, xml_vector(_LEG_RGBA[leg.leg]))
    if tuple(joints) != tuple(description.joint_names):
        raise RuntimeError(f'MJCF joint order {joints} differs from the description '
                           f'{list(description.joint_names)}')
    actuator = ET.SubElement(root, 'actuator')
    for name in joints:
        ET.SubElement(actuator, 'motor', name=name, joint=name, gear='1', ctrllimited='false')
    ET.indent(root)
    return ET.tostring(root, encoding='unicode')


def load_model(description: RobotDescription, *, timestep: float,
               hard_stop_margin_deg: float) -> mujoco.MjModel:
    """
    Compile :func:`build_mjcf` (same arguments) and check the joint order.

    Raises RuntimeError unless joint, dof and actuator k are all joint k of DESIGN.md
    (so ``qpos``, ``qvel`` and ``ctrl`` are indexed in joint order). Each call returns a
    model of its own, a copy of a compiled one kept for the same arguments: copying costs
    a small fraction of compiling, and batch studies build a plant per run.
    """
    return copy.copy(_compiled_model(description, timestep, hard_stop_margin_deg))


@functools.lru_cache(maxsize=16)
def _compiled_model(description: RobotDescription, timestep: float,
                    hard_stop_margin_deg: float) -> mujoco.MjModel:
    """Compile and check the model of :func:`load_model` (kept: not to be modified)."""
    model = mujoco.MjModel.from_xml_string(build_mjcf(
        description, timestep=timestep, hard_stop_margin_deg=hard_stop_margin_deg))
    names = tuple(description.joint_names)
    n = len(names)
    # Floating base: the free joint first (7 qpos, 6 dofs), then the ten hinges.
    free = int(description.base == 'floating')
    nq0, nv0 = 7 * free, 6 * free
    joint_names = tuple(model.joint(k).name for k in range(free, model.njnt))
    actuator_names = tuple(model.actuator(k).name for k in range(model.nu))
    order_ok = (model.nq == nq0 + n and model.nv == nv0 + n and model.nu == n
                and model.njnt == free + n and joint_names == names
                and actuator_names == names
                and (not free or (model.joint(0).name == ROOT_JOINT
                                  and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE))
                and np.array_equal(model.jnt_qposadr[free:], nq0 + np.arange(n))
                and np.array_equal(model.jnt_dofadr[free:], nv0 + np.arange(n))
                and np.array_equal(model.actuator_trnid[:, 0], free + np.arange(n)))
    if not order_ok:
        raise RuntimeError(f'MuJoCo model is not in joint order: joints {joint_names}, '
                           f'actuators {actuator_names}, expected {names}')
    return model
