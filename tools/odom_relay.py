"""Relay best-effort odometry to a reliable topic, so that the tracking controller hears it.

The controller subscribes `odom` reliable (keep-last 10 in realtime); a base that publishes
its odometry best effort (common for sensor-like topics) never matches that subscription.
This node subscribes `odom_in` best effort and republishes every message, as raw bytes (no
deserialisation), on `odom_out` reliable. Remap both:

    python3 tools/odom_relay.py --ros-args -r odom_in:=/base/odom -r odom_out:=/odom_reliable

and give the controller `--odom-topic /odom_reliable`. It needs only a sourced ROS 2
(rclpy and nav_msgs), not this package. topic_tools' relay does not do this: it republishes
with the QoS of its source.
"""

from __future__ import annotations

import sys

from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy


def main(args: list[str] | None = None) -> int:
    """Relay until SIGINT or SIGTERM; return the exit status."""
    rclpy.init(args=args)
    node = Node('odom_relay')
    reliable = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE)
    best_effort = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.BEST_EFFORT)
    publisher = node.create_publisher(Odometry, 'odom_out', reliable)
    node.create_subscription(Odometry, 'odom_in', publisher.publish, best_effort, raw=True)
    node.get_logger().info(f'relaying {node.resolve_topic_name("odom_in")} (best effort) to '
                           f'{node.resolve_topic_name("odom_out")} (reliable)')
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
