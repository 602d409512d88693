"""
Cartesian toe trajectories turned into joint plans through IK (the paper's section IV).

"When the torso of lower body has given an input in Cartesian trajectory to move the body
from one point to another point, the joint trajectory converts the Cartesian space values in
the joint values form." Here the toe follows a straight line with quintic timing (zero
velocity and acceleration at both ends); IK at dense knots, each seeded with the previous
solution so the joint path is continuous, gives the joint positions, and central
differences over the knots give the velocities and accelerations of the knot table.
"""

from __future__ import annotations

import numpy as np

from biped_control.robot import Robot
from biped_control.trajectory import KnotTable


class CartesianPlanError(ValueError):
    """A point of the Cartesian path has no IK solution within the joint limits."""


def _quintic_blend(s: np.ndarray) -> np.ndarray:
    """Rest-to-rest quintic time scaling 10 s^3 - 15 s^4 + 6 s^5 of s in [0, 1]."""
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s ** 2)


def cartesian_line(robot: Robot, leg: str, q_start: np.ndarray, goal: np.ndarray,
                   duration: float, *, frame: str = 'torso', t0: float = 0.0,
                   knot_spacing: float = 0.01) -> KnotTable:
    """
    Joint plan (10 joints) moving `leg`'s toe on a straight line to `goal` [m].

    The line starts at the toe position of `q_start` (10,) and ends at `goal` (3,) in
    `frame`; the other leg holds its joints of `q_start`. Knots every `knot_spacing`
    seconds. Raises CartesianPlanError naming the time and point where IK fails.
    """
    q_start = np.asarray(q_start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if q_start.shape != (10,) or goal.shape != (3,):
        raise ValueError(f'q_start must be (10,) and goal (3,), got {q_start.shape}, '
                         f'{goal.shape}')
    if not duration > 0.0 or not knot_spacing > 0.0:
        raise ValueError('duration and knot_spacing must be > 0')
    legs = robot.leg_slice(leg)
    p_start = robot.fk(q_start[legs], leg, frame)[:3, 3]
    count = max(int(np.ceil(duration / knot_spacing)), 2) + 1
    times = np.linspace(0.0, duration, count)
    points = p_start + np.outer(_quintic_blend(times / duration), goal - p_start)
    q = np.tile(q_start, (count, 1))
    seed = q_start[legs]
    for k in range(1, count):
        result = robot.ik(points[k], leg, frame, seed=seed)
        if not result.success:
            raise CartesianPlanError(
                f't={t0 + times[k]:.3f} s: toe point {np.round(points[k], 5).tolist()} m is '
                f'not reachable ({result.message})')
        q[k, legs] = seed = result.q
    qd = np.gradient(q, times, axis=0, edge_order=2)
    qdd = np.gradient(qd, times, axis=0, edge_order=2)
    # The toe starts and ends at rest, and so do the joints.
    qd[[0, -1]] = 0.0
    qdd[[0, -1]] = 0.0
    return KnotTable(t0 + times, q, qd, qdd)
