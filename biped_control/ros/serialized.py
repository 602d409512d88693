"""
Messages kept in their serialized (CDR) form and updated in place, for per-step publishing.

rclpy's ``publish`` of a message object converts it field by field into its C struct and
serialises that, several times the cost of publishing the same message as bytes
(bench/RESULTS.md). A per-step message keeps its layout from step to step (the same
names, the same array lengths, the same frame_id), so only numbers change, at fixed places
in its CDR buffer. :class:`SerializedMessage` serialises a template once, finds where its
float64 arrays and its stamp lie by writing sentinel values into them, and exposes numpy
views on those places: a step writes its numbers there and publishes
:attr:`SerializedMessage.data`. :class:`SerializedLayout` is the reading side: it recognises
bytes with a template's layout (a message from such a writer) by comparing every byte but
the numbers, and reads the numbers in place, without building a message object.

The template is serialised with rosbags' CDR encoder, not `rclpy.serialization`: rclpy's
returns the buffer padded to a multiple of 8 bytes with uninitialised padding (a JointState
whose last array is empty gets 4 stray bytes at its end, which strict readers such as
rosbags refuse), while rosbags writes the length Fast DDS itself sends for a published
message object, with zeroed padding where Fast DDS leaves whatever its buffer held
(test_serialized.py checks both against a real publish). Zeroed padding also makes the
recorded bytes of two identical runs identical.
"""

from __future__ import annotations

import copy
import struct
import sys
from typing import Any, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from rosbags.typesys import Stores, get_typestore

from biped_control.ros.messages import type_name

#: The CDR encapsulation header of little-endian plain CDR, what rclpy writes on x86/ARM.
_CDR_LE = b'\x00\x01'
_STAMP = struct.Struct('<iI')
_STAMP_SENTINEL = (0x1BADB002, 0x0D15EA5E)
_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
#: numpy dtypes of the primitive element types of ROS 2 sequences and arrays.
_DTYPES = {'double': np.float64, 'float': np.float32, 'int8': np.int8, 'uint8': np.uint8,
           'octet': np.uint8, 'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32,
           'uint32': np.uint32, 'int64': np.int64, 'uint64': np.uint64, 'boolean': np.bool_}


def _element_type(field_type: str) -> str | None:
    """Return the element type of 'sequence<T>', 'sequence<T, N>' or 'T[N]'; else None."""
    if field_type.startswith('sequence<'):
        return field_type[len('sequence<'):-1].split(',')[0]
    if field_type.endswith(']'):
        return field_type[:field_type.index('[')]
    return None


def _to_rosbags(msg: Any) -> Any:
    """Convert an rclpy message object into the equivalent rosbags message, recursively."""
    values = {}
    for name, field_type in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        element = _element_type(field_type)
        if hasattr(value, 'get_fields_and_field_types'):
            values[name] = _to_rosbags(value)
        elif element in _DTYPES:
            values[name] = np.asarray(value, dtype=_DTYPES[element])
        elif element is not None:
            values[name] = [item if isinstance(item, str) else _to_rosbags(item)
                            for item in value]
        else:
            values[name] = value
    return _TYPESTORE.types[type_name(msg)](**values)


def cdr_bytes(msg: Any) -> bytes:
    """Serialise an rclpy message object as Fast DDS sends it (LE CDR; padding zeroed)."""
    return bytes(_TYPESTORE.serialize_cdr(_to_rosbags(msg), type_name(msg)))


def _sentinel(index: int, length: int) -> np.ndarray:
    """Return `length` float64 values that occur nowhere else in a buffer (by construction)."""
    return 1e6 * (index + 1) + np.arange(length) + 0.123456789012345


def _locate(buffer: bytes, pattern: bytes, what: str) -> int:
    offset = buffer.find(pattern)
    if offset < 0 or buffer.rfind(pattern) != offset:
        raise ValueError(f'{what}: not found exactly once in the serialized template')
    return offset


def _resolve(msg: Any, path: str) -> tuple[Any, str]:
    """Return (object, attribute) of a dotted field path such as 'header.stamp'."""
    *parents, name = path.split('.')
    for parent in parents:
        msg = getattr(msg, parent)
    return msg, name


class SerializedMessage:
    """One message in CDR form with writable views on its float64 arrays and its stamp."""

    def __init__(self, template: Any, arrays: Sequence[str] = (),
                 stamp: str | None = None) -> None:
        """
        Serialise `template` and locate the float64[] fields `arrays` and the Time `stamp`.

        `arrays` name fields of `template` that hold the per-step numbers (their lengths are
        fixed from now on); `stamp` is the dotted path of a builtin_interfaces/Time field
        (e.g. ``'header.stamp'``, ``'clock'``). Every other field keeps the template's value.
        """
        if sys.byteorder != 'little':
            raise NotImplementedError('SerializedMessage needs a little-endian host')
        msg = copy.deepcopy(template)
        sentinels = {}
        for index, name in enumerate(arrays):
            length = len(getattr(msg, name))
            if length == 0:
                raise ValueError(f'{name}: the template array is empty')
            sentinels[name] = _sentinel(index, length)
            setattr(msg, name, sentinels[name].tolist())
        if stamp is not None:
            holder, field = _resolve(msg, stamp)
            setattr(holder, field, Time(sec=_STAMP_SENTINEL[0], nanosec=_STAMP_SENTINEL[1]))
        serialized = cdr_bytes(msg)
        if serialized[:2] != _CDR_LE:
            raise NotImplementedError(f'unexpected CDR encapsulation {serialized[:2]!r}')
        # CDR aligns the payload after its 4-byte encapsulation header: 4 bytes of slack in
        # front put every float64 on an 8-byte boundary (numpy writes aligned data faster).
        storage = np.zeros(len(serialized) + 4, dtype=np.uint8)
        self._buffer = buffer = storage[4:]
        buffer[:] = np.frombuffer(serialized, dtype=np.uint8)
        #: Writable float64 views into the buffer, by field name.
        self.arrays: dict[str, np.ndarray] = {}
        self._array_offsets: dict[str, tuple[int, int]] = {}     # (byte offset, length)
        for name, values in sentinels.items():
            offset = _locate(serialized, values.tobytes(), name)
            self.arrays[name] = buffer[offset:offset + 8 * values.size].view(np.float64)
            self.arrays[name][:] = 0.0
            self._array_offsets[name] = (offset, values.size)
        self._stamp_offset: int | None = None
        if stamp is not None:
            self._stamp_offset = _locate(serialized, _STAMP.pack(*_STAMP_SENTINEL), stamp)
            self.set_stamp(Time())

    def set_stamp(self, stamp: Time) -> None:
        """Write the stamp (sec, nanosec of a builtin_interfaces/Time)."""
        self._pack_stamp(stamp.sec, stamp.nanosec)

    def set_stamp_ns(self, nanoseconds: int) -> None:
        """Write the stamp from integer nanoseconds."""
        self._pack_stamp(*divmod(nanoseconds, 1_000_000_000))

    def _pack_stamp(self, sec: int, nanosec: int) -> None:
        if self._stamp_offset is None:
            raise TypeError('this SerializedMessage was built without a stamp field')
        _STAMP.pack_into(self._buffer, self._stamp_offset, sec, nanosec)

    def text_view(self, text: str) -> memoryview:
        """
        Return a writable view on the bytes of `text`, a string field's template value.

        For a fixed-width text that changes from step to step (a label naming the state a
        command answers): assign as many bytes as it has (a memoryview takes bytes faster
        than a numpy view). `text` must occur exactly once in the serialized template.
        """
        encoded = text.encode()
        offset = _locate(self._buffer.tobytes(), encoded, repr(text))
        return memoryview(self._buffer[offset:offset + len(encoded)])

    @property
    def data(self) -> bytes:
        """The serialized message as it stands, for ``Publisher.publish``."""
        return self._buffer.tobytes()


class SerializedLayout:
    """Recognise and read, in place, messages serialized with a template's exact layout."""

    def __init__(self, template: Any, arrays: Sequence[str], stamp: str) -> None:
        """
        Learn the layout of `template` with float64[] fields `arrays` and Time `stamp`.

        The same arguments as :class:`SerializedMessage` (whose bytes this reads): every
        byte outside the arrays and the stamp must then equal the template's (names,
        frame_id, lengths, padding), which is how a message is recognised.
        """
        message = SerializedMessage(template, arrays, stamp)
        self._template = message.data
        self._arrays = message._array_offsets
        self._stamp_offset = message._stamp_offset
        spans = sorted([(offset, offset + 8 * size) for offset, size in self._arrays.values()]
                       + [(self._stamp_offset, self._stamp_offset + _STAMP.size)])
        edges = [0] + [edge for span in spans for edge in span] + [len(self._template)]
        #: Byte ranges that must equal the template's: all but the numbers and the stamp.
        self._fixed = [(start, end) for start, end in zip(edges[::2], edges[1::2])
                       if end > start]

    def read(self, data: bytes) -> tuple[int, dict[str, np.ndarray]] | None:
        """
        Return (stamp [ns], read-only float64 views by field) of `data`, or None.

        None when `data` does not have the template's layout (another writer's names,
        lengths or padding): such a message must be deserialized the general way.
        """
        template = self._template
        if len(data) != len(template):
            return None
        for start, end in self._fixed:
            if data[start:end] != template[start:end]:
                return None
        sec, nanosec = _STAMP.unpack_from(data, self._stamp_offset)
        return (sec * 1_000_000_000 + nanosec,
                {name: np.frombuffer(data, np.float64, size, offset)
                 for name, (offset, size) in self._arrays.items()})
