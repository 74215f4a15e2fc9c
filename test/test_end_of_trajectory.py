"""The robot stops at the end of the trajectory: diff_drive_base in real time, in process.

The base holds a command for 5 s here (base.cmd_timeout), so a silent controller would let
it coast 5 s: the stop must come from the controller. With an ideal motor and the base's
acceleration limit a, the base needs v^2 / (2a) to brake from v; the controller may take
one control period (the odometry's, 20 ms) to notice the end.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from helpers.ros import collect, scenario_args

import rclpy  # noqa: E402

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry, Path  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from unicycle_tracking.core.controller.ending import Phase  # noqa: E402
from unicycle_tracking.nodes.diff_drive_base import DiffDriveBase  # noqa: E402
from unicycle_tracking.nodes.kinematic_plant import KinematicPlant  # noqa: E402
from unicycle_tracking.nodes.reference_generator import ReferenceGenerator  # noqa: E402
from unicycle_tracking.nodes.tracking_controller import TrackingController  # noqa: E402
from unicycle_tracking.ros.conversions import time_to_ns  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402

pytestmark = pytest.mark.ros

ACCEL = 2.0  # base.linear_accel_max (m/s^2)
ODOM_PERIOD = 0.02  # 1 / base.odom_rate: the controller computes on each odometry
DURATION = 3.0


def stamp_ns(msg: Any) -> int:
    return time_to_ns(msg.header.stamp)


def motion_after(truth: list[Odometry], t_ns: int) -> tuple[float, float]:
    """Return (distance travelled after t_ns, peak speed after t_ns) of ground-truth poses.

    The position at t_ns is interpolated linearly between the poses that bracket it.
    """
    truth = sorted(truth, key=stamp_ns)
    k = next(i for i, m in enumerate(truth) if stamp_ns(m) > t_ns)
    a, b = truth[k - 1], truth[k]
    s = (t_ns - stamp_ns(a)) / (stamp_ns(b) - stamp_ns(a))
    pa, pb = a.pose.pose.position, b.pose.pose.position
    points = [(pa.x + s * (pb.x - pa.x), pa.y + s * (pb.y - pa.y))]
    points += [(m.pose.pose.position.x, m.pose.pose.position.y) for m in truth[k:]]
    distance = sum(math.dist(p, q) for p, q in zip(points, points[1:]))
    peak = max(abs(m.twist.twist.linear.x) for m in truth[k - 1:])
    return distance, peak


def test_the_base_stops_within_its_braking_distance_after_the_end() -> None:
    with private_context() as ctx:
        args = scenario_args('curvilinear', 'mode:=realtime', f'duration:={DURATION}')
        ref = ReferenceGenerator(context=ctx, cli_args=args)
        controller = TrackingController(context=ctx, cli_args=args + ['-p', 'autostart:=true'])
        base = DiffDriveBase(context=ctx, cli_args=args + [
            '-p', 'base.motor_time_constant:=0.0', '-p', f'base.linear_accel_max:={ACCEL}',
            '-p', 'base.angular_accel_max:=8.0', '-p', 'base.cmd_timeout:=5.0'])
        stack = NodeStack(ctx, [ref, controller, base])
        spy = stack.add(rclpy.create_node('spy', context=ctx))
        truth: list[Odometry] = []
        cmds: list[TwistStamped] = []
        diags: list[DiagnosticArray] = []
        collect(spy, Odometry, 'base/ground_truth', truth, depth=2000)
        collect(spy, TwistStamped, 'cmd_vel', cmds, depth=2000)
        collect(spy, DiagnosticArray, '/diagnostics', diags)
        try:
            assert stack.spin_until(lambda: ref.start_ns is not None, 10.0)
            assert ref.start_ns is not None
            end_ns = ref.start_ns + round(DURATION * 1e9)
            assert stack.spin_until(lambda: controller.core.phase == Phase.DONE, 10.0)
            stack.spin_for(1.0)
            # The controller announced the end and stopped at it.
            assert controller.core.ended_ns == end_ns
            stopped = controller.core.stopped_ns
            assert stopped is not None
            # Within one period of the end, unless the process was stalled across it (every
            # node here runs on one thread): a stall shows as a gap in the base's 50 Hz
            # ground truth, and delays the stop by as much.
            stamps = sorted(stamp_ns(m) for m in truth)
            near = [t for t in stamps if end_ns - 10**8 <= t <= stopped + 10**8]
            stall = max(0, max(b - a for a, b in zip(near, near[1:])) - round(ODOM_PERIOD * 1e9))
            late = (stopped - end_ns) * 1e-9
            print(f'stopped {late * 1e3:.1f} ms after the end (largest stall near it '
                  f'{stall * 1e-6:.0f} ms)')
            assert late <= ODOM_PERIOD + stall * 1e-9
            # The base moved on for at most that delay, then braked at its limit.
            distance, peak = motion_after(truth, end_ns)
            braking = peak ** 2 / (2 * ACCEL) + peak * max(ODOM_PERIOD, late)
            print(f'moved {distance:.4f} m after the end at up to {peak:.3f} m/s; braking '
                  f'distance + one period {braking:.4f} m; coasting the 5 s timeout would be '
                  f'{peak * 5:.1f} m')
            assert peak > 1.0  # it was driving at the end
            assert distance <= braking
            assert base.model.true_twist == (0.0, 0.0)
            # From the stop on, only zeros.
            after = [c for c in cmds if stamp_ns(c) >= stopped]
            assert after and all(c.twist.linear.x == 0.0 and c.twist.angular.z == 0.0
                                 for c in after)
            messages = [d.status[0].message for d in diags]
            assert any(m.startswith('trajectory complete at') for m in messages), messages
        finally:
            stack.close()


def latched(node: Any, sink: list[Path]) -> None:
    node.create_subscription(Path, 'reference_path', sink.append, QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))


def test_manual_wiring_a_reference_that_stops_is_not_left_silent() -> None:
    # The manual `ros2 run` wiring: the controller is activated by hand (lifecycle), and the
    # reference generator dies mid-trajectory: no end was reached, the reference just stops.
    with private_context() as ctx:
        args = scenario_args('curvilinear', 'mode:=realtime', 'duration:=20.0')
        ref = ReferenceGenerator(context=ctx, cli_args=args)
        controller = TrackingController(context=ctx, cli_args=args)
        plant = KinematicPlant(context=ctx, cli_args=args + ['-p', 'cmd_timeout:=5.0'])
        stack = NodeStack(ctx, [ref, controller, plant])
        spy = stack.add(rclpy.create_node('spy', context=ctx))
        cmds: list[TwistStamped] = []
        diags: list[DiagnosticArray] = []
        paths: list[Path] = []
        collect(spy, TwistStamped, 'cmd_vel', cmds, depth=2000)
        collect(spy, DiagnosticArray, '/diagnostics', diags)
        latched(spy, paths)
        try:
            controller.trigger_configure()
            controller.trigger_activate()
            assert stack.spin_until(lambda: ref.published > 100, 10.0)
            # The latched path announces the end at 20 s: its last pose.
            assert stack.spin_until(lambda: bool(paths), 5.0)
            assert ref.start_ns is not None
            assert stamp_ns(paths[-1].poses[-1]) == ref.start_ns + 20 * 10**9
            assert plant.command[0] > 0.5
            stack.executor.remove_node(ref)
            stack.nodes.remove(ref)
            ref.destroy_node()
            gone = controller.get_clock().now().nanoseconds
            assert stack.spin_until(lambda: controller.core.phase != Phase.TRACK, 3.0)
            stack.spin_for(0.3)
            assert controller.core.end_reason == 'lost'
            stopped = controller.core.stopped_ns
            assert stopped is not None
            # Zero within reference_timeout (0.5 s) and one odometry period (10 ms).
            print(f'zero commanded {(stopped - gone) * 1e-9:.3f} s after the generator died')
            # (+ 0.25 s for scheduling stalls: what this guards against is the plant's 5 s
            # cmd_timeout of coasting.)
            assert (stopped - gone) * 1e-9 <= 0.5 + 0.01 + 0.25
            assert plant.command == (0.0, 0.0)
            assert cmds[-1].twist.linear.x == 0.0
            lost = [d.status[0] for d in diags if d.status[0].message.startswith(
                'reference lost')]
            assert lost and lost[-1].level == b'\x01'
        finally:
            stack.close()


def test_manual_wiring_the_end_of_the_trajectory_is_reported() -> None:
    with private_context() as ctx:
        args = scenario_args('curvilinear', 'mode:=realtime', 'duration:=1.0',
                             'end_zero_time:=0.3')
        ref = ReferenceGenerator(context=ctx, cli_args=args)
        controller = TrackingController(context=ctx, cli_args=args)
        plant = KinematicPlant(context=ctx, cli_args=args + ['-p', 'cmd_timeout:=5.0'])
        stack = NodeStack(ctx, [ref, controller, plant])
        spy = stack.add(rclpy.create_node('spy', context=ctx))
        diags: list[DiagnosticArray] = []
        cmds: list[TwistStamped] = []
        collect(spy, DiagnosticArray, '/diagnostics', diags)
        collect(spy, TwistStamped, 'cmd_vel', cmds, depth=2000)
        try:
            controller.trigger_configure()
            controller.trigger_activate()
            assert stack.spin_until(lambda: controller.core.phase == Phase.DONE, 10.0)
            assert ref.start_ns is not None
            end_ns = ref.start_ns + 10**9
            assert controller.core.ended_ns == end_ns
            zeros = [c for c in cmds if stamp_ns(c) > end_ns]
            # Zero for end_zero_time (0.3 s) at the odometry's 100 Hz, then silence: 30 on an
            # idle host. The plant's ticker skips the ticks a scheduling stall (20-150 ms
            # here) swallows, so fewer is no fault; more than 40 would be a longer hold.
            assert 10 <= len(zeros) <= 40
            assert all(c.twist.linear.x == 0.0 for c in zeros)
            count = len(cmds)
            stack.spin_for(0.5)
            assert len(cmds) == count
            status = controller.status()
            assert status.message.startswith('trajectory complete at') and status.level == 0
            assert any(d.status[0].values and d.status[0].message.startswith(
                'trajectory complete') for d in diags)
        finally:
            stack.close()


def test_hold_brings_the_base_back_to_the_final_pose() -> None:
    # end_behavior hold: after braking past the end, the controller drives the base back to
    # the final reference pose (along its heading) for end_hold_time, then stops.
    hold = 3.0
    with private_context() as ctx:
        args = scenario_args('curvilinear', 'mode:=realtime', f'duration:={DURATION}',
                             'end_behavior:=hold', f'end_hold_time:={hold}')
        ref = ReferenceGenerator(context=ctx, cli_args=args)
        controller = TrackingController(context=ctx, cli_args=args + ['-p', 'autostart:=true'])
        base = DiffDriveBase(context=ctx, cli_args=args + [
            '-p', f'base.linear_accel_max:={ACCEL}', '-p', 'base.cmd_timeout:=5.0'])
        stack = NodeStack(ctx, [ref, controller, base])
        spy = stack.add(rclpy.create_node('spy', context=ctx))
        truth: list[Odometry] = []
        cmds: list[TwistStamped] = []
        collect(spy, Odometry, 'base/ground_truth', truth, depth=5000)
        collect(spy, TwistStamped, 'cmd_vel', cmds, depth=5000)
        try:
            assert stack.spin_until(lambda: ref.start_ns is not None, 10.0)
            assert ref.start_ns is not None
            end_ns = ref.start_ns + round(DURATION * 1e9)
            goal = ref.profile.sample(DURATION)
            assert stack.spin_until(lambda: controller.core.phase == Phase.STOP, 20.0)
            stack.spin_for(0.5)

            def ahead(msg: Odometry) -> float:  # along the final heading, past the goal
                p = msg.pose.pose.position
                return (math.cos(goal.theta) * (p.x - goal.x)
                        + math.sin(goal.theta) * (p.y - goal.y))

            after = [m for m in truth if stamp_ns(m) > end_ns]
            overshoot = max(ahead(m) for m in after)
            final = ahead(after[-1])
            print(f'overshoot {overshoot:.3f} m past the final pose; {final:.3f} m after a '
                  f'{hold:g} s hold')
            assert overshoot > 0.2  # it braked past the end
            # e_x decays like exp(-k_e t) once it is back under the limits: far below half.
            assert abs(final) < 0.5 * overshoot
            assert any(c.twist.linear.x < -0.05 for c in cmds if stamp_ns(c) > end_ns)
            assert controller.core.phase == Phase.STOP or controller.core.phase == Phase.DONE
        finally:
            stack.close()
