"""Any robot a URDF describes: its description, checked and reduced, and its Pinocchio model."""

from biped_control.any_robot.description import (
    JointSpec, UrdfError, UrdfRobot, load_urdf, parse_urdf)

__all__ = ['JointSpec', 'UrdfError', 'UrdfRobot', 'load_urdf', 'parse_urdf']
