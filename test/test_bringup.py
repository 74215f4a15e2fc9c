"""`unicycle-tracking run` as a bring-up (trajectory.initial none), end to end on real DDS.

The run (its own processes, realtime, kinematic plant) must stay up past a trajectory's end
(a profile run exits about 1 s after it), past an empty trajectory and the pauses between
trajectories; take the next goal; stop in order at SIGINT (exit 130) with a readable bag;
and its summary must list the goals as `send --wait` (in this process) saw them decided.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
import zlib
from typing import Any

import pytest

pytest.importorskip('rclpy')

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

import rclpy  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402

from helpers.proc import die_with_parent, wait_for  # noqa: E402
from unicycle_tracking.analysis.inspection import inspect_bag  # noqa: E402
from unicycle_tracking.core.trajectory.files import Samples  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402
from unicycle_tracking.tools.send import SendResult, send_samples  # noqa: E402

pytestmark = pytest.mark.ros

SPEED = 0.25  # m/s
SCENARIO = f'''/**:
  ros__parameters:
    scenario: bringup
    dt: 0.02
    duration: 5.0
    profile: {{type: constant_twist, v: {SPEED}, omega: 0.0, x0: 0.0, y0: 0.0, theta0: 0.0}}
    start: {{x: 0.0, y: 0.0, theta: 0.0}}
    gains: {{k_e: 0.5, k_mu: 3.3}}
    trajectory: {{initial: none}}
    goal_tolerance: {{xy: 0.1}}
'''
BANNER = 'bring-up: the controller is active'
S = 1_000_000_000


def command() -> list[str]:
    exe = shutil.which('unicycle-tracking')
    return [exe] if exe else [sys.executable, '-m', 'unicycle_tracking.cli']


def line(x0: float, seconds: float) -> Samples:
    """Return a straight line along x from x0 at SPEED, a point every 0.5 s."""
    t = [0.5 * k for k in range(int(seconds / 0.5) + 1)]
    return Samples(t, [x0 + SPEED * s for s in t], [0.0] * len(t), [0.0] * len(t),
                   [SPEED] * len(t), [0.0] * len(t))


@pytest.fixture
def bringup(tmp_path: Path) -> Iterator[tuple[subprocess.Popen[str], Path, Any]]:
    scenario = tmp_path / 'bringup.yaml'
    scenario.write_text(SCENARIO)
    out = (tmp_path / 'run.out').open('w+')
    proc = subprocess.Popen([*command(), 'run', str(scenario), '--realtime', '--bag-dir',
                             str(tmp_path / 'bags')], stdout=out, stderr=subprocess.STDOUT,
                            text=True, preexec_fn=die_with_parent)
    try:
        yield proc, tmp_path / 'bags', out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        out.close()


def output(out: Any) -> str:
    out.flush()
    out.seek(0)
    return str(out.read())


def robot_x() -> float:
    """Return the robot's x from its odometry now."""
    with private_context() as ctx:
        stack = NodeStack(ctx, [])
        spy = stack.add(rclpy.create_node('spy', context=ctx))
        odom: list[Odometry] = []
        spy.create_subscription(Odometry, 'odom', odom.append, 10)
        try:
            assert stack.spin_until(lambda: len(odom) >= 2, 20.0), 'no odometry'
        finally:
            stack.close()
    return float(odom[-1].pose.pose.position.x)


@pytest.mark.serial  # the session's realtime timeline, goal after goal
def test_a_bringup_stays_up_between_goals_and_lists_them(
        bringup: tuple[subprocess.Popen[str], Path, Any]) -> None:
    proc, bags, out = bringup
    assert wait_for(lambda: BANNER in output(out) or proc.poll() is not None, 90.0), \
        output(out)
    assert proc.poll() is None, output(out)

    def alive_until(end_ns: int, after: float) -> None:
        # Past the end of the reference by `after` s, wall clock: the run is still up.
        wait = (end_ns - time.time_ns()) * 1e-9 + after
        assert not wait_for(lambda: proc.poll() is not None, max(wait, 0.0)), output(out)

    started = time.monotonic()
    a = send_samples(line(0.0, 2.0), wait=True, timeout=30.0)
    assert (a.goal_id, a.outcome) == (1, 'succeeded'), a
    assert a.end_ns is not None
    alive_until(a.end_ns, 1.5)  # a profile run exits about 1 s after the end
    b = send_samples(line(SPEED * 2.0, 10.0), timeout=30.0)  # from a's end, where it is
    assert (b.accepted, b.goal_id) == (True, 2), b
    time.sleep(1.0)
    stop: SendResult = send_samples(Samples([], [], [], []), empty=True, wait=True,
                                    timeout=30.0)
    assert (stop.goal_id, stop.outcome) == (3, 'succeeded'), stop
    assert stop.end_ns is not None
    alive_until(stop.end_ns, 1.5)
    c = send_samples(line(robot_x(), 2.0), wait=True, timeout=30.0)
    assert (c.goal_id, c.outcome) == (4, 'succeeded'), c
    assert c.end_ns is not None
    alive_until(c.end_ns, 0.5)
    session = time.monotonic() - started

    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130, output(out)
    text = output(out)
    for goal in ('goal 1 succeeded', 'goal 2 stopped', 'goal 3 succeeded', 'goal 4 succeeded'):
        assert goal in text, (goal, text)
    assert 'summary of' in text and 'goals (' in text, text

    (bag,) = [p for p in bags.iterdir() if not p.name.endswith('.logs')]
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        # Distinct trajectories: send publishes a copy again when no answer comes in 2 s.
        sent = {zlib.crc32(raw) for c, _, raw in reader.messages(
            [c for c in reader.connections if c.topic == '/reference_trajectory'])}
        refs = sorted(reader.deserialize(raw, c.msgtype).header.stamp.sec * S
                      + reader.deserialize(raw, c.msgtype).header.stamp.nanosec
                      for c, _, raw in reader.messages(
                          [c for c in reader.connections if c.topic == '/reference']))
    assert len(sent) == 4  # a, b, the stop, c: all recorded
    # The reference paused between the trajectories (after a's end, after the stop): the
    # run recorded the whole session, across the gaps.
    gaps = [(p, n) for p, n in zip(refs, refs[1:]) if n - p > S]
    assert len(gaps) == 2 and gaps[0][0] <= a.end_ns and gaps[1][0] <= stop.end_ns, gaps
    assert refs[-1] <= c.end_ns and refs[-1] > c.end_ns - S // 10
    goals = inspect_bag(bag).as_dict()['goals']
    assert [(g['id'], g['kind'], g['outcome']) for g in goals] == [
        (1, 'MultiDOFJointTrajectory', 'succeeded'), (2, 'MultiDOFJointTrajectory', 'stopped'),
        (3, 'MultiDOFJointTrajectory (empty)', 'succeeded'),
        (4, 'MultiDOFJointTrajectory', 'succeeded')]
    assert all(g['accepted_t'] <= g['decided_t'] for g in goals)
    assert goals[0]['error_xy'] <= 0.1 and goals[3]['error_xy'] <= 0.1
    print(f'session of 4 goals: {session:.1f} s')


def test_a_bringup_in_lockstep_is_refused_before_anything_starts(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # In lockstep nothing answers the plant's first step until a trajectory comes: the run
    # stalled at t = 0 and blamed the generator. It is refused at once, in one line.
    from unicycle_tracking.cli import main

    scenario = tmp_path / 'bringup.yaml'
    scenario.write_text(SCENARIO)
    assert main(['run', str(scenario), '--bag-dir', str(tmp_path / 'bags')]) == 2
    err = capsys.readouterr().err
    assert err == (f'error: {scenario}: trajectory.initial is none (the generator waits for '
                   'trajectories sent at run time): run it in real time with --realtime (or '
                   "--plant none); in lockstep nothing answers the plant's first step until "
                   'one arrives\n')
    assert not (tmp_path / 'bags').exists()
