"""
The floating base's messages and their conversions to and from numpy arrays.

The layouts of :mod:`biped_control.contracts.topics` (`base_state`, `imu`, `<leg>_foot_wrench`,
`push`), free of rclpy like :mod:`biped_control.ros.messages`: the plant builds them from its
arrays, the whole-body controller, recorders and tests read them back with the functions
here. Conventions, all SI:

- `base_state` (nav_msgs/Odometry, frame ``world``, child frame ``torso``): the pose of the
  torso frame in the world and its twist in the torso frame, which is Pinocchio's free-flyer
  ``q[:7]`` (position, quaternion x, y, z, w) and ``v[:6]`` (linear, then angular velocity)
  number for number. Sim ground truth: the covariances are zero.
- `imu` (sensor_msgs/Imu, frame ``torso``): orientation of the torso in the world
  (x, y, z, w), angular velocity and specific force (acceleration less gravity: +g up at
  rest) in torso axes. Exact values: the covariances are zero (sensor_msgs' "unknown"; no
  noise model is claimed).
- `<leg>_foot_wrench` (geometry_msgs/WrenchStamped, frame ``world``): the force the ground
  exerts on the foot in world axes and its moment about the world origin, (6,) = force,
  torque, in the step that led to the state of its stamp. The first state (t = 0) follows no
  step: its wrenches are zero.
- `push` (geometry_msgs/WrenchStamped, frame ``world`` or empty): a force in world axes at
  the torso's centre of mass; a push carries no torque.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

from biped_control.contracts.frames import PUSH_FRAMES, TORSO_FRAME, WORLD_FRAME
from biped_control.ros.messages import MessageError, finite_vector, ns_from_time, time_from_ns


def _xyz(msg: object) -> list[float]:
    return [msg.x, msg.y, msg.z]


def _xyzw(msg: object) -> list[float]:
    return [msg.x, msg.y, msg.z, msg.w]


def _set_xyz(msg: object, values: np.ndarray) -> None:
    msg.x, msg.y, msg.z = (float(v) for v in values)


def _set_xyzw(msg: object, values: np.ndarray) -> None:
    msg.x, msg.y, msg.z, msg.w = (float(v) for v in values)


def _frame(name: str, actual: str, expected: str) -> None:
    if actual != expected:
        raise MessageError(f"{name}: expected frame '{expected}', got '{actual}'")


# -- base_state -----------------------------------------------------------------------------
def base_state_message(stamp_ns: int, q_base: np.ndarray, v_base: np.ndarray) -> Odometry:
    """
    Return the `base_state` Odometry of stamp `stamp_ns` [ns].

    `q_base` (7,): torso position in the world [m] and orientation quaternion (x, y, z, w);
    `v_base` (6,): the torso's linear [m/s] and angular [rad/s] velocity in torso axes
    (Pinocchio's free flyer; extra trailing joint values are ignored).
    """
    q_base, v_base = np.asarray(q_base, dtype=float), np.asarray(v_base, dtype=float)
    msg = Odometry()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = TORSO_FRAME
    _set_xyz(msg.pose.pose.position, q_base[:3])
    _set_xyzw(msg.pose.pose.orientation, q_base[3:7])
    _set_xyz(msg.twist.twist.linear, v_base[:3])
    _set_xyz(msg.twist.twist.angular, v_base[3:6])
    return msg


def base_state_arrays(msg: Odometry) -> tuple[int, np.ndarray, np.ndarray]:
    """
    Return (stamp [ns], q_base (7,), v_base (6,)) of a `base_state` Odometry.

    The inverse of :func:`base_state_message`. Frames other than ``world`` / ``torso`` or
    non-finite values raise MessageError.
    """
    _frame('base_state', msg.header.frame_id, WORLD_FRAME)
    _frame('base_state child', msg.child_frame_id, TORSO_FRAME)
    pose, twist = msg.pose.pose, msg.twist.twist
    q_base = finite_vector('base_state pose', _xyz(pose.position) + _xyzw(pose.orientation), 7)
    v_base = finite_vector('base_state twist', _xyz(twist.linear) + _xyz(twist.angular), 6)
    return ns_from_time(msg.header.stamp), q_base, v_base


# -- imu ------------------------------------------------------------------------------------
def imu_message(stamp_ns: int, orientation: np.ndarray, angular_velocity: np.ndarray,
                specific_force: np.ndarray) -> Imu:
    """
    Return the `imu` Imu of stamp `stamp_ns` [ns], frame ``torso``.

    `orientation` (4,): the torso's quaternion (x, y, z, w) in the world; `angular_velocity`
    (3,) [rad/s] and `specific_force` (3,) [m/s^2] (``linear_acceleration``: acceleration
    less gravity) in torso axes.
    """
    msg = Imu()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = TORSO_FRAME
    _set_xyzw(msg.orientation, np.asarray(orientation, dtype=float))
    _set_xyz(msg.angular_velocity, np.asarray(angular_velocity, dtype=float))
    _set_xyz(msg.linear_acceleration, np.asarray(specific_force, dtype=float))
    return msg


def imu_arrays(msg: Imu) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """
    Return (stamp [ns], orientation (4,), angular velocity (3,), specific force (3,)).

    The inverse of :func:`imu_message`; a frame other than ``torso`` or non-finite values
    raise MessageError.
    """
    _frame('imu', msg.header.frame_id, TORSO_FRAME)
    return (ns_from_time(msg.header.stamp),
            finite_vector('imu orientation', _xyzw(msg.orientation), 4),
            finite_vector('imu angular_velocity', _xyz(msg.angular_velocity), 3),
            finite_vector('imu linear_acceleration', _xyz(msg.linear_acceleration), 3))


# -- foot wrenches --------------------------------------------------------------------------
def wrench_message(stamp_ns: int, wrench: np.ndarray, frame_id: str = WORLD_FRAME
                   ) -> WrenchStamped:
    """Return a WrenchStamped of `wrench` (6,) = force [N], torque [N m] in `frame_id`."""
    wrench = np.asarray(wrench, dtype=float)
    msg = WrenchStamped()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = frame_id
    _set_xyz(msg.wrench.force, wrench[:3])
    _set_xyz(msg.wrench.torque, wrench[3:6])
    return msg


def wrench_arrays(msg: WrenchStamped) -> tuple[int, np.ndarray]:
    """
    Return (stamp [ns], wrench (6,)) of a `<leg>_foot_wrench`: force, moment about the origin.

    The inverse of :func:`wrench_message`; a frame other than ``world`` or non-finite values
    raise MessageError.
    """
    _frame('foot wrench', msg.header.frame_id, WORLD_FRAME)
    wrench = finite_vector('foot wrench', _xyz(msg.wrench.force) + _xyz(msg.wrench.torque), 6)
    return ns_from_time(msg.header.stamp), wrench


# -- push -----------------------------------------------------------------------------------
def push_force(msg: WrenchStamped, limit: float) -> np.ndarray:
    """
    Return the force (3,) [N, world axes] of a `push` request, at the torso's centre of mass.

    Refused with MessageError: a frame other than ``world`` or empty, non-finite values, a
    force component beyond +-`limit` [N] (the ``push_force`` parameter's range) or a
    non-zero torque (a push is a force at the centre of mass).
    """
    if msg.header.frame_id not in PUSH_FRAMES:
        raise MessageError(f"push: expected frame '{WORLD_FRAME}' (or empty), got "
                           f"'{msg.header.frame_id}'")
    force = finite_vector('push force', _xyz(msg.wrench.force), 3)
    torque = finite_vector('push torque', _xyz(msg.wrench.torque), 3)
    if np.any(np.abs(force) > limit):
        raise MessageError(f'push force: each component must be within +-{limit:g} N, got '
                           f'{force.tolist()}')
    if np.any(torque != 0.0):
        raise MessageError('push: a push is a force at the centre of mass, its torque must '
                           f'be zero, got {torque.tolist()}')
    return force
