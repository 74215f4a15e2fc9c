"""The end of the trajectory in the ROS-free core: stop, hold, a lost reference, resuming.

Expectations are independent of the code: zero commands and times by hand, the hold law's
closed loop against its analytic solution, and the cascade law on tracking_error for the
commands before the end and after a resumption.
"""

from __future__ import annotations

import math

import pytest

from unicycle_tracking.core.controller.ending import EndConfig, Phase, hold_command
from unicycle_tracking.core.controller.monitor import OK, WARN
from unicycle_tracking.core.controller.tracking import TrackingCore
from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.kinematics import integrate_arc
from unicycle_tracking.core.law.cascade import Gains, cascade_law, tracking_error
from unicycle_tracking.core.limits import CommandLimits
from unicycle_tracking.core.reference.constant import ConstantTwist
from unicycle_tracking.core.reference.envelope import Envelope
from unicycle_tracking.core.reference.profile import ReferenceSample

GAINS = Gains(0.5, 3.3)
ENVELOPE = Envelope(1.0, 1.0, 0.1)
MS = 1_000_000
LINE = ConstantTwist(1.0, 0.0)


def q(theta: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(theta / 2.0), math.cos(theta / 2.0))


def feed(core: TrackingCore, stamp_ns: int, ref: ReferenceSample) -> None:
    assert core.accept_reference_pose(stamp_ns, ref.x, ref.y, q(ref.theta), ref.v,
                                      ref.omega) == ''
    assert core.accept_reference_accel(stamp_ns, ref.dv, ref.domega) == ''


def odom(core: TrackingCore, stamp_ns: int, x: float, y: float, theta: float) -> None:
    assert core.accept_odometry(stamp_ns, x, y, q(theta)) == ''


def lockstep_core(end: EndConfig | None = None, **options: object) -> TrackingCore:
    """Return a lockstep core with the line's samples every 10 ms up to its end at 1 s."""
    core = TrackingCore(GAINS, ENVELOPE, exact_alignment=True, end=end,
                        **options)  # type: ignore[arg-type]
    for k in range(101):
        feed(core, k * 10 * MS, LINE.sample(k * 0.01))
    core.set_trajectory(1000 * MS)
    return core


def free_running_core() -> TrackingCore:
    """Return a free-running core with the line's samples every 10 ms up to its end at 1 s."""
    core = TrackingCore(GAINS, ENVELOPE)
    for k in range(101):
        feed(core, k * 10 * MS, LINE.sample(k * 0.01))
    core.set_trajectory(1000 * MS)
    return core


def test_stop_commands_zero_at_the_first_step_past_the_end_and_holds_zero() -> None:
    core = lockstep_core(EndConfig('stop', zero_time=0.05))
    # At the end itself the law still tracks (the reference has that sample).
    odom(core, 1000 * MS, 1.0, 0.1, 0.0)
    step = core.compute()
    ref = LINE.sample(1.0)
    law = cascade_law(*tracking_error(1.0, 0.1, 0.0, ref.x, ref.y, ref.theta), ref.v,
                      ref.omega, 0.0, 0.0, GAINS.k_e, GAINS.k_mu)
    assert step is not None and step.phase == Phase.TRACK
    assert (step.v, step.omega) == pytest.approx((law.v, law.omega))
    # One step later there is no reference: zero at once, with no reference needed.
    stamps = [1010 * MS + k * 10 * MS for k in range(8)]
    steps = []
    for stamp in stamps:
        odom(core, stamp, 1.0, 0.1, 0.0)
        steps.append(core.compute())
    # Zero from 1.01 s for zero_time = 0.05 s (1.01 ... 1.06 s), then silence.
    assert [s is not None for s in steps] == [True] * 6 + [False] * 2
    assert all((s.v, s.omega, s.phase) == (0.0, 0.0, Phase.STOP) for s in steps[:6] if s)
    assert core.phase == Phase.DONE
    assert core.ended_ns == 1000 * MS and core.stopped_ns == 1010 * MS
    status = core.status()
    assert status.level == OK
    assert status.message.startswith('trajectory complete at t = 1.00 s; stopped since '
                                     't = 1.01 s'), status.message
    assert status.values['trajectory'] == 'complete'
    assert status.values['trajectory_end_ns'] == str(1000 * MS)
    assert status.values['stopped_ns'] == str(1010 * MS)


def test_the_stop_at_the_end_ramps_down_within_the_limits() -> None:
    # The end of a trajectory is a normal stop: each command changes by at most
    # accel_max x dt (1.0 m/s^2 x 10 ms) down to zero, as every command does (limits.*).
    limits = CommandLimits(accel_max=1.0, alpha_max=1.0)
    core = lockstep_core(EndConfig('stop'), limits=limits)
    odom(core, 1000 * MS, 1.0, 0.0, 0.0)
    first = core.compute()
    assert first is not None and first.v > 0.0
    speeds = [first.v]
    for k in range(1, 200):
        odom(core, (1000 + 10 * k) * MS, 1.0, 0.0, 0.0)
        step = core.compute()
        if step is None:
            break
        assert step.phase == Phase.STOP and step.omega == 0.0
        speeds.append(step.v)
    drops = [a - b for a, b in zip(speeds, speeds[1:])]
    assert speeds[-1] == 0.0 and all(0.0 <= d <= 1.0 * 0.01 + 1e-12 for d in drops)
    ramp = speeds.index(0.0)  # then zero for end_zero_time
    assert ramp == pytest.approx(first.v / 0.01, abs=1.0)  # steps of 0.01 m/s
    assert core.stopped_ns == (1000 + 10 * ramp) * MS


def test_hold_regulates_to_the_final_pose_then_stops() -> None:
    # The robot ends 0.2 m behind the final pose (1, 0, 0), on its line, heading along it:
    # e_y = e_theta = 0, so the hold's closed loop is e_x' = -k_e e_x: e_x(t) = e_x0 e^(-k_e t)
    # along the exact arcs of a zero-order hold, e_x(k h) = e_x0 (1 - k_e h)^k.
    h = 0.01
    core = lockstep_core(EndConfig('hold', hold_time=2.0, zero_time=0.02))
    x, y, theta = 0.8, 0.0, 0.0
    stamp = 1000 * MS
    odom(core, stamp, x, y, theta)
    assert core.compute() is not None
    e0 = x - 1.0
    for k in range(1, 201):
        stamp = 1000 * MS + k * 10 * MS
        odom(core, stamp, x, y, theta)
        step = core.compute()
        assert step is not None
        if k <= 200 and core.phase == Phase.HOLD:
            assert step.phase == Phase.HOLD
            assert step.law.e_x == pytest.approx(e0 * (1 - GAINS.k_e * h) ** (k - 1), rel=1e-9)
        x, y, theta = integrate_arc(x, y, theta, step.v, step.omega, h)
    # 2 s of hold: e_x fell by (1 - 0.005)^200 = 0.367 (e^-1 = 0.368).
    assert abs(x - 1.0) == pytest.approx(0.2 * (1 - GAINS.k_e * h) ** 200, rel=1e-9)
    odom(core, stamp + 10 * MS, x, y, theta)
    step = core.compute()
    assert step is not None and step.phase == Phase.STOP and (step.v, step.omega) == (0, 0)


def test_hold_command_turns_to_the_goal_heading_and_backs_up() -> None:
    # Ahead of the goal by 0.3 m along it: back up at k_e 0.3; turned by 0.2: turn back.
    v, omega, e_x, e_y, e_theta = hold_command(1.3, 0.0, 0.0, (1.0, 0.0, 0.0), 0.5, 3.3)
    assert (v, omega, e_x, e_y, e_theta) == pytest.approx((-0.15, 0.0, 0.3, 0.0, 0.0))
    v, omega, *_ = hold_command(1.0, 0.0, 0.2, (1.0, 0.0, 0.0), 0.5, 3.3)
    assert (v, omega) == pytest.approx((0.0, -0.66))
    # In a goal frame turned by pi/2 the same relative pose gives the same command.
    v2, omega2, *_ = hold_command(0.0, 1.3, math.pi / 2, (0.0, 1.0, math.pi / 2), 0.5, 3.3)
    assert (v2, omega2) == pytest.approx((-0.15, 0.0))


def test_free_running_without_an_announced_end_stops_when_the_reference_is_lost() -> None:
    # No reference_path (set_trajectory never called): the alignment extrapolates 0.1 s past
    # the last sample; beyond, there is no command (a late sample), and past reference_timeout
    # (0.5 s) the reference is lost and the robot is stopped.
    core = TrackingCore(GAINS, ENVELOPE, max_extrapolation=0.1)
    for k in range(51):
        feed(core, k * 10 * MS, LINE.sample(k * 0.01))
    odom(core, 560 * MS, 0.56, 0.0, 0.0)  # extrapolated 60 ms: still tracking
    step = core.compute(570 * MS)
    assert step is not None and step.phase == Phase.TRACK and step.v > 0.9
    odom(core, 600 * MS, 0.6, 0.0, 0.0)  # 100 ms: the edge of the window, still tracking
    assert core.compute(610 * MS).phase == Phase.TRACK  # type: ignore[union-attr]
    odom(core, 620 * MS, 0.62, 0.0, 0.0)  # past the window: no command, not yet lost
    assert core.compute(630 * MS) is None and core.phase == Phase.TRACK
    odom(core, 1000 * MS, 0.62, 0.0, 0.0)  # 0.5 s: the timeout itself, not yet
    assert core.compute(1001 * MS) is None and core.phase == Phase.TRACK
    odom(core, 1020 * MS, 0.62, 0.0, 0.0)
    step = core.compute(1030 * MS)
    assert step is not None and (step.v, step.omega, step.phase) == (0.0, 0.0, Phase.STOP)
    assert core.end_reason == 'lost' and core.ended_ns == 500 * MS
    status = core.status()
    assert status.level == WARN
    assert status.message.startswith('reference lost: no sample since t = 0.50 s')


def test_before_the_first_reference_nothing_is_lost() -> None:
    core = TrackingCore(GAINS, ENVELOPE)
    odom(core, 5_000 * MS, 0.0, 0.0, 0.0)
    assert core.compute() is None and core.phase == Phase.TRACK


def test_a_new_trajectory_resumes_tracking_and_checks_its_start_again() -> None:
    core = lockstep_core(EndConfig('stop', zero_time=0.0))
    for stamp in (1000 * MS, 1010 * MS, 1020 * MS):
        odom(core, stamp, 1.0, 0.0, 0.0)
        core.compute()
    assert core.phase == Phase.DONE
    assert core.monitor.start is not None
    # A second line from (1.05, 0.5), announced to end at 2 s: tracking again at once.
    second = ConstantTwist(1.0, 0.0, x0=1.05, y0=0.5)
    for k in range(3, 101):
        feed(core, 1000 * MS + k * 10 * MS, second.sample(k * 0.01 - 0.03))
    core.set_trajectory(2000 * MS)
    odom(core, 1030 * MS, 1.0, 0.0, 0.0)
    step = core.compute()
    ref = second.sample(0.0)
    law = cascade_law(*tracking_error(1.0, 0.0, 0.0, ref.x, ref.y, ref.theta), 1.0, 0.0,
                      0.0, 0.0, GAINS.k_e, GAINS.k_mu)
    assert step is not None and step.phase == Phase.TRACK
    assert (step.v, step.omega) == pytest.approx((law.v, law.omega))
    assert core.ended_ns is None and core.stopped_ns is None
    assert core.monitor.start is not None and core.monitor.start.e0_norm == \
        pytest.approx(math.hypot(0.05, 0.5))


@pytest.mark.parametrize('kwargs, match', [
    ({'behavior': 'coast'}, 'end_behavior must be one of stop, hold'),
    ({'hold_time': -1.0}, 'end_hold_time must be finite and >= 0'),
    ({'zero_time': math.inf}, 'end_zero_time must be finite and >= 0'),
])
def test_bad_end_configuration(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        EndConfig(**kwargs)  # type: ignore[arg-type]


def test_free_running_stops_at_the_announced_end_between_odometry_messages() -> None:
    core = free_running_core()
    odom(core, 990 * MS, 0.99, 0.0, 0.0)
    assert core.compute(991 * MS).phase == Phase.TRACK  # type: ignore[union-attr]
    assert core.end_due(1000 * MS) is None  # at the end itself: still the trajectory
    step = core.end_due(1001 * MS)
    assert step is not None and (step.stamp_ns, step.v, step.omega, step.phase) == \
        (1001 * MS, 0.0, 0.0, Phase.STOP)
    assert core.end_due(1002 * MS) is None  # decided once
    # Odometry stamped before the decision, arriving late, does not resume the tracking.
    odom(core, 1000 * MS, 1.0, 0.0, 0.0)
    assert core.compute(1003 * MS) is None and core.phase == Phase.STOP
    odom(core, 1010 * MS, 1.0, 0.0, 0.0)
    step = core.compute(1011 * MS)
    assert step is not None and (step.v, step.phase) == (0.0, Phase.STOP)
    assert core.stopped_ns == 1001 * MS


def test_a_trajectory_received_after_the_anchor_is_not_anchored() -> None:
    # The anchored trajectory (started at 0) maps onto the robot; one that starts at 30 ns,
    # announced by reference_path's stamp, is in the odometry frame as sent.
    core = TrackingCore(GAINS, ENVELOPE, exact_alignment=True)
    odom(core, 0, 2.0, -1.0, 0.7)
    core.request_anchor()
    core.set_trajectory(100, 0)
    for stamp, x in ((10, 0.0), (20, 1.0)):
        feed(core, stamp, ReferenceSample(0.0, x, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    core.set_trajectory(200, 30)
    for stamp, x in ((30, 5.0), (40, 6.0)):
        feed(core, stamp, ReferenceSample(0.0, x, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    first, second, third = (core.references.at(s) for s in (10, 20, 30))
    assert first is not None and second is not None and third is not None
    assert (first.x, first.y, first.theta) == pytest.approx((2.0, -1.0, 0.7))
    assert (second.x, second.y) == pytest.approx((2.0 + math.cos(0.7), -1.0 + math.sin(0.7)))
    assert (third.x, third.y, third.theta) == (5.0, 0.0, 0.0)


def test_free_running_sends_no_tracking_command_stamped_past_the_end() -> None:
    # Odometry from before the end delivered late (a loaded host): the command would go out
    # after the end, so it is the end behaviour's zero, stamped then, not a tracking command.
    core = free_running_core()
    odom(core, 990 * MS, 0.99, 0.0, 0.0)
    assert core.compute(1000 * MS).phase == Phase.TRACK  # type: ignore[union-attr]
    odom(core, 1000 * MS, 1.0, 0.0, 0.0)
    step = core.compute(1004 * MS)
    assert step is not None and (step.stamp_ns, step.v, step.omega, step.phase) == \
        (1004 * MS, 0.0, 0.0, Phase.STOP)
    assert (core.ended_ns, core.stopped_ns, core.end_reason) == (1000 * MS, 1004 * MS,
                                                                  'complete')


def test_realtime_messages_give_times_from_the_references_start() -> None:
    """Stamps on the wall clock (epoch ns): t in messages counts from the first sample."""
    epoch = 1_797_714_790 * 10**9 + 123 * MS
    core = TrackingCore(GAINS, ENVELOPE, exact_alignment=True, end=EndConfig('stop'))
    for k in range(101):
        sample = LINE.sample(k * 0.01)
        feed(core, epoch + k * 10 * MS, sample._replace(t=(epoch + k * 10 * MS) * 1e-9))
    core.set_trajectory(epoch + 1000 * MS)
    for k in (100, 101):
        odom(core, epoch + k * 10 * MS, 1.0, 0.1, 0.0)
        assert core.compute() is not None
    status = core.status()
    assert status.message.startswith('trajectory complete at t = 1.00 s; commanding zero '
                                     'since t = 1.01 s'), status.message
    # The stamps themselves stay in the key-values, with the origin to convert them.
    assert status.values['time_origin_ns'] == str(epoch)
    assert status.values['trajectory_end_ns'] == str(epoch + 1000 * MS)


def test_lockstep_messages_need_no_origin() -> None:
    core = lockstep_core(EndConfig('stop'))
    assert core.time_origin_ns == 0 and 'time_origin_ns' not in core.status().values
