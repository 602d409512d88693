"""
A floating-base pipeline run read back from its bag, as the in-process loop's result.

The pipeline's plant, whole-body controller and planner publish what the in-process loop
(:func:`biped_sim.floating.loop.run_floating`) records in memory: :func:`read_floating_run`
turns a bag of theirs into the same :class:`~biped_sim.floating.loop.FloatingResult`, so that
one implementation of each figure and number (:mod:`biped_sim.floating.report`) serves both.
One row per state of the plant (`joint_states` and `base_state` of one stamp, with both
`<leg>_foot_wrench`), in stamp order:

- base pose and twist from `base_state` (Pinocchio's free flyer number for number,
  :mod:`biped_control.ros.floating.messages`), the joints from `joint_states` by name, so
  MuJoCo's ``qpos`` of the state; tilt of the torso's z axis from the vertical;
- the measured CoM and its velocity: Pinocchio's of that state (the floating model of
  :func:`biped_control.model.build_model`; the loop takes MuJoCo's of the same model);
- foot wrenches as published (force in world axes; the moment, published about the world
  origin, is taken about each sole as the loop has it); the normal force is what the
  figures use;
- ZMP and support polygon as the controller published them for the state (NaN where it
  published none); the margin is the ZMP's in that polygon;
- CoM and torso height planned: the motion of the last `motion_reference` the planner
  published (:func:`biped_control.ros.floating.motion_plan.motion_from_message`, the controller's
  reading of it), sampled at the states' stamps;
- applied joint torques: the `joint_states` efforts.

What the bag cannot hold is marked, never guessed: the QP's planned wrenches and ZMP, its
status and the controller's wall time per step are NaN (not recorded). A fall is found by
the controller's own thresholds (:class:`biped_control.floating.wholebody.WholeBodySettings`: tilt,
torso height against the plan; a run of unsolved QPs is not visible in a bag) and the
result ends at its row, as the in-process loop's does. In a pipeline the wrenches of a row
are those of the step that led to its state (the loop's row has those of the step after).
The push is the plant's push_force parameters, or a `push` request in the bag (the recorder
records the topic only when named), started where the recorded states' momentum balance
shows it acting (:func:`external_force`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from biped_control.config import LEGS, BipedConfig, RobotDescription
from biped_control.floating.contact import support_margin, support_polygon
from biped_control.floating.free_joint import quaternion_to_rotation
from biped_control.model import build_model
from biped_control.floating.motions import Motion
from biped_control.bag.analysis import BagError, PlantStatus, plant_statuses, read_topics
from biped_control.ros.floating.messages import base_state_arrays, wrench_arrays
from biped_control.ros.messages import MessageError
from biped_control.ros.floating.motion_plan import motion_from_message
from biped_control.contracts.topics import (
    BASE_STATE, DIAGNOSTICS, DIAGNOSTICS_TYPE, FLOATING_TOPICS, FOOT_WRENCHES, JOINT_STATES,
    MOTION_REFERENCE, PUSH, SUPPORT_POLYGON, ZMP)
from biped_control.floating.wholebody import WholeBodySettings
from biped_sim.floating.loop import FloatingResult
from biped_sim.floating.plant import Push

#: The topics a floating report needs (per-step ones and the plan), with their types.
REQUIRED_TOPICS = {JOINT_STATES: 'sensor_msgs/msg/JointState',
                   **{name: FLOATING_TOPICS[name] for name in (
                       BASE_STATE, *FOOT_WRENCHES, ZMP, SUPPORT_POLYGON, MOTION_REFERENCE)}}
#: Read when recorded: pushes requested on the topic, the plant's status and outage counts.
OPTIONAL_TOPICS = {PUSH: 'geometry_msgs/msg/WrenchStamped', DIAGNOSTICS: DIAGNOSTICS_TYPE}


@dataclass(frozen=True)
class FloatingRecording:
    """A floating pipeline run read from its bag: the loop's result and what else it holds."""

    path: Path
    result: FloatingResult
    motion: Motion                     # the plan, from `motion_reference`
    polygons: tuple[np.ndarray, ...]   # per row, the published support polygon (k, 2) [m]
    push: Push | None                  # the run's push (parameters or the push topic)
    message_counts: dict[str, int]
    #: The plant's statuses on `diagnostics` in log order; None: the topic is not recorded.
    status: tuple[PlantStatus, ...] | None = None


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _xyz(msg: Any) -> list[float]:
    return [msg.x, msg.y, msg.z]


def read_messages(path: str | Path, progress: bool = False
                  ) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, int]]:
    """
    Return the floating topics' messages by relative name as (bag log time [ns], message).

    Checks that every REQUIRED_TOPICS topic is there with its type and has messages;
    BagError (one clear line) otherwise, or when the file is truncated.
    """
    path = Path(path)
    topics = {**REQUIRED_TOPICS, **OPTIONAL_TOPICS}
    messages: dict[str, list[tuple[int, Any]]] = {topic: [] for topic in topics}
    counts = read_topics(path, topics,
                         lambda topic, timestamp, msg: messages[topic].append((timestamp, msg)),
                         optional=OPTIONAL_TOPICS,
                         missing_note=', so this is no floating-base run', progress=progress)
    for topic in REQUIRED_TOPICS:
        if not messages[topic]:
            raise BagError(f"{path}: topic '{topic}' has no messages")
    return messages, counts


def planned_motion(path: Path, messages: list[tuple[int, Any]]) -> Motion:
    """Return the motion of the last `motion_reference` (the plan in force at the end)."""
    try:
        return motion_from_message(messages[-1][1])
    except MessageError as err:
        raise BagError(f'{path}: {err}') from None


def sample_plan(motion: Motion, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the planned CoM (N, 3) [m] and torso height (N,) [m] at the times `t` (N,) [s]."""
    references = [motion.reference(float(time)) for time in t]
    return (np.array([r.com for r in references]),
            np.array([r.torso_height for r in references]))


def _by_stamp(messages: list[tuple[int, Any]]) -> dict[int, Any]:
    """Return the newest message of each header stamp [ns]."""
    return {_stamp_ns(msg): msg for _, msg in messages}


def _joint_order(msg: Any, names: tuple[str, ...], path: Path) -> list[int]:
    recorded = list(msg.name)
    missing = [name for name in names if name not in recorded]
    if missing:
        raise BagError(f"{path}: joint_states lack the joints {', '.join(missing)}")
    return [recorded.index(name) for name in names]


def _polygon(msg: Any | None) -> np.ndarray:
    """Return the published support polygon (k, 2) [m], counter-clockwise; (0, 2) if none."""
    if msg is None or not len(msg.polygon.points):
        return np.zeros((0, 2))
    return support_polygon(np.array([_xyz(p) for p in msg.polygon.points]))


def external_force(result: FloatingResult, mass: float, gravity: float) -> np.ndarray:
    """
    Return the force (N - 1, 3) [N, world] on the robot besides the ground's and gravity.

    Row k is over the step from t_k to t_k+1, by the momentum balance
    ``m (v_com,k+1 - v_com,k) / dt = f_ground + f_ext - m g e_z`` with the foot wrenches of
    row k + 1 (those of the step that led to its state): a push, measured from the bag.
    """
    dt = np.diff(result.t)[:, None]
    ground = result.wrenches[1:, :, :3].sum(axis=1)
    return (mass * np.diff(result.com_velocity, axis=0) / dt - ground
            + np.array([0.0, 0.0, mass * gravity]))


def _push(config: BipedConfig, result: FloatingResult, requests: list[tuple[int, Any]],
          states: list[tuple[int, Any]]) -> Push | None:
    """
    Return the run's push: the plant's push_force parameters, else the first `push` request.

    The plant applies a request from a step after it took it, which the bag does not say: the
    start is the first step, from the first `joint_states` logged at or after the request
    (the bag's log times are one clock for both), whose :func:`external_force` along the
    request is at least half of it — or, where the force acts already there (a loaded
    recorder may log the request after the plant took it), the first step of that run of
    steps. A request that never acted (the plant refuses some) is no push.
    """
    plant = config.plant
    if any(plant.push_force):
        return Push(force=np.array(plant.push_force, dtype=float), start=plant.push_start,
                    duration=plant.push_duration)
    logged = np.array([log_time for log_time, _ in states])
    stamps = np.array([_stamp_ns(msg) for _, msg in states]) * 1e-9
    force = external_force(result, pin.computeTotalMass(build_model(
        dataclasses.replace(config.robot, base='floating'))), config.robot.gravity)
    for log_time, msg in requests:
        request = np.array(_xyz(msg.wrench.force))
        k = int(np.searchsorted(logged, log_time))
        if not request.any() or k == len(states):
            continue
        first = int(np.searchsorted(result.t, stamps[k] - 1e-9))
        along = force @ request / (request @ request)
        acted = np.flatnonzero(along[first:] >= 0.5)
        if len(acted):
            start = first + acted[0]
            while start > 0 and along[start - 1] >= 0.5:   # taken before it was logged
                start -= 1
            return Push(force=request, start=float(result.t[start]),
                        duration=plant.push_duration)
    return None


def _fall_row(t: np.ndarray, tilt: np.ndarray, height: np.ndarray, height_ref: np.ndarray,
              settings: WholeBodySettings) -> tuple[int | None, str | None]:
    """Return the first row the controller's fall thresholds call fallen, and its line."""
    tilted = np.degrees(tilt) > settings.fall_tilt_deg
    low = height < settings.fall_height_fraction * height_ref
    fallen = np.flatnonzero(tilted | low)
    if not len(fallen):
        return None, None
    k = int(fallen[0])
    if tilted[k]:
        line = f'torso tilt {math.degrees(tilt[k]):.1f} deg > {settings.fall_tilt_deg:g} deg'
    else:
        line = (f'torso height {height[k] * 1e3:.1f} mm < {settings.fall_height_fraction:g} x '
                f'planned {height_ref[k] * 1e3:.1f} mm')
    return k, f'fall at t = {t[k]:.3f} s: {line}'


class _States:
    """Turns a recorded state (joint_states, base_state, foot wrenches) into a result's row."""

    def __init__(self, description: RobotDescription, joint_order: list[int]) -> None:
        self.model = build_model(description)
        self.data = self.model.createData()
        self.soles = [self.model.getFrameId(f'{leg}_sole') for leg in LEGS]
        self.order = joint_order

    def row(self, state: Any, base: Any, feet: list[Any]) -> dict[str, np.ndarray]:
        """
        Return MuJoCo's qpos (17,), CoM (3,) and its velocity (3,), torques (10,) and wrenches.

        The wrenches (2, 6) are force and moment about each sole, as the loop records them.
        """
        _, q_base, v_base = base_state_arrays(base)
        q = np.concatenate([q_base, np.asarray(state.position, dtype=float)[self.order]])
        v = np.concatenate([v_base, np.asarray(state.velocity, dtype=float)[self.order]])
        com = pin.centerOfMass(self.model, self.data, q, v).copy()
        pin.updateFramePlacements(self.model, self.data)
        wrenches = np.zeros((len(LEGS), 6))
        for k, (msg, sole) in enumerate(zip(feet, self.soles)):
            _, wrench = wrench_arrays(msg)
            # Moment about the world origin -> about the sole: m_s = m_o - p_s x f.
            wrenches[k] = np.concatenate([wrench[:3], wrench[3:] - np.cross(
                self.data.oMf[sole].translation, wrench[:3])])
        effort = np.asarray(state.effort, dtype=float)
        return {'qpos': np.concatenate([q[:3], np.roll(q[3:7], 1), q[7:]]), 'com': com,
                'com_velocity': self.data.vcom[0].copy(),
                'tau': effort[self.order] if len(effort) else np.full(len(self.order), np.nan),
                'wrenches': wrenches}


def _published_zmp(zmp: Any | None, polygon: Any | None) -> tuple[np.ndarray, np.ndarray, float]:
    """Return the published ZMP (3,) [m] (NaN: none), polygon (k, 2) [m] and margin [m]."""
    point = np.full(3, np.nan) if zmp is None else np.array(_xyz(zmp.point))
    corners = _polygon(polygon)
    margin = (support_margin(point, corners) if len(corners) >= 3 and np.isfinite(point).all()
              else np.nan)
    return point, corners, margin


def read_floating_run(path: str | Path, config: BipedConfig, *, progress: bool = False,
                      settings: WholeBodySettings | None = None) -> FloatingRecording:
    """
    Read a floating-base pipeline bag into a :class:`FloatingRecording`.

    `config` is the run's (its parameters: the robot, the push); `settings` gives the fall
    thresholds (the controller's defaults). BagError if the bag is unusable, lacks a
    floating topic or holds a message off the topics' conventions.
    """
    path = Path(path)
    messages, counts = read_messages(path, progress)
    description = dataclasses.replace(config.robot, base='floating')
    states, bases = _by_stamp(messages[JOINT_STATES]), _by_stamp(messages[BASE_STATE])
    wrenches = [_by_stamp(messages[name]) for name in FOOT_WRENCHES]
    zmps, polygons = _by_stamp(messages[ZMP]), _by_stamp(messages[SUPPORT_POLYGON])
    stamps = sorted(set(states).intersection(bases, *wrenches))
    if not stamps:
        raise BagError(f'{path}: no joint_states stamp has a base_state and both foot '
                       'wrenches of the same stamp')
    reader = _States(description, _joint_order(states[stamps[0]], description.joint_names,
                                               path))
    rows: dict[str, list] = {key: [] for key in (
        'qpos', 'com', 'com_velocity', 'tau', 'wrenches', 'zmp', 'polygon', 'margin')}
    try:
        for stamp in stamps:
            row = reader.row(states[stamp], bases[stamp], [feet[stamp] for feet in wrenches])
            row.update(zip(('zmp', 'polygon', 'margin'),
                           _published_zmp(zmps.get(stamp), polygons.get(stamp))))
            for key, value in row.items():
                rows[key].append(value)
    except MessageError as err:
        raise BagError(f'{path}: {err}') from None
    t = np.array(stamps) * 1e-9
    qpos = np.array(rows['qpos'])
    tilt = np.array([math.acos(min(1.0, max(-1.0, quaternion_to_rotation(w)[2, 2])))
                     for w in qpos[:, 3:7]])
    motion = planned_motion(path, messages[MOTION_REFERENCE])
    com_ref, height_ref = sample_plan(motion, t)
    fall_at, fall = _fall_row(t, tilt, qpos[:, 2], height_ref, settings or WholeBodySettings())
    n = len(t) if fall_at is None else fall_at + 1     # the loop's result ends at a fall
    arrays = {'t': t, 'base_position': qpos[:, :3], 'base_quaternion': qpos[:, 3:7],
              'qpos': qpos, 'tilt': tilt, 'torso_height_ref': height_ref, 'com_ref': com_ref,
              **{key: np.array(rows[key]) for key in (
                  'com', 'com_velocity', 'tau', 'wrenches', 'zmp', 'margin')}}
    result = FloatingResult(
        motion=motion.name, fall=fall, **{key: value[:n] for key, value in arrays.items()},
        planned_wrenches=np.full((n, len(LEGS), 6), np.nan), planned_zmp=np.full((n, 3), np.nan),
        step_cost=np.full(n, np.nan), solved=np.full(n, np.nan))
    return FloatingRecording(path=path, result=result, motion=motion,
                             polygons=tuple(rows['polygon'][:n]),
                             push=_push(config, result, messages[PUSH],
                                        messages[JOINT_STATES]),
                             message_counts=counts,
                             status=tuple(status for _, msg in messages[DIAGNOSTICS]
                                          for status in plant_statuses(msg))
                             if DIAGNOSTICS in counts else None)
