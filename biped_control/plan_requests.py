"""
The planner's requests turned into knot tables: `joint_goal`, `joint_trajectory` and holds.

Pure (numpy and message fields, no rclpy), so that every rule is tested without DDS. The
goals and trajectories start from the current reference: the current plan sampled (q, qd,
qdd) at "now", the newest stamp of the plant's states, so the new plan joins the old one
without a jump.

- A `joint_goal` (sensor_msgs/JointState: names and positions) is the quintic to the goal at
  rest after `move_duration`: the two knots [now: current], [now + duration: (goal, 0, 0)].
- A `joint_trajectory` (trajectory_msgs/JointTrajectory, the topic interface of ros2_control's
  JointTrajectoryController) names any subset of the joints in any order; its points give
  positions and, optionally, velocities and accelerations (omitted: zero, so the motion stops
  at that point, as :func:`biped_control.trajectory.via_points` does), reached at
  ``header.stamp + time_from_start``; a zero stamp means "start now". With a stamp in the
  future the current plan goes on until then (its knots are kept).
- A hold (a FollowJointTrajectory goal canceled or aborted, as JointTrajectoryController
  holds) is one knot at rest where the robot is: its measured positions, within the limits.

Joints a request does not name hold their reference at the request's start, at rest. A
request is refused, with one line saying why, when it is malformed, names an unknown joint
or twice the same one (:class:`JointNameError`), holds a value that is not finite, puts a
point in the past (:class:`PastStartError`) or out of order, or asks for a position (or a
motion between the points) outside the joint limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from biped_control.trajectory import (
    LIMIT_TOLERANCE, KnotTable, TrajectoryLimitError, check_limits)

_NS_PER_S = 1_000_000_000


class PlanRequestError(ValueError):
    """A goal or trajectory cannot be planned; the message says why in one line."""


class JointNameError(PlanRequestError):
    """The request names no joint, an unknown joint or the same joint twice."""


class PastStartError(PlanRequestError):
    """The trajectory's first point is due before now: its header stamp is too old."""


@dataclass(frozen=True)
class JointSpace:
    """The joints a request may name, in plan order, with their limits [rad]."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray

    def indices(self, names: Sequence[str]) -> list[int]:
        """Return the plan index of every name; refuse none, unknown or repeated names."""
        if not names:
            raise JointNameError('it names no joint')
        known = {name: i for i, name in enumerate(self.names)}
        seen: set[str] = set()
        for name in names:
            if name in seen:
                raise JointNameError(f"joint '{name}' is named twice")
            seen.add(name)
            if name not in known:
                raise JointNameError(
                    f"unknown joint '{name}' (known: {', '.join(self.names)})")
        return [known[name] for name in names]

    def check_position(self, i: int, value: float, what: str) -> None:
        """Refuse `value` [rad] for joint `i` if it is not finite or outside its limits."""
        name = self.names[i]
        if not math.isfinite(value):
            raise PlanRequestError(f'{name}: {what} {value} is not finite')
        low, high = float(self.lower[i]), float(self.upper[i])
        if value > high + LIMIT_TOLERANCE:
            raise PlanRequestError(f'{name}: {what} {value:.4f} rad ({_degrees(value)}) is '
                                   f'above the upper limit {high:.4f} rad ({_degrees(high)})')
        if value < low - LIMIT_TOLERANCE:
            raise PlanRequestError(f'{name}: {what} {value:.4f} rad ({_degrees(value)}) is '
                                   f'below the lower limit {low:.4f} rad ({_degrees(low)})')

    def check_motion(self, table: KnotTable) -> None:
        """Refuse a plan whose interpolated motion leaves the joint limits."""
        try:
            check_limits(table, self.lower, self.upper, joint_names=self.names)
        except TrajectoryLimitError as err:
            raise PlanRequestError(f'the planned motion leaves the joint limits: {err}') from err


def _degrees(value: float) -> str:
    return f'{math.degrees(value):.2f} deg'


def _seconds(stamp: Any) -> float:
    """Seconds of a builtin_interfaces Time or Duration (sec, nanosec)."""
    return (int(stamp.sec) * _NS_PER_S + int(stamp.nanosec)) / _NS_PER_S


def plan_goal(space: JointSpace, plan: KnotTable, now: float, names: Sequence[str],
              positions: Sequence[float], duration: float) -> tuple[KnotTable, str]:
    """
    Plan the move of a `joint_goal` from the current reference of `plan` at `now` [s].

    Returns the two-knot table [now: (q, qd, qdd)], [now + `duration`: (goal, 0, 0)] and a
    description of the goal for the log; raises :class:`PlanRequestError`.
    """
    names, positions = list(names), [float(p) for p in positions]
    if len(names) != len(positions):
        raise PlanRequestError(f'{len(names)} names but {len(positions)} positions')
    indices = space.indices(names)
    for i, value in zip(indices, positions):
        space.check_position(i, value, 'goal')
    q, qd, qdd = plan.sample(now)
    goal = q.copy()
    goal[indices] = positions
    rest = np.zeros_like(q)
    table = KnotTable([now, now + duration], np.stack([q, goal]), np.stack([qd, rest]),
                      np.stack([qdd, rest]))
    space.check_motion(table)
    moved = ', '.join(f'{name} {value:.4f} rad ({_degrees(value)})'
                      for name, value in zip(names, positions))
    return table, moved


def _point_vector(point: int, field: str, values: Sequence[float], size: int,
                  optional: bool) -> np.ndarray:
    """Return one point's `field` as (size,) floats (zeros if optional and empty)."""
    values = [float(v) for v in values]
    if optional and not values:
        return np.zeros(size)
    if len(values) != size:
        expected = f'{size} (one per joint name)' + (' or none' if optional else '')
        raise PlanRequestError(f'point {point}: {len(values)} {field}, expected {expected}')
    array = np.array(values)
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise PlanRequestError(f'point {point}: {field}[{bad[0]}] = {array[bad[0]]} is not '
                               'finite')
    return array


def plan_trajectory(space: JointSpace, plan: KnotTable, now: float,
                    trajectory: Any) -> tuple[KnotTable, str]:
    """
    Turn a trajectory_msgs/JointTrajectory into the knot table that replaces `plan`.

    The table starts with the current reference of `plan` at `now` [s] (and, for a start
    stamp in the future, keeps `plan` until then), followed by one knot per point at
    ``start + time_from_start``. Returns the table and a description for the log; raises
    :class:`PlanRequestError`.
    """
    names = list(trajectory.joint_names)
    indices = space.indices(names)
    points = list(trajectory.points)
    if not points:
        raise PlanRequestError('it has no points')
    stamp = _seconds(trajectory.header.stamp)
    start = stamp if stamp != 0.0 else now
    begin = max(now, start)

    # The current plan until the trajectory starts: its own knots are kept, so it goes on
    # exactly as before.
    inner = plan.t[(plan.t > now) & (plan.t < begin)]
    lead = np.concatenate([[now], inner, [begin] if begin > now else []])
    q_lead, qd_lead, qdd_lead = plan.sample(lead)
    hold = q_lead[-1]

    times, q, qd, qdd = [], [], [], []
    previous = 0.0
    for k, point in enumerate(points):
        offset = _seconds(point.time_from_start)
        if not offset > previous:
            raise PlanRequestError(
                f'point {k}: time_from_start {offset:g} s must be after '
                + (f"point {k - 1}'s {previous:g} s" if k else '0 s (the start)'))
        previous = offset
        when = start + offset
        if k == 0 and when <= now:
            raise PastStartError(f'point 0 is due at t = {when:.3f} s, not after now '
                                 f'(t = {now:.3f} s)')
        position = _point_vector(k, 'positions', point.positions, len(names), False)
        for i, value in zip(indices, position):
            space.check_position(i, value, f'point {k} position')
        row_q, row_qd, row_qdd = hold.copy(), np.zeros_like(hold), np.zeros_like(hold)
        row_q[indices] = position
        row_qd[indices] = _point_vector(k, 'velocities', point.velocities, len(names), True)
        row_qdd[indices] = _point_vector(k, 'accelerations', point.accelerations, len(names),
                                         True)
        times.append(when)
        q.append(row_q)
        qd.append(row_qd)
        qdd.append(row_qdd)
    table = KnotTable(np.concatenate([lead, times]), np.vstack([q_lead, q]),
                      np.vstack([qd_lead, qd]), np.vstack([qdd_lead, qdd]))
    space.check_motion(table)
    described = (f"{', '.join(names)}: {len(points)} point{'s' if len(points) > 1 else ''} "
                 f'from t = {begin:.3f} s to {times[-1]:.3f} s')
    return table, described


def plan_hold(space: JointSpace, now: float, positions: Sequence[float]) -> tuple[KnotTable, str]:
    """
    Plan a hold where the robot is: the one-knot table [now: (positions, 0, 0)].

    `positions` (n,) [rad] are the measured joint positions in plan order, moved into the
    joint limits where they lie outside (a joint pressed on its hard stop); a table of one
    knot holds it at all times. Returns the table and a description for the log.
    """
    q = np.clip(np.asarray(positions, dtype=float), space.lower, space.upper)
    for i, value in enumerate(q):
        space.check_position(i, float(value), 'hold position')
    rest = np.zeros((1, q.size))
    return KnotTable([now], q[None, :], rest, rest), f'holding at t = {now:.3f} s'
