"""Which node `run`'s lockstep watchdog names, from what it has seen (unit test, no DDS).

GraphWatcher.stall_reason reads the watcher's last /clock stamp and the controller's last
/diagnostics (the stamps it has reached). Each case is one way a step can stall; the node
named is the one whose message is missing, decided by hand from the lockstep protocol
(the plant publishes /clock and odom, the generator answers /clock with the reference, the
controller answers with the command stamped like the odometry).
"""

from __future__ import annotations

import time
from types import SimpleNamespace
from typing import Any

import pytest

pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue  # noqa: E402

from unicycle_tracking.run.watcher import GraphWatcher  # noqa: E402

pytestmark = pytest.mark.ros

STEP = 10_000_000  # 0.01 s


def watcher(clock_ns: int | None, **stamps: int) -> Any:
    """Return a stand-in with what stall_reason reads: /clock seen, controller's status."""
    values = {'active': 'True', 'odom_stamp': '-1', 'reference_stamp': '-1',
              'command_stamp': '-1'}
    values.update({k: str(v) for k, v in stamps.items()})
    status = DiagnosticStatus(name='tracking_controller: bound monitor', message='OK',
                              values=[KeyValue(key=k, value=v) for k, v in values.items()])
    fake = SimpleNamespace(clock_ns=clock_ns, advanced_at=time.monotonic() - 3.0,
                           statuses={'tracking_controller: bound monitor':
                                     (time.monotonic(), status)})
    fake._controller_status = lambda: GraphWatcher._controller_status(fake)  # type: ignore
    return fake


def reason(fake: Any) -> str:
    return GraphWatcher.stall_reason(fake)


def test_no_clock_ever_seen_names_the_plant() -> None:
    # The plant logged 'lockstep: starting' and stopped before its first /clock: the
    # controller has nothing, which must not be read as 'the generator did not answer'.
    assert 'kinematic_plant did not step on: it published no /clock' in reason(watcher(None))


def test_an_answered_step_names_the_plant() -> None:
    text = reason(watcher(5 * STEP, odom_stamp=5 * STEP, reference_stamp=5 * STEP,
                          command_stamp=5 * STEP))
    assert 'kinematic_plant did not step on: the controller answered' in text
    assert 'lockstep stalled at t = 0.050 s' in text


def test_a_missing_reference_names_the_generator() -> None:
    text = reason(watcher(5 * STEP, odom_stamp=5 * STEP, reference_stamp=4 * STEP,
                          command_stamp=4 * STEP))
    assert 'reference_generator did not answer' in text


def test_missing_odometry_names_the_plant_and_a_deactivated_controller_itself() -> None:
    assert 'kinematic_plant did not step on: no odometry' in reason(
        watcher(5 * STEP, odom_stamp=4 * STEP, reference_stamp=5 * STEP,
                command_stamp=4 * STEP))
    assert 'tracking_controller did not answer: it is not active' in reason(
        watcher(5 * STEP, odom_stamp=5 * STEP, reference_stamp=5 * STEP,
                command_stamp=4 * STEP, active='False'))
