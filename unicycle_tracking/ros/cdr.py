"""Hand-written CDR for the hot path: the few messages the lockstep loop sends every step.

rclpy builds a Python object per message, and for nav_msgs/Odometry (two 36-element
covariances) that costs tens of microseconds each way; this loop moves several messages per
step. These codecs read and write the serialized bytes directly (XCDR1 little endian, the
rmw's format): `encode` returns bytes that `Publisher.publish` accepts, and `decode` takes the
bytes a `raw=True` subscription delivers. They cover only the fields the stack uses; every
other field is zero. A test checks both directions against rclpy's own serialisation.
"""

from __future__ import annotations

import struct

__all__ = ['CdrError', 'CdrReader', 'Float64ArrayCodec', 'OdometryCodec', 'TwistStampedCodec',
           'Vector3StampedCodec', 'decode_accel_stamped', 'decode_clock', 'decode_twist',
           'encode_clock', 'encode_twist']

_HEADER = b'\x00\x01\x00\x00'  # CDR_LE encapsulation
_TIME = struct.Struct('<iI')
_U32 = struct.Struct('<I')
_F64x7 = struct.Struct('<7d')
_F64x6 = struct.Struct('<6d')
_ODOM_BODY = 7 * 8 + 36 * 8 + 6 * 8 + 36 * 8


class CdrError(ValueError):
    """Bytes that are not a well-formed message of the expected type."""


def _align(offset: int, n: int) -> int:
    return (offset + n - 1) // n * n


def _string(text: str, offset: int) -> tuple[bytes, int]:
    """Return the CDR of a string at data offset `offset` (aligned to 4) and the next offset."""
    raw = text.encode() + b'\x00'
    start = _align(offset, 4)
    return b'\x00' * (start - offset) + _U32.pack(len(raw)) + raw, start + 4 + len(raw)


def _skip_string(data: bytes, offset: int) -> int:
    start = _align(offset, 4)
    if start + 4 > len(data) - 4:
        raise CdrError('message truncated in a string')
    (length,) = _U32.unpack_from(data, 4 + start)
    end = start + 4 + length
    if end > len(data) - 4:
        raise CdrError('message truncated in a string')
    return end


class CdrReader:
    """Sequential reads of a little-endian CDR message (for large messages off the executor).

    Every read checks the bounds and raises CdrError on truncated bytes. Offsets are the
    data's (after the 4-byte encapsulation header), aligned as XCDR1 aligns them.
    """

    def __init__(self, data: bytes, what: str) -> None:
        _check(data, 8, what)
        self.data = memoryview(data)
        self.offset = 0
        self.what = what

    def _at(self, align: int, size: int) -> int:
        start = _align(self.offset, align)
        if 4 + start + size > len(self.data):
            raise CdrError(f'{self.what} truncated')
        self.offset = start + size
        return 4 + start

    def u32(self) -> int:
        """Read a uint32 (a sequence or string length)."""
        (value,) = _U32.unpack_from(self.data, self._at(4, 4))
        return int(value)

    def count(self, item_size: int) -> int:
        """Read a sequence length, refusing one longer than the bytes left could hold."""
        n = self.u32()
        if n * item_size > len(self.data) - 4 - self.offset:
            raise CdrError(f'{self.what} truncated (a sequence of {n})')
        return n

    def time(self) -> int:
        """Read a builtin_interfaces Time or Duration as nanoseconds."""
        sec, nsec = _TIME.unpack_from(self.data, self._at(4, 8))
        return int(sec) * 1_000_000_000 + int(nsec)

    def string(self) -> str:
        """Read a string."""
        n = self.count(1)
        start = self._at(1, n)
        return bytes(self.data[start:start + max(0, n - 1)]).decode('utf-8', 'replace')

    def doubles(self, n: int) -> tuple[float, ...]:
        """Read n float64s."""
        return struct.unpack_from(f'<{n}d', self.data, self._at(8, 8 * n))


def _check(data: bytes, minimum: int, what: str) -> None:
    if len(data) < minimum or data[1] != 0x01:
        raise CdrError(f'not a little-endian CDR {what} ({len(data)} bytes)')


class OdometryCodec:
    """nav_msgs/Odometry with a fixed frame_id and child_frame_id."""

    def __init__(self, frame_id: str, child_frame_id: str) -> None:
        frame, offset = _string(frame_id, 8)
        child, offset = _string(child_frame_id, offset)
        body = _align(offset, 8)
        self._prefix_tail = frame + child + b'\x00' * (body - offset)
        self._pose_at = 4 + body
        self._size = 4 + body + _ODOM_BODY
        self._template = bytearray(_HEADER + b'\x00' * 8 + self._prefix_tail
                                   + b'\x00' * _ODOM_BODY)

    def encode(self, stamp_ns: int, x: float, y: float, qz: float, qw: float, v: float,
               omega: float) -> bytes:
        """Return the message: pose (x, y, yaw quaternion (0, 0, qz, qw)), twist (v, omega)."""
        buf = self._template
        _TIME.pack_into(buf, 4, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)
        _F64x7.pack_into(buf, self._pose_at, x, y, 0.0, 0.0, 0.0, qz, qw)
        _F64x6.pack_into(buf, self._pose_at + 7 * 8 + 36 * 8, v, 0.0, 0.0, 0.0, 0.0, omega)
        return bytes(buf)

    @staticmethod
    def decode(data: bytes) -> tuple[int, float, float, float, float, float, float, float,
                                     float]:
        """Return (stamp_ns, x, y, qx, qy, qz, qw, v, omega) of any Odometry's bytes."""
        _check(data, 4 + 8 + 8 + _ODOM_BODY, 'nav_msgs/Odometry')
        sec, nsec = _TIME.unpack_from(data, 4)
        offset = _skip_string(data, 8)
        offset = _skip_string(data, offset)
        pose = 4 + _align(offset, 8)
        if pose + _ODOM_BODY > len(data):
            raise CdrError('nav_msgs/Odometry truncated')
        x, y, _, qx, qy, qz, qw = _F64x7.unpack_from(data, pose)
        v, _, _, _, _, omega = _F64x6.unpack_from(data, pose + 7 * 8 + 36 * 8)
        return sec * 1_000_000_000 + nsec, x, y, qx, qy, qz, qw, v, omega


class TwistStampedCodec:
    """geometry_msgs/TwistStamped with a fixed frame_id (pre-encoded, as Vector3StampedCodec)."""

    def __init__(self, frame_id: str) -> None:
        frame, offset = _string(frame_id, 8)
        pad = _align(offset, 8) - offset
        self._struct = struct.Struct(f'<4siI{len(frame)}s{pad}x6d')
        self._frame = frame

    def encode(self, stamp_ns: int, v: float, omega: float) -> bytes:
        """Return the message with linear.x = v and angular.z = omega."""
        return self._struct.pack(_HEADER, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000,
                                 self._frame, v, 0.0, 0.0, 0.0, 0.0, omega)

    @staticmethod
    def decode(data: bytes) -> tuple[int, float, float]:
        """Return (stamp_ns, linear.x, angular.z) of any TwistStamped's bytes."""
        _check(data, 4 + 8 + 4 + 48, 'geometry_msgs/TwistStamped')
        sec, nsec = _TIME.unpack_from(data, 4)
        twist = 4 + _align(_skip_string(data, 8), 8)
        if twist + 48 > len(data):
            raise CdrError('geometry_msgs/TwistStamped truncated')
        v, _, _, _, _, omega = _F64x6.unpack_from(data, twist)
        return sec * 1_000_000_000 + nsec, v, omega


def decode_twist(data: bytes) -> tuple[float, float]:
    """Return (linear.x, angular.z) of a geometry_msgs/Twist's bytes."""
    _check(data, 4 + 48, 'geometry_msgs/Twist')
    v, _, _, _, _, omega = _F64x6.unpack_from(data, 4)
    return v, omega


def decode_accel_stamped(data: bytes) -> tuple[int, float, float]:
    """Return (stamp_ns, linear.x, angular.z) of a geometry_msgs/AccelStamped's bytes."""
    return TwistStampedCodec.decode(data)  # the same layout: Header + two Vector3


def encode_clock(stamp_ns: int) -> bytes:
    """Return a rosgraph_msgs/Clock."""
    return _HEADER + _TIME.pack(stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)


def decode_clock(data: bytes) -> int:
    """Return the nanoseconds of a rosgraph_msgs/Clock's bytes."""
    _check(data, 12, 'rosgraph_msgs/Clock')
    sec, nsec = _TIME.unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


def encode_twist(v: float, omega: float) -> bytes:
    """Return a geometry_msgs/Twist with linear.x = v and angular.z = omega."""
    return _HEADER + _F64x6.pack(v, 0.0, 0.0, 0.0, 0.0, omega)


class Vector3StampedCodec:
    """geometry_msgs/Vector3Stamped with a fixed frame_id (encode only).

    Pre-encoded: the encapsulation, the frame string and its padding are fixed bytes of one
    compiled struct, so a message is one `Struct.pack` of the stamp and the three values.
    """

    def __init__(self, frame_id: str) -> None:
        frame, offset = _string(frame_id, 8)
        pad = _align(offset, 8) - offset
        self._struct = struct.Struct(f'<4siI{len(frame)}s{pad}x3d')
        self._frame = frame

    def encode(self, stamp_ns: int, x: float, y: float, z: float) -> bytes:
        """Return the message."""
        return self._struct.pack(_HEADER, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000,
                                 self._frame, x, y, z)


class Float64ArrayCodec:
    """std_msgs/Float64MultiArray of a fixed length, one dimension labelled `label`.

    Pre-encoded: the layout (dimension label, size, stride, data_offset) and the data's length
    are fixed bytes of one compiled struct; a message is one `Struct.pack` of the values.
    """

    def __init__(self, label: str, size: int) -> None:
        text, offset = _string(label, 4)
        prefix = _U32.pack(1) + text
        prefix += b'\x00' * (_align(offset, 4) - offset) + _U32.pack(size) + _U32.pack(size)
        offset = _align(offset, 4) + 8
        prefix += _U32.pack(0) + _U32.pack(size)  # data_offset, then the data's length
        offset += 8
        pad = _align(offset, 8) - offset
        self._prefix = _HEADER + prefix + b'\x00' * pad
        self._struct = struct.Struct(f'<{len(self._prefix)}s{size}d')
        self.size = size

    def encode(self, values: list[float]) -> bytes:
        """Return the message with `values` as data."""
        return self._struct.pack(self._prefix, *values)

    def encode_values(self, *values: float) -> bytes:
        """Return the message with the arguments as data (no list to build)."""
        return self._struct.pack(self._prefix, *values)
