"""The three nodes on one EventsExecutor in a private Context (launch-free, as rclpy tests)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from helpers.ros import collect, scenario_args

import rclpy  # noqa: E402

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped, Vector3Stamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from unicycle_tracking.core.params.scenario import load_scenario  # noqa: E402
from unicycle_tracking.core.sim.pure import simulate_sampled  # noqa: E402
from unicycle_tracking.nodes.kinematic_plant import KinematicPlant  # noqa: E402
from unicycle_tracking.nodes.reference_generator import ReferenceGenerator  # noqa: E402
from unicycle_tracking.nodes.tracking_controller import TrackingController  # noqa: E402
from unicycle_tracking.ros.conversions import odometry_msg, time_to_ns  # noqa: E402
from unicycle_tracking.ros.qos import LOCKSTEP_QOS  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402

pytestmark = pytest.mark.ros


def run_lockstep(name: str, *overrides: str, duration: float = 4.0, states: int = 0
                 ) -> dict[str, Any]:
    """Run a scenario in lockstep in one process; return what a spy saw and the nodes.

    With `states`, the plant starts only once the spy's state subscriptions are matched (the
    state topics are volatile: the plant waits for its own topics' readers only), and the
    run waits (a steady deadline) for that many tracking/state and tracking/error messages.
    """
    args = scenario_args(name, f'duration:={duration}', *overrides)
    with private_context() as ctx:
        controller = TrackingController(context=ctx, cli_args=args + ['-p', 'autostart:=true'])
        stack = NodeStack(ctx, [ReferenceGenerator(context=ctx, cli_args=args), controller])
        spy = stack.add(rclpy.create_node('spy', context=ctx))
        odom: list[Odometry] = []
        cmds: list[TwistStamped] = []
        diags: list[DiagnosticArray] = []
        state: list[Float64MultiArray] = []
        error: list[Vector3Stamped] = []
        collect(spy, Odometry, 'odom', odom, qos=LOCKSTEP_QOS)  # every step from step 0
        collect(spy, TwistStamped, 'cmd_vel', cmds, qos=LOCKSTEP_QOS)
        collect(spy, DiagnosticArray, '/diagnostics', diags)
        collect(spy, Float64MultiArray, 'tracking/state', state)
        collect(spy, Vector3Stamped, 'tracking/error', error)
        try:
            if states:
                assert stack.spin_until(
                    lambda: min(controller.state_pub.get_subscription_count(),
                                controller.error_pub.get_subscription_count()) >= 1,
                    timeout=30.0), 'state topics never matched'
            plant = KinematicPlant(context=ctx, cli_args=args)
            stack.add(plant)
            assert stack.spin_until(lambda: plant.lockstep.finished, timeout=60.0), \
                'lockstep stalled'
            stack.spin_until(lambda: min(len(odom), len(cmds)) >= plant.lockstep.steps + 1
                             and min(len(state), len(error)) >= states, timeout=5.0)
            status = controller.status()
            return {'odom': odom, 'cmds': cmds, 'diags': diags, 'status': status,
                    'state': state, 'error': error, 'plant': plant, 'controller': controller}
        finally:
            stack.close()


def test_lockstep_curvilinear_equals_the_pure_simulator() -> None:
    seen = run_lockstep('curvilinear')
    sc = load_scenario('curvilinear', duration=4.0)
    pure = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt, duration=sc.duration)
    odom = sorted(seen['odom'], key=lambda m: time_to_ns(m.header.stamp))
    assert len(odom) == len(pure.t) == 401
    stamps = np.array([time_to_ns(m.header.stamp) * 1e-9 for m in odom])
    x = np.array([m.pose.pose.position.x for m in odom])
    y = np.array([m.pose.pose.position.y for m in odom])
    np.testing.assert_array_equal(stamps, pure.t)
    assert np.max(np.hypot(x - pure.x, y - pure.y)) < 1e-9
    # The commands are the simulator's too.
    v = np.array([c.twist.linear.x for c in sorted(
        seen['cmds'], key=lambda c: time_to_ns(c.header.stamp))])
    assert np.max(np.abs(v[:len(pure.v)] - pure.v)) < 1e-9
    assert seen['status'].level == 0, seen['status'].message
    assert seen['diags'] and all(d.status[0].level == b'\x00' for d in seen['diags'])


def test_lockstep_test1_equals_the_pure_simulator() -> None:
    seen = run_lockstep('straight_test1', duration=3.0)
    sc = load_scenario('straight_test1', duration=3.0)
    pure = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt, duration=sc.duration)
    odom = sorted(seen['odom'], key=lambda m: time_to_ns(m.header.stamp))
    x = np.array([m.pose.pose.position.x for m in odom])
    y = np.array([m.pose.pose.position.y for m in odom])
    assert len(x) == len(pure.x)
    assert np.max(np.hypot(x - pure.x, y - pure.y)) < 1e-9


def test_state_topics_come_with_every_command_or_every_nth() -> None:
    # 0.3 s at dt = 0.01: commands for k = 0..30. By default the state topics come with each
    # of them (bags complete); with publish_state_every: 4, with k = 0, 4, ..., 28 only, and
    # carry the same values as the full run's at those steps.
    full = run_lockstep('straight_test1', duration=0.3, states=31)
    every4 = run_lockstep('straight_test1', 'publish_state_every:=4', duration=0.3, states=8)
    k_full = sorted(round(m.data[0] / 0.01) for m in full['state'])
    assert k_full == list(range(31))
    assert sorted(time_to_ns(m.header.stamp) for m in full['error']) == [
        k * 10_000_000 for k in range(31)]
    by_k = {round(m.data[0] / 0.01): list(m.data) for m in full['state']}
    k4 = sorted(round(m.data[0] / 0.01) for m in every4['state'])
    assert k4 == list(range(0, 31, 4))
    assert sorted(time_to_ns(m.header.stamp) for m in every4['error']) == [
        k * 10_000_000 for k in range(0, 31, 4)]
    for m in every4['state']:
        assert list(m.data) == by_k[round(m.data[0] / 0.01)]
    assert len(every4['cmds']) == len(full['cmds']) == 31


def test_in_lockstep_only_the_nodes_that_read_their_clock_follow_clock() -> None:
    # The plant makes sim time, the generator answers /clock raw and the controller takes
    # its time from the odometry's stamps: none sets use_sim_time, so /clock has exactly one
    # reader in the stack, the generator's own subscription (docs/time_and_alignment.md).
    args = scenario_args('curvilinear', 'duration:=1.0')
    with private_context() as ctx:
        plant = KinematicPlant(context=ctx, cli_args=args)
        generator = ReferenceGenerator(context=ctx, cli_args=args)
        controller = TrackingController(context=ctx, cli_args=args)
        stack = NodeStack(ctx, [generator, controller, plant])
        try:
            def readers() -> list[str]:
                return sorted(i.node_name for i in plant.get_subscriptions_info_by_topic('/clock'))

            assert stack.spin_until(lambda: len(readers()) >= 1, timeout=30.0), readers()
            stack.spin_for(0.5)  # anything else there would be discovered by now
            assert readers() == ['reference_generator']
            assert [n.get_parameter('use_sim_time').value
                    for n in (plant, generator, controller)] == [False, False, False]
        finally:
            stack.close()


def test_start_outside_54_warns() -> None:
    # ||e(t0)|| = hypot(1.3, 1.3) = 1.84 m > 1.71 m (54) for the paper's envelope, which a
    # short run must give explicitly (its own envelope over 0.5 s would be wider).
    seen = run_lockstep('curvilinear', 'start.x:=1.3', 'start.y:=1.3',
                        'envelope.from_profile:=false', 'envelope.v_r_min:=1.5',
                        'envelope.v_r_max:=1.7', 'envelope.omega_r_max:=0.5', duration=0.5)
    status = seen['status']
    assert status.level == 1
    assert 'start outside the guaranteed region' in status.message
    assert '(54)' in status.message and '1.838' in status.message


def test_d_not_positive_is_an_error_with_its_numbers() -> None:
    # Robot 4 m ahead on the line: D = 1.6 - 0.5 * 4 = -0.4 at t = 0.
    seen = run_lockstep('straight_test1', 'start.x:=4.0', 'start.y:=0.0', 'start.theta:=0.0',
                        duration=0.05)
    first = [d for d in seen['diags'] if d.status[0].level == b'\x02']
    assert first, 'no ERROR on /diagnostics'
    assert first[0].status[0].message.startswith('D = -0.400 <= 0 at t = 0.00 s')
    values = {kv.key: kv.value for kv in first[0].status[0].values}
    assert values['first_D_violation'] == 'D = -0.4000 at t = 0.00 s'


def test_runtime_gain_changes_are_validated() -> None:
    args = scenario_args('curvilinear')
    with private_context() as ctx:
        node = TrackingController(context=ctx, cli_args=args)
        try:
            # Outside the declared range [0, 1000]: rclpy refuses it against the descriptor.
            result = node.set_parameters([Parameter('gains.k_e', value=-1.0)])[0]
            assert not result.successful and 'out of range' in result.reason, result.reason
            # In the range but not a gain: the core's check, in the set callback.
            result = node.set_parameters([Parameter('gains.k_e', value=0.0)])[0]
            assert not result.successful and 'k_e must be finite and > 0' in result.reason
            assert node.core.gains.k_e == 0.5
            assert node.set_parameters([Parameter('gains.k_e', value=1.0)])[0].successful
            # s = v_r_min / sqrt(k_e^2 + omega_r_max^2) = 1.5 / sqrt(1.25)
            assert node.core.monitor.bounds.s == pytest.approx(1.5 / math.sqrt(1.25), rel=1e-6)
            result = node.set_parameters([Parameter('dt', value=0.02)])[0]
            assert not result.successful  # read-only
        finally:
            node.destroy_node()


def test_invalid_gain_at_start_up_fails_with_a_readable_message() -> None:
    from unicycle_tracking.core.errors import ScenarioError

    with private_context() as ctx:
        with pytest.raises(ScenarioError, match='gains.k_mu.*outside|k_mu must be'):
            TrackingController(context=ctx, cli_args=scenario_args('curvilinear',
                                                                     'gains.k_mu:=-2.0'))


def realtime_controller(ctx: Any, *extra: str) -> TrackingController:
    return TrackingController(context=ctx, cli_args=scenario_args(
        'straight_test1', 'mode:=realtime', 'autostart:=true', 'odom_timeout:=0.3', *extra))


def test_bad_odometry_is_dropped_and_stale_odometry_stops_the_robot() -> None:
    with private_context() as ctx:
        controller = realtime_controller(ctx)
        stack = NodeStack(ctx, [controller])
        feeder = stack.add(rclpy.create_node('feeder', context=ctx))
        odom_pub = feeder.create_publisher(Odometry, 'odom', 10)
        ref_gen = ReferenceGenerator(context=ctx, cli_args=scenario_args(
            'straight_test1', 'mode:=realtime'))
        stack.add(ref_gen)
        cmds: list[TwistStamped] = []
        collect(feeder, TwistStamped, 'cmd_vel', cmds)
        try:
            assert stack.spin_until(lambda: ref_gen.published > 5 and
                                    odom_pub.get_subscription_count() > 0, 10.0)

            def send(x: float, *, stamp_ns: int | None = None, qw: float = 1.0) -> None:
                now = controller.get_clock().now().nanoseconds
                msg = odometry_msg(now if stamp_ns is None else stamp_ns, x, -0.2, 0.0, 0.0,
                                   0.0, 'odom', 'base_link')
                msg.pose.pose.orientation.w = qw
                odom_pub.publish(msg)

            send(math.nan)
            send(0.0, qw=0.5)  # not normalised
            stack.spin_for(0.2)
            assert controller.core.dropped['odom:non_finite'] == 1
            assert controller.core.dropped['odom:quaternion'] == 1
            assert controller.status().level >= 1
            # Fresh odometry: commands flow, all finite.
            for _ in range(10):
                send(0.0)
                stack.spin_for(0.02)
            good = len(cmds)
            assert good >= 5
            old = controller.get_clock().now().nanoseconds - 10**9
            send(0.0, stamp_ns=old)  # older than odom_timeout
            stack.spin_for(0.05)
            assert controller.core.dropped['odom:stale'] == 1
            # Cut the odometry: within odom_timeout plus a watchdog tick, zero and ERROR.
            stack.spin_until(lambda: bool(controller.watchdog.stale), 2.0)
            assert controller.watchdog.stale and controller.status().level == 2
            stack.spin_for(0.1)
            last = cmds[-1].twist
            assert last.linear.x == 0.0 and last.angular.z == 0.0
            # It resumes when odometry returns.
            send(0.0)
            stack.spin_for(0.1)
            assert not controller.watchdog.stale
            assert all(math.isfinite(c.twist.linear.x) and math.isfinite(c.twist.angular.z)
                       for c in cmds)
            assert cmds[-1].twist.linear.x > 0.5
        finally:
            stack.close()


def test_free_running_loop_converges() -> None:
    # Realtime mode: timers at 100 Hz, reference aligned to odometry stamps. Faster gains
    # than Test 1 keep the test short: ||e|| decays like exp(-1.5 t).
    extra = ['mode:=realtime', 'duration:=30.0', 'gains.k_e:=1.5', 'gains.k_mu:=4.0']
    with private_context() as ctx:
        controller = TrackingController(context=ctx, cli_args=scenario_args(
            'straight_test1', *extra, 'autostart:=true'))
        plant = KinematicPlant(context=ctx, cli_args=scenario_args('straight_test1', *extra))
        ref = ReferenceGenerator(context=ctx, cli_args=scenario_args('straight_test1', *extra))
        stack = NodeStack(ctx, [ref, controller, plant])
        try:
            def converged() -> bool:
                step = controller.core.last_step
                return step is not None and math.hypot(step.law.e_x, step.law.e_y) < 0.05

            # exp(-1.5 t) from 2.4 m is under 5 cm after 2.6 s of tracking; the deadline
            # leaves room for a slow start-up on a loaded machine.
            assert stack.spin_until(converged, 20.0), controller.status().message
            assert controller.commands > 100  # ~260 at 100 Hz, less what stalls skip
        finally:
            stack.close()
