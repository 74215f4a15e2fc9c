"""What a node's own participant knows of the graph: whether a publisher reaches its readers.

Discovery is per pair of participants and per direction. A writer that has not matched a
reader yet does not send to it; a sample published then reaches that reader only through
the transient-local history once the match comes (for a participant discovered late, at
Fast DDS's next participant announcement: up to 3 s without config/fastdds.xml). So a
node that starts a loop checks first that its publishers have matched every reader the
graph shows, and the reader it exists for.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.publisher import Publisher

__all__ = ['full_name', 'publisher_reaches']


def full_name(namespace: str, name: str) -> str:
    """Return the fully qualified node name (`/ns/name`, or `/name` in the root)."""
    return f"{namespace.rstrip('/')}/{name}"


def publisher_reaches(node: Node, publisher: Publisher, required: str | None = None) -> bool:
    """Whether `publisher` has matched every subscription of its topic that `node` sees.

    With `required` (a fully qualified node name), that node must be among the subscribers.
    Without it, at least one subscriber must be there.
    """
    infos = node.get_subscriptions_info_by_topic(publisher.topic_name)
    if not infos:
        return False
    if required is not None and required not in {
            full_name(i.node_namespace, i.node_name) for i in infos}:
        return False
    return publisher.get_subscription_count() >= len(infos)
