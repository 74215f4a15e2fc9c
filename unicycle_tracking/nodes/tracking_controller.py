"""tracking_controller: the cascade law (19)-(23) with its bound monitor, as a lifecycle node.

`law: cascade | kanayama | linear_cascade` (read-only, default cascade) picks the law; each
law's gains are `gains.*` parameters (k_e, k_mu; k_x, k_y, k_theta; c1, c2, c3), the active
law's settable at run time and validated. A baseline's unset gains are matched to k_e
(core.law.registry.matched_gains). The bound monitor evaluates the paper's bounds for cascade only;
for a baseline it reports that they do not apply.

Subscribes `odom` (nav_msgs/Odometry), `reference` (nav_msgs/Odometry) and `reference/accel`
(geometry_msgs/AccelStamped); publishes `cmd_vel` (TwistStamped, or Twist with cmd_vel_type:
twist), `tracking/error` (geometry_msgs/Vector3Stamped: e_x, e_y, e_theta), `tracking/state`
(std_msgs/Float64MultiArray, fields in conversions.STATE_FIELDS) and `/diagnostics`.

It is a managed (lifecycle) node: it commands nothing until activated (`autostart: true`
activates it at start-up; `unicycle-tracking run` activates it once the graph is ready), and
it publishes a zero command on deactivation and at exit.
Lockstep mode: it answers each odometry stamp with the command for exactly that stamp, as
soon as the reference sample of that stamp is there. Realtime mode: on each odometry (or at
`control_rate`), with the reference aligned to the odometry's stamp (core.reference.alignment); it
stops the robot when odometry is older than `odom_timeout`.
Past the end of the trajectory (the last pose of the latched `reference_path`, nav_msgs/Path,
which the reference generator publishes; or, free-running, no reference sample for
`reference_timeout`)
it commands zero, or with `end_behavior: hold` regulates to the final pose first, publishes
zero for `end_zero_time`, and reports "trajectory complete" (core.controller.ending).
"""

from __future__ import annotations

import time
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry, Path
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from ..core.controller.drops import DropReason, drop_hint
from ..core.controller.ending import Phase
from ..core.controller.monitor import ERROR, MonitorStatus
from ..core.controller.state_row import state_row
from ..core.controller.status_gate import StatusGate, level_key
from ..core.controller.tracking import ControlStep, TrackingCore
from ..core.controller.watchdog import OdometryWatchdog
from ..core.law.registry import LAWS
from ..core.lockstep import Resent, resent_answer
from ..core.params.config import ControllerConfig, node_parameters
from ..core.params.scenario import scenario_from_params
from ..core.params.updates import controller_update, controller_update_refusal
from ..ros import steptrace
from ..ros.cdr import (
    CdrError, Float64ArrayCodec, OdometryCodec, TwistStampedCodec, Vector3StampedCodec,
    decode_accel_stamped, encode_twist)
from ..ros.conversions import STATE_FIELDS, ns_to_time
from ..ros.diagnostics import key_values, make_array, make_status
from ..ros.parameters import declare_parameters, parameter_values
from ..ros.path_codec import decode_path_end, decode_path_span
from ..ros.qos import LATCHED_QOS, STATE_QOS, control_qos
from ..ros.runner import Ticker, TickingNode, run_node

__all__ = ['TrackingController', 'main']

# Free-running: how often the controller checks whether the announced end has passed, so that
# it stops at the end itself rather than at the next odometry after it (s).
END_CHECK_PERIOD = 0.005


class TrackingController(TickingNode, LifecycleNode):
    """Thin ROS wrapper over core.controller.tracking.TrackingCore."""

    PARAMETERS = node_parameters()['tracking_controller']

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('tracking_controller', **kwargs)
        steptrace.start(self.get_name())
        try:
            self._set_up()
        except BaseException:
            # A start-up that fails (a bad parameter) leaves no node behind: in a process that
            # goes on (a test, a stack in one process) its lifecycle services would stay in
            # the graph, unanswered, for as long as the traceback keeps the node.
            self.destroy_node()
            raise

    def _set_up(self) -> None:
        """Read and check the parameters, build the core, the publishers and subscriptions."""
        # rclpy raises RCLError out of the spin loop for a transition that is invalid in the
        # current state (activate while active, ...), which would end the node: refuse it.
        self._serve_change_state = self._service_change_state.callback
        self._service_change_state.callback = self._on_change_state
        declare_parameters(self, self.PARAMETERS)
        params = parameter_values(self, self.PARAMETERS)
        where = f'node {self.get_name()}'
        scenario = scenario_from_params(params, source=where)
        self.config = config = ControllerConfig.from_params(params, where=where)
        self.mode = config.mode
        self.stamped = config.stamped
        self.base_frame = config.base_frame_id
        self.odom_timeout = config.odom_timeout
        self.publish_state = config.publish_state
        self.state_every = config.publish_state_every
        self._state_due = 0  # commands until the next state outputs (0: with this one)
        self.anchor_to_robot = config.anchor_to_robot
        self.law = scenario.law
        gains = scenario.law_gains
        self.core = TrackingCore(
            gains, scenario.envelope, q1_factor=config.q1_factor,
            limits=config.limits, exact_alignment=self.mode == 'lockstep',
            stamp_tolerance=self.odom_timeout, alpha_dot=config.alpha_dot_config,
            omega_scale=config.omega_scale, slip=config.slip_config, end=config.end,
            reference_timeout=config.reference_timeout,
            control_period=scenario.dt if self.mode == 'lockstep'
            else 1.0 / config.control_rate if config.control_trigger == 'timer' else None,
            v_min=config.trajectory_v_min, odom_reset_distance=config.odom_reset_distance)
        stability = self.core.sampled_stability()  # past the limit, the scenario was refused
        if stability is not None and stability.caution:
            self.get_logger().warning(f'the sampled loop rings: {stability.describe()}')
        self._phase_seen = Phase.TRACK
        self.active = False
        self.watchdog = OdometryWatchdog(self.odom_timeout)
        self.gate = StatusGate()
        self.commands = 0
        self.resent_answered = 0  # re-sent steps answered again with the cached command
        qos = control_qos(self.mode)
        self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist, 'cmd_vel',
                                             qos)
        self.error_pub = self.create_publisher(Vector3Stamped, 'tracking/error', STATE_QOS)
        self.state_pub = self.create_publisher(Float64MultiArray, 'tracking/state', STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', STATE_QOS)
        self.cmd_codec = TwistStampedCodec(self.base_frame)
        self.error_codec = Vector3StampedCodec('reference')
        self.state_codec = Float64ArrayCodec(','.join(STATE_FIELDS), len(STATE_FIELDS))
        # Raw subscriptions: the codecs read the few fields used (no message objects).
        self.create_subscription(Odometry, 'odom', self._on_odom, qos, raw=True)
        self.create_subscription(Odometry, 'reference', self._on_reference, qos,
                                 raw=True)
        self.create_subscription(AccelStamped, 'reference/accel', self._on_accel, qos,
                                 raw=True)
        self.create_subscription(Path, 'reference_path', self._on_reference_path, LATCHED_QOS,
                                 raw=True)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        # ROS time that jumps back (sim time restarted) is said at once; the core limits the
        # commands stamped before the last one over a period and counts them (time_jumps).
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                          on_clock_change=False), post_callback=self._on_time_jump)
        self.tickers = [Ticker(1.0, self._publish_diagnostics)]
        if self.mode != 'lockstep':
            self.tickers.append(Ticker(0.05, self._watchdog))
            self.tickers.append(Ticker(END_CHECK_PERIOD, self._check_end))
            if config.control_trigger == 'timer':
                self.tickers.append(Ticker(1.0 / config.control_rate, self._control))
        self.trigger_on_odom = self.mode == 'lockstep' or config.control_trigger == 'odom'
        named = ', '.join(f'{n} = {v:g}' for n, v in zip(type(gains).names, gains.values()))
        bounds = '' if self.core.monitor.applies else "; the paper's bounds do not apply"
        self.get_logger().info(f'law {self.law} ({LAWS[self.law].title}): {named}{bounds}')
        if config.autostart:
            self.trigger_configure()
            self.trigger_activate()

    # -- lifecycle -------------------------------------------------------------------------

    def _on_change_state(self, request: ChangeState.Request, response: ChangeState.Response
                         ) -> ChangeState.Response:
        """Serve change_state: a transition invalid in the current state is refused, logged."""
        transition = request.transition
        available = [(tid, label) for tid, label, *_ in self._state_machine.available_transitions]
        valid = any(label == transition.label if transition.label else tid == transition.id
                    for tid, label in available)
        if valid:
            try:
                return self._serve_change_state(request, response)
            except _rclpy.RCLError as exc:  # not expected once checked; never let it end the node
                reason = ' '.join(str(exc).split())
        else:
            reason = 'valid now: ' + (', '.join(f'{label} ({tid})' for tid, label in available)
                                      or 'none')
        state = self._state_machine.current_state[1]
        asked = transition.label or f'id {transition.id}'
        self.get_logger().warning(f'refused lifecycle transition {asked} in state {state}: '
                                  f'{reason}')
        response.success = False
        return response

    def _on_time_jump(self, jump: TimeJump) -> None:
        self.get_logger().warning(
            f'ROS time jumped back by {-jump.delta.nanoseconds * 1e-9:.3f} s: odometry '
            'stamped before the last accepted one is dropped (out of order) until time passes '
            'it, and commands keep their rate limits')

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        # Odometry has odom_timeout from now to arrive; the limits start from rest.
        self.watchdog.arm(time.monotonic())
        self.core.note_stop(self.now_ns())
        if self.anchor_to_robot:
            self.core.request_anchor()
        self.get_logger().info('activated: commanding motion')
        if self.mode == 'lockstep':
            self._control()  # a step that arrived before activation is answered now
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.send_zero()
        self.get_logger().info('deactivated: zero command sent')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.send_zero()
        return TransitionCallbackReturn.SUCCESS

    def on_exit(self) -> None:
        """Stop the robot: the runner calls this before the node is destroyed."""
        self.active = False
        self.send_zero()
        self.cmd_pub.wait_for_all_acked(timeout=_seconds(0.5))
        self.get_logger().info(f'exit: zero command sent after {self.commands} commands '
                               f'({self.resent_answered} re-sent steps answered again)')

    def destroy_node(self) -> None:
        """Destroy the node and its lifecycle state machine, so that it leaves the graph now.

        rclpy's LifecycleNode.destroy_node leaves the state machine, which owns the lifecycle
        services (get_state, change_state...) and holds the node, to the garbage collector:
        until the object is collected the node and its unanswered services stay in the
        domain, and a reference generator's start_with handshake sees them. The attribute
        goes too: rclpy reads a destroyed state machine without a check (a segfault), a
        missing one raises AttributeError.
        """
        super().destroy_node()
        if hasattr(self, '_state_machine'):
            self._state_machine.destroy_when_not_in_use()
            del self._state_machine

    # -- inputs ----------------------------------------------------------------------------

    def _on_odom(self, data: bytes) -> None:
        try:
            stamp_ns, x, y, qx, qy, qz, qw, _, _ = OdometryCodec.decode(data)
        except CdrError:
            self.core.dropped['odom:malformed'] += 1
            return
        steptrace.trace(steptrace.ODOM, stamp_ns)
        # Realtime: odometry more than odom_timeout behind or ahead of the clock is dropped.
        reason = self.core.accept_odometry(stamp_ns, x, y, (qx, qy, qz, qw), now_ns=self._now())
        if reason == 'resent':
            if self.mode == 'lockstep':
                self._resend(stamp_ns)  # the plant re-sent a step: its answer was late or lost
            return
        if reason:
            self._warn_dropped_odometry(reason, stamp_ns)
            self._report_if_changed()
            return
        if self.watchdog.feed(time.monotonic()):
            self.get_logger().info('odometry is back: resuming')
        reset = self.core.take_reset()
        if reset:
            # A restarted base: this step is zero; with anchor_to_robot the reference is
            # anchored again to where the odometry now puts the robot.
            again = self.anchor_to_robot and self.active
            self.get_logger().warning(reset + ('; anchoring the reference to the robot again'
                                               if again else ''))
            if again:
                self.core.request_anchor()
            self._report_if_changed()
        if self.trigger_on_odom:
            self._control()

    def _on_reference(self, data: bytes) -> None:
        try:
            stamp_ns, x, y, qx, qy, qz, qw, v, omega = OdometryCodec.decode(data)
        except CdrError:
            self.core.dropped['reference:malformed'] += 1
            return
        steptrace.trace(steptrace.REFERENCE_IN, stamp_ns)
        reason = self.core.accept_reference_pose(stamp_ns, x, y, (qx, qy, qz, qw), v, omega,
                                                 now_ns=self._now())
        self._warn_future('reference', reason, stamp_ns)
        if self.mode == 'lockstep' and self.core.completes(stamp_ns):
            self._control()

    def _on_accel(self, data: bytes) -> None:
        try:
            stamp_ns, dv, domega = decode_accel_stamped(data)
        except CdrError:
            self.core.dropped['reference_accel:malformed'] += 1
            return
        reason = self.core.accept_reference_accel(stamp_ns, dv, domega, now_ns=self._now())
        self._warn_future('reference/accel', reason, stamp_ns)
        if self.mode == 'lockstep' and self.core.completes(stamp_ns):
            self._control()

    def _on_reference_path(self, data: bytes) -> None:
        # The end of the current trajectory: its last pose; an empty path ends at its stamp.
        try:
            start_ns, count, end_ns = decode_path_span(data)
            final = decode_path_end(data)
        except ValueError:
            self.core.dropped['reference_path:malformed'] += 1
            return
        if end_ns != self.core.trajectory_end_ns:
            self.get_logger().info(f'trajectory of {count} poses, ending at '
                                   f't = {end_ns * 1e-9:.2f} s')
        self.core.set_trajectory(end_ns, start_ns, final)

    def now_ns(self) -> int:
        """Return the time now: in lockstep the newest odometry stamp (sim time), else the clock.

        In lockstep the plant's odometry carries sim time: every step's odom is stamped like
        its /clock, so the controller needs no TimeSource subscription to /clock for its own
        stamps (diagnostics, the zero at activation, deactivation and exit); see
        docs/time_and_alignment.md.
        """
        if self.mode == 'lockstep':
            odom = self.core.odom
            return odom[0] if odom is not None else 0
        return self.get_clock().now().nanoseconds

    def _now(self) -> int | None:
        """Return the node clock for the stamp checks: realtime only (lockstep stamps are time)."""
        return None if self.mode == 'lockstep' else self.get_clock().now().nanoseconds

    def _warn_dropped_odometry(self, reason: str, stamp_ns: int) -> None:
        """Say why odometry is dropped (throttled): counts alone leave a robot owner guessing."""
        if reason == DropReason.FUTURE:
            self._warn_future('odom', reason, stamp_ns)
            return
        why = drop_hint(reason)
        if reason == DropReason.STALE:
            behind = (self.get_clock().now().nanoseconds - stamp_ns) * 1e-9
            why += f' ({behind:.3f} s behind, odom_timeout = {self.odom_timeout:g} s)'
        self.get_logger().warning(f'odom dropped: {why}', throttle_duration_sec=1.0)

    def _warn_future(self, topic: str, reason: str, stamp_ns: int) -> None:
        if reason == 'future':
            ahead = (stamp_ns - self.get_clock().now().nanoseconds) * 1e-9
            self.get_logger().warning(
                f'{topic} stamped {ahead:.3f} s ahead of the node clock (> odom_timeout = '
                f'{self.odom_timeout:g} s): dropped', throttle_duration_sec=1.0)

    # -- control ---------------------------------------------------------------------------

    def _control(self) -> None:
        if not self.active or self.watchdog.stale:
            return
        stamp = None if self.mode == 'lockstep' else self.get_clock().now().nanoseconds
        step = self.core.compute(stamp)
        if self.core.phase != self._phase_seen:
            self._on_phase_change()
        if step is not None:
            self._send(step)

    def _check_end(self) -> None:
        if not self.active or self.watchdog.stale:
            return
        step = self.core.end_due(self.get_clock().now().nanoseconds)
        if step is not None:
            self._on_phase_change()
            self._send(step)

    def _on_phase_change(self) -> None:
        """Log the end of the trajectory (and a resumption), and report it at once."""
        phase, self._phase_seen = self.core.phase, self.core.phase
        logger = self.get_logger()
        if phase == Phase.TRACK:
            logger.info('a trajectory covers the odometry again: tracking')
        elif phase == Phase.DONE:
            logger.info(f'{self.core.end_message()}; zero hold over: silent until a new '
                        'trajectory')
        elif self.core.end_reason == 'lost':
            logger.warning(self.core.end_message())
        else:
            logger.info(self.core.end_message())
        self._publish_diagnostics()

    def _command(self, v: float, omega: float, stamp_ns: int) -> bytes:
        if self.stamped:
            return self.cmd_codec.encode(stamp_ns, v, omega)
        return encode_twist(v, omega)

    def _send(self, step: ControlStep) -> None:
        self.cmd_pub.publish(self._command(step.v, step.omega, step.stamp_ns))
        steptrace.trace(steptrace.COMMAND, step.stamp_ns)
        self.commands += 1
        if self.publish_state and step.phase == Phase.TRACK:
            if self._state_due == 0:
                self._state_due = self.state_every - 1
                self._publish_state(step)
            else:
                self._state_due -= 1
        self._report_if_changed()

    def _publish_state(self, step: ControlStep) -> None:
        core, law = self.core, step.law
        odom_stamp = core.odom[0] if core.odom else step.stamp_ns
        self.error_pub.publish(self.error_codec.encode(odom_stamp, law.e_x, law.e_y,
                                                       law.e_theta))
        self.state_pub.publish(self.state_codec.encode_values(*state_row(
            odom_stamp, step, core.monitor, self.gate.published, core.dropped_total)))

    def _resend(self, stamp_ns: int) -> None:
        """Answer a re-sent step: the cached command, or the first one if none went out."""
        last = self.core.last_step
        self.get_logger().info(
            f'lockstep: step at t = {stamp_ns * 1e-9:.3f} s re-sent by the plant '
            f'({self.core.resent} so far)', throttle_duration_sec=1.0)
        answer = resent_answer(stamp_ns, last.stamp_ns if last is not None else None,
                               active=self.active, stamped=self.stamped)
        if answer is Resent.REPEAT and last is not None:
            self.cmd_pub.publish(self._command(last.v, last.omega, stamp_ns))
            self.resent_answered += 1
        elif answer is Resent.COMPUTE:
            self._control()  # e.g. the step came before activation: it is answered now

    def send_zero(self) -> None:
        """Publish a zero command, stamped now."""
        now = self.now_ns()
        self.cmd_pub.publish(self._command(0.0, 0.0, now))
        self.core.note_stop(now)

    def _watchdog(self) -> None:
        if not self.active:
            return
        expiry = self.watchdog.check(time.monotonic(), have_odometry=self.core.odom is not None)
        if expiry is None:
            return
        if expiry.failure:
            self.get_logger().error(expiry.announcement)
        elif expiry.announcement:
            self.get_logger().warning(expiry.announcement)
        self.send_zero()
        self._report_if_changed()

    # -- parameters ------------------------------------------------------------------------

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate an update before rclpy stores it (core.params.updates)."""
        reason = controller_update_refusal(self.law, self.core.gains, params,
                                           period=self.core.period)
        return SetParametersResult(successful=reason is None, reason=reason or '')

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """Apply an update that rclpy has stored, after _on_set_parameters accepted it."""
        update = controller_update(self.law, self.core.gains, params)
        new = update.gains
        if new is not None:
            self.core.set_gains(new)
            stability = self.core.sampled_stability()
            if stability is not None and stability.caution:
                self.get_logger().warning(f'the sampled loop rings: {stability.describe()}')
            named = ', '.join(f'{n} = {v:g}' for n, v in zip(type(new).names, new.values()))
            bounds = self.core.monitor.bounds
            self.get_logger().info(
                f'gains changed to {named}; ' + (f'bounds recomputed (s = {bounds.s:.3f})'
                                                  if bounds else 'no bounds apply'))
        if update.odom_timeout is not None:
            self.odom_timeout = self.core.stamp_tolerance = update.odom_timeout
            self.watchdog.timeout = update.odom_timeout

    # -- diagnostics -----------------------------------------------------------------------

    def status(self) -> MonitorStatus:
        """Return the monitor's current status."""
        return self.core.status(stale=self.watchdog.stale)

    def _report_if_changed(self) -> None:
        """Publish the status when its level changed (every step; core.controller.status_gate)."""
        key = level_key(self.core, self.watchdog.stale)
        if not self.gate.needs_status(key):
            return
        status = self.status()
        if self.gate.computed(key, status.level):
            self._publish_diagnostics(status)

    def _publish_diagnostics(self, status: MonitorStatus | None = None) -> None:
        status = status or self.status()
        self.gate.published = status.level
        values = key_values({**status.values, 'active': str(self.active)})
        self.diag_pub.publish(make_array(
            [make_status(self, 'bound monitor', bytes([status.level]), status.message, values)],
            ns_to_time(self.now_ns())))
        if status.level == ERROR:
            self.get_logger().error(status.message, throttle_duration_sec=1.0)


def _seconds(value: float) -> Any:
    from rclpy.duration import Duration

    return Duration(seconds=value)


def main(args: Sequence[str] | None = None) -> int:
    """Run the tracking_controller node."""
    return run_node(TrackingController, args)

