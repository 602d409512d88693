"""
Motions of a robot read from its URDF: its home posture and a sweep within its limits.

The paper's sweep belongs to its biped (:func:`biped_control.scenarios.paper_sweep`). A robot
from its URDF gets one of the same kind: a quintic (rest to rest) from its home posture, the
middle of every joint's range (or a start posture of a YAML file, :func:`read_posture`), to
a posture a fraction of each range away, as long as the joints' velocity limits allow
(checked: :func:`biped_control.trajectory.check_limits`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from biped_control.any_robot.description import UrdfError, UrdfRobot
from biped_control.trajectory import Quintic, check_limits, quintic
from biped_control.yaml_file import YamlFileError, read_yaml

#: How far the sweep goes: this fraction of each joint's range, up from the middle.
SWEEP_FRACTION = 0.25


def home_posture(robot: UrdfRobot) -> np.ndarray:
    """Return the middle of every moving joint's range (n,) [rad or m]."""
    return np.array([0.5 * (joint.lower + joint.upper) for joint in robot.joints])


def posture_from(robot: UrdfRobot, positions: Mapping[str, float], source: str
                 ) -> np.ndarray:
    """
    Return the posture (n,) of `positions` by joint name, the others at home.

    Raises UrdfError, naming `source`, for a name that is no moving joint of `robot`, a
    value that is not a number, or one outside its joint's range.
    """
    posture = home_posture(robot)
    index = {name: k for k, name in enumerate(robot.joint_names)}
    for name, value in positions.items():
        if name not in index:
            raise UrdfError(f"{source}: {name!r} is no moving joint of {robot.source} "
                            f"(joints: {', '.join(robot.joint_names)})")
        joint = robot.joints[index[name]]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UrdfError(f'{source}: {name}: {value!r} is not a number')
        if not joint.lower <= value <= joint.upper:
            raise UrdfError(f'{source}: {name}: {value:g} is outside its range '
                            f'[{joint.lower:g}, {joint.upper:g}]')
        posture[index[name]] = float(value)
    return posture


def read_posture(robot: UrdfRobot, path: str | Path) -> np.ndarray:
    """Return the posture of the YAML file `path` (joint name: position; :func:`posture_from`)."""
    try:
        positions = read_yaml(path, 'posture file')
    except YamlFileError as err:
        raise UrdfError(str(err)) from None
    if not isinstance(positions, dict):
        raise UrdfError(f'{path}: expected a mapping of joint names to positions, got '
                        f'{type(positions).__name__}')
    return posture_from(robot, positions, str(path))


def sweep(robot: UrdfRobot, duration: float, fraction: float = SWEEP_FRACTION,
          start_time: float = 0.0, start: np.ndarray | None = None) -> Quintic:
    """
    Return the quintic from `start` (default home) by `fraction` of each range, in `duration`.

    Each joint goes up by that fraction of its range, or down where up would leave the
    range (a start near the upper limit). Raises TrajectoryLimitError (naming the joint) if
    a joint would exceed its velocity limit: the sweep is then too fast for this robot.
    """
    if not 0.0 < fraction <= 0.5:
        raise ValueError(f'fraction: must be in (0, 0.5], got {fraction}')
    home = home_posture(robot) if start is None else np.asarray(start, dtype=float)
    span = np.array([joint.upper - joint.lower for joint in robot.joints])
    upper = np.array([joint.upper for joint in robot.joints])
    step = np.where(home + fraction * span <= upper, fraction, -fraction) * span
    plan = quintic(home, home + step, duration, t0=start_time)
    check_limits(plan, [j.lower for j in robot.joints], [j.upper for j in robot.joints],
                 velocity_limit=[j.velocity for j in robot.joints],
                 joint_names=robot.joint_names)
    return plan
