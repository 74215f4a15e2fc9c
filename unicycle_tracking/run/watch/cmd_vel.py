"""The cmd_vel check: one publisher (the controller), and subscribers of its type.

Said once per change as a warning, and, without a plant of ours (--plant none), published
as the run's own cmd_vel status on /diagnostics.
"""

from __future__ import annotations

from typing import IO

from ...ros.diagnostics import make_array, make_status
from .node import WatcherNode

__all__ = ['CmdVelCheck']


class CmdVelCheck(WatcherNode):
    """The watcher's check of cmd_vel's publishers and subscribers."""

    def check_cmd_vel(self, out: IO[str]) -> None:
        """Warn (once per change) when cmd_vel has more than the controller as publisher.

        And when a subscriber takes another type than the controller publishes (a base that
        expects a Twist, the controller publishing TwistStamped): DDS never connects the
        two, so that base gets no command at all.
        """
        topic = self.plan.cmd_vel_topic
        infos = self.node.get_publishers_info_by_topic(topic)
        names = sorted(f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos)
        if len(names) > 1 and names != self.cmd_publishers:
            print(f'warning: {len(names)} publishers on {topic}: {", ".join(names)} (only '
                  'the controller should command the robot)', file=out, flush=True)
        self.cmd_publishers = names
        ours = {i.topic_type for i in infos if i.node_name == 'tracking_controller'
                and i.node_namespace == self.namespace}
        if len(ours) == 1:
            (published,) = ours
            other = sorted({(i.topic_type, f'{i.node_namespace.rstrip("/")}/{i.node_name}')
                            for i in self.node.get_subscriptions_info_by_topic(topic)
                            if i.topic_type != published})
            if other and other != self.cmd_mismatch:
                flag = 'twist' if published.endswith('/TwistStamped') else 'twist_stamped'
                print(f'warning: {topic}: ' + ', '.join(f'{n} subscribes {t}' for t, n in other)
                      + f', but the controller publishes {published}: they never connect, so '
                      f'{"that node gets" if len(other) == 1 else "those get"} no command '
                      f'(run with --cmd-vel-type {flag})', file=out, flush=True)
            self.cmd_mismatch = other
        if self.diag_pub is not None:
            from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

            level = DiagnosticStatus.WARN if len(names) > 1 else DiagnosticStatus.OK
            status = make_status(
                self.node, 'cmd_vel', level, f'{len(names)} publisher(s) on {topic}'
                + (f': {", ".join(names)}' if len(names) > 1 else ''),
                [KeyValue(key='cmd_vel_publishers', value=','.join(names))])
            self.diag_pub.publish(make_array([status], self.node.get_clock().now().to_msg()))
