"""chaos_proxy: the soak's fault proxy between the base and the controller.

`base/odom` -> `odom`, with the plan's odometry faults applied in their windows (delay,
burst drops, duplicates, swapped pairs, future or past stamps, NaN, a non-unit quaternion);
`cmd_vel` -> `base/cmd_vel` untouched (raw bytes). Until the soak writes its start time to
`--t0-file`, everything passes untouched (the stack is coming up). What it did is counted
per fault kind, and per fault window (the odometry messages each met), and written to
`--log` (JSON) every second and at exit.

    python -m unicycle_tracking.chaos.proxy --plan PLAN.json --t0-file T0 --log PROXY.json
"""

from __future__ import annotations

import argparse
import copy
import heapq
import itertools
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Any

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry

from ..ros.qos import CONTROL_QOS
from ..ros.runner import TickingNode, run_node
from .schedule import ODOM_FAULTS, Plan

__all__ = ['ChaosProxy', 'main']

NS = 1_000_000_000


def read_t0(path: Path) -> int | None:
    """Return the soak's start (ns, host clock) once the soak has written it, else None."""
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


class ChaosProxy(TickingNode):
    def __init__(self, plan: Plan, t0_file: Path, log: Path) -> None:
        super().__init__('chaos_proxy')
        self.plan, self.t0_file, self.log = plan, t0_file, log
        self.t0: int | None = None
        self.counts: dict[str, int] = {'passed': 0}
        self.by_window: dict[int, int] = {}  # fault index: odometry messages it met
        self.held: list[tuple[int, int, Odometry]] = []  # (release ns, seq, msg): delays
        self.seq = itertools.count()
        self.swap: Odometry | None = None
        self.odom_pub = self.create_publisher(Odometry, 'odom', CONTROL_QOS)
        self.cmd_pub = self.create_publisher(TwistStamped, 'base/cmd_vel', CONTROL_QOS)
        self.create_subscription(Odometry, 'base/odom', self._on_odom, CONTROL_QOS)
        self.create_subscription(TwistStamped, 'cmd_vel', self.cmd_pub.publish, CONTROL_QOS,
                                 raw=True)
        self.add_ticker(0.002, self._release)
        self.add_ticker(1.0, self._write_log)

    def _fault(self, now: int) -> Any:
        if self.t0 is None:
            self.t0 = read_t0(self.t0_file)
            if self.t0 is None:
                return None
        active = self.plan.active((now - self.t0) / NS, ODOM_FAULTS)
        if not active:
            return None
        index = self.plan.faults.index(active[0])
        self.by_window[index] = self.by_window.get(index, 0) + 1
        return active[0]

    def _count(self, key: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1

    def _on_odom(self, msg: Odometry) -> None:
        now = time.time_ns()
        fault = self._fault(now)
        if fault is None:
            self._flush_swap()
            self._publish(msg)
            return
        kind = fault.kind
        self._count(kind)
        if kind == 'odom_drop':
            return
        if kind == 'odom_delay':
            heapq.heappush(self.held, (now + int(fault.params['delay'] * NS), next(self.seq), msg))
            return
        if kind == 'odom_duplicate':
            self._publish(msg)
            self._publish(copy.deepcopy(msg))
            return
        if kind == 'odom_reorder':
            if self.swap is None:
                self.swap = msg
            else:
                self._publish(msg)
                self._flush_swap()
            return
        if kind in ('odom_future', 'odom_past'):
            shift = int(fault.params['offset'] * NS) * (1 if kind == 'odom_future' else -1)
            stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec + shift
            stamp = max(stamp, 0)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, NS)
        elif kind == 'odom_nan':
            msg.pose.pose.position.x = math.nan
        elif kind == 'odom_quaternion':
            q = msg.pose.pose.orientation
            q.x, q.y, q.z, q.w = 2.0 * q.x, 2.0 * q.y, 2.0 * q.z, 2.0 * q.w
        self._publish(msg)

    def _flush_swap(self) -> None:
        if self.swap is not None:
            self._publish(self.swap)
            self.swap = None

    def _publish(self, msg: Odometry) -> None:
        self.counts['passed'] += 1
        self.odom_pub.publish(msg)

    def _release(self) -> None:
        now = time.time_ns()
        while self.held and self.held[0][0] <= now:
            self._publish(heapq.heappop(self.held)[2])

    def _write_log(self) -> None:
        tmp = self.log.with_name(self.log.name + '.tmp')
        tmp.write_text(json.dumps({'counts': self.counts, 't0': self.t0,
                                   'by_window': self.by_window}, indent=1))
        os.replace(tmp, self.log)

    def on_exit(self) -> None:
        self._release()
        self._write_log()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='chaos_proxy', description=__doc__.splitlines()[0])
    parser.add_argument('--plan', type=Path, required=True)
    parser.add_argument('--t0-file', type=Path, required=True)
    parser.add_argument('--log', type=Path, required=True)
    args, ros_args = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    plan = Plan.from_json(args.plan.read_text())
    return run_node(lambda: ChaosProxy(plan, args.t0_file, args.log), ['chaos_proxy', *ros_args])


if __name__ == '__main__':
    sys.exit(main())
