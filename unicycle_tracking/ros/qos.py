"""The QoS profiles of the stack's topics (one place, so nodes and the recorder agree)."""

from __future__ import annotations

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['CONTROL_QOS', 'STATE_QOS']

# Reliable, keep-last 10: the lockstep loop has one message in flight per topic, and a real
# base's odometry at 50-100 Hz never queues more than a few.
CONTROL_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
# The controller's state topics: reliable too, so that a recorder loses nothing.
STATE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)
