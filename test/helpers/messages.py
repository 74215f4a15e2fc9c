"""Messages the tests build: yaw quaternions, and rosbags (Jazzy) messages for written bags.

ROS-free: the rosbags typestore, no rclpy, so the bag and inspection tests run without ROS.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

__all__ = ['S', 'T', 'TS', 'header', 'odometry', 'pose', 'quaternion', 'time_msg', 'twist',
           'vector3']

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
S = 1_000_000_000


def quaternion(theta: float, scale: float = 1.0) -> tuple[float, float, float, float]:
    """Return (x, y, z, w) of the yaw `theta`, times `scale` (1: a unit quaternion)."""
    return (0.0, 0.0, scale * math.sin(theta / 2.0), scale * math.cos(theta / 2.0))


def time_msg(ns: int) -> Any:
    """Return a builtin_interfaces/Time of `ns` nanoseconds."""
    return T['builtin_interfaces/msg/Time'](sec=ns // S, nanosec=ns % S)


def header(ns: int, frame: str = 'odom') -> Any:
    """Return a std_msgs/Header stamped `ns` in `frame`."""
    return T['std_msgs/msg/Header'](stamp=time_msg(ns), frame_id=frame)


def vector3(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    """Return a geometry_msgs/Vector3."""
    return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)


def twist(v: float = 0.0, w: float = 0.0) -> Any:
    """Return a geometry_msgs/Twist: forward speed `v`, yaw rate `w`."""
    return T['geometry_msgs/msg/Twist'](linear=vector3(v), angular=vector3(z=w))


def pose(x: float, y: float, theta: float) -> Any:
    """Return a geometry_msgs/Pose in the plane: at (x, y) with yaw `theta`."""
    qx, qy, qz, qw = quaternion(theta)
    return T['geometry_msgs/msg/Pose'](
        position=T['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
        orientation=T['geometry_msgs/msg/Quaternion'](x=qx, y=qy, z=qz, w=qw))


def odometry(ns: int, x: float, y: float = 0.0, theta: float = 0.0, v: float = 0.0,
             w: float = 0.0) -> Any:
    """Return a nav_msgs/Odometry (odom -> base_link) stamped `ns`, zero covariances."""
    return T['nav_msgs/msg/Odometry'](
        header=header(ns), child_frame_id='base_link',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose(x, y, theta),
                                                       covariance=np.zeros(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](twist=twist(v, w),
                                                         covariance=np.zeros(36)))
