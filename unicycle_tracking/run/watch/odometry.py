"""Realtime start-up: wait until odometry flows, and say why it does not.

The diagnosis itself is core.run_diagnosis.odometry_problem; this gathers what it reads
from the graph (the odometry topic's publishers and their QoS) and the controller's status.
"""

from __future__ import annotations

import re
import time
from typing import IO, Callable

from rclpy.qos import QoSProfile, ReliabilityPolicy

from ...core import run_diagnosis
from ...core.controller.status_keys import ODOM_STAMP, stamp_value
from ...core.run_diagnosis import OdomPublisher
from ..plan import RunError
from .node import READY_TIMEOUT, WatcherNode

__all__ = ['ODOM_WAIT_REPORT', 'OdometryStartup']

# Realtime: after this long (s) without odometry, run says what it waits for and why.
ODOM_WAIT_REPORT = 3.0


class OdometryStartup(WatcherNode):
    """The watcher's wait for odometry and its diagnosis."""

    def odometry_problem(self) -> str:
        """Say why the controller has no odometry yet (core.run_diagnosis.odometry_problem).

        From the graph's publishers of the odometry topic and their QoS, and the drop counts
        of the controller's last /diagnostics.
        """
        topic = self.plan.odom_topic
        publishers = [OdomPublisher(f'{i.node_namespace.rstrip("/")}/{i.node_name}',
                                    i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT)
                      for i in self.node.get_publishers_info_by_topic(topic)]
        controller = self._controller_status()
        return run_diagnosis.odometry_problem(
            topic, publishers, None if controller is None else controller[1])

    def wait_odometry(self, names: list[str], check: Callable[[], None],
                      out: IO[str] | None = None) -> None:
        """Realtime: wait until odometry flows and the controller and the recorder hear it.

        Then the reference, which starts when the controller is active, has odometry from
        its first sample on. The controller shows it in its /diagnostics (odom_stamp), the
        recorder in its ~/status (the count of the odometry topic).
        """
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry

        topic = self.plan.odom_topic
        heard: list[bool] = []
        odom_sub = self.node.create_subscription(
            Odometry, topic, lambda _: heard.append(True) if not heard else None,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE), raw=True)
        status_sub = self.node.create_subscription(
            DiagnosticArray, 'recorder/status', self._on_diagnostics,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        started = time.monotonic()
        deadline = started + READY_TIMEOUT
        said = ''
        try:
            while True:
                check()
                missing = []
                if not heard:
                    missing.append(f'odometry on {topic}')
                controller = self._controller_status()
                if controller is None or stamp_value(controller[1].get(ODOM_STAMP)) < 0:
                    missing.append(f'tracking_controller to receive {topic}')
                if 'recorder' in names and self._recorded(topic) <= 0:
                    missing.append(f'the recorder to record {topic}')
                if not missing:
                    return
                now = time.monotonic()
                if now > deadline:
                    problem = self.odometry_problem()
                    raise RunError(f'no odometry start-up within {READY_TIMEOUT:g} s: waited '
                                   f'for {", ".join(missing)}'
                                   + (f'; {problem}' if problem else ''))
                if out is not None and now - started > ODOM_WAIT_REPORT:
                    # Say what is awaited, and why if the graph or the counts tell, once
                    # per change: the wait can last READY_TIMEOUT.
                    problem = self.odometry_problem()
                    line = f'waiting for {", ".join(missing)}' \
                        + (f': {problem}' if problem else '')
                    kind = re.sub(r'\d+', '', line)  # not again for a count that grew
                    if kind != said:
                        print(line, file=out, flush=True)
                        said = kind
                self.spin(0.05)
        finally:
            self.node.destroy_subscription(odom_sub)
            self.node.destroy_subscription(status_sub)

    def _recorded(self, topic: str) -> int:
        """Return how many `topic` messages the recorder reported recorded (-1: no status)."""
        for name, (_, status) in self.statuses.items():
            if name.startswith('recorder'):
                for kv in status.values:  # type: ignore[attr-defined]
                    if kv.key == f'count {topic}':
                        return stamp_value(kv.value)
                return 0
        return -1
