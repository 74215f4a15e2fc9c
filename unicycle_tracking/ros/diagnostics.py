"""The stack's diagnostic statuses: one builder, named by the reporting node (core.naming)."""

from __future__ import annotations

from typing import Any, Iterable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from ..core.naming import ROOT, status_name

__all__ = ['HARDWARE_ID', 'make_array', 'make_status']

HARDWARE_ID = 'unicycle_tracking'


def make_status(node: Node, task: str, level: Any, message: str,
                values: Iterable[KeyValue] = ()) -> DiagnosticStatus:
    """Return the status of `node`'s `task`; in a namespace, it also carries the namespace.

    Its name is `<node>: <task>` in the root namespace and `/<ns>/<node>: <task>` in any
    other, so that several robots' statuses on the shared /diagnostics can be told apart.
    """
    namespace = node.get_namespace()
    values = list(values)
    if namespace != ROOT:
        values.append(KeyValue(key='namespace', value=namespace))
    return DiagnosticStatus(level=level, name=status_name(namespace, node.get_name(), task),
                            message=message, hardware_id=HARDWARE_ID, values=values)


def make_array(statuses: Iterable[DiagnosticStatus], stamp: Time) -> DiagnosticArray:
    """Return a DiagnosticArray of `statuses` stamped `stamp` (a builtin_interfaces Time)."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg
