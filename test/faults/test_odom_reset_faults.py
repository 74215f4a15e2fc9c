"""Fault suite: a base that restarts, its odometry back at the origin mid-run.

Tracked as it is, the jump would drive the robot back towards the old anchor. It is a reset:
one zero command, a warning with the jump, and with anchor_to_robot the reference anchored
again where the odometry puts the robot after the jump.
"""

from __future__ import annotations

import time

import pytest

pytest.importorskip('rclpy')

import rclpy  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402

from helpers.ros import collect, scenario_args  # noqa: E402
from unicycle_tracking.nodes.reference_generator import ReferenceGenerator  # noqa: E402
from unicycle_tracking.nodes.tracking_controller import TrackingController  # noqa: E402
from unicycle_tracking.ros.conversions import odometry_msg, time_to_ns  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402

pytestmark = pytest.mark.ros


def test_a_restarted_base_is_a_reset_and_the_reference_is_anchored_again(
        monkeypatch: pytest.MonkeyPatch) -> None:
    with private_context() as ctx:
        controller = TrackingController(context=ctx, cli_args=scenario_args(
            'straight_test1', 'mode:=realtime', 'autostart:=true', 'anchor_to_robot:=true',
            'duration:=30.0'))
        warned: list[str] = []
        monkeypatch.setattr(controller.get_logger(), 'warning',
                            lambda message, **_: warned.append(message))
        ref_gen = ReferenceGenerator(context=ctx, cli_args=scenario_args(
            'straight_test1', 'mode:=realtime', 'duration:=30.0'))
        stack = NodeStack(ctx, [controller, ref_gen])
        feeder = stack.add(rclpy.create_node('base', context=ctx))
        odom_pub = feeder.create_publisher(Odometry, 'odom', 10)
        cmds: list[TwistStamped] = []
        collect(feeder, TwistStamped, 'cmd_vel', cmds)

        def odometry_for(seconds: float, x: float, y: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                now = controller.get_clock().now().nanoseconds
                odom_pub.publish(odometry_msg(now, x, y, 0.0, 0.0, 0.0, 'odom', 'base_link'))
                stack.spin_for(0.02)

        try:
            assert stack.spin_until(lambda: odom_pub.get_subscription_count() > 0, 10.0)
            odometry_for(1.0, 10.0, 10.0)  # the robot far out; the reference anchored on it
            assert stack.spin_until(lambda: controller.core.anchor is not None, 10.0)
            assert controller.core.anchor[3:] == (10.0, 10.0)
            assert controller.core.odom_resets == 0 and not warned
            jump_ns = controller.get_clock().now().nanoseconds
            odometry_for(0.5, 0.0, 0.0)  # respawned: back at the origin
            assert controller.core.odom_resets == 1, warned
            (said,) = [w for w in warned if w.startswith('odometry jumped by 14.1')]
            assert said.endswith('stopping; anchoring the reference to the robot again'), said
            assert stack.spin_until(lambda: controller.core.anchor is not None
                                    and controller.core.anchor[3:] == (0.0, 0.0), 5.0)
            after = [c for c in cmds if time_to_ns(c.header.stamp) >= jump_ns]
            assert after and (after[0].twist.linear.x, after[0].twist.angular.z) == (0.0, 0.0)
            # Tracking resumes from the new pose: the robot is commanded forward again, not
            # 14 m back towards the old anchor.
            assert any(c.twist.linear.x > 0.1 for c in after[1:])
            assert all(abs(c.twist.angular.z) < 1.0 for c in after), \
                [c.twist.angular.z for c in after]
            assert controller.status().values['odom_resets'] == '1'
        finally:
            stack.close()
