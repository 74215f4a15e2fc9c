"""Fault suite: realtime start-up order. The reference starts only once odometry flows.

In realtime the reference's t = 0 is the controller's activation. If the controller were
activated before the plant ran (or before the robot's odometry reached the controller and
the recorder), the first seconds of the trajectory would have no odometry: the robot would
start late and behind. `run` starts the plant first, waits until the controller and the
recorder have received odometry, and only then activates the controller.
"""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from helpers.streams import first_reference_has_odometry  # noqa: E402
from test_run import read_bag, run_factory, stamp_ns  # noqa: E402,F401  (a fixture)

pytestmark = pytest.mark.ros

PLANT_RATE = 100.0  # the kinematic plant's default odometry rate (Hz)


def test_realtime_reference_starts_with_odometry(
        run_factory: object,  # noqa: F811 (the fixture imported above)
        tmp_path: Path) -> None:
    run = run_factory('straight_test1', '--realtime', '--duration', '3')  # type: ignore
    assert run.proc.wait(timeout=120) == 0, run.output()
    bag = read_bag(run.bag())
    period_ns = round(1e9 / PLANT_RATE)
    odom = [stamp_ns(m.header.stamp) for _, m in bag['/odom']]
    refs = [stamp_ns(m.header.stamp) for _, m in bag['/reference']]
    first_reference_has_odometry(odom, refs, period_ns)
    # The controller commands from the start of the reference, not seconds later.
    cmds = [stamp_ns(m.header.stamp) for _, m in bag['/cmd_vel']]
    assert min(cmds) - min(refs) < 1_000_000_000, (min(cmds) - min(refs)) * 1e-9
