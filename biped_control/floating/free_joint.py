"""
The floating base's state in MuJoCo's and in Pinocchio's free-joint conventions.

Both models of ``base: floating`` put the torso's free joint first and the ten hinges after
it, in joint order, but they write the free joint differently:

- MuJoCo: ``qpos[:7]`` = torso position in the world [m] and orientation quaternion
  (w, x, y, z); ``qvel[:6]`` = linear velocity of the torso frame's origin in *world* axes
  [m/s] and angular velocity in *torso* axes [rad/s].
- Pinocchio (free flyer): ``q[:7]`` = position and quaternion (x, y, z, w); ``v[:6]`` = the
  torso's twist in *torso* axes: linear velocity of its origin, then angular velocity.

So ``qvel[:3] = R v[:3]`` with R the torso's orientation, and everything else is the same
number. A ROS ``nav_msgs/Odometry`` twist is given in the child (torso) frame, as
Pinocchio's. Pure numpy: no MuJoCo, no Pinocchio.
"""

from __future__ import annotations

import numpy as np

#: Sizes of the free joint's position (position + quaternion) and velocity coordinates.
FREE_NQ, FREE_NV = 7, 6
#: Indices of q that reorder the quaternion in q[3:7]: MuJoCo's (w, x, y, z) to Pinocchio's
#: (x, y, z, w) and back (a fancy index: np.roll costs several times more per call).
_XYZW, _WXYZ = [4, 5, 6, 3], [6, 3, 4, 5]


def quaternion_to_rotation(wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of the quaternion (w, x, y, z), normalised first."""
    w, x, y, z = np.asarray(wxyz, dtype=float) / np.linalg.norm(wxyz)
    return np.array([[1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
                     [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
                     [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)]])


def _check(name: str, value: np.ndarray, size: int) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim != 1 or array.size < size:
        raise ValueError(f'{name}: expected a vector of at least {size} values, '
                         f'got shape {array.shape}')
    return array


def mujoco_to_pinocchio(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return Pinocchio's (q, v) of MuJoCo's (qpos, qvel) (copies; joints unchanged)."""
    q = _check('qpos', qpos, FREE_NQ).copy()
    v = _check('qvel', qvel, FREE_NV).copy()
    q[3:7] = q[_XYZW]                                            # (w, x, y, z) -> (x, y, z, w)
    v[:3] = quaternion_to_rotation(qpos[3:7]).T @ v[:3]          # world -> torso axes
    return q, v


def pinocchio_to_mujoco(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return MuJoCo's (qpos, qvel) of Pinocchio's (q, v) (copies; joints unchanged)."""
    qpos = _check('q', q, FREE_NQ).copy()
    qvel = _check('v', v, FREE_NV).copy()
    qpos[3:7] = qpos[_WXYZ]                                      # (x, y, z, w) -> (w, x, y, z)
    qvel[:3] = quaternion_to_rotation(qpos[3:7]) @ qvel[:3]      # torso -> world axes
    return qpos, qvel


def velocity_map(wxyz: np.ndarray, nv: int) -> np.ndarray:
    """
    Return T (nv, nv) with ``qvel = T v``: MuJoCo's velocity of Pinocchio's.

    ``T = diag(R, I)`` for the torso orientation R of the quaternion (w, x, y, z). A
    generalised force maps back with the transpose (``tau_pin = T^T tau_mj``, equal power).
    """
    t = np.eye(nv)
    t[:3, :3] = quaternion_to_rotation(wxyz)
    return t
