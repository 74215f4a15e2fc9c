"""Messages of trajectories: nav_msgs/Path for reference_path (and, later, the inputs)."""

from __future__ import annotations

import math
from typing import Sequence

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path

from ..core.trajectory import PathPose
from .conversions import ns_to_time

__all__ = ['path_message']


def path_message(frame_id: str, stamp_ns: int, poses: Sequence[PathPose]) -> Path:
    """Return nav_msgs/Path with each pose stamped (stamp_ns, x, y, theta) in frame_id."""
    msg = Path()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    out = []
    for stamp, x, y, theta in poses:
        pose = PoseStamped()
        pose.header.stamp = ns_to_time(stamp)
        pose.header.frame_id = frame_id
        pose.pose.position.x = x
        pose.pose.position.y = y
        pose.pose.orientation.z = math.sin(0.5 * theta)
        pose.pose.orientation.w = math.cos(0.5 * theta)
        out.append(pose)
    msg.poses = out
    return msg
