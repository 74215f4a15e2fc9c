"""Helpers of the launch-free ROS tests that the runner does not have: scenario args, sinks.

The context, the node stack and the spinning loop are the package's own
(`unicycle_tracking.ros.runner`: private_context, NodeStack, spin_until), shared with the
nodes and the benchmarks; import them from there.
"""

from __future__ import annotations

from typing import Any

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.node import Node  # noqa: E402

from unicycle_tracking.core.params.scenario import resolve_scenario_path  # noqa: E402

__all__ = ['collect', 'scenario_args']


def scenario_args(name: str, *overrides: str) -> list[str]:
    """Return cli_args that load a shipped scenario and apply `-p name:=value` overrides."""
    args = ['--ros-args', '--params-file', str(resolve_scenario_path(name))]
    for item in overrides:
        args += ['-p', item]
    return args


def collect(node: Node, msg_type: Any, topic: str, sink: list[Any], depth: int = 1000,
            qos: Any = None) -> Any:
    """Subscribe node to topic, appending every message to sink.

    With `qos` None: reliable, keep-last `depth`, volatile. Pass ros.qos.LOCKSTEP_QOS to see
    every lockstep step from step 0 whenever the subscription matches (transient local).
    """
    return node.create_subscription(msg_type, topic, sink.append, depth if qos is None else qos)
