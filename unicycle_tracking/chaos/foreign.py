"""chaos_foreign: a second publisher on cmd_vel (a teleop left running) in its fault windows.

Started with the soak, it creates its cmd_vel publisher when a `foreign_cmd_vel` window of
the plan opens and destroys it when the window closes, so that the graph shows a second
publisher exactly then (a process started at the window would take seconds to appear on a
loaded host). It publishes TwistStamped at 20 Hz, a slow turn, with frame_id
`chaos_foreign`, so that the observer can tell its commands from the controller's.

    python -m unicycle_tracking.chaos.foreign --plan PLAN.json --t0-file T0
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time
from typing import Any

from geometry_msgs.msg import TwistStamped

from ..ros.conversions import ns_to_time
from ..ros.qos import CONTROL_QOS
from ..ros.runner import TickingNode, run_node
from .proxy import read_t0
from .schedule import Plan

__all__ = ['FOREIGN_FRAME', 'main']

FOREIGN_FRAME = 'chaos_foreign'
NS = 1_000_000_000


class Foreign(TickingNode):
    def __init__(self, plan: Plan, t0_file: Path) -> None:
        super().__init__('chaos_foreign')
        self.plan, self.t0_file = plan, t0_file
        self.t0: int | None = None
        self.pub: Any = None
        self.published = 0
        self.add_ticker(0.05, self._tick)

    def _tick(self) -> None:
        if self.t0 is None:
            self.t0 = read_t0(self.t0_file)
            if self.t0 is None:
                return
        now = time.time_ns()
        active = self.plan.active((now - self.t0) / NS, {'foreign_cmd_vel': None})
        if not active:
            if self.pub is not None:
                self.destroy_publisher(self.pub)
                self.pub = None
            return
        if self.pub is None:
            self.pub = self.create_publisher(TwistStamped, 'cmd_vel', CONTROL_QOS)
        msg = TwistStamped()
        msg.header.stamp = ns_to_time(now)
        msg.header.frame_id = FOREIGN_FRAME
        msg.twist.linear.x, msg.twist.angular.z = 0.1, 0.3
        self.pub.publish(msg)
        self.published += 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='chaos_foreign', description=__doc__.splitlines()[0])
    parser.add_argument('--plan', type=Path, required=True)
    parser.add_argument('--t0-file', type=Path, required=True)
    args, ros_args = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    plan = Plan.from_json(args.plan.read_text())
    return run_node(lambda: Foreign(plan, args.t0_file), ['chaos_foreign', *ros_args])


if __name__ == '__main__':
    sys.exit(main())
