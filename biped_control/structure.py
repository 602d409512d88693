"""
The kinematic tree and inertias of the biped, derived once from the DH description.

Every generated model — Pinocchio (:mod:`biped_control.model`), URDF
(:mod:`biped_control.urdf`) and MuJoCo MJCF (:mod:`biped_sim.mjcf`) — is assembled from the
:class:`LegStructure` computed here, so the three carry the same placements, axes and
inertias by construction. The two XML models write their numbers with :func:`xml_number`, so
their readers get the very bits of the structure, and draw the same torso box.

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

#: Half sizes of the torso box drawn by the models (visual only), in units of l1.
_TORSO_HALF_SIZE = np.array([0.6, 1.2, 0.6])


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
    """Half sizes (3,) [m] of the torso box, scaled with the hip offset l1 (visual only)."""
    return description.link_lengths[0] * _TORSO_HALF_SIZE


def xml_number(value: float) -> str:
    """Write one number as the shortest string that reads back as the same double (repr)."""
    return repr(float(value) + 0.0)     # + 0.0 writes -0.0 as 0.0


def xml_vector(values: Iterable[float]) -> str:
    """Write numbers as a space-separated list, the vector attribute of URDF and MJCF."""
    return ' '.join(xml_number(v) for v in values)
