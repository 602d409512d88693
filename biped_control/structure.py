"""
The kinematic tree and inertias of the biped, derived once from the DH description.

Every generated model — Pinocchio (:mod:`biped_control.model`), URDF
(:mod:`biped_control.urdf`) and MuJoCo MJCF (:mod:`biped_sim.mjcf`) — is assembled from the
:class:`LegStructure` computed here, so the three carry the same placements, axes and
inertias by construction. The two XML models write their numbers with :func:`xml_number`, so
their readers get the very bits of the structure, and draw the same torso box.

Floating base (``base: floating``): the torso is a free body, a uniform box of
``torso_size`` and ``torso_mass`` centred on the torso frame, and each leg ends in a flat
foot (:class:`FootSpec`) welded to its last body, level at the zero pose.

Body frames: the body of joint i is DH frame i-1 turned by the joint offset,
``J_i = F_{i-1} Rz(offset_i)``, so the joint turns about the body's z axis (about -z on the
mirrored left leg). Link i is a uniform solid cylinder of mass m_i and radius
``link_radius`` along the segment from the origin of DH frame i-1 to that of DH frame i,
which in the body frame runs from the origin to ``(a_i, 0, d_i)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from biped_control.config import LEGS, N_LEG_JOINTS, RobotDescription
from biped_control.kinematics import base_transform, dh_matrix, leg_sign

#: Name of the floating base's free joint in every model (Pinocchio's name for a URDF root).
ROOT_JOINT = 'root_joint'


@dataclass(frozen=True)
class LinkSpec:
    """One joint and the link it moves, expressed in the parent body's frame."""

    joint_name: str
    body_name: str
    placement: np.ndarray     # (4, 4) body frame in the parent body frame at q = 0
    axis: np.ndarray          # (3,) joint axis in the body frame (unit)
    mass: float               # kg
    com: np.ndarray           # (3,) centre of mass in the body frame [m]
    inertia: np.ndarray       # (3, 3) rotational inertia about the com, body axes [kg m^2]
    segment: np.ndarray       # (3,) far end of the link's segment in the body frame [m]
    lower: float              # rad
    upper: float              # rad


@dataclass(frozen=True)
class LegStructure:
    """The five links of one leg, torso to toe, plus the toe and DH frames."""

    leg: str
    links: tuple[LinkSpec, ...]
    toe_placement: np.ndarray          # (4, 4) toe (DH frame 5) in the last body frame
    dh_frame_placements: tuple[np.ndarray, ...]  # DH frame i (1..5) in body i's frame


def cylinder_inertia(mass: float, segment: np.ndarray, radius: float) -> np.ndarray:
    """Inertia (3, 3) about the centre of a uniform solid cylinder along `segment`."""
    length = float(np.linalg.norm(segment))
    axis = segment / length
    along = np.outer(axis, axis)
    i_axial = 0.5 * mass * radius ** 2
    i_transverse = mass * (3.0 * radius ** 2 + length ** 2) / 12.0
    return i_transverse * (np.eye(3) - along) + i_axial * along


def _rot_z(angle: float) -> np.ndarray:
    return dh_matrix(np.asarray(angle), 0.0, 0.0, 0.0)


def leg_structure(description: RobotDescription, leg: str) -> LegStructure:
    """Derive the bodies, joints and inertias of `leg` from the DH description."""
    sign = leg_sign(leg)
    table = description.dh_table
    names = description.joint_names
    first = LEGS.index(leg) * N_LEG_JOINTS
    lower, upper = description.lower_limits, description.upper_limits
    links = []
    dh_frames = []
    parent_to_frame = base_transform(leg)   # DH frame i-1 in the parent body frame
    for i in range(N_LEG_JOINTS):
        offset, d, a, alpha = table[i]
        placement = parent_to_frame @ _rot_z(sign * offset)
        # DH frame i in this body's frame: the rest of A_i after the joint rotation.
        frame_in_body = dh_matrix(np.asarray(0.0), d, a, sign * alpha)
        segment = frame_in_body[:3, 3].copy()
        mass = description.link_masses[i]
        links.append(LinkSpec(
            joint_name=names[first + i], body_name=f'{names[first + i]}_link',
            placement=placement, axis=np.array([0.0, 0.0, sign]), mass=mass,
            com=0.5 * segment, inertia=cylinder_inertia(mass, segment, description.link_radius),
            segment=segment, lower=float(lower[i]), upper=float(upper[i])))
        dh_frames.append(frame_in_body)
        parent_to_frame = frame_in_body
    return LegStructure(leg=leg, links=tuple(links), toe_placement=dh_frames[-1],
                        dh_frame_placements=tuple(dh_frames))


def biped_structure(description: RobotDescription) -> tuple[LegStructure, LegStructure]:
    """Both legs, right first (the joint order of DESIGN.md)."""
    return tuple(leg_structure(description, leg) for leg in LEGS)


def torso_half_size(description: RobotDescription) -> np.ndarray:
    """Half sizes (3,) [m] of the torso box (``torso_size``), centred on the torso frame."""
    return 0.5 * np.array(description.torso_size)


def box_inertia(mass: float, size: np.ndarray) -> np.ndarray:
    """Inertia (3, 3) [kg m^2] about the centre of a uniform box of full lengths `size` [m]."""
    squares = np.square(np.asarray(size, dtype=float))
    return mass / 12.0 * np.diag(squares.sum() - squares)


@dataclass(frozen=True)
class FootSpec:
    """
    The flat foot of one leg (floating base), welded to the leg's last body.

    The foot frame sits on the ankle end (DH frame 5) with the torso's axes at the zero pose;
    the box hangs below it, and the sole frame is the middle of the box's bottom face.
    """

    leg: str
    body_name: str            # '{leg}_foot'
    placement: np.ndarray     # (4, 4) foot frame in the frame of the leg's last body
    mass: float               # kg
    com: np.ndarray           # (3,) centre of the box in the foot frame [m]
    inertia: np.ndarray       # (3, 3) about the com, foot axes [kg m^2]
    half_size: np.ndarray     # (3,) half lengths of the box, foot axes [m]
    sole_placement: np.ndarray  # (4, 4) sole frame (bottom face middle) in the foot frame

    @property
    def sole_corners(self) -> np.ndarray:
        """The sole's four corners (4, 3) [m] in the sole frame, counter-clockwise from above."""
        hx, hy = self.half_size[:2]
        return np.array([[-hx, -hy, 0.0], [hx, -hy, 0.0], [hx, hy, 0.0], [-hx, hy, 0.0]])


def zero_pose_placement(leg: LegStructure) -> np.ndarray:
    """Pose (4, 4) of the leg's last body in the torso frame at q = 0 (placements chained)."""
    pose = np.eye(4)
    for link in leg.links:
        pose = pose @ link.placement
    return pose


def foot_structure(description: RobotDescription, leg: LegStructure) -> FootSpec:
    """Return the foot of `leg` (a :func:`leg_structure`) from the foot numbers."""
    last_body = zero_pose_placement(leg)
    foot_in_torso = np.eye(4)
    foot_in_torso[:3, 3] = (last_body @ leg.toe_placement)[:3, 3]
    size = np.array(description.foot_size, dtype=float)
    com = np.array([0.0, 0.0, -0.5 * size[2]])
    sole = np.eye(4)
    sole[2, 3] = -size[2]
    return FootSpec(leg=leg.leg, body_name=f'{leg.leg}_foot',
                    placement=np.linalg.inv(last_body) @ foot_in_torso,
                    mass=description.foot_mass, com=com,
                    inertia=box_inertia(description.foot_mass, size), half_size=0.5 * size,
                    sole_placement=sole)


def standing_height(description: RobotDescription) -> float:
    """Height [m] of the torso frame above flat ground when both soles touch it at q = 0."""
    soles = []
    for leg in biped_structure(description):
        foot = foot_structure(description, leg)
        soles.append((zero_pose_placement(leg) @ foot.placement @ foot.sole_placement)[2, 3])
    return -min(soles)


def xml_number(value: float) -> str:
    """Write one number as the shortest string that reads back as the same double (repr)."""
    return repr(float(value) + 0.0)     # + 0.0 writes -0.0 as 0.0


def xml_vector(values: Iterable[float]) -> str:
    """Write numbers as a space-separated list, the vector attribute of URDF and MJCF."""
    return ' '.join(xml_number(v) for v in values)
