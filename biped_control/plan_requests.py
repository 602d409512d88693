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
point in the past (:class:`PastStartError`) or out of order, has more points than the
planner's `max_trajectory_points`, or asks for a position (or a motion between the points)
outside the joint limits or faster than the joints' speed and acceleration limits.
:func:`plan_goal` and :func:`plan_trajectory` return a plan that passed every check, or raise
:class:`PlanRequestError` with the reason: the one validation of the topics and of anything else
that takes a JointTrajectory.

The cost of a trajectory is linear in its points and in its duration: the points are
checked as arrays (a per-point Python loop only reads the message's fields), and the motion
is sampled once against every limit (:func:`biped_control.trajectory.check_limits`, every
millisecond and at every knot). :func:`serialized_point_count` reads the number of points
from a message's bytes, so that a node refuses too long a trajectory before decoding it.
"""

from __future__ import annotations

import math
import struct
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
    """
    The joints a request may name, in plan order, with their limits.

    `lower` and `upper` are the position limits [rad]; `velocity_limit` [rad/s] and
    `acceleration_limit` [rad/s^2], when given, bound every joint's |qd| and |qdd| along the
    planned motion (the description's ``joint_velocity_limit`` and
    ``joint_acceleration_limit``, which the controller also checks).
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: float | None = None
    acceleration_limit: float | None = None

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
        """
        Refuse a plan whose interpolated motion leaves the joint limits or is too fast.

        One pass samples the motion against every limit. A position outside the limits is
        reported before a speed or acceleration beyond its limit, wherever each happens, so
        the reason names what is wrong first: the place the motion goes to, then how fast.
        """
        try:
            check_limits(table, self.lower, self.upper, velocity_limit=self.velocity_limit,
                         acceleration_limit=self.acceleration_limit, joint_names=self.names)
        except TrajectoryLimitError as err:
            if err.quantity != 'position':
                self._check_positions(table)
            raise _motion_error(err) from err

    def _check_positions(self, table: KnotTable) -> None:
        """Refuse a plan whose interpolated motion leaves the position limits."""
        try:
            check_limits(table, self.lower, self.upper, joint_names=self.names)
        except TrajectoryLimitError as err:
            raise _motion_error(err) from err


def _motion_error(err: TrajectoryLimitError) -> PlanRequestError:
    """Return the refusal of a planned motion that violates a limit (`err` names it)."""
    if err.quantity == 'position':
        return PlanRequestError(f'the planned motion leaves the joint limits: {err}')
    return PlanRequestError(str(err))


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


def check_point_count(count: int, max_points: int | None) -> None:
    """Refuse a trajectory of `count` points: none, or more than `max_points` (None: any)."""
    if not count:
        raise PlanRequestError('it has no points')
    if max_points is not None and count > max_points:
        raise PlanRequestError(f'it has {count} points, more than max_trajectory_points '
                               f'({max_points})')


def _check_point(space: JointSpace, indices: list[int], k: int, point: Any, previous: float,
                 start: float, now: float) -> None:
    """
    Refuse point `k` of a trajectory, with its reason, if it is bad on its own.

    `previous` is the time_from_start of point k - 1 (0 for the first), `start` the
    trajectory's start and `now` the planner's time [s]. The order of the checks is the order
    of the reasons: time, positions, velocities, accelerations.
    """
    offset = _seconds(point.time_from_start)
    if not offset > previous:
        raise PlanRequestError(
            f'point {k}: time_from_start {offset:g} s must be after '
            + (f"point {k - 1}'s {previous:g} s" if k else '0 s (the start)'))
    when = start + offset
    if k == 0 and when <= now:
        raise PastStartError(f'point 0 is due at t = {when:.3f} s, not after now '
                             f'(t = {now:.3f} s)')
    position = _point_vector(k, 'positions', point.positions, len(indices), False)
    for i, value in zip(indices, position):
        space.check_position(i, value, f'point {k} position')
    _point_vector(k, 'velocities', point.velocities, len(indices), True)
    _point_vector(k, 'accelerations', point.accelerations, len(indices), True)


def _field_matrix(points: Sequence[Any], field: str, lengths: np.ndarray,
                  size: int) -> np.ndarray:
    """Return `field` of every point as (K, size) floats; rows of empty fields are zeros."""
    matrix = np.zeros((len(points), size))
    rows = np.flatnonzero(lengths)
    if rows.size:
        matrix[rows] = np.array([getattr(points[k], field) for k in rows], dtype=float)
    return matrix


def _point_arrays(space: JointSpace, indices: list[int], points: Sequence[Any], start: float,
                  now: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Return the points' times [s] and the named joints' q, qd, qdd, each (K, len(indices)).

    Every check of :func:`_check_point` on all points at once, as arrays; the first point
    that fails one is then checked on its own, which raises its reason, so the reason is the
    same as a point-by-point loop's.
    """
    size = len(indices)
    offsets = np.array([_seconds(point.time_from_start) for point in points])
    lengths = np.array([(len(p.positions), len(p.velocities), len(p.accelerations))
                        for p in points]).reshape(-1, 3)
    shaped = ((lengths[:, 0] == size) & np.isin(lengths[:, 1], (0, size))
              & np.isin(lengths[:, 2], (0, size)))
    usable = len(points) if shaped.all() else int(np.argmin(shaped))
    kept = points[:usable]
    q = _field_matrix(kept, 'positions', lengths[:usable, 0], size)
    qd = _field_matrix(kept, 'velocities', lengths[:usable, 1], size)
    qdd = _field_matrix(kept, 'accelerations', lengths[:usable, 2], size)
    previous = np.concatenate([[0.0], offsets[:-1]])
    good = offsets > previous
    good[0] &= start + offsets[0] > now
    low, high = space.lower[indices], space.upper[indices]
    good = (good[:usable] & np.isfinite(q).all(axis=1) & np.isfinite(qd).all(axis=1)
            & np.isfinite(qdd).all(axis=1) & (q <= high + LIMIT_TOLERANCE).all(axis=1)
            & (q >= low - LIMIT_TOLERANCE).all(axis=1))
    first = usable if good.all() else int(np.argmin(good))
    if first < len(points):
        _check_point(space, indices, first, points[first], previous[first], start, now)
        raise AssertionError(f'point {first} failed a check as an array but not on its own')
    return start + offsets, q, qd, qdd


def plan_trajectory(space: JointSpace, plan: KnotTable, now: float, trajectory: Any,
                    max_points: int | None = None) -> tuple[KnotTable, str]:
    """
    Turn a trajectory_msgs/JointTrajectory into the knot table that replaces `plan`.

    The table starts with the current reference of `plan` at `now` [s] (and, for a start
    stamp in the future, keeps `plan` until then), followed by one knot per point at
    ``start + time_from_start``. Returns the table and a description for the log; raises
    :class:`PlanRequestError`, also for more than `max_points` points.
    """
    names = list(trajectory.joint_names)
    indices = space.indices(names)
    points = list(trajectory.points)
    check_point_count(len(points), max_points)
    stamp = _seconds(trajectory.header.stamp)
    start = stamp if stamp != 0.0 else now
    begin = max(now, start)

    # The current plan until the trajectory starts: its own knots are kept, so it goes on
    # exactly as before.
    inner = plan.t[(plan.t > now) & (plan.t < begin)]
    lead = np.concatenate([[now], inner, [begin] if begin > now else []])
    q_lead, qd_lead, qdd_lead = plan.sample(lead)
    hold = q_lead[-1]

    times, q_named, qd_named, qdd_named = _point_arrays(space, indices, points, start, now)
    q = np.tile(hold, (len(points), 1))
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    q[:, indices], qd[:, indices], qdd[:, indices] = q_named, qd_named, qdd_named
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


def serialized_point_count(data: bytes | memoryview) -> int | None:
    """
    Read the number of points of a serialized trajectory_msgs/JointTrajectory, or None.

    CDR layout (4-byte encapsulation header, then 4-byte aligned fields): header (int32 sec,
    uint32 nanosec, string frame_id), joint_names (uint32 count, strings), points (uint32
    count, ...). A string is a uint32 length (with its NUL) and its bytes. None if the bytes
    end before the count.
    """
    if len(data) < 4:
        return None
    count = struct.Struct('>I' if data[1] == 0 else '<I')
    try:
        offset = 4 + 8                                       # the stamp
        offset = _skip_string(data, offset, count)           # frame_id
        names, = count.unpack_from(data, _align(offset))
        offset = _align(offset) + 4
        for _ in range(names):
            offset = _skip_string(data, offset, count)
        points, = count.unpack_from(data, _align(offset))
    except struct.error:
        return None
    return points


def _align(offset: int) -> int:
    """Round a CDR offset (counted from the byte after the encapsulation header) up to 4."""
    return 4 + (offset - 4 + 3) // 4 * 4


def _skip_string(data: bytes | memoryview, offset: int, count: struct.Struct) -> int:
    """Return the offset after the CDR string at `offset` (aligned first)."""
    offset = _align(offset)
    length, = count.unpack_from(data, offset)
    end = offset + 4 + length
    if end > len(data):
        raise struct.error('string past the end of the message')
    return end
