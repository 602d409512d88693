"""
The floating state's side messages as fixed CDR layouts: one definition, written and read.

`base_state` (nav_msgs/Odometry), `imu` (sensor_msgs/Imu) and each `<leg>_foot_wrench`
(geometry_msgs/WrenchStamped) keep their frame strings from state to state, so every number
sits at the same byte offset (:class:`~biped_control.ros.floating.fixed_layout.FixedLayout`).
The plant writes them in place (:class:`FloatingStateBytes`: a state's numbers into the
buffers, then the bytes it publishes), the whole-body controller reads `base_state` and the
wrenches in place with the same layouts; both are the bytes of
:mod:`biped_control.ros.floating.messages`' message objects of the same numbers.
"""

from __future__ import annotations

import numpy as np

from biped_control.ros.floating.fixed_layout import FixedLayout
from biped_control.ros.floating.messages import base_state_message, imu_message, wrench_message


def _xyz(prefix: str, *parts: str) -> tuple[str, ...]:
    return tuple(f'{prefix}{part}.{axis}' for part in parts for axis in 'xyz')


def _xyzw(path: str) -> tuple[str, ...]:
    return tuple(f'{path}.{axis}' for axis in 'xyzw')


def base_state_layout() -> FixedLayout:
    """Return `base_state`'s layout: blocks 'pose' (position, quaternion x y z w), 'twist'."""
    return FixedLayout(base_state_message(0, np.zeros(7), np.zeros(6)), {
        'pose': (*_xyz('pose.pose.', 'position'), *_xyzw('pose.pose.orientation')),
        'twist': _xyz('twist.twist.', 'linear', 'angular')})


def imu_layout() -> FixedLayout:
    """Return `imu`'s layout: blocks 'orientation', 'angular_velocity', 'linear_acceleration'."""
    return FixedLayout(imu_message(0, np.zeros(4), np.zeros(3), np.zeros(3)), {
        'orientation': _xyzw('orientation'),
        'angular_velocity': _xyz('', 'angular_velocity'),
        'linear_acceleration': _xyz('', 'linear_acceleration')})


def wrench_layout() -> FixedLayout:
    """Return a foot wrench's layout (frame ``world``): block 'wrench' (force, torque)."""
    return FixedLayout(wrench_message(0, np.zeros(6)),
                       {'wrench': _xyz('wrench.', 'force', 'torque')})


class FloatingStateBytes:
    """
    The plant's side messages of one state, written in place: `base_state`, `imu`, wrenches.

    :meth:`write` takes the state's numbers; :attr:`base_state`, :attr:`imu` and
    :attr:`wrenches` are then the CDR bytes to publish (for ``Publisher.publish``), the same
    bytes for the pipeline's topics and the viewers' copies.
    """

    def __init__(self, feet: int) -> None:
        """Make the layouts: one `base_state`, one `imu` and a wrench per foot."""
        self._base_state, self._imu = base_state_layout(), imu_layout()
        self._wrenches = [wrench_layout() for _ in range(feet)]
        self.base_state = self.imu = b''
        self.wrenches: list[bytes] = [b''] * feet

    def write(self, stamp_ns: int, q_base: np.ndarray, v_base: np.ndarray,
              imu: tuple[np.ndarray, np.ndarray, np.ndarray], wrenches: np.ndarray) -> None:
        """
        Write one state: stamp [ns], the torso's pose (7,) and twist (6,), the IMU, wrenches.

        As :func:`~biped_control.ros.floating.messages.base_state_message`,
        :func:`~biped_control.ros.floating.messages.imu_message` (orientation, angular
        velocity, specific force) and :func:`~biped_control.ros.floating.messages.wrench_message`
        of each row of `wrenches` (feet, 6).
        """
        base = self._base_state
        base.set_stamp_ns(stamp_ns)
        base.blocks['pose'][:] = q_base[:7]
        base.blocks['twist'][:] = v_base[:6]
        self.base_state = base.data
        imu_bytes = self._imu
        imu_bytes.set_stamp_ns(stamp_ns)
        orientation, angular_velocity, specific_force = imu
        imu_bytes.blocks['orientation'][:] = orientation
        imu_bytes.blocks['angular_velocity'][:] = angular_velocity
        imu_bytes.blocks['linear_acceleration'][:] = specific_force
        self.imu = imu_bytes.data
        for k, (layout, wrench) in enumerate(zip(self._wrenches, wrenches)):
            layout.set_stamp_ns(stamp_ns)
            layout.blocks['wrench'][:] = wrench
            self.wrenches[k] = layout.data
