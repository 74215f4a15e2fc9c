"""`unicycle-tracking run` end to end, as a user runs it, and its fault paths."""

from __future__ import annotations

from collections.abc import Iterator
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
from typing import Any

import numpy as np
import pytest

pytest.importorskip('rclpy')

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from unicycle_tracking.core.params.scenario import load_scenario  # noqa: E402
from unicycle_tracking.core.sim.pure import simulate_sampled  # noqa: E402

from helpers.proc import (  # noqa: E402,F401
    alive, child_running, children_of, die_with_parent, wait_for)
from helpers.streams import check_stream, logged_count, step_stamps  # noqa: E402

pytestmark = pytest.mark.ros

TYPES = {
    '/odom': 'nav_msgs/msg/Odometry',
    '/reference': 'nav_msgs/msg/Odometry',
    '/reference/accel': 'geometry_msgs/msg/AccelStamped',
    '/cmd_vel': 'geometry_msgs/msg/TwistStamped',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/tracking/state': 'std_msgs/msg/Float64MultiArray',
    '/tracking/error': 'geometry_msgs/msg/Vector3Stamped',
    '/reference_path': 'nav_msgs/msg/Path',
    '/reference_trajectory/status': 'diagnostic_msgs/msg/DiagnosticStatus',
}


def command() -> list[str]:
    exe = shutil.which('unicycle-tracking')
    return [exe] if exe else [sys.executable, '-m', 'unicycle_tracking.cli']


def read_bag(path: Path) -> dict[str, list[tuple[int, object]]]:
    out: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
        types = {c.topic: c.msgtype for c in reader.connections}
    out['__types__'] = [(0, types)]
    return out


def stamp_ns(stamp: object) -> int:
    return stamp.sec * 10**9 + stamp.nanosec  # type: ignore[attr-defined]


def _header_stamp(msg: object) -> int:
    if hasattr(msg, 'header'):
        return stamp_ns(msg.header.stamp)
    return round(msg.data[0] * 1e9)  # type: ignore[attr-defined]  # tracking/state: data[0] = t


def odom_content(msg: object) -> tuple[float, ...]:
    p, t = msg.pose.pose, msg.twist.twist  # type: ignore[attr-defined]
    return (p.position.x, p.position.y, p.orientation.z, p.orientation.w, t.linear.x,
            t.angular.z)


class Run:
    def __init__(self, tmp_path: Path, *args: str) -> None:
        self.bag_dir = tmp_path / 'bags'
        self.out = (tmp_path / 'run.out').open('w+')
        self.proc = subprocess.Popen([*command(), 'run', *args, '--bag-dir', str(self.bag_dir)],
                                     stdout=self.out, stderr=subprocess.STDOUT,
                                     preexec_fn=die_with_parent)
        self.kids: list[int] = []

    def output(self) -> str:
        self.out.flush()
        self.out.seek(0)
        return self.out.read()

    def bag(self) -> Path:
        bags = [p for p in self.bag_dir.iterdir() if not p.name.endswith('.logs')]
        assert len(bags) == 1, bags
        return bags[0]

    def started(self) -> bool:
        self.kids = children_of(self.proc.pid) or self.kids
        logs = list(self.bag_dir.glob('*.logs/kinematic_plant.log')) if self.bag_dir.exists() \
            else []
        return bool(logs) and 'lockstep: starting' in logs[0].read_text()

    def log(self, name: str) -> Path:
        return next(self.bag_dir.glob(f'*.logs/{name}.log'))

    def child(self, name: str) -> int:
        pid = child_running(self.proc.pid, name)
        assert pid is not None, f'no child process {name}'
        return pid


@pytest.fixture
def run_factory(tmp_path: Path) -> Iterator[object]:
    runs: list[Run] = []

    def make(*args: str) -> Run:
        runs.append(Run(tmp_path, *args))
        return runs[-1]

    yield make
    for run in runs:
        if run.proc.poll() is None:
            run.proc.kill()
            run.proc.wait()
        # No orphans: every child of the run is gone once it has exited.
        kids = run.kids
        assert wait_for(lambda kids=kids: not any(alive(pid) for pid in kids), 10.0), kids
        run.out.close()


def test_run_records_a_bag_that_matches_the_pure_simulator(run_factory: object) -> None:
    run = run_factory('straight_test1', '--duration', '5')  # type: ignore[operator]
    assert run.proc.wait(timeout=120) == 0, run.output()
    text = run.output()
    assert text.splitlines()[1].startswith('launcher: ')
    assert 'tracking_controller: ' in text and '--params-file' in text
    assert text.rstrip().splitlines()[-1] == 'run: exit 0: tracked to the end'
    bag = read_bag(run.bag())
    types = bag.pop('__types__')[0][1]
    for topic, msgtype in TYPES.items():
        assert types.get(topic) == msgtype, topic
    # Every step exactly once, except the steps the plant re-sent (a peer answered later
    # than lockstep_retry, e.g. in a stall of a loaded machine): those come again, identical,
    # on /clock and /odom, and the controller answers each again with its cached command.
    # The reference generator never publishes a sample twice.
    stamps = step_stamps(501, 10_000_000)
    resent = logged_count(run.log('kinematic_plant'), r'finished at step 500 \((\d+) re-sent')
    answered = logged_count(run.log('tracking_controller'),
                            r'\((\d+) re-sent steps answered again\)')
    check_stream('/clock', [(stamp_ns(m.clock), ()) for _, m in bag['/clock']], stamps, resent)
    check_stream('/odom', [(stamp_ns(m.header.stamp), odom_content(m)) for _, m in bag['/odom']],
                 stamps, resent)
    for topic in ('/reference', '/reference/accel', '/tracking/state', '/tracking/error'):
        check_stream(topic, [(_header_stamp(m), repr(m)) for _, m in bag[topic]], stamps, 0)
    # The run's commands, then the controller's zero command at exit.
    cmds = [m for _, m in bag['/cmd_vel']]
    assert cmds[-1].twist.linear.x == 0.0 and cmds[-1].twist.angular.z == 0.0
    check_stream('/cmd_vel', [(stamp_ns(m.header.stamp), (m.twist.linear.x, m.twist.angular.z))
                              for m in cmds[:-1]], stamps, answered)
    sc = load_scenario('straight_test1', duration=5.0)
    pure = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt, duration=sc.duration)
    by_stamp = {stamp_ns(m.header.stamp): (t, m) for t, m in bag['/odom']}  # repeats: equal
    odom = [by_stamp[k] for k in sorted(by_stamp)]
    x = np.array([m.pose.pose.position.x for _, m in odom])
    y = np.array([m.pose.pose.position.y for _, m in odom])
    assert np.max(np.hypot(x - pure.x, y - pure.y)) < 1e-9
    # In sim mode the bag's log times are sim time: the recorder's clock at receipt, which
    # is the last /clock it saw (0 before the first), so within the run's 0..5 s (wall-clock
    # times would be ~1.8e18 ns). How far it trails the stamps depends on the machine's load.
    for topic, items in bag.items():
        times = np.array([t for t, _ in items])
        assert times.min() >= 0 and times.max() <= 5 * 10**9, topic
    assert 'summary of' in text and '||e|| < 5 cm' in text
    assert_every_stamp_is_sim_time(bag, dt_ns=10_000_000, steps=500)


def assert_every_stamp_is_sim_time(bag: dict[str, list[tuple[int, object]]], *, dt_ns: int,
                                   steps: int) -> None:
    """Every stamp on every topic of a lockstep run's bag is sim time, none wall time.

    The control topics carry exactly the stamps t_k = k dt for k = 0..steps (the plant's /clock
    and odom, the generator's answers taken from the /clock message, the controller's answers
    and state stamped with the odometry's; a re-sent step repeats a stamp); the controller's
    own clock stamps (diagnostics, its zero command at exit) and the recorder's log times lie
    within the run. A wall-clock stamp (~1.8e18 ns) fails every one of these.
    """
    grid = {k * dt_ns for k in range(steps + 1)}
    end = max(grid)

    def ns(stamp: Any) -> int:
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)

    seen = set()
    for topic, items in bag.items():
        if topic == '__types__':
            continue
        seen.add(topic)
        assert all(0 <= t <= end for t, _ in items), (topic, 'log time')
        msgs = [m for _, m in items]
        if topic == '/clock':
            assert {ns(m.clock) for m in msgs} == grid, topic  # type: ignore[attr-defined]
        elif topic in ('/odom', '/reference', '/reference/accel', '/tracking/error',
                       '/cmd_vel'):  # cmd_vel: the zero at exit is stamped with the last step
            assert {ns(m.header.stamp) for m in msgs} == grid, topic  # type: ignore[attr-defined]
        elif topic == '/tracking/state':
            t = {round(m.data[0] * 1e9) for m in msgs}  # type: ignore[attr-defined]
            assert t == grid, topic
        elif topic == '/diagnostics':
            assert all(0 <= ns(m.header.stamp) <= end for m in msgs), topic  # type: ignore[attr-defined]
        elif topic == '/reference_path':  # the trajectory, on the sim-time timeline
            poses = [ns(p.header.stamp) for m in msgs for p in m.poses]  # type: ignore[attr-defined]
            assert all(0 <= ns(m.header.stamp) <= end for m in msgs), topic  # type: ignore[attr-defined]
            assert poses and min(poses) == 0 and max(poses) == end, topic
        elif topic == '/reference_trajectory/status':
            assert all(m.level == 0 for m in msgs), topic  # type: ignore[attr-defined]  # no stamp
        else:
            raise AssertionError(f'unexpected topic {topic} in the bag: check its stamps too')
    assert seen == set(TYPES), seen


def test_a_killed_node_stops_the_run_and_is_named(run_factory: object) -> None:
    run = run_factory('straight_test1', '--duration', '600')  # type: ignore[operator]
    assert wait_for(run.started, 60.0), run.output()
    os.kill(run.child('reference_generator'), signal.SIGKILL)
    assert run.proc.wait(timeout=60) == 1
    text = run.output()
    assert 'error: node reference_generator exited early' in text


def test_sigint_leaves_a_readable_bag_whose_last_command_is_zero(run_factory: object) -> None:
    run = run_factory('straight_test1', '--duration', '600')  # type: ignore[operator]
    assert wait_for(run.started, 60.0), run.output()
    # Interrupt a run that has made progress: the bag holds a flushed chunk of steps.
    mcap = next(run.bag().glob('*.mcap'))
    assert wait_for(lambda: mcap.stat().st_size > 200_000, 60.0), run.output()
    time_before = time.monotonic()
    run.proc.send_signal(signal.SIGINT)
    assert run.proc.wait(timeout=60) == 130, run.output()
    assert time.monotonic() - time_before < 30
    bag = read_bag(run.bag())
    cmds = [m for _, m in bag['/cmd_vel']]
    # The run's commands for steps 0..n-1 (re-sent ones again, identical), then the zero.
    assert cmds[-1].twist.linear.x == 0.0 and cmds[-1].twist.angular.z == 0.0
    law = [(stamp_ns(m.header.stamp), (m.twist.linear.x, m.twist.angular.z)) for m in cmds[:-1]]
    steps = len({stamp for stamp, _ in law})
    assert steps > 10
    answered = logged_count(run.log('tracking_controller'),
                            r'\((\d+) re-sent steps answered again\)')
    check_stream('/cmd_vel', law, step_stamps(steps, 10_000_000), answered)


def test_a_killed_recorder_leaves_a_bag_that_repair_recovers(run_factory: object) -> None:
    run = run_factory('straight_test1', '--duration', '600')  # type: ignore[operator]
    assert wait_for(run.started, 60.0), run.output()
    bag_path = run.bag()
    mcap = next(bag_path.glob('*.mcap'))
    assert wait_for(lambda: mcap.stat().st_size > 1_000_000, 60.0)
    os.kill(run.child('recorder'), signal.SIGKILL)
    assert run.proc.wait(timeout=60) == 1
    assert 'error: node recorder exited early' in run.output()
    assert not (bag_path / 'metadata.yaml').exists()
    repaired = subprocess.run([*command(), 'bag', 'repair', str(bag_path)],
                              capture_output=True, text=True)
    assert repaired.returncode == 0, repaired.stdout + repaired.stderr
    bag = read_bag(bag_path)
    odom = [(stamp_ns(m.header.stamp), odom_content(m)) for _, m in bag['/odom']]
    # Every complete chunk came back: a gap-free run of steps from t = 0, at least what the
    # file held before the kill less the open chunk (the writer flushes every 0.25 s). A
    # step the plant re-sent is there again, identical.
    steps = len({stamp for stamp, _ in odom})
    assert steps > 100
    check_stream('/odom', odom, step_stamps(steps, 10_000_000), len(odom) - steps)
