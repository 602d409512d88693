"""
biped_control: kinematics, dynamics, trajectories and control of a 10-DOF biped lower body.

The pure core (no rclpy): :mod:`config` (the description), :mod:`kinematics`, :mod:`ik`,
:mod:`model` (Pinocchio), :mod:`robot` (the facade), :mod:`trajectory`, :mod:`control`.
"""

from biped_control.config import BipedConfig, ConfigError, RobotDescription, load_config
from biped_control.robot import Robot, load_robot

__all__ = ['BipedConfig', 'ConfigError', 'Robot', 'RobotDescription', 'load_config',
           'load_robot']
