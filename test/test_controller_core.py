"""TrackingCore without ROS: input checks, reference pairing, the law, limits, closed loop.

Expectations are independent of the code under test: yaw from scipy's rotations, commands
from cascade_law on tracking_error directly, limits from hand-computed numbers, and the
closed loop against core.sim.pure.simulate_sampled.
"""

from __future__ import annotations

import copy
import itertools
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers.messages import quaternion as yaw_quaternion

from unicycle_tracking.core.controller.tracking import (
    LIMIT_INTERVALS, LIMIT_PERIOD_DEFAULT, TrackingCore)
from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.geometry import quaternion_yaw
from unicycle_tracking.core.kinematics import integrate_arc, wrap_angle
from unicycle_tracking.core.law.cascade import Gains, cascade_law, tracking_error
from unicycle_tracking.core.limits import CommandLimits
from unicycle_tracking.core.params.scenario import load_scenario
from unicycle_tracking.core.reference.envelope import Envelope
from unicycle_tracking.core.reference.profile import ReferenceSample
from unicycle_tracking.core.reference.terms import Sinusoid, TermsProfile, TimeSeries
from unicycle_tracking.core.sim.pure import simulate_sampled, step_count, step_time_ns

GAINS = Gains(0.5, 3.3)
ENVELOPE = Envelope(1.5, 1.7, 0.5)
H_NS = 10_000_000
PROFILE41 = TermsProfile(TimeSeries(1.6, (Sinusoid(-0.1, 1.0),)),
                         TimeSeries(0.0, (Sinusoid(0.5, 0.25),)))
Quaternion = tuple[float, float, float, float]


def make_core(**options: object) -> TrackingCore:
    return TrackingCore(GAINS, ENVELOPE, **options)  # type: ignore[arg-type]


def feed_reference(core: TrackingCore, stamp_ns: int, ref: ReferenceSample) -> None:
    assert core.accept_reference_pose(stamp_ns, ref.x, ref.y, yaw_quaternion(ref.theta),
                                      ref.v, ref.omega) == ''
    assert core.accept_reference_accel(stamp_ns, ref.dv, ref.domega) == ''


def expected_command(x: float, y: float, theta: float, ref: ReferenceSample
                     ) -> tuple[float, float]:
    e_x, e_y, e_theta = tracking_error(x, y, theta, ref.x, ref.y, ref.theta)
    out = cascade_law(e_x, e_y, e_theta, ref.v, ref.omega, ref.dv, ref.domega,
                      GAINS.k_e, GAINS.k_mu)
    return out.v, out.omega


# -- quaternion_yaw --------------------------------------------------------------------------

@pytest.mark.parametrize('theta', np.linspace(-math.pi + 1e-9, math.pi, 37).tolist())
def test_yaw_round_trip(theta: float) -> None:
    yaw = quaternion_yaw(*yaw_quaternion(theta))
    assert yaw is not None
    assert abs(wrap_angle(yaw - theta)) < 1e-15
    negated = quaternion_yaw(*(-c for c in yaw_quaternion(theta)))  # -q: the same rotation
    assert negated is not None and abs(wrap_angle(negated - theta)) < 1e-15


@settings(max_examples=100, deadline=None)
@given(st.floats(-3.14, 3.14), st.floats(-1.5, 1.5), st.floats(-3.14, 3.14))
def test_yaw_of_a_tilted_quaternion_matches_scipy(yaw: float, pitch: float, roll: float
                                                 ) -> None:
    qx, qy, qz, qw = Rotation.from_euler('ZYX', [yaw, pitch, roll]).as_quat()
    got = quaternion_yaw(float(qx), float(qy), float(qz), float(qw))
    assert got is not None
    assert abs(wrap_angle(got - yaw)) < 1e-9


@pytest.mark.parametrize('quaternion', [
    (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 2.0), (0.0, 0.0, 0.0, 1.0011),
    (0.0, 0.0, 0.0, 0.9989), (0.5, 0.5, 0.5, 0.6), (0.0, 0.0, math.nan, 1.0)])
def test_non_unit_quaternions_are_refused(quaternion: Quaternion) -> None:
    assert quaternion_yaw(*quaternion) is None


@pytest.mark.parametrize('scale', [1.0 + 9e-4, 1.0 - 9e-4])
@pytest.mark.parametrize('theta', [0.3, math.pi / 2, -2.5, math.pi])
def test_slightly_non_unit_quaternion_is_accepted_with_its_true_yaw(
        theta: float, scale: float) -> None:
    # Inside the 1e-3 tolerance: accepted, and the yaw is that of the rotation it stands for
    # (a quaternion and its multiples represent the same rotation).
    yaw = quaternion_yaw(*yaw_quaternion(theta, scale))
    assert yaw is not None
    assert abs(wrap_angle(yaw - theta)) < 1e-12


# -- accept_odometry -------------------------------------------------------------------------

def test_odometry_checks_reasons_and_counters() -> None:
    core = make_core()
    unit = yaw_quaternion(0.2)
    assert core.accept_odometry(100, math.nan, 0.0, unit) == 'non_finite'
    assert core.accept_odometry(100, 0.0, math.inf, unit) == 'non_finite'
    assert core.accept_odometry(100, 0.0, 0.0, (0.0, 0.0, -math.inf, 1.0)) == 'non_finite'
    # non_finite is checked before the quaternion: NaN with a bad quaternion is non_finite.
    assert core.accept_odometry(100, math.nan, 0.0, (0.0, 0.0, 0.0, 3.0)) == 'non_finite'
    assert core.accept_odometry(100, 0.0, 0.0, (0.0, 0.0, 0.0, 1.01)) == 'quaternion'
    assert core.odom is None
    assert core.accept_odometry(100, 1.0, 2.0, unit) == ''
    assert core.odom == (100, 1.0, 2.0, pytest.approx(0.2, abs=1e-15))
    assert core.accept_odometry(100, 5.0, 5.0, unit) == 'duplicate'
    assert core.accept_odometry(99, 5.0, 5.0, unit) == 'out_of_order'
    assert core.accept_odometry(-7, 5.0, 5.0, unit) == 'out_of_order'
    # the quaternion is checked before the order: a bad one at an old stamp is 'quaternion'.
    assert core.accept_odometry(99, 5.0, 5.0, (0.0, 0.0, 0.0, 0.5)) == 'quaternion'
    assert core.odom[:3] == (100, 1.0, 2.0)  # type: ignore[index]
    assert core.dropped == {'odom:non_finite': 4, 'odom:quaternion': 2, 'odom:duplicate': 1,
                            'odom:out_of_order': 2}
    assert core.dropped_total == 9
    assert core.accept_odometry(101, 1.5, 2.5, unit) == ''
    assert core.dropped_total == 9
    status = core.status()
    assert status.values['dropped'] == '9'
    assert status.values['dropped_odom:out_of_order'] == '2'


def test_an_identical_repeat_of_odometry_is_a_resent_step_not_a_drop() -> None:
    # The lockstep plant re-sends a step, byte for byte, when its answer is late: that is
    # counted as resent and leaves the input counters (and the monitor's level) alone.
    core = make_core()
    unit = yaw_quaternion(0.2)
    assert core.accept_odometry(100, 1.0, 2.0, unit) == ''
    assert core.accept_odometry(100, 1.0, 2.0, unit) == 'resent'
    assert core.accept_odometry(100, 1.0, 2.0, unit) == 'resent'
    assert core.resent == 2 and core.dropped_total == 0
    # The same stamp with another pose is a conflicting duplicate: dropped.
    assert core.accept_odometry(100, 1.0, 2.5, unit) == 'duplicate'
    assert core.dropped == {'odom:duplicate': 1} and core.resent == 2
    status = core.status()
    assert status.values['resent'] == '2' and status.values['dropped'] == '1'


def test_reference_checks_reasons_and_counters() -> None:
    core = make_core()
    unit = yaw_quaternion(0.0)
    assert core.accept_reference_pose(10, 0.0, 0.0, unit, math.nan, 0.0) == 'non_finite'
    assert core.accept_reference_pose(10, 0.0, 0.0, unit, 1.0, math.inf) == 'non_finite'
    assert core.accept_reference_pose(10, 0.0, 0.0, (0.0, 0.0, 0.1, 1.0), 1.0, 0.0) \
        == 'quaternion'
    assert core.accept_reference_accel(10, math.nan, 0.0) == 'non_finite'
    feed_reference(core, 10, PROFILE41.sample(0.0))
    assert core.accept_reference_pose(10, 0.0, 0.0, unit, 1.0, 0.0) == 'duplicate'
    assert core.accept_reference_accel(10, 0.0, 0.0) == 'duplicate'
    assert core.accept_reference_pose(5, 0.0, 0.0, unit, 1.0, 0.0) == 'out_of_order'
    assert core.accept_reference_accel(5, 0.0, 0.0) == 'out_of_order'
    assert len(core.references) == 1
    assert core.dropped == {
        'reference:non_finite': 2, 'reference:quaternion': 1, 'reference_accel:non_finite': 1,
        'reference:duplicate': 1, 'reference_accel:duplicate': 1,
        'reference:out_of_order': 1, 'reference_accel:out_of_order': 1}


# -- pairing pose and accel ------------------------------------------------------------------

@pytest.mark.parametrize('pose_first', [True, False])
def test_pose_and_accel_pair_up_before_a_compute(pose_first: bool) -> None:
    core = make_core(exact_alignment=True)
    ref = PROFILE41.sample(0.5)
    stamp = 500_000_000
    assert core.accept_odometry(stamp, 1.0, 0.5, yaw_quaternion(0.1)) == ''
    assert core.compute() is None  # nothing at all yet
    if pose_first:
        core.accept_reference_pose(stamp, ref.x, ref.y, yaw_quaternion(ref.theta), ref.v,
                                   ref.omega)
    else:
        core.accept_reference_accel(stamp, ref.dv, ref.domega)
    assert core.compute() is None  # half a sample
    assert len(core.references) == 0
    if pose_first:
        core.accept_reference_accel(stamp, ref.dv, ref.domega)
    else:
        core.accept_reference_pose(stamp, ref.x, ref.y, yaw_quaternion(ref.theta), ref.v,
                                   ref.omega)
    stored = core.references.at(stamp, exact=True)
    assert stored is not None
    assert stored.t == stamp * 1e-9
    assert (stored.x, stored.y, stored.v, stored.omega, stored.dv, stored.domega) == (
        ref.x, ref.y, ref.v, ref.omega, ref.dv, ref.domega)
    assert stored.theta == pytest.approx(ref.theta, abs=1e-15)
    step = core.compute()
    assert step is not None and step.stamp_ns == stamp


def test_pose_and_accel_of_different_stamps_do_not_pair() -> None:
    core = make_core(exact_alignment=True)
    ref = PROFILE41.sample(0.5)
    core.accept_odometry(500_000_000, 1.0, 0.5, yaw_quaternion(0.1))
    core.accept_reference_pose(500_000_000, ref.x, ref.y, yaw_quaternion(ref.theta), ref.v,
                               ref.omega)
    core.accept_reference_accel(510_000_000, ref.dv, ref.domega)
    assert len(core.references) == 0
    assert core.compute() is None


def test_exact_alignment_needs_the_matching_stamp() -> None:
    core = make_core(exact_alignment=True)
    feed_reference(core, 0, PROFILE41.sample(0.0))
    feed_reference(core, H_NS, PROFILE41.sample(0.01))
    core.accept_odometry(H_NS // 2, 1.0, 1.0, yaw_quaternion(0.0))  # between the samples
    assert core.compute() is None
    core.accept_odometry(H_NS + 1, 1.0, 1.0, yaw_quaternion(0.0))  # 1 ns past the last
    assert core.compute() is None
    core.accept_odometry(2 * H_NS, 1.0, 1.0, yaw_quaternion(0.0))
    assert core.compute() is None
    feed_reference(core, 2 * H_NS, PROFILE41.sample(0.02))
    step = core.compute()
    assert step is not None and step.stamp_ns == 2 * H_NS


def test_free_running_alignment_interpolates_to_the_odometry_stamp() -> None:
    core = make_core()
    for k in range(3):
        feed_reference(core, k * H_NS, PROFILE41.sample(k * 0.01))
    stamp = 15_000_000
    core.accept_odometry(stamp, 1.2, 1.3, yaw_quaternion(0.3))
    step = core.compute()
    assert step is not None
    # Against the exact reference at 15 ms: the pose and twist are Hermite-interpolated
    # (~1e-11), so v agrees to 1e-9. dv, domega are linear in between, off by at most
    # |f''| h^2 / 8 (1.25e-6 and 9.8e-8 here), and reach omega through alpha' =
    # (N' D - N D') / v^2 with dalpha'/d(v_r') = -N / v^2, dalpha'/d(omega_r') =
    # (e_x D + e_y N) / v^2.
    want = PROFILE41.sample(stamp * 1e-9)
    v, omega = expected_command(1.2, 1.3, 0.3, want)
    assert step.v == pytest.approx(v, abs=1e-9)
    out = step.law
    gain_dv = abs(out.N) / out.v ** 2
    gain_dw = abs(out.e_x * out.D + out.e_y * out.N) / out.v ** 2
    bound = gain_dv * 0.1 * 0.01 ** 2 / 8 + gain_dw * 0.5 * 0.25 ** 3 * 0.01 ** 2 / 8
    assert abs(step.omega - omega) <= 1.01 * bound + 1e-9


# -- the law ---------------------------------------------------------------------------------

@pytest.mark.parametrize('pose', [(1.2, 1.2, 0.3), (-0.7, 2.0, -2.9), (0.9, 0.4, 3.1)])
def test_compute_is_cascade_law_on_tracking_error(pose: tuple[float, float, float]) -> None:
    core = make_core(exact_alignment=True)
    stamp = 370_000_000
    ref = PROFILE41.sample(stamp * 1e-9)
    feed_reference(core, stamp, ref)
    x, y, theta = pose
    core.accept_odometry(stamp, x, y, yaw_quaternion(theta))
    step = core.compute()
    assert step is not None
    v, omega = expected_command(x, y, theta, ref)
    # The poses pass through quaternions (a rounding of ~1e-16 rad in the headings).
    assert step.v == pytest.approx(v, rel=1e-13, abs=1e-14)
    assert step.omega == pytest.approx(omega, rel=1e-13, abs=1e-13)
    assert (step.law.v, step.law.omega) == (step.v, step.omega)  # no limits configured
    assert step.saturated == ''
    assert step.stamp_ns == stamp


def test_command_stamp_argument() -> None:
    core = make_core(exact_alignment=True)
    feed_reference(core, 0, PROFILE41.sample(0.0))
    core.accept_odometry(0, 1.2, 1.2, yaw_quaternion(0.3))
    step = core.compute(123_456)
    assert step is not None and step.stamp_ns == 123_456


def test_no_recompute_for_the_same_odometry_stamp() -> None:
    core = make_core()
    feed_reference(core, 0, PROFILE41.sample(0.0))
    core.accept_odometry(0, 1.2, 1.2, yaw_quaternion(0.3))
    first = core.compute()
    assert first is not None
    assert core.compute() is None
    feed_reference(core, H_NS, PROFILE41.sample(0.01))  # a new reference alone: no new step
    assert core.compute() is None
    assert core.last_step is first
    assert core.monitor.samples == 1
    core.accept_odometry(H_NS, 1.2, 1.2, yaw_quaternion(0.3))
    second = core.compute()
    assert second is not None and second.stamp_ns == H_NS
    assert core.monitor.samples == 2


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-1e300, 1e300), st.floats(-1e300, 1e300), st.floats(-math.pi, math.pi),
    st.floats(-1e300, 1e300), st.floats(-1e300, 1e300), st.floats(-math.pi, math.pi),
    st.floats(0.01, 100.0), st.floats(-10.0, 10.0), st.floats(-100.0, 100.0),
    st.floats(-100.0, 100.0))
def test_huge_finite_inputs_give_finite_commands(
        x: float, y: float, theta: float, x_r: float, y_r: float, theta_r: float,
        v_r: float, omega_r: float, dv: float, domega: float) -> None:
    core = make_core(exact_alignment=True)
    feed_reference(core, 0, ReferenceSample(0.0, x_r, y_r, theta_r, v_r, omega_r, dv, domega))
    core.accept_odometry(0, x, y, yaw_quaternion(theta))
    step = core.compute()
    assert step is not None
    assert math.isfinite(step.v) and math.isfinite(step.omega)
    assert step.v >= 0.0
    assert 'output:non_finite' not in core.dropped  # the law itself stays finite here


def test_an_overflowing_law_gives_a_zero_command() -> None:
    # Near the float limit e_x = cos(pi/4) (x + y) overflows to inf: the law's output is not
    # finite, and the core sends (0, 0) instead, counts it and names it.
    core = make_core(exact_alignment=True)
    feed_reference(core, 0, ReferenceSample(0.0, 0.0, 0.0, math.pi / 4, 1.6, 0.1, 0.0, 0.0))
    core.accept_odometry(0, 1.5e308, 1.5e308, yaw_quaternion(0.0))
    step = core.compute()
    assert step is not None
    assert not math.isfinite(step.law.v)
    assert (step.v, step.omega) == (0.0, 0.0)
    assert core.dropped['output:non_finite'] == 1
    assert 'non-finite' in step.saturated


# -- CommandLimits ---------------------------------------------------------------------------

def test_limits_clamp_speed_and_turn_rate_with_sign() -> None:
    limits = CommandLimits(v_max=1.0, omega_max=0.5)
    assert limits.apply(1.5, -0.8, None, 0.0) == (1.0, -0.5, 'v_max,omega_max')
    assert limits.apply(-1.5, 0.8, None, 0.0) == (-1.0, 0.5, 'v_max,omega_max')
    assert limits.apply(0.9, 0.8, None, 0.0) == (0.9, 0.5, 'omega_max')
    assert limits.apply(0.9, 0.4, None, 0.0) == (0.9, 0.4, '')
    assert limits.apply(1.0, 0.5, None, 0.0) == (1.0, 0.5, '')  # at the limit: not hit


def test_limits_bound_the_change_per_step() -> None:
    limits = CommandLimits(accel_max=2.0, alpha_max=4.0)
    v, omega, hit = limits.apply(1.0, 1.0, (0.5, 0.0), 0.01)
    assert (v, omega, hit) == (pytest.approx(0.52), pytest.approx(0.04), 'accel,angular_accel')
    v, omega, hit = limits.apply(0.0, -1.0, (0.5, 0.0), 0.01)
    assert (v, omega, hit) == (pytest.approx(0.48), pytest.approx(-0.04), 'accel,angular_accel')
    assert limits.apply(0.51, 0.03, (0.5, 0.0), 0.01) == (0.51, 0.03, '')
    assert limits.apply(5.0, 5.0, None, 0.01) == (5.0, 5.0, '')  # no previous command


@settings(max_examples=200, deadline=None)
@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(-2.0, 2.0), st.floats(-1.0, 1.0),
       st.floats(1e-4, 0.5))
def test_limited_commands_respect_every_limit(
        v: float, omega: float, v_prev: float, omega_prev: float, dt: float) -> None:
    limits = CommandLimits(v_max=2.0, omega_max=1.0, accel_max=3.0, alpha_max=5.0)
    v_out, omega_out, _ = limits.apply(v, omega, (v_prev, omega_prev), dt)
    assert abs(v_out) <= 2.0 and abs(omega_out) <= 1.0
    assert abs(v_out - v_prev) <= 3.0 * dt * (1 + 1e-12)
    assert abs(omega_out - omega_prev) <= 5.0 * dt * (1 + 1e-12)


def test_core_applies_the_accel_limit_between_successive_commands() -> None:
    accel_max = 2.0
    core = make_core(exact_alignment=True, limits=CommandLimits(accel_max=accel_max))
    # Step 0: on the reference, v = D = v_r = 1.6 (no previous command: not limited).
    feed_reference(core, 0, ReferenceSample(0.0, 0.0, 0.0, 0.0, 1.6, 0.0, 0.0, 0.0))
    core.accept_odometry(0, 0.0, 0.0, yaw_quaternion(0.0))
    step = core.compute()
    assert step is not None and step.v == pytest.approx(1.6) and step.saturated == ''
    assert core.saturated_time == 0.0
    # Then 3 m ahead: the law asks for v = |D| = |1.6 - 0.5 * 3| = 0.1, far below 1.6.
    previous = step.v
    for k in range(1, 4):
        stamp = k * H_NS
        feed_reference(core, stamp, ReferenceSample(stamp * 1e-9, 0.016 * k, 0.0, 0.0, 1.6,
                                                    0.0, 0.0, 0.0))
        core.accept_odometry(stamp, 0.016 * k + 3.0, 0.0, yaw_quaternion(0.0))
        step = core.compute()
        assert step is not None
        assert step.law.v == pytest.approx(0.1)
        assert step.v == pytest.approx(previous - accel_max * 0.01, abs=1e-12)
        assert step.saturated == 'accel'
        assert core.saturated_time == pytest.approx(0.01 * k, abs=1e-15)
        previous = step.v
    assert core.status().values['saturated_time'] == '0.030'
    assert 'command limited (accel)' in core.status().message


def _command_at(core: TrackingCore, stamp: int) -> float:
    """Command the robot 3 m behind a reference at 1.6 m/s (law: v = D = 3.1) at stamp."""
    feed_reference(core, stamp, ReferenceSample(stamp * 1e-9, 0.0, 0.0, 0.0, 1.6, 0.0, 0.0,
                                                0.0))
    core.accept_odometry(stamp, -3.0, 0.0, yaw_quaternion(0.0))
    step = core.compute()
    assert step is not None and step.law.v == pytest.approx(1.6 + 0.5 * 3.0)
    return step.v


def test_the_rate_limits_act_over_one_control_period_not_over_a_pause() -> None:
    """After a pause the robot still holds its last command: no jump (a robot at rest)."""
    accel_max = 1.0
    core = make_core(exact_alignment=True, limits=CommandLimits(accel_max=accel_max))
    # Activation: zero sent at t0; the reference comes 0.7 s later (the manual wiring).
    core.note_stop(0)
    t = 700_000_000
    v = _command_at(core, t)
    assert v == pytest.approx(accel_max * LIMIT_PERIOD_DEFAULT)  # not 0.7 m/s at once
    for _ in range(6):  # 50 Hz commands: 20 mm/s more each
        t += 20_000_000
        previous, v = v, _command_at(core, t)
        assert v - previous == pytest.approx(accel_max * 0.02)
    # The trajectory ends: zero; a new one 4.2 s later starts from rest again.
    core.note_stop(t + 10_000_000)
    t += 4_200_000_000
    v = _command_at(core, t)
    assert v == pytest.approx(accel_max * 0.02)
    # The control rate drops to 10 Hz: within LIMIT_INTERVALS commands the period follows.
    steps = []
    for _ in range(LIMIT_INTERVALS):
        t += 100_000_000
        previous, v = v, _command_at(core, t)
        steps.append(v - previous)
    assert steps[-1] == pytest.approx(accel_max * 0.1)
    assert steps[0] == pytest.approx(accel_max * 0.02)  # one slow interval is not the period


def test_the_first_period_is_the_loops_own_and_a_burst_does_not_shorten_it() -> None:
    accel_max = 1.0
    # Lockstep at dt = 0.05: the first limited step may change by accel_max * 0.05, as
    # simulate_sampled allows (not by the 20 ms default).
    core = make_core(exact_alignment=True, limits=CommandLimits(accel_max=accel_max),
                     control_period=0.05)
    core.note_stop(0)
    v = _command_at(core, 50_000_000)
    assert v == pytest.approx(accel_max * 0.05)
    # 50 Hz, then a stall whose queued odometry comes as a burst (0.2 ms apart), then 50 Hz:
    # the burst's intervals are not the period, so the robot is not held near its command.
    core = make_core(exact_alignment=True, limits=CommandLimits(accel_max=accel_max))
    core.note_stop(0)
    t, v = 0, 0.0
    for gap in [20_000_000] * 5 + [300_000_000] + [200_000] * 3 + [20_000_000] * 2:
        t += gap
        previous, v = v, _command_at(core, t)
        assert v - previous <= accel_max * gap * 1e-9 + 1e-12  # never beyond the interval
    assert v - previous == pytest.approx(accel_max * 0.02)


def test_core_clamps_v_max_and_names_it() -> None:
    core = make_core(exact_alignment=True, limits=CommandLimits(v_max=1.0, omega_max=0.2))
    feed_reference(core, 0, PROFILE41.sample(0.0))
    core.accept_odometry(0, 1.2, 1.2, yaw_quaternion(0.3))  # law: v = 1.166, omega = -2.79
    step = core.compute()
    assert step is not None
    assert step.law.v > 1.0 and step.law.omega < -0.2
    assert (step.v, step.omega) == (1.0, -0.2)
    assert step.saturated == 'v_max,omega_max'
    assert core.saturated_time == 0.0  # the first command has no interval to count


def test_limits_set_after_construction_apply_and_unset_ones_release() -> None:
    core = make_core(exact_alignment=True)
    core.limits = CommandLimits(v_max=1.0, omega_max=0.2)
    feed_reference(core, 0, PROFILE41.sample(0.0))
    core.accept_odometry(0, 1.2, 1.2, yaw_quaternion(0.3))  # law: v = 1.166, omega = -2.79
    step = core.compute()
    assert step is not None and (step.v, step.omega) == (1.0, -0.2)
    core.limits = CommandLimits()
    feed_reference(core, H_NS, PROFILE41.sample(0.01))
    core.accept_odometry(H_NS, 1.2, 1.2, yaw_quaternion(0.3))
    step = core.compute()
    assert step is not None and (step.v, step.omega) == (step.law.v, step.law.omega)
    assert step.saturated == ''


@pytest.mark.parametrize('name', ['v_max', 'omega_max', 'accel_max', 'alpha_max'])
@pytest.mark.parametrize('value', [0.0, -1.0, math.nan, -math.inf])
def test_invalid_limits_raise_config_error(name: str, value: float) -> None:
    with pytest.raises(ConfigError, match=f'limits.{name} must be > 0'):
        CommandLimits(**{name: value})


def test_limits_are_active_only_when_finite() -> None:
    assert not CommandLimits().active
    assert CommandLimits(alpha_max=3.0).active


# -- closed loop -----------------------------------------------------------------------------

def test_closed_loop_reproduces_simulate_sampled() -> None:
    sc = load_scenario('curvilinear', duration=5.0)
    expected = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt, duration=sc.duration)
    core = TrackingCore(sc.gains, sc.envelope, exact_alignment=True)
    x, y, theta = sc.start.x, sc.start.y, sc.start.theta
    xs, ys, vs, omegas = [], [], [], []
    for k in range(step_count(sc.duration, sc.dt) + 1):
        stamp = step_time_ns(k, sc.dt)
        feed_reference(core, stamp, sc.profile.sample(stamp * 1e-9))
        assert core.accept_odometry(stamp, x, y, yaw_quaternion(theta)) == ''
        step = core.compute()
        assert step is not None and step.stamp_ns == stamp
        xs.append(x)
        ys.append(y)
        vs.append(step.v)
        omegas.append(step.omega)
        x, y, theta = integrate_arc(x, y, theta, step.v, step.omega, sc.dt)
    assert len(xs) == len(expected.x) == 501
    assert np.max(np.abs(np.array(xs) - expected.x)) < 1e-12
    assert np.max(np.abs(np.array(ys) - expected.y)) < 1e-12
    assert np.max(np.abs(np.array(vs) - expected.v)) < 1e-12
    assert np.max(np.abs(np.array(omegas) - expected.omega)) < 1e-12
    assert core.dropped_total == 0
    assert core.monitor.samples == 501


# ---------------------------------------------------------------------------------------
# Anchoring the reference to the robot at activation.

def test_anchor_maps_the_next_reference_onto_the_robot_and_moves_rigidly() -> None:
    core = TrackingCore(Gains(0.5, 3.3), Envelope(1.0, 2.0, 1.0), exact_alignment=True)
    robot = (2.0, -1.0, 0.7)
    core.accept_odometry(0, robot[0], robot[1], (0.0, 0.0, math.sin(0.35), math.cos(0.35)))
    core.request_anchor()
    # Reference samples: heading 0 at (0, 0), then 1 m further along +x.
    ident = (0.0, 0.0, 0.0, 1.0)
    core.accept_reference_pose(10, 0.0, 0.0, ident, 1.0, 0.0)
    core.accept_reference_accel(10, 0.0, 0.0)
    core.accept_reference_pose(20, 1.0, 0.0, ident, 1.0, 0.0)
    core.accept_reference_accel(20, 0.0, 0.0)
    first, second = core.references.at(10), core.references.at(20)
    assert first is not None and second is not None
    assert (first.x, first.y, first.theta) == pytest.approx(robot)
    # One metre along the robot's heading 0.7 rad, by hand.
    assert (second.x, second.y) == pytest.approx((2.0 + math.cos(0.7), -1.0 + math.sin(0.7)))
    assert second.theta == pytest.approx(0.7)


def test_anchor_waits_for_odometry() -> None:
    core = TrackingCore(Gains(0.5, 3.3), Envelope(1.0, 2.0, 1.0), exact_alignment=True)
    core.request_anchor()
    assert core.accept_reference_pose(10, 5.0, 5.0, (0.0, 0.0, 0.0, 1.0), 1.0, 0.0) == ''
    core.accept_reference_accel(10, 0.0, 0.0)
    assert len(core.references) == 0 and core.dropped_total == 0


# -- completes(): when a reference half can make compute() return a step (lockstep) ---------

@pytest.mark.parametrize('order', list(itertools.permutations(['odom', 'pose', 'accel'])))
def test_completes_exactly_when_exact_compute_would_return_a_step(order: tuple[str, ...]
                                                                  ) -> None:
    # One step's three messages in any order: after a reference half, completes() says
    # whether compute() now returns a step (checked on a copy), which is so only for the
    # last message of the three; when the odometry is last, its own callback computes.
    ref = ReferenceSample(0.0, 0.0, 0.0, 0.0, 1.6, 0.1, -0.1, 0.125)
    core = make_core(exact_alignment=True)
    for i, kind in enumerate(order):
        if kind == 'odom':
            assert core.accept_odometry(0, 0.2, -0.1, yaw_quaternion(0.05)) == ''
            continue
        if kind == 'pose':
            core.accept_reference_pose(0, ref.x, ref.y, yaw_quaternion(ref.theta), ref.v,
                                       ref.omega)
        else:
            core.accept_reference_accel(0, ref.dv, ref.domega)
        assert core.completes(0) == (i == 2)
        assert (copy.deepcopy(core).compute() is not None) == (i == 2)
    assert core.compute() is not None
    assert not core.completes(0)  # answered: never twice


def test_a_command_stamped_before_the_last_is_rate_limited_and_counted() -> None:
    """A clock that jumps back (sim time restarted) must not switch the rate limits off."""
    accel_max = 1.0
    core = make_core(exact_alignment=True, limits=CommandLimits(accel_max=accel_max))
    core.note_stop(0)
    t = 20_000_000
    v = _command_at(core, t)
    for _ in range(LIMIT_INTERVALS):  # 50 Hz commands: the period is 0.02 s
        t += 20_000_000
        previous, v = v, _command_at(core, t)
        assert v - previous == pytest.approx(accel_max * 0.02)
    assert 'time_jumps' not in core.status().values
    # The command clock jumps 5 s back while the odometry goes on: the law still asks for
    # 3.1 m/s, and the command may grow by one period's worth, not jump to 3.1.
    feed_reference(core, t + 20_000_000, ReferenceSample((t + 20_000_000) * 1e-9, 0.0, 0.0,
                                                         0.0, 1.6, 0.0, 0.0, 0.0))
    core.accept_odometry(t + 20_000_000, -3.0, 0.0, yaw_quaternion(0.0))
    step = core.compute(t - 5_000_000_000)
    assert step is not None and step.law.v == pytest.approx(3.1)
    assert step.v - v == pytest.approx(accel_max * 0.02)
    assert step.saturated == 'accel'
    values = core.status().values
    assert (values['time_jumps'], values['last_time_jump']) == ('1', '-5.000')


def test_an_odometry_reset_is_one_zero_command_and_said_once() -> None:
    """A base that restarts puts the robot back at the origin: no command explains that."""
    core = make_core(exact_alignment=True, odom_reset_distance=1.0)
    stamps = [k * H_NS for k in range(6)]
    for k, stamp in enumerate(stamps[:4]):  # 3 m behind a 1.6 m/s line, moving with it
        feed_reference(core, stamp, ReferenceSample(stamp * 1e-9, 10.0 + 0.016 * k, 5.0, 0.0,
                                                    1.6, 0.0, 0.0, 0.0))
        core.accept_odometry(stamp, 7.0 + 0.031 * k, 5.0, yaw_quaternion(0.0))
        step = core.compute()
        assert step is not None and step.saturated == '' and step.v > 1.0
    assert core.take_reset() == '' and core.odom_resets == 0
    # The odometry restarts at the origin: 8.6 m away in one 10 ms step at ~3 m/s.
    feed_reference(core, stamps[4], ReferenceSample(stamps[4] * 1e-9, 10.064, 5.0, 0.0, 1.6,
                                                    0.0, 0.0, 0.0))
    core.accept_odometry(stamps[4], 0.0, 0.0, yaw_quaternion(0.0))
    step = core.compute()
    assert step is not None and (step.v, step.omega, step.saturated) == (
        0.0, 0.0, 'odometry reset')
    said = core.take_reset()
    assert said.startswith('odometry jumped by 8.') and 'a restarted base?' in said, said
    assert core.take_reset() == ''  # said once
    assert core.odom_resets == 1 and core.status().values['odom_resets'] == '1'
    # Then it tracks again, from the new pose (the caller re-anchors if it anchors).
    feed_reference(core, stamps[5], ReferenceSample(stamps[5] * 1e-9, 10.08, 5.0, 0.0, 1.6,
                                                    0.0, 0.0, 0.0))
    core.accept_odometry(stamps[5], 0.0, 0.0, yaw_quaternion(0.0))
    step = core.compute()
    assert step is not None and step.saturated == '' and step.v > 1.0


@pytest.mark.parametrize(('dt_ns', 'moved', 'turned', 'reset'), [
    (10_000_000, 0.5, 0.0, False),      # within the distance allowed
    (200_000_000, 1.4, 0.0, False),     # a 0.2 s gap at 2 m/s: 1.5 x 0.4 m + 1 m allowed
    (10_000_000, 1.2, 0.0, True),       # 1.2 m in 10 ms at 2 m/s
    (10_000_000, 0.0, 0.9, True),       # a 0.9 rad turn in 10 ms without turning
    (10_000_000, 0.0, 0.5, False),
])
def test_what_counts_as_an_odometry_reset(dt_ns: int, moved: float, turned: float,
                                          reset: bool) -> None:
    core = make_core(odom_reset_distance=1.0)
    core.note_stop(0)
    core.sent = (0, 2.0, 0.0)  # the last command: 2 m/s straight on
    core.accept_odometry(0, 0.0, 0.0, yaw_quaternion(0.0))
    core.accept_odometry(dt_ns, moved, 0.0, yaw_quaternion(turned))
    assert bool(core.take_reset()) == reset


def test_the_reset_check_is_off_by_default() -> None:
    core = make_core()
    core.accept_odometry(0, 0.0, 0.0, yaw_quaternion(0.0))
    core.accept_odometry(H_NS, 100.0, 0.0, yaw_quaternion(3.0))
    assert core.take_reset() == '' and core.odom_resets == 0
