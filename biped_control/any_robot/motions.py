"""
Motions of a robot read from its URDF: its home posture and a sweep within its limits.

The paper's sweep belongs to its biped (:func:`biped_control.scenarios.paper_sweep`). A robot
from its URDF gets one of the same kind: a quintic (rest to rest) from its home posture, the
middle of every joint's range, to a posture a fraction of each range away, as long as the
joints' velocity limits allow (checked: :func:`biped_control.trajectory.check_limits`).
"""

from __future__ import annotations

import numpy as np

from biped_control.any_robot.description import UrdfRobot
from biped_control.trajectory import Quintic, check_limits, quintic

#: How far the sweep goes: this fraction of each joint's range, up from the middle.
SWEEP_FRACTION = 0.25


def home_posture(robot: UrdfRobot) -> np.ndarray:
    """Return the middle of every moving joint's range (n,) [rad or m]."""
    return np.array([0.5 * (joint.lower + joint.upper) for joint in robot.joints])


def sweep(robot: UrdfRobot, duration: float, fraction: float = SWEEP_FRACTION,
          start_time: float = 0.0) -> Quintic:
    """
    Return the quintic from home to home + `fraction` of each range, over `duration` [s].

    Raises TrajectoryLimitError (naming the joint) if a joint would exceed its velocity
    limit: the sweep is then too fast for this robot.
    """
    if not 0.0 < fraction <= 0.5:
        raise ValueError(f'fraction: must be in (0, 0.5], got {fraction}')
    home = home_posture(robot)
    span = np.array([joint.upper - joint.lower for joint in robot.joints])
    plan = quintic(home, home + fraction * span, duration, t0=start_time)
    check_limits(plan, [j.lower for j in robot.joints], [j.upper for j in robot.joints],
                 velocity_limit=[j.velocity for j in robot.joints],
                 joint_names=robot.joint_names)
    return plan
