"""`run` warns when the base subscribes cmd_vel with another type (unit test, no DDS).

GraphWatcher.check_cmd_vel reads the graph's publishers and subscriptions of cmd_vel. A base
that takes geometry_msgs/Twist while the controller publishes TwistStamped never connects
(DDS matches by type): found with a fake base that received nothing, and nothing said so.
"""

from __future__ import annotations

import io
from types import SimpleNamespace
from typing import Any

import pytest

pytest.importorskip('rclpy')

from unicycle_tracking.run.watch import GraphWatcher  # noqa: E402

pytestmark = pytest.mark.ros

STAMPED, PLAIN = 'geometry_msgs/msg/TwistStamped', 'geometry_msgs/msg/Twist'


def info(node: str, msgtype: str) -> Any:
    return SimpleNamespace(node_namespace='/', node_name=node, topic_type=msgtype)


def watcher(published: str, subscribers: list[Any]) -> Any:
    graph = SimpleNamespace(
        get_publishers_info_by_topic=lambda _: [info('tracking_controller', published)],
        get_subscriptions_info_by_topic=lambda _: subscribers)
    return SimpleNamespace(plan=SimpleNamespace(cmd_vel_topic='/cmd_vel'), node=graph,
                           namespace='/', cmd_publishers=[], cmd_mismatch=[], diag_pub=None)


def warnings(fake: Any) -> str:
    out = io.StringIO()
    GraphWatcher.check_cmd_vel(fake, out)
    return out.getvalue()


def test_a_base_of_the_other_type_is_named_with_the_flag() -> None:
    fake = watcher(STAMPED, [info('recorder', STAMPED), info('base', PLAIN)])
    assert warnings(fake) == (
        'warning: /cmd_vel: /base subscribes geometry_msgs/msg/Twist, but the controller '
        'publishes geometry_msgs/msg/TwistStamped: they never connect, so that node gets no '
        'command (run with --cmd-vel-type twist)\n')
    assert warnings(fake) == ''  # once, not every second
    fake = watcher(PLAIN, [info('base', STAMPED)])
    assert '(run with --cmd-vel-type twist_stamped)' in warnings(fake)


def test_matching_types_say_nothing() -> None:
    assert warnings(watcher(STAMPED, [info('base', STAMPED), info('recorder', STAMPED)])) == ''
