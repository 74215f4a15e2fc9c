"""Fault suite: bad stamps. A message stamped far ahead of the clock is dropped as `future`.

Were it accepted, one odometry message stamped 100 s ahead would become the newest stamp, and
every real message after it would be dropped as out of order: the robot commanded zero for
good. The expectation is the law itself on the real inputs (cascade_law on tracking_error).
"""

from __future__ import annotations

import time

import pytest

from helpers.messages import quaternion

from unicycle_tracking.core.controller.tracking import TrackingCore
from unicycle_tracking.core.law.cascade import Gains, cascade_law, tracking_error
from unicycle_tracking.core.reference.envelope import Envelope
from unicycle_tracking.core.reference.profile import ReferenceSample

GAINS = Gains(0.5, 3.3)
ENVELOPE = Envelope(1.5, 1.7, 0.5)
NOW = 1_800_000_000 * 10**9  # a wall-clock time, ns
MS = 1_000_000
REF = ReferenceSample(0.0, 1.0, 0.5, 0.2, 1.6, 0.1, 0.0, 0.0)
ROBOT = (0.8, 0.3, 0.1)


def reference(core: TrackingCore, stamp: int, now: int | None) -> tuple[str, str]:
    return (core.accept_reference_pose(stamp, REF.x, REF.y, quaternion(REF.theta), REF.v,
                                       REF.omega, now_ns=now),
            core.accept_reference_accel(stamp, REF.dv, REF.domega, now_ns=now))


def odometry(core: TrackingCore, stamp: int, now: int | None) -> str:
    x, y, theta = ROBOT
    return core.accept_odometry(stamp, x, y, quaternion(theta), now_ns=now)


def law_command() -> tuple[float, float]:
    out = cascade_law(*tracking_error(*ROBOT, REF.x, REF.y, REF.theta), REF.v, REF.omega,
                      REF.dv, REF.domega, GAINS.k_e, GAINS.k_mu)
    return out.v, out.omega


def test_odometry_far_in_the_future_is_dropped_and_control_goes_on() -> None:
    core = TrackingCore(GAINS, ENVELOPE, stamp_tolerance=0.5)
    assert reference(core, NOW, NOW) == ('', '')
    assert odometry(core, NOW + 100 * 10**9, NOW) == 'future'  # 100 s ahead
    assert core.dropped == {'odom:future': 1}
    assert core.compute(NOW) is None  # nothing accepted yet
    # The real odometry that follows is accepted and controlled on, step after step.
    for k in range(1, 4):
        now = NOW + k * 10 * MS
        assert reference(core, now, now) == ('', '')  # the same sample at every stamp
        assert odometry(core, now, now) == ''
        step = core.compute(now)
        assert step is not None
        assert (step.v, step.omega) == pytest.approx(law_command(), abs=1e-12)
    assert core.dropped == {'odom:future': 1}


def test_the_tolerance_is_the_edge_both_ways() -> None:
    core = TrackingCore(GAINS, ENVELOPE, stamp_tolerance=0.5)
    assert odometry(core, NOW + 600 * MS, NOW) == 'future'
    assert odometry(core, NOW - 600 * MS, NOW) == 'stale'
    assert odometry(core, NOW - 400 * MS, NOW) == ''  # within: accepted
    assert odometry(core, NOW + 400 * MS, NOW) == ''
    assert core.dropped == {'odom:future': 1, 'odom:stale': 1}
    core.stamp_tolerance = 2.0  # odom_timeout is runtime-settable
    assert odometry(core, NOW + 1_500 * MS, NOW) == ''


def test_a_reference_far_in_the_future_does_not_block_the_real_ones() -> None:
    core = TrackingCore(GAINS, ENVELOPE, stamp_tolerance=0.5)
    assert reference(core, NOW + 100 * 10**9, NOW) == ('future', 'future')
    assert core.dropped == {'reference:future': 1, 'reference_accel:future': 1}
    assert reference(core, NOW, NOW) == ('', '')  # not out of order
    assert odometry(core, NOW, NOW) == ''
    step = core.compute(NOW)
    assert step is not None and (step.v, step.omega) == pytest.approx(law_command(), abs=1e-12)
    # An old reference is normal (the buffer aligns to older odometry): no `stale` for it.
    assert reference(core, NOW + 10 * MS, NOW + 5 * 10**9) == ('', '')


def test_without_a_clock_stamps_are_time_itself() -> None:
    # Lockstep: the node passes no clock; the far stamp is accepted, the older one after it
    # is out of order (the sim clock is the stamps).
    core = TrackingCore(GAINS, ENVELOPE, stamp_tolerance=0.5)
    assert odometry(core, NOW + 100 * 10**9, None) == ''
    assert odometry(core, NOW, None) == 'out_of_order'


@pytest.mark.ros
def test_the_realtime_controller_drops_a_future_odometry_and_keeps_commanding() -> None:
    pytest.importorskip('rclpy')
    from helpers.ros import collect, scenario_args

    from unicycle_tracking.ros.runner import NodeStack, private_context

    import rclpy
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry

    from unicycle_tracking.nodes.reference_generator import ReferenceGenerator
    from unicycle_tracking.nodes.tracking_controller import TrackingController
    from unicycle_tracking.ros.conversions import odometry_msg, time_to_ns

    with private_context() as ctx:
        controller = TrackingController(context=ctx, cli_args=scenario_args(
            'straight_test1', 'mode:=realtime', 'autostart:=true', 'odom_timeout:=0.5'))
        ref_gen = ReferenceGenerator(context=ctx, cli_args=scenario_args(
            'straight_test1', 'mode:=realtime'))
        stack = NodeStack(ctx, [controller, ref_gen])
        feeder = stack.add(rclpy.create_node('feeder', context=ctx))
        odom_pub = feeder.create_publisher(Odometry, 'odom', 10)
        cmds: list[TwistStamped] = []
        collect(feeder, TwistStamped, 'cmd_vel', cmds)

        def send(ahead_ns: int = 0) -> None:
            now = controller.get_clock().now().nanoseconds
            odom_pub.publish(odometry_msg(now + ahead_ns, 0.0, -0.2, 0.0, 0.0, 0.0, 'odom',
                                          'base_link'))

        def moving() -> int:
            return sum(1 for c in cmds if c.twist.linear.x > 0.5)

        try:
            assert stack.spin_until(lambda: ref_gen.published > 5 and
                                    odom_pub.get_subscription_count() > 0, 10.0)
            send(100 * 10**9)  # one message 100 s ahead
            assert stack.spin_until(lambda: controller.core.dropped['odom:future'] == 1, 5.0)
            # Real odometry for 0.5 s afterwards: commands keep coming, the robot moves.
            before, end = moving(), time.monotonic() + 0.5
            while time.monotonic() < end:
                send()
                stack.spin_for(0.02)
            assert moving() - before >= 10, [c.twist.linear.x for c in cmds[-5:]]
            assert not controller.watchdog.stale
            assert controller.core.dropped == {'odom:future': 1}
            status = controller.status()
            assert status.values['dropped_odom:future'] == '1'
            last = max(time_to_ns(c.header.stamp) for c in cmds)
            assert abs(last - controller.get_clock().now().nanoseconds) < 10**9
        finally:
            stack.close()


def test_sim_time_that_jumps_back_is_a_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    """/clock restarts (a simulator reset): the controller says so with the jump."""
    pytest.importorskip('rclpy')
    from helpers.ros import scenario_args

    from unicycle_tracking.ros.runner import NodeStack, private_context

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from unicycle_tracking.nodes.tracking_controller import TrackingController
    from unicycle_tracking.ros.conversions import ns_to_time

    with private_context() as ctx:
        controller = TrackingController(context=ctx, cli_args=scenario_args(
            'straight_test1', 'mode:=realtime', 'use_sim_time:=true'))
        warned: list[str] = []
        monkeypatch.setattr(controller.get_logger(), 'warning',
                            lambda message, **_: warned.append(message))
        stack = NodeStack(ctx, [controller])
        clock = stack.add(rclpy.create_node('sim', context=ctx))
        pub = clock.create_publisher(Clock, '/clock', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE))
        try:
            assert stack.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
            pub.publish(Clock(clock=ns_to_time(10 * 10**9)))
            assert stack.spin_until(
                lambda: controller.get_clock().now().nanoseconds == 10 * 10**9, 5.0)
            assert not warned
            pub.publish(Clock(clock=ns_to_time(4 * 10**9)))
            assert stack.spin_until(lambda: bool(warned), 5.0), 'no warning'
            assert warned[0].startswith('ROS time jumped back by 6.000 s'), warned
        finally:
            stack.close()
