"""
The MCAP file of a rosbag2 bag: written chunk by chunk, finished or reindexed in place.

A bag's file is an MCAP data section (header, then chunks each followed by its message
indexes) and a summary section (schemas, channels, chunk indexes, statistics) that seeking
readers such as rosbags need. :class:`McapFileWriter` keeps the summary's contents in memory
while it writes and appends them on close. The data section alone is a valid prefix, so a
file whose writer died (SIGKILL, a full disk) still holds every chunk written before:
:func:`scan` rebuilds the summary's contents from those chunks and :func:`finish_file`
appends it,
keeping every byte of the complete chunks where it is and cutting only an incomplete tail.

The file follows the MCAP `ros2` profile as rosbag2 0.26 (Jazzy) writes it: CDR messages,
`ros2msg` schemas named `pkg/msg/Type`, channel metadata `offered_qos_profiles` (YAML) and
`topic_type_hash` (RIHS01), and a `rosbag2` metadata record holding the bag's metadata.
Chunks are uncompressed. Pure: no rclpy.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, MessageIndex, Metadata,
    MetadataIndex, Schema, Statistics, SummaryOffset)

MAGIC = b'\x89MCAP0\r\n'
PROFILE = 'ros2'
_RECORD_HEAD = struct.Struct('<BQ')       # opcode, content length
_MESSAGE_HEAD = struct.Struct('<HIQQ')    # channel id, sequence, log time, publish time


class McapError(ValueError):
    """The file is not an MCAP file this package can read; the message says why."""


@dataclass
class FileIndex:
    """What the summary section lists, for the complete chunks of the data section."""

    library: str = ''
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)     # messages per channel id
    start: int | None = None     # smallest log time [ns]
    end: int | None = None       # largest log time [ns]
    data_end: int = 0            # offset just after the last complete record group
    #: Message indexes rebuilt for a last chunk whose own were cut off, written at data_end.
    tail: bytes = b''

    def add_times(self, start: int, end: int) -> None:
        """Widen the log-time range by [start, end] [ns]."""
        self.start = start if self.start is None else min(self.start, start)
        self.end = end if self.end is None else max(self.end, end)

    @property
    def message_count(self) -> int:
        """Messages in the complete chunks."""
        return sum(self.counts.values())


def _record_bytes(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


class McapFileWriter:
    """
    Writes one MCAP file; records go into a pending chunk that :meth:`flush` writes out.

    Every write to the file is one chunk group (chunk + message indexes, or loose schema and
    channel records) and updates :attr:`index` only once it is on the file, so after an
    OSError the file holds exactly the groups :attr:`index` lists, up to
    ``index.data_end`` (the failed group is cut off again).
    """

    def __init__(self, path: Path, library: str) -> None:
        """Create `path` (it must not exist) and write the magic and the header."""
        self.path = Path(path)
        # Unbuffered: a failed write leaves nothing behind in a buffer to be retried later.
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.index = FileIndex(library=library)
        self._pending = bytearray()
        self._pending_schemas: list[Schema] = []
        self._pending_channels: list[Channel] = []
        self._message_index: dict[int, list[tuple[int, int]]] = {}
        self._chunk_times: tuple[int, int] | None = None
        self._write_group(MAGIC + _record_bytes(Header(profile=PROFILE, library=library)))

    @property
    def pending_bytes(self) -> int:
        """Bytes of records waiting in the pending chunk."""
        return len(self._pending)

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a schema (written with the next chunk); return its id."""
        schema = Schema(id=len(self.index.schemas) + len(self._pending_schemas) + 1,
                        name=name, encoding=encoding, data=data)
        self._pending += _record_bytes(schema)
        self._pending_schemas.append(schema)
        return schema.id

    def add_channel(self, topic: str, schema_id: int, metadata: dict[str, str]) -> int:
        """Add a CDR channel of schema `schema_id` (written with the next chunk); its id."""
        channel = Channel(id=len(self.index.channels) + len(self._pending_channels) + 1,
                          topic=topic, message_encoding='cdr', metadata=dict(metadata),
                          schema_id=schema_id)
        self._pending += _record_bytes(channel)
        self._pending_channels.append(channel)
        return channel.id

    def add_message(self, channel_id: int, log_time: int, publish_time: int,
                    data: bytes) -> None:
        """Add one serialized message to the pending chunk."""
        # A Message record, packed here: the per-message path of a recording.
        pending = self._pending
        self._message_index.setdefault(channel_id, []).append((log_time, len(pending)))
        pending += _RECORD_HEAD.pack(Opcode.MESSAGE, _MESSAGE_HEAD.size + len(data))
        pending += _MESSAGE_HEAD.pack(channel_id, 0, log_time, publish_time)
        pending += data
        times = self._chunk_times
        self._chunk_times = ((log_time, log_time) if times is None else
                             (min(times[0], log_time), max(times[1], log_time)))

    def flush(self) -> None:
        """Write the pending records as one chunk group; OSError leaves the file as before."""
        if not self._pending:
            return
        records = bytes(self._pending)
        self._pending = bytearray()
        start = self.index.data_end
        if self._chunk_times is None:  # schemas and channels only: loose records
            self._write_group(records)
        else:
            chunk = Chunk(compression='', data=records,
                          message_start_time=self._chunk_times[0],
                          message_end_time=self._chunk_times[1],
                          uncompressed_crc=zlib.crc32(records), uncompressed_size=len(records))
            chunk_bytes = _record_bytes(chunk)
            offsets, index_bytes = {}, bytearray()
            for channel_id, entries in self._message_index.items():
                offsets[channel_id] = start + len(chunk_bytes) + len(index_bytes)
                index_bytes += _record_bytes(MessageIndex(channel_id=channel_id,
                                                          records=entries))
            self._write_group(chunk_bytes + bytes(index_bytes))
            self.index.chunk_indexes.append(ChunkIndex(
                message_start_time=chunk.message_start_time,
                message_end_time=chunk.message_end_time, chunk_start_offset=start,
                chunk_length=len(chunk_bytes), message_index_offsets=offsets,
                message_index_length=len(index_bytes), compression='',
                compressed_size=len(records), uncompressed_size=len(records)))
            for channel_id, entries in self._message_index.items():
                self.index.counts[channel_id] = self.index.counts.get(channel_id, 0) + len(
                    entries)
            self.index.add_times(*self._chunk_times)
        for schema in self._pending_schemas:
            self.index.schemas[schema.id] = schema
        for channel in self._pending_channels:
            self.index.channels[channel.id] = channel
            self.index.counts.setdefault(channel.id, 0)
        self._pending_schemas, self._pending_channels = [], []
        self._message_index, self._chunk_times = {}, None

    def _write_group(self, data: bytes) -> None:
        """Write `data` at ``index.data_end``; on OSError cut the file back and re-raise."""
        try:
            _write_all(self._fd, data)
        except OSError:
            _cut(self._fd, self.index.data_end)
            raise
        self.index.data_end += len(data)

    def close(self, metadata: dict[str, str] | None = None) -> None:
        """
        Write the pending chunk, then the end of the file (see :func:`finish_bytes`); close.

        On OSError the file is cut back to its complete chunks and closed: :func:`scan` and
        :func:`finish_file` can finish it once there is room.
        """
        try:
            self.flush()
            self._write_group(finish_bytes(self.index, metadata))
        finally:
            self.abort()

    def abort(self) -> None:
        """Close the file as it stands: it keeps its complete chunks (see :func:`scan`)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _cut(fd: int, offset: int) -> None:
    """Truncate the file at `offset` and continue writing there (best effort)."""
    try:
        os.ftruncate(fd, offset)
        os.lseek(fd, offset, os.SEEK_SET)
    except OSError:
        pass


def finish_file(path: Path, index: FileIndex, metadata: dict[str, str] | None) -> None:
    """Cut the file at ``index.data_end`` and append the end that `index` lists."""
    fd = os.open(path, os.O_WRONLY)
    try:
        _cut(fd, index.data_end)
        _write_all(fd, finish_bytes(index, metadata))
    except OSError:
        _cut(fd, index.data_end)
        raise
    finally:
        os.close(fd)


def finish_bytes(index: FileIndex, metadata: dict[str, str] | None) -> bytes:
    """
    Return the end of the file that `index` lists, to be written at ``index.data_end``.

    A `rosbag2` metadata record with `metadata` (if given), the data end, the summary
    section (schemas, channels, chunk indexes, metadata index, statistics), the summary
    offsets, the footer and the closing magic.
    """
    offset = index.data_end
    out = bytearray(index.tail)
    metadata_index = None
    if metadata is not None:
        record = _record_bytes(Metadata(name='rosbag2', metadata=metadata))
        metadata_index = MetadataIndex(offset=offset + len(out), length=len(record),
                                       name='rosbag2')
        out += record
    out += _record_bytes(DataEnd(data_section_crc=0))
    summary_start = offset + len(out)
    groups = []
    for opcode, records in ((Opcode.SCHEMA, list(index.schemas.values())),
                            (Opcode.CHANNEL, list(index.channels.values())),
                            (Opcode.CHUNK_INDEX, index.chunk_indexes),
                            (Opcode.METADATA_INDEX, [metadata_index] if metadata_index else []),
                            (Opcode.STATISTICS, [_statistics(index, metadata_index)])):
        if records:
            group_start = offset + len(out)
            for record in records:
                out += _record_bytes(record)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=group_start,
                                        group_length=offset + len(out) - group_start))
    summary_offset_start = offset + len(out)
    for group in groups:
        out += _record_bytes(group)
    footer_head = _RECORD_HEAD.pack(Opcode.FOOTER, 20) + struct.pack(
        '<QQ', summary_start, summary_offset_start)
    crc = zlib.crc32(bytes(out[summary_start - offset:]) + footer_head)
    out += _record_bytes(Footer(summary_start=summary_start,
                                summary_offset_start=summary_offset_start, summary_crc=crc))
    out += MAGIC
    return bytes(out)


def _statistics(index: FileIndex, metadata_index: MetadataIndex | None) -> Statistics:
    return Statistics(
        attachment_count=0, channel_count=len(index.channels),
        channel_message_counts={cid: index.counts.get(cid, 0) for cid in index.channels},
        chunk_count=len(index.chunk_indexes), message_count=index.message_count,
        message_start_time=index.start or 0, message_end_time=index.end or 0,
        metadata_count=1 if metadata_index else 0, schema_count=len(index.schemas))


def _read_record(buffer: memoryview, offset: int) -> tuple[int, memoryview, int] | None:
    """(opcode, content, next offset) of the record at `offset`, None if it is cut short."""
    if offset + _RECORD_HEAD.size > len(buffer):
        return None
    opcode, length = _RECORD_HEAD.unpack_from(buffer, offset)
    start = offset + _RECORD_HEAD.size
    if start + length > len(buffer):
        return None
    return opcode, buffer[start:start + length], start + length


def _stream(content: memoryview) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(bytes(content)))


def _chunk_contents(chunk: Chunk, index: FileIndex) -> dict[int, list[tuple[int, int]]] | None:
    """Read a chunk's schemas and channels into `index`; its message index, or None."""
    if chunk.compression == '':
        records = memoryview(chunk.data)
    elif chunk.compression == 'zstd':
        import zstandard
        records = memoryview(zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size))
    else:
        raise McapError(f'chunks compressed with {chunk.compression!r} are not supported')
    entries: dict[int, list[tuple[int, int]]] = {}
    offset = 0
    while offset < len(records):
        start = offset
        record = _read_record(records, offset)
        if record is None:
            return None
        opcode, content, offset = record
        if opcode == Opcode.MESSAGE:
            channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(content)
            entries.setdefault(channel_id, []).append((log_time, start))
        else:
            _index_definition(opcode, content, index)
    return entries


def _index_definition(opcode: int, content: memoryview, index: FileIndex) -> None:
    """Add a schema or channel record to `index` (a channel starts with no messages)."""
    if opcode == Opcode.SCHEMA:
        schema = Schema.read(_stream(content))
        index.schemas[schema.id] = schema
    elif opcode == Opcode.CHANNEL:
        channel = Channel.read(_stream(content))
        index.channels[channel.id] = channel
        index.counts.setdefault(channel.id, 0)


def scan(path: Path) -> FileIndex:
    """
    Rebuild the summary's contents from the complete chunk groups of an MCAP file.

    Reads the data section record by record and stops at the data end, at the first
    record cut short (what a killed writer leaves); a last chunk whose message indexes were
    cut off is kept with indexes rebuilt (``tail``). ``data_end`` is where the complete part
    ends. McapError if `path` is not an MCAP file.
    """
    with Path(path).open('rb') as stream:
        data = memoryview(stream.read())
    if bytes(data[:len(MAGIC)]) != MAGIC:
        raise McapError(f'{path}: not an MCAP file (no MCAP magic)')
    index = FileIndex(data_end=len(MAGIC))
    offset = len(MAGIC)
    while (record := _read_record(data, offset)) is not None:
        opcode, content, after = record
        if opcode == Opcode.DATA_END:
            break
        if opcode == Opcode.CHUNK:
            group = _chunk_group(data, offset, content, after, index)
            if group is None:
                break
            after = group
        elif opcode == Opcode.HEADER:
            index.library = Header.read(_stream(content)).library
        else:
            _index_definition(opcode, content, index)
        # Other records (metadata, attachments) are kept as they are.
        offset = index.data_end = after
        if index.tail:      # the last chunk, its message indexes rebuilt
            break
    return index


def _chunk_group(data: memoryview, offset: int, content: memoryview, after: int,
                 index: FileIndex) -> int | None:
    """Add the chunk at `offset` and its message indexes to `index`; the group's end."""
    chunk = Chunk.read(_stream(content))
    known = (dict(index.schemas), dict(index.channels))
    entries = _chunk_contents(chunk, index)
    if entries is None:
        index.schemas, index.channels = known
        return None
    counts = {channel_id: len(found) for channel_id, found in entries.items()}
    offsets: dict[int, int] = {}
    end = after
    while (record := _read_record(data, end)) is not None and record[0] == Opcode.MESSAGE_INDEX:
        offsets[MessageIndex.read(_stream(record[1])).channel_id] = end
        end = record[2]
    if set(offsets) != set(counts):
        if record is not None:   # something else follows: not a cut tail, not ours to mend
            index.schemas, index.channels = known
            return None
        # The file ends inside this chunk's message indexes: rebuild them after the chunk.
        offsets, tail = {}, bytearray()
        for channel_id, found in entries.items():
            offsets[channel_id] = after + len(tail)
            tail += _record_bytes(MessageIndex(channel_id=channel_id, records=found))
        index.tail, end = bytes(tail), after
    index.chunk_indexes.append(ChunkIndex(
        message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
        chunk_start_offset=offset, chunk_length=after - offset,
        message_index_offsets=offsets, message_index_length=(end - after) or len(index.tail),
        compression=chunk.compression, compressed_size=len(chunk.data),
        uncompressed_size=chunk.uncompressed_size))
    for channel_id in index.channels:
        index.counts.setdefault(channel_id, 0)
    for channel_id, count in counts.items():
        index.counts[channel_id] = index.counts.get(channel_id, 0) + count
    if counts:
        index.add_times(chunk.message_start_time, chunk.message_end_time)
    return end


def is_finished(path: Path) -> bool:
    """Whether the file ends with a footer and the magic (a seeking reader can open it)."""
    size = path.stat().st_size
    footer_size = _RECORD_HEAD.size + 20
    if size < len(MAGIC) * 2 + footer_size:
        return False
    with path.open('rb') as stream:
        stream.seek(size - len(MAGIC) - footer_size)
        tail = stream.read()
    return tail[-len(MAGIC):] == MAGIC and tail[0] == Opcode.FOOTER
