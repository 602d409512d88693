"""
The controller's Pinocchio model of a robot read from its URDF (fixed base).

Built from the reduced URDF of :class:`biped_control.any_robot.UrdfRobot`, the text the
plant's MuJoCo model is compiled from too, so the controller's model is exact: the same
bodies, inertias and joints. Its joints are the robot's moving joints in the robot's order
(``q``, ``v`` and the torques are indexed by joint), with the URDF's position, velocity and
effort limits.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import pinocchio as pin

from biped_control.any_robot.description import UrdfRobot


def build_urdf_model(robot: UrdfRobot, gravity: float = 9.81) -> pin.Model:
    """
    Return the fixed-base Pinocchio model of `robot`, gravity `gravity` [m/s^2] along -z.

    Raises RuntimeError if its joints differ from the robot's (the reduction and the parser
    disagree: a defect, not a user error). Each call returns a model of its own, a copy of
    one built for the same arguments.
    """
    return pin.Model(_built(robot, gravity))


@functools.lru_cache(maxsize=16)
def _built(robot: UrdfRobot, gravity: float) -> pin.Model:
    """Build and check the model of :func:`build_urdf_model` (kept: not to be modified)."""
    model = pin.buildModelFromXML(robot.urdf)
    names = tuple(model.names[1:])
    if names != robot.joint_names or model.nq != model.nv or model.nv != len(names):
        raise RuntimeError(f'Pinocchio reads the joints {names} (nq {model.nq}, nv {model.nv})'
                           f' of {robot.source}, not {robot.joint_names}')
    model.gravity.linear[:] = (0.0, 0.0, -gravity)
    return model


@dataclass(frozen=True)
class UrdfDynamics:
    """A robot from its URDF with its Pinocchio model: what the computed-torque law controls."""

    robot: UrdfRobot
    model: pin.Model

    @classmethod
    def of(cls, robot: UrdfRobot, gravity: float = 9.81) -> UrdfDynamics:
        """Build the model of `robot` (:func:`build_urdf_model`)."""
        return cls(robot, build_urdf_model(robot, gravity))
