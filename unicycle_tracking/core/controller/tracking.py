"""The tracking controller without ROS: input checks, reference alignment, law, limits, monitor.

The tracking_controller node converts messages to these calls and the results back to
messages; everything it decides is decided here, so it is tested without rclpy.

Inputs are checked in this order, and a rejected message is counted by reason
(core.controller.drops.DropReason, worded there for people) and dropped:
`non_finite` (NaN or Inf anywhere), `quaternion` (norm off 1 by more than 1e-3),
`future` (stamped more than `stamp_tolerance` ahead of the node clock; otherwise one message
stamped far ahead would make every later one out of order), `stale` (odometry stamped more
than `stamp_tolerance` behind it), `duplicate` (stamp equal to the last accepted one,
different content), `out_of_order` (older stamp). The clock checks apply when the caller
passes `now_ns` (the node does in realtime; in lockstep the stamps are the sim time itself).
An odometry message identical to the last accepted one is not an input error: it is a
re-sent lockstep step (the plant repeats a step whose answer did not come), counted as
`resent` and answered again, never counted as dropped.

The law is the one the gains belong to (core/law/registry.py): the cascade law is called directly
(the hot path), a baseline through the registry; the bound monitor covers the cascade only.
With `slip_compensation: icr` the cascade law is core.law.slip's, for a base whose centre of
rotation lies off base_link, with that centre estimated from the odometry while tracking.

Past the end of the trajectory the controller stops or holds the final pose
(core.controller.ending); `set_trajectory` tells it where the current trajectory ends.
"""

from __future__ import annotations

from collections import Counter, deque
import math
from math import isfinite
from typing import NamedTuple

from ..errors import ConfigError
from ..geometry import anchored_pose, quaternion_yaw
from ..law.alpha_dot import AlphaDotConfig, MeasuredAlphaRate
from ..law.bounds import DEFAULT_Q1_FACTOR
from ..law.cascade import Gains, LawOutput, cascade_law, tracking_error
from ..law.registry import LawGains, evaluate_law
from ..law.sampling import SampledStability, check_sampled_stability, sampled_stability
from ..law.slip import IcrEstimator, SlipConfig, slip_law
from ..limits import CommandLimits
from ..reference.alignment import MAX_EXTRAPOLATION, ReferenceBuffer
from ..reference.envelope import Envelope
from ..reference.profile import ReferenceSample
from .drops import DropReason
from .ending import EndConfig, Phase, hold_command, turn_command
from .monitor import OK, WARN, BoundMonitor, MonitorStatus
from .status_keys import COMMAND_STAMP, DROPPED_PREFIX, NO_STAMP, ODOM_STAMP, REFERENCE_STAMP

__all__ = ['ControlStep', 'TrackingCore']

# The rate limits act over one control period: the median of the last LIMIT_INTERVALS
# intervals between commands, the configured period (LIMIT_PERIOD_DEFAULT, s, if none) before
# the first (TrackingCore._limit).
LIMIT_INTERVALS = 5
LIMIT_PERIOD_DEFAULT = 0.02
# A trajectory whose last reference speed is at most REST_FACTOR x trajectory.v_min ends at
# rest, as a planner's does (played to its end at v_min, 0.05 m/s by default): there the
# speed is capped on the arrival and the stop first turns the robot to the final heading
# (core.controller.ending). One cut off at speed (a scenario's duration) stops at once.
REST_FACTOR = 1.5
# The arrival at the final pose of such a trajectory (TrackingCore._arrive): within this
# long of its end, v is capped by sqrt(2 a d), a = limits.accel_max or ARRIVAL_ACCEL (m/s^2).
ARRIVAL_WINDOW_NS = 1_000_000_000
ARRIVAL_ACCEL = 0.5
# An odometry reset (TrackingCore._check_reset): a move beyond RESET_SLACK times the commanded
# motion plus odom_reset_distance, or a turn beyond it plus RESET_ANGLE (rad).
RESET_SLACK = 1.5
RESET_ANGLE = 0.8


class ControlStep(NamedTuple):
    """One control decision: the command to send and what it came from.

    phase is core.controller.ending.Phase: 'track' (law is the cascade law's output), 'hold' (law
    holds the error to the final pose in e_x, e_y, e_theta, NaN elsewhere) or 'stop' (zero; law is
    all NaN).
    """

    stamp_ns: int
    v: float
    omega: float
    law: LawOutput
    saturated: str
    phase: str = Phase.TRACK


_NAN = math.nan
_NO_LAW = LawOutput(0.0, 0.0, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, False)


class TrackingCore:
    """State of the controller: last odometry, recent references, the monitor and counters."""

    def __init__(
        self,
        gains: LawGains,
        envelope: Envelope,
        *,
        q1_factor: float = DEFAULT_Q1_FACTOR,
        limits: CommandLimits | None = None,
        exact_alignment: bool = False,
        max_extrapolation: float = MAX_EXTRAPOLATION,
        stamp_tolerance: float = math.inf,
        alpha_dot: AlphaDotConfig | None = None,
        omega_scale: float = 1.0,
        slip: SlipConfig | None = None,
        end: EndConfig | None = None,
        reference_timeout: float = 0.5,
        control_period: float | None = None,
        v_min: float = 0.05,
        odom_reset_distance: float = 0.0,
    ) -> None:
        self.gains = gains
        # A pose change this much (m) beyond what the commands explain is a reset (0: off).
        self.odom_reset_distance = odom_reset_distance
        self.odom_resets = 0
        self.reset_pending = ''  # the last reset, said once (take_reset), '' if none
        self._reset_pending_step = False  # the next step is the reset's zero command
        # Seconds a stamp may lie ahead of (or, for odometry, behind) the clock passed in.
        self.stamp_tolerance = stamp_tolerance
        self.limits = limits or CommandLimits()  # the property below keeps _limited with it
        self.end = end or EndConfig()
        self.monitor = BoundMonitor(gains, envelope, q1_factor=q1_factor)
        self.references = ReferenceBuffer(max_extrapolation=max_extrapolation)
        self.exact_alignment = exact_alignment
        self.dropped: Counter[str] = Counter()
        self.resent = 0  # identical repeats of the last odometry (re-sent lockstep steps)
        self.odom: tuple[int, float, float, float] | None = None
        self._odom_raw: tuple[float, ...] | None = None  # the accepted pose as received
        self.last_step: ControlStep | None = None
        # The latest intervals between commands (s): the control period of the rate limits.
        self._intervals: deque[float] = deque(maxlen=LIMIT_INTERVALS)
        # The period the rate limits assume before any interval was seen: the loop's own
        # (dt in lockstep, 1 / control_rate on a timer), else LIMIT_PERIOD_DEFAULT.
        self.control_period = LIMIT_PERIOD_DEFAULT if control_period is None \
            else float(control_period)
        if not (math.isfinite(self.control_period) and self.control_period > 0.0):
            raise ConfigError(f'control_period must be finite and > 0, got {control_period!r}')
        # The last command sent, (stamp_ns, v, omega): the base of the rate limits.
        self.sent: tuple[int, float, float] | None = None
        self._last_odom_used: int | None = None
        self.saturated_time = 0.0
        # The first reference sample's stamp: messages give times from it (t = 0 where the
        # reference starts), not since the clock's epoch; the key-values keep stamps in ns.
        self.time_origin_ns: int | None = None
        # Commands stamped before the last one (the clock jumped back), and the last jump (s).
        self.time_jumps = 0
        self.last_time_jump = 0.0
        self._pending_pose: dict[int, tuple[float, float, float, float, float]] = {}
        self._pending_accel: dict[int, tuple[float, float]] = {}
        self._last_ref_stamp: int | None = None
        self._anchor_pending = False
        self.anchor: tuple[float, float, float, float, float] | None = None
        # The anchor's sample stamp, and from where on (a later trajectory) it no longer applies.
        self._anchor_stamp: int | None = None
        self._anchor_until: int | None = None
        self._newest_start: int | None = None
        self._reference_timeout_ns = round(max(reference_timeout, max_extrapolation) * 1e9)
        # The end of the trajectory (core.controller.ending): where it ends (None: not announced),
        # the phase, and when the end was reached and the stop commanded (stamps, ns).
        self.trajectory_end_ns: int | None = None
        self.phase = Phase.TRACK
        self.end_reason = ''
        self.ended_ns: int | None = None
        self.stopped_ns: int | None = None
        self._phase_since = 0
        self._goal: tuple[float, float, float] | None = None
        # stop: turning in place to the final heading (core.controller.ending)
        self._turning = False
        self.final_pose: tuple[float, float, float] | None = None  # set_trajectory
        # Slower than this (m/s) at its end, a trajectory ends at rest (REST_FACTOR).
        if not (math.isfinite(v_min) and v_min > 0.0):
            raise ConfigError(f'trajectory.v_min must be finite and > 0, got {v_min!r}')
        self.rest_speed = REST_FACTOR * v_min
        # alpha_dot: measured replaces the analytic alpha' (core.law.alpha_dot); None: analytic.
        self.alpha_rate = MeasuredAlphaRate(alpha_dot) if alpha_dot is not None and \
            alpha_dot.mode == 'measured' else None
        if not (math.isfinite(omega_scale) and omega_scale > 0.0):
            raise ConfigError(f'omega_scale must be finite and > 0, got {omega_scale!r}')
        self.omega_scale = float(omega_scale)  # command = law's omega x omega_scale
        # slip_compensation: icr plans for the base's lateral slip (core.law.slip); None: off.
        # Its estimate restarts with a new anchor or a replacing trajectory.
        self.slip = IcrEstimator(slip) if slip is not None and slip.mode == 'icr' else None
        if self.slip is not None and not isinstance(gains, Gains):
            raise ConfigError(f'slip_compensation: icr applies to the cascade law only, not '
                              f'to {gains.law}')

    # -- configuration -------------------------------------------------------------------

    @property
    def limits(self) -> CommandLimits:
        """The limits applied after the law."""
        return self._limits

    @limits.setter
    def limits(self, limits: CommandLimits) -> None:
        self._limits = limits
        self._limited = limits.active  # checked every step: computed once here

    def request_anchor(self) -> None:
        """Anchor the reference to the robot from the next reference sample on.

        That sample is mapped onto the robot's latest pose, and every later sample by the
        same rigid motion of the plane, until a trajectory that starts after it takes over
        (see set_trajectory): trajectories received later are in the odometry frame as sent.
        Until odometry has arrived, reference samples are not buffered.
        """
        self._anchor_pending = True
        self.anchor = None
        self._anchor_stamp = self._anchor_until = None
        self.references.clear()
        if self.alpha_rate is not None:
            self.alpha_rate.reset()
        if self.slip is not None:
            self.slip.reset()

    def _anchored(self, stamp_ns: int, x: float, y: float, theta: float
                  ) -> tuple[float, float, float] | None:
        if self._anchor_pending:
            if self.odom is None:
                return None
            _, robot_x, robot_y, robot_theta = self.odom
            self.anchor = (robot_theta - theta, x, y, robot_x, robot_y)
            self._anchor_pending = False
            self._anchor_stamp = stamp_ns
            self._cut_anchor()
        if self.anchor is None or (self._anchor_until is not None
                                   and stamp_ns >= self._anchor_until):
            return x, y, theta
        return anchored_pose(self.anchor, x, y, theta)

    def set_gains(self, gains: LawGains) -> None:
        """Switch to new gains of the same law; the bounds are recomputed.

        Cascade gains whose sampled loop is unstable at the control period (core.law.sampling:
        k_e·dt or k_mu·dt of 2 or more) are refused with ConfigError; the old ones stay.
        """
        if gains.law != self.gains.law:
            raise ConfigError(f'the controller runs {self.gains.law}; it cannot switch to '
                              f'{gains.law} gains')
        if isinstance(gains, Gains):
            check_sampled_stability(gains.k_e, gains.k_mu, self._period())
        self.gains = gains
        self.monitor.set_gains(gains)
        if self.alpha_rate is not None:
            self.alpha_rate.reset()  # alpha steps with k_e: not motion

    def set_trajectory(self, end_ns: int | None, newest_start_ns: int | None = None,
                       final: tuple[float, float, float] | None = None) -> None:
        """Take the end stamp of the current trajectory (None: not announced).

        newest_start_ns: where the newest trajectory in it starts (reference_path's stamp);
        one that starts after the anchor was set is not anchored (see request_anchor).
        final: its final pose (reference_path's last pose), for the arrival (see _arrive).
        A new newest start (a trajectory that replaces the playing one) restarts the slip
        compensation's estimate.
        """
        self.trajectory_end_ns = end_ns
        self.final_pose = final
        if newest_start_ns is not None:
            if self.slip is not None and self._newest_start is not None \
                    and newest_start_ns != self._newest_start:
                # A trajectory replaced the playing one: the estimate restarts, and with it
                # the slip-corrected alpha steps (by the side-slip angle), which is no motion.
                self.slip.reset()
                if self.alpha_rate is not None:
                    self.alpha_rate.reset()
            self._newest_start = newest_start_ns
            self._cut_anchor()

    def _cut_anchor(self) -> None:
        start, anchored = self._newest_start, self._anchor_stamp
        if self.anchor is None or start is None or anchored is None or start <= anchored:
            return
        self._anchor_until = start if self._anchor_until is None else \
            min(self._anchor_until, start)

    # -- inputs ----------------------------------------------------------------------------

    def _check_order(self, stamp_ns: int, last: int | None) -> str:
        if last is None or stamp_ns > last:
            return ''
        return DropReason.DUPLICATE if stamp_ns == last else DropReason.OUT_OF_ORDER

    def _check_clock(self, stamp_ns: int, now_ns: int | None, *, stale: bool) -> str:
        if now_ns is None:
            return ''
        ahead = (stamp_ns - now_ns) * 1e-9
        if ahead > self.stamp_tolerance:
            return DropReason.FUTURE
        return DropReason.STALE if stale and -ahead > self.stamp_tolerance else ''

    def _reject(self, kind: str, reason: str) -> str:
        """Count a dropped `kind` message under '<kind>:<reason>'; return the reason."""
        self.dropped[f'{kind}:{reason}'] += 1
        return reason

    def accept_odometry(self, stamp_ns: int, x: float, y: float,
                        quaternion: tuple[float, float, float, float], *,
                        now_ns: int | None = None) -> str:
        """Take a robot pose; return '' if accepted, else the reason it was dropped.

        An exact repeat of the last accepted pose (same stamp, same values) returns 'resent'
        and counts under `resent`, not as dropped: the caller answers it again.
        """
        qx, qy, qz, qw = quaternion
        if not (isfinite(x) and isfinite(y) and isfinite(qx) and isfinite(qy) and isfinite(qz)
                and isfinite(qw)):
            return self._reject('odom', DropReason.NON_FINITE)
        theta = quaternion_yaw(qx, qy, qz, qw)
        if theta is None:
            return self._reject('odom', DropReason.QUATERNION)
        reason = (self._check_clock(stamp_ns, now_ns, stale=True)
                  or self._check_order(stamp_ns, self.odom[0] if self.odom else None))
        if reason == DropReason.DUPLICATE and self._odom_raw == (x, y, *quaternion):
            self.resent += 1
            return 'resent'
        if reason:
            return self._reject('odom', reason)
        if self.odom is not None and self.odom_reset_distance > 0.0:
            self._check_reset(self.odom, stamp_ns, x, y, theta)
        self.odom = (stamp_ns, x, y, theta)
        self._odom_raw = (x, y, *quaternion)
        return ''

    def _check_reset(self, last: tuple[int, float, float, float], stamp_ns: int, x: float,
                     y: float, theta: float) -> None:
        """Flag an odometry reset: a pose jump the commanded motion cannot explain.

        Between two odometry samples dt apart the robot moves at most about |v| dt and turns
        |omega| dt for the last command (v, omega); a base that restarted (a respawned
        driver's odometry starts at the origin again) jumps by far more. RESET_SLACK times
        the commanded motion plus odom_reset_distance (m), or plus RESET_ANGLE (rad) in
        heading, is allowed.
        """
        dt = max(0.0, (stamp_ns - last[0]) * 1e-9)
        v, omega = (abs(self.sent[1]), abs(self.sent[2])) if self.sent else (0.0, 0.0)
        moved = math.hypot(x - last[1], y - last[2])
        turned = abs(math.remainder(theta - last[3], math.tau))
        if moved <= RESET_SLACK * v * dt + self.odom_reset_distance \
                and turned <= RESET_SLACK * omega * dt + RESET_ANGLE:
            return
        self.odom_resets += 1
        self.reset_pending = (
            f'odometry jumped by {moved:.3f} m and {turned:.3f} rad in {dt:.3f} s, more than '
            f'the commands explain (v = {v:.3f} m/s, omega = {omega:.3f} rad/s): a reset '
            'odometry (a restarted base?); stopping')
        self._reset_pending_step = True
        if self.alpha_rate is not None:
            self.alpha_rate.reset()
        if self.slip is not None:
            self.slip.reset()

    def take_reset(self) -> str:
        """Return the last odometry reset's description once ('' if none since the last call)."""
        said, self.reset_pending = self.reset_pending, ''
        return said

    def accept_reference_pose(self, stamp_ns: int, x: float, y: float,
                              quaternion: tuple[float, float, float, float],
                              v: float, omega: float, *, now_ns: int | None = None) -> str:
        """Take a reference pose and twist; it joins the buffer with its accelerations."""
        qx, qy, qz, qw = quaternion
        if not (isfinite(x) and isfinite(y) and isfinite(v) and isfinite(omega)
                and isfinite(qx) and isfinite(qy) and isfinite(qz) and isfinite(qw)):
            return self._reject('reference', DropReason.NON_FINITE)
        theta = quaternion_yaw(qx, qy, qz, qw)
        if theta is None:
            return self._reject('reference', DropReason.QUATERNION)
        reason = (self._check_clock(stamp_ns, now_ns, stale=False)
                  or self._check_order(stamp_ns, self._last_ref_stamp))
        if reason:
            return self._reject('reference', reason)
        anchored = self._anchored(stamp_ns, x, y, theta)
        if anchored is None:
            return ''  # waiting for odometry to anchor to; not an input error
        x, y, theta = anchored
        self._pending_pose[stamp_ns] = (x, y, theta, v, omega)
        self._assemble(stamp_ns)
        return ''

    def accept_reference_accel(self, stamp_ns: int, dv: float, domega: float, *,
                               now_ns: int | None = None) -> str:
        """Take the reference's (v_r', omega_r') for a stamp."""
        if not (math.isfinite(dv) and math.isfinite(domega)):
            return self._reject('reference_accel', DropReason.NON_FINITE)
        reason = (self._check_clock(stamp_ns, now_ns, stale=False)
                  or self._check_order(stamp_ns, self._last_ref_stamp))
        if reason:
            return self._reject('reference_accel', reason)
        self._pending_accel[stamp_ns] = (dv, domega)
        self._assemble(stamp_ns)
        return ''

    def _assemble(self, stamp_ns: int) -> None:
        if stamp_ns not in self._pending_pose or stamp_ns not in self._pending_accel:
            if len(self._pending_pose) + len(self._pending_accel) > 64:
                self._prune(stamp_ns)
            return
        x, y, theta, v, omega = self._pending_pose.pop(stamp_ns)
        dv, domega = self._pending_accel.pop(stamp_ns)
        self.references.add(stamp_ns, ReferenceSample(stamp_ns * 1e-9, x, y, theta, v, omega,
                                                      dv, domega))
        self._last_ref_stamp = stamp_ns
        if self.time_origin_ns is None:
            self.time_origin_ns = stamp_ns
        self._prune(stamp_ns)

    def _prune(self, newest: int) -> None:
        """Forget half-received samples older than the newest complete one."""
        for pending in (self._pending_pose, self._pending_accel):
            if pending:  # usually empty: each sample is popped when it is complete
                for stamp in [s for s in pending if s < newest]:
                    del pending[stamp]

    def completes(self, stamp_ns: int) -> bool:
        """Whether the reference sample of stamp_ns is complete and answers the latest odometry.

        That is: the odometry of exactly that stamp is in and has no command yet. In exact
        alignment (lockstep) only then can a reference sample's arrival make compute() return
        a step, so the node calls it then and not on every half of a sample.
        """
        odom = self.odom
        return (odom is not None and odom[0] == stamp_ns and self._last_ref_stamp == stamp_ns
                and self._last_odom_used != stamp_ns)

    # -- control -----------------------------------------------------------------------------

    def compute(self, stamp_ns: int | None = None) -> ControlStep | None:
        """Evaluate the law for the latest odometry and the reference at its stamp.

        Returns None when there is no odometry yet, no reference at that stamp, or the step
        for this odometry stamp was already computed. `stamp_ns` stamps the command (the
        odometry's stamp when None, as lockstep needs). Past the end of the trajectory the
        step is the end behaviour's (see core.controller.ending), and None once its zero hold is
        over.
        """
        if self.odom is None:
            return None
        odom_stamp, x, y, theta = self.odom
        if self._last_odom_used == odom_stamp:
            return None
        command_stamp = odom_stamp if stamp_ns is None else stamp_ns
        if self.phase != Phase.TRACK and odom_stamp <= self._phase_since:
            return None  # odometry from before the end was noticed (end_due)
        ended = self._end_reason(odom_stamp)
        if ended:
            return self._end_step(odom_stamp, command_stamp, ended, odom_stamp)
        end = self.trajectory_end_ns
        if end is not None and command_stamp > end and self.phase == Phase.TRACK:
            # Realtime: the odometry is from before the announced end but the command would
            # go out after it (a late delivery). No tracking command is stamped past the end:
            # this is the end behaviour's first step, as end_due's between messages.
            return self._end_step(command_stamp, command_stamp, 'complete', odom_stamp)
        if self._reset_pending_step:
            # An odometry reset: this step is zero; the next one tracks from the new pose
            # (re-anchored, if the caller asks for it: request_anchor).
            self._reset_pending_step = False
            return self._step(ControlStep(command_stamp, 0.0, 0.0, _NO_LAW, 'odometry reset',
                                          Phase.STOP), odom_stamp)
        ref = self.references.at(odom_stamp, exact=self.exact_alignment)
        if ref is None:
            return None
        if self.phase != Phase.TRACK:
            self._resume()
        e_x, e_y, e_theta = tracking_error(x, y, theta, ref.x, ref.y, ref.theta)
        gains = self.gains
        if isinstance(gains, Gains):
            if self.slip is None:
                out = cascade_law(e_x, e_y, e_theta, ref.v, ref.omega, ref.dv, ref.domega,
                                  gains.k_e, gains.k_mu)
            else:
                self.slip.update(odom_stamp, x, y, theta, ref.omega)
                out = slip_law(e_x, e_y, e_theta, ref.v, ref.omega, ref.dv, ref.domega,
                               gains.k_e, gains.k_mu, self.slip.lateral_velocity(ref.omega))
            if self.alpha_rate is not None:  # alpha' is the cascade law's
                out = self.alpha_rate.apply(odom_stamp, out, ref.omega, gains.k_mu)
        else:
            out = evaluate_law(gains, e_x, e_y, e_theta, ref.v, ref.omega, ref.dv,
                               ref.domega)
        self.monitor.update(self.since_origin(round(ref.t * 1e9)), out, ref.v)
        v, omega, saturated = out.v, out.omega * self.omega_scale, ''
        if not (math.isfinite(v) and math.isfinite(omega)):
            self.dropped[f'output:{DropReason.NON_FINITE}'] += 1
            v, omega, saturated = 0.0, 0.0, 'non-finite law output replaced by zero'
        else:
            if self.final_pose is not None and end is not None and ref.v <= self.rest_speed \
                    and end - odom_stamp <= ARRIVAL_WINDOW_NS:
                v, saturated = self._arrive(v, x, y)
            if self._limited:
                v, omega, limited = self._limit(v, omega, command_stamp)
                saturated = ','.join(s for s in (saturated, limited) if s)
        return self._step(ControlStep(command_stamp, v, omega, out, saturated), odom_stamp)

    def _arrive(self, v: float, x: float, y: float) -> tuple[float, str]:
        """Cap v on the arrival at the final pose of a trajectory that ends at rest.

        The reference arrives at its final pose at v_min; a robot ahead of it (a base that
        lags its commands leads the reference while it slows down: a v' tau / k_e lead for a
        response time tau) would pass that pose by the lead and stop beyond it. So in the
        last ARRIVAL_WINDOW_NS of such a trajectory, v <= sqrt(2 a d), d the distance left
        to the final pose along its heading and a = limits.accel_max (ARRIVAL_ACCEL without
        a limit): the speed from which the robot can still stop there; past it, v = 0.
        """
        final = self._final()
        assert final is not None
        gx, gy, gtheta = final
        left = (gx - x) * math.cos(gtheta) + (gy - y) * math.sin(gtheta)
        accel = self.limits.accel_max if math.isfinite(self.limits.accel_max) \
            else ARRIVAL_ACCEL
        cap = math.sqrt(2.0 * accel * left) if left > 0.0 else 0.0
        return (cap, 'arrival') if v > cap else (v, '')

    def _final(self) -> tuple[float, float, float] | None:
        """Return the final pose as tracked: through the anchor where it applies at the end."""
        final, end = self.final_pose, self.trajectory_end_ns
        if final is None or self.anchor is None or end is None or \
                (self._anchor_until is not None and end >= self._anchor_until):
            return final
        return anchored_pose(self.anchor, *final)

    def _limit(self, v: float, omega: float, command_stamp: int) -> tuple[float, float, str]:
        """Apply the limits; the rate limits over at most one control period (see below).

        The change a command may make is accel_max (alpha_max) times the time since the last
        command, but at most one control period: the median of the last LIMIT_INTERVALS
        intervals between commands (control_period before there are any). After a pause in
        commanding (waiting for the reference after activation, a new trajectory after the
        end, a stall) the robot has held its last command, zero, all along: the pause is no
        time in which it could have accelerated. The period only ever shortens the time
        (never beyond the actual interval), so it need only bound a regular interval: a
        burst of commands a stall queued (far shorter intervals) is not recorded in it.

        A command stamped before the last one (the clock jumped back: sim time restarted, a
        stepped system clock) is limited over one period too, and counted in time_jumps: the
        negative interval must not switch the rate limits off.
        """
        previous = None
        dt = 0.0
        if self.sent is not None:
            previous = (self.sent[1], self.sent[2])
            period = self._period()
            dt = min((command_stamp - self.sent[0]) * 1e-9, period)
            if dt < 0.0:
                self.time_jumps += 1
                self.last_time_jump = dt
                dt = period
        v, omega, saturated = self.limits.apply(v, omega, previous, dt)
        if saturated and previous is not None:
            self.saturated_time += max(0.0, dt)
        return v, omega, saturated

    def sampled_stability(self) -> SampledStability | None:
        """Return k_e·dt and k_mu·dt of cascade gains at the current control period."""
        gains = self.gains
        if not isinstance(gains, Gains):
            return None
        return sampled_stability(gains.k_e, gains.k_mu, self._period())

    @property
    def period(self) -> float:
        """Return the control period (s): the median of the last intervals between commands."""
        return self._period()

    def _period(self) -> float:
        intervals = self._intervals
        return sorted(intervals)[len(intervals) // 2] if intervals else self.control_period

    def _step(self, step: ControlStep, odom_stamp: int | None) -> ControlStep:
        last = self.last_step
        if last is not None and step.stamp_ns > last.stamp_ns:
            interval = (step.stamp_ns - last.stamp_ns) * 1e-9
            if interval >= 0.25 * self._period():  # not a burst after a stall
                self._intervals.append(interval)
        self.last_step = step
        self.sent = (step.stamp_ns, step.v, step.omega)
        if odom_stamp is not None:
            self._last_odom_used = odom_stamp
        return step

    def end_due(self, now_ns: int) -> ControlStep | None:
        """Return the end behaviour's first step if the announced end has passed by now_ns.

        Free-running, the controller calls this between odometry messages (every few ms), so
        that it stops at the end itself rather than at the next odometry past it.
        """
        end = self.trajectory_end_ns
        if self.phase != Phase.TRACK or end is None or now_ns <= end or self.odom is None:
            return None
        return self._end_step(now_ns, now_ns, 'complete', None)

    # -- the end of the trajectory (core.controller.ending) ---------------------------------------

    def _end_reason(self, odom_stamp: int) -> str:
        """Return 'complete' or 'lost' if the trajectory has ended at odom_stamp, else ''."""
        end = self.trajectory_end_ns
        if end is not None and odom_stamp > end:
            return 'complete'
        latest = self.references.latest_stamp
        if not self.exact_alignment and latest is not None \
                and odom_stamp - latest > self._reference_timeout_ns:
            return 'lost'
        return ''

    def _end_step(self, at_ns: int, command_stamp: int, reason: str,
                  odom_stamp: int | None) -> ControlStep | None:
        """Decide the step past the end at time at_ns (the odometry's stamp, or now)."""
        if self.phase == Phase.TRACK:
            latest = self.references.latest_stamp
            self.end_reason = reason
            self.ended_ns = self.trajectory_end_ns if reason == 'complete' else latest
            self._phase_since = at_ns
            self._goal = None
            last = self.references.at(latest) if latest is not None else None
            # Holding regulates with the cascade law's gains; a baseline law stops instead.
            if self.end.behavior == 'hold' and last is not None and self.odom is not None \
                    and isinstance(self.gains, Gains):
                self.phase = Phase.HOLD
                self._goal = (last.x, last.y, last.theta)
            else:
                self.phase = Phase.STOP
                # A normal end: turn to the final heading first if the robot misses it.
                self._turning = (reason == 'complete' and last is not None
                                 and last.v <= self.rest_speed
                                 and self.odom is not None and isinstance(self.gains, Gains)
                                 and self.end.yaw_tolerance > 0.0
                                 and abs(turn_command(self.odom[3], last.theta, 1.0)[0])
                                 > self.end.yaw_tolerance)
                if self._turning and last is not None:
                    self._goal = (last.x, last.y, last.theta)
        if self.phase == Phase.HOLD and \
                (at_ns - self._phase_since) * 1e-9 >= self.end.hold_time:
            self.phase, self._phase_since = Phase.STOP, at_ns
        if self.phase == Phase.STOP and self.stopped_ns is not None \
                and (at_ns - max(self._phase_since, self.stopped_ns)) * 1e-9 \
                > self.end.zero_time:
            self.phase = Phase.DONE
        if self.phase == Phase.DONE:
            return None
        gains = self.gains
        if self.phase == Phase.HOLD and self._goal is not None and self.odom is not None \
                and isinstance(gains, Gains):
            _, x, y, theta = self.odom
            v, omega, e_x, e_y, e_theta = hold_command(x, y, theta, self._goal,
                                                       gains.k_e, gains.k_mu)
            law = _NO_LAW._replace(v=v, omega=omega, e_x=e_x, e_y=e_y, e_theta=e_theta)
            saturated = ''
            if self._limited:
                v, omega, saturated = self._limit(v, omega, command_stamp)
            return self._step(ControlStep(command_stamp, v, omega, law, saturated, Phase.HOLD),
                              odom_stamp)
        v = omega = 0.0
        saturated = ''
        law = _NO_LAW
        if self._turning and self._goal is not None and self.odom is not None \
                and isinstance(gains, Gains):
            e_theta, turn = turn_command(self.odom[3], self._goal[2], gains.k_mu)
            if abs(e_theta) <= 0.5 * self.end.yaw_tolerance or \
                    (at_ns - self._phase_since) * 1e-9 >= self.end.hold_time:
                self._turning = False
            else:
                omega = turn
                law = _NO_LAW._replace(omega=turn, e_theta=e_theta)
        if self._limited and self.end_reason == 'complete':
            # The end of a trajectory is a normal stop: within the rate limits, like every
            # other command (a lost reference stops at once).
            v, omega, saturated = self._limit(v, omega, command_stamp)
        if self.stopped_ns is None and v == 0.0 and omega == 0.0:
            self.stopped_ns = command_stamp
        return self._step(ControlStep(command_stamp, v, omega, law, saturated, Phase.STOP),
                          odom_stamp)

    def _resume(self) -> None:
        """Track again (a trajectory covers the odometry); check its start anew."""
        self.phase = Phase.TRACK
        self.end_reason = ''
        self.ended_ns = self.stopped_ns = None
        self._goal = None
        self._turning = False
        self.monitor.start = None

    def note_stop(self, stamp_ns: int) -> None:
        """Record that a zero command went out (activation, watchdog, deactivation).

        The rate limits then start from rest: the next command is limited relative to zero.
        """
        self.sent = (stamp_ns, 0.0, 0.0)

    @property
    def dropped_total(self) -> int:
        """Return how many input messages were dropped, all reasons together."""
        return sum(self.dropped.values())

    def status(self, *, stale: str = '') -> MonitorStatus:
        """Return the monitor's status with this controller's counters."""
        saturated = self.last_step.saturated if self.last_step else ''
        status = self.monitor.status(stale=stale, dropped=self.dropped_total, saturated=saturated)
        status.values.update({DROPPED_PREFIX + k: str(n) for k, n in sorted(self.dropped.items())})
        status.values['saturated_time'] = f'{self.saturated_time:.3f}'
        status.values['resent'] = str(self.resent)
        if self.odom_resets:
            status.values['odom_resets'] = str(self.odom_resets)
        if self.time_jumps:
            status.values['time_jumps'] = str(self.time_jumps)
            status.values['last_time_jump'] = f'{self.last_time_jump:.3f}'
        if self.slip is not None:  # the estimated centre of rotation ahead of base_link (m)
            status.values['slip_icr'] = f'{self.slip.icr:.4f}'
        # The stamps this controller has reached (ns; -1: none yet), so that a stalled
        # lockstep run can tell which peer did not answer (core.run_diagnosis).
        status.values[ODOM_STAMP] = str(self.odom[0] if self.odom else NO_STAMP)
        status.values[REFERENCE_STAMP] = str(
            NO_STAMP if self._last_ref_stamp is None else self._last_ref_stamp)
        status.values[COMMAND_STAMP] = str(
            self.last_step.stamp_ns if self.last_step else NO_STAMP)
        status.values['phase'] = self.phase
        if self.time_origin_ns:  # messages' t = 0 (sim time starts at 0: none needed there)
            status.values['time_origin_ns'] = str(self.time_origin_ns)
        if self.anchor is not None and self._anchor_stamp is not None:
            # The rigid motion the reference is tracked under (request_anchor), so that a
            # recorded run can be measured against what the controller tracked: from the
            # sample stamped anchor_stamp on, until anchor_until (-1: no end).
            status.values['anchor'] = ' '.join(repr(float(v)) for v in self.anchor)
            status.values['anchor_stamp'] = str(self._anchor_stamp)
            status.values['anchor_until'] = str(
                -1 if self._anchor_until is None else self._anchor_until)
        if self.phase == Phase.TRACK:
            return status
        return self._end_status(status)

    def since_origin(self, stamp_ns: int) -> float:
        """Return a stamp as seconds since the first reference sample (time_origin_ns)."""
        return (stamp_ns - (self.time_origin_ns or 0)) * 1e-9

    def end_message(self) -> str:
        """Return the one-line report of the end of the trajectory ('' while tracking)."""
        if self.phase == Phase.TRACK:
            return ''
        at = f't = {self.since_origin(self.ended_ns):.2f} s' if self.ended_ns is not None \
            else 'its end'
        if self.end_reason == 'lost':
            what = f'reference lost: no sample since {at}'
        else:
            what = f'trajectory complete at {at}'
        if self.phase == Phase.HOLD:
            return f'{what}; holding the final pose for {self.end.hold_time:g} s'
        stop = f' since t = {self.since_origin(self.stopped_ns):.2f} s' \
            if self.stopped_ns is not None else ''
        return f'{what}; commanding zero{stop}' if self.phase == Phase.STOP else \
            f'{what}; stopped{stop}'

    def _end_status(self, status: MonitorStatus) -> MonitorStatus:
        values = dict(status.values)
        values['trajectory'] = 'lost' if self.end_reason == 'lost' else 'complete'
        if self.ended_ns is not None:
            values['trajectory_end_ns'] = str(self.ended_ns)
        if self.stopped_ns is not None:
            values['stopped_ns'] = str(self.stopped_ns)
        end_level = WARN if self.end_reason == 'lost' else OK
        message = self.end_message()
        if status.level > end_level:  # e.g. stale odometry: that comes first
            message = f'{status.message}; {message}'
        elif status.level > OK:
            values['also'] = '; '.join(v for v in (status.message, values.get('also')) if v)
        return MonitorStatus(max(status.level, end_level), message, values)
