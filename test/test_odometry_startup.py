"""Why `run` has no odometry yet: core.run_diagnosis.odometry_problem (unit test, no DDS).

It reads the odometry topic's publishers (their QoS) and the controller's last /diagnostics
(its drop counts by reason); each case is one way a real base's odometry fails to arrive,
found with fake bases: no publisher, a best-effort publisher, stamps behind the clock.
GraphWatcher.odometry_problem gives it the graph's publishers: the last test checks that.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest

from unicycle_tracking.core.run_diagnosis import OdomPublisher, odometry_problem

RELIABLE, BEST_EFFORT = False, True


def problem(publishers: list[bool], **values: str) -> str:
    """Return the diagnosis for /odom published by base0, base1, ... (best effort or not)."""
    return odometry_problem('/odom', [OdomPublisher(f'/base{i}', best_effort)
                                      for i, best_effort in enumerate(publishers)], values)


def test_no_publisher() -> None:
    assert problem([]) == 'no node publishes /odom (the topic name or remap, or the domain?)'


def test_a_best_effort_publisher_needs_the_relay() -> None:
    assert problem([BEST_EFFORT]) == (
        '/odom is published best effort (/base0); the controller subscribes reliable and '
        'never hears it: relay it with tools/odom_relay.py (README, "On a real robot")')
    # One reliable publisher beside it (the relay itself): not the problem.
    assert problem([BEST_EFFORT, RELIABLE]) == ''


def test_odometry_the_controller_drops_is_named_with_the_reason() -> None:
    assert problem([RELIABLE], **{'dropped_odom:stale': '120', 'dropped_odom:quaternion': '0',
                                  'dropped_reference:stale': '3'}) == (
        "the controller receives /odom but drops it: 120 stamped more than odom_timeout "
        "behind the controller's clock: check the clocks (chrony) or odom_timeout")
    assert problem([RELIABLE], **{'dropped_odom:duplicate': '40',
                                  'dropped_odom:quaternion': '2'}) == (
        'the controller receives /odom but drops it: 40 the stamp does not advance (unset or '
        'frozen stamps?); 2 an orientation that is not a unit quaternion')


def test_nothing_known_yet() -> None:
    assert problem([RELIABLE]) == ''
    assert odometry_problem('/odom', [OdomPublisher('/base0', RELIABLE)], None) == ''


@pytest.mark.ros
def test_the_watcher_gives_the_graphs_publishers_and_the_controllers_counts() -> None:
    pytest.importorskip('rclpy')
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    from rclpy.qos import ReliabilityPolicy

    from unicycle_tracking.run.watch import GraphWatcher

    infos = [SimpleNamespace(node_namespace='/', node_name='base0',
                             qos_profile=SimpleNamespace(reliability=ReliabilityPolicy.RELIABLE)),
             SimpleNamespace(node_namespace='/robot', node_name='base1',
                             qos_profile=SimpleNamespace(
                                 reliability=ReliabilityPolicy.BEST_EFFORT))]
    status = DiagnosticStatus(name='tracking_controller: bound monitor', message='OK',
                              values=[KeyValue(key='dropped_odom:future', value='7')])
    fake: Any = SimpleNamespace(
        plan=SimpleNamespace(odom_topic='/odom'),
        node=SimpleNamespace(get_publishers_info_by_topic=lambda _: infos),
        statuses={'tracking_controller: bound monitor': (0.0, status)})
    fake._controller_status = lambda: GraphWatcher._controller_status(fake)
    assert GraphWatcher.odometry_problem(fake) == (
        "the controller receives /odom but drops it: 7 stamped more than odom_timeout ahead "
        "of the controller's clock: check the clocks (chrony)")
    infos.pop(0)
    assert GraphWatcher.odometry_problem(fake).startswith(
        '/odom is published best effort (/robot/base1)')
