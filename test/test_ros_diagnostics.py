"""The diagnostics builders (ros/diagnostics.py): statuses, arrays, key/value lists."""

from __future__ import annotations

from typing import Any

import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue  # noqa: E402

from unicycle_tracking.ros.diagnostics import (  # noqa: E402
    HARDWARE_ID, key_values, make_array, make_status)


class FakeNode:
    def __init__(self, namespace: str) -> None:
        self.namespace = namespace

    def get_namespace(self) -> str:
        return self.namespace

    def get_name(self) -> str:
        return 'kinematic_plant'


def node(namespace: str) -> Any:
    return FakeNode(namespace)


def test_key_values_keep_the_mapping_s_order() -> None:
    assert key_values({'b': '1', 'a': '2'}) == [KeyValue(key='b', value='1'),
                                                KeyValue(key='a', value='2')]
    assert key_values({}) == []


def test_a_status_is_named_by_its_node_and_carries_a_namespace() -> None:
    status = make_status(node('/'), 'cmd_vel', DiagnosticStatus.WARN, 'two publishers',
                         key_values({'rejected': '0'}))
    assert status.name == 'kinematic_plant: cmd_vel' and status.hardware_id == HARDWARE_ID
    assert status.level == DiagnosticStatus.WARN and status.message == 'two publishers'
    assert status.values == [KeyValue(key='rejected', value='0')]
    status = make_status(node('/r1'), 'cmd_vel', DiagnosticStatus.OK, 'ok')
    assert status.name == '/r1/kinematic_plant: cmd_vel'
    assert status.values == [KeyValue(key='namespace', value='/r1')]


def test_an_array_holds_its_statuses_with_the_stamp() -> None:
    statuses = [make_status(node('/'), task, DiagnosticStatus.OK, '') for task in 'ab']
    msg = make_array(iter(statuses), Time(sec=3, nanosec=5))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 5)
    assert [s.name for s in msg.status] == ['kinematic_plant: a', 'kinematic_plant: b']
