"""nav_msgs/Path as CDR bytes: reference_path, written by the generator, read by the controller.

Building a Path of thousands of PoseStamped objects costs ~0.1 ms a pose in rclpy, which
stalls the node that builds it; these write and read the serialized bytes (XCDR1 little
endian, as ros.cdr) directly. A test checks them against rclpy's serialisation both ways.
Light on purpose: no message or scipy imports, so that the controller starts fast.
"""

from __future__ import annotations

import struct
from typing import Any, Sequence

from ..core.geometry import yaw_of, yaw_quaternion

__all__ = ['decode_path_end', 'decode_path_span', 'encode_path']

_ENCAPSULATION = b'\x00\x01\x00\x00'
_TIME = struct.Struct('<iI')
_U32 = struct.Struct('<I')
_POSE = struct.Struct('<7d')


def _cdr_string(text: bytes, offset: int) -> tuple[bytes, int]:
    start = (offset + 3) // 4 * 4
    raw = text + b'\x00'
    return b'\x00' * (start - offset) + _U32.pack(len(raw)) + raw, start + 4 + len(raw)


PathPose = tuple[int, float, float, float]  # (stamp_ns, x, y, theta)


def encode_path(frame_id: str, stamp_ns: int, poses: Sequence[PathPose]) -> bytes:
    """Return a serialized nav_msgs/Path of poses (stamp_ns, x, y, theta), to publish."""
    frame = frame_id.encode()
    parts = [_TIME.pack(stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)]
    text, offset = _cdr_string(frame, 8)
    parts.append(text)
    pad = (offset + 3) // 4 * 4 - offset
    parts.append(b'\x00' * pad + _U32.pack(len(poses)))
    offset += pad + 4
    for stamp, x, y, theta in poses:
        pad = (offset + 3) // 4 * 4 - offset
        parts.append(b'\x00' * pad + _TIME.pack(stamp // 1_000_000_000, stamp % 1_000_000_000))
        text, offset = _cdr_string(frame, offset + pad + 8)
        pad = (offset + 7) // 8 * 8 - offset
        parts.append(text + b'\x00' * pad + _POSE.pack(x, y, 0.0, *yaw_quaternion(theta)))
        offset += pad + _POSE.size
    return _ENCAPSULATION + b''.join(parts)


def decode_path_span(data: bytes) -> tuple[int, int, int]:
    """Return (header stamp, pose count, last pose's stamp) of a serialized nav_msgs/Path.

    The last pose's stamp is the header's for an empty path. Raises ValueError for bytes
    that are not a little-endian CDR Path.
    """
    if len(data) < 16 or data[:2] != b'\x00\x01':
        raise ValueError(f'not a little-endian CDR nav_msgs/Path ({len(data)} bytes)')
    try:
        return _decode_span(memoryview(data)[4:])
    except struct.error:
        raise ValueError('nav_msgs/Path truncated') from None


def decode_path_end(data: bytes) -> tuple[float, float, float] | None:
    """Return the last pose (x, y, yaw) of a serialized nav_msgs/Path (None: empty).

    Raises ValueError as decode_path_span does.
    """
    if len(data) < 16 or data[:2] != b'\x00\x01':
        raise ValueError(f'not a little-endian CDR nav_msgs/Path ({len(data)} bytes)')
    try:
        pose = _decode_span(memoryview(data)[4:], want_pose=True)
    except struct.error:
        raise ValueError('nav_msgs/Path truncated') from None
    return pose


def _decode_span(body: memoryview, want_pose: bool = False) -> Any:
    sec, nsec = _TIME.unpack_from(body, 0)
    header = sec * 1_000_000_000 + nsec

    def skip_string(offset: int) -> int:
        start = (offset + 3) // 4 * 4
        (length,) = _U32.unpack_from(body, start)
        return start + 4 + length

    offset = skip_string(8)
    offset = (offset + 3) // 4 * 4
    (count,) = _U32.unpack_from(body, offset)
    offset += 4
    last = header
    pose_at = -1
    for _ in range(count):
        offset = (offset + 3) // 4 * 4
        sec, nsec = _TIME.unpack_from(body, offset)
        last = sec * 1_000_000_000 + nsec
        offset = skip_string(offset + 8)
        pose_at = (offset + 7) // 8 * 8
        offset = pose_at + _POSE.size
    if offset > len(body):
        raise ValueError('nav_msgs/Path truncated')
    if not want_pose:
        return header, count, last
    if pose_at < 0:
        return None
    x, y, _, qx, qy, qz, qw = _POSE.unpack_from(body, pose_at)
    return x, y, yaw_of(qx, qy, qz, qw)
