"""The watcher's node: its own context, the subscriptions it follows, and the graph's readiness.

A small rclpy node of the run itself, on its own context and EventsExecutor, in the robot's
namespace. It keeps what the other concerns read: the last /clock stamp and when sim time
advanced, the latest /diagnostics status of each node, and the reference's own time.
"""

from __future__ import annotations

from array import array
import contextlib
import os
import time
from typing import Callable, Iterator, Mapping

import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ...core.naming import strip_namespace
from ...ros.cdr import CdrError, OdometryCodec, decode_clock
from ..plan import RunError, RunPlan

__all__ = ['READY_TIMEOUT', 'TRAJECTORY_STATUS', 'WatcherNode']

READY_TIMEOUT = 60.0
# The reference generator's status of each received trajectory ('<node>: trajectory').
TRAJECTORY_STATUS = ': trajectory'


@contextlib.contextmanager
def _environment(values: Mapping[str, str], unset: tuple[str, ...] = ()) -> Iterator[None]:
    """Set `values` in os.environ and remove `unset` for the duration, then restore it exactly.

    rcl reads the discovery settings (ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS) from
    the environment when a context is initialised, and rclpy offers no argument for them.
    """
    saved = {key: os.environ.get(key) for key in (*values, *unset)}
    os.environ.update(values)
    for key in unset:
        os.environ.pop(key, None)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


class WatcherNode:
    """The run's node: subscriptions to /clock, /diagnostics and (realtime) the reference."""

    def __init__(self, plan: RunPlan) -> None:
        from rosgraph_msgs.msg import Clock

        self.plan = plan
        self.context = Context()
        with _environment(plan.env, plan.unset):
            rclpy.init(context=self.context, domain_id=int(plan.env['ROS_DOMAIN_ID']))
        # In the robot's namespace: its relative names are the stack's (/clock and /diagnostics
        # are the domain's, shared by every robot on it).
        self.namespace = plan.namespace
        self.node = Node('unicycle_tracking_run', namespace=plan.namespace, context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time = 0.0
        self.clock_ns: int | None = None  # the last /clock stamp (lockstep)
        self.advanced_at: float | None = None  # steady time sim time last advanced
        # The latest /diagnostics status of each node (by status name), with its steady time.
        self.statuses: dict[str, tuple[float, object]] = {}
        # Realtime: the reference's own time, from its first sample (it starts when the
        # controller is active).
        self.reference_start: int | None = None
        self.reference_time = 0.0
        self.reference_seen = 0.0
        if plan.realtime:
            from nav_msgs.msg import Odometry

            self.node.create_subscription(Odometry, 'reference', self._on_reference,
                                          QoSProfile(depth=10), raw=True)
        self.node.create_subscription(
            Clock, '/clock', self._on_clock,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE), raw=True)
        # Lockstep: each new /clock stamp and the steady time it arrived, for steps/s.
        self.step_stamps = array('q')
        self.step_times = array('d')
        from diagnostic_msgs.msg import DiagnosticArray

        self.node.create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diagnostics,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        # Created now, so that they are matched with the controller's services long before
        # they are used (a response to a reader not yet matched is dropped).
        from lifecycle_msgs.srv import ChangeState, GetState

        self.change_state = self.node.create_client(ChangeState,
                                                    'tracking_controller/change_state')
        self.get_state = self.node.create_client(GetState, 'tracking_controller/get_state')
        # With --plant none no plant of ours reports a second cmd_vel publisher: the run does.
        self.own_plant = any(n.name == 'kinematic_plant' for n in plan.nodes)
        self.diag_pub = None if self.own_plant else self.node.create_publisher(
            DiagnosticArray, '/diagnostics',
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        # A bring-up: the generator's trajectory statuses not printed yet (goal accepted, ...).
        self.trajectory_news: list[str] = []
        self.cmd_publishers: list[str] = []
        self.cmd_mismatch: list[tuple[str, str]] = []
        self.cmd_checked = 0.0

    def _on_clock(self, data: bytes) -> None:
        try:
            stamp = decode_clock(data)
        except CdrError:
            return
        if self.clock_ns is None or stamp > self.clock_ns:
            self.advanced_at = time.monotonic()
            self.step_stamps.append(stamp)
            self.step_times.append(self.advanced_at)
        self.clock_ns = stamp
        self.sim_time = stamp * 1e-9

    def _on_diagnostics(self, msg: object) -> None:
        now = time.monotonic()
        for status in msg.status:  # type: ignore[attr-defined]
            # This robot's statuses only, by their name in the root namespace.
            name = strip_namespace(status.name, self.namespace)
            if name is None:
                continue
            self.statuses[name] = (now, status)
            if self.plan.bringup and name.endswith(TRAJECTORY_STATUS) \
                    and status.hardware_id == 'unicycle_tracking':
                self.trajectory_news.append(status.message)

    def _on_reference(self, data: bytes) -> None:
        try:
            stamp = OdometryCodec.decode(data)[0]
        except CdrError:
            return
        if self.reference_start is None:
            self.reference_start = stamp
        self.reference_time = (stamp - self.reference_start) * 1e-9
        self.reference_seen = time.monotonic()

    def spin(self, seconds: float) -> None:
        """Process events for up to `seconds`."""
        deadline = time.monotonic() + seconds
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def wait_ready(self, names: list[str], check: Callable[[], None]) -> None:
        """Wait until every named node is in the graph and the recorder has subscribed."""
        deadline = time.monotonic() + READY_TIMEOUT
        while True:
            check()
            present = {name for name, namespace in self.node.get_node_names_and_namespaces()
                       if namespace == self.namespace}
            missing = [n for n in names if n not in present]
            if not missing and self._recorder_ready(names):
                return
            if time.monotonic() > deadline:
                raise RunError(f'nodes not up after {READY_TIMEOUT:g} s: {", ".join(missing)}')
            self.spin(0.05)

    def _recorder_ready(self, names: list[str]) -> bool:
        """Whether the recorder subscribes to every topic our running nodes publish."""
        if 'recorder' not in names:
            return True
        ours = {'reference_generator', 'tracking_controller'}
        for topic, _ in self.node.get_topic_names_and_types():
            if topic in ('/rosout', '/parameter_events') or topic.endswith('transition_event'):
                continue
            publishers = {i.node_name for i in self.node.get_publishers_info_by_topic(topic)
                          if i.node_namespace == self.namespace}
            if publishers & ours:
                subs = {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)
                        if i.node_namespace == self.namespace}
                if 'recorder' not in subs:
                    return False
        return True

    def _controller_status(self) -> tuple[float, dict[str, str], str] | None:
        """Return the controller's latest bound-monitor status: (age s, values, message)."""
        for name, (seen, status) in self.statuses.items():
            if name.startswith('tracking_controller'):
                values = {kv.key: kv.value for kv in status.values}  # type: ignore[attr-defined]
                return time.monotonic() - seen, values, status.message  # type: ignore
        return None

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
