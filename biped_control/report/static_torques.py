"""
The static-torque table: the joint torques that hold named poses, without and with a toe force.

The paper states the "static forces on the joint to hold a particular position"; this table
gives them for a few poses of interest, from the same model the controller uses.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from biped_control.config import LEGS, BipedConfig

#: Default toe force of the static-torque table [N], upward (+z of the torso frame).
DEFAULT_TOE_FORCE = 50.0

#: Named poses of the static-torque table: (name, joint angles per DH joint [deg], what it is);
#: the sweep's start and goal (the joint limits) follow them. Both legs take the same joint
#: vector (mirror-image poses).
NAMED_POSES: tuple[tuple[str, tuple[float, ...], str], ...] = (
    ('zero (hanging)', (0.0, 0.0, 0.0, 0.0, 0.0), 'every joint at 0: the leg hangs straight'),
    ('hip pitch 45°', (45.0, 0.0, 0.0, 0.0, 0.0), 'hip pitch 45°, the rest at 0'),
    ('knee bent 90°', (0.0, 0.0, 0.0, 90.0, 0.0), 'knee 90°, the rest at 0'),
    ('stance (crouch)', (30.0, 0.0, 0.0, 60.0, -30.0),
     'hip pitch 30°, knee 60°, ankle −30°: the toe straight under the hip'),
)


def table_poses(config: BipedConfig) -> list[tuple[str, tuple[float, ...], str]]:
    """Return NAMED_POSES and the sweep's start and goal: the configured joint limits [deg]."""
    robot = config.robot
    return [*NAMED_POSES,
            ('sweep start', tuple(robot.joint_lower_limits_deg),
             "the sweep's start (eqs. 11–15 at t = 0: the lower limits)"),
            ('sweep goal', tuple(robot.joint_upper_limits_deg),
             "the sweep's goal (eqs. 11–15 at the end: the upper limits)")]


def static_torques(config: BipedConfig, toe_force: float = DEFAULT_TOE_FORCE
                   ) -> dict[str, Any]:
    """
    Joint torques [N m] that hold each of :func:`table_poses`, without and with a toe force.

    The force is `toe_force` [N] along +z of the torso frame (up: the ground pushing) on each
    toe, at the origin of DH frame 5. The holding torque is ``G(q) - J_toe^T F``
    (:meth:`biped_control.robot.Robot.static_torques`).
    """
    # Imported here: the robot model loads Pinocchio, which importing the report does not need.
    from biped_control.robot import Robot

    robot = Robot(config.robot)
    force = np.array([0.0, 0.0, float(toe_force)])
    poses = []
    for name, degrees, description in table_poses(config):
        leg_q = np.radians(degrees)
        q = np.tile(leg_q, 2)
        poses.append({
            'name': name, 'description': description, 'q_deg': [float(v) for v in degrees],
            'toe_position_m': {leg: robot.fk(leg_q, leg)[:3, 3].tolist() for leg in LEGS},
            'gravity_only_Nm': robot.gravity(q).tolist(),
            'with_toe_force_Nm': robot.static_torques(q, {leg: force for leg in LEGS}).tolist(),
        })
    return {
        'joint_names': list(config.robot.joint_names),
        'toe_force': {'value_N': float(toe_force), 'vector_N': force.tolist(),
                      'frame': 'torso (x forward, y left, z up)',
                      'applied': 'on each toe (origin of DH frame 5), by the environment: '
                                 'positive = upward, the ground pushing'},
        'definition': 'joint torques the actuators apply to hold the pose still: '
                      'tau = G(q) - J_toe(q)^T F',
        'poses': poses,
    }
