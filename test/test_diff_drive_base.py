"""diff_drive_base in process (launch-free), in real time, with the controller and reference.

The tracking error is measured on the base's ground truth (base/ground_truth) against the
reference profile evaluated at the ground truth's stamp (profile time = stamp minus the
reference generator's first sample), so it is the robot's real error, odometry drift
included.
"""

from __future__ import annotations

import math
import time
from typing import Any

import pytest

from helpers.ros import collect, scenario_args

import rclpy  # noqa: E402

from geometry_msgs.msg import Twist, TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from unicycle_tracking.core.law.cascade import tracking_error  # noqa: E402
from unicycle_tracking.nodes.diff_drive_base import DiffDriveBase  # noqa: E402
from unicycle_tracking.nodes.reference_generator import ReferenceGenerator  # noqa: E402
from unicycle_tracking.nodes.tracking_controller import TrackingController  # noqa: E402
from unicycle_tracking.ros.conversions import ns_to_time, time_to_ns  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402

pytestmark = pytest.mark.ros

TAU = 0.05  # the default base.motor_time_constant


def yaw(msg: Odometry) -> float:
    q = msg.pose.pose.orientation
    return 2.0 * math.atan2(q.z, q.w)


def pose(msg: Odometry) -> tuple[float, float, float]:
    return msg.pose.pose.position.x, msg.pose.pose.position.y, yaw(msg)


def stamp(msg: Any) -> float:
    return time_to_ns(msg.header.stamp) * 1e-9


def errors(ref: ReferenceGenerator, msgs: list[Odometry]) -> list[tuple[float, float]]:
    """Return (profile time, ||(e_x, e_y)||) of each pose against the reference."""
    assert ref.start_ns is not None
    rows = []
    for msg in msgs:
        t = (time_to_ns(msg.header.stamp) - ref.start_ns) * 1e-9
        if t >= 0.0:
            r = ref.profile.sample(t)
            e_x, e_y, _ = tracking_error(*pose(msg), r.x, r.y, r.theta)
            rows.append((t, math.hypot(e_x, e_y)))
    return rows


class Loop:
    """Reference generator, controller and base of the 4.1 scenario in real time."""

    def __init__(self, ctx: Any, *extra: str, autostart: bool = True,
                 base_extra: tuple[str, ...] = ()) -> None:
        args = scenario_args('curvilinear', 'mode:=realtime', *extra)
        self.ref = ReferenceGenerator(context=ctx, cli_args=args)
        self.controller = TrackingController(
            context=ctx, cli_args=args + (['-p', 'autostart:=true'] if autostart else []))
        self.base = DiffDriveBase(context=ctx, cli_args=args + [
            arg for item in base_extra for arg in ('-p', item)])
        self.stack = NodeStack(ctx, [self.ref, self.controller, self.base])
        spy = self.stack.add(rclpy.create_node('spy', context=ctx))
        self.truth: list[Odometry] = []
        self.odom: list[Odometry] = []
        self.cmds: list[TwistStamped] = []
        collect(spy, Odometry, 'base/ground_truth', self.truth, depth=2000)
        collect(spy, Odometry, 'odom', self.odom, depth=2000)
        collect(spy, TwistStamped, 'cmd_vel', self.cmds, depth=2000)

    def close(self) -> None:
        self.stack.close()


def test_tracks_the_curvilinear_scenario() -> None:
    # 4.1: e(0) = (1.2, 1.2, 0.3), ||e|| decays like exp(-0.5 t) down to the lag's floor.
    with private_context() as ctx:
        loop = Loop(ctx)
        try:
            # The reference starts when the controller is active (start_with); then 12 s.
            assert loop.stack.spin_until(lambda: loop.ref.start_ns is not None, 10.0)
            loop.stack.spin_for(12.0)
            truth = errors(loop.ref, loop.truth)
            odom = errors(loop.ref, loop.odom)
            assert truth[-1][0] > 11.5 and len(truth) > 500  # 50 Hz
            after8 = max(e for t, e in truth if t >= 8.0)
            after10 = max(e for t, e in truth if t >= 10.0)
            print(f'ground truth: max ||e|| = {after8 * 1e3:.1f} mm for t >= 8 s, '
                  f'{after10 * 1e3:.1f} mm for t >= 10 s; initial {truth[0][1]:.3f} m')
            assert truth[0][1] == pytest.approx(math.hypot(1.2, 1.2), abs=0.05)
            assert after8 < 0.05
            assert after10 < 0.025
            # Odometry vs reference is what the controller sees; it differs from the truth
            # by the encoders' drift, well under a millimetre here.
            assert max(e for t, e in odom if t >= 10.0) < 0.025
            # At one stamp (the base publishes both at each odometry tick): the newest message
            # of each list may be a tick apart when the spy's two subscriptions lag differently.
            odom_by_stamp = {time_to_ns(m.header.stamp): m for m in loop.odom}
            last = next(m for m in reversed(loop.truth)
                        if time_to_ns(m.header.stamp) in odom_by_stamp)
            drift = math.dist(pose(last)[:2],
                              pose(odom_by_stamp[time_to_ns(last.header.stamp)])[:2])
            print(f'odometry drift after {truth[-1][0]:.1f} s: {drift * 1e3:.3f} mm')
            assert drift < 1e-3
            # Published as a diff_drive_controller would: frames, covariance, a twist.
            last = loop.odom[-1]
            assert (last.header.frame_id, last.child_frame_id) == ('odom', 'base_link')
            assert last.pose.covariance[0] == 1e-3 and last.pose.covariance[35] == 1e-2
            assert last.twist.covariance[14] == 1e6
            assert last.twist.twist.linear.x == pytest.approx(1.6, abs=0.2)
            assert loop.base.rejected.total() == 0
        finally:
            loop.close()


def test_the_base_does_not_move_before_the_controller_is_activated() -> None:
    with private_context() as ctx:
        loop = Loop(ctx, autostart=False)
        try:
            loop.stack.spin_for(1.0)
            # 50 Hz; the ticker skips what a stall swallows, so not all 50.
            assert loop.base.odom_published >= 20 and len(loop.truth) >= 20
            for msg in loop.truth + loop.odom:
                assert pose(msg)[:2] == (1.2, 1.2) and abs(pose(msg)[2] - 0.3) < 1e-12
            assert loop.controller.commands == 0 and loop.base.commands == 0
            assert loop.base.model.path_length == 0.0
            # Activated, it drives.
            loop.controller.trigger_configure()
            loop.controller.trigger_activate()
            assert loop.stack.spin_until(lambda: loop.base.commands > 30, 5.0)
            loop.base.advance_to(loop.base._now_ns())  # the model now, not at the last tick
            assert loop.base.model.true_twist[0] > 0.5
        finally:
            loop.close()


def test_cut_odometry_makes_the_controller_stop_the_robot() -> None:
    # The base would hold a command for 5 s: the stop must come from the controller.
    odom_timeout = 0.5
    with private_context() as ctx:
        loop = Loop(ctx, f'odom_timeout:={odom_timeout}', base_extra=('base.cmd_timeout:=5.0',))
        try:
            loop.stack.spin_for(2.5)
            assert loop.base.set_parameters(
                [Parameter('base.publish_odom', value=False)])[0].successful
            cut = loop.base.get_clock().now().nanoseconds * 1e-9
            published = loop.base.odom_published
            loop.stack.spin_for(1.5)
            assert loop.base.odom_published == published
            assert loop.controller.watchdog.stale
            after = [(stamp(m), m.twist.twist.linear.x, m.twist.twist.angular.z)
                     for m in loop.truth if stamp(m) > cut]
            # Still driving at odom_timeout - 0.1 s (the held command) ...
            moving = [v for t, v, _ in after if t < cut + odom_timeout - 0.1]
            assert moving and min(moving) > 1.0
            # ... then the controller's zero within odom_timeout + its watchdog's period
            # (0.05 s), with 0.2 s for scheduling stalls (what this guards against is the
            # base's 5 s cmd_timeout of coasting) ...
            zero_at = min(stamp(c) for c in loop.cmds
                          if stamp(c) > cut and (c.twist.linear.x, c.twist.angular.z) == (0, 0))
            assert zero_at - cut <= odom_timeout + 0.05 + 0.2
            # ... and at rest after the lag from 1.6 to 0.05 m/s (ln 32 tau = 3.5 tau), with
            # 0.1 s to spare (the base's 50 Hz ticks, a stall before the next one).
            stopped_at = next(t for t, v, w in after if abs(v) < 0.05 and abs(w) < 0.05)
            print(f'zero {zero_at - cut:.3f} s and stopped {stopped_at - cut:.3f} s after the '
                  f'cut (odom_timeout = {odom_timeout} s, tau = {TAU} s)')
            assert stopped_at - zero_at <= 3.5 * TAU + 0.1
            assert all(abs(v) < 0.05 for t, v, _ in after if t >= stopped_at)
            assert abs(after[-1][1]) < 1e-3
            assert loop.cmds[-1].twist.linear.x == 0.0 and loop.cmds[-1].twist.angular.z == 0.0
        finally:
            loop.close()


def base_alone(ctx: Any, *extra: str
               ) -> tuple[NodeStack, DiffDriveBase, Any, list[Odometry]]:
    base = DiffDriveBase(context=ctx, cli_args=scenario_args('curvilinear', 'mode:=realtime',
                                                             *extra))
    stack = NodeStack(ctx, [base])
    spy = stack.add(rclpy.create_node('spy', context=ctx))
    truth: list[Odometry] = []
    collect(spy, Odometry, 'base/ground_truth', truth)
    return stack, base, spy, truth


def test_stale_commands_are_ignored_and_fresh_ones_time_out() -> None:
    with private_context() as ctx:
        stack, base, spy, truth = base_alone(ctx)
        pub = spy.create_publisher(TwistStamped, 'cmd_vel', 10)
        try:
            assert stack.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)

            def send(v: float, age: float | None) -> None:
                msg = TwistStamped()
                if age is not None:
                    msg.header.stamp = ns_to_time(
                        base.get_clock().now().nanoseconds - round(age * 1e9))
                msg.twist.linear.x = v
                pub.publish(msg)

            send(1.0, age=1.0)  # older than base.cmd_timeout = 0.5 s
            send(1.0, age=0.6)
            stack.spin_for(0.3)
            assert base.rejected['stale'] == 2 and base.commands == 0
            assert base.model.path_length == 0.0
            # A fresh command holds for cmd_timeout after its stamp, then the base stops:
            # the lag delays start and stop alike, so it covers v * 0.5 s.
            send(1.0, age=0.0)
            stack.spin_for(1.0)
            base.advance_to(base._now_ns())  # the model now, not at the last tick
            assert base.commands == 1
            assert max(m.twist.twist.linear.x for m in truth) > 0.95
            assert base.model.true_twist[0] < 1e-3
            # The hold runs from the command's stamp, the motion from its arrival: a stall
            # between the two shortens the path, nothing lengthens it.
            assert 0.40 <= base.model.path_length <= 0.52
            # A zero stamp counts as now (diff_drive_controller does the same).
            send(0.5, age=None)
            stack.spin_for(0.2)
            base.advance_to(base._now_ns())
            assert base.commands == 2 and base.model.true_twist[0] > 0.4
            # Non-finite commands are ignored.
            send(math.nan, age=0.0)
            stack.spin_for(0.1)
            assert base.rejected['non_finite'] == 1 and base.commands == 2
        finally:
            stack.close()


def test_plain_twist_holds_for_the_timeout_after_arrival() -> None:
    with private_context() as ctx:
        stack, base, spy, truth = base_alone(ctx, 'cmd_vel_type:=twist', 'base.cmd_timeout:=0.3')
        pub = spy.create_publisher(Twist, 'cmd_vel', 10)
        try:
            assert stack.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
            msg = Twist()
            msg.linear.x = 1.0
            msg.angular.z = 1.0
            pub.publish(msg)
            stack.spin_for(0.8)
            base.advance_to(base._now_ns())  # the model now, not at the last tick
            assert base.commands == 1
            assert base.model.path_length == pytest.approx(0.3, abs=0.02)
            assert base.model.turning == pytest.approx(0.3, abs=0.02)
            assert base.model.true_twist[0] < 1e-3
        finally:
            stack.close()


def test_bad_parameters_fail_with_a_readable_message() -> None:
    from unicycle_tracking.core.errors import ScenarioError

    with private_context() as ctx:
        with pytest.raises(ScenarioError, match='node diff_drive_base: '
                           r'base.pose_covariance_diagonal needs 6 values .* got 2'):
            DiffDriveBase(context=ctx, cli_args=scenario_args(
                'curvilinear', 'base.pose_covariance_diagonal:=[1.0, 2.0]'))
        with pytest.raises(ScenarioError, match='start.x: must be finite'):
            DiffDriveBase(context=ctx, cli_args=scenario_args('curvilinear', 'start.x:=.nan'))
        base = DiffDriveBase(context=ctx, cli_args=scenario_args('curvilinear'))
        try:
            result = base.set_parameters([Parameter('base.publish_odom', value=1)])[0]
            assert not result.successful
            assert not base.set_parameters([Parameter('base.wheel_radius', value=0.1)])[0] \
                .successful  # read-only
            assert base.config.wheel_radius == 0.05 and base.publish_odom
        finally:
            base.destroy_node()


def test_the_timeout_cuts_in_exactly_and_catch_up_is_bounded() -> None:
    from unicycle_tracking.core.sim.base_commands import MAX_CATCH_UP

    with private_context() as ctx:
        base = DiffDriveBase(context=ctx, cli_args=scenario_args('curvilinear'))
        try:
            t0 = 10**18
            base.advance_to(t0)
            base.command, base.command_ns = (1.0, 0.0), t0
            base.advance_to(t0 + 900_000_000)  # 0.9 s, in one call
            # Held 0.5 s (base.cmd_timeout), then zero: the lag shifts start and stop alike.
            lag_tail = TAU * math.exp(-0.4 / TAU) * (1 - math.exp(-0.5 / TAU))
            assert base.model.path_length == pytest.approx(0.5 - lag_tail, abs=1e-9)
            assert base.model.time == pytest.approx(0.9)
            # After a stall longer than MAX_CATCH_UP only the last MAX_CATCH_UP s are run
            # (here: the rest of the lag's tail).
            base.advance_to(t0 + 10 * 10**9)
            assert base.model.time == pytest.approx(0.9 + MAX_CATCH_UP)
            assert base.model.path_length == pytest.approx(0.5, abs=1e-9)
        finally:
            base.destroy_node()


LIMITS = {'v_max': 1.5, 'omega_max': 1.0, 'accel_max': 1.0, 'alpha_max': 3.0}


@pytest.fixture(scope='module')
def limited_run() -> dict[str, Any]:
    """Run 4.1 for 4 s with command limits; return the commands, the truth, the core."""
    with private_context() as ctx:
        # The controller activates (autostart) and sends its zero inside Loop(): not before.
        before_ns = time.time_ns()
        loop = Loop(ctx, *(f'limits.{k}:={v}' for k, v in LIMITS.items()))
        try:
            loop.stack.spin_for(4.0)
            cmds = sorted(loop.cmds, key=lambda c: time_to_ns(c.header.stamp))
            # Before the first odometry the controller's watchdog sends zeros; the law's
            # commands start at the first non-zero one.
            first = next(k for k, c in enumerate(cmds)
                         if (c.twist.linear.x, c.twist.angular.z) != (0.0, 0.0))
            return {'cmds': cmds, 'first': first, 'truth': list(loop.truth),
                    'before_ns': before_ns,
                    'saturated_time': loop.controller.core.saturated_time}
        finally:
            loop.close()


def test_command_limits_hold_in_every_command(limited_run: dict[str, Any]) -> None:
    cmds = limited_run['cmds']
    assert len(cmds) > 100  # 4 s at 50 Hz, less the start and any stalls
    v = [c.twist.linear.x for c in cmds]
    w = [c.twist.angular.z for c in cmds]
    ns = [time_to_ns(c.header.stamp) for c in cmds]  # floats of epoch s lose 0.2 us
    assert max(map(abs, v)) <= LIMITS['v_max'] + 1e-9
    assert max(map(abs, w)) <= LIMITS['omega_max'] + 1e-9
    # The rate limits act between consecutive law commands (see the next test for the first).
    for k in range(limited_run['first'] + 1, len(cmds)):
        dt = (ns[k] - ns[k - 1]) * 1e-9
        assert abs(v[k] - v[k - 1]) <= LIMITS['accel_max'] * dt + 1e-9, k
        assert abs(w[k] - w[k - 1]) <= LIMITS['alpha_max'] * dt + 1e-9, k
    # They were active (4.1 starts with a hard turn), and the lagged base, whose twist
    # moves monotonically towards each command, never exceeds them either.
    assert limited_run['saturated_time'] > 0.1
    assert max(map(abs, w)) == pytest.approx(LIMITS['omega_max'])
    truth = limited_run['truth']
    assert max(abs(m.twist.twist.linear.x) for m in truth) <= LIMITS['v_max'] + 1e-9
    assert max(abs(m.twist.twist.angular.z) for m in truth) <= LIMITS['omega_max'] + 1e-9


def test_the_first_command_is_rate_limited_from_rest(limited_run: dict[str, Any]) -> None:
    # The law's first command is limited relative to rest: the zero command sent just before
    # it (at activation, or by the watchdog while no odometry came), over the time between
    # their stamps. That time is one control period on an idle machine; a stall of the
    # machine lengthens it (0.18 s seen under load), and the allowed step with it. The
    # activation's zero may come before the test's subscription matched: its stamp is then
    # bounded below by the time just before the controller was made.
    cmds, k = limited_run['cmds'], limited_run['first']
    first = cmds[k]
    rest_ns = limited_run['before_ns']
    if k > 0:
        rest = cmds[k - 1]
        assert (rest.twist.linear.x, rest.twist.angular.z) == (0.0, 0.0)
        rest_ns = time_to_ns(rest.header.stamp)
    dt = (time_to_ns(first.header.stamp) - rest_ns) * 1e-9
    assert 0.0 < dt < 2.0, dt
    assert abs(first.twist.linear.x) <= LIMITS['accel_max'] * dt + 1e-9
    assert abs(first.twist.angular.z) <= LIMITS['alpha_max'] * dt + 1e-9
