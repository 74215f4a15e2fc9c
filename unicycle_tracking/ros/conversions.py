"""Conversions between ROS messages and the core's plain numbers (the one place for both)."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped, Quaternion, Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..core.controller import ControlStep
from ..core.profiles import ReferenceSample

__all__ = [
    'STATE_FIELDS',
    'accel_msg',
    'clock_msg',
    'ns_to_time',
    'odometry_msg',
    'quaternion_tuple',
    'reference_msg',
    'state_msg',
    'time_to_ns',
    'yaw_quaternion',
]

# tracking/state (std_msgs/Float64MultiArray): data[i] is STATE_FIELDS[i]; the layout's one
# dimension carries these names, comma-separated, as its label.
STATE_FIELDS = (
    't', 'e_x', 'e_y', 'e_theta', 'mu', 'alpha', 'D', 'N', 'v', 'omega', 'alpha_dot',
    'e_norm', 's_margin', 'mu_margin', 'level', 'saturated', 'dropped')


def ns_to_time(stamp_ns: int) -> Time:
    """Return builtin_interfaces/Time for integer nanoseconds."""
    return Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)


def time_to_ns(stamp: Time) -> int:
    """Return integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def yaw_quaternion(theta: float) -> Quaternion:
    """Return the quaternion of a rotation by theta about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2.0), w=math.cos(theta / 2.0))


def quaternion_tuple(q: Quaternion) -> tuple[float, float, float, float]:
    """Return (x, y, z, w)."""
    return q.x, q.y, q.z, q.w


def clock_msg(stamp_ns: int) -> Clock:
    """Return a rosgraph_msgs/Clock."""
    return Clock(clock=ns_to_time(stamp_ns))


def odometry_msg(stamp_ns: int, x: float, y: float, theta: float, v: float, omega: float,
                 frame_id: str, child_frame_id: str) -> Odometry:
    """Return nav_msgs/Odometry: pose in frame_id, twist in child_frame_id (REP-105)."""
    msg = Odometry()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    msg.pose.pose.orientation = yaw_quaternion(theta)
    msg.twist.twist.linear.x = v
    msg.twist.twist.angular.z = omega
    return msg


def reference_msg(stamp_ns: int, ref: ReferenceSample, frame_id: str) -> Odometry:
    """Return the reference as nav_msgs/Odometry, child frame 'reference'."""
    return odometry_msg(stamp_ns, ref.x, ref.y, ref.theta, ref.v, ref.omega, frame_id,
                        'reference')


def accel_msg(stamp_ns: int, ref: ReferenceSample) -> AccelStamped:
    """Return (v_r', omega_r') as geometry_msgs/AccelStamped in the reference frame."""
    msg = AccelStamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = 'reference'
    msg.accel.linear.x = ref.dv
    msg.accel.angular.z = ref.domega
    return msg


def twist_command(v: float, omega: float, stamp_ns: int | None, frame_id: str
                  ) -> Twist | TwistStamped:
    """Return Twist (stamp_ns None) or TwistStamped with linear.x = v, angular.z = omega."""
    if stamp_ns is None:
        twist = Twist()
        twist.linear.x = v
        twist.angular.z = omega
        return twist
    msg = TwistStamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.twist.linear.x = v
    msg.twist.angular.z = omega
    return msg


def error_msg(stamp_ns: int, step: ControlStep) -> Vector3Stamped:
    """Return tracking/error: (e_x, e_y, e_theta) as x, y, z."""
    msg = Vector3Stamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = 'reference'
    msg.vector.x = step.law.e_x
    msg.vector.y = step.law.e_y
    msg.vector.z = step.law.e_theta
    return msg


_LAYOUT = MultiArrayDimension(label=','.join(STATE_FIELDS), size=len(STATE_FIELDS),
                              stride=len(STATE_FIELDS))


def state_msg(t: float, step: ControlStep, s: float, mu0_bound: float, level: int,
              dropped: int) -> Float64MultiArray:
    """Return tracking/state in the order of STATE_FIELDS."""
    law = step.law
    e_norm = math.hypot(law.e_x, law.e_y)
    msg = Float64MultiArray()
    msg.layout.dim = [_LAYOUT]
    msg.data = [
        t, law.e_x, law.e_y, law.e_theta, law.mu, law.alpha, law.D, law.N, step.v, step.omega,
        law.alpha_dot, e_norm, s - e_norm, mu0_bound - abs(law.mu), float(level),
        1.0 if step.saturated else 0.0, float(dropped)]
    return msg
