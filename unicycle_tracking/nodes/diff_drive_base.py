"""diff_drive_base: a realistic differential-drive base, as driven by diff_drive_controller.

The realistic sibling of kinematic_plant, in real time only (the node clock). The physics is
core.sim.diffdrive: wheel-speed limit, first-order motor lag, exact arcs of the true pose,
quantised (and optionally noisy) encoders, and odometry dead-reckoned from them, so the
odometry drifts from the true pose. Optionally (all off by default): a skid-steer base's
yaw efficiency and lateral slip (`base.yaw_efficiency`, `base.lateral_slip`), an odometry
that sees them (`base.odom_source: ground_truth`), diff_drive_controller's speed and
acceleration limits on the command path (`base.linear_speed_max`, ...), and an uneven
odometry clock (`base.odom_jitter`, `base.odom_gap_rate`, `base.odom_gap_max`).
config/skid_steer.yaml emulates a 4-wheel skid-steer base with all of them.

Subscribes `cmd_vel`: geometry_msgs/TwistStamped (default) or Twist (`cmd_vel_type: twist`).
As in ros2_control's diff_drive_controller (Jazzy), a command holds until `base.cmd_timeout`
after its stamp (after its arrival, for Twist), then the base stops; a TwistStamped whose
stamp is already older than `base.cmd_timeout` is ignored (counted in `rejected['stale']`,
logged throttled); a zero stamp is taken as "now" (warned once); a future stamp counts as
now. Non-finite commands are ignored too (core.sim.base_commands decides).
Publishes, at `base.odom_rate`:
- `odom` (nav_msgs/Odometry, frame `odom_frame_id`, child `base_frame_id`, twist in the
  child frame: REP-105): the dead-reckoned pose, the rolling-mean velocity estimate, and
  the constant covariance diagonals `base.pose_covariance_diagonal` and
  `base.twist_covariance_diagonal`; unless `base.publish_odom` is false (settable at run
  time, to cut the odometry);
- `base/ground_truth` (nav_msgs/Odometry, same frames, zero covariance): the true pose and
  the true twist from the actual wheel speeds (linear.y: the lateral slip), unless
  `base.publish_ground_truth` is false.
Odometry instants follow core.sim.diffdrive.OdomSchedule (steady at `base.odom_rate` unless
jitter or gaps are set); each message is stamped with the time it is published.
The model is advanced lazily to each event (command arrival, odometry tick) in sub-steps of
at most 1 / `base.physics_rate`, so each command is held over exactly the time it was the
latest one, and the command timeout cuts in at its exact instant.
"""

from __future__ import annotations

from collections import Counter
from typing import Any, Sequence

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter

from ..core.errors import ConfigError, ScenarioError
from ..core.params.config import BaseConfig, node_parameters
from ..core.params.updates import base_switches, base_update_refusal
from ..core.sim.base_commands import MAX_CATCH_UP, catch_up_from, check_command, hold_spans
from ..core.sim.diffdrive import DiffDriveModel, covariance_matrix
from ..ros.conversions import odometry_msg, time_to_ns
from ..ros.parameters import declare_parameters, parameter_values
from ..ros.qos import CONTROL_QOS
from ..ros.runner import Ticker, TickingNode, run_node

__all__ = ['DiffDriveBase', 'main']


class DiffDriveBase(TickingNode):
    """Drives core.sim.diffdrive.DiffDriveModel in real time from cmd_vel; publishes odom."""

    PARAMETERS = node_parameters()['diff_drive_base']

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('diff_drive_base', **kwargs)
        declare_parameters(self, self.PARAMETERS)
        self.config = config = BaseConfig.from_params(
            parameter_values(self, self.PARAMETERS), where=f'node {self.get_name()}')
        try:
            self.schedule = config.schedule()
            self.model = DiffDriveModel(config.model(), config.start_x, config.start_y,
                                        config.start_theta)
        except ConfigError as exc:
            prefix = '' if str(exc).startswith('start') else 'base.'
            raise ScenarioError(f'node {self.get_name()}: {prefix}{exc}') from None
        self.max_step = 1.0 / config.physics_rate
        self.cmd_timeout_ns = round(config.cmd_timeout * 1e9)
        self.stamped = config.stamped
        self.frame_id = config.odom_frame_id
        self.child_frame_id = config.base_frame_id
        self.publish_odom = config.publish_odom
        self.publish_ground_truth = config.publish_ground_truth
        self.pose_covariance = covariance_matrix(config.pose_covariance_diagonal)
        self.twist_covariance = covariance_matrix(config.twist_covariance_diagonal)
        if config.mode != 'realtime':
            self.get_logger().warning(
                f'mode is {config.mode!r}, but diff_drive_base runs in real time only; run '
                'the controller and the reference generator with mode:=realtime')
        self.command = (0.0, 0.0)
        self.command_ns: int | None = None  # when the command's hold started (stamp)
        self.commands = 0
        self.rejected: Counter[str] = Counter()
        self.odom_published = 0
        self.last_ns: int | None = None  # node-clock time the model has reached
        self._warned_zero_stamp = False
        self.odom_pub = self.create_publisher(Odometry, 'odom', CONTROL_QOS)
        self.truth_pub = self.create_publisher(Odometry, 'base/ground_truth', CONTROL_QOS)
        self.create_subscription(TwistStamped if self.stamped else Twist, 'cmd_vel',
                                 self._on_cmd, CONTROL_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.intervals = self.schedule.intervals()
        self.odom_ticker = Ticker(next(self.intervals), self._on_odom_tick)
        self.tickers = [self.odom_ticker]
        skid = (f', skid: yaw efficiency {config.yaw_efficiency:g}, lateral slip '
                f'{config.lateral_slip:g} m' if config.yaw_efficiency < 1.0
                or config.lateral_slip else '')
        self.get_logger().info(
            f'diff_drive_base: r = {config.wheel_radius:g} m, '
            f'b = {config.wheel_separation:g} m, '
            f'|wheel| <= {config.wheel_speed_max:g} rad/s, '
            f'tau = {config.motor_time_constant:g} s, '
            f'{config.ticks_per_rev} ticks/rev, odom ({config.odom_source}) at '
            f'{config.odom_rate:g} Hz +- {config.odom_jitter:g} s{skid}')

    # -- physics -------------------------------------------------------------------------

    def _now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def advance_to(self, now_ns: int) -> None:
        """Advance the model to now_ns, with the command held until its timeout."""
        start = catch_up_from(self.last_ns, now_ns, round(MAX_CATCH_UP * 1e9))
        if self.last_ns is not None and start > self.last_ns:
            self.get_logger().warning(
                f'no physics update for {(now_ns - self.last_ns) * 1e-9:.2f} s: skipping '
                f'all but the last {MAX_CATCH_UP:g} s', throttle_duration_sec=5.0)
        for end, v, omega in hold_spans(start, now_ns, self.command, self.command_ns,
                                        self.cmd_timeout_ns):
            self.model.advance(v, omega, (end - start) * 1e-9, self.max_step)
            start = end
        self.last_ns = now_ns

    # -- commands ------------------------------------------------------------------------

    def _on_cmd(self, msg: Twist | TwistStamped) -> None:
        now_ns = self._now_ns()
        if isinstance(msg, TwistStamped):
            twist, stamp_ns = msg.twist, time_to_ns(msg.header.stamp)
        else:
            twist, stamp_ns = msg, None
        v, omega = twist.linear.x, twist.angular.z
        check = check_command(v, omega, stamp_ns, now_ns, self.cmd_timeout_ns)
        if check.zero_stamp and not self._warned_zero_stamp:
            self.get_logger().warning(
                'received a TwistStamped with a zero stamp: taking it as now (shown once)')
            self._warned_zero_stamp = True
        if check.rejected:
            self.rejected[check.rejected] += 1
            if check.rejected == 'stale':
                self.get_logger().warning(
                    f'ignored a cmd_vel stamped {check.age_ns * 1e-9:.3f} s ago '
                    f'(> base.cmd_timeout = {self.cmd_timeout_ns * 1e-9:g} s); '
                    f'{self.rejected["stale"]} so far', throttle_duration_sec=1.0)
            else:
                self.get_logger().warning('ignored a non-finite cmd_vel',
                                          throttle_duration_sec=1.0)
            return
        self.advance_to(now_ns)  # the previous command holds up to its arrival
        self.command = (float(v), float(omega))
        self.command_ns = check.hold_from_ns
        self.commands += 1

    # -- outputs -------------------------------------------------------------------------

    def _on_odom_tick(self) -> None:
        self.odom_ticker.period = next(self.intervals)  # the interval to the next message
        now_ns = self._now_ns()
        self.advance_to(now_ns)
        model = self.model
        if self.publish_ground_truth:
            truth = odometry_msg(now_ns, *model.true_pose, *model.true_twist, self.frame_id,
                                 self.child_frame_id)
            truth.twist.twist.linear.y = model.v_lateral
            self.truth_pub.publish(truth)
        if self.publish_odom:
            msg = odometry_msg(now_ns, *model.odom_pose, *model.odom_twist, self.frame_id,
                               self.child_frame_id)
            if self.config.odom_source == 'ground_truth':
                msg.twist.twist.linear.y = model.v_lateral
            msg.pose.covariance = self.pose_covariance
            msg.twist.covariance = self.twist_covariance
            self.odom_pub.publish(msg)
            self.odom_published += 1

    # -- parameters ------------------------------------------------------------------------

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate an update before rclpy stores it (core.params.updates)."""
        reason = base_update_refusal(params)
        return SetParametersResult(successful=reason is None, reason=reason or '')

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Apply an update that rclpy has stored: switch the outputs it names."""
        for name, output, on in base_switches(params):
            setattr(self, output, on)
            self.get_logger().info(f'{name} set to {on}')


def main(args: Sequence[str] | None = None) -> int:
    """Run the diff_drive_base node."""
    return run_node(DiffDriveBase, args)
