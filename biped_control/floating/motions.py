"""
Motions of the floating biped: task references for the whole-body controller over time.

A motion is a start posture (joint angles, both soles flat on the ground) and a function of
time giving the :class:`biped_control.floating.wholebody.TaskReference`: CoM, torso orientation and
height, contacts and swing-foot references, joint posture. Every CoM move is the paper's
point-to-point quintic (eqs. 11-15, :func:`biped_control.trajectory.quintic`) applied to the
body instead of the joints.

The leg has no ankle roll and its hip roll only opens outward (docs/floating_base.md), so at
q = 0 the CoM can only move forward. Two start postures are used, both with flat soles:

- ``BENT_KNEES`` (hip pitch 20, knee 40, ankle -20 deg): the CoM can move forward and up or
  down (squat); sideways it has about 1/12 of the forward gain;
- ``YAWED`` (hip yaw 90, knee 20, ankle -20 deg): the feet turn outward, the knee and ankle
  axes become roll axes and the CoM moves sideways with twice the gain it has forward (the
  sway); its height is stationary to first order, so it does not squat.

Pure computation (Pinocchio, numpy): no rclpy, no simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from biped_control.config import LEGS, RobotDescription
from biped_control.model import build_model
from biped_control.trajectory import Quintic, quintic
from biped_control.floating.wholebody import FootReference, TaskReference

#: Start postures [deg] of one leg (hip pitch, hip yaw, hip roll, knee, ankle), both legs alike.
BENT_KNEES = (25.0, 0.0, 0.0, 40.0, -15.0)
YAWED = (0.0, 90.0, 0.0, 10.0, -10.0)

SWAY_AMPLITUDE = 0.002      # m, CoM shift to each side
SWAY_MOVE = 1.0             # s, one quintic move of the sway
SQUAT_DEPTH = 0.004         # m, CoM drop of the squat
SQUAT_MOVE = 1.5            # s, down (and up again)
HOLD = 0.5                  # s, rest at the start, between moves and at the end

#: Motions by name, in the order a listing gives them.
MOTION_NAMES = ('stand', 'sway', 'squat')


class MotionError(ValueError):
    """A motion that does not exist or cannot be planned (one line)."""


@dataclass(frozen=True)
class StartState:
    """Pinocchio's floating state (q (17,), v = 0) with both soles flat on z = 0."""

    q: np.ndarray
    com: np.ndarray             # (3,) m
    soles: tuple[pin.SE3, ...]  # per leg in LEGS order, world
    torso_height: float         # m


def place_on_ground(description: RobotDescription, joints: np.ndarray) -> np.ndarray:
    """
    Return Pinocchio's floating q (17,) standing on the ground in the posture `joints`.

    The torso is upright above `joints` (10,) [rad], at x = y = 0 and at the height that
    puts the lower sole on z = 0.

    Raises MotionError unless both soles are level and at one height in that posture: a
    start state must stand on both feet without a jolt.
    """
    model = build_model(description)
    data = model.createData()
    q = pin.neutral(model)
    q[7:] = np.asarray(joints, dtype=float)
    pin.framesForwardKinematics(model, data, q)
    soles = [data.oMf[model.getFrameId(f'{leg}_sole')] for leg in LEGS]
    heights = [sole.translation[2] for sole in soles]
    if max(abs(sole.rotation[2, 2] - 1.0) for sole in soles) > 1e-12 or \
            abs(heights[0] - heights[1]) > 1e-12:
        raise MotionError(f'start posture {np.degrees(q[7:]).round(6).tolist()} deg: the soles '
                          'are not level')
    q[2] = -min(heights)
    return q


def start_state(description: RobotDescription, posture_deg: tuple[float, ...]) -> StartState:
    """
    Place the torso upright above `posture_deg` (5 per leg, both legs) so both soles touch z = 0.

    Raises MotionError unless both soles are level and at one height in that posture.
    """
    model = build_model(description)
    data = model.createData()
    q = place_on_ground(description,
                        np.radians(np.tile(np.asarray(posture_deg, dtype=float), 2)))
    pin.framesForwardKinematics(model, data, q)
    com = pin.centerOfMass(model, data, q).copy()
    soles = tuple(data.oMf[model.getFrameId(f'{leg}_sole')].copy() for leg in LEGS)
    return StartState(q=q, com=com, soles=soles, torso_height=float(q[2]))


@dataclass(frozen=True)
class Motion:
    """
    A named motion: its start state, duration and CoM moves, hence its task reference.

    `moves` are rest-to-rest quintics of the CoM's offset from the start CoM (3 columns),
    in start order; at time t the latest move begun is sampled (the first one before any):
    it holds its start before its start time and its goal after its end.
    """

    name: str
    start: StartState
    duration: float                                   # s
    moves: tuple[Quintic, ...]

    def com_offset(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the CoM offset from the start CoM, its velocity and acceleration at t [s]."""
        active = self.moves[0]
        for move in self.moves:
            if t >= move.start_time:
                active = move
        return active.sample(t)

    @cached_property
    def _still(self) -> tuple[tuple[FootReference, ...], np.ndarray, np.ndarray]:
        """The parts of every reference that do not move: (feet, torso rotation, posture)."""
        feet = tuple(FootReference(position=_frozen(sole.translation),
                                   rotation=_frozen(sole.rotation),
                                   velocity=_frozen(np.zeros(3)),
                                   acceleration=_frozen(np.zeros(3)))
                     for sole in self.start.soles)
        return feet, _frozen(np.eye(3)), _frozen(self.start.q[7:])

    def reference(self, t: float) -> TaskReference:
        """
        Task reference at time t [s] (the last one after the end).

        Its unmoving parts (soles, torso rotation, posture) are the same read-only arrays at
        every t: built once, not per control step.
        """
        offset, velocity, acceleration = self.com_offset(t)
        feet, torso_rotation, posture = self._still
        return TaskReference(
            com=self.start.com + offset, com_velocity=velocity, com_acceleration=acceleration,
            torso_rotation=torso_rotation, torso_height=self.start.torso_height + offset[2],
            contact=(True, True), feet=feet, posture=posture)


def _frozen(values: np.ndarray) -> np.ndarray:
    """Return a read-only copy of `values` (shared by references: nobody may write it)."""
    copied = np.array(values, dtype=float)
    copied.setflags(write=False)
    return copied


def _moves(moves: list[tuple[np.ndarray, float]], t0: float = HOLD) -> tuple[Quintic, ...]:
    """Chain CoM offsets (goal (3,) m, duration s) by quintics, holding HOLD between them."""
    segments = []
    start, t = np.zeros(3), t0
    for goal, duration in moves:
        segments.append(quintic(start, goal, duration, t))
        start, t = goal, t + duration + HOLD
    return tuple(segments)


def _end(moves: list[tuple[np.ndarray, float]]) -> float:
    return HOLD + sum(duration + HOLD for _, duration in moves)


def make_motion(name: str, description: RobotDescription) -> Motion:
    """Return the motion called `name` (one of MOTION_NAMES); MotionError names the valid ones."""
    if name not in MOTION_NAMES:
        raise MotionError(f"unknown motion {name!r}: valid motions are "
                          f"{', '.join(MOTION_NAMES)}")
    if name == 'stand':
        moves = [(np.zeros(3), 1.0)]
        posture = YAWED
    elif name == 'sway':
        side = np.array([0.0, SWAY_AMPLITUDE, 0.0])
        moves = [(side, SWAY_MOVE), (-side, 2.0 * SWAY_MOVE), (np.zeros(3), SWAY_MOVE)]
        posture = YAWED
    else:
        down = np.array([0.0, 0.0, -SQUAT_DEPTH])
        moves = [(down, SQUAT_MOVE), (np.zeros(3), SQUAT_MOVE)]
        posture = BENT_KNEES
    return Motion(name=name, start=start_state(description, posture), duration=_end(moves),
                  moves=_moves(moves))
