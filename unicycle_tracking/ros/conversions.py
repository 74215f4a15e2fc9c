"""Conversions between ROS message objects and plain numbers (the hot path uses ros.cdr).

STATE_FIELDS (the tracking/state layout) lives in core.controller.state_layout and is re-exported
here.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion
from nav_msgs.msg import Odometry

from ..core.controller.state_layout import STATE_FIELDS
from ..core.geometry import yaw_quaternion

__all__ = ['STATE_FIELDS', 'ns_to_time', 'odometry_msg', 'orientation_msg', 'time_to_ns']


def ns_to_time(stamp_ns: int) -> Time:
    """Return builtin_interfaces/Time for integer nanoseconds."""
    return Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)


def time_to_ns(stamp: Time) -> int:
    """Return integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def orientation_msg(theta: float) -> Quaternion:
    """Return geometry_msgs/Quaternion of a rotation by theta about z (core.geometry)."""
    x, y, z, w = yaw_quaternion(theta)
    return Quaternion(x=x, y=y, z=z, w=w)


def odometry_msg(stamp_ns: int, x: float, y: float, theta: float, v: float, omega: float,
                 frame_id: str, child_frame_id: str) -> Odometry:
    """Return nav_msgs/Odometry: pose in frame_id, twist in child_frame_id (REP-105)."""
    msg = Odometry()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    msg.pose.pose.orientation = orientation_msg(theta)
    msg.twist.twist.linear.x = v
    msg.twist.twist.angular.z = omega
    return msg
