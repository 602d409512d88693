"""
The floating base's per-state messages in CDR form, their numbers read and written in place.

The floating state's side messages (nav_msgs/Odometry, geometry_msgs/WrenchStamped) and the
controller's `zmp` and `support_polygon` have no float64[] arrays for
:class:`~biped_control.ros.serialized.SerializedMessage`: their numbers are scalar fields
(``pose.pose.position.x`` ...). But their layout is as fixed: with the same frame_id strings
(and, for a polygon, the same number of points) every number sits at the same byte offset.
:class:`FixedLayout` serialises a template once (rosbags' encoder, padding zeroed, as
:func:`~biped_control.ros.serialized.cdr_bytes`), finds where named blocks of consecutive
float fields and the stamp lie by writing sentinel values into them, and then

- writes: numpy views on those blocks receive a step's numbers, :attr:`FixedLayout.data` is
  the message to publish (the bytes Fast DDS sends for the same message object);
- reads: :meth:`FixedLayout.read` recognises bytes of the template's layout (the same length
  and the same strings at the same places: Fast DDS leaves the padding of a published message
  object as its buffer held it, so padding is not compared) and returns read-only views on
  their blocks, without building a message object. Fields outside the blocks other than the
  strings (an Odometry's covariances) are not read, so only templates whose readers ignore
  them, and without sequences, are read this way.
"""

from __future__ import annotations

import copy
import struct
import sys
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time

from biped_control.ros.serialized import cdr_bytes

_STAMP = struct.Struct('<iI')
_STAMP_SENTINEL = (0x1BADB002, 0x0D15EA5E)
_LENGTH = struct.Struct('<I')
#: numpy dtypes of the float fields a block may hold.
_DTYPES = {'double': np.float64, 'float': np.float32}


def _parent(msg: Any, path: str) -> tuple[Any, str]:
    """Return (holder, field) of a dotted path; a number indexes a sequence ('points.3.x')."""
    *parents, name = path.split('.')
    for parent in parents:
        msg = msg[int(parent)] if parent.isdigit() else getattr(msg, parent)
    return msg, name


def _field_type(msg: Any, path: str) -> str:
    holder, name = _parent(msg, path)
    return holder.get_fields_and_field_types()[name]


def _sentinel(index: int, dtype: type) -> float:
    """Return a value that occurs nowhere else in the template (checked when located)."""
    if dtype is np.float32:
        return 1000.0 * (index + 1) + 0.375       # exact in float32
    return 1e6 * (index + 1) + 0.123456789012345


def _locate(buffer: bytes, pattern: bytes, what: str) -> int:
    offset = buffer.find(pattern)
    if offset < 0 or buffer.rfind(pattern) != offset:
        raise ValueError(f'{what}: not found exactly once in the serialized template')
    return offset


def _strings_and_sequences(msg: Any) -> tuple[list[str], bool]:
    """Return the string fields' values of `msg` (recursively) and whether it has sequences."""
    strings: list[str] = []
    sequences = False
    for name, field_type in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if field_type == 'string':
            strings.append(value)
        elif field_type.startswith('sequence<'):
            sequences = True
        elif hasattr(value, 'get_fields_and_field_types'):
            inner, inner_sequences = _strings_and_sequences(value)
            strings += inner
            sequences = sequences or inner_sequences
    return strings, sequences


class FixedLayout:
    """One message layout in CDR form: views on its float blocks and its stamp."""

    def __init__(self, template: Any, blocks: dict[str, tuple[str, ...]],
                 stamp: str = 'header.stamp') -> None:
        """
        Serialise `template` and locate each block's fields and the Time `stamp`.

        `blocks` names tuples of dotted paths of float64 (or all float32) fields, consecutive
        on the wire (e.g. ``('point.x', 'point.y', 'point.z')``); `stamp` is the dotted
        path of a builtin_interfaces/Time field. Every other field keeps the template's
        value; the blocks and the stamp start at zero.
        """
        if sys.byteorder != 'little':
            raise NotImplementedError('FixedLayout needs a little-endian host')
        msg = copy.deepcopy(template)
        sentinels: dict[str, np.ndarray] = {}
        count = 0
        for name, paths in blocks.items():
            kinds = {_field_type(msg, path) for path in paths}
            if len(kinds) != 1 or next(iter(kinds)) not in _DTYPES:
                raise ValueError(f'{name}: expected fields of one float type, got {kinds}')
            dtype = _DTYPES[kinds.pop()]
            values = np.array([_sentinel(count + i, dtype) for i in range(len(paths))], dtype)
            for path, value in zip(paths, values):
                holder, field = _parent(msg, path)
                setattr(holder, field, float(value))
            sentinels[name] = values
            count += len(paths)
        holder, field = _parent(msg, stamp)
        setattr(holder, field, Time(sec=_STAMP_SENTINEL[0], nanosec=_STAMP_SENTINEL[1]))
        serialized = cdr_bytes(msg)
        # 4 bytes of slack in front: the payload after the 4-byte encapsulation header, and so
        # every float64, lies on an 8-byte boundary.
        storage = np.zeros(len(serialized) + 4, dtype=np.uint8)
        self._buffer = buffer = storage[4:]
        buffer[:] = np.frombuffer(serialized, dtype=np.uint8)
        #: (byte offset, dtype, length) of each block, by name.
        self._blocks: dict[str, tuple[int, type, int]] = {}
        #: Writable views of the blocks in the buffer, by name.
        self.blocks: dict[str, np.ndarray] = {}
        for name, values in sentinels.items():
            offset = _locate(serialized, values.tobytes(), name)
            self._blocks[name] = (offset, values.dtype.type, values.size)
            self.blocks[name] = buffer[offset:offset + values.nbytes].view(values.dtype)
            self.blocks[name][:] = 0.0
        self._stamp_offset = _locate(serialized, _STAMP.pack(*_STAMP_SENTINEL), stamp)
        self.set_stamp_ns(0)
        strings, self._sequences = _strings_and_sequences(template)
        #: Byte ranges that must equal the template's in a message read: the encapsulation
        #: (little-endian plain CDR) and its strings.
        self._strings = [(0, 2, serialized[:2])]
        for text in strings:
            encoded = _LENGTH.pack(len(text.encode()) + 1) + text.encode() + b'\0'
            offset = _locate(serialized, encoded, repr(text))
            self._strings.append((offset, offset + len(encoded), encoded))
        self._size = len(serialized)

    def set_stamp_ns(self, nanoseconds: int) -> None:
        """Write the stamp from integer nanoseconds."""
        _STAMP.pack_into(self._buffer, self._stamp_offset, *divmod(nanoseconds, 1_000_000_000))

    @property
    def data(self) -> bytes:
        """The serialized message as it stands, for ``Publisher.publish``."""
        return self._buffer.tobytes()

    def read(self, data: bytes) -> tuple[int, dict[str, np.ndarray]] | None:
        """
        Return (stamp [ns], read-only views of the blocks by name) of `data`, or None.

        None when `data` does not have the template's layout (another length, other strings):
        such a message must be deserialized the general way.
        """
        if self._sequences:
            raise TypeError('FixedLayout: a template with sequences is only written')
        if len(data) != self._size:
            return None
        for start, end, encoded in self._strings:
            if data[start:end] != encoded:
                return None
        sec, nanosec = _STAMP.unpack_from(data, self._stamp_offset)
        return (sec * 1_000_000_000 + nanosec,
                {name: np.frombuffer(data, dtype, size, offset)
                 for name, (offset, dtype, size) in self._blocks.items()})
