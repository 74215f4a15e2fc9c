"""Fault suite: a foreign publisher on the plant's cmd_vel is detected and reported.

Only the controller should command the plant. A second publisher (a stray `ros2 topic pub`,
a teleop node) is a WARN in the run's output and summary and on /diagnostics, naming the
publishers. In lockstep its default (volatile) QoS does not even match the plant's
transient-local subscription, so the run stays the pure simulation.
"""

from __future__ import annotations

from pathlib import Path
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import TwistStamped  # noqa: E402
import rclpy  # noqa: E402

from unicycle_tracking.core.params.scenario import load_scenario  # noqa: E402
from unicycle_tracking.core.sim.pure import simulate_sampled  # noqa: E402
from unicycle_tracking.ros.runner import private_context  # noqa: E402

from test_run import read_bag, run_factory, stamp_ns  # noqa: E402,F401  (a fixture)

pytestmark = pytest.mark.ros


def intrude(run: object, realtime: bool) -> int:
    """Publish on /cmd_vel from a foreign node until the run exits; return its status."""
    with private_context() as ctx:
        node = rclpy.create_node('intruder', context=ctx)
        try:
            pub = node.create_publisher(TwistStamped, '/cmd_vel', 10)
            msg = TwistStamped()
            msg.twist.linear.x = 0.0 if realtime else 5.0
            deadline = time.monotonic() + 120.0
            while run.proc.poll() is None and time.monotonic() < deadline:  # type: ignore
                if realtime:
                    msg.header.stamp = node.get_clock().now().to_msg()
                pub.publish(msg)  # lockstep: stamped 0, the plant's first step
                time.sleep(0.05)
            return run.proc.wait(timeout=10)  # type: ignore[attr-defined]
        finally:
            node.destroy_node()


def warned(bag: dict[str, list[tuple[int, object]]]) -> list[str]:
    """Return the messages of WARN statuses about cmd_vel on the bag's /diagnostics."""
    found = []
    for _, msg in bag['/diagnostics']:
        for status in msg.status:  # type: ignore[attr-defined]
            level = status.level[0] if isinstance(status.level, bytes) else status.level
            if status.name.endswith(': cmd_vel') and level == 1:
                found.append(f'{status.name}: {status.message}')
    return found


@pytest.mark.parametrize('realtime', [False, True])
def test_a_second_cmd_vel_publisher_is_a_warning(
        run_factory: object,  # noqa: F811 (the fixture imported above)
        tmp_path: Path, realtime: bool) -> None:
    # Lockstep runs 3 s of sim time in about 1 s of wall time: too short for the plant's
    # participant to discover the intruder on a loaded host (seen once: the run's watcher
    # saw it, the plant did not). 12 s takes about 4 s.
    duration = 3.0 if realtime else 12.0
    args = ['straight_test1', '--duration', f'{duration:g}'] + \
        (['--realtime'] if realtime else [])
    run = run_factory(*args)  # type: ignore[operator]
    assert intrude(run, realtime) == 0, run.output()
    text = run.output()
    expected = '2 publishers on /cmd_vel: /intruder, /tracking_controller'
    assert f'warning: {expected}' in text, text  # the run's own line
    # The summary (recomputed from the bag) and /diagnostics: the plant's WARN.
    assert f'warning: kinematic_plant: cmd_vel: {expected}' in text, text
    bag = read_bag(run.bag())
    assert f'kinematic_plant: cmd_vel: {expected}' in warned(bag)
    if not realtime:
        # The intruder's stamp-0 commands (v = 5 m/s) never reached the plant.
        sc = load_scenario('straight_test1', duration=duration)
        pure = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt,
                                duration=sc.duration)
        by_stamp = {stamp_ns(m.header.stamp): m for _, m in bag['/odom']}
        x = np.array([by_stamp[k].pose.pose.position.x for k in sorted(by_stamp)])
        y = np.array([by_stamp[k].pose.pose.position.y for k in sorted(by_stamp)])
        assert np.max(np.hypot(x - pure.x, y - pure.y)) < 1e-9
