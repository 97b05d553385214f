"""Reading the loop's messages from their CDR bytes without rclpy's deserializer.

A loop node subscribes raw (``nodes._runtime.bounded_subscription``: the size is checked
before anything is decoded) and used to decode every message with
``rclpy.serialization.deserialize_message``, whose C conversion builds the message through
the generated Python classes (their ``__init__`` and one property setter per field, a default
``Header`` and ``Time`` replaced at once): 9-17 µs for a loop JointState and 13-24 µs for a
one-point JointTrajectory in a tight loop on the 2-core machines here (the machine's speed
phase), more inside a busy loop (cold caches). The separate-process loop decodes about 16
messages a step. The decoders here read the bytes with ``struct`` and fill the message's
slots through ``fast_messages``: 8 and 10 µs where the deserializer took 17 and 24 µs in the
same phase, and the same message
(every field bit for bit; tested against the deserializer on random and damaged bytes). In
the separate-process lockstep loop a step took about 11 % less wall time with them
(docs/design.md §8).

What they read: CDR little-endian (encapsulation ``00 01``, what Fast DDS writes on x86),
4-byte aligned integers and lengths, 8-byte aligned float64 elements (alignment counted from
the end of the 4-byte encapsulation header), strings as a length that counts their
terminating NUL. Anything else (big-endian data, a string that is not plain ASCII or carries
a NUL, a stamp whose nanoseconds are not below 10⁹, a length past the end, another message
type) is not guessed at: :func:`decoder_for` returns None for a type without a decoder, and
a decoder returns None for bytes it does not read, so the caller falls back to the
deserializer, which decides (and raises for bytes that are not a message). Bytes after the
message are ignored, as the deserializer ignores them.

Only in use where ``fast_messages.FAST`` holds (slots filled directly, no field checks).
"""
from __future__ import annotations

import array
import struct
from typing import Callable

from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from . import fast_messages

_LITTLE_ENDIAN_CDR = b'\x00\x01'
_ORIGIN = 4                             # alignment is counted from the end of this header
_U32 = struct.Struct('<I').unpack_from
_HEADER = struct.Struct('<iII').unpack_from   # stamp sec, nanosec, frame_id length
_STAMP = struct.Struct('<iI').unpack_from     # builtin_interfaces Time / Duration
_NS_PER_S = 1_000_000_000
MAX_ELEMENTS = 1 << 16                  # a longer sequence is left to the deserializer


class _Unread(Exception):
    """The bytes are not read here (the deserializer decides)."""


def _string(data: bytes, pos: int, size: int) -> str:
    """The string of ``size`` bytes (its NUL included) at ``pos``."""
    end = pos + size
    if size == 0 or end > len(data) or data[end - 1] != 0:
        raise _Unread
    raw = data[pos:end - 1]
    if not raw.isascii() or b'\x00' in raw:
        raise _Unread
    return raw.decode('ascii')


def _u32(data: bytes, pos: int) -> tuple[int, int]:
    """The uint32 at ``pos`` (4-aligned here: _ORIGIN is a multiple of 4, so absolute
    alignment is relative alignment) and the position after it."""
    pos += -pos & 3
    if pos + 4 > len(data):
        raise _Unread
    return _U32(data, pos)[0], pos + 4


def _count(data: bytes, pos: int) -> tuple[int, int]:
    """A sequence length at ``pos`` and the position after it (longer ones are not read)."""
    count, pos = _u32(data, pos)
    if count > MAX_ELEMENTS:
        raise _Unread
    return count, pos


def _strings(data: bytes, pos: int) -> tuple[list[str], int]:
    """A sequence of strings at ``pos`` (aligned here) and the position after it."""
    count, pos = _count(data, pos)
    names = []
    for _ in range(count):
        size, pos = _u32(data, pos)
        names.append(_string(data, pos, size))
        pos += size
    return names, pos


def _doubles(data: bytes, pos: int) -> tuple[array.array, int]:
    """A float64 sequence at ``pos`` (aligned here) and the position after it."""
    count, pos = _count(data, pos)
    values = array.array('d')
    if count == 0:
        return values, pos
    pos += (_ORIGIN - pos) & 7          # 8-aligned from the origin
    end = pos + 8 * count
    if end > len(data):
        raise _Unread
    values.frombytes(data[pos:end])
    return values, end


def _header(data: bytes) -> tuple[int, str, int]:
    """(stamp ns, frame_id, position after the header) of a message that starts with one."""
    if len(data) < _ORIGIN + 12 or data[:2] != _LITTLE_ENDIAN_CDR:
        raise _Unread
    sec, nanosec, size = _HEADER(data, _ORIGIN)
    if nanosec >= _NS_PER_S:
        raise _Unread       # the builders split ns again: only a canonical stamp round-trips
    frame_id = _string(data, _ORIGIN + 12, size)
    return sec * _NS_PER_S + nanosec, frame_id, _ORIGIN + 12 + size


def joint_state(data: bytes) -> JointState | None:
    """The ``sensor_msgs/JointState`` in ``data``, None when not read here (module text)."""
    try:
        ns, frame_id, pos = _header(data)
        names, pos = _strings(data, pos)
        position, pos = _doubles(data, pos)
        velocity, pos = _doubles(data, pos)
        effort, pos = _doubles(data, pos)
    except _Unread:
        return None
    msg = fast_messages.joint_state(ns, names, position, velocity, effort)
    if frame_id:
        msg.header.frame_id = frame_id
    return msg


def joint_trajectory(data: bytes) -> JointTrajectory | None:
    """The ``trajectory_msgs/JointTrajectory`` in ``data``, None when not read here."""
    try:
        ns, frame_id, pos = _header(data)
        names, pos = _strings(data, pos)
        count, pos = _count(data, pos)
        points = []
        for _ in range(count):
            positions, pos = _doubles(data, pos)
            velocities, pos = _doubles(data, pos)
            accelerations, pos = _doubles(data, pos)
            effort, pos = _doubles(data, pos)
            pos += -pos & 3
            if pos + 8 > len(data):
                raise _Unread
            sec, nanosec = _STAMP(data, pos)
            pos += 8
            point = fast_messages.trajectory_point(positions, velocities, accelerations,
                                                   effort)
            if sec or nanosec:
                duration = point.time_from_start
                duration.sec, duration.nanosec = sec, nanosec
            points.append(point)
    except _Unread:
        return None
    msg = fast_messages.joint_trajectory(ns, names, points)
    if frame_id:
        msg.header.frame_id = frame_id
    return msg


_DECODERS: dict = {JointState: joint_state, JointTrajectory: joint_trajectory}


def decoder_for(msg_type) -> Callable[[bytes], object | None] | None:
    """The fast decoder of ``msg_type`` (None: none here, or ``fast_messages`` is not in
    use)."""
    return _DECODERS.get(msg_type) if fast_messages.FAST else None
