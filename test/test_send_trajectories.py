"""Trajectories at run time through a running stack, sent by `unicycle-tracking send`.

The reference generator (waiting for trajectories: trajectory.initial none), the controller
and the kinematic plant run in this process in real time; `send` runs as its own process,
twice: a 30 s line from a profile CSV, then a circle from a YAML profile that starts
SWITCH s after the line (`--at`), where the line is then, so the switch is continuous. The
reference must be the line up to the circle's start and the circle from then on (both known
in closed form), the robot must follow, and it must stop at the circle's end.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
import shutil
import subprocess
import sys
import time
from typing import Any

import pytest

from helpers.ros import collect, scenario_args

import rclpy  # noqa: E402

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Odometry, Path as PathMsg  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from unicycle_tracking.core.controller.ending import Phase  # noqa: E402
from unicycle_tracking.core.kinematics import integrate_arc  # noqa: E402
from unicycle_tracking.core.law.cascade import tracking_error  # noqa: E402
from unicycle_tracking.nodes.kinematic_plant import KinematicPlant  # noqa: E402
from unicycle_tracking.nodes.reference_generator import ReferenceGenerator  # noqa: E402
from unicycle_tracking.nodes.tracking_controller import TrackingController  # noqa: E402
from unicycle_tracking.ros.conversions import time_to_ns  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402

pytestmark = pytest.mark.ros

S = 1_000_000_000
LINE_SPEED = 0.5
SWITCH = 20.0  # s after the line's start (the second send has that long to get there)
CIRCLE = {'v': 0.5, 'omega': 0.2, 'x0': LINE_SPEED * SWITCH, 'y0': 0.0, 'duration': 4.0}


def command() -> list[str]:
    exe = shutil.which('unicycle-tracking')
    return [exe] if exe else [sys.executable, '-m', 'unicycle_tracking.cli']


def write_files(folder: Path) -> tuple[Path, Path]:
    line = folder / 'line.csv'
    rows = ['t,x,y,theta,v,omega'] + [f'{0.5 * k},{LINE_SPEED * 0.5 * k},0.0,0.0,{LINE_SPEED},0.0'
                                      for k in range(61)]  # 30 s
    line.write_text('\n'.join(rows) + '\n')
    circle = folder / 'circle.yaml'
    circle.write_text(
        '/**:\n  ros__parameters:\n'
        f"    duration: {CIRCLE['duration']}\n    dt: 0.1\n"
        f"    profile: {{type: constant_twist, v: {CIRCLE['v']}, omega: {CIRCLE['omega']}, "
        f"x0: {CIRCLE['x0']}, y0: {CIRCLE['y0']}, theta0: 0.0}}\n")
    return line, circle


def send(stack: NodeStack, *args: str) -> str:
    """Run `unicycle-tracking send ...` while the stack spins; return its output."""
    proc = subprocess.Popen([*command(), 'send', *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=os.environ.copy())
    try:
        assert stack.spin_until(lambda: proc.poll() is not None, 60.0), 'send did not finish'
    finally:
        if proc.poll() is None:
            proc.kill()
    out = proc.stdout.read() if proc.stdout else ''
    assert proc.returncode == 0, out
    return out


def stamp(msg: Any) -> int:
    return time_to_ns(msg.header.stamp)


@pytest.mark.serial  # realtime goals in turn, each within its deadline
def test_two_trajectories_in_turn_then_the_stop(tmp_path: Path) -> None:
    line, circle = write_files(tmp_path)
    with private_context() as ctx:
        args = scenario_args('curvilinear', 'mode:=realtime', 'trajectory.initial:=none',
                             'start.x:=0.0', 'start.y:=0.3', 'start.theta:=0.0')
        ref = ReferenceGenerator(context=ctx, cli_args=args)
        controller = TrackingController(context=ctx, cli_args=args + ['-p', 'autostart:=true'])
        plant = KinematicPlant(context=ctx, cli_args=args)
        stack = NodeStack(ctx, [ref, controller, plant])
        spy = stack.add(rclpy.create_node('spy', context=ctx))
        refs: list[Odometry] = []
        odom: list[Odometry] = []
        paths: list[PathMsg] = []
        diags: list[DiagnosticArray] = []
        collect(spy, Odometry, 'reference', refs, depth=5000)
        collect(spy, Odometry, 'odom', odom, depth=5000)
        collect(spy, DiagnosticArray, '/diagnostics', diags)
        spy.create_subscription(PathMsg, 'reference_path', paths.append, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        try:
            stack.spin_for(1.0)
            assert not refs  # nothing to follow yet
            out = send(stack, str(line))
            assert out.startswith('accepted Multi'), out
            # Stamped zero: it started on receipt, trimmed by the time it took to plan; s1 is
            # where its own time_from_start is zero (the line is at x = 0 there).
            first = ref.timeline.segments[-1]
            s1 = first.start_ns - round(first.offset * S)
            out = send(stack, str(circle), '--at', repr((s1 + round(SWITCH * S)) * 1e-9),
                       '--step', '0.1')
            assert 'accepted' in out, out
            assert ref.timeline.segments[-1].offset == 0.0, 'sent too late: it was trimmed'
            assert [d for d in diags if 'Trajectory 2:' in d.status[0].message][-1].status[0] \
                .level == b'\x00'  # it starts where the line is then: no start-jump warning
            s2 = ref.timeline.segments[-1].start_ns
            end = ref.timeline.end_ns
            assert end is not None and end == s2 + round(CIRCLE['duration'] * S)
            assert abs(s2 - (s1 + SWITCH * S)) < 1000  # --at in float seconds: ~0.2 us
            assert stack.spin_until(lambda: controller.core.ended_ns == end
                                    and controller.core.phase == Phase.DONE,
                                    (end - ref.get_clock().now().nanoseconds) * 1e-9 + 10.0)
            stack.spin_for(0.3)

            # The reference: the line up to s2, the circle from s2 to its end, nothing after.
            worst_line = worst_circle = 0.0
            for msg in refs:
                t, p = stamp(msg), msg.pose.pose.position
                assert s1 <= t <= end
                if t < s2:
                    worst_line = max(worst_line, math.hypot(p.x - LINE_SPEED * (t - s1) / S, p.y))
                else:
                    x, y, _ = integrate_arc(CIRCLE['x0'], CIRCLE['y0'], 0.0, CIRCLE['v'],
                                            CIRCLE['omega'], (t - s2) / S)
                    worst_circle = max(worst_circle, math.hypot(p.x - x, p.y - y))
            assert worst_line < 1e-6 and worst_circle < 1e-6, (worst_line, worst_circle)
            assert any(stamp(m) >= s2 for m in refs) and any(stamp(m) < s2 for m in refs)
            # The path was republished for each: it ends where the reference ends.
            assert paths and stamp(paths[-1].poses[-1]) == end

            # The robot followed: from 0.3 m beside the line to the line, then on the circle.
            # The error of the last odometry at or before t, against the reference in closed
            # form at the odometry's own stamp (the line, then the circle; its end after it).
            def reference_at(t_ns: int) -> tuple[float, float, float]:
                t_ns = min(max(t_ns, s1), end)
                if t_ns < s2:
                    return LINE_SPEED * (t_ns - s1) / S, 0.0, 0.0
                return integrate_arc(CIRCLE['x0'], CIRCLE['y0'], 0.0, CIRCLE['v'],
                                     CIRCLE['omega'], (t_ns - s2) / S)

            def error_at(t_ns: int) -> float:
                o = max((m for m in odom if stamp(m) <= t_ns), key=stamp)
                q = o.pose.pose
                r_x, r_y, r_theta = reference_at(stamp(o))
                e_x, e_y, _ = tracking_error(
                    q.position.x, q.position.y, 2 * math.atan2(q.orientation.z, q.orientation.w),
                    r_x, r_y, r_theta)
                return math.hypot(e_x, e_y)

            start = error_at(s1)
            before_switch = error_at(s2 - S // 10)
            after_switch = error_at(s2 + S // 10)
            at_end = error_at(end)
            print(f'||e||: {start:.4f} m at the start, {before_switch:.4f} m before the switch, '
                  f'{after_switch:.4f} m after it, {at_end:.4f} m at the end')
            assert start == pytest.approx(0.3, abs=0.01)
            assert max(before_switch, after_switch, at_end) < 0.01
            # And it stopped at the end: zero, and no motion since.
            assert controller.core.ended_ns == end
            assert plant.command == (0.0, 0.0)
            x_then = plant.x
            stack.spin_for(0.5)
            assert plant.x == x_then
            messages = [d.status[0].message for d in diags]
            assert any(m.startswith('trajectory complete') for m in messages)
        finally:
            stack.close()


def test_send_reports_a_refused_trajectory(tmp_path: Path) -> None:
    line, _ = write_files(tmp_path)
    with private_context() as ctx:
        args = scenario_args('curvilinear', 'mode:=realtime', 'trajectory.initial:=none')
        ref = ReferenceGenerator(context=ctx, cli_args=args)
        stack = NodeStack(ctx, [ref])
        try:
            proc = subprocess.Popen([*command(), 'send', str(line), '--frame', 'map'],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            assert stack.spin_until(lambda: proc.poll() is not None, 60.0)
            err = proc.stderr.read() if proc.stderr else ''
            assert proc.returncode == 2
            assert err.strip() == ("error: the reference generator refused "
                                   "MultiDOFJointTrajectory 1: frame_id 'map' is not the "
                                   "odometry frame 'odom' (no tf2 here: transform it before "
                                   "sending)"), err
            assert len(ref.timeline) == 0 and ref.trajectories.refused == 1
        finally:
            stack.close()


def test_send_without_a_stack_times_out_with_one_line(tmp_path: Path) -> None:
    line, _ = write_files(tmp_path)
    started = time.monotonic()
    run = subprocess.run([*command(), 'send', str(line), '--timeout', '2'],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert run.stderr.startswith('error: no reference generator subscribed to '
                                 '/reference_trajectory within 2 s'), run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
    assert time.monotonic() - started < 30


def test_an_untimed_path_is_timed_and_an_empty_one_stops(tmp_path: Path) -> None:
    # A 20 m line as a nav_msgs/Path with zero stamps: the generator times it by the
    # trapezoid (ramps of 0.2475 m in 0.9 s at 0.5 m/s^2, cruise 19.505 m at 0.5 m/s: 40.81 s).
    path = tmp_path / 'line.csv'
    path.write_text('t,x,y,theta\n' + ''.join(f'{k},{0.5 * k},0.0,0.0\n' for k in range(41)))
    with private_context() as ctx:
        args = scenario_args('curvilinear', 'mode:=realtime', 'trajectory.initial:=none')
        ref = ReferenceGenerator(context=ctx, cli_args=args)
        stack = NodeStack(ctx, [ref])
        try:
            out = send(stack, str(path), '--as', 'path', '--untimed')
            assert out.startswith('accepted Path 1: 41 points'), out
            (segment,) = ref.timeline.segments
            assert (segment.end_ns - segment.start_ns) * 1e-9 == pytest.approx(40.81)
            out = send(stack, '--stop')
            assert out.startswith('accepted MultiDOFJointTrajectory 2: empty: the reference '
                                  'ends at'), out
            now = ref.get_clock().now().nanoseconds
            assert ref.timeline.end_ns is not None
            assert segment.start_ns < ref.timeline.end_ns <= now < segment.end_ns
        finally:
            stack.close()
