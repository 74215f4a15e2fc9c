"""chaos_observer: the soak's independent observer of the invariants (chaos.invariants).

It listens where an outsider would: the controller's `cmd_vel` (its TwistStamped commands;
the foreign publisher's, frame `chaos_foreign`, are counted apart), the `odom` the
controller gets (after the fault proxy) and the generator's `reference_trajectory/status`
(where the reference ends; an old answer published again for a re-delivered trajectory,
whose `received` count is behind the newest, is skipped). Every 0.25 s it judges what is
older than 1 s and appends each violation to `--log` (JSON lines, flushed at once, so a
killed observer loses nothing judged); its counts follow every 5 s and at exit. The limits
come from the scenario file's `tracking_controller` (or `/**`) parameters, read here as
plain YAML.

    python -m unicycle_tracking.chaos.observer --plan PLAN.json --t0-file T0 \
        --scenario SCENARIO.yaml --log OBSERVER.jsonl
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import time
from typing import Any, IO

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import yaml

from ..ros.qos import LATCHED_QOS, STATE_QOS
from ..ros.runner import TickingNode, run_node
from .foreign import FOREIGN_FRAME
from .invariants import NS, Judge, Limits
from .proxy import read_t0
from .schedule import Plan

__all__ = ['ChaosObserver', 'limits_from_scenario', 'main']


def limits_from_scenario(path: Path) -> Limits:
    """Return the observer's Limits from a scenario file (the controller's section wins)."""
    data = yaml.safe_load(path.read_text()) or {}
    params: dict[str, Any] = {}
    for section in ('/**', 'tracking_controller'):
        params.update((data.get(section) or {}).get('ros__parameters') or {})
    limits = params.get('limits') or {}

    def num(value: Any, default: float) -> float:
        return default if value is None else float(value)

    return Limits(v_max=num(limits.get('v_max'), math.inf),
                  omega_max=num(limits.get('omega_max'), math.inf),
                  accel_max=num(limits.get('accel_max'), math.inf),
                  alpha_max=num(limits.get('alpha_max'), math.inf),
                  odom_timeout=num(params.get('odom_timeout'), 0.5),
                  period=num(params.get('dt'), 0.02),
                  end_hold_time=num(params.get('end_hold_time'), 2.0))


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * NS + int(stamp.nanosec)


class ChaosObserver(TickingNode):
    def __init__(self, plan: Plan, t0_file: Path, limits: Limits, log: IO[str]) -> None:
        super().__init__('chaos_observer')
        self.plan, self.t0_file, self.log = plan, t0_file, log
        self.t0: int | None = None
        self.judge = Judge(limits)
        self.foreign = 0
        self.violations = 0
        self.create_subscription(TwistStamped, 'cmd_vel', self._on_cmd, STATE_QOS)
        self.create_subscription(Odometry, 'odom', self._on_odom, STATE_QOS)
        self.create_subscription(DiagnosticStatus, 'reference_trajectory/status',
                                 self._on_status, LATCHED_QOS)
        self.add_ticker(0.25, self._check)
        self.add_ticker(5.0, self._write_counts)
        self._write({'event': 'start', 'limits': limits.__dict__})

    def _write(self, record: dict[str, Any]) -> None:
        record = {'wall_ns': time.time_ns(), **record}
        self.log.write(json.dumps(record, allow_nan=False, default=str) + '\n')
        self.log.flush()

    def _on_cmd(self, msg: TwistStamped) -> None:
        if msg.header.frame_id == FOREIGN_FRAME:
            self.foreign += 1
            return
        self.judge.command(time.time_ns(), _ns(msg.header.stamp), msg.twist.linear.x,
                           msg.twist.angular.z)

    def _on_odom(self, msg: Odometry) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        self.judge.odometry(time.time_ns(), _ns(msg.header.stamp), p.x, p.y,
                            (q.x, q.y, q.z, q.w))

    def _on_status(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        if 'end_ns' in values:
            received = values.get('received', '')
            text = values['end_ns']
            self.judge.status(time.time_ns(), int(received) if received.isdigit() else -1,
                              int(text) if text.isdigit() else None)

    def _check(self) -> None:
        if self.t0 is None:
            self.t0 = read_t0(self.t0_file)
            if self.t0 is not None:
                for fault in self.plan.faults:
                    # A killed base is back when respawned; its odometry starts later still.
                    self.judge.fault_window(self.t0 + int(fault.t * NS),
                                            self.t0 + int(fault.end * NS), fault.kind)
        for v in self.judge.check(time.time_ns()):
            self.violations += 1
            t = (v.stamp - self.t0) / NS if self.t0 is not None else None
            self._write({'event': 'violation', 'invariant': v.invariant, 'stamp_ns': v.stamp,
                         't': t, 'detail': v.detail})

    def _write_counts(self) -> None:
        self._write({'event': 'counts', 'counts': self.judge.counts, 'foreign': self.foreign,
                     'repeated_answers': self.judge.repeated_answers,
                     'violations': self.violations})

    def on_exit(self) -> None:
        self.judge.lag = 0.0
        self._check()
        self._write_counts()
        self._write({'event': 'end'})


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='chaos_observer', description=__doc__.splitlines()[0])
    parser.add_argument('--plan', type=Path, required=True)
    parser.add_argument('--t0-file', type=Path, required=True)
    parser.add_argument('--scenario', type=Path, required=True)
    parser.add_argument('--log', type=Path, required=True)
    args, ros_args = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    plan = Plan.from_json(args.plan.read_text())
    limits = limits_from_scenario(args.scenario)
    with args.log.open('a') as log:
        return run_node(lambda: ChaosObserver(plan, args.t0_file, limits, log),
                        ['chaos_observer', *ros_args])


if __name__ == '__main__':
    sys.exit(main())
