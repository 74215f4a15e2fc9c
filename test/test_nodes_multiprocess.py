"""The installed executables as real processes over DDS, found as `ros2 run` finds them."""

from __future__ import annotations

from collections.abc import Iterator
import math
import os
from pathlib import Path
import signal
import subprocess
import time

import numpy as np
import pytest

from helpers.ros import collect, scenario_args

import rclpy  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from unicycle_tracking.core.law.cascade import tracking_error  # noqa: E402
from unicycle_tracking.core.params.scenario import load_scenario  # noqa: E402
from unicycle_tracking.core.sim.pure import simulate_sampled  # noqa: E402
from unicycle_tracking.ros.conversions import time_to_ns  # noqa: E402
from unicycle_tracking.ros.qos import LOCKSTEP_QOS  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402
from unicycle_tracking.run.launch import LauncherError, find_executable  # noqa: E402

from helpers.streams import check_stream, logged_count, step_stamps  # noqa: E402

pytestmark = pytest.mark.ros

NODES = ('reference_generator', 'tracking_controller', 'kinematic_plant')


@pytest.fixture
def executables() -> dict[str, Path]:
    try:
        return {name: find_executable(name) for name in NODES}
    except LauncherError as exc:
        pytest.fail(f'{exc} (run the tests through `make test`)')


class Processes:
    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, name: str, exe: Path, args: list[str]) -> None:
        log = (self.log_dir / f'{name}.log').open('wb')
        self.procs[name] = subprocess.Popen(
            [str(exe), *args], stdout=log, stderr=subprocess.STDOUT, env=os.environ.copy(),
            start_new_session=True)

    def log(self, name: str) -> str:
        return (self.log_dir / f'{name}.log').read_text(errors='replace')

    def stop_all(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for proc in self.procs.values():
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


@pytest.fixture
def processes(tmp_path: Path) -> Iterator[Processes]:
    procs = Processes(tmp_path)
    try:
        yield procs
    finally:
        procs.stop_all()


def test_three_processes_converge_and_stop_cleanly(executables: dict[str, Path],
                                                    processes: Processes) -> None:
    duration = 4.0
    args = scenario_args('spiral_comparative', f'duration:={duration}')[1:]
    with private_context() as ctx:
        spy = rclpy.create_node('spy', context=ctx)
        stack = NodeStack(ctx, [spy])
        odom: list[Odometry] = []
        refs: list[Odometry] = []
        cmds: list[TwistStamped] = []
        # The lockstep QoS (transient local): the spy sees every step from step 0, whether
        # its subscriptions match before the plant's first step or after it.
        collect(spy, Odometry, 'odom', odom, qos=LOCKSTEP_QOS)
        ref_sub = collect(spy, Odometry, 'reference', refs, qos=LOCKSTEP_QOS)
        cmd_sub = collect(spy, TwistStamped, 'cmd_vel', cmds, qos=LOCKSTEP_QOS)
        clocks: list[Clock] = []
        collect(spy, Clock, '/clock', clocks, qos=LOCKSTEP_QOS)
        try:
            extra = {'tracking_controller': ['-p', 'autostart:=true'],
                     # The plant steps only once the spy listens to odom and /clock, too.
                     'kinematic_plant': ['-p', 'wait_for_nodes:=[spy]']}
            for name in NODES:
                if name == 'kinematic_plant':
                    # As `run` does: the plant last, once the spy hears the others.
                    assert stack.spin_until(lambda: ref_sub.get_publisher_count() > 0 and
                                            cmd_sub.get_publisher_count() > 0, 30.0)
                processes.start(name, executables[name],
                                ['--ros-args', *args, *extra.get(name, [])])
            end_ns = round(duration * 1e9)

            def finished() -> bool:
                return any(time_to_ns(c.header.stamp) == end_ns for c in cmds)

            if not stack.spin_until(finished, timeout=60.0):
                last = max((time_to_ns(c.header.stamp) for c in cmds), default=None)
                pytest.fail(f'no command for the last step ({len(cmds)} commands, last {last}, '
                            f'{len(odom)} odom); logs:\n' + '\n'.join(
                    processes.log(n)[-2000:] for n in NODES))
            types = dict(spy.get_topic_names_and_types())
            assert types['/odom'] == ['nav_msgs/msg/Odometry']
            assert types['/reference'] == ['nav_msgs/msg/Odometry']
            assert types['/reference/accel'] == ['geometry_msgs/msg/AccelStamped']
            assert types['/cmd_vel'] == ['geometry_msgs/msg/TwistStamped']
            assert types['/clock'] == ['rosgraph_msgs/msg/Clock']
            assert types['/tracking/state'] == ['std_msgs/msg/Float64MultiArray']
            assert types['/diagnostics'] == ['diagnostic_msgs/msg/DiagnosticArray']
            # Every step once; a step the plant re-sent (an answer later than lockstep_retry)
            # again and identical on odom; the reference never twice.
            steps = round(duration / 0.01) + 1
            stamps = step_stamps(steps, 10_000_000)
            assert stack.spin_until(
                lambda: 'lockstep: finished' in processes.log('kinematic_plant'), 10.0)
            resent = logged_count(processes.log('kinematic_plant'),
                                  r'finished at step \d+ \((\d+) re-sent')
            assert stack.spin_until(lambda: len(odom) >= steps + resent and len(clocks) >=
                                    steps + resent and len(refs) >= steps, 10.0), \
                (len(odom), len(clocks), len(refs), resent)
            stack.spin_for(0.2)  # room for anything extra to show up (and fail the checks)
            check_stream('odom', [(time_to_ns(m.header.stamp), (
                m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.orientation.z,
                m.pose.pose.orientation.w)) for m in odom], stamps, resent)
            check_stream('/clock', [(time_to_ns(m.clock), ()) for m in clocks], stamps, resent)
            check_stream('reference', [(time_to_ns(m.header.stamp), m.pose.pose.position.x)
                                       for m in refs], stamps, 0)
            # Converged: the paper's 4.3 reaches the reference within about 4 s.
            last = max(odom, key=lambda m: time_to_ns(m.header.stamp))
            ref = next(r for r in refs if r.header.stamp == last.header.stamp)
            q, qr = last.pose.pose.orientation, ref.pose.pose.orientation
            e_x, e_y, _ = tracking_error(
                last.pose.pose.position.x, last.pose.pose.position.y,
                2 * math.atan2(q.z, q.w), ref.pose.pose.position.x, ref.pose.pose.position.y,
                2 * math.atan2(qr.z, qr.w))
            assert math.hypot(e_x, e_y) < 0.01
            # Across processes the run is still the pure simulation, step for step.
            sc = load_scenario('spiral_comparative', duration=duration)
            pure = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt,
                                    duration=sc.duration)
            by_stamp = {time_to_ns(m.header.stamp): m for m in odom}
            assert len(by_stamp) == len(pure.t)
            x = np.array([by_stamp[k].pose.pose.position.x for k in sorted(by_stamp)])
            assert np.max(np.abs(x - pure.x)) < 1e-9

            # SIGTERM: the controller sends a zero command and exits 0.
            before = len(cmds)
            controller = processes.procs['tracking_controller']
            controller.send_signal(signal.SIGTERM)
            stack.spin_until(lambda: controller.poll() is not None and len(cmds) > before, 10.0)
            assert controller.wait(timeout=5.0) == 0, processes.log('tracking_controller')
            assert cmds[-1].twist.linear.x == 0.0 and cmds[-1].twist.angular.z == 0.0
            answered = logged_count(processes.log('tracking_controller'),
                                    r'\((\d+) re-sent steps answered again\)')
            check_stream('cmd_vel', [(time_to_ns(m.header.stamp), (
                m.twist.linear.x, m.twist.angular.z)) for m in cmds[:before]], stamps, answered)
            # SIGINT stops the others cleanly.
            for name in ('kinematic_plant', 'reference_generator'):
                processes.procs[name].send_signal(signal.SIGINT)
                assert processes.procs[name].wait(timeout=10.0) == 0, processes.log(name)
        finally:
            stack.close()
