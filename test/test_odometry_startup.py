"""Why `run` has no odometry yet: GraphWatcher.odometry_problem (unit test, no DDS).

It reads the odometry topic's publishers (their QoS) and the controller's last /diagnostics
(its drop counts by reason); each case is one way a real base's odometry fails to arrive,
found with fake bases: no publisher, a best-effort publisher, stamps behind the clock.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest

pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue  # noqa: E402
from rclpy.qos import ReliabilityPolicy  # noqa: E402

from unicycle_tracking.run.watcher import GraphWatcher  # noqa: E402

pytestmark = pytest.mark.ros


def watcher(publishers: list[ReliabilityPolicy], **values: str) -> Any:
    """Return a stand-in with the graph's publishers of /odom and the controller's status."""
    infos = [SimpleNamespace(node_namespace='/', node_name=f'base{i}',
                             qos_profile=SimpleNamespace(reliability=reliability))
             for i, reliability in enumerate(publishers)]
    status = DiagnosticStatus(name='tracking_controller: bound monitor', message='OK',
                              values=[KeyValue(key=k, value=v) for k, v in values.items()])
    fake = SimpleNamespace(plan=SimpleNamespace(odom_topic='/odom'),
                           node=SimpleNamespace(get_publishers_info_by_topic=lambda _: infos),
                           statuses={'tracking_controller: bound monitor': (0.0, status)})
    fake._controller_status = lambda: GraphWatcher._controller_status(fake)  # type: ignore
    return fake


def problem(fake: Any) -> str:
    return GraphWatcher.odometry_problem(fake)


def test_no_publisher() -> None:
    assert problem(watcher([])) == 'no node publishes /odom (the topic name or remap, or ' \
                                   'the domain?)'


def test_a_best_effort_publisher_needs_the_relay() -> None:
    assert problem(watcher([ReliabilityPolicy.BEST_EFFORT])) == (
        '/odom is published best effort (/base0); the controller subscribes reliable and '
        'never hears it: relay it with tools/odom_relay.py (README, "On a real robot")')
    # One reliable publisher beside it (the relay itself): not the problem.
    assert problem(watcher([ReliabilityPolicy.BEST_EFFORT, ReliabilityPolicy.RELIABLE])) == ''


def test_odometry_the_controller_drops_is_named_with_the_reason() -> None:
    fake = watcher([ReliabilityPolicy.RELIABLE], **{'dropped_odom:stale': '120',
                                                     'dropped_odom:quaternion': '0',
                                                     'dropped_reference:stale': '3'})
    assert problem(fake) == ("the controller receives /odom but drops it: 120 stamped more "
                             "than odom_timeout behind this host's clock: check the clocks "
                             '(chrony) or odom_timeout')
    fake = watcher([ReliabilityPolicy.RELIABLE], **{'dropped_odom:duplicate': '40',
                                                     'dropped_odom:quaternion': '2'})
    assert problem(fake) == ('the controller receives /odom but drops it: 40 the stamp does '
                             'not advance (unset or frozen stamps?); 2 an orientation that is '
                             'not a unit quaternion')


def test_nothing_known_yet() -> None:
    assert problem(watcher([ReliabilityPolicy.RELIABLE])) == ''
