"""The hand-written CDR codecs against rclpy's own serialisation, both ways."""

from __future__ import annotations

import math

import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import AccelStamped, Twist, TwistStamped, Vector3Stamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from unicycle_tracking.ros.cdr import (  # noqa: E402
    CdrError, Float64ArrayCodec, OdometryCodec, TwistStampedCodec, Vector3StampedCodec,
    decode_accel_stamped, decode_clock, decode_twist, encode_clock, encode_twist)

FRAMES = [('odom', 'base_link'), ('', ''), ('map', 'reference'), ('a' * 7, 'b' * 13)]


@pytest.mark.parametrize('frame, child', FRAMES)
def test_odometry_encode_is_what_rclpy_reads(frame: str, child: str) -> None:
    codec = OdometryCodec(frame, child)
    stamp = 12 * 10**9 + 345
    data = codec.encode(stamp, 1.25, -3.5, math.sin(0.3), math.cos(0.3), 1.6, -0.25)
    msg = deserialize_message(data, Odometry)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345)
    assert (msg.header.frame_id, msg.child_frame_id) == (frame, child)
    p = msg.pose.pose
    assert (p.position.x, p.position.y, p.orientation.z, p.orientation.w) == \
        (1.25, -3.5, math.sin(0.3), math.cos(0.3))
    assert (msg.twist.twist.linear.x, msg.twist.twist.angular.z) == (1.6, -0.25)
    assert not any(msg.pose.covariance) and not any(msg.twist.covariance)


@pytest.mark.parametrize('frame, child', FRAMES)
def test_odometry_decode_reads_what_rclpy_writes(frame: str, child: str) -> None:
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = frame, child
    msg.header.stamp.sec, msg.header.stamp.nanosec = 7, 999_999_999
    msg.pose.pose.position.x, msg.pose.pose.position.y = 0.5, 2.5
    msg.pose.pose.orientation.x, msg.pose.pose.orientation.w = 0.1, 0.9
    msg.pose.covariance[0] = 4.0
    msg.twist.twist.linear.x, msg.twist.twist.angular.z = 1.1, 0.7
    got = OdometryCodec.decode(serialize_message(msg))
    assert got == (7_999_999_999, 0.5, 2.5, 0.1, 0.0, 0.0, 0.9, 1.1, 0.7)


def test_twist_stamped_and_accel_both_ways() -> None:
    data = TwistStampedCodec('base_link').encode(5 * 10**9 + 1, 0.75, -1.5)
    msg = deserialize_message(data, TwistStamped)
    assert (msg.header.stamp.nanosec, msg.twist.linear.x, msg.twist.angular.z) == (1, 0.75, -1.5)
    assert TwistStampedCodec.decode(serialize_message(msg)) == (5 * 10**9 + 1, 0.75, -1.5)
    accel = AccelStamped()
    accel.header.frame_id = 'reference'
    accel.header.stamp.sec = 3
    accel.accel.linear.x, accel.accel.angular.z = -0.1, 0.125
    assert decode_accel_stamped(serialize_message(accel)) == (3 * 10**9, -0.1, 0.125)
    twist = Twist()
    twist.linear.x, twist.angular.z = 2.0, 3.0
    assert decode_twist(serialize_message(twist)) == (2.0, 3.0)


def test_clock_both_ways() -> None:
    msg = deserialize_message(encode_clock(42 * 10**9 + 17), Clock)
    assert (msg.clock.sec, msg.clock.nanosec) == (42, 17)
    assert decode_clock(serialize_message(msg)) == 42 * 10**9 + 17


# Named ids: the serialized Odometry's alignment padding is not zeroed by rmw, so its bytes
# (and a bytes id) can differ between processes, and pytest-xdist refuses workers that
# collect different ids.
@pytest.mark.parametrize('data', [b'', b'\x00\x01\x00\x00', b'\x00\x00\x00\x00' + bytes(800),
                                  serialize_message(Odometry())[:100]],
                         ids=['empty', 'header_only', 'zeros', 'truncated_odometry'])
def test_malformed_bytes_are_rejected(data: bytes) -> None:
    with pytest.raises(CdrError):
        OdometryCodec.decode(data)


def test_twist_vector3_and_array_encoders() -> None:
    twist = deserialize_message(encode_twist(0.5, -0.5), Twist)
    assert (twist.linear.x, twist.angular.z) == (0.5, -0.5)
    vec = deserialize_message(Vector3StampedCodec('reference').encode(10**9 + 5, 1, 2, 3),
                              Vector3Stamped)
    assert (vec.header.frame_id, vec.header.stamp.sec, vec.header.stamp.nanosec) == \
        ('reference', 1, 5)
    assert (vec.vector.x, vec.vector.y, vec.vector.z) == (1, 2, 3)
    for label in ('t,e_x', 'abc', 'a' * 10):
        values = [float(i) * 0.5 for i in range(17)]
        arr = deserialize_message(Float64ArrayCodec(label, 17).encode(values), Float64MultiArray)
        assert list(arr.data) == values
        assert arr.layout.dim[0].label == label and arr.layout.dim[0].size == 17


@pytest.mark.parametrize('frame', ['', 'a', 'ab', 'abc', 'abcd', 'reference', 'base_link'])
def test_pre_encoded_outputs_are_what_rclpy_writes_and_reads(frame: str) -> None:
    # For every padding of the frame string: the same length as rclpy's serialisation (its
    # padding bytes are not zeroed, so the bytes are compared through rclpy's reader), and
    # every field read back.
    stamp = 3 * 10**9 + 999_999_999
    data = Vector3StampedCodec(frame).encode(stamp, 0.25, -1.0, 3.5)
    vec = deserialize_message(data, Vector3Stamped)
    assert (vec.header.frame_id, vec.header.stamp.sec, vec.header.stamp.nanosec) == \
        (frame, 3, 999_999_999)
    assert (vec.vector.x, vec.vector.y, vec.vector.z) == (0.25, -1.0, 3.5)
    assert len(data) == len(serialize_message(vec))
    data = TwistStampedCodec(frame).encode(stamp, 0.75, -0.125)
    twist = deserialize_message(data, TwistStamped)
    assert (twist.header.frame_id, twist.header.stamp.nanosec) == (frame, 999_999_999)
    assert (twist.twist.linear.x, twist.twist.linear.y, twist.twist.linear.z,
            twist.twist.angular.x, twist.twist.angular.y, twist.twist.angular.z) == \
        (0.75, 0.0, 0.0, 0.0, 0.0, -0.125)
    assert len(data) == len(serialize_message(twist))
    label = frame or 'x'
    values = [float(i) * 0.25 for i in range(17)]
    codec = Float64ArrayCodec(label, 17)
    data = codec.encode_values(*values)
    assert data == codec.encode(values)
    arr = deserialize_message(data, Float64MultiArray)
    assert list(arr.data) == values and arr.layout.data_offset == 0
    assert [(d.label, d.size, d.stride) for d in arr.layout.dim] == [(label, 17, 17)]
    assert len(data) == len(serialize_message(arr))
