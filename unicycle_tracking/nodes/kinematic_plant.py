"""kinematic_plant: the ideal unicycle (15), integrated exactly under a zero-order hold.

Subscribes `cmd_vel` (geometry_msgs/TwistStamped, or Twist with cmd_vel_type: twist) and
publishes `odom` (nav_msgs/Odometry, frame_id odom, child_frame_id base_link, twist in the
child frame: REP-105).
Lockstep mode (default): the plant owns time. At step k it publishes `/clock` and `odom` at
t_k = k dt, waits for the command stamped t_k (any Twist, for plain Twist), holds it over
[t_k, t_k+1) on the exact arc, and only then advances. It does not set `use_sim_time`: its
stamps are t_k itself (its /diagnostics too), so rclpy's TimeSource would only subscribe to
its own /clock to hear it back every step (docs/time_and_alignment.md). It starts once its
peers are matched
(`wait_for_nodes` adds nodes that must listen first, such as the recorder). The lockstep
QoS is transient local, so a reader that matches late still gets step 0 (ros/qos.py). A
step without an answer after `lockstep_retry` seconds is re-sent, identical (a stalled or
paused peer): it is logged and counted as `resent`, and an answer to a step already
advanced past is counted as `late`, not as a rejected command (core.lockstep decides).
Realtime mode: integrates at `plant_rate` on the node clock with the last command, which it
holds for `cmd_timeout` seconds before it stops the robot.
Both modes: it reports on /diagnostics (`kinematic_plant: cmd_vel`, at 1 Hz and at the start
and end of a lockstep run) its counters and the publishers of its cmd_vel; more than one
is a WARN naming them (only the controller should command the plant).
"""

from __future__ import annotations

import math
import time
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

from ..core.geometry import yaw_quaternion
from ..core.kinematics import integrate_arc
from ..core.lockstep import Answer, PlantSteps
from ..core.params.config import PlantConfig, node_parameters
from ..core.sim.pure import step_count
from ..ros import steptrace
from ..ros.cdr import CdrError, OdometryCodec, TwistStampedCodec, decode_twist, encode_clock
from ..ros.conversions import ns_to_time
from ..ros.diagnostics import key_values, make_array, make_status
from ..ros.parameters import declare_parameters, parameter_values
from ..ros.qos import STATE_QOS, control_qos
from ..ros.runner import Ticker, TickingNode, run_node

__all__ = ['KinematicPlant', 'main']

# Lockstep: how often the plant checks for a missing answer (s).
WATCH_PERIOD = 0.05


class KinematicPlant(TickingNode):
    """Integrates the unicycle from cmd_vel and publishes odometry (and /clock in lockstep)."""

    PARAMETERS = node_parameters()['kinematic_plant']

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('kinematic_plant', **kwargs)
        steptrace.start(self.get_name())
        declare_parameters(self, self.PARAMETERS)
        self.config = config = PlantConfig.from_params(
            parameter_values(self, self.PARAMETERS), where=f'node {self.get_name()}')
        self.dt = config.dt
        self.x, self.y, self.theta = config.start_x, config.start_y, config.start_theta
        self.mode = config.mode
        self.stamped = config.stamped
        self.frame_id = config.odom_frame_id
        self.child_frame_id = config.base_frame_id
        self.cmd_timeout = config.cmd_timeout
        self.wait_for_peers = config.wait_for_peers
        self.wait_for_nodes = list(config.wait_for_nodes)
        qos = control_qos(self.mode)
        self.odom_pub = self.create_publisher(Odometry, 'odom', qos)
        self.odom_codec = OdometryCodec(self.frame_id, self.child_frame_id)
        msg_type = TwistStamped if self.stamped else Twist
        self.cmd_sub = self.create_subscription(msg_type, 'cmd_vel', self._on_cmd, qos,
                                                raw=True)
        self.command = (0.0, 0.0)
        self.command_received = -math.inf  # steady time of the last accepted command
        self.rejected = 0
        self.lockstep = PlantSteps(self.dt, step_count(config.duration, self.dt),
                                   retry=config.lockstep_retry, watch_period=WATCH_PERIOD,
                                   now=time.monotonic())
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', STATE_QOS)
        self.cmd_publishers: list[str] = []  # the nodes publishing cmd_vel, as last seen
        self.tickers: list[Ticker] = [Ticker(1.0, self.report)]
        if self.mode == 'lockstep':
            self.clock_pub = self.create_publisher(Clock, '/clock', qos)
            self.tickers.append(Ticker(WATCH_PERIOD, self._lockstep_watch))
        else:
            self.last_ns: int | None = None
            self.tickers.append(Ticker(1.0 / config.plant_rate, self._on_tick))

    # -- lockstep --------------------------------------------------------------------------

    def peers_ready(self) -> bool:
        """Whether the peers are there and every subscriber the graph shows is matched.

        The controller must subscribe to odom, the reference generator to /clock, and a
        cmd_vel publisher must be matched with this plant's subscription; each node named in
        wait_for_nodes (the recorder, the run's own watcher) must subscribe to /clock. Then
        every subscription of odom and /clock in the graph must be matched by this plant's
        publishers. (Not waiting would cost only re-sends: the transient-local QoS hands a
        late reader what it missed.)
        """
        if not (self.odom_pub.get_subscription_count() >= 1
                and self.clock_pub.get_subscription_count() >= 1
                and self.cmd_sub.get_publisher_count() >= 1):
            return False
        clock_subs = self.get_subscriptions_info_by_topic('/clock')
        if not set(self.wait_for_nodes) <= {info.node_name for info in clock_subs}:
            return False
        odom_subs = self.get_subscriptions_info_by_topic(self.odom_pub.topic_name)
        diag_subs = self.get_subscriptions_info_by_topic(self.diag_pub.topic_name)
        return (self.odom_pub.get_subscription_count() >= len(odom_subs)
                and self.clock_pub.get_subscription_count() >= len(clock_subs)
                and self.diag_pub.get_subscription_count() >= len(diag_subs))

    def _publish_odom(self, stamp_ns: int) -> None:
        _, _, qz, qw = yaw_quaternion(self.theta)
        self.odom_pub.publish(self.odom_codec.encode(
            stamp_ns, self.x, self.y, qz, qw, self.command[0], self.command[1]))

    def _publish_step(self) -> None:
        stamp_ns = self.lockstep.stamp_ns
        steptrace.trace(steptrace.SEND, stamp_ns)
        self.clock_pub.publish(encode_clock(stamp_ns))
        self._publish_odom(stamp_ns)
        self.lockstep.sent(time.monotonic())

    def _lockstep_watch(self) -> None:
        steps = self.lockstep
        watch = steps.watch(time.monotonic(),
                            lambda: not self.wait_for_peers or self.peers_ready())
        if watch.action == 'start':
            self.get_logger().info(f'lockstep: starting, {steps.steps} steps of {self.dt:g} s')
            self.report()
            self._publish_step()
        elif watch.action == 'resend':
            # The answer is late (a stalled or paused peer) or the controller is not active.
            self.get_logger().warning(
                f'lockstep: re-sent step {steps.k} (t = {steps.stamp_ns * 1e-9:g} s): no '
                f'answer for {watch.waited:.2f} s ({steps.resent} re-sent so far)',
                throttle_duration_sec=1.0)
            self._publish_step()

    def _apply(self, v: float, omega: float) -> bool:
        if not (math.isfinite(v) and math.isfinite(omega)):
            self.rejected += 1
            self.get_logger().warning('rejected a non-finite command', throttle_duration_sec=1.0)
            return False
        self.command = (v, omega)
        self.command_received = time.monotonic()
        return True

    def _on_cmd(self, data: bytes) -> None:
        try:
            if self.stamped:
                stamp_ns, v, omega = TwistStampedCodec.decode(data)
            else:
                stamp_ns, (v, omega) = -1, decode_twist(data)
        except CdrError:
            self.rejected += 1
            return
        if self.mode != 'lockstep':
            self._apply(v, omega)
            return
        steps = self.lockstep
        answer = steps.judge(stamp_ns if self.stamped else None)
        if answer is Answer.IGNORED:
            return
        steptrace.trace(steptrace.CMD, steps.stamp_ns)  # the step it answers
        if answer is Answer.REJECTED:
            self.rejected += 1  # a stamp this plant never sent
            return
        if answer is Answer.LATE or not self._apply(v, omega):
            return  # late: the second answer to a re-sent step, already applied
        if not steps.advance():
            self.get_logger().info(
                f'lockstep: finished at step {steps.k} ({steps.resent} re-sent, {steps.late} '
                f'late answers, {self.rejected} rejected commands)')
            self.report()
            return
        self.x, self.y, self.theta = integrate_arc(
            self.x, self.y, self.theta, self.command[0], self.command[1], self.dt)
        self._publish_step()

    # -- diagnostics -----------------------------------------------------------------------

    def now_ns(self) -> int:
        """Return the time now: in lockstep the sim time this plant owns (its current step)."""
        if self.mode == 'lockstep':
            return self.lockstep.stamp_ns
        return self.get_clock().now().nanoseconds

    def report(self) -> None:
        """Publish the plant's status: WARN when cmd_vel has more than one publisher."""
        topic = self.cmd_sub.topic_name
        names = sorted(f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                       for i in self.get_publishers_info_by_topic(topic))
        if names != self.cmd_publishers and len(names) > 1:
            self.get_logger().warning(f'{len(names)} publishers on {topic}: {", ".join(names)}; '
                                      'only the controller should command the plant')
        self.cmd_publishers = names
        level, message = DiagnosticStatus.OK, f'{len(names)} publisher(s) on {topic}'
        if len(names) > 1:
            level, message = DiagnosticStatus.WARN, \
                f'{len(names)} publishers on {topic}: {", ".join(names)}'
        values = {'cmd_vel_publishers': ','.join(names), 'rejected': str(self.rejected)}
        if self.mode == 'lockstep':
            steps = self.lockstep
            values.update(step=str(steps.k), resent=str(steps.resent), late=str(steps.late))
        self.diag_pub.publish(make_array(
            [make_status(self, 'cmd_vel', level, message, key_values(values))],
            ns_to_time(self.now_ns())))

    # -- realtime --------------------------------------------------------------------------

    def _on_tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if time.monotonic() - self.command_received > self.cmd_timeout:
            self.command = (0.0, 0.0)
        if self.last_ns is not None:
            dt = (now_ns - self.last_ns) * 1e-9
            if dt > 0.0:
                self.x, self.y, self.theta = integrate_arc(
                    self.x, self.y, self.theta, self.command[0], self.command[1], dt)
        self.last_ns = now_ns
        self._publish_odom(now_ns)


def main(args: Sequence[str] | None = None) -> int:
    """Run the kinematic_plant node."""
    return run_node(KinematicPlant, args)
