"""
The plant's MuJoCo model of a robot read from its URDF (fixed base).

MuJoCo compiles URDF itself; this module compiles the reduced URDF of
:class:`biped_control.any_robot.UrdfRobot` (the text the controller's Pinocchio model comes
from) with the plant's physics, as :mod:`biped_sim.mjcf` writes them for the paper's biped:

- every body of the URDF kept (``fusestatic="false"``: links on fixed joints keep their
  names), inertias as the URDF gives them (``inertiafromgeom="false"``);
- the Euler integrator at the plant's `timestep`, gravity along -z, contacts off (the
  fixed-base robot moves in the air, as the paper's legs do);
- each moving joint's range widened by `hard_stop_margin_deg` (revolute; a prismatic joint's
  stops sit at its limits), stops as stiff as the timestep allows (:func:`stop_solref`,
  :data:`STOP_SOLIMP`), no armature, damping or friction (the controller's model has none);
- one ``motor`` per moving joint, in the robot's joint order, gear 1, no control range: the
  plant's drive clamps the torques to each joint's effort limit.

MuJoCo may number its joints in another order than Pinocchio (bodies in another order of
children): :class:`UrdfPlantModel` gives the ``qpos`` and ``qvel`` index of each joint in the
robot's order, so ``qpos[model.qpos_index]`` is ``q`` as the controller reads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from biped_control.any_robot.description import UrdfRobot
from biped_sim.mjcf import STOP_SOLIMP, stop_solref

_COMPILER = '<mujoco><compiler fusestatic="false" discardvisual="false" ' \
            'inertiafromgeom="false" angle="radian"/></mujoco>'


@dataclass(frozen=True)
class UrdfPlantModel:
    """A compiled plant model and where each joint of the robot's order lives in it."""

    model: mujoco.MjModel
    qpos_index: np.ndarray          # (n,) qpos address of joint k of the robot's order
    dof_index: np.ndarray           # (n,) dof (qvel, qfrc) address of joint k


def build_urdf_plant(robot: UrdfRobot, *, timestep: float, hard_stop_margin_deg: float,
                     gravity: float = 9.81) -> UrdfPlantModel:
    """Compile `robot` for the plant (module docstring); raise ValueError for bad settings."""
    if not timestep > 0.0:
        raise ValueError(f'timestep: must be > 0, got {timestep}')
    if not hard_stop_margin_deg >= 0.0:
        raise ValueError(f'hard_stop_margin_deg: must be >= 0, got {hard_stop_margin_deg}')
    spec = mujoco.MjSpec.from_string(robot.urdf.replace('</robot>', _COMPILER + '</robot>'))
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.gravity = (0.0, 0.0, -gravity)
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    margin = math.radians(hard_stop_margin_deg)
    solref = stop_solref(timestep)
    joints = {joint.name: joint for joint in spec.joints}
    for spec_joint in robot.joints:
        joint = joints[spec_joint.name]
        widen = margin if spec_joint.kind == 'revolute' else 0.0
        joint.range = (spec_joint.lower - widen, spec_joint.upper + widen)
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.solref_limit = solref
        joint.solimp_limit = STOP_SOLIMP
        joint.armature = 0.0
        joint.damping = np.zeros(3)
        joint.frictionloss = 0.0
        actuator = spec.add_actuator(name=spec_joint.name, target=spec_joint.name,
                                     trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_motor()
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    model = spec.compile()
    return UrdfPlantModel(
        model=model,
        qpos_index=np.array([model.joint(name).qposadr[0] for name in robot.joint_names]),
        dof_index=np.array([model.joint(name).dofadr[0] for name in robot.joint_names]))
