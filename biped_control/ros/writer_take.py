"""
Take a subscription's next message as bytes together with the GID of the writer that sent it.

rmw hands every taken message over with its `rmw_message_info_t`, whose `publisher_gid`
names the DDS writer; rclpy 7.1 (Jazzy) keeps the timestamps and sequence numbers of it but
drops the GID, and so does every callback it dispatches. To obey only the lockstep peer
(:class:`biped_control.ros.peer_match.PeerMatch`), the plant and the controller take their
per-step messages through rcl itself, ``rcl_take_serialized_message`` on the subscription's
own handle, loaded with ctypes from the same `librcl` that rclpy uses. The GID has the bytes
the ROS graph reports as a writer's ``endpoint_gid``.

The structs mirror rcutils' ``rcutils_uint8_array_t`` and rmw's ``rmw_message_info_t`` of
Jazzy (``RMW_GID_STORAGE_SIZE`` 16).
"""

from __future__ import annotations

import ctypes
from typing import Any

#: Bytes of an rmw GID (``RMW_GID_STORAGE_SIZE`` of Jazzy).
GID_SIZE = 16
_RET_OK = 0
_RET_TAKE_FAILED = 401          # RCL_RET_SUBSCRIPTION_TAKE_FAILED: nothing to take
_INITIAL_CAPACITY = 1024        # bytes; rmw grows the buffer to a larger message


class _Allocator(ctypes.Structure):
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):
    _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


class _Gid(ctypes.Structure):
    _fields_ = [('implementation_identifier', ctypes.c_char_p),
                ('data', ctypes.c_uint8 * GID_SIZE)]


class _MessageInfo(ctypes.Structure):
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publication_sequence_number', ctypes.c_uint64),
                ('reception_sequence_number', ctypes.c_uint64), ('publisher_gid', _Gid),
                ('from_intra_process', ctypes.c_bool)]


def _libraries() -> tuple[Any, Any]:
    """Return (librcl, librcutils), the libraries rclpy has loaded (found by soname)."""
    import rclpy.impl.implementation_singleton  # noqa: F401 - loads librcl and librcutils
    rcl, rcutils = ctypes.CDLL('librcl.so'), ctypes.CDLL('librcutils.so')
    rcl.rcl_take_serialized_message.argtypes = [
        ctypes.c_void_p, ctypes.POINTER(_Uint8Array), ctypes.POINTER(_MessageInfo),
        ctypes.c_void_p]
    rcl.rcl_take_serialized_message.restype = ctypes.c_int32
    rcutils.rcutils_get_default_allocator.restype = _Allocator
    rcutils.rcutils_uint8_array_init.argtypes = [
        ctypes.POINTER(_Uint8Array), ctypes.c_size_t, ctypes.POINTER(_Allocator)]
    rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_Uint8Array)]
    return rcl, rcutils


def publisher_gid(publisher: Any) -> bytes:
    """
    Return the GID of an rclpy publisher: what its readers take with its messages.

    rclpy 7.1 does not expose it; rmw's ``rmw_get_gid_for_publisher`` on the publisher's rmw
    handle does (the library of the RMW implementation rcl runs on, loaded by soname). A
    node tells its own writers from those of another process of the same name this way.
    """
    import rclpy
    rcl, _ = _libraries()
    rmw = ctypes.CDLL(f'lib{rclpy.get_rmw_implementation_identifier()}.so')
    rcl.rcl_publisher_get_rmw_handle.argtypes = [ctypes.c_void_p]
    rcl.rcl_publisher_get_rmw_handle.restype = ctypes.c_void_p
    rmw.rmw_get_gid_for_publisher.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Gid)]
    rmw.rmw_get_gid_for_publisher.restype = ctypes.c_int32
    gid = _Gid()
    with publisher.handle:
        ret = rmw.rmw_get_gid_for_publisher(
            rcl.rcl_publisher_get_rmw_handle(publisher.handle.pointer), ctypes.byref(gid))
    if ret != _RET_OK:
        raise RuntimeError(f'rmw_get_gid_for_publisher failed with code {ret}')
    return bytes(gid.data)


def gid_text(gid: bytes) -> str:
    """Return a GID as ROS tools print it (dotted hex bytes)."""
    return '.'.join(f'{byte:02x}' for byte in gid)


class WriterTake:
    """Take the serialized messages of one rclpy subscription with their writers' GIDs."""

    def __init__(self, subscription: Any) -> None:
        """Prepare a reusable buffer for `subscription` (an rclpy Subscription)."""
        self._rcl, self._rcutils = _libraries()
        self._handle = subscription.handle
        self._buffer = _Uint8Array()
        self._info = _MessageInfo()
        allocator = self._rcutils.rcutils_get_default_allocator()
        if self._rcutils.rcutils_uint8_array_init(ctypes.byref(self._buffer),
                                                  _INITIAL_CAPACITY, ctypes.byref(allocator)):
            raise MemoryError('cannot allocate the serialized message buffer')
        self._buffer_ref = ctypes.byref(self._buffer)
        self._info_ref = ctypes.byref(self._info)

    def take(self) -> tuple[bytes, bytes] | None:
        """Return (CDR bytes, writer GID) of the next message, or None when there is none."""
        with self._handle:
            ret = self._rcl.rcl_take_serialized_message(
                self._handle.pointer, self._buffer_ref, self._info_ref, None)
        if ret == _RET_TAKE_FAILED:
            return None
        if ret != _RET_OK:
            raise RuntimeError(f'rcl_take_serialized_message failed with code {ret}')
        buffer = self._buffer
        return (ctypes.string_at(buffer.buffer, buffer.buffer_length),
                bytes(self._info.publisher_gid.data))

    def destroy(self) -> None:
        """Release the buffer (idempotent)."""
        if self._buffer.buffer:
            self._rcutils.rcutils_uint8_array_fini(ctypes.byref(self._buffer))
