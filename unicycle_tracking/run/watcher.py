"""The run's own node: waits for the graph, activates the controller, follows progress.

Named `watcher` to keep it apart from core.monitor (the bound monitor of the control law).
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from typing import IO, Callable, Iterator, Mapping

import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from .plan import RunError, RunPlan

__all__ = ['GraphWatcher']

READY_TIMEOUT = 60.0


@contextlib.contextmanager
def _environment(values: Mapping[str, str]) -> Iterator[None]:
    """Set `values` in os.environ for the duration, then restore it exactly.

    rcl reads the discovery settings (ROS_AUTOMATIC_DISCOVERY_RANGE, ...) from the
    environment when a context is initialised, and rclpy offers no argument for them.
    """
    saved = {key: os.environ.get(key) for key in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


class GraphWatcher:
    """A small rclpy node of the run itself, on its own context and EventsExecutor."""

    def __init__(self, plan: RunPlan) -> None:
        from rosgraph_msgs.msg import Clock

        self.plan = plan
        self.context = Context()
        with _environment(plan.env):
            rclpy.init(context=self.context, domain_id=int(plan.env['ROS_DOMAIN_ID']))
        self.node = Node('unicycle_tracking_run', context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time = 0.0
        # Realtime: the reference's own time, from its first sample (it starts when the
        # controller is active).
        self.reference_start: int | None = None
        self.reference_time = 0.0
        self.reference_seen = 0.0
        if plan.realtime:
            from nav_msgs.msg import Odometry

            self.node.create_subscription(Odometry, '/reference', self._on_reference,
                                          QoSProfile(depth=10), raw=True)
        self.node.create_subscription(
            Clock, '/clock', self._on_clock,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))

    def _on_clock(self, msg: object) -> None:
        clock = msg.clock  # type: ignore[attr-defined]
        self.sim_time = clock.sec + clock.nanosec * 1e-9

    def _on_reference(self, data: bytes) -> None:
        from ..ros.cdr import CdrError, OdometryCodec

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
            present = set(self.node.get_node_names())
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
            publishers = {i.node_name for i in self.node.get_publishers_info_by_topic(topic)}
            if publishers & ours:
                subs = {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}
                if 'recorder' not in subs:
                    return False
        return True

    def activate_controller(self, check: Callable[[], None]) -> None:
        """Configure and activate /tracking_controller through its lifecycle service."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        client = self.node.create_client(ChangeState, '/tracking_controller/change_state')
        deadline = time.monotonic() + READY_TIMEOUT
        while not client.service_is_ready():
            check()
            if time.monotonic() > deadline:
                raise RunError('tracking_controller: lifecycle service not available')
            self.spin(0.05)
        for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
            future = client.call_async(ChangeState.Request(transition=Transition(id=transition)))
            while not future.done():
                check()
                self.spin(0.05)
            if not future.result().success:
                raise RunError(f'tracking_controller refused lifecycle transition {transition}')
        self.node.destroy_client(client)

    def follow(self, check: Callable[[], None], out: IO[str]) -> None:
        """Show progress until the run's duration has passed.

        Lockstep: sim time from /clock. Realtime: the reference's time since its first sample;
        if no reference comes, wall time after a grace of READY_TIMEOUT.
        """
        duration = self.plan.duration
        start = time.monotonic()
        bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            bar = tqdm(total=duration, unit='s', unit_scale=False,
                       desc='reference time' if self.plan.realtime else 'sim time',
                       bar_format='{desc}: {n:.2f}/{total:.2f} s |{bar}| {postfix}')
        marks = [0.25, 0.5, 0.75]
        last = 0.0
        while True:
            check()
            self.spin(0.1)
            wall = time.monotonic() - start
            if not self.plan.realtime:
                t = self.sim_time
            elif self.reference_start is not None or wall > READY_TIMEOUT:
                t = self.reference_time if self.reference_start is not None else wall
            else:
                t = 0.0
            if bar is not None:
                bar.update(max(0.0, min(t, duration) - last))
                bar.set_postfix_str(f'real-time factor {t / wall:.1f}' if wall > 0 else '')
            elif marks and t >= marks[0] * duration:
                print(f'  t = {t:.2f} s of {duration:g} s (real-time factor '
                      f'{t / wall:.1f})', file=out, flush=True)
                marks.pop(0)
            last = max(last, min(t, duration))
            if t >= duration - 1e-9:
                break
            if self.reference_start is not None and time.monotonic() - self.reference_seen > 1.0:
                break  # realtime: the reference has ended (its last sample is just before)
        if bar is not None:
            bar.close()
        # Let the last command and the last messages reach the recorder.
        self.spin(0.3)
        print(f'  done: t = {duration:g} s in {time.monotonic() - start:.2f} s wall',
              file=out, flush=True)

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
