"""`unicycle-tracking send FILE`: publish a trajectory file to a running reference generator.

The file (core.trajectory_files) becomes a trajectory_msgs/MultiDOFJointTrajectory on
`reference_trajectory` (pose, twist and, from a YAML profile, accelerations per point), or
with as_path a nav_msgs/Path on `reference_trajectory/path` (stamped poses; untimed=True
leaves the stamps zero, so the generator times it by trajectory.v_max and accel_max). Its
stamp is zero ("now", when the generator receives it) or now + delay. `send` waits for the
generator to subscribe, publishes, and waits for its answer on the latched
`reference_trajectory/status`: the `received` count goes up, with "accepted ..." or
"refused ...: reason". ROS_DOMAIN_ID must be the stack's (`run` prints it).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
import time
from typing import Any

from ..core.trajectory_files import Samples
from . import ToolError

__all__ = ['SendResult', 'send_samples']


@dataclass(frozen=True)
class SendResult:
    """The generator's answer: accepted or not, and its message."""

    accepted: bool
    message: str


def _received(status: Any) -> int:
    for kv in status.values:
        if kv.key == 'received' and kv.value.isdigit():
            return int(kv.value)
    return -1


def send_samples(samples: Samples, *, frame_id: str = 'odom', as_path: bool = False,
                 untimed: bool = False, delay: float | None = None, at: float | None = None,
                 empty: bool = False, namespace: str = '', timeout: float = 20.0
                 ) -> SendResult:
    """Publish samples (or, with empty, an empty trajectory) and return the generator's answer.

    The trajectory starts on receipt (stamp zero), `delay` s after now, or at `at` (s, on
    the stack's clock).

    Raises ToolError when no generator subscribes or answers within timeout (s).
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from nav_msgs.msg import Path
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from ..ros.qos import CONTROL_QOS, LATCHED_QOS

    prefix = namespace.rstrip('/') + '/' if namespace else ''
    topic = f'{prefix}reference_trajectory' + ('/path' if as_path else '')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get('ROS_DOMAIN_ID', '0')))
    try:
        node = rclpy.create_node('unicycle_tracking_send', context=ctx)
        executor = EventsExecutor(context=ctx)
        executor.add_node(node)
        statuses: list[Any] = []
        node.create_subscription(DiagnosticStatus, f'{prefix}reference_trajectory/status',
                                 statuses.append, LATCHED_QOS)
        publisher = node.create_publisher(Path if as_path else MultiDOFJointTrajectory, topic,
                                          CONTROL_QOS)
        deadline = time.monotonic() + timeout

        def spin_until(done: Any, what: str) -> None:
            while not done():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise ToolError(f'{what} within {timeout:g} s (is the stack running, with '
                                    f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}?)')
                executor.spin_once(timeout_sec=min(left, 0.05))

        spin_until(lambda: publisher.get_subscription_count() > 0 and bool(statuses),
                   f'no reference generator subscribed to {publisher.topic_name}')
        before = _received(statuses[-1])
        now_ns = node.get_clock().now().nanoseconds
        start_ns = round(at * 1e9) if at is not None else now_ns + round((delay or 0.0) * 1e9)
        publisher.publish(_message(samples, frame_id, start_ns,
                                   now=delay is None and at is None, as_path=as_path,
                                   untimed=untimed, empty=empty))
        # Delivered once every matched reader acknowledged it (a reader may match this
        # writer later than the writer matched it); then the answer comes back.
        from rclpy.duration import Duration

        left = max(0.0, deadline - time.monotonic())
        if not publisher.wait_for_all_acked(Duration(seconds=left)):
            raise ToolError(f'the reference generator did not receive the trajectory within '
                            f'{timeout:g} s')
        spin_until(lambda: _received(statuses[-1]) > before,
                   'the reference generator did not answer')
        answer = statuses[-1]
        node.destroy_node()
        executor.shutdown()
        return SendResult(answer.message.startswith('accepted'), answer.message)
    finally:
        rclpy.try_shutdown(context=ctx)


def _message(samples: Samples, frame_id: str, start_ns: int, *, now: bool, as_path: bool,
             untimed: bool, empty: bool) -> Any:
    """Return the message; its stamp is zero (now) when `now`, else start_ns.

    A stamped Path carries absolute stamps, so it always starts at start_ns.
    """
    from ..ros.trajectory_msgs import multidof_message, path_message

    stamp_ns = 0 if now else start_ns
    if as_path:
        poses = [] if empty else [
            (0 if untimed else start_ns + round(t * 1e9), x, y, th)
            for t, x, y, th in zip(samples.t, samples.x, samples.y, samples.theta)]
        return path_message(frame_id, stamp_ns, poses)
    if empty:
        return multidof_message(frame_id, stamp_ns, [], [], [], [])
    return multidof_message(frame_id, stamp_ns, samples.t, samples.x, samples.y,
                            samples.theta, samples.v, samples.omega, samples.dv,
                            samples.domega)
