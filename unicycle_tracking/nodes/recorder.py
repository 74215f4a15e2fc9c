"""The recorder node: raw subscriptions to the stack's topics, written to a rosbag2 MCAP bag."""

from __future__ import annotations

from collections.abc import Callable, Sequence
import importlib
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
import rclpy
import rclpy.logging
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from ..bag import (
    BagWriter,
    InvalidQosError,
    UnknownMessageTypeError,
    qos_profile,
)
from ..bag.schemas import schema_for
from ..core.errors import ConfigError, CoreError
from ..core.params.config import ALL_TOPICS, RECORDER_TOPICS, RecorderConfig
from ..ros.diagnostics import key_values, make_array, make_status
from ..ros.runner import TickingNode, run_node

__all__ = ['ALL_TOPICS', 'DEFAULT_TOPICS', 'Recorder', 'RecorderError', 'main']

# The stack's topics, recorded by default (relative names resolve in the node's namespace).
DEFAULT_TOPICS = RECORDER_TOPICS
# ``topics: ['all']`` records every (non-hidden) topic, re-checking the graph periodically.
# Subscription queue depth. The reader's queue is all that holds messages while the
# recorder's executor is busy (a flush, a stall of this process, or a publisher sharing its
# thread in a test): a keep-last queue that fills drops its oldest message. 5000 (seconds of
# backlog at the stack's rates) is the most Fast DDS keeps without a resource-limits
# profile: its default max_samples is 5000, and a deeper keep-last queue still stops there.
QOS_DEPTH = 5000
# Seconds between graph checks while listed topics still lack a publisher.
DISCOVERY_PERIOD = 0.1
# Seconds between graph checks when recording every topic.
ALL_DISCOVERY_PERIOD = 0.5
# Seconds between the recorder's own status messages on `~/status` (diagnostic_msgs/
# DiagnosticArray; also sent as soon as a topic has its first message, checked with the flush
# ticker): what it has recorded, so that `run` knows it hears a topic before the trajectory
# starts. Not /diagnostics, which it records: it would record itself.
STATUS_PERIOD = 1.0


class RecorderError(CoreError):
    """A recorder parameter is missing or invalid."""


def offered_profile(qos: QoSProfile) -> dict[str, Any]:
    """Return a publisher's discovered QoS as a rosbag2 (metadata version 9) profile."""
    return qos_profile(
        history=qos.history.name.lower(), depth=qos.depth,
        reliability=qos.reliability.name.lower(), durability=qos.durability.name.lower(),
        deadline_ns=qos.deadline.nanoseconds, lifespan_ns=qos.lifespan.nanoseconds,
        liveliness=qos.liveliness.name.lower(),
        liveliness_lease_duration_ns=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def subscription_qos(publishers: Sequence[TopicEndpointInfo]) -> QoSProfile:
    """Return a QoS compatible with every publisher, as rosbag2 adapts it, depth QOS_DEPTH.

    Reliable unless some publisher is best effort; transient local only if all are (so latched
    messages are received); volatile otherwise.
    """
    profiles = [p.qos_profile for p in publishers]
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = bool(profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=QOS_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def message_class(msgtype: str) -> Any:
    """Import the Python class of ``pkg/msg/Type`` (needed for its type support)."""
    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


class Recorder(TickingNode):
    """Record topics to a ROS 2 Jazzy bag (MCAP storage), without deserialising anything.

    Each topic is subscribed with ``raw=True`` once the graph shows a publisher (and so its
    type and offered QoS); until then a ticker (steady clock) re-checks the graph. Messages are
    stamped with the node clock at receipt (sim time when ``use_sim_time`` is true), which
    rosbag2 also uses as the log time. :meth:`close` (also run by :meth:`destroy_node`)
    finishes the bag; until then it is flushed every ``flush_interval`` seconds, so a killed
    recorder's bag can be repaired with little loss.

    The recorder reports what it has recorded on ``~/status`` (see :data:`STATUS_PERIOD`).

    Parameters (read-only): ``topics`` (string array, default :data:`DEFAULT_TOPICS`;
    ``['all']`` records every topic), ``extra_topics`` (string array, recorded besides
    ``topics``: a base's ground truth, ``/tf``, ``/imu``), ``bag_path`` (string, required: a new
    or empty directory), ``flush_interval`` (double, seconds).
    """

    def __init__(self, node_name: str = 'recorder', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._subscriptions_by_topic: dict[str, Subscription] = {}
        self._skipped: set[str] = set()
        self._bag: BagWriter | None = None
        self._closed = False
        try:
            self._start()
        except BaseException:
            self._closed = True
            if self._bag is not None:
                self._bag.close()
            super().destroy_node()
            raise

    def _start(self) -> None:
        self.config = self._declare_and_read()
        self._bag_path = self.config.bag_path
        self._flush_interval = self.config.flush_interval
        self._record_all = self.config.record_all
        self._wanted = set() if self._record_all else {
            self._resolve(t) for t in self.config.recorded}
        self._bag = BagWriter(self._bag_path, flush_interval=self._flush_interval)
        self._status_pub = self.create_publisher(
            DiagnosticArray, '~/status',
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self._heard: set[str] = set()  # topics with a message, as last reported
        self._flush_ticker = self.add_ticker(
            max(0.02, min(self._flush_interval, 1.0) / 2), self._on_flush_tick)
        self._status_ticker = self.add_ticker(STATUS_PERIOD, self.publish_status)
        self._discovery_ticker = self.add_ticker(
            ALL_DISCOVERY_PERIOD if self._record_all else DISCOVERY_PERIOD, self._discover)
        what = 'every topic' if self._record_all else ', '.join(sorted(self._wanted))
        self.get_logger().info(f'recording {what} to {self._bag.path}')
        self._discover()

    # --- parameters ---

    def _declare_and_read(self) -> RecorderConfig:
        self.declare_parameter('topics', list(RecorderConfig.topics), ParameterDescriptor(
            description="Topics to record; ['all'] records every topic (graph re-checked).",
            read_only=True))
        # An empty default, so that the parameter can be listed and got (ros2 param dump);
        # rclpy types an empty list as a byte array, hence the dynamic typing.
        self.declare_parameter('extra_topics', [], ParameterDescriptor(
            description='Topics recorded besides topics (a base ground truth, /tf, /imu).',
            read_only=True, dynamic_typing=True))
        self.declare_parameter('bag_path', '', ParameterDescriptor(
            description='Bag directory to create (required; must not exist or be empty).',
            read_only=True))
        self.declare_parameter(
            'flush_interval', RecorderConfig.flush_interval, ParameterDescriptor(
                description='Seconds between flushes to disk: the most a killed recorder loses.',
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=60.0)],
                read_only=True))
        try:
            return RecorderConfig(
                topics=self.get_parameter('topics').value,
                extra_topics=tuple(self.get_parameter('extra_topics').value or ()),
                bag_path=self.get_parameter('bag_path').value,
                flush_interval=self.get_parameter('flush_interval').value)
        except ConfigError as exc:
            raise RecorderError(str(exc)) from None

    def _resolve(self, topic: str) -> str:
        try:
            return self.resolve_topic_name(topic)
        except Exception as exc:  # rclpy raises several types for invalid names
            raise RecorderError(f'parameter topics: invalid topic name {topic!r}: {exc}') from None

    # --- state ---

    @property
    def bag(self) -> BagWriter:
        """The bag being written."""
        assert self._bag is not None
        return self._bag

    @property
    def counts(self) -> dict[str, int]:
        """Messages recorded so far, per subscribed topic (still valid after close)."""
        return self._bag.counts if self._bag is not None else {}

    @property
    def subscribed_topics(self) -> list[str]:
        """Topics subscribed so far."""
        return sorted(self._subscriptions_by_topic)

    @property
    def pending_topics(self) -> list[str]:
        """Listed topics not subscribed yet (no publisher seen); empty when recording all."""
        return sorted(self._wanted - set(self._subscriptions_by_topic))

    # --- discovery ---

    def _discover(self) -> None:
        if self._closed:
            return
        for name, types in self.get_topic_names_and_types():
            if name in self._subscriptions_by_topic or name in self._skipped or not types:
                continue
            if self._record_all:
                if topic_or_service_is_hidden(name):
                    continue
            elif name not in self._wanted:
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if publishers:
                self._subscribe(name, types, publishers)
        if not self._record_all and not self.pending_topics:
            self.remove_ticker(self._discovery_ticker)

    def _subscribe(self, name: str, types: Sequence[str],
                   publishers: Sequence[TopicEndpointInfo]) -> None:
        msgtype = types[0]
        if len(types) > 1:
            self.get_logger().warning(
                f'{name} has several types {list(types)}; recording it as {msgtype}')
        try:
            schema_for(msgtype)
            cls = message_class(msgtype)
        except (UnknownMessageTypeError, ImportError, AttributeError, ValueError) as exc:
            self._skipped.add(name)
            self.get_logger().error(f'not recording {name} ({msgtype}): {exc}')
            return
        try:
            offered: list[dict[str, Any]] = [offered_profile(p.qos_profile) for p in publishers]
        except InvalidQosError as exc:
            self.get_logger().warning(f'{name}: offered QoS not recorded: {exc}')
            offered = []
        type_hash = str(publishers[0].topic_type_hash)
        self.bag.add_topic(name, msgtype, offered_qos_profiles=offered,
                           type_description_hash=type_hash if type_hash.startswith('RIHS01_')
                           else None)
        qos = subscription_qos(publishers)
        self._subscriptions_by_topic[name] = self.create_subscription(
            cls, name, self._writer_for(name), qos, raw=True)
        self.get_logger().debug(
            f'recording {name} ({msgtype}, {qos.reliability.name.lower()})')

    def _writer_for(self, name: str) -> Callable[[bytes], None]:
        write = self.bag.write
        clock = self.get_clock()

        def record(data: bytes) -> None:
            write(name, clock.now().nanoseconds, data)

        return record

    # --- status ---

    def _on_flush_tick(self) -> None:
        self.bag.maybe_flush()
        if len(self._heard) < len(self._subscriptions_by_topic) and any(
                n > 0 and t not in self._heard for t, n in self.bag.counts.items()):
            self.publish_status()

    def publish_status(self) -> None:
        """Publish what has been recorded so far: `count <topic>` = messages, per topic."""
        if self._closed:
            return
        counts = self.bag.counts
        self._heard = {topic for topic, n in counts.items() if n > 0}
        values = key_values({f'count {topic}': str(n) for topic, n in sorted(counts.items())})
        self._status_pub.publish(make_array(
            [make_status(self, 'bag', DiagnosticStatus.OK, f'recording to {self.bag.path}',
                         values)],
            self.get_clock().now().to_msg()))

    # --- closing ---

    def close(self) -> None:
        """Stop recording, finish the bag (summary, metadata.yaml), log a summary; idempotent."""
        if self._closed:
            return
        self._closed = True
        for subscription in self._subscriptions_by_topic.values():
            self.destroy_subscription(subscription)
        for ticker in list(self.tickers):
            self.remove_ticker(ticker)
        if self._bag is None:
            return
        self._bag.close()
        counts = self._bag.counts
        detail = ', '.join(f'{topic} {count}' for topic, count in sorted(counts.items()))
        missing = self.pending_topics
        # After SIGINT/SIGTERM the context is gone and the node's logger could not reach
        # /rosout any more; a logger that is not the node's still prints.
        logger = self.get_logger() if self.context.ok() else rclpy.logging.get_logger(
            f'{self.get_logger().name}.bag')
        logger.info(
            f'recorded {sum(counts.values())} messages on {len(counts)} topics to '
            f'{self._bag.path}' + (f' ({detail})' if detail else '')
            + (f'; never published: {", ".join(missing)}' if missing else ''))

    def quiet(self) -> bool:
        """Return whether no subscribed topic has a publisher any more."""
        return all(sub.get_publisher_count() == 0
                   for sub in self._subscriptions_by_topic.values())

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        self.close()
        super().destroy_node()


# Seconds the recorder keeps recording at most after its `run` died: the other nodes got
# SIGTERM at the same moment, and the controller sends its zero command on the way out. It
# stops sooner once no recorded topic has a publisher left (see Recorder.quiet).
PARENT_GRACE = 3.0


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT or SIGTERM, then finish the bag; return the exit status.

    If `unicycle-tracking run` dies, the recorder goes on recording (the controller's zero
    command) until its publishers are gone, PARENT_GRACE seconds at most, then finishes.
    """
    return run_node(Recorder, args, linger=PARENT_GRACE)


if __name__ == '__main__':
    sys.exit(main())
