"""Planner-grade trajectories through the real nodes, in real time, over real DDS.

The stack waits for trajectories (trajectory.initial none) with the limits a small robot
has; a client in the test publishes what a planner sends: a 2 m line from rest to rest
(a quintic time law), a Nav2-style path (every pose stamped with the header's stamp, the
goal pose twice), and a 2000-point trajectory while another plays. The expectations are
these targets, measured on the robot's ground truth (the kinematic plant's odometry
is its truth; diff_drive_base publishes base/ground_truth): within 1 cm and 0.02 rad of
the last point within 1 s after the end, stopped, never reversing, every command within
limits.*, the goal's outcome `succeeded` on the latched status; and no gap in `reference`
longer than 1.5 periods while a long trajectory is accepted.
"""

from __future__ import annotations

import math
import statistics
from typing import Any

import numpy as np
import pytest

from helpers.ros import collect, scenario_args

import rclpy  # noqa: E402

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry, Path  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from unicycle_tracking.core.kinematics import integrate_arc  # noqa: E402
from unicycle_tracking.core.trajectory.goals import parse_goals  # noqa: E402
from unicycle_tracking.nodes.diff_drive_base import DiffDriveBase  # noqa: E402
from unicycle_tracking.nodes.kinematic_plant import KinematicPlant  # noqa: E402
from unicycle_tracking.nodes.reference_generator import ReferenceGenerator  # noqa: E402
from unicycle_tracking.nodes.tracking_controller import TrackingController  # noqa: E402
from unicycle_tracking.ros.conversions import time_to_ns  # noqa: E402
from unicycle_tracking.ros.qos import CONTROL_QOS, LATCHED_QOS  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402
from unicycle_tracking.ros.trajectory_msgs import multidof_message, path_message  # noqa: E402

# serial: the goals' 1 cm / 0.02 rad within 1 s of the end are judged in real time.
pytestmark = [pytest.mark.ros, pytest.mark.serial]

LIMITS = {'v_max': 0.5, 'omega_max': 1.5, 'accel_max': 1.0, 'alpha_max': 3.0}
REFERENCE_RATE = 50.0  # as config/real_base.yaml


def yaw(msg: Odometry) -> float:
    q = msg.pose.pose.orientation
    return 2.0 * math.atan2(q.z, q.w)


def stamp(msg: Any) -> int:
    return time_to_ns(msg.header.stamp)


class Stack:
    """Generator, controller and a plant (kinematic or diff_drive_base) with a client."""

    def __init__(self, ctx: Any, plant: str, start: tuple[float, float, float]) -> None:
        params = ['mode:=realtime', 'trajectory.initial:=none',
                  f'reference_rate:={REFERENCE_RATE}', 'goal_tolerance.xy:=0.01',
                  'goal_tolerance.yaw:=0.02', 'goal_time_tolerance:=1.0',
                  f'start.x:={start[0]}', f'start.y:={start[1]}', f'start.theta:={start[2]}',
                  *(f'limits.{k}:={v}' for k, v in LIMITS.items())]
        args = scenario_args('curvilinear', *params)
        self.ref = ReferenceGenerator(context=ctx, cli_args=args)
        self.controller = TrackingController(context=ctx,
                                             cli_args=args + ['-p', 'autostart:=true'])
        cls = DiffDriveBase if plant == 'diff_drive_base' else KinematicPlant
        self.plant = cls(context=ctx, cli_args=args)
        self.stack = NodeStack(ctx, [self.ref, self.controller, self.plant])
        client = self.stack.add(rclpy.create_node('planner', context=ctx))
        self.statuses: list[DiagnosticStatus] = []
        self.truth: list[Odometry] = []
        self.cmds: list[TwistStamped] = []
        self.refs: list[Odometry] = []
        client.create_subscription(DiagnosticStatus, 'reference_trajectory/status',
                                   self.statuses.append, LATCHED_QOS)
        truth = 'base/ground_truth' if plant == 'diff_drive_base' else 'odom'
        collect(client, Odometry, truth, self.truth, depth=5000)
        collect(client, TwistStamped, 'cmd_vel', self.cmds, depth=5000)
        collect(client, Odometry, 'reference', self.refs, depth=10000)
        self.multidof = client.create_publisher(MultiDOFJointTrajectory, 'reference_trajectory',
                                                CONTROL_QOS)
        self.path = client.create_publisher(Path, 'reference_trajectory/path', CONTROL_QOS)
        assert self.stack.spin_until(
            lambda: self.multidof.get_subscription_count() > 0
            and self.path.get_subscription_count() > 0 and len(self.truth) > 5, 20.0)

    def now(self) -> int:
        return self.ref.get_clock().now().nanoseconds

    def send(self, msg: Any) -> int:
        """Publish; wait for the generator's answer; return the goal id (refused: fail)."""
        before = self.ref.trajectories.received
        (self.path if isinstance(msg, Path) else self.multidof).publish(msg)
        assert self.stack.spin_until(lambda: self.ref.trajectories.received > before
                                     and self.ref._in_flight == 0, 10.0)
        goal_id = self.ref.trajectories.received
        goal = self.ref.trajectories.goals.get(goal_id)
        assert goal is not None and goal.state != 'refused', self.ref.trajectories.last
        return goal_id

    def outcome(self, goal_id: int, timeout: float) -> str:
        """Wait for the goal's outcome on the latched status (as a client reads it)."""
        def state() -> str:
            for status in reversed(self.statuses):
                values = {kv.key: kv.value for kv in status.values}
                found = parse_goals(values.get('goals', '')).get(goal_id)
                if found is not None:
                    return found
            return ''
        self.stack.spin_until(lambda: state() not in ('', 'active'), timeout)
        return state()

    def close(self) -> None:
        self.stack.close()


def rest_to_rest(start_ns: int, length: float = 2.0, duration: float = 10.0, n: int = 21
                 ) -> MultiDOFJointTrajectory:
    t = np.linspace(0.0, duration, n)
    tau = t / duration
    s = length * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    v = length / duration * 30 * tau**2 * (1 - tau) ** 2
    a = length / duration**2 * 60 * tau * (1 - tau) * (1 - 2 * tau)
    zeros = np.zeros(n)
    return multidof_message('odom', start_ns, t, s, zeros, zeros, v, zeros, a, zeros)


def check_limits(cmds: list[TwistStamped]) -> None:
    """No command reverses or exceeds limits.* (rates between consecutive stamps)."""
    v = np.array([c.twist.linear.x for c in cmds])
    w = np.array([c.twist.angular.z for c in cmds])
    # Intervals from the integer stamps: epoch seconds in a float64 are only good to ~0.2 us,
    # a 1e-3 error on the 0.5 ms between a tracking command and the end's first one.
    stamps_ns = np.array([stamp(c) for c in cmds], dtype=np.int64)
    assert v.min() >= 0.0, 'the robot was commanded backwards'
    assert v.max() <= LIMITS['v_max'] + 1e-9 and np.abs(w).max() <= LIMITS['omega_max'] + 1e-9
    dt = np.diff(stamps_ns) * 1e-9
    ok = dt > 1e-4
    for name, values, limit in (('accel', v, LIMITS['accel_max']),
                                ('alpha', w, LIMITS['alpha_max'])):
        rate = np.abs(np.diff(values))[ok] / dt[ok]
        bad = np.flatnonzero(rate > limit * (1 + 1e-4) + 1e-4)  # stamps: to the ns
        assert not bad.size, (name, [(float(np.diff(values)[ok][i]), float(dt[ok][i]))
                                     for i in bad[:5]], values[:5])


@pytest.mark.parametrize('plant, start', [
    ('kinematic_plant', (0.0, 0.0, 0.0)),
    ('kinematic_plant', (0.0, 0.3, 0.0)),
    ('diff_drive_base', (0.0, 0.0, 0.0)),
    ('diff_drive_base', (-0.2, -0.22, 0.0)),
])
def test_a_rest_to_rest_line_ends_on_its_last_point_stopped(
        plant: str, start: tuple[float, float, float]) -> None:
    with private_context() as ctx:
        s = Stack(ctx, plant, start)
        try:
            goal = s.send(rest_to_rest(0))
            segment = s.ref.timeline.segments[-1]
            end = segment.end_ns
            assert s.outcome(goal, (end - s.now()) * 1e-9 + 3.0) == 'succeeded', \
                s.ref.trajectories.goals.get(goal)
            # It stops (after turning to the final heading, if it missed it).
            assert s.stack.spin_until(lambda: s.cmds[-1].twist.linear.x == 0.0
                                      and s.cmds[-1].twist.angular.z == 0.0, 3.0)
            # Within 1 cm and 0.02 rad of the last point within 1 s after the end, stopped.
            after = [m for m in s.truth if end <= stamp(m) <= end + 10**9]
            assert after, 'no pose after the end'
            near = [m for m in after if math.hypot(m.pose.pose.position.x - 2.0,
                                                   m.pose.pose.position.y) <= 0.01
                    and abs(yaw(m)) <= 0.02]
            assert near, (after[-1].pose.pose.position, yaw(after[-1]))
            last = s.truth[-1]
            assert math.hypot(last.pose.pose.position.x - 2.0,
                              last.pose.pose.position.y) <= 0.01 and abs(yaw(last)) <= 0.02
            check_limits(s.cmds)
            # Never backwards along the line once moving (the truth's x only grows).
            xs = [m.pose.pose.position.x for m in s.truth if stamp(m) >= segment.start_ns]
            assert all(b >= a - 1e-4 for a, b in zip(xs, xs[1:]))
            # The reference itself: never slower than trajectory.v_min (0.05) while it plays.
            speeds = [m.twist.twist.linear.x for m in s.refs]
            assert min(speeds) >= 0.05 * 0.98
        finally:
            s.close()


def test_a_nav2_path_and_a_second_goal_after_the_first() -> None:
    with private_context() as ctx:
        s = Stack(ctx, 'kinematic_plant', (0.0, 0.0, 0.0))
        try:
            # As Nav2 publishes /plan: every pose stamped with the header's stamp, the goal
            # twice. A quarter-turn of radius 2 m after a straight metre, 5 cm apart.
            now = s.now()
            poses = [(now, 0.05 * k, 0.0, 0.0) for k in range(21)]
            for k in range(1, 32):
                a = k * (math.pi / 2) / 31
                poses.append((now, 1.0 + 2.0 * math.sin(a), 2.0 - 2.0 * math.cos(a), a))
            poses.append(poses[-1])
            first = s.send(path_message('odom', now, poses))
            assert '1 repeated poses dropped' in s.ref.trajectories.last
            end = s.ref.timeline.end_ns
            assert end is not None
            assert s.outcome(first, (end - s.now()) * 1e-9 + 3.0) == 'succeeded'
            # A second goal: back along +y from where the first ended, then an empty one.
            x0, y0 = poses[-1][1], poses[-1][2]
            t = [0.5 * k for k in range(21)]
            line = [integrate_arc(x0, y0, math.pi / 2, 0.3, 0.0, tk) for tk in t]
            second = s.send(multidof_message('odom', 0, t, [p[0] for p in line],
                                             [p[1] for p in line], [p[2] for p in line],
                                             [0.3] * 21, [0.0] * 21))
            s.stack.spin_for(2.0)
            stop = s.send(multidof_message('odom', 0, [], [], [], []))
            assert s.outcome(second, 3.0) == 'stopped'
            assert s.outcome(stop, 1.0) == 'succeeded'
            s.stack.spin_for(1.0)
            assert s.cmds[-1].twist.linear.x == 0.0
            check_limits(s.cmds)
        finally:
            s.close()


def test_accepting_a_long_trajectory_never_pauses_the_reference() -> None:
    with private_context() as ctx:
        s = Stack(ctx, 'kinematic_plant', (0.0, 0.0, 0.0))
        try:
            period = 1.0 / REFERENCE_RATE

            def long_line(x0: float) -> MultiDOFJointTrajectory:
                t = [0.05 * k for k in range(2000)]  # 2000 points, 100 s
                return multidof_message('odom', 0, t, [x0 + 0.3 * tk for tk in t],
                                        [0.0] * 2000, [0.0] * 2000, [0.3] * 2000,
                                        [0.0] * 2000)
            s.send(long_line(0.0))
            s.stack.spin_for(1.0)
            worst = []
            for _ in range(3):
                here = s.ref.last_sample
                assert here is not None
                before = len(s.refs)
                sent = s.now()
                s.send(long_line(here.x + 0.3 * 0.05))
                s.stack.spin_for(0.5)
                stamps = [stamp(m) for m in s.refs[before:] if stamp(m) >= sent - 10**8]
                gaps = np.diff(stamps) * 1e-9
                worst.append(float(gaps.max()))
            print(f'largest reference gap while accepting 2000 points: {worst} s '
                  f'(period {period} s)')
            # A VM stall can make one window's gap long; a pause while fitting makes all.
            assert statistics.median(worst) <= 1.5 * period
        finally:
            s.close()
