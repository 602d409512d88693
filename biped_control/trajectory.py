"""
Joint trajectories: the paper's quintics, via points and the plan's knot table.

Everything here is pure numpy (no rclpy), in SI units: times in seconds, joint positions in
radians, velocities in rad/s, accelerations in rad/s^2.

- :func:`quintic` is the paper's point-to-point fifth-order polynomial (Section IV,
  eqs. 11-15): zero velocity and acceleration at both ends.
- :func:`via_points` chains such quintics through waypoints, stopping at each.
- :class:`KnotTable` is the plan format of the ``joint_reference`` topic (DESIGN.md section 2):
  rows ``[t, q, qd, qdd]`` interpolated by quintic Hermite polynomials that match position,
  velocity and acceleration at both knots of every interval. It is exact for a point-to-point
  quintic (two knots) and converges as O(h^6) for any smooth motion sampled densely.
- :func:`check_limits` checks any :class:`Trajectory` against joint limits.

All trajectories share one sampler: a per-interval coefficient matrix precomputed at
construction, so sampling one scalar time is a bisection, six powers and one small
matrix-vector product, cheap enough for every step of a 1 kHz controller (bench/RESULTS.md
has the measured cost).
"""

from __future__ import annotations

import bisect
import math
from typing import NamedTuple, Protocol, runtime_checkable, Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    'KnotTable',
    'Quintic',
    'Trajectory',
    'TrajectoryLimitError',
    'check_limits',
    'quintic',
    'via_points',
]

#: Slack allowed by :func:`check_limits` (rad, rad/s or rad/s^2), so that a motion that starts
#: or ends exactly on a limit passes despite rounding.
LIMIT_TOLERANCE = 1e-9

_VECTOR_CHUNK = 8192  # samples evaluated per batch by the vectorised sampler
_CHECK_CHUNK = 65536  # samples per batch in check_limits

# Hermite basis in normalised time s = tau / h, s in [0, 1]. For the interval data
# (q0, v0*h, a0*h^2, q1, v1*h, a1*h^2) the coefficients b3, b4, b5 of s^3, s^4, s^5 are
# _HERMITE_HIGH @ (q0, v0 h, a0 h^2, q1, v1 h, a1 h^2); b0 = q0, b1 = v0 h, b2 = a0 h^2 / 2.
_HERMITE_HIGH = np.array([
    [-10.0, -6.0, -1.5, 10.0, -4.0, 0.5],
    [15.0, 8.0, 1.5, -15.0, 7.0, -1.0],
    [-6.0, -3.0, -0.5, 6.0, -3.0, 0.5],
])


class TrajectoryLimitError(ValueError):
    """
    A trajectory leaves its joint limits; the message names joint, time, value and limit.

    Attributes
    ----------
    joint : int
        Index of the offending joint (0-based, in the trajectory's joint order).
    joint_name : str or None
        Its name, when names were given to :func:`check_limits`.
    time : float
        Time of the first violating sample [s].
    quantity : str
        ``'position'``, ``'velocity'`` or ``'acceleration'``.
    value : float
        The offending value [rad, rad/s or rad/s^2].
    limit : float
        The violated limit, same unit (a magnitude for velocity and acceleration).

    """

    def __init__(self, message: str, *, joint: int, joint_name: str | None, time: float,
                 quantity: str, value: float, limit: float) -> None:
        super().__init__(message)
        self.joint = joint
        self.joint_name = joint_name
        self.time = time
        self.quantity = quantity
        self.value = value
        self.limit = limit


@runtime_checkable
class Trajectory(Protocol):
    """
    Anything that gives a joint reference (q, qd, qdd) at a time.

    ``start_time`` and ``end_time`` [s] bound the motion (it holds still outside them),
    ``n_joints`` is n, and ``sample(t)`` returns ``(q, qd, qdd)`` [rad, rad/s, rad/s^2], each
    of shape (n,) for a scalar t and ``t.shape + (n,)`` for an array t.
    """

    @property
    def start_time(self) -> float:
        """Time the motion starts [s]."""
        ...

    @property
    def end_time(self) -> float:
        """Time the motion ends [s]."""
        ...

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        ...

    def sample(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (q, qd, qdd) at time(s) t [s]."""
        ...


# --------------------------------------------------------------------------------------------
# Validation helpers


def _vector(name: str, value: ArrayLike) -> np.ndarray:
    """Return `value` as a finite float vector of shape (n,), n >= 1, or raise ValueError."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f'{name}: expected an array of numbers, got {value!r}') from error
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f'{name}: expected a 1-D array of shape (n,) with n >= 1, '
                         f'got shape {array.shape}')
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ValueError(f'{name}[{bad[0]}] is {array[bad[0]]}: values must be finite')
    return array


def _finite_time(name: str, value: float) -> float:
    """Return `value` as a finite float [s] or raise ValueError."""
    try:
        number = float(value)
    except (TypeError, ValueError) as error:
        raise ValueError(f'{name}: expected a number of seconds, got {value!r}') from error
    if not math.isfinite(number):
        raise ValueError(f'{name} must be finite, got {number}')
    return number


def _positive_duration(name: str, value: float) -> float:
    """Return `value` as a finite duration > 0 [s] or raise ValueError."""
    number = _finite_time(name, value)
    if number <= 0.0:
        raise ValueError(f'{name} must be > 0 s, got {number} s')
    return number


def _matrix(name: str, value: ArrayLike, rows: int | None = None,
            cols: int | None = None) -> np.ndarray:
    """Return `value` as a finite float matrix, checking its shape; raise ValueError."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f'{name}: expected an array of numbers, got {value!r}') from error
    expected = '({}, {})'.format('K' if rows is None else rows, 'n' if cols is None else cols)
    if (array.ndim != 2 or (rows is not None and array.shape[0] != rows)
            or (cols is not None and array.shape[1] != cols) or array.shape[1] == 0):
        raise ValueError(f'{name}: expected shape {expected}, got {array.shape}')
    bad = np.argwhere(~np.isfinite(array))
    if bad.size:
        i, j = bad[0]
        raise ValueError(f'{name}[{i}, {j}] is {array[i, j]}: values must be finite')
    return array


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


# --------------------------------------------------------------------------------------------
# The plan format


class KnotTable:
    """
    A plan: knots (t, q, qd, qdd) joined by quintic Hermite polynomials.

    This is the ``joint_reference`` plan format of DESIGN.md section 2. Between neighbouring
    knots the reference is the unique quintic that matches q, qd and qdd at both knots, so q,
    qd and qdd are continuous across knots; two knots reproduce a point-to-point quintic
    exactly and dense knots of a smooth motion converge as O(h^6) in the knot spacing h.
    Before the first knot's time the table holds the first knot's position with zero velocity
    and acceleration; after the last knot's time, the last knot's position likewise. A
    single-knot table holds that knot's position at all times.

    The table is immutable: its arrays are read-only and the per-interval coefficients are
    computed once here, so :meth:`sample` at a scalar time (the 1 kHz controller's call) costs
    a bisection and one (6,) x (6, 3n) product.

    Parameters
    ----------
    t : array_like, shape (K,)
        Knot times [s], strictly increasing, K >= 1.
    q, qd, qdd : array_like, shape (K, n)
        Positions [rad], velocities [rad/s] and accelerations [rad/s^2] at the knots.

    Raises
    ------
    ValueError
        If a shape is wrong, a value is not finite or the times do not strictly increase.

    """

    __slots__ = ('_t', '_q', '_qd', '_qdd', '_n', '_t_list', '_inv_h', '_inv_h_array',
                 '_blocks', '_block_list', '_hold_first', '_hold_last')

    def __init__(self, t: ArrayLike, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> None:
        times = _vector('t (knot times)', t)
        k = times.size
        q = _matrix('q', q, rows=k)
        n = q.shape[1]
        qd = _matrix('qd', qd, rows=k, cols=n)
        qdd = _matrix('qdd', qdd, rows=k, cols=n)
        steps = np.diff(times)
        bad = np.flatnonzero(steps <= 0.0)
        if bad.size:
            i = bad[0] + 1
            raise ValueError(f'knot times must be strictly increasing: t[{i}] = {times[i]} s '
                             f'is not after t[{i - 1}] = {times[i - 1]} s')
        self._t = _readonly(times)
        self._q = _readonly(q)
        self._qd = _readonly(qd)
        self._qdd = _readonly(qdd)
        self._n = n
        self._build_sampler(steps)

    def _build_sampler(self, steps: np.ndarray) -> None:
        """Precompute per-interval (6, 3n) blocks mapping (1, s, .., s^5) to [q, qd, qdd]."""
        n = self._n
        if steps.size == 0:  # one knot: a zero-length interval evaluated only at s = 0
            steps = np.ones(1)
            inv_h = np.zeros(1)
            blocks = np.zeros((1, 6, 3 * n))
            blocks[0, 0] = np.concatenate([self._q[0], self._qd[0], self._qdd[0]])
        else:
            h = steps[:, None]
            q0, q1 = self._q[:-1], self._q[1:]
            v0, v1 = self._qd[:-1] * h, self._qd[1:] * h
            a0, a1 = self._qdd[:-1] * h ** 2, self._qdd[1:] * h ** 2
            data = np.stack([q0, v0, a0, q1, v1, a1], axis=1)  # (I, 6, n)
            b = np.empty((steps.size, 6, n))  # coefficients of s^0..s^5
            b[:, 0], b[:, 1], b[:, 2] = q0, v0, 0.5 * a0
            b[:, 3:] = np.einsum('rc,icj->irj', _HERMITE_HIGH, data)
            inv_h = 1.0 / steps
            blocks = np.zeros((steps.size, 6, 3 * n))
            blocks[:, :, :n] = b
            power = np.arange(1.0, 6.0)[None, :, None]
            blocks[:, :5, n:2 * n] = power * b[:, 1:] * inv_h[:, None, None]
            blocks[:, :4, 2 * n:] = (power[:, :4] * (power[:, :4] + 1.0) * b[:, 2:]
                                     * (inv_h ** 2)[:, None, None])
        # Python lists for the scalar sampler (a list index is cheaper than an array's); the
        # blocks' views share the read-only array's memory and its read-only flag.
        self._t_list = self._t.tolist()
        self._inv_h = inv_h.tolist()
        self._inv_h_array = _readonly(inv_h)
        self._blocks = _readonly(blocks)
        self._block_list = list(blocks)
        zeros = np.zeros(2 * n)
        self._hold_first = _readonly(np.concatenate([self._q[0], zeros]))
        self._hold_last = _readonly(np.concatenate([self._q[-1], zeros]))

    # -- properties ---------------------------------------------------------------------------

    @property
    def t(self) -> np.ndarray:
        """Knot times, shape (K,) [s] (read-only)."""
        return self._t

    @property
    def q(self) -> np.ndarray:
        """Knot positions, shape (K, n) [rad] (read-only)."""
        return self._q

    @property
    def qd(self) -> np.ndarray:
        """Knot velocities, shape (K, n) [rad/s] (read-only)."""
        return self._qd

    @property
    def qdd(self) -> np.ndarray:
        """Knot accelerations, shape (K, n) [rad/s^2] (read-only)."""
        return self._qdd

    @property
    def n_knots(self) -> int:
        """Number of knots K."""
        return self._t.size

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return self._n

    @property
    def start_time(self) -> float:
        """Time of the first knot [s]."""
        return self._t_list[0]

    @property
    def end_time(self) -> float:
        """Time of the last knot [s]."""
        return self._t_list[-1]

    def __repr__(self) -> str:
        return (f'KnotTable(n_knots={self.n_knots}, n_joints={self._n}, '
                f't=[{self.start_time:g} .. {self.end_time:g}] s)')

    # -- sampling -----------------------------------------------------------------------------

    def sample(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Interpolate the reference at time(s) t.

        Parameters
        ----------
        t : float or array_like
            Time(s) [s]. NaN is rejected; +-inf hold the last or first knot.

        Returns
        -------
        q, qd, qdd : numpy.ndarray
            Position [rad], velocity [rad/s] and acceleration [rad/s^2]; each of shape (n,)
            for a scalar t, ``t.shape + (n,)`` for an array t.

        Raises
        ------
        ValueError
            If t is NaN.

        """
        if not isinstance(t, (float, int)):
            if np.ndim(t) != 0:
                return self._sample_array(t)
            t = float(t)  # numpy scalar or 0-d array
        n = self._n
        t_list = self._t_list
        if t < t_list[0]:
            out = self._hold_first.copy()
        elif t > t_list[-1]:
            out = self._hold_last.copy()
        elif t == t:  # not NaN
            i = bisect.bisect_right(t_list, t) - 1
            if i >= len(self._inv_h):
                i = len(self._inv_h) - 1
            s = (t - t_list[i]) * self._inv_h[i]
            s2 = s * s
            out = np.dot((1.0, s, s2, s2 * s, s2 * s2, s2 * s2 * s), self._block_list[i])
        else:
            raise ValueError('sample time t is NaN')
        return out[:n], out[n:2 * n], out[2 * n:]

    def _sample_array(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised :meth:`sample` for an array of times of any shape."""
        times = np.asarray(t, dtype=float)
        shape = times.shape
        flat = times.reshape(-1)
        if np.isnan(flat).any():
            raise ValueError(f'sample times contain NaN (first at flat index '
                             f'{int(np.flatnonzero(np.isnan(flat))[0])})')
        n = self._n
        out = np.empty((flat.size, 3 * n))
        t_first, t_last = self._t_list[0], self._t_list[-1]
        for begin in range(0, flat.size, _VECTOR_CHUNK):
            chunk = np.clip(flat[begin:begin + _VECTOR_CHUNK], t_first, t_last)
            index = np.searchsorted(self._t, chunk, side='right') - 1
            np.clip(index, 0, self._blocks.shape[0] - 1, out=index)
            s = (chunk - self._t[index]) * self._inv_h_array[index]
            s2 = s * s
            powers = np.stack([np.ones_like(s), s, s2, s2 * s, s2 * s2, s2 * s2 * s], axis=-1)
            out[begin:begin + chunk.size] = np.matmul(
                powers[:, None, :], self._blocks[index])[:, 0, :]
        out[flat < t_first] = self._hold_first
        out[flat > t_last] = self._hold_last
        out = out.reshape(shape + (3, n))
        return (np.ascontiguousarray(out[..., 0, :]), np.ascontiguousarray(out[..., 1, :]),
                np.ascontiguousarray(out[..., 2, :]))

    # -- the message layout -------------------------------------------------------------------

    def to_rows(self) -> np.ndarray:
        """
        Return the table as rows ``[t, q (n), qd (n), qdd (n)]``, shape (K, 1 + 3n).

        This is the layout of the ``joint_reference`` Float64MultiArray (dims ``knot`` and
        ``t_q_qd_qdd``), units s, rad, rad/s, rad/s^2.
        """
        return np.hstack([self._t[:, None], self._q, self._qd, self._qdd])

    @classmethod
    def from_rows(cls, rows: ArrayLike, n_joints: int) -> KnotTable:
        """
        Build a table from rows ``[t, q (n), qd (n), qdd (n)]``.

        Parameters
        ----------
        rows : array_like, shape (K, 1 + 3n) or (K * (1 + 3n),)
            The knot rows [s, rad, rad/s, rad/s^2]. A 1-D array is read as the row-major
            flattening (the ``data`` of a Float64MultiArray).
        n_joints : int
            Number of joints n.

        Raises
        ------
        ValueError
            Naming what is wrong: the shape or column count, a non-finite entry (row, column
            and its meaning), or knot times that do not strictly increase (with the index).

        """
        if isinstance(n_joints, bool) or int(n_joints) != n_joints or n_joints < 1:
            raise ValueError(f'n_joints must be a positive integer, got {n_joints!r}')
        n = int(n_joints)
        width = 1 + 3 * n
        try:
            array = np.array(rows, dtype=float)
        except (TypeError, ValueError) as error:
            raise ValueError(f'knot rows: expected an array of numbers, got {rows!r}') from error
        if array.ndim == 1:
            if array.size % width:
                raise ValueError(f'knot rows: flat data of length {array.size} is not a '
                                 f'multiple of {width} (t + 3 x {n} joints)')
            array = array.reshape(-1, width)
        if array.ndim != 2:
            raise ValueError(f'knot rows: expected a 2-D array of shape (K, {width}), '
                             f'got shape {array.shape}')
        if array.shape[1] != width:
            raise ValueError(f'knot rows: expected {width} columns (t + q, qd, qdd of {n} '
                             f'joints), got {array.shape[1]}')
        if array.shape[0] == 0:
            raise ValueError('knot rows: the table has no knots (need K >= 1)')
        bad = np.argwhere(~np.isfinite(array))
        if bad.size:
            i, j = (int(x) for x in bad[0])
            if j == 0:
                what = 't'
            else:
                quantity = ('q', 'qd', 'qdd')[(j - 1) // n]
                what = f'{quantity} of joint {(j - 1) % n}'
            raise ValueError(f'knot rows[{i}, {j}] ({what}) is {array[i, j]}: values must be '
                             'finite')
        return cls(array[:, 0], array[:, 1:1 + n], array[:, 1 + n:1 + 2 * n],
                   array[:, 1 + 2 * n:])

    @classmethod
    def from_trajectory(cls, trajectory: Trajectory, times: ArrayLike) -> KnotTable:
        """
        Sample any trajectory at `times` (K,) [s], strictly increasing, into knots.

        Dense knots of a smooth trajectory reproduce it with O(h^6) error in the spacing h.
        """
        times = _vector('times', times)
        q, qd, qdd = trajectory.sample(times)
        return cls(times, q, qd, qdd)


# --------------------------------------------------------------------------------------------
# Point-to-point quintic and via points


class Quintic:
    """
    Point-to-point quintic with zero velocity and acceleration at both ends.

    With Delta = goal - start and s = (t - t0) / T,
    q(t) = start + Delta (10 s^3 - 15 s^4 + 6 s^5) for t0 <= t <= t0 + T (the paper's
    Section IV, eqs. 11-15). Before t0 it holds `start`, after t0 + T it holds `goal`, both at
    zero velocity and acceleration. Peak speed 15 |Delta| / (8 T) at the midpoint; peak
    acceleration 10 |Delta| / (sqrt(3) T^2).

    Parameters
    ----------
    start, goal : array_like, shape (n,)
        Joint positions [rad] at t0 and t0 + duration.
    duration : float
        T [s], finite and > 0.
    t0 : float
        Start time [s].

    """

    __slots__ = ('_start', '_goal', '_duration', '_t0', '_coefficients', '_table')

    def __init__(self, start: ArrayLike, goal: ArrayLike, duration: float,
                 t0: float = 0.0) -> None:
        start = _vector('q_start', start)
        goal = _vector('q_goal', goal)
        if start.shape != goal.shape:
            raise ValueError(f'q_start and q_goal must have the same shape, got {start.shape} '
                             f'and {goal.shape}')
        self._duration = _positive_duration('duration', duration)
        self._t0 = _finite_time('t0', t0)
        self._start = _readonly(start)
        self._goal = _readonly(goal)
        delta = goal - start
        tt = self._duration
        coefficients = np.zeros((6, start.size))
        coefficients[0] = start
        coefficients[3] = 10.0 * delta / tt ** 3
        coefficients[4] = -15.0 * delta / tt ** 4
        coefficients[5] = 6.0 * delta / tt ** 5
        self._coefficients = _readonly(coefficients)
        zeros = np.zeros((2, start.size))
        self._table = KnotTable([self._t0, self._t0 + tt], np.stack([start, goal]), zeros,
                                zeros)

    @property
    def start(self) -> np.ndarray:
        """Start position, shape (n,) [rad] (read-only)."""
        return self._start

    @property
    def goal(self) -> np.ndarray:
        """Goal position, shape (n,) [rad] (read-only)."""
        return self._goal

    @property
    def duration(self) -> float:
        """Duration T [s]."""
        return self._duration

    @property
    def t0(self) -> float:
        """Start time [s]."""
        return self._t0

    @property
    def start_time(self) -> float:
        """Start time t0 [s]."""
        return self._t0

    @property
    def end_time(self) -> float:
        """End time t0 + T [s]."""
        return self._table.end_time

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return self._start.size

    @property
    def coefficients(self) -> np.ndarray:
        """
        Polynomial coefficients a0..a5, shape (6, n) (read-only).

        ``q(t) = sum_k a_k tau^k`` in local time tau = t - t0 [s]; a_k has unit rad/s^k.
        a1 = a2 = 0.
        """
        return self._coefficients

    def sample(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return (q, qd, qdd) [rad, rad/s, rad/s^2] at time(s) t [s].

        Each output has shape (n,) for a scalar t and ``t.shape + (n,)`` for an array t.
        """
        return self._table.sample(t)

    def to_knots(self) -> KnotTable:
        """Return the exact two-knot plan: (t0, start, 0, 0) and (t0 + T, goal, 0, 0)."""
        return self._table

    def __repr__(self) -> str:
        return (f'Quintic(n_joints={self.n_joints}, t0={self._t0:g} s, '
                f'duration={self._duration:g} s)')


def quintic(q_start: ArrayLike, q_goal: ArrayLike, duration: float,
            t0: float = 0.0) -> Quintic:
    """
    Plan a point-to-point quintic from `q_start` to `q_goal` (each (n,), rad).

    Zero velocity and acceleration at t0 and t0 + `duration` [s]; see :class:`Quintic`.

    Raises
    ------
    ValueError
        If the duration is not finite and > 0, the shapes differ or a value is not finite.

    """
    return Quintic(q_start, q_goal, duration, t0)


def via_points(waypoints: ArrayLike, durations: ArrayLike, t0: float = 0.0) -> KnotTable:
    """
    Chain point-to-point quintics through waypoints, stopping at each one.

    The motion reaches every waypoint with zero velocity and zero acceleration: each segment
    is the :func:`quintic` from one waypoint to the next. Waypoint i is reached at
    ``t0 + sum(durations[:i])``. The result is the knot table whose knots are the waypoints
    (qd = qdd = 0), which is exact and can be published as the plan directly.

    Parameters
    ----------
    waypoints : array_like, shape (k, n)
        Joint positions [rad], k >= 2.
    durations : array_like, shape (k - 1,)
        Segment durations [s], each finite and > 0.
    t0 : float
        Time of the first waypoint [s].

    Raises
    ------
    ValueError
        If a shape is wrong, a value is not finite or a duration is not > 0.

    """
    points = _matrix('waypoints', waypoints)
    if points.shape[0] < 2:
        raise ValueError(f'waypoints: need at least 2, got {points.shape[0]}')
    steps = _vector('durations', durations)
    if steps.size != points.shape[0] - 1:
        raise ValueError(f'durations: expected {points.shape[0] - 1} (one per segment between '
                         f'{points.shape[0]} waypoints), got {steps.size}')
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        raise ValueError(f'durations[{bad[0]}] must be > 0 s, got {steps[bad[0]]} s')
    start = _finite_time('t0', t0)
    times = start + np.concatenate([[0.0], np.cumsum(steps)])
    zeros = np.zeros_like(points)
    return KnotTable(times, points, zeros, zeros)


# --------------------------------------------------------------------------------------------
# Limits


def _magnitude_limit(name: str, value: float | ArrayLike | None,
                     n: int) -> np.ndarray | None:
    """Return a velocity or acceleration limit broadcast to (n,), or None."""
    if value is None:
        return None
    limit = np.array(value, dtype=float)
    if limit.ndim == 0:
        limit = np.full(n, float(limit))
    if limit.shape != (n,):
        raise ValueError(f'{name}: expected a scalar or shape ({n},), got {limit.shape}')
    bad = np.flatnonzero(~(limit > 0.0))  # also catches NaN
    if bad.size:
        raise ValueError(f'{name}[{bad[0]}] must be > 0, got {limit[bad[0]]}')
    return limit


def _check_times(trajectory: Trajectory, dt: float) -> np.ndarray:
    """Return the times check_limits samples: a grid of step dt, the ends and the knots."""
    start, end = float(trajectory.start_time), float(trajectory.end_time)
    steps = int(math.ceil((end - start) / dt))
    parts = [np.minimum(start + dt * np.arange(steps + 1), end), [start, end]]
    if isinstance(trajectory, Quintic):
        parts.append(trajectory.to_knots().t)
    elif isinstance(trajectory, KnotTable):
        parts.append(trajectory.t)
    return np.unique(np.concatenate(parts))


def _position_limits(lower: ArrayLike, upper: ArrayLike,
                     n: int) -> tuple[np.ndarray, np.ndarray]:
    """Return the position limits as arrays (n,); refuse a wrong shape, NaN or lower > upper."""
    low = np.array(lower, dtype=float)
    high = np.array(upper, dtype=float)
    for name, limit in (('lower', low), ('upper', high)):
        if limit.shape != (n,):
            raise ValueError(f'{name}: expected shape ({n},), got {limit.shape}')
        if np.isnan(limit).any():
            raise ValueError(f'{name}[{np.flatnonzero(np.isnan(limit))[0]}] is NaN')
    crossed = np.flatnonzero(low > high)
    if crossed.size:
        i = crossed[0]
        raise ValueError(f'lower[{i}] = {low[i]} is above upper[{i}] = {high[i]}')
    return low, high


def _joint_names(joint_names: Sequence[str] | None, n: int) -> list[str] | None:
    """Return the n joint names as strings, or None when none were given."""
    if joint_names is None:
        return None
    names = [str(name) for name in joint_names]
    if len(names) != n:
        raise ValueError(f'joint_names: expected {n} names, got {len(names)}')
    return names


class _LimitTest(NamedTuple):
    """One limit test of a batch of samples: which of them violate which limit."""

    quantity: str           # 'position', 'velocity' or 'acceleration'
    values: np.ndarray      # (samples, n) the sampled quantity
    mask: np.ndarray        # (samples, n) True where it violates the limit
    limits: np.ndarray      # (n,) the limit per joint
    words: str              # how the message says it is violated
    unit: str               # 'rad', 'rad/s' or 'rad/s^2'


def _limit_tests(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, low: np.ndarray,
                 high: np.ndarray, v_max: np.ndarray | None,
                 a_max: np.ndarray | None) -> list[_LimitTest]:
    """Return the tests of a batch of samples, in the order that breaks ties between them."""
    tol = LIMIT_TOLERANCE
    tests = [_LimitTest('position', q, q > high + tol, high, 'above upper limit', 'rad'),
             _LimitTest('position', q, q < low - tol, low, 'below lower limit', 'rad')]
    if v_max is not None:
        tests.append(_LimitTest('velocity', qd, np.abs(qd) > v_max + tol, v_max,
                                'exceeds limit', 'rad/s'))
    if a_max is not None:
        tests.append(_LimitTest('acceleration', qdd, np.abs(qdd) > a_max + tol, a_max,
                                'exceeds limit', 'rad/s^2'))
    return tests


def _first_violation(tests: Sequence[_LimitTest]) -> tuple[int, int, int] | None:
    """Return (sample row, test index, joint) of the earliest violation, or None."""
    first = None
    for order, test in enumerate(tests):
        rows = np.flatnonzero(test.mask.any(axis=1))
        if rows.size:
            row = int(rows[0])
            candidate = (row, order, int(np.flatnonzero(test.mask[row])[0]))
            first = candidate if first is None else min(first, candidate)
    return first


def _limit_error(test: _LimitTest, row: int, joint: int, time: float,
                 joint_names: list[str] | None) -> TrajectoryLimitError:
    """Return the error of `joint` violating `test` at sample `row`, at `time` [s]."""
    value, limit = float(test.values[row, joint]), float(test.limits[joint])
    if test.quantity == 'position':
        excess, scope = abs(value - limit), ''
    else:
        excess, scope = abs(value) - limit, ' in magnitude'
    name = joint_names[joint] if joint_names is not None else f'joint[{joint}]'
    unit = test.unit
    message = (f'{name} at t={time:.3f} s: {test.quantity} {value:.4f} {unit} {test.words} '
               f'{limit:.4f} {unit}{scope} (by {excess:.3g} {unit})')
    return TrajectoryLimitError(
        message, joint=joint, joint_name=None if joint_names is None else name,
        time=time, quantity=test.quantity, value=value, limit=limit)


def check_limits(trajectory: Trajectory, lower: ArrayLike, upper: ArrayLike, *,
                 velocity_limit: float | ArrayLike | None = None,
                 acceleration_limit: float | ArrayLike | None = None,
                 joint_names: Sequence[str] | None = None, dt: float = 1e-3) -> None:
    """
    Check that a trajectory stays within joint limits; raise at the first violation.

    The trajectory is sampled every `dt` from its start to its end time, at both ends and
    at its knots (for a :class:`KnotTable` or :class:`Quintic`). Each quantity may exceed its
    limit by at most ``LIMIT_TOLERANCE`` (1e-9), so a sweep that starts and ends exactly on a
    limit passes.

    Parameters
    ----------
    trajectory : Trajectory
        Any trajectory with n joints (e.g. :class:`Quintic`, :class:`KnotTable`).
    lower, upper : array_like, shape (n,)
        Position limits [rad], lower <= upper.
    velocity_limit : float or array_like of shape (n,), optional
        Bound on |qd| [rad/s], > 0.
    acceleration_limit : float or array_like of shape (n,), optional
        Bound on |qdd| [rad/s^2], > 0.
    joint_names : sequence of str, optional
        n names for the messages; joints are called ``joint[i]`` (0-based) otherwise.
    dt : float
        Sampling step [s], > 0.

    Raises
    ------
    TrajectoryLimitError
        At the earliest violating sample, naming the joint, the time, the value and the
        limit, e.g. ``right_knee at t=2.500 s: position 2.2000 rad above upper limit
        2.0944 rad (by 0.106 rad)``.
    ValueError
        If the arguments are inconsistent.

    """
    n = int(trajectory.n_joints)
    low, high = _position_limits(lower, upper, n)
    v_max = _magnitude_limit('velocity_limit', velocity_limit, n)
    a_max = _magnitude_limit('acceleration_limit', acceleration_limit, n)
    names = _joint_names(joint_names, n)
    times = _check_times(trajectory, _positive_duration('dt', dt))
    for begin in range(0, times.size, _CHECK_CHUNK):
        chunk = times[begin:begin + _CHECK_CHUNK]
        q, qd, qdd = trajectory.sample(chunk)
        tests = _limit_tests(q, qd, qdd, low, high, v_max, a_max)
        first = _first_violation(tests)
        if first is not None:
            row, order, joint = first
            raise _limit_error(tests[order], row, joint, float(chunk[row]), names)
