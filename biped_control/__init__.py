"""
biped_control: kinematics, dynamics, trajectories and control of a 10-DOF biped lower body.

The layers, bottom up:

- the pure core, here (no rclpy): :mod:`.config` (the one description), :mod:`.structure`
  (the kinematic tree every model is built from), :mod:`.kinematics`, :mod:`.ik`,
  :mod:`.model` (Pinocchio), :mod:`.urdf`, :mod:`.robot_frames` (/tf from joint positions),
  :mod:`.robot` (the facade), :mod:`.lagrange_euler`, :mod:`.trajectory`, :mod:`.cartesian`,
  :mod:`.control`, :mod:`.workspace`, :mod:`.scenarios`, :mod:`.plan_requests`;
- :mod:`.contracts`: topic names, frame names and exit codes that every layer shares;
- :mod:`.floating`: the floating base's pure computation (contacts, the whole-body QP,
  motions);
- :mod:`.process` and :mod:`.params`: process plumbing and the parameters' sources (no
  rclpy);
- :mod:`.bag`: rosbag2 bags as files (no rclpy);
- :mod:`.report`: the paper's figures and tables from a recorded bag (no rclpy);
- :mod:`.ros`: the wire formats and the ROS 2 nodes;
- :mod:`.cli`: the command-line tools.

`Robot` and `load_robot` are imported on first use, so that importing a light module of the
package (a wire format, a tool) does not load Pinocchio; the config names too, so that the
console scripts (:mod:`.entry`) start without numpy and can take an early Ctrl-C quietly.
"""

from typing import Any

__all__ = ['BipedConfig', 'ConfigError', 'Robot', 'RobotDescription', 'load_config',
           'load_robot']


def __getattr__(name: str) -> Any:
    """Import `Robot` and `load_robot` (Pinocchio) and the config names when first asked for."""
    if name in ('Robot', 'load_robot'):
        from biped_control import robot
        return getattr(robot, name)
    if name in ('BipedConfig', 'ConfigError', 'RobotDescription', 'load_config'):
        from biped_control import config
        return getattr(config, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
