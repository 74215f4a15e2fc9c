"""Planar geometry of poses: yaw <-> quaternion, and the rigid motion of an anchor.

ROS-free: the messages carry orientations as quaternions, the core works with yaw. Every
conversion in the package goes through this pair, so that all of them agree to the bit.
"""

from __future__ import annotations

import math

__all__ = ['QUATERNION_TOLERANCE', 'Quaternion', 'anchored_pose', 'quaternion_yaw', 'yaw_of',
           'yaw_quaternion']

Quaternion = tuple[float, float, float, float]  # (x, y, z, w)

# A quaternion whose norm is off 1 by more than this is not a rotation (quaternion_yaw).
QUATERNION_TOLERANCE = 1e-3


def yaw_quaternion(theta: float) -> Quaternion:
    """Return the quaternion (x, y, z, w) of a rotation by theta about z."""
    half = 0.5 * theta
    return (0.0, 0.0, math.sin(half), math.cos(half))


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """Return the yaw of a quaternion, unchecked (scale-free: a non-unit one gives its yaw).

    w^2 + x^2 - y^2 - z^2 equals 1 - 2 (y^2 + z^2) for a unit quaternion, and keeps the yaw
    exact for slightly non-unit ones (atan2 is scale-free).
    """
    return math.atan2(2.0 * (qw * qz + qx * qy), qw * qw + qx * qx - qy * qy - qz * qz)


def quaternion_yaw(qx: float, qy: float, qz: float, qw: float) -> float | None:
    """Return the yaw of a unit quaternion, or None if its norm is off 1 (not normalised)."""
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not abs(norm - 1.0) <= QUATERNION_TOLERANCE:
        return None
    return yaw_of(qx, qy, qz, qw)


def anchored_pose(anchor: tuple[float, float, float, float, float], x: float, y: float,
                  theta: float) -> tuple[float, float, float]:
    """Return a reference pose moved by an anchor (turn, x0, y0, robot_x, robot_y).

    The rigid motion of the plane that takes (x0, y0) onto the robot's (robot_x, robot_y)
    and turns headings by `turn` (core.controller.tracking.TrackingCore.request_anchor).
    """
    turn, x0, y0, robot_x, robot_y = anchor
    c, s = math.cos(turn), math.sin(turn)
    return (robot_x + c * (x - x0) - s * (y - y0), robot_y + s * (x - x0) + c * (y - y0),
            theta + turn)
