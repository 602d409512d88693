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
- one ``motor`` per moving joint, gear 1, its control range the joint's effort limit (what
  a drive can give: MuJoCo clamps what it applies).

The reduced URDF lists its joints in the robot's order (Pinocchio's), so MuJoCo's joints,
``qpos``, ``qvel`` and actuators are in that order too: ``qpos`` is ``q`` as the controller
reads it, ``ctrl`` the torques it sends (checked at every build).
"""

from __future__ import annotations

import copy
import functools
import math
import mujoco
import numpy as np

from biped_control.any_robot.description import UrdfRobot
from biped_sim.mjcf import STOP_SOLIMP, stop_solref

_COMPILER = '<mujoco><compiler fusestatic="false" discardvisual="false" ' \
            'inertiafromgeom="false" angle="radian"/></mujoco>'


def build_urdf_plant(robot: UrdfRobot, *, timestep: float, hard_stop_margin_deg: float,
                     gravity: float = 9.81) -> mujoco.MjModel:
    """
    Compile `robot` for the plant (module docstring); raise ValueError for bad settings.

    Raises RuntimeError if MuJoCo's joints are not the robot's moving joints in its order
    (the reduction and MuJoCo's parser disagree: a defect, not a user error). Each call
    returns a model of its own, a copy of one compiled for the same arguments (as
    :func:`biped_sim.mjcf.load_model`: a study or a benchmark builds a plant per run).
    """
    return copy.copy(_compiled(robot, timestep, hard_stop_margin_deg, gravity))


def urdf_spec(robot: UrdfRobot) -> mujoco.MjSpec:
    """
    Return MuJoCo's spec of `robot`'s reduced URDF, every body and inertia as the URDF has them.

    The plant's model (:func:`build_urdf_plant`) and the rendered one
    (:mod:`biped_sim.any_robot_render`) are built on it.
    """
    return mujoco.MjSpec.from_string(robot.urdf.replace('</robot>', _COMPILER + '</robot>'))


@functools.lru_cache(maxsize=16)
def _compiled(robot: UrdfRobot, timestep: float, hard_stop_margin_deg: float,
              gravity: float) -> mujoco.MjModel:
    """Compile and check the model of :func:`build_urdf_plant` (kept: not to be modified)."""
    if not timestep > 0.0:
        raise ValueError(f'timestep: must be > 0, got {timestep}')
    if not hard_stop_margin_deg >= 0.0:
        raise ValueError(f'hard_stop_margin_deg: must be >= 0, got {hard_stop_margin_deg}')
    spec = urdf_spec(robot)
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
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.ctrlrange = (-spec_joint.effort, spec_joint.effort)
    model = spec.compile()
    names = tuple(model.joint(k).name for k in range(model.njnt))
    if names != robot.joint_names or model.nq != model.nv or model.nu != len(names):
        raise RuntimeError(f'MuJoCo reads the joints {names} of {robot.source}, not '
                           f'{robot.joint_names}')
    return model
