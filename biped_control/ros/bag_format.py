"""
Pure helpers of the bag recorder and the echo tool: QoS, CDR stamps, gaps, the bag writer.

Nothing here imports rclpy, so it is tested without DDS. QoS profiles are read duck-typed
(anything with rclpy's `QoSProfile` attributes: `.reliability.name`, `.deadline.nanoseconds`,
...). The writer wraps `rosbags.rosbag2.Writer` (rosbag2 format version 9, MCAP storage) in a
thread of its own, so that file I/O never blocks the ROS executor that feeds it.

Small chunks. The rosbags MCAP writer buffers messages in ~1 MiB chunks and writes the
summary, the footer and `metadata.yaml` only on close, so a killed recorder loses its open
chunk. rosbags has no setting for the chunk size; :class:`BagWriter` closes the pending chunk
itself (`McapWriter.close_chunk()`, then flushes the file) once it holds `chunk_bytes` or is
`flush_period` old. After a SIGKILL, a non-seeking MCAP read (`mcap.stream_reader`) recovers
every closed chunk; at most the last `flush_period` of messages is lost.
"""

from __future__ import annotations

import os
import queue
import struct
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

from rosbags.interfaces import (
    Nodetype, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

#: rosbag2 metadata version written (Jazzy's).
BAG_VERSION = 9
#: Close the open MCAP chunk once it holds this many bytes (rosbags' own limit is 1 MiB).
CHUNK_BYTES = 128 * 1024  # bytes
#: ... or once its oldest message is this old, so a killed recorder loses little.
FLUSH_PERIOD = 0.2  # s

_NS_PER_S = 1_000_000_000
_STAMP_LE = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')


# -- QoS ------------------------------------------------------------------------------------
def _qos_time(duration: Any) -> QosTime:
    nanoseconds = int(duration.nanoseconds)
    return QosTime(sec=nanoseconds // _NS_PER_S, nsec=nanoseconds % _NS_PER_S)


def _enum(cls: Any, policy: Any) -> Any:
    try:
        return cls[policy.name]
    except KeyError:
        return cls.UNKNOWN


def rosbags_qos(profile: Any) -> Qos:
    """Convert an rclpy `QoSProfile` to the rosbags `Qos` stored in `offered_qos_profiles`."""
    return Qos(
        history=_enum(QosHistory, profile.history),
        depth=int(profile.depth),
        reliability=_enum(QosReliability, profile.reliability),
        durability=_enum(QosDurability, profile.durability),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=_enum(QosLiveliness, profile.liveliness),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def adapted_policies(offered: Sequence[Any]) -> tuple[str, str, list[str]]:
    """
    Choose the reliability and durability that match every offered profile.

    The rule of `ros2 topic echo` and `ros2 bag record`: RELIABLE only if every publisher
    offers it, else BEST_EFFORT; TRANSIENT_LOCAL only if every publisher offers it, else
    VOLATILE. With no publisher: BEST_EFFORT, VOLATILE (matches any later publisher).
    Returns (reliability name, durability name, warnings about mixed offers).
    """
    if not offered:
        return 'BEST_EFFORT', 'VOLATILE', []
    reliable = sum(p.reliability.name == 'RELIABLE' for p in offered)
    latched = sum(p.durability.name == 'TRANSIENT_LOCAL' for p in offered)
    warnings = []
    if 0 < reliable < len(offered):
        warnings.append('some, but not all, publishers offer RELIABLE: using BEST_EFFORT')
    if 0 < latched < len(offered):
        warnings.append('some, but not all, publishers offer TRANSIENT_LOCAL: using VOLATILE')
    return ('RELIABLE' if reliable == len(offered) else 'BEST_EFFORT',
            'TRANSIENT_LOCAL' if latched == len(offered) else 'VOLATILE', warnings)


# -- CDR ------------------------------------------------------------------------------------
def header_stamp_ns(data: bytes | memoryview) -> int | None:
    """
    Read the header stamp [ns] of a serialized message that starts with a std_msgs/Header.

    CDR layout: a 4-byte encapsulation header (byte 1: 0 big-endian, 1 little-endian), then
    int32 sec, uint32 nanosec. None if `data` is too short.
    """
    if len(data) < 12:
        return None
    layout = _STAMP_BE if data[1] == 0 else _STAMP_LE
    sec, nanosec = layout.unpack_from(data, 4)
    return sec * _NS_PER_S + nanosec


class StampGaps:
    """
    Counts gaps in a stream of stamps [ns]: a step longer than 1.5x the typical one.

    The typical step is the smallest positive step seen so far. A gap found before a smaller
    step showed up is counted too (the counts are kept per step size and evaluated on read).
    Steps <= 0 (duplicate stamps, a plant reset) are no gaps; they are counted as `resets`.
    """

    _MAX_STEP_SIZES = 4096

    def __init__(self) -> None:
        self._steps: Counter[int] = Counter()
        self._last: int | None = None
        self.min_step: int | None = None
        self.resets = 0

    def add(self, stamp: int) -> int | None:
        """Take the next stamp; return the step [ns] if it is a gap now, else None."""
        last, self._last = self._last, stamp
        if last is None:
            return None
        step = stamp - last
        if step <= 0:
            self.resets += 1
            return None
        self._steps[step] += 1
        if self.min_step is None or step < self.min_step:
            self.min_step = step
        if len(self._steps) > self._MAX_STEP_SIZES:
            self._prune()
        return step if self._is_gap(step) else None

    def _is_gap(self, step: int) -> bool:
        return self.min_step is not None and 2 * step > 3 * self.min_step

    def _prune(self) -> None:
        # Keep memory bounded when steps jitter: merge the non-gap step sizes into one.
        assert self.min_step is not None
        regular = sum(n for s, n in self._steps.items() if not self._is_gap(s))
        self._steps = Counter({s: n for s, n in self._steps.items() if self._is_gap(s)})
        self._steps[self.min_step] += regular

    @property
    def gaps(self) -> int:
        """Number of steps longer than 1.5x the smallest step."""
        return sum(n for s, n in self._steps.items() if self._is_gap(s))

    @property
    def missing(self) -> int:
        """Estimated number of messages missing in the gaps (step / smallest step - 1 each)."""
        if self.min_step is None:
            return 0
        return sum(n * (round(s / self.min_step) - 1)
                   for s, n in self._steps.items() if self._is_gap(s))


# -- message types --------------------------------------------------------------------------
def _share_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return [Path(p) / 'share' for p in (*prefixes, sys.prefix)]


def _name_references(fielddefs: Any) -> Iterable[str]:
    """Names of the message types the fields of one message refer to."""
    def walk(node: Any) -> Iterable[str]:
        kind, detail = node
        if kind == Nodetype.NAME:
            yield detail
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            yield from walk(detail[0])
    for _, node in fielddefs[1]:
        yield from walk(node)


def register_type(typestore: Any, msgtype: str) -> None:
    """
    Make sure `typestore` knows `msgtype` ('pkg/msg/Name'), with every type it refers to.

    Types the Jazzy store lacks are read from `share/<pkg>/msg/<Name>.msg` of the ament
    prefixes (and this Python's prefix). Raises TypesysError if a definition is not found.
    """
    todo = [msgtype]
    while todo:
        name = todo.pop()
        if name in typestore.fielddefs:
            continue
        package, _, short = name.partition('/msg/')
        for share in _share_dirs():
            path = share / package / 'msg' / f'{short}.msg'
            if path.is_file():
                types = get_types_from_msg(path.read_text(), name)
                typestore.register(types)
                todo.extend(_name_references(types[name]))
                break
        else:
            raise TypesysError(f"message type '{name}' is unknown (no {package}/msg/{short}.msg"
                               f' in the ament prefixes)')


# -- the writer -----------------------------------------------------------------------------
@dataclass(frozen=True)
class _Topic:
    name: str
    msgtype: str
    qos: tuple[Qos, ...]


_STOP = object()


class BagWriter:
    """
    A rosbag2 bag (version 9, MCAP) written by a thread of its own; nothing is dropped.

    `add_topic` and `write` only queue work and return at once; they may be called from any
    one thread. `close` writes what is queued, closes the bag (MCAP summary and footer,
    `metadata.yaml`) and returns the number of messages written per topic. The output
    directory must not exist (`rosbags.rosbag2.WriterError` otherwise).
    """

    def __init__(self, path: Path | str, *, chunk_bytes: int = CHUNK_BYTES,
                 flush_period: float = FLUSH_PERIOD) -> None:
        """Create the bag directory and start the writer thread."""
        self.path = Path(path)
        self.chunk_bytes = int(chunk_bytes)
        self.flush_period = float(flush_period)
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self._types_lock = threading.Lock()
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        storage = self._writer.storage
        #: False if this rosbags version lacks the McapWriter internals used for small chunks.
        self.small_chunks = all(hasattr(storage, a) for a in ('close_chunk', 'chunk', 'bio'))
        self._connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.bytes_written = 0
        self.chunks_closed = 0
        #: The first exception of the writer thread (the bag is then incomplete).
        self.error: BaseException | None = None
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name='bag_writer', daemon=True)
        self._thread.start()

    def check_type(self, msgtype: str) -> None:
        """Raise TypesysError now if `msgtype` cannot be described in the bag."""
        with self._types_lock:
            register_type(self.typestore, msgtype)

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos]) -> None:
        """Queue a connection (topic, type, offered QoS profiles); before its first message."""
        self._queue.put(_Topic(topic, msgtype, tuple(offered_qos)))

    def write(self, topic: str, timestamp: int, data: bytes) -> None:
        """Queue one serialized message of `topic`, stamped `timestamp` [ns]."""
        self._queue.put([(topic, timestamp, data)])

    def write_batch(self, batch: list[tuple[str, int, bytes]]) -> None:
        """Queue (topic, timestamp [ns], serialized data) triples, in order."""
        if batch:
            self._queue.put(batch)

    def pending(self) -> int:
        """Approximate number of queued work items (batches)."""
        return self._queue.qsize()

    def close(self, timeout: float = 3.0) -> dict[str, int]:
        """Write everything queued, close the bag and return the messages per topic."""
        if not self._closed:
            self._closed = True
            self._queue.put(_STOP)
            self._thread.join(timeout)
            if self._thread.is_alive():
                self.error = self.error or TimeoutError('bag writer did not finish in time')
                self._writer.abort()
                return dict(self.counts)
            try:
                self._writer.close()
            except Exception as err:  # the bag stays without footer or metadata.yaml
                self.error = self.error or err
                self._writer.abort()
        return dict(self.counts)

    # -- writer thread --------------------------------------------------------------------
    def _run(self) -> None:
        oldest: float | None = None  # monotonic time of the oldest message not yet flushed
        while True:
            timeout = None if oldest is None else max(0.0, oldest + self.flush_period
                                                      - time.monotonic())
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                item = None
            if item is _STOP:
                return
            if item is not None and self.error is None:
                try:
                    if self._handle(item) and oldest is None:
                        oldest = time.monotonic()
                except Exception as err:  # kept; the node reports it
                    self.error = err
            if oldest is not None and (time.monotonic() - oldest >= self.flush_period
                                       or self._chunk_size() >= self.chunk_bytes):
                self._flush()
                oldest = None

    def _handle(self, item: Any) -> bool:
        if isinstance(item, _Topic):
            with self._types_lock:
                register_type(self.typestore, item.msgtype)
                self._connections[item.name] = self._writer.add_connection(
                    item.name, item.msgtype, typestore=self.typestore,
                    offered_qos_profiles=list(item.qos))
            self.counts.setdefault(item.name, 0)
            return False
        for topic, timestamp, data in item:
            self._writer.write(self._connections[topic], timestamp, data)
            self.counts[topic] += 1
            self.bytes_written += len(data)
            if self._chunk_size() >= self.chunk_bytes:
                self._flush()
        return True

    def _chunk_size(self) -> int:
        return self._writer.storage.chunk.bio.tell() if self.small_chunks else 0

    def _flush(self) -> None:
        """Close the open chunk (if it holds messages) and hand the file to the OS."""
        if not self.small_chunks:
            return
        storage = self._writer.storage
        if storage.chunk.msgs:
            storage.close_chunk()
            self.chunks_closed += 1
        storage.bio.flush()
