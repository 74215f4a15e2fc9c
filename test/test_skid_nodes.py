"""Node-level checks of the skid-steer pieces, in process (launch-free, real time).

diff_drive_base with config/skid_steer.yaml, and the controller's alpha_dot / omega_scale
parameters.
"""

from __future__ import annotations

import math
import statistics
from typing import Any

import pytest

from helpers.ros import collect, scenario_args

import rclpy  # noqa: E402

from geometry_msgs.msg import TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402

from unicycle_tracking.core.errors import ScenarioError  # noqa: E402
from unicycle_tracking.core.law.alpha_dot import AlphaDotConfig  # noqa: E402
from unicycle_tracking.core.law.slip import SlipConfig  # noqa: E402
from unicycle_tracking.core.params.scenario import load_scenario  # noqa: E402
from unicycle_tracking.core.sim.diffdrive import DiffDriveConfig, OdomSchedule  # noqa: E402
from unicycle_tracking.core.sim.on_base import simulate_on_base  # noqa: E402
from unicycle_tracking.nodes.diff_drive_base import DiffDriveBase  # noqa: E402
from unicycle_tracking.nodes.kinematic_plant import KinematicPlant  # noqa: E402
from unicycle_tracking.nodes.reference_generator import ReferenceGenerator  # noqa: E402
from unicycle_tracking.nodes.tracking_controller import TrackingController  # noqa: E402
from unicycle_tracking.ros.conversions import ns_to_time, time_to_ns  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, TickingNode, private_context  # noqa: E402

pytestmark = pytest.mark.ros


def stamp_ns(msg: Any) -> int:
    return time_to_ns(msg.header.stamp)


@pytest.mark.serial  # the slip integrated over the wall clock's uneven ticks
def test_skid_base_node_slides_turns_less_and_publishes_on_an_uneven_clock() -> None:
    v, omega = 0.5, 0.6
    with private_context() as ctx:
        base = DiffDriveBase(context=ctx, cli_args=scenario_args('skid_steer'))
        stack = NodeStack(ctx, [base])
        spy = stack.add(TickingNode('spy', context=ctx))
        truth: list[Odometry] = []
        odom: list[Odometry] = []
        collect(spy, Odometry, 'base/ground_truth', truth)
        collect(spy, Odometry, 'odom', odom)
        pub = spy.create_publisher(TwistStamped, 'cmd_vel', 10)

        def send() -> None:
            msg = TwistStamped()
            msg.header.stamp = ns_to_time(spy.get_clock().now().nanoseconds)
            msg.twist.linear.x, msg.twist.angular.z = v, omega
            pub.publish(msg)

        spy.add_ticker(0.05, send)
        try:
            assert stack.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
            stack.spin_for(2.5)
            cfg = base.config
            # After the limiter's ramps (0.5 s at 1 m/s^2, 0.2 s at 3 rad/s^2) and five
            # lag constants (0.5 s): v as asked, the yaw rate eta omega, sliding out of the
            # turn at -c eta omega (about 0.1 omega).
            last = truth[-1].twist.twist
            assert last.linear.x == pytest.approx(v, abs=2e-3)
            assert last.angular.z == pytest.approx(cfg.yaw_efficiency * omega, abs=2e-3)
            assert last.linear.y == pytest.approx(-0.1 * cfg.yaw_efficiency * omega, abs=2e-4)
            # The odometry is the ground truth (odom_source: ground_truth), message by message.
            by_stamp = {stamp_ns(m): m.pose.pose for m in truth}
            matched = [m for m in odom if stamp_ns(m) in by_stamp]
            assert len(matched) > 0.9 * len(odom)
            assert all(m.pose.pose == by_stamp[stamp_ns(m)] for m in matched)
            # 16-21 ms apart with occasional gaps (the schedule; the runner's own lateness
            # only spreads it): the median interval is the nominal 18.5 ms.
            gaps = [(b - a) * 1e-9 for a, b in zip(map(stamp_ns, odom), map(stamp_ns, odom[1:]))]
            assert statistics.median(gaps) == pytest.approx(0.0185, abs=0.0015)
        finally:
            stack.close()


def test_controller_takes_the_alpha_dot_parameters_and_refuses_bad_ones() -> None:
    with private_context() as ctx:
        node = TrackingController(context=ctx, cli_args=scenario_args('skid_steer'))
        try:
            assert node.core.alpha_rate is not None  # the file asks for alpha_dot: measured
            assert node.core.alpha_rate.config.time_constant == 0.04
            assert node.core.omega_scale == 1.5
            assert node.get_parameter('alpha_dot').value == 'measured'
            assert node.core.slip is not None  # slip_compensation: icr
            assert node.core.slip.config.window == 5.0
        finally:
            node.destroy_node()
        node = TrackingController(context=ctx, cli_args=scenario_args('curvilinear'))
        try:
            assert node.core.alpha_rate is None and node.core.omega_scale == 1.0  # the paper's
            assert node.core.slip is None
        finally:
            node.destroy_node()
        with pytest.raises(ScenarioError, match="alpha_dot: 'finite' is not one of analytic"):
            TrackingController(context=ctx, cli_args=scenario_args(
                'curvilinear', 'alpha_dot:=finite'))


@pytest.mark.parametrize('slip', ['none', 'icr'])
def test_lockstep_with_measured_alpha_dot_equals_the_core_loop(slip: str) -> None:
    # The node stack in lockstep (kinematic plant) against core.sim.on_base on the exact base:
    # the measured alpha', omega_scale and the slip compensation are decided in the core, so
    # they agree to rounding (the generator's reference_path must not restart the estimate).
    duration = 4.0
    args = scenario_args('curvilinear', f'duration:={duration}', 'alpha_dot:=measured',
                         'alpha_dot_time_constant:=0.03', 'omega_scale:=1.2',
                         f'slip_compensation:={slip}')
    with private_context() as ctx:
        plant = KinematicPlant(context=ctx, cli_args=args)
        controller = TrackingController(context=ctx, cli_args=args + ['-p', 'autostart:=true'])
        stack = NodeStack(ctx, [ReferenceGenerator(context=ctx, cli_args=args), controller, plant])
        spy = stack.add(rclpy.create_node('spy', context=ctx))
        cmds: list[TwistStamped] = []
        collect(spy, TwistStamped, 'cmd_vel', cmds)
        try:
            assert stack.spin_until(lambda: plant.lockstep.finished, timeout=60.0), \
                'lockstep stalled'
            stack.spin_until(lambda: len(cmds) >= plant.lockstep.steps + 1, timeout=5.0)
        finally:
            stack.close()
    sc = load_scenario('curvilinear', duration=duration)
    exact = DiffDriveConfig(motor_time_constant=0.0, ticks_per_rev=0, wheel_speed_max=math.inf)
    core = simulate_on_base(sc.profile, sc.gains, sc.start, duration=duration, config=exact,
                            schedule=OdomSchedule(1.0 / sc.dt), omega_scale=1.2,
                            alpha_dot=AlphaDotConfig('measured', time_constant=0.03),
                            slip=SlipConfig(slip))
    sent = sorted(((stamp_ns(c), c.twist.linear.x, c.twist.angular.z) for c in cmds))
    assert len(sent) >= len(core.t) == 401
    for k, (stamp, v, omega) in enumerate(sent[:len(core.t)]):
        assert stamp == round(core.t[k] * 1e9)
        assert (v, omega) == pytest.approx(tuple(core.command[k]), abs=1e-9)
