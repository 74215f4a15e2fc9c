"""Skid-steer slip: the calibrated emulated base and the ICR slip compensation, without ROS.

Expectations are independent of the code under test: the kinematic identity between the
two emulated bases, hand-computed circles of a base whose centre of rotation lies ahead of
base_link, least-squares estimates computed here from their definition, and properties of
the closed loop on core.sim.on_base (no divergence, the stop, noise).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
import random
import re

from hypothesis import example, given, settings, strategies as st
import numpy as np
import pytest

from unicycle_tracking.core.controller.tracking import TrackingCore
from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.law.cascade import Gains, cascade_law, tracking_error
from unicycle_tracking.core.law.slip import PRIOR_WEIGHT, IcrEstimator, SlipConfig, slip_law
from unicycle_tracking.core.params.scenario import (
    base_from_params, load_parameter_file, merge_sections, resolve_scenario_path)
from unicycle_tracking.core.reference.constant import ConstantTwist
from unicycle_tracking.core.reference.envelope import Envelope
from unicycle_tracking.core.reference.profile import ReferenceSample
from unicycle_tracking.core.sim.diffdrive import DiffDriveConfig, DiffDriveModel, OdomSchedule
from unicycle_tracking.core.sim.on_base import Controller, simulate_on_base
from unicycle_tracking.core.sim.pure import StartPose

GAINS = Gains(0.5, 3.3)
ICR = SlipConfig('icr')


def base(name: str) -> tuple[DiffDriveConfig, OdomSchedule]:
    path = resolve_scenario_path(name)
    return base_from_params(merge_sections(load_parameter_file(path), str(path)),
                            where=str(path))


def test_the_calibrated_base_is_the_skid_base_behind_a_calibrated_driver() -> None:
    skid, skid_clock = base('skid_steer')
    calibrated, clock = base('skid_steer_calibrated')
    # Same base, limits and odometry clock; only the driver's conversion differs.
    assert clock == skid_clock
    assert calibrated.yaw_efficiency == 1.0 and calibrated.lateral_slip == 0.1
    assert dataclasses.replace(calibrated, wheel_separation=skid.wheel_separation,
                               yaw_efficiency=skid.yaw_efficiency) == skid
    # A driver that converts with the effective track b / eta: the skid base (with eta
    # exactly b / b_eff) told omega b_eff / b moves exactly as the calibrated one told omega,
    # sub-step for sub-step, while the angular limits (on the command) do not bind.
    ratio = calibrated.wheel_separation / skid.wheel_separation
    assert ratio == pytest.approx(1.0 / skid.yaw_efficiency, rel=1e-4)
    free = {'angular_speed_max': float('inf'), 'angular_accel_max': float('inf')}
    a = DiffDriveModel(dataclasses.replace(skid, yaw_efficiency=1.0 / ratio, **free))
    b = DiffDriveModel(dataclasses.replace(calibrated, **free))
    rng = random.Random(1)
    for _ in range(400):
        v, omega = rng.uniform(-0.5, 1.0), rng.uniform(-1.0, 1.0)
        a.advance(v, omega * ratio, 0.02, 0.005)
        b.advance(v, omega, 0.02, 0.005)
    assert a.true_pose == pytest.approx(b.true_pose, abs=1e-9)
    assert a.true_pose != pytest.approx((0.0, 0.0, 0.0), abs=0.1)


def exact(**options: object) -> DiffDriveConfig:
    """Return an exact base (no lag, quantisation or limits), ground-truth odometry."""
    return DiffDriveConfig(motor_time_constant=0.0, ticks_per_rev=0, wheel_speed_max=math.inf,
                           odom_source='ground_truth', **options)  # type: ignore[arg-type]


# -- the law (S2) -------------------------------------------------------------------------------

finite = st.floats(-2.0, 2.0)


@settings(max_examples=200, deadline=None)
@given(finite, finite, st.floats(-3.0, 3.0), st.floats(0.1, 2.0), finite, finite, finite)
def test_without_slip_the_law_is_the_papers(e_x: float, e_y: float, e_theta: float, v_r: float,
                                            omega_r: float, dv_r: float, domega_r: float
                                            ) -> None:
    args = (e_x, e_y, e_theta, v_r, omega_r, dv_r, domega_r, 0.5, 3.3)
    assert slip_law(*args, 0.0) == cascade_law(*args)


@settings(max_examples=200, deadline=None)
@given(finite, finite, st.floats(-3.0, 3.0), st.floats(0.1, 2.0), finite,
       st.floats(-0.3, 0.3))
def test_the_heading_makes_the_slipping_base_move_as_the_law_asks(
        e_x: float, e_y: float, e_theta: float, v_r: float, omega_r: float, v_y: float) -> None:
    out = slip_law(e_x, e_y, e_theta, v_r, omega_r, 0.0, 0.0, 0.5, 3.3, v_y)
    wanted = math.hypot(out.D, out.N)
    if abs(v_y) > 0.5 * wanted:
        return  # clamped: see the next test
    # Holding the heading alpha at speed v, a base sliding at v_y (body frame) moves in the
    # reference frame at R(alpha) (v, v_y): that must be the law's (D, N) of (19).
    c, s = math.cos(out.alpha), math.sin(out.alpha)
    assert (c * out.v - s * v_y, s * out.v + c * v_y) == pytest.approx((out.D, out.N),
                                                                       abs=1e-9)
    assert out.v >= 0.0


@settings(max_examples=200, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-3.0, 3.0), st.floats(0.3, 2.0),
       st.floats(-1.0, 1.0), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.1, 0.1))
@example(0.5, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0)  # (D, N) = (-0.25, 0): atan2's branch cut
def test_the_analytic_alpha_dot_follows_the_slipping_base(
        e_x: float, e_y: float, e_theta: float, v_r: float, omega_r: float, dv_r: float,
        domega_r: float, v_y: float) -> None:
    # alpha' is the rate of atan2(N, D) while the base moves at R(e_theta) (v, v_y) in the
    # reference frame (the side-slip angle held): a central difference of atan2(N, D)
    # along that motion, with the reference's v_r, omega_r moving at their rates.
    out = slip_law(e_x, e_y, e_theta, v_r, omega_r, dv_r, domega_r, 0.5, 3.3, v_y)
    if out.singular or math.hypot(out.D, out.N) < 0.2 or abs(v_y) > 0.5 * math.hypot(out.D,
                                                                                   out.N):
        return
    ex_dot = -v_r + omega_r * e_y + out.v * math.cos(e_theta) - v_y * math.sin(e_theta)
    ey_dot = -omega_r * e_x + out.v * math.sin(e_theta) + v_y * math.cos(e_theta)

    def direction(h: float) -> float:
        x, y = e_x + ex_dot * h, e_y + ey_dot * h
        vr, wr = v_r + dv_r * h, omega_r + domega_r * h
        return math.atan2(wr * x - 0.5 * y, vr - 0.5 * x - wr * y)

    h = 1e-6
    # The difference is wrapped: on the branch cut of atan2 (N = 0, D < 0) the two sides
    # read -pi and pi.
    change = math.remainder(direction(h) - direction(-h), math.tau)
    assert out.alpha_dot == pytest.approx(change / (2 * h), abs=1e-5)


def test_the_slip_is_bounded_by_the_wanted_speed() -> None:
    # At e = 0 on a straight reference (D, N) = (v_r, 0): a lateral speed above v_r / 2 is
    # taken as v_r / 2, so that the heading turns by at most 30 degrees.
    out = slip_law(0.0, 0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 0.5, 3.3, -1.0)
    assert out.alpha == pytest.approx(math.radians(30.0))
    assert out.v == pytest.approx(0.4 * math.cos(math.radians(30.0)))


# -- the estimator (S1) ------------------------------------------------------------------------

def drive_and_estimate(config: DiffDriveConfig, twist: tuple[float, float], seconds: float,
                       estimator: IcrEstimator, dt: float = 0.02, *, noise: float = 0.0,
                       seed: int = 0) -> DiffDriveModel:
    model = DiffDriveModel(config)
    rng = random.Random(seed)
    for k in range(round(seconds / dt) + 1):
        x, y, theta = model.true_pose
        if noise:
            x, y, theta = (x + rng.gauss(0, noise), y + rng.gauss(0, noise),
                           theta + rng.gauss(0, noise))
        estimator.update(round(k * dt * 1e9), x, y, theta, twist[1])
        model.advance(*twist, dt, 0.005)
    return model


def test_a_constant_turn_gives_the_centre_of_rotation_and_the_slide_exactly() -> None:
    # v = 0.6, omega = 0.5 on a base whose centre of rotation lies c = 0.12 ahead of
    # base_link: base_link slides at -c omega. Every interval's estimate is exact (the sinc
    # correction), so the sums are those of constant values:
    # x = c omega z W / (omega z W + S0), W = sum over n intervals of e^(-(n-1-i) h / T) h.
    estimator = IcrEstimator(SlipConfig('icr', window=5.0))
    drive_and_estimate(exact(lateral_slip=0.12), (0.6, 0.5), 3.0, estimator)
    assert estimator.v_lateral == pytest.approx(-0.12 * 0.5, abs=1e-9)
    assert estimator.omega == pytest.approx(0.5, abs=1e-9)
    n, h = 150, 0.02
    weight = sum(math.exp(-(n - 1 - i) * h / 5.0) * h for i in range(n))
    expected = 0.12 * 0.25 * weight / (0.25 * weight + PRIOR_WEIGHT)
    assert estimator.icr == pytest.approx(expected, rel=1e-9)
    assert 0.118 < estimator.icr < 0.12
    assert estimator.lateral_velocity(0.3) == pytest.approx(-estimator.icr * 0.3)


def test_the_estimate_is_unbiased_under_odometry_noise() -> None:
    # 1 mm / 1 mrad of white noise on every pose at 50 Hz: the measured yaw rate then has a
    # noise of 0.07 rad/s, which biases plain least squares towards 0 (errors in the
    # regressor); the instrument (the reference's omega_r) is free of it.
    noisy = IcrEstimator(ICR)
    drive_and_estimate(exact(lateral_slip=0.1), (0.8, 0.25), 20.0, noisy, noise=1e-3)
    assert noisy.icr == pytest.approx(0.1, rel=0.03)
    # Plain least squares (instrument = the measured omega) on the same data, for contrast.
    rng = random.Random(0)
    model = DiffDriveModel(exact(lateral_slip=0.1))
    last, sum_vw, sum_ww = None, 0.0, 0.0
    for k in range(1001):
        x, y, theta = (value + rng.gauss(0, 1e-3) for value in model.true_pose)
        if last is not None:
            turn = theta - last[2]
            mid = last[2] + turn / 2
            v_y = (-math.sin(mid) * (x - last[0]) + math.cos(mid) * (y - last[1])) / 0.02
            w = math.exp(-(1000 - k) * 0.02 / 5.0)
            sum_vw += w * v_y * turn
            sum_ww += w * turn * turn / 0.02
        last = (x, y, theta)
        model.advance(0.8, 0.25, 0.02, 0.005)
    assert -sum_vw / sum_ww < 0.09  # biased low by the noise


def test_a_base_that_does_not_turn_or_move_adds_nothing() -> None:
    estimator = IcrEstimator(ICR)
    model = drive_and_estimate(exact(lateral_slip=0.1), (0.5, 0.4), 10.0, estimator)
    x, y, theta = model.true_pose
    estimator.update(round(10.02e9), x, y, theta, 0.4)  # the last interval of motion
    learned = estimator.icr
    assert learned == pytest.approx(0.1, rel=0.01)
    # Stopped (the base held at zero) for 5 s with the reference still turning: v_y = 0 and
    # omega = 0 add nothing to either sum; only the forgetting acts, which shrinks both
    # sums alike, so the estimate can only relax towards the prior 0, never grow.
    values = []
    for k in range(2, 252):
        estimator.update(round((10.0 + 0.02 * k) * 1e9), x, y, theta, 0.4)
        values.append(estimator.icr)
    assert all(0.0 < b <= a <= learned for a, b in zip([learned, *values], values))
    assert values[-1] > 0.9 * learned


def test_the_estimate_is_clamped_and_long_intervals_restart_the_difference() -> None:
    estimator = IcrEstimator(SlipConfig('icr', icr_max=0.2))
    drive_and_estimate(exact(lateral_slip=0.5), (0.5, 0.4), 5.0, estimator)
    assert estimator.icr == 0.2
    estimator.reset()
    assert estimator.icr == 0.0
    # Two poses 0.6 s apart (longer than MAX_INTERVAL_NS): no difference is taken.
    estimator.update(0, 0.0, 0.0, 0.0, 0.4)
    estimator.update(600_000_000, 0.0, 0.3, 0.4, 0.4)
    assert estimator.icr == 0.0 and estimator.v_lateral == 0.0


def test_a_jump_of_the_pose_is_not_slip() -> None:
    # A localiser's correction moves the odometry frame between two stamps 20 ms apart: by
    # 0.1 m sideways and 0.05 rad (a rigid motion, the track after it is as consistent as
    # before). That interval shows 5 m/s of "slide"; taken as motion it would double the
    # estimate. It is skipped, and the estimate is the one without the jump.
    clean, jumped = IcrEstimator(ICR), IcrEstimator(ICR)
    model = DiffDriveModel(exact(lateral_slip=0.1))
    turn = 0.0
    pivot = origin = (0.0, 0.0)
    for k in range(501):
        x, y, theta = model.true_pose
        stamp = round(k * 0.02e9)
        clean.update(stamp, x, y, theta, 0.25)
        if k == 250:
            turn, origin = 0.05, (x, y)
            pivot = (x - 0.1 * math.sin(theta), y + 0.1 * math.cos(theta))
        if turn:
            c, s = math.cos(turn), math.sin(turn)
            dx, dy = x - origin[0], y - origin[1]
            x, y, theta = pivot[0] + c * dx - s * dy, pivot[1] + s * dx + c * dy, theta + turn
        jumped.update(stamp, x, y, theta, 0.25)
        model.advance(0.8, 0.25, 0.02, 0.005)
    assert jumped.jumps == 1 and clean.jumps == 0
    assert jumped.icr == pytest.approx(clean.icr, rel=0.01)
    assert clean.icr == pytest.approx(0.1, rel=0.02)


@pytest.mark.parametrize('kwargs, message', [
    ({'mode': 'ice'}, r"slip_compensation must be one of none, icr, got 'ice'"),
    ({'window': 0.0}, r'slip_window must be finite and > 0, got 0.0'),
    ({'icr_max': math.inf}, r'slip_icr_max must be finite and > 0, got inf'),
])
def test_bad_settings(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=f'^{message}$'):
        SlipConfig(**kwargs)  # type: ignore[arg-type]


# -- in the controller, closed loop on core.sim.on_base -------------------------------------------

SCENARIO_BASES = ('skid_steer_calibrated', 'skid_steer')


def on_base(name: str, **options: object) -> tuple[float, float]:
    from unicycle_tracking.core.params.scenario import load_scenario
    s = load_scenario(name)
    config, schedule = base(name)
    run = simulate_on_base(s.profile, s.gains, s.start, duration=s.duration, config=config,
                           schedule=schedule, **options)  # type: ignore[arg-type]
    return run.after(15.0)


def test_off_is_the_papers_controller_step_for_step() -> None:
    profile = ConstantTwist(0.8, 0.25)
    start = StartPose(0.3, -0.2, 0.4)
    runs = [simulate_on_base(profile, GAINS, start, duration=6.0,
                             config=exact(lateral_slip=0.1), schedule=OdomSchedule(50.0),
                             **({} if slip is None else {'slip': slip}))
            for slip in (None, SlipConfig('none'))]
    assert (runs[0].command == runs[1].command).all()
    core = TrackingCore(GAINS, Envelope(0.8, 0.8, 0.25), slip=SlipConfig('none'))
    assert core.slip is None


def test_on_a_slipping_unicycle_the_compensation_removes_the_offset() -> None:
    # A circle (v_r = 0.8, omega_r = 0.25) on an exact base sliding out of the turn at
    # v_y = -c omega, c = 0.1. In steady state e' = 0 and the heading is alpha (measured
    # alpha'), so the base's velocity R(alpha) (v, v_y) differs from the law's (D, N) by the
    # slide alone: 0 = -k_e e + R(alpha) (0, v_y), ||e|| = c omega_r / k_e = 50 mm for the
    # paper's law. With the estimate x of c the slide left is (c - x) omega_r.
    from unicycle_tracking.core.law.alpha_dot import AlphaDotConfig
    from unicycle_tracking.core.sim.on_base import core_controller
    profile = ConstantTwist(0.8, 0.25)
    start = StartPose(0.4, 0.4, 0.2)
    config = exact(lateral_slip=0.1)
    measured = AlphaDotConfig('measured')
    paper = simulate_on_base(profile, GAINS, start, duration=30.0, config=config,
                             schedule=OdomSchedule(50.0), alpha_dot=measured)
    assert paper.e_truth[-1] == pytest.approx(0.1 * 0.25 / 0.5, abs=1e-5)
    core = TrackingCore(GAINS, profile.envelope(30.0), exact_alignment=True,
                        alpha_dot=measured, slip=ICR)
    compensated = simulate_on_base(profile, GAINS, start, duration=30.0, config=config,
                                   schedule=OdomSchedule(50.0),
                                   controller=core_controller(core))
    assert core.slip is not None and 0.099 < core.slip.icr < 0.1
    assert compensated.e_truth[-1] == pytest.approx((0.1 - core.slip.icr) * 0.25 / 0.5,
                                                    abs=1e-5)


def test_the_compensation_meets_the_target_on_the_calibrated_base() -> None:
    # The target (25 % under the finite-difference implementation, which is alpha_dot:
    # measured with tau = 0 and no restarts) in max and in mean, after 15 s, ground truth.
    from unicycle_tracking.core.law.alpha_dot import AlphaDotConfig
    simple = on_base('skid_steer_calibrated',
                     alpha_dot=AlphaDotConfig('measured', time_constant=0.0, max_gap=10.0))
    for options in ({'slip': ICR}, {'slip': ICR, 'alpha_dot': AlphaDotConfig('measured')}):
        result = on_base('skid_steer_calibrated', **options)
        assert result[0] <= 0.75 * simple[0] and result[1] <= 0.75 * simple[1], options
    # On the uncalibrated base the yaw deficit is not a slide: omega_scale takes it.
    skid = on_base('skid_steer', slip=ICR, omega_scale=1.5,
                   alpha_dot=AlphaDotConfig('measured'))
    skid_simple = on_base('skid_steer', omega_scale=1.5, alpha_dot=AlphaDotConfig(
        'measured', time_constant=0.0, max_gap=10.0))
    assert skid[0] <= 0.75 * skid_simple[0] and skid[1] <= 0.75 * skid_simple[1]


def learned_core(alpha_dot: str = 'analytic') -> TrackingCore:
    """Return a controller core that has tracked a circle on a slipping base for 5 s."""
    from unicycle_tracking.core.law.alpha_dot import AlphaDotConfig
    from unicycle_tracking.core.sim.on_base import core_controller
    profile = ConstantTwist(0.8, 0.25)
    core = TrackingCore(GAINS, profile.envelope(5.0), exact_alignment=True, slip=ICR,
                        alpha_dot=AlphaDotConfig(alpha_dot))
    simulate_on_base(profile, GAINS, StartPose(0.0, 0.0, 0.0), duration=5.0,
                     config=exact(lateral_slip=0.1), schedule=OdomSchedule(50.0),
                     controller=core_controller(core))
    assert core.slip is not None and core.slip.icr > 0.09
    return core


def test_a_replacing_trajectory_or_a_new_anchor_restarts_the_estimate() -> None:
    core = learned_core()
    assert core.slip is not None
    core.set_trajectory(None, 1_000)  # the first trajectory announced: nothing to replace
    core.set_trajectory(None, 1_000)  # a copy of it: the same trajectory
    assert core.slip.icr > 0.09
    core.set_trajectory(None, 2_000)  # a trajectory that replaces it
    assert core.slip.icr == 0.0
    core = learned_core()
    core.request_anchor()
    assert core.slip is not None and core.slip.icr == 0.0
    # With the measured alpha' the restart also restarts its filter: the slip-corrected
    # alpha steps back by the side-slip angle, which must not become an alpha' spike.
    core = learned_core('measured')
    assert core.alpha_rate is not None
    restarts = core.alpha_rate.restarts
    core.set_trajectory(None, 1_000)
    core.set_trajectory(None, 2_000)
    profile = ConstantTwist(0.8, 0.25)
    stamp = 5_020_000_000
    ref = profile.sample(stamp * 1e-9)
    half = 0.5 * ref.theta
    core.accept_reference_pose(stamp, ref.x, ref.y, (0.0, 0.0, math.sin(half), math.cos(half)),
                               ref.v, ref.omega)
    core.accept_reference_accel(stamp, ref.dv, ref.domega)
    _, x, y, theta = core.odom  # type: ignore[misc]
    core.accept_odometry(stamp, x + 0.016, y, (0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2)))
    step = core.compute()
    assert step is not None and core.alpha_rate.restarts == restarts + 1


# -- robustness on the calibrated base (core.sim.on_base) ---------------------------------------

Pose = tuple[float, float, float]


def played(first: ConstantTwist, second: ConstantTwist, switch: float, core: TrackingCore,
           *, announce: bool, probe: dict[str, float]) -> tuple[Controller, list[object]]:
    """Return a controller that tracks `first` until `switch` (s), then `second`.

    `second` starts where `first` is at the switch (a trajectory replaced mid-way, without
    a blend). With `announce` the core is told, as the node tells it on a new
    reference_path; `probe` gets the estimate just before and after the switch.
    """
    from unicycle_tracking.core.sim.on_base import core_controller
    control = core_controller(core)
    refs: list[object] = []
    start_ns = round(switch * 1e9)

    def step(stamp_ns: int, pose: Pose, ref: ReferenceSample) -> tuple[float, float]:
        t = stamp_ns * 1e-9
        ref = (first.sample(t) if stamp_ns < start_ns else
               second.sample(t - switch)._replace(t=t))
        assert core.slip is not None
        if stamp_ns >= start_ns and 'before' not in probe:
            probe['before'] = core.slip.icr
            if announce:
                core.set_trajectory(None, 0)
                core.set_trajectory(None, start_ns)
            probe['after'] = core.slip.icr
        refs.append(ref)
        return control(stamp_ns, pose, ref)

    return step, refs


def errors(run: object, refs: list[object]) -> np.ndarray:
    """Return ||(e_x, e_y)|| of the run's ground truth against the references played."""
    truth = run.truth  # type: ignore[attr-defined]
    out = []
    for (x, y, _), ref in zip(truth, refs):
        e_x, e_y, _ = tracking_error(x, y, 0.0, ref.x, ref.y, ref.theta)  # type: ignore
        out.append(math.hypot(e_x, e_y))
    return np.asarray(out)


def limits_then_circle(announce: bool) -> tuple[object, np.ndarray, dict[str, float]]:
    # 0-5 s: a reference faster (1.3 m/s) and turning faster (2.6 rad/s) than the base can
    # (1 m/s, 2 rad/s): the command stays beyond the base's limits, which hold it there.
    # Then a feasible circle from where that reference is.
    config, schedule = base('skid_steer_calibrated')
    fast = ConstantTwist(1.3, 2.6)
    x, y, theta = fast.sample(5.0)[1:4]
    circle = ConstantTwist(0.8, 0.25, x, y, theta)
    core = TrackingCore(GAINS, Envelope(0.8, 1.3, 2.6), exact_alignment=True, slip=ICR)
    probe: dict[str, float] = {}
    step, refs = played(fast, circle, 5.0, core, announce=announce, probe=probe)
    run = simulate_on_base(fast, GAINS, StartPose(0.0, 0.0, 0.0), duration=30.0,
                           config=config, schedule=schedule, controller=step)
    t, command = run.t, run.command
    h = np.diff(t)
    # omega beyond the base's angular limit for the whole 5 s, v beyond its own for most.
    assert h[np.abs(command[:-1, 1]) > config.angular_speed_max].sum() >= 4.95
    assert h[command[:-1, 0] > config.linear_speed_max].sum() >= 3.5
    return run, errors(run, refs), probe


def test_held_at_the_base_limits_for_5_s_the_estimate_holds_and_the_loop_converges() -> None:
    run, e, probe = limits_then_circle(announce=False)
    # The base turned at its 2 rad/s limit while the reference asked 2.6: the instrument
    # only scales both sums, so the estimate is still the base's c = 0.1, not wound up.
    assert probe['before'] == pytest.approx(0.1, rel=0.05)
    assert np.isfinite(run.command).all()  # type: ignore[attr-defined]
    t = run.t  # type: ignore[attr-defined]
    assert e[t >= 25.0].max() < 5e-3  # converged onto the circle, the slide compensated


def test_a_trajectory_replaced_mid_way_restarts_the_estimate_and_converges() -> None:
    run, e, probe = limits_then_circle(announce=True)
    assert probe['before'] > 0.09 and probe['after'] == 0.0
    t = run.t  # type: ignore[attr-defined]
    assert e[t >= 25.0].max() < 5e-3


def noisy(control: Controller, std: float, seed: int = 0) -> Controller:
    """Return the controller fed poses with white Gaussian noise (std in m and in rad)."""
    rng = random.Random(seed)

    def step(stamp_ns: int, pose: Pose, ref: ReferenceSample) -> tuple[float, float]:
        return control(stamp_ns, tuple(p + rng.gauss(0.0, std) for p in pose), ref)

    return step


def test_noisy_odometry_with_gaps() -> None:
    # 1 mm / 1 mrad of white noise on every pose, and gaps of up to 0.2 s three times a
    # second on average (the base's own: 0.5 /s). "simple" is the law with alpha' a plain
    # finite difference (alpha_dot measured, tau = 0, never restarted).
    from unicycle_tracking.core.law.alpha_dot import AlphaDotConfig
    from unicycle_tracking.core.params.scenario import load_scenario
    from unicycle_tracking.core.sim.on_base import core_controller
    s = load_scenario('skid_steer_calibrated')
    config, _ = base('skid_steer_calibrated')
    schedule = OdomSchedule(54.05, 0.0025, gap_rate=3.0, gap_max=0.2, seed=3)
    options = {'simple': {'alpha_dot': AlphaDotConfig('measured', 0.0, 10.0)},
               'analytic': {}, 'icr': {'slip': ICR},
               'icr + measured': {'slip': ICR, 'alpha_dot': AlphaDotConfig('measured')}}
    results = {}
    for name, kwargs in options.items():
        core = TrackingCore(s.gains, s.envelope, exact_alignment=True,
                            **kwargs)  # type: ignore[arg-type]
        run = simulate_on_base(s.profile, s.gains, s.start, duration=s.duration,
                               config=config, schedule=schedule,
                               controller=noisy(core_controller(core), 1e-3))
        late = run.command[run.t >= 15.0, 1]
        results[name] = (*run.after(15.0), float(np.sqrt(np.mean(np.diff(late) ** 2))))
        if core.slip is not None:
            assert core.slip.icr == pytest.approx(0.1, rel=0.05)
    print(results)
    for name in ('icr', 'icr + measured'):
        assert results[name][0] <= 0.75 * results['simple'][0]
        assert results[name][1] <= 0.75 * results['simple'][1]
    # The compensation passes no more of the noise to omega than the law it modifies.
    assert results['icr'][2] <= 1.2 * results['analytic'][2]
    assert results['icr + measured'][2] <= 1.2 * results['simple'][2]


def test_the_stop_at_the_end_is_the_papers_controllers() -> None:
    # The trajectory ends at 20 s at speed (~0.8 m/s): the controller commands zero from the
    # first odometry past the end, the base brakes at its own 1 m/s^2. The compensation acts
    # in the law only, so after the end nothing of it is left: every command is zero and the
    # estimate stays where it was; the base travels no further than under the paper's law.
    from unicycle_tracking.core.params.scenario import load_scenario
    from unicycle_tracking.core.sim.on_base import core_controller
    s = load_scenario('skid_steer_calibrated')
    config, schedule = base('skid_steer_calibrated')
    travelled = {}
    for name, slip in (('paper', None), ('icr', ICR)):
        core = TrackingCore(s.gains, s.envelope, exact_alignment=True, slip=slip)
        core.set_trajectory(20_000_000_000, 0)
        estimates: list[float] = []
        control = core_controller(core)

        def step(stamp_ns: int, pose: Pose, ref: ReferenceSample,
                 control: Controller = control, core: TrackingCore = core,
                 estimates: list[float] = estimates) -> tuple[float, float]:
            command = control(stamp_ns, pose, ref)
            if core.slip is not None and stamp_ns > 20_000_000_000:
                estimates.append(core.slip.icr)
            return command

        run = simulate_on_base(s.profile, s.gains, s.start, duration=25.0, config=config,
                               schedule=schedule, controller=step)
        after = run.t > 20.0
        assert (run.command[after] == 0.0).all()
        assert len(set(estimates)) <= 1
        path = run.truth[run.t >= 20.0, :2]
        travelled[name] = float(np.hypot(*np.diff(path, axis=0).T).sum())
    print(travelled)
    assert travelled['icr'] <= travelled['paper'] + 1e-3  # it pushes nothing after the end
    # At most an odometry interval (0.2 s at most) at 0.85 m/s, the motor lag (0.1 s) at
    # that speed, and braking at 1 m/s^2.
    assert travelled['icr'] <= 0.85 * (0.2 + 0.1) + 0.85 ** 2 / 2.0


@pytest.mark.parametrize('name', SCENARIO_BASES)
def test_each_shipped_files_settings_beat_the_simple_law_by_a_quarter_on_its_base(
        name: str) -> None:
    # The controller settings as the node reads them from the file (ControllerConfig), on
    # the file's own base; the finite-difference law with the same omega_scale as the
    # comparison. The target: 25 % under it in max and mean of ||e|| after 15 s.
    from unicycle_tracking.core.law.alpha_dot import AlphaDotConfig
    from unicycle_tracking.core.params.config import ControllerConfig
    path = resolve_scenario_path(name)
    params = merge_sections(load_parameter_file(path), str(path))
    settings = ControllerConfig.from_params(params, where=name)
    assert settings.slip_config.mode == 'icr'
    tuned = on_base(name, alpha_dot=settings.alpha_dot_config, slip=settings.slip_config,
                    omega_scale=settings.omega_scale)
    simple = on_base(name, alpha_dot=AlphaDotConfig('measured', 0.0, 10.0),
                     omega_scale=settings.omega_scale)
    assert tuned[0] <= 0.75 * simple[0] and tuned[1] <= 0.75 * simple[1]
    # With the paper's analytic alpha' and no compensation the same base is worse than
    # under the finite difference, as the held-out base was.
    paper = on_base(name, omega_scale=settings.omega_scale)
    assert paper[0] > simple[0] and paper[1] > simple[1]


def test_omega_scale_over_turns_a_base_with_the_slide_into_the_turn() -> None:
    # A calibrated base whose centre of rotation lies behind base_link (x_icr < 0: it slides
    # into the turn, as the held-out base's ordering suggests): omega_scale 1.5 makes the
    # error worse than the paper's law, the estimated compensation does not (its sign is
    # learned).
    from unicycle_tracking.core.params.scenario import load_scenario
    s = load_scenario('skid_steer_calibrated')
    config, schedule = base('skid_steer_calibrated')
    config = dataclasses.replace(config, lateral_slip=-0.25)
    results = {}
    for label, options in (('paper', {}), ('scale', {'omega_scale': 1.5}), ('icr', {'slip': ICR})):
        run = simulate_on_base(s.profile, s.gains, s.start, duration=s.duration,
                               config=config, schedule=schedule, **options)
        results[label] = run.after(15.0)
    assert results['scale'][0] > results['paper'][0] > 4 * results['icr'][0]


@pytest.mark.parametrize('line, message', [
    ('slip_compensation: ice', "slip_compensation: 'ice' is not one of none, icr"),
    ('slip_window: 0.0', r'slip_window: 0.0 is outside \[0.1, 10000\]'),
    ('slip_icr_max: 20.0', r'slip_icr_max: 20.0 is outside \[0.001, 10\]'),
])
def test_a_bad_setting_is_one_line_and_exit_2(tmp_path: Path, line: str, message: str,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    from unicycle_tracking.cli import main
    path = tmp_path / 'bad.yaml'
    path.write_text('/**:\n  ros__parameters:\n    duration: 5.0\n'
                    f'tracking_controller:\n  ros__parameters:\n    {line}\n', encoding='utf-8')
    assert main(['bounds', str(path)]) == 2
    err = capsys.readouterr().err
    assert re.fullmatch(f'error: {re.escape(str(path))}: tracking_controller: {message}\n', err)


def test_the_status_reports_the_estimate() -> None:
    core = learned_core()
    assert core.slip is not None
    assert float(core.status().values['slip_icr']) == pytest.approx(core.slip.icr, abs=1e-4)
    plain = TrackingCore(GAINS, Envelope(0.8, 0.8, 0.25))
    assert 'slip_icr' not in plain.status().values


@pytest.mark.parametrize('icr, lag', [(-0.25, 0.2), (-0.1, 0.05), (0.25, 0.2), (0.25, 0.05)])
def test_the_target_holds_across_plausible_bases(icr: float, lag: float) -> None:
    # The held-out base's slide and lag are not known: on the calibrated emulation with the
    # centre of rotation from 0.25 m behind to 0.25 m ahead of base_link and motor lags of
    # 50-200 ms, icr stays 25 % under the finite-difference law in max and mean.
    from unicycle_tracking.core.law.alpha_dot import AlphaDotConfig
    from unicycle_tracking.core.params.scenario import load_scenario
    s = load_scenario('skid_steer_calibrated')
    config, schedule = base('skid_steer_calibrated')
    config = dataclasses.replace(config, lateral_slip=icr, motor_time_constant=lag)
    results = [simulate_on_base(s.profile, s.gains, s.start, duration=s.duration,
                                config=config, schedule=schedule,
                                **options).after(15.0)  # type: ignore[arg-type]
               for options in ({'slip': ICR},
                               {'alpha_dot': AlphaDotConfig('measured', 0.0, 10.0)})]
    assert results[0][0] <= 0.75 * results[1][0] and results[0][1] <= 0.75 * results[1][1]


def test_the_compensation_is_for_the_cascade_law_only(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    from unicycle_tracking.cli import main
    from unicycle_tracking.core.law.registry import matched_gains
    path = tmp_path / 'kanayama.yaml'
    path.write_text('/**:\n  ros__parameters:\n    duration: 5.0\n    law: kanayama\n'
                    'tracking_controller:\n  ros__parameters:\n'
                    '    slip_compensation: icr\n', encoding='utf-8')
    assert main(['bounds', str(path)]) == 2
    assert capsys.readouterr().err == (f'error: {path}: slip_compensation: icr applies to the '
                                       'cascade law only, not to kanayama\n')
    kanayama = matched_gains(GAINS, Envelope(0.8, 0.8, 0.25))['kanayama']
    with pytest.raises(ConfigError, match='^slip_compensation: icr applies to the cascade law '
                                          'only, not to kanayama$'):
        TrackingCore(kanayama, Envelope(0.8, 0.8, 0.25), slip=ICR)
