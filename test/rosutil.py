"""Helpers for the launch-free ROS tests: contexts, the node stack, and steady deadlines."""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import os
from typing import Any, Callable

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.context import Context  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402

from unicycle_tracking.core.scenario import resolve_scenario_path  # noqa: E402
from unicycle_tracking.ros.runner import spin_until  # noqa: E402

__all__ = ['Stack', 'collect', 'ros_context', 'scenario_args', 'spin_until']


def scenario_args(name: str, *overrides: str) -> list[str]:
    """Return cli_args that load a shipped scenario and apply `-p name:=value` overrides."""
    args = ['--ros-args', '--params-file', str(resolve_scenario_path(name))]
    for item in overrides:
        args += ['-p', item]
    return args


@contextlib.contextmanager
def ros_context() -> Iterator[Context]:
    """Yield a private Context on this process's test domain, as rclpy's own tests do."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


class Stack:
    """Nodes on one EventsExecutor in a private context."""

    def __init__(self, ctx: Context, nodes: list[Node]) -> None:
        self.ctx = ctx
        self.nodes = nodes
        self.executor = EventsExecutor(context=ctx)
        for node in nodes:
            self.executor.add_node(node)

    def add(self, node: Node) -> Node:
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, self.nodes, done, timeout=timeout)

    def spin_for(self, seconds: float) -> None:
        spin_until(self.executor, self.nodes, lambda: False, timeout=seconds)

    def close(self) -> None:
        for node in self.nodes:
            node.destroy_node()
        self.executor.shutdown()


def collect(node: Node, msg_type: Any, topic: str, sink: list[Any], depth: int = 1000) -> Any:
    """Subscribe node to topic (reliable, keep-last depth), appending every message to sink."""
    return node.create_subscription(msg_type, topic, sink.append, depth)
