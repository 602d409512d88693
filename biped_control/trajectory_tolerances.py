"""
FollowJointTrajectory's tolerances and outcomes, decided as JointTrajectoryController does.

Pure (numpy and message fields, no rclpy): the action server
(:mod:`biped_control.ros.trajectory_action`) hands it a goal's fields and batches of the
plant's states, and everything it decides is tested without DDS.

Tolerances (control_msgs/JointTolerance, per joint: position [rad], velocity [rad/s],
acceleration [rad/s^2]) follow JointTolerance's rules as the controller applies them: a value
> 0 is the tolerance, 0 leaves the server's default, -1 erases it (not checked), and a
tolerance of 0 is not checked. The defaults are the controller's: no path tolerance, and as
goal tolerances no position and `stopped_velocity_tolerance` on every joint's velocity. A
goal_time_tolerance of 0 likewise takes the server's default (its `goal_time_tolerance`; 0:
no limit), -1 erases it. Where the controller logs a bad tolerance and falls back on its
defaults, the goal is refused here, so that its sender learns why: INVALID_JOINTS for a
tolerance naming a joint the robot does not have, INVALID_GOAL for any other negative or a
non-finite value.

The outcome is decided state by state in stamp order, on the error desired - actual:

- before the trajectory's end (t < end): a path tolerance exceeded by any joint aborts the
  goal with PATH_TOLERANCE_VIOLATED;
- from its end on: every joint within its goal tolerances succeeds (SUCCESSFUL); otherwise,
  once ``t - end`` exceeds a goal_time_tolerance > 0, the goal aborts with
  GOAL_TOLERANCE_VIOLATED; with no limit it waits (as the controller does).

A quantity not measured (NaN: the acceleration of a state without its predecessor) is not
checked. A refused request gets the code of its kind (:func:`refusal_code`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np
from control_msgs.action import FollowJointTrajectory

from biped_control.plan_requests import JointNameError, PastStartError
from biped_control.trajectory import KnotTable

#: The result codes of control_msgs/action/FollowJointTrajectory.
Result = FollowJointTrajectory.Result
#: The checked quantities, in the row order of every (3, ...) array here, and their units.
QUANTITIES = ('position', 'velocity', 'acceleration')
UNITS = ('rad', 'rad/s', 'rad/s^2')
#: JointTolerance's "erase" value, matched to float precision as the controller does.
ERASE = -1.0
_ERASE_MATCH = float(np.finfo(np.float32).eps)
_NS_PER_S = 1_000_000_000


class ToleranceError(ValueError):
    """A goal's tolerance cannot be applied; `code` is the result code that refuses it."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class Tolerances:
    """
    The tolerances of one goal.

    `path` and `goal` are (3, n): rows position [rad], velocity [rad/s], acceleration
    [rad/s^2] per joint, 0 where not checked; `goal_time` [s] is how long after the
    trajectory's end the goal tolerances may take to hold (0: no limit).
    """

    path: np.ndarray
    goal: np.ndarray
    goal_time: float


def default_tolerances(n: int, stopped_velocity: float, goal_time: float) -> Tolerances:
    """Return the server's defaults for `n` joints: a stopped velocity at the goal, no more."""
    goal = np.zeros((len(QUANTITIES), n))
    goal[1] = stopped_velocity
    return Tolerances(np.zeros((len(QUANTITIES), n)), goal, goal_time)


def resolve(default: float, value: float, what: str) -> float:
    """Return the tolerance `value` asks for over `default`: >0 it, 0 the default, -1 none."""
    value = float(value)
    if not math.isfinite(value):
        raise ToleranceError(f'{what} {value} is not finite', Result.INVALID_GOAL)
    if value > 0.0:
        return value
    if abs(value - ERASE) < _ERASE_MATCH:
        return 0.0
    if value < 0.0:
        raise ToleranceError(f'{what} {value:g} is negative (only -1, "erase", may be)',
                             Result.INVALID_GOAL)
    return default


def _seconds(duration: Any) -> float:
    """Seconds of a builtin_interfaces Duration (sec, nanosec)."""
    return (int(duration.sec) * _NS_PER_S + int(duration.nanosec)) / _NS_PER_S


def _apply(names: Sequence[str], defaults: np.ndarray, entries: Iterable[Any],
           kind: str) -> np.ndarray:
    """Return `defaults` (3, n) with the JointTolerance `entries` applied; raise if bad."""
    index = {name: i for i, name in enumerate(names)}
    out = defaults.copy()
    for entry in entries:
        if entry.name not in index:
            raise ToleranceError(f"{kind}_tolerance names unknown joint '{entry.name}' "
                                 f"(known: {', '.join(names)})", Result.INVALID_JOINTS)
        j = index[entry.name]
        for row, quantity in enumerate(QUANTITIES):
            out[row, j] = resolve(defaults[row, j], getattr(entry, quantity),
                                  f'{kind}_tolerance {entry.name} {quantity}')
    return out


def goal_tolerances(names: Sequence[str], defaults: Tolerances, goal: Any) -> Tolerances:
    """
    Return the tolerances of a FollowJointTrajectory `goal` over the server's `defaults`.

    `names` are the robot's joints in plan order. Raises :class:`ToleranceError` (with the
    result code) for a tolerance the rules above refuse, and for a multi-DOF part of the goal:
    this robot's joints are all single-DOF (the controller ignores that part; here it is not
    silently dropped).
    """
    multi_dof = goal.multi_dof_trajectory
    if (multi_dof.joint_names or multi_dof.points or goal.component_path_tolerance
            or goal.component_goal_tolerance):
        raise ToleranceError('it has a multi-DOF trajectory or component tolerances, and '
                             'this robot has only single-DOF joints', Result.INVALID_GOAL)
    goal_time = resolve(defaults.goal_time, _seconds(goal.goal_time_tolerance),
                        'goal_time_tolerance [s]')
    return Tolerances(_apply(names, defaults.path, goal.path_tolerance, 'path'),
                      _apply(names, defaults.goal, goal.goal_tolerance, 'goal'), goal_time)


def refusal_code(error: Exception) -> int:
    """Return the result code that refuses a goal for `error` (a planning or tolerance error)."""
    if isinstance(error, ToleranceError):
        return error.code
    if isinstance(error, JointNameError):
        return Result.INVALID_JOINTS
    if isinstance(error, PastStartError):
        return Result.OLD_HEADER_TIMESTAMP
    return Result.INVALID_GOAL


def backward_accelerations(t: np.ndarray, qd: np.ndarray, previous: tuple[float, np.ndarray]
                           | None, max_gap: float) -> np.ndarray:
    """
    Return each state's acceleration (k, n) [rad/s^2] from its predecessor's velocity.

    `t` (k,) [s] and `qd` (k, n) [rad/s] are consecutive states in stamp order, `previous`
    the (t, qd) of the state before the first (None: unknown). The backward difference
    (qd_i - qd_{i-1}) / (t_i - t_{i-1}) is the acceleration the plant integrated over its
    last step; a state whose predecessor is unknown, not earlier, or more than `max_gap` [s]
    earlier gets NaN (not measured).
    """
    if previous is None:
        t_before, qd_before = np.array([np.nan]), np.full((1, qd.shape[1]), np.nan)
    else:
        t_before, qd_before = np.array([previous[0]]), np.asarray(previous[1])[None, :]
    t_all = np.concatenate([t_before, t])
    qd_all = np.vstack([qd_before, qd])
    dt = np.diff(t_all)
    valid = (dt > 0.0) & (dt <= max_gap)
    with np.errstate(invalid='ignore', divide='ignore'):
        qdd = np.diff(qd_all, axis=0) / dt[:, None]
    qdd[~valid] = np.nan
    return qdd


@dataclass(frozen=True)
class Tracking:
    """
    A batch of states against the plan at their stamps.

    `t` (k,) [s]; `actual` and `desired` (3, k, n): position [rad], velocity [rad/s] and
    acceleration [rad/s^2] of every joint, NaN where not measured.
    """

    t: np.ndarray
    actual: np.ndarray
    desired: np.ndarray

    @property
    def error(self) -> np.ndarray:
        """Return desired - actual (3, k, n), the error of JointTrajectoryController's feedback."""
        return self.desired - self.actual


def track(plan: KnotTable, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
          qdd: np.ndarray) -> Tracking:
    """Return the states (t (k,) [s]; q, qd, qdd (k, n)) against `plan` sampled at `t`."""
    desired = np.stack(plan.sample(np.asarray(t, dtype=float)))
    return Tracking(np.asarray(t, dtype=float), np.stack([q, qd, qdd]), desired)


@dataclass(frozen=True)
class Outcome:
    """How a goal ended: its result `code` and `message`, at state `index` of the batch."""

    code: int
    message: str
    index: int


def _exceeded(error: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Return where |error| (3, k, n) exceeds a checked limit (3, n) (NaN: never)."""
    with np.errstate(invalid='ignore'):
        return (limits > 0.0)[:, None, :] & (np.abs(error) > limits[:, None, :])


def _violation(error: np.ndarray, limits: np.ndarray, exceeded: np.ndarray,
               names: Sequence[str], kind: str) -> str:
    """Describe the first exceeded tolerance of one state: error (3, n), exceeded (3, n)."""
    row, joint = (int(i) for i in np.argwhere(exceeded)[0])
    unit = UNITS[row]
    return (f'{names[joint]} {QUANTITIES[row]} error {error[row, joint]:+.3g} {unit} exceeds '
            f'the {kind} tolerance {limits[row, joint]:g} {unit}')


def judge(tracking: Tracking, end: float, tolerances: Tolerances,
          names: Sequence[str]) -> Outcome | None:
    """
    Return the outcome the first decisive state of `tracking` gives, or None: not yet.

    `end` [s] is the time of the trajectory's last point; the rules are the module's.
    """
    t, error = tracking.t, tracking.error
    before = t < end
    path = _exceeded(error, tolerances.path)
    goal = _exceeded(error, tolerances.goal)
    path_violated = before & path.any(axis=(0, 2))
    reached = ~before & ~goal.any(axis=(0, 2))
    late = ~before & ~reached & (tolerances.goal_time > 0.0) & (t - end > tolerances.goal_time)
    decisive = np.flatnonzero(path_violated | reached | late)
    if decisive.size == 0:
        return None
    k = int(decisive[0])
    at = f' at t = {t[k]:.3f} s'
    if path_violated[k]:
        detail = _violation(error[:, k], tolerances.path, path[:, k], names, 'path')
        return Outcome(Result.PATH_TOLERANCE_VIOLATED,
                       f'Aborted due to path tolerance violation: {detail}{at}', k)
    if reached[k]:
        return Outcome(Result.SUCCESSFUL, f'Goal successfully reached!{at}', k)
    detail = _violation(error[:, k], tolerances.goal, goal[:, k], names, 'goal')
    return Outcome(Result.GOAL_TOLERANCE_VIOLATED,
                   f'Aborted due to goal_time_tolerance exceeding: {t[k] - end:.3f} s after '
                   f'the end (goal_time_tolerance {tolerances.goal_time:g} s), {detail}{at}', k)
