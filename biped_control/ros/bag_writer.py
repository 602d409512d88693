"""
The bag writer: a rosbag2 bag (version 9, MCAP storage) written by a thread of its own.

:class:`BagWriter` wraps `rosbags.rosbag2.Writer` in a thread, so that file I/O never blocks
the ROS executor that feeds it; :func:`rosbags_qos` turns a publisher's rclpy `QoSProfile`
(read duck-typed: `.reliability.name`, `.deadline.nanoseconds`, ...) into the `Qos` that the
bag's metadata stores. Pure: no rclpy, so it is tested without DDS.

Small chunks. The rosbags MCAP writer buffers messages in ~1 MiB chunks and writes the
summary, the footer and `metadata.yaml` only on close, so a killed recorder loses its open
chunk. rosbags has no setting for the chunk size; :class:`BagWriter` closes the pending chunk
itself (`McapWriter.close_chunk()`, then flushes the file) once it holds `chunk_bytes` or is
`flush_period` old. After a SIGKILL, a non-seeking MCAP read (`mcap.stream_reader`)
recovers every closed chunk; at most the last `flush_period` of messages is lost.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from rosbags.interfaces import (
    Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from biped_control.ros.bag_types import register_type

#: rosbag2 metadata version written (Jazzy's).
BAG_VERSION = 9
#: Close the open MCAP chunk once it holds this many bytes (rosbags' own limit is 1 MiB).
CHUNK_BYTES = 128 * 1024  # bytes
#: ... or once its oldest message is this old, so a killed recorder loses little.
FLUSH_PERIOD = 0.2  # s


def _qos_time(duration: Any) -> QosTime:
    sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
    return QosTime(sec=sec, nsec=nsec)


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
