"""
The frames of a recorded run to replay: sim times at a frame rate, the states shown, phases.

The video (:mod:`biped_sim.render`) and the browser animation
(:mod:`biped_control.report.motion_html`) replay the recorded `joint_states` at the run's real
pace: frame k shows sim time ``t_0 + k / fps`` and the newest recorded state whose stamp is not
after it (what a viewer of the live topic would have seen then). Each frame carries the phase
of the plan at its time, read off the recorded plan's knot table: ``sweep`` (the paper's
sweep, lower to upper joint limits), ``move`` (any other motion between two knots) or
``hold`` (before the first knot, between equal knots, after the last).

:func:`body_poses` places the ten link bodies in the torso frame from the same
:func:`biped_control.structure.biped_structure` as the MJCF and the Pinocchio model, so the
browser shows the links where MuJoCo has them; :func:`workspace_view` is the fixed camera both
use, from above the hips, and :func:`floor_height` the floor both draw under the legs. Pure
numpy: no rclpy, no MuJoCo.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from biped_control.config import LEGS, N_LEG_JOINTS, RobotDescription
from biped_control.kinematics import LegKinematics, dh_matrix
from biped_control.structure import biped_structure, torso_half_size
from biped_control.workspace import sample_workspace

#: Frames per second of the replay (video and browser animation) unless a caller says.
DEFAULT_FPS = 30.0
SWEEP, MOVE, HOLD = 'sweep', 'move', 'hold'
_FOVY = 35.0                     # deg, vertical field of view of the camera
_AZIMUTH = 130.0                 # deg: from the front right, both legs in view
#: deg, MuJoCo's sign (negative: looking down): from above the hips, the floor in view under
#: the legs; from below, the legs read as an arm hanging from a ceiling.
_ELEVATION = -22.0
_FRAME_MARGIN = 0.85             # camera distance / the distance whose view holds the sphere
#                                  around the workspace box (its corners are empty)
_WORKSPACE_SAMPLES = 20_000      # joint samples per leg for the framed box
#: Camera distance of the floating robot's view / that of the view framing its start pose:
#: room for the torso to lean and move before it leaves the picture.
_FLOATING_ROOM = 1.5
_FLOATING_ELEVATION = -20.0      # deg: from above, the ground under the soles in view


@dataclass(frozen=True)
class MotionFrames:
    """The frames of a replay: times (F,) [s], states shown (F, n) [rad] and their phases."""

    fps: float
    t: np.ndarray              # (F,) s, sim time of each frame
    state_index: np.ndarray    # (F,) index of the recorded state each frame shows
    q: np.ndarray              # (F, n) rad, that state's joint positions
    phase: tuple[str, ...]     # (F,) the plan's phase at each frame's time

    def __len__(self) -> int:
        """Return the number of frames."""
        return len(self.t)


@dataclass(frozen=True)
class CameraView:
    """
    A fixed camera, as MuJoCo's free camera is set.

    It looks at `lookat` (3,) [m, torso frame] from `distance` [m] along `azimuth` and
    `elevation` [deg], with a vertical field of view `fovy` [deg].
    """

    lookat: np.ndarray
    distance: float
    azimuth: float = _AZIMUTH
    elevation: float = _ELEVATION
    fovy: float = _FOVY

    @property
    def position(self) -> np.ndarray:
        """Return where the camera is (3,) [m]: back from `lookat` along the view direction."""
        az, el = np.radians(self.azimuth), np.radians(self.elevation)
        forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        return self.lookat - self.distance * forward


def workspace_view(description: RobotDescription, seed: int = 0) -> CameraView:
    """
    Return the camera that frames both legs' whole workspace and the torso middle.

    The box is that of the toes over sampled joint vectors of both legs, the hips and the
    torso middle; the camera looks at its centre, from a distance at which the sphere around
    the box nearly fits the view (the box's corners are empty). Every frame of every run of a
    robot is then drawn at one scale.
    """
    points = [np.zeros((1, 3))]
    for leg in LEGS:
        space = sample_workspace(description, leg, _WORKSPACE_SAMPLES, rng=seed)
        points += [space.points, space.hip[None, :]]
    return framing(np.vstack(points))


def floor_height(description: RobotDescription, toe_radius: float) -> float:
    """
    Return the height z [m, torso frame] of the floor drawn under the fixed robot.

    It touches the toe spheres (`toe_radius` [m]) of the legs hanging straight down (q = 0),
    the lowest point a toe can reach (hip to toe is at most the sum of the lengths below the
    hip), so no pose of any run goes through it and every run is drawn on one floor.
    """
    toes = [LegKinematics(description, leg).toe_position(np.zeros(N_LEG_JOINTS), 'torso')
            for leg in LEGS]
    return float(min(toe[2] for toe in toes)) - toe_radius


def pose_view(description: RobotDescription, q: np.ndarray) -> CameraView:
    """Return the camera that frames the robot at one pose `q` (n,) [rad]: torso and links."""
    half = torso_half_size(description)
    corners = np.array(np.meshgrid(*zip(-half, half))).reshape(3, -1).T
    frames = [LegKinematics(description, leg).link_frames(q[k:k + N_LEG_JOINTS], 'torso')
              for k, leg in zip((0, N_LEG_JOINTS), LEGS)]
    origins = np.vstack([f[:, :3, 3] for f in frames])     # DH frames 0..5: the link ends
    return framing(np.vstack([corners, origins]), margin=1.0)


def floating_view(description: RobotDescription, qpos: np.ndarray) -> CameraView:
    """
    Return a camera (world axes) on the floating robot at MuJoCo positions `qpos` and the ground.

    It frames the robot's pose as :func:`pose_view` does, from farther away (room for the
    torso to move) and from above, so that the ground around the soles is in view.
    """
    qpos = np.asarray(qpos, dtype=float)
    pose = pose_view(description, qpos[7:])      # torso frame: moved to the base's place
    return CameraView(lookat=pose.lookat + qpos[:3], distance=_FLOATING_ROOM * pose.distance,
                      azimuth=pose.azimuth, elevation=_FLOATING_ELEVATION, fovy=pose.fovy)


def framing(cloud: np.ndarray, margin: float = _FRAME_MARGIN) -> CameraView:
    """Return the camera looking at the middle of the points' box, filling the view."""
    low, high = cloud.min(axis=0), cloud.max(axis=0)
    radius = 0.5 * float(np.linalg.norm(high - low))
    distance = margin * radius / np.sin(np.radians(0.5 * _FOVY))
    return CameraView(lookat=0.5 * (low + high), distance=float(distance))


def frame_times(t_start: float, t_end: float, fps: float) -> np.ndarray:
    """Sim times [s] of frames at `fps` from `t_start` to the last one not after `t_end`."""
    if not (math.isfinite(fps) and fps > 0.0):
        raise ValueError(f'fps: must be a positive number, got {fps}')
    if not t_end >= t_start:
        raise ValueError(f'the run ends ({t_end} s) before it starts ({t_start} s)')
    # The tolerance keeps a frame that lands on t_end within rounding of the stamps.
    count = int(math.floor((t_end - t_start) * fps + 1e-9)) + 1
    return t_start + np.arange(count) / fps


def states_shown(stamps: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Index of the newest state stamped at or before each time (the first one before it)."""
    stamps = np.asarray(stamps, dtype=float)
    if stamps.ndim != 1 or len(stamps) == 0:
        raise ValueError(f'stamps: expected a non-empty 1-D array, got shape {stamps.shape}')
    if np.any(np.diff(stamps) < 0.0):
        raise ValueError('stamps: the recorded states are not in time order')
    # Stamps are whole nanoseconds; compare at that resolution so that a frame on a stamp
    # shows that stamp's state despite the float rounding of k / fps.
    index = np.searchsorted(np.round(stamps * 1e9), np.round(np.asarray(times) * 1e9),
                            side='right') - 1
    return np.clip(index, 0, len(stamps) - 1)


def plan_phases(plan_rows: np.ndarray | None, description: RobotDescription,
                times: np.ndarray) -> tuple[str, ...]:
    """
    Phase of the plan at each time: SWEEP, MOVE or HOLD.

    `plan_rows` is the knot table (K, 1 + 3n) as recorded on `joint_reference` (t, q, q̇, q̈
    per row); a segment between two knots is the paper's sweep when it runs both legs from the
    lower to the upper joint limits. Without a plan every time is HOLD (the controller holds
    the posture it started in).
    """
    times = np.asarray(times, dtype=float)
    if plan_rows is None or len(plan_rows) == 0:
        return (HOLD,) * len(times)
    plan_rows = np.asarray(plan_rows, dtype=float)
    n = len(description.joint_names)
    knot_t, knot_q, knot_qd = plan_rows[:, 0], plan_rows[:, 1:1 + n], plan_rows[:, 1 + n:1 + 2 * n]
    lower = np.tile(description.lower_limits, n // len(description.lower_limits))
    upper = np.tile(description.upper_limits, n // len(description.upper_limits))
    labels = []
    for k in range(len(plan_rows) - 1):
        still = (np.array_equal(knot_q[k], knot_q[k + 1]) and not np.any(knot_qd[k])
                 and not np.any(knot_qd[k + 1]))
        sweep = np.allclose(knot_q[k], lower) and np.allclose(knot_q[k + 1], upper)
        labels.append(HOLD if still else SWEEP if sweep else MOVE)
    segment = np.searchsorted(knot_t, times, side='right') - 1
    return tuple(HOLD if s < 0 or s >= len(labels) else labels[s] for s in segment)


def sample_motion(stamps: np.ndarray, positions: np.ndarray, plan_rows: np.ndarray | None,
                  description: RobotDescription, fps: float = DEFAULT_FPS) -> MotionFrames:
    """Frames at `fps` over the recorded states (stamps (N,) [s], positions (N, n) [rad])."""
    stamps = np.asarray(stamps, dtype=float)
    positions = np.asarray(positions, dtype=float)
    if positions.shape != (len(stamps), len(description.joint_names)):
        raise ValueError(f'positions: expected shape ({len(stamps)}, '
                         f'{len(description.joint_names)}), got {positions.shape}')
    times = frame_times(float(stamps[0]), float(stamps[-1]), fps)
    index = states_shown(stamps, times)
    return MotionFrames(fps=float(fps), t=times, state_index=index, q=positions[index],
                        phase=plan_phases(plan_rows, description, times))


@dataclass(frozen=True)
class MotionPlots:
    """
    What the browser player plots beside the replay, one row per frame of its MotionFrames.

    Each row is the newest sample stamped at or before the frame's time, as the frame's state
    is: the desired joint positions (F, n) [rad] and the controller's torque terms (F, T, n)
    [N m], T = len(term_names).
    """

    q_desired: np.ndarray
    terms: np.ndarray
    term_names: tuple[str, ...]


def sample_plots(frames: MotionFrames, desired_t: np.ndarray, desired_q: np.ndarray,
                 terms_t: np.ndarray, terms: np.ndarray,
                 term_names: tuple[str, ...]) -> MotionPlots:
    """
    Sample the desired positions and the torque terms at the frames' times.

    `desired_t` (N,) [s] are the stamps of `desired_q` (N, n) [rad]; `terms_t` (M,) [s] the
    sim times of `terms` (M, T, n) [N m], whose rows are named by `term_names`.
    """
    desired = np.asarray(desired_q, dtype=float)[states_shown(desired_t, frames.t)]
    sampled = np.asarray(terms, dtype=float)[states_shown(terms_t, frames.t)]
    return MotionPlots(q_desired=desired, terms=sampled, term_names=tuple(term_names))


def body_names(description: RobotDescription) -> tuple[str, ...]:
    """Names of the ten link bodies (as in the MJCF), in joint order."""
    return tuple(link.body_name for leg in biped_structure(description) for link in leg.links)


@functools.lru_cache(maxsize=8)
def _leg_links(description: RobotDescription) -> tuple[tuple, np.ndarray]:
    """
    Each leg's links and the sign of every joint's turn about its body's z (joint order).

    Built once per description: the live view asks for poses 30 times a second.
    """
    legs = tuple(leg.links for leg in biped_structure(description))
    return legs, np.array([link.axis[2] for links in legs for link in links], dtype=float)


def body_poses(description: RobotDescription, q: np.ndarray) -> np.ndarray:
    """
    Poses of the link bodies in the torso frame; q (..., n) -> (..., n, 4, 4).

    Body i of a leg is its parent body placed by the structure, turned about its joint axis
    (the body's z, -z on the mirrored left leg) by q_i: the MJCF's bodies, joint for joint.
    Every joint's turn is made in one call, then the legs are chained.
    """
    q = np.asarray(q, dtype=float)
    legs, signs = _leg_links(description)
    turns = dh_matrix(signs * q, 0.0, 0.0, 0.0)
    out = np.empty(q.shape + (4, 4))
    k = 0
    for links in legs:
        pose = None
        for link in links:
            placed = link.placement @ turns[..., k, :, :]
            pose = placed if pose is None else pose @ placed
            out[..., k, :, :] = pose
            k += 1
    return out
