"""
Pinocchio model of the 10-DOF lower body, built in code from the description.

The torso is fixed (Pinocchio's universe is the torso frame: x forward, y left, z up). Each
leg is a chain of five revolute joints whose bodies, axes and inertias come from
:func:`biped_control.structure.leg_structure`. Operational frames: ``{leg}_dh0`` ..
``{leg}_dh5`` (the DH frames) and ``{leg}_toe`` (= DH frame 5).
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin

from biped_control.config import RobotDescription
from biped_control.structure import LegStructure, biped_structure
from biped_control.kinematics import base_transform


def _se3(transform: np.ndarray) -> pin.SE3:
    return pin.SE3(transform[:3, :3].copy(), transform[:3, 3].copy())


def _add_leg(model: pin.Model, leg: LegStructure) -> None:
    parent = 0
    model.addFrame(pin.Frame(f'{leg.leg}_dh0', 0, _se3(base_transform(leg.leg)),
                             pin.FrameType.OP_FRAME))
    for i, link in enumerate(leg.links):
        joint_id = model.addJoint(parent, pin.JointModelRevoluteUnaligned(link.axis),
                                  _se3(link.placement), link.joint_name)
        model.lowerPositionLimit[joint_id - 1] = link.lower
        model.upperPositionLimit[joint_id - 1] = link.upper
        model.appendBodyToJoint(joint_id, pin.Inertia(link.mass, link.com, link.inertia),
                                pin.SE3.Identity())
        model.addFrame(pin.Frame(link.body_name, joint_id, pin.SE3.Identity(),
                                 pin.FrameType.BODY))
        model.addFrame(pin.Frame(f'{leg.leg}_dh{i + 1}', joint_id,
                                 _se3(leg.dh_frame_placements[i]), pin.FrameType.OP_FRAME))
        parent = joint_id
    model.addFrame(pin.Frame(f'{leg.leg}_toe', parent, _se3(leg.toe_placement),
                             pin.FrameType.OP_FRAME))


def build_model(description: RobotDescription) -> pin.Model:
    """
    Return the Pinocchio model; q and v are the 10 joints in DESIGN.md order.

    Each call returns a model of its own: a copy of one built for the same description and
    kept, because copying is far cheaper than building and batch studies build one per run.
    """
    return pin.Model(_built_model(description))


@functools.lru_cache(maxsize=16)
def _built_model(description: RobotDescription) -> pin.Model:
    """Build the model of :func:`build_model` (kept: not to be modified)."""
    model = pin.Model()
    model.name = 'biped_lower_body'
    for leg in biped_structure(description):
        _add_leg(model, leg)
    model.gravity = pin.Motion(np.array([0.0, 0.0, -description.gravity]), np.zeros(3))
    return model
