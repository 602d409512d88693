"""
Read a recorded pipeline run from a rosbag2 bag and compute its tracking figures.

Pure Python on the `rosbags` reader (no rclpy), so reports and studies run anywhere. The
measured state (`joint_states`) and the reference the controller tracked
(`desired_joint_states`) are matched by their header stamps, which the controller copies
from the state it answered.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
from tqdm import tqdm

from biped_control.contracts.topics import (
    DESIRED_JOINT_STATES, DIAGNOSTICS, DIAGNOSTICS_TYPE, JOINT_REFERENCE, JOINT_STATES,
    ROBOT_DESCRIPTION, TORQUE_TERMS)

#: Topics a report needs, with their types.
REQUIRED_TOPICS = {
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    DESIRED_JOINT_STATES: 'sensor_msgs/msg/JointState',
    TORQUE_TERMS: 'std_msgs/msg/Float64MultiArray',
}
#: Read when recorded: the plant's status and outage counts.
OPTIONAL_TOPICS = {DIAGNOSTICS: DIAGNOSTICS_TYPE}


class BagError(ValueError):
    """The bag cannot be read, or lacks what the analysis needs; the message says which."""


@dataclass(frozen=True)
class JointSeries:
    """JointState messages of one topic as arrays: stamps (N,) [s], q, qd, effort (N, n)."""

    names: tuple[str, ...]
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class PlantStatus:
    """One status of the plant on `diagnostics`: what its loop did and its outage counts."""

    t: float                    # s, sim time of the plant's current state (the stamp)
    level: int                  # diagnostic_msgs/DiagnosticStatus level (0 OK, 1 WARN, ...)
    message: str                # the loop's condition ('lockstep', 'holding at t = ...', ...)
    values: dict[str, str]      # the counts of the run summary's outage line, by name


def plant_statuses(msg: Any) -> list[PlantStatus]:
    """Return the statuses of one DiagnosticArray message (any object of its fields)."""
    t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
    return [PlantStatus(t, int(status.level), status.message,
                        {value.key: value.value for value in status.values})
            for status in msg.status]


@dataclass(frozen=True)
class RecordedRun:
    """A pipeline run read back from its bag."""

    path: Path
    state: JointSeries           # joint_states (measured)
    desired: JointSeries         # desired_joint_states (the reference tracked)
    terms_receive_t: np.ndarray  # (M,) s, bag receive times of torque_terms (no stamp)
    terms: np.ndarray            # (M, 4, n) N m
    plan_rows: np.ndarray | None  # (K, 1 + 3n) the last plan in the bag, if recorded
    message_counts: dict[str, int]
    #: The plant's statuses on `diagnostics` in log order; None: the topic is not recorded.
    status: tuple[PlantStatus, ...] | None = None
    #: The URDF of the robot that ran (the first `robot_description`); None: not recorded.
    robot_description: str | None = None

    def tracking(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (t (N,), q (N, n), q_ref (N, n)) for the states the controller answered."""
        state_index = {round(t * 1e9): i for i, t in enumerate(self.state.t)}
        pairs = [(state_index[round(t * 1e9)], j) for j, t in enumerate(self.desired.t)
                 if round(t * 1e9) in state_index]
        if not pairs:
            raise BagError(f'{self.path}: no desired_joint_states stamp matches a '
                           'joint_states stamp')
        rows, cols = np.array(pairs).T
        return self.state.t[rows], self.state.position[rows], self.desired.position[cols]

    def joint_errors(self) -> list[tuple[str, float, float, float]]:
        """Per joint (name, rms, max |e|, final |e|) of e = q_ref - q [rad]."""
        _, q, q_ref = self.tracking()
        err = q_ref - q
        rms = np.sqrt(np.mean(err ** 2, axis=0))
        return [(name, float(r), float(m), float(f)) for name, r, m, f in
                zip(self.state.names, rms, np.max(np.abs(err), axis=0), np.abs(err[-1]))]


def _series(names: tuple[str, ...], rows: list[tuple]) -> JointSeries:
    t = np.array([r[0] for r in rows])
    arrays = [np.array([r[k] for r in rows]) for k in (1, 2, 3)]
    return JointSeries(names, t, *arrays)


def read_topics(path: Path, topics: dict[str, str], handle: Callable[[str, int, Any], None],
                also: Iterable[str] = (), optional: Iterable[str] = (), missing_note: str = '',
                progress: bool = False) -> dict[str, int]:
    """
    Read a bag's messages of `topics` and `also` in log order; return every topic's count.

    `topics` maps relative names ('/joint_states' and 'joint_states' alike) to their types:
    each must be recorded with its type (those in `optional` may be missing), else BagError
    naming it (`missing_note` follows "is missing" in the line). Each message read is passed
    to ``handle(topic, bag log time [ns], message)``. BagError (one clear line) also when
    the bag cannot be opened or is truncated; a progress bar on a terminal if `progress`.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    if not (path / 'metadata.yaml').is_file():
        raise BagError(f'{path}: not a rosbag2 bag directory (no metadata.yaml); a recorder '
                       f'that was killed leaves none: `biped_bag reindex {path}` rebuilds it')
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except (AnyReaderError, OSError, ValueError, KeyError) as err:
        raise BagError(f'{path}: cannot open the bag ({err})') from err
    connection_topic = {c.id: c.topic.lstrip('/') for c in reader.connections}
    try:
        types = {connection_topic[c.id]: c.msgtype for c in reader.connections}
        for topic, msgtype in topics.items():
            if topic not in types:
                if topic in optional:
                    continue
                raise BagError(f"{path}: topic '{topic}' is missing{missing_note} (recorded: "
                               f"{', '.join(sorted(types)) or 'none'})")
            if types[topic] != msgtype:
                raise BagError(f"{path}: topic '{topic}' has type {types[topic]}, "
                               f'expected {msgtype}')
        wanted = [c for c in reader.connections if connection_topic[c.id] in (*topics, *also)]
        counts = {connection_topic[c.id]: c.msgcount for c in reader.connections}
        total = sum(c.msgcount for c in wanted)
        bar = tqdm(total=total, unit='msg', desc=f'reading {path.name}', file=sys.stderr,
                   disable=not (progress and sys.stderr.isatty()), mininterval=0.5)
        try:
            for connection, timestamp, raw in reader.messages(connections=wanted):
                msg = reader.deserialize(raw, connection.msgtype)
                bar.update()
                handle(connection_topic[connection.id], timestamp, msg)
        except Exception as err:  # rosbags raises several types for a truncated file
            raise BagError(f'{path}: the bag is truncated or corrupt ({err}); '
                           f'{bar.n} of {total} messages read; `biped_bag reindex {path}` '
                           'keeps what is whole') from err
        finally:
            bar.close()
    finally:
        reader.close()
    return counts


def read_run(path: str | Path, progress: bool = False) -> RecordedRun:
    """Read a bag written by `bag_recorder`; BagError with a clear message if unusable."""
    path = Path(path)
    rows: dict[str, list] = {topic: [] for topic in REQUIRED_TOPICS}
    names: dict[str, tuple[str, ...]] = {}
    terms_t: list[float] = []
    status: list[PlantStatus] = []
    plan_rows = None
    urdf: str | None = None

    def take(topic: str, timestamp: int, msg: Any) -> None:
        nonlocal plan_rows, urdf
        if topic == ROBOT_DESCRIPTION:
            urdf = msg.data if urdf is None else urdf
        elif topic == DIAGNOSTICS:
            status.extend(plant_statuses(msg))
        elif topic == TORQUE_TERMS:
            dims = msg.layout.dim
            rows[TORQUE_TERMS].append(msg.data.reshape(dims[0].size, dims[1].size))
            terms_t.append(timestamp * 1e-9)
        elif topic == JOINT_REFERENCE:
            dims = msg.layout.dim
            plan_rows = msg.data.reshape(dims[0].size, dims[1].size)
        else:
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            names.setdefault(topic, tuple(msg.name))
            rows[topic].append(
                (stamp, msg.position, msg.velocity,
                 msg.effort if len(msg.effort) else np.zeros(len(msg.name))))

    counts = read_topics(path, {**REQUIRED_TOPICS, **OPTIONAL_TOPICS}, take,
                         also=(JOINT_REFERENCE, ROBOT_DESCRIPTION), optional=OPTIONAL_TOPICS,
                         progress=progress)
    for topic in (JOINT_STATES, DESIRED_JOINT_STATES, TORQUE_TERMS):
        if not rows[topic]:
            raise BagError(f"{path}: topic '{topic}' has no messages")
    return RecordedRun(
        path=path, state=_series(names[JOINT_STATES], rows[JOINT_STATES]),
        desired=_series(names[DESIRED_JOINT_STATES], rows[DESIRED_JOINT_STATES]),
        terms_receive_t=np.array(terms_t), terms=np.array(rows[TORQUE_TERMS]),
        plan_rows=plan_rows, message_counts=counts,
        status=tuple(status) if DIAGNOSTICS in counts else None, robot_description=urdf)


def format_tracking_table(run: RecordedRun) -> str:
    """Per-joint tracking table of a recorded run, errors in mrad."""
    lines = [f"{'joint':<17} {'rms [mrad]':>11} {'max [mrad]':>11} {'final [mrad]':>13}"]
    for name, rms, peak, final in run.joint_errors():
        lines.append(f'{name:<17} {1e3 * rms:>11.5f} {1e3 * peak:>11.5f} {1e3 * final:>13.5f}')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Print the tracking table of a bag: ``python -m biped_control.bag.analysis BAG``."""
    import argparse

    parser = argparse.ArgumentParser(prog='python -m biped_control.bag.analysis',
                                     description='Tracking table of a recorded run.')
    parser.add_argument('bag', type=Path, help='bag directory written by bag_recorder')
    args = parser.parse_args(argv)
    try:
        run = read_run(args.bag, progress=True)
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    counts = ', '.join(f'{topic} {count}' for topic, count in sorted(run.message_counts.items()))
    print(f'{args.bag}: {counts}')
    print(format_tracking_table(run))
    return 0


if __name__ == '__main__':
    sys.exit(main())
