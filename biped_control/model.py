"""
Pinocchio model of the 10-DOF lower body, built in code from the description.

Fixed base (the paper): the torso is fixed (Pinocchio's universe is the torso frame: x
forward, y left, z up). Each leg is a chain of five revolute joints whose bodies, axes and
inertias come from :func:`biped_control.structure.leg_structure`. Operational frames:
``{leg}_dh0`` .. ``{leg}_dh5`` (the DH frames) and ``{leg}_toe`` (= DH frame 5).

Floating base: the universe is the world (z up, the ground at z = 0), a free-flyer joint
``root_joint`` carries the torso box (body frame ``torso``), the legs hang from it as above,
and each leg's last joint also carries its foot box (body frame ``{leg}_foot``, operational
frame ``{leg}_sole`` in the middle of the sole).
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin

from biped_control.config import RobotDescription
from biped_control.structure import (
    ROOT_JOINT, FootSpec, LegStructure, biped_structure, box_inertia, foot_structure)
from biped_control.kinematics import base_transform


def _se3(transform: np.ndarray) -> pin.SE3:
    return pin.SE3(transform[:3, :3].copy(), transform[:3, 3].copy())


def _add_leg(model: pin.Model, leg: LegStructure, root: int) -> int:
    """Add the leg's joints, bodies and frames under joint `root`; return its last joint."""
    parent = root
    model.addFrame(pin.Frame(f'{leg.leg}_dh0', root, _se3(base_transform(leg.leg)),
                             pin.FrameType.OP_FRAME))
    for i, link in enumerate(leg.links):
        joint_id = model.addJoint(parent, pin.JointModelRevoluteUnaligned(link.axis),
                                  _se3(link.placement), link.joint_name)
        index = model.joints[joint_id].idx_q
        model.lowerPositionLimit[index] = link.lower
        model.upperPositionLimit[index] = link.upper
        model.appendBodyToJoint(joint_id, pin.Inertia(link.mass, link.com, link.inertia),
                                pin.SE3.Identity())
        model.addFrame(pin.Frame(link.body_name, joint_id, pin.SE3.Identity(),
                                 pin.FrameType.BODY))
        model.addFrame(pin.Frame(f'{leg.leg}_dh{i + 1}', joint_id,
                                 _se3(leg.dh_frame_placements[i]), pin.FrameType.OP_FRAME))
        parent = joint_id
    model.addFrame(pin.Frame(f'{leg.leg}_toe', parent, _se3(leg.toe_placement),
                             pin.FrameType.OP_FRAME))
    return parent


def _add_torso(model: pin.Model, description: RobotDescription) -> int:
    """Add the free-flyer root joint carrying the torso box; return its joint id."""
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), ROOT_JOINT)
    size = np.array(description.torso_size)
    model.appendBodyToJoint(root, pin.Inertia(description.torso_mass, np.zeros(3),
                                              box_inertia(description.torso_mass, size)),
                            pin.SE3.Identity())
    model.addFrame(pin.Frame('torso', root, pin.SE3.Identity(), pin.FrameType.BODY))
    return root


def _add_foot(model: pin.Model, foot: FootSpec, joint: int) -> None:
    """Weld the foot box to `joint` (the leg's last joint); add its foot and sole frames."""
    placement = _se3(foot.placement)
    model.appendBodyToJoint(joint, pin.Inertia(foot.mass, foot.com, foot.inertia), placement)
    model.addFrame(pin.Frame(foot.body_name, joint, placement, pin.FrameType.BODY))
    model.addFrame(pin.Frame(f'{foot.leg}_sole', joint,
                             placement * _se3(foot.sole_placement), pin.FrameType.OP_FRAME))


def build_model(description: RobotDescription) -> pin.Model:
    """
    Return the Pinocchio model of the description's ``base``.

    Fixed base: q and v are the 10 joints in DESIGN.md order. Floating base: joint 1 is the
    free flyer ``root_joint`` (the torso), q = [torso position in the world (3), torso
    orientation quaternion (x, y, z, w), 10 joints] (17,), v = [torso linear and angular
    velocity in torso axes (6), 10 joints] (16,), Pinocchio's free-flyer convention.

    Each call returns a model of its own: a copy of one built for the same description and
    kept, because copying is far cheaper than building and batch studies build one per run.
    """
    return pin.Model(_built_model(description))


@functools.lru_cache(maxsize=16)
def _built_model(description: RobotDescription) -> pin.Model:
    """Build the model of :func:`build_model` (kept: not to be modified)."""
    model = pin.Model()
    model.name = 'biped_lower_body'
    floating = description.base == 'floating'
    root = _add_torso(model, description) if floating else 0
    for leg in biped_structure(description):
        last = _add_leg(model, leg, root)
        if floating:
            _add_foot(model, foot_structure(description, leg), last)
    model.gravity = pin.Motion(np.array([0.0, 0.0, -description.gravity]), np.zeros(3))
    return model
