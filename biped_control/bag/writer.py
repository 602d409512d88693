"""
The bag writer: a rosbag2 bag (version 9, MCAP storage) written by a thread of its own.

:class:`BagWriter` feeds :class:`biped_control.bag.mcap_file.McapFileWriter` from a thread,
so that file I/O never blocks the ROS executor that feeds it; :func:`rosbags_qos` turns a
publisher's rclpy `QoSProfile` (read duck-typed: `.reliability.name`,
`.deadline.nanoseconds`, ...) into the `Qos` that the bag's metadata stores. Pure: no rclpy,
so it is tested without DDS.

Order. Messages pass :class:`biped_control.bag.reorder.LogTimeOrder`, so the file's log
times never go back although the recorder hands them over a topic's batch at a time.

Little is lost. The open chunk is written once it holds `chunk_bytes` or is `flush_period`
old; what a SIGKILL can take is the reorder window plus the flush period (0.4 s with the
defaults). `biped_bag reindex` finishes such a file in place.

Write errors. The first OSError (a full disk) stops the writing at once: the file is cut
back to its complete chunks and finished in place, everything queued after is dropped (memory
stays bounded) and :attr:`BagWriter.error` says what happened, in one line. The room that
finishing needs (the summary grows with the chunks, then `metadata.yaml`) is held from the
start in a reserve file, `RESERVE_FILE`, grown with the chunk count and deleted to finish, so a
disk that fills up still gets a readable bag.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any, Sequence

import yaml
from rosbags.interfaces import (
    Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_typestore

from biped_control.bag import metadata as bag_metadata, reindex
from biped_control.bag.mcap_file import McapFileWriter, finish_file
from biped_control.bag.reorder import REORDER_WINDOW, LogTimeOrder
from biped_control.bag.message_types import message_definition, register_type

#: rosbag2 metadata version written (Jazzy's).
BAG_VERSION = bag_metadata.BAG_VERSION
#: Write the open MCAP chunk once it holds this many bytes.
CHUNK_BYTES = 128 * 1024  # bytes
#: ... or once its oldest message is this old, so a killed recorder loses little.
FLUSH_PERIOD = 0.2  # s
#: Longest wait of the writer thread for work before it releases and flushes [s].
_TICK = 0.02
_LIBRARY = f'biped_control bag_writer (mcap {version("mcap")})'
#: The space reserve in the bag directory (deleted on close; by `biped_bag reindex` if left).
RESERVE_FILE = reindex.RESERVE_FILE
#: Reserve kept: a base for metadata.yaml and the fixed records, and room per chunk index.
_RESERVE_BASE = 64 * 1024     # bytes
_RESERVE_PER_CHUNK = 256      # bytes, more than one chunk index with its per-channel offsets


class _SpaceReserve:
    """A file holding disk space for the end of the bag, grown ahead of need."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.size = 0
        self.ensure(0)

    def ensure(self, chunks: int) -> None:
        """Hold room for the summary of `chunks` chunks (OSError if the disk is full)."""
        need = _RESERVE_BASE + _RESERVE_PER_CHUNK * chunks
        if need > self.size:
            size = 2 * need
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT, 0o644)
            try:
                os.posix_fallocate(fd, 0, size)
            finally:
                os.close(fd)
            self.size = size

    def release(self) -> None:
        """Give the room back (before the end of the bag is written)."""
        self.path.unlink(missing_ok=True)
        self.size = 0


class BagExistsError(FileExistsError):
    """The output directory exists already; a bag is never written over anything."""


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


def describe_error(error: BaseException, path: Path) -> str:
    """One line for a write error: the file and the reason ('no space left on device')."""
    if isinstance(error, OSError) and error.strerror:
        return f'{getattr(error, "filename", None) or path}: {error.strerror.lower()}'
    return f'{path}: {error}'


@dataclass(frozen=True)
class _Topic:
    name: str
    msgtype: str
    qos: tuple[Qos, ...]


@dataclass(frozen=True)
class _Clock:
    samples: tuple[tuple[int, int], ...]


_STOP = object()


class BagWriter:
    """
    A rosbag2 bag (version 9, MCAP) written by a thread of its own; nothing is dropped.

    `add_topic`, `write_batch` and `clock` only queue work and return at once; they may be
    called from any one thread. `close` writes what is queued, closes the bag (MCAP summary
    and footer, `metadata.yaml`) and returns the number of messages written per topic. The
    output directory must not exist (:class:`BagExistsError` otherwise).
    """

    def __init__(self, path: Path | str, *, chunk_bytes: int = CHUNK_BYTES,
                 flush_period: float = FLUSH_PERIOD, reorder_window: float = REORDER_WINDOW,
                 sim_time: bool = False) -> None:
        """Create the bag directory and its MCAP file, and start the writer thread."""
        self.path = Path(path)
        self.chunk_bytes = int(chunk_bytes)
        self.flush_period = float(flush_period)
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self._types_lock = threading.Lock()
        try:
            self.path.mkdir(parents=True)
        except FileExistsError:
            raise BagExistsError(f'{self.path} exists already, not overwriting') from None
        self.file_name = f'{self.path.name}.mcap'
        self._reserve = _SpaceReserve(self.path / RESERVE_FILE)
        self._file = McapFileWriter(self.path / self.file_name, _LIBRARY)
        self._order = LogTimeOrder(int(reorder_window * 1e9), sim_time)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.bytes_written = 0
        self.chunks_closed = 0
        #: The first exception of the writer thread (the bag then ends where it failed).
        self.error: BaseException | None = None
        #: Whether the bag was finished (summary, metadata.yaml) after the error.
        self.salvaged = False
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name='bag_writer', daemon=True)
        self._thread.start()

    @property
    def late(self) -> int:
        """Messages logged after their own time to keep the file in log-time order."""
        return self._order.late

    @property
    def counts(self) -> dict[str, int]:
        """Messages per topic in the file's complete chunks."""
        index = self._file.index
        return {topic: index.counts.get(cid, 0) for topic, cid in self._channels.items()}

    def error_text(self) -> str:
        """Describe the first error in one line: the file and the reason ('' if none)."""
        if self.error is None:
            return ''
        return describe_error(self.error, self.path / self.file_name)

    def check_type(self, msgtype: str) -> None:
        """Raise TypesysError now if `msgtype` cannot be described in the bag."""
        with self._types_lock:
            register_type(self.typestore, msgtype)

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos]) -> None:
        """Queue a connection (topic, type, offered QoS profiles); before its first message."""
        self._queue.put(_Topic(topic, msgtype, tuple(offered_qos)))

    def write_batch(self, batch: list[tuple[str, int, int, bytes]]) -> None:
        """Queue (topic, receive time [ns], publish time [ns], serialized data) in order."""
        if batch:
            self._queue.put(batch)

    def clock(self, samples: list[tuple[int, int]]) -> None:
        """Queue /clock samples (receive time [ns, wall], sim time [ns]) for sim log times."""
        if samples:
            self._queue.put(_Clock(tuple(samples)))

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
                self._file.abort()
        return self.counts

    # -- writer thread --------------------------------------------------------------------
    def _run(self) -> None:
        last_flush = time.monotonic()
        while True:
            try:
                item = self._queue.get(timeout=_TICK)
            except queue.Empty:
                item = None
            if self.error is not None:   # stopped: drop what comes, keep memory bounded
                if item is _STOP:
                    return
                continue
            try:
                if item is _STOP:
                    self._write(self._order.release(None))
                    self._finish()
                    return
                if item is not None:
                    self._take(item)
                self._write(self._order.release(time.time_ns()))
                if (self._file.pending_bytes >= self.chunk_bytes
                        or time.monotonic() - last_flush >= self.flush_period):
                    self._flush()
                    last_flush = time.monotonic()
            except Exception as err:  # kept; the node reports it and stops
                self._fail(err)
                if item is _STOP:
                    return

    def _take(self, item: Any) -> None:
        if isinstance(item, _Topic):
            self._add_channel(item)
        elif isinstance(item, _Clock):
            for received, sim_ns in item.samples:
                self._order.add_clock(received, sim_ns)
        else:
            for topic, received, published, data in item:
                self._order.add(topic, received, published, data)

    def _add_channel(self, topic: _Topic) -> None:
        if topic.name in self._channels:
            return
        with self._types_lock:
            register_type(self.typestore, topic.msgtype)
            if topic.msgtype not in self._schemas:
                msgdef = message_definition(self.typestore, topic.msgtype)
                self._schemas[topic.msgtype] = self._file.add_schema(
                    topic.msgtype, 'ros2msg', msgdef.encode())
            type_hash = self.typestore.hash_rihs01(topic.msgtype)
        qos = yaml.safe_dump(dump_qos_v9(list(topic.qos)), sort_keys=False).strip()
        self._channels[topic.name] = self._file.add_channel(
            topic.name, self._schemas[topic.msgtype],
            {bag_metadata.QOS_KEY: qos, bag_metadata.TYPE_HASH_KEY: type_hash})

    def _write(self, messages: list[tuple[str, int, int, bytes]]) -> None:
        file = self._file
        for topic, log_time, published, data in messages:
            file.add_message(self._channels[topic], log_time, published, data)
            self.bytes_written += len(data)
            if file.pending_bytes >= self.chunk_bytes:
                self._flush()

    def _flush(self) -> None:
        if self._file.pending_bytes:
            self._reserve.ensure(len(self._file.index.chunk_indexes) + 1)
            self._file.flush()
            self.chunks_closed += 1

    def _information(self) -> dict[str, Any]:
        return bag_metadata.bag_metadata(self._file.index, self.file_name)

    def _finish(self) -> None:
        self._flush()
        self._reserve.release()
        information = self._information()
        self._file.close({'serialized_metadata': bag_metadata.dump(information)})
        bag_metadata.write_metadata(self.path, information)

    def _fail(self, error: BaseException) -> None:
        """Stop writing: keep the error, finish the file's complete part if there is room."""
        self.error = error
        self._file.abort()
        self._reserve.release()
        try:
            information = self._information()
            finish_file(self.path / self.file_name, self._file.index,
                        {'serialized_metadata': bag_metadata.dump(information)})
            bag_metadata.write_metadata(self.path, information)
            self.salvaged = True
        except OSError:
            pass
