"""
Denavit-Hartenberg kinematics of one leg in numpy, vectorised over configurations.

Conventions (DESIGN.md §1): standard DH, ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``
with ``theta_i = q_i + offset_i``. Torso frame: x forward, y left, z up. The right leg's DH
frame 0 sits at the torso middle with x0 forward, y0 up, z0 right.

The left leg is the mirror image of the right leg through the torso's x-z plane. With the
reflection ``S = diag(1, -1, 1, 1)``, its chain is ``S (B A_1 ... A_5) S``, and since
``S A(theta, d, a, alpha) S = A(-theta, d, a, -alpha)`` every mirrored factor is again a
standard DH matrix: the left leg is the same table with theta and alpha negated. Its DH
frame 0 (``S B S``) has x0 forward, y0 down, z0 left (a proper, right-handed frame), and the
same joint vector gives the mirror-image pose.

This module is the numpy formulation, used for batched workspace sampling, the fast IK and
as an independent check of the Pinocchio model built in :mod:`biped_control.model`.
"""

from __future__ import annotations

import numpy as np

from biped_control.config import LEGS, RobotDescription

#: Reflection through the torso's x-z plane (homogeneous).
MIRROR = np.diag([1.0, -1.0, 1.0, 1.0])

#: Torso <- right DH frame 0: columns x0 = forward, y0 = up, z0 = right.
_RIGHT_BASE = np.array([[1.0, 0.0, 0.0, 0.0],
                        [0.0, 0.0, -1.0, 0.0],
                        [0.0, 1.0, 0.0, 0.0],
                        [0.0, 0.0, 0.0, 1.0]])


def check_leg(leg: str) -> str:
    """Return `leg` if it names a leg, else raise ValueError."""
    if leg not in LEGS:
        raise ValueError(f"leg must be 'right' or 'left', got {leg!r}")
    return leg


def leg_sign(leg: str) -> float:
    """+1 for the right leg, -1 for the mirrored left leg (sign of theta and alpha)."""
    return 1.0 if check_leg(leg) == 'right' else -1.0


def base_transform(leg: str) -> np.ndarray:
    """4x4 pose of the leg's DH frame 0 in the torso frame."""
    return _RIGHT_BASE.copy() if check_leg(leg) == 'right' else MIRROR @ _RIGHT_BASE @ MIRROR


def dh_matrix(theta: np.ndarray, d: float, a: float, alpha: float) -> np.ndarray:
    """Return the DH transform Rz(theta) Tz(d) Tx(a) Rx(alpha); theta (...,) -> (..., 4, 4)."""
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    out = np.zeros(theta.shape + (4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -st * ca
    out[..., 0, 2] = st * sa
    out[..., 0, 3] = a * ct
    out[..., 1, 0] = st
    out[..., 1, 1] = ct * ca
    out[..., 1, 2] = -ct * sa
    out[..., 1, 3] = a * st
    out[..., 2, 1] = sa
    out[..., 2, 2] = ca
    out[..., 2, 3] = d
    out[..., 3, 3] = 1.0
    return out


class LegKinematics:
    """Forward kinematics and geometric Jacobian of one leg from its DH table."""

    def __init__(self, description: RobotDescription, leg: str) -> None:
        """Take the DH table of `description`, mirrored for the left leg."""
        self.leg = check_leg(leg)
        self.sign = leg_sign(leg)
        table = description.dh_table
        self.theta_offset = table[:, 0]
        self.d = table[:, 1]
        self.a = table[:, 2]
        self.alpha = self.sign * table[:, 3]
        self.base = base_transform(leg)

    def link_frames(self, q: np.ndarray, frame: str = 'dh') -> np.ndarray:
        """Poses of DH frames 0..5; q (..., 5) -> (..., 6, 4, 4), in frame 'dh' or 'torso'."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (5,):
            raise ValueError(f'expected 5 joint values per leg, got shape {q.shape}')
        if frame not in ('dh', 'torso'):
            raise ValueError(f"frame must be 'dh' or 'torso', got {frame!r}")
        frames = np.empty(q.shape[:-1] + (6, 4, 4))
        frames[..., 0, :, :] = np.eye(4) if frame == 'dh' else self.base
        for i in range(5):
            theta = self.sign * (q[..., i] + self.theta_offset[i])
            step = dh_matrix(theta, self.d[i], self.a[i], self.alpha[i])
            frames[..., i + 1, :, :] = frames[..., i, :, :] @ step
        return frames

    def toe_pose(self, q: np.ndarray, frame: str = 'dh') -> np.ndarray:
        """4x4 toe pose (DH frame 5); q (..., 5) -> (..., 4, 4)."""
        return self.link_frames(q, frame)[..., 5, :, :]

    def toe_position(self, q: np.ndarray, frame: str = 'dh') -> np.ndarray:
        """Toe position [m]; q (..., 5) -> (..., 3)."""
        return self.toe_pose(q, frame)[..., :3, 3]

    def jacobian(self, q: np.ndarray, frame: str = 'dh') -> np.ndarray:
        """
        Geometric Jacobian of the toe, (6, 5): rows [v; w], expressed in `frame`.

        Column i is [w_i x (p_toe - o_{i-1}); w_i] with the joint axis w_i = sign * z_{i-1}
        (the left leg's mirrored joints turn about -z).
        """
        frames = self.link_frames(q, frame)
        p_toe = frames[5, :3, 3]
        axes = self.sign * frames[:5, :3, 2]
        origins = frames[:5, :3, 3]
        jac = np.empty((6, 5))
        jac[:3] = np.cross(axes, p_toe - origins).T
        jac[3:] = axes.T
        return jac
