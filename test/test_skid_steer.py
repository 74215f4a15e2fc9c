"""The skid-steer base model, its odometry clock, and the controller on it, without ROS.

Expectations are independent of the code under test: hand-computed kinematics (circles of
the point that does not slip, the yaw deficit, the saturation factor, braking distances),
the statistics of the odometry clock, the pure simulator for the ideal base, and a simple
implementation of the law written here (alpha' as a plain finite difference of the measured
alpha), the baseline the tuned controller is compared against.
"""

from __future__ import annotations

import math
import statistics

import pytest

from unicycle_tracking.core.errors import ConfigError, ScenarioError
from unicycle_tracking.core.kinematics import integrate_arc
from unicycle_tracking.core.law.alpha_dot import AlphaDotConfig
from unicycle_tracking.core.law.cascade import Gains, cascade_law, tracking_error
from unicycle_tracking.core.params.scenario import (
    base_from_params, load_parameter_file, load_scenario, merge_sections, resolve_scenario_path)
from unicycle_tracking.core.reference.profile import ReferenceSample
from unicycle_tracking.core.sim.diffdrive import DiffDriveConfig, DiffDriveModel, OdomSchedule
from unicycle_tracking.core.sim.on_base import Controller, simulate_on_base
from unicycle_tracking.core.sim.pure import simulate_sampled

def exact(**skid: object) -> DiffDriveConfig:
    """Return an exact base (no lag, quantisation or limits) with these skid options."""
    return DiffDriveConfig(motor_time_constant=0.0, ticks_per_rev=0,
                           wheel_speed_max=math.inf, **skid)  # type: ignore[arg-type]


def drive(model: DiffDriveModel, v: float, omega: float, duration: float,
          dt: float = 0.005) -> None:
    for _ in range(round(duration / dt)):
        model.step(v, omega, dt)


# -- the skid model ---------------------------------------------------------------------------

def test_yaw_efficiency_turns_less_than_the_wheels_ask() -> None:
    eta, v, omega, duration = 0.6, 0.5, 0.3, 2.0
    model = DiffDriveModel(exact(yaw_efficiency=eta))
    drive(model, v, omega, duration)
    turned = eta * omega * duration  # 0.36 rad, not 0.6
    radius = v / (eta * omega)
    assert model.theta == pytest.approx(turned, abs=1e-12)
    assert model.x == pytest.approx(radius * math.sin(turned), abs=1e-9)
    assert model.y == pytest.approx(radius * (1.0 - math.cos(turned)), abs=1e-9)
    assert model.true_twist == pytest.approx((v, eta * omega), abs=1e-12)
    # Encoders see the wheels, not the scrub: their heading turns the full 0.6 rad.
    assert model.odom_theta == pytest.approx(omega * duration, abs=1e-12)


def test_lateral_slip_moves_base_link_around_the_point_that_does_not_slip() -> None:
    c, v, omega, duration = 0.1, 0.6, 0.4, 3.0
    model = DiffDriveModel(exact(lateral_slip=c))
    drive(model, v, omega, duration)
    # P = base_link + c (cos, sin) moves on the unicycle circle of radius v / omega; it
    # starts at (c, 0), and base_link is c behind it.
    theta = omega * duration
    px = c + v / omega * math.sin(theta)
    py = v / omega * (1.0 - math.cos(theta))
    assert model.theta == pytest.approx(theta, abs=1e-12)
    assert model.x == pytest.approx(px - c * math.cos(theta), abs=1e-9)
    assert model.y == pytest.approx(py - c * math.sin(theta), abs=1e-9)
    # base_link's body velocity is (v, -c omega): out of the turn, 0.04 m/s here.
    assert model.v_lateral == pytest.approx(-c * omega, abs=1e-12)
    x0, y0, th0 = model.true_pose
    model.step(v, omega, 1e-4)
    dx, dy = model.x - x0, model.y - y0
    mid = th0 + 0.5 * omega * 1e-4
    assert (math.cos(mid) * dx + math.sin(mid) * dy) / 1e-4 == pytest.approx(v, abs=1e-6)
    assert (-math.sin(mid) * dx + math.cos(mid) * dy) / 1e-4 == pytest.approx(-c * omega,
                                                                             abs=1e-6)


def test_turning_on_the_spot_circles_around_the_centre_of_rotation() -> None:
    c = 0.1
    model = DiffDriveModel(exact(lateral_slip=c, yaw_efficiency=0.5))
    drive(model, 0.0, 2.0, math.pi / 2, dt=math.pi / 2 / 500)  # turns eta * pi = pi/2 rad
    # The centre (c, 0) stays; base_link goes from (0, 0) a quarter turn around it: (c, -c).
    assert model.theta == pytest.approx(math.pi / 2, abs=1e-12)
    assert (model.x, model.y) == pytest.approx((c, -c), abs=1e-12)


def test_saturation_scales_both_sides_and_then_the_scrub_applies() -> None:
    # The emulated skid-steer base: r = 0.165 m, track 0.555 m, 7 rad/s per side.
    cfg = DiffDriveConfig(wheel_radius=0.165, wheel_separation=0.555, wheel_speed_max=7.0,
                          motor_time_constant=0.0, ticks_per_rev=0, yaw_efficiency=2 / 3)
    left, right = cfg.wheel_targets(1.0, 2.0)
    # Unlimited: (1 - 0.555) / 0.165 = 2.697 and (1 + 0.555) / 0.165 = 9.424 rad/s; the
    # faster side is at 7 rad/s, and both are scaled by 7 / 9.424 = 0.7428.
    scale = 7.0 / ((1.0 + 0.555) / 0.165)
    assert right == pytest.approx(7.0, rel=1e-12)
    assert left == pytest.approx(scale * (1.0 - 0.555) / 0.165, rel=1e-12)
    model = DiffDriveModel(cfg)
    model.step(1.0, 2.0, 0.01)
    v, omega = model.true_twist
    assert v == pytest.approx(scale * 1.0, rel=1e-12)  # 0.743 m/s
    assert omega == pytest.approx(2 / 3 * scale * 2.0, rel=1e-12)  # the curvature, then eta


def test_speed_limiter_ramps_and_brakes_at_the_acceleration_limit() -> None:
    cfg = exact(linear_accel_max=1.0, linear_speed_max=0.7, angular_accel_max=2.0,
                angular_speed_max=0.5)
    assert cfg.limit_command(2.0, -3.0, (0.0, 0.0), 0.1) == pytest.approx((0.1, -0.2))
    assert cfg.limit_command(2.0, -3.0, (0.65, -0.45), 0.1) == pytest.approx((0.7, -0.5))
    assert cfg.limit_command(0.3, 0.1, (0.35, 0.0), 0.1) == pytest.approx((0.3, 0.1))
    model = DiffDriveModel(exact(linear_accel_max=1.0))
    drive(model, 0.8, 0.0, 0.5)
    assert model.true_twist[0] == pytest.approx(0.5, abs=1e-9)  # a t
    assert model.x == pytest.approx(0.5 * 1.0 * 0.5 ** 2, abs=0.005 * 0.5)  # a t^2 / 2
    drive(model, 0.8, 0.0, 1.5)
    assert model.true_twist[0] == pytest.approx(0.8, abs=1e-12)
    x_stop = model.x
    drive(model, 0.0, 0.0, 2.0)  # the zero command after a timeout: brakes at 1 m/s^2
    assert model.true_twist[0] == 0.0
    assert model.x - x_stop == pytest.approx(0.8 ** 2 / 2.0, abs=0.005 * 0.8)


def test_ground_truth_odometry_sees_the_slip() -> None:
    model = DiffDriveModel(DiffDriveConfig(yaw_efficiency=0.7, lateral_slip=0.1,
                                           odom_source='ground_truth'), 1.0, 2.0, 0.5)
    drive(model, 0.8, 0.5, 2.0)
    assert model.odom_pose == model.true_pose
    assert model.odom_twist == model.true_twist
    encoders = DiffDriveModel(DiffDriveConfig(yaw_efficiency=0.7, lateral_slip=0.1),
                              1.0, 2.0, 0.5)
    drive(encoders, 0.8, 0.5, 2.0)
    assert encoders.true_pose == pytest.approx(model.true_pose, abs=1e-12)
    assert abs(encoders.odom_theta - encoders.theta) > 0.25  # 30 % of 1 rad: unseen


def test_defaults_are_the_ideal_differential_drive_bit_for_bit() -> None:
    plain = DiffDriveModel(DiffDriveConfig(), 0.3, -0.2, 0.1)
    explicit = DiffDriveModel(DiffDriveConfig(
        yaw_efficiency=1.0, lateral_slip=0.0, odom_source='encoders'), 0.3, -0.2, 0.1)
    for k in range(600):
        for model in (plain, explicit):
            model.step(1.2 + 0.3 * math.sin(0.01 * k), 0.8 * math.cos(0.02 * k), 0.005)
    assert explicit.true_pose == plain.true_pose and explicit.odom_pose == plain.odom_pose
    assert plain.v_lateral == 0.0 and plain.applied == (0.0, 0.0)  # no limiter state


@pytest.mark.parametrize(('kwargs', 'message'), [
    ({'yaw_efficiency': 0.0}, 'yaw_efficiency must be finite and > 0, got 0.0'),
    ({'yaw_efficiency': 1.2}, r'yaw_efficiency must be <= 1 \(a base turns at most'),
    ({'lateral_slip': math.nan}, 'lateral_slip must be finite, got nan'),
    ({'lateral_slip': '0.1'}, 'lateral_slip must be a number, got str'),
    ({'odom_source': 'gps'}, 'odom_source must be one of encoders, ground_truth'),
    ({'linear_accel_max': 0.0}, r'linear_accel_max must be finite and > 0 \(inf for none\)'),
    ({'angular_speed_max': -1.0}, 'angular_speed_max must be finite and > 0'),
])
def test_skid_config_errors(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        DiffDriveConfig(**kwargs)  # type: ignore[arg-type]


# -- the odometry clock -----------------------------------------------------------------------

def take(schedule: OdomSchedule, count: int) -> list[float]:
    intervals = schedule.intervals()
    return [next(intervals) for _ in range(count)]


def test_a_steady_clock_is_exactly_periodic() -> None:
    assert take(OdomSchedule(50.0), 5) == [0.02] * 5


def test_jitter_and_gaps_have_the_asked_statistics() -> None:
    schedule = OdomSchedule(rate=1 / 0.0185, jitter=0.0025, gap_rate=0.5, gap_max=0.2, seed=7)
    intervals = take(schedule, 20000)
    normal = [h for h in intervals if h <= 0.0185 + 0.0025 + 1e-12]
    gaps = [h for h in intervals if h > 0.0185 + 0.0025 + 1e-12]
    # Uniform over 16-21 ms: mean 18.5 ms (std 1.44 ms / sqrt(n)), edges reached.
    assert min(normal) >= 0.016 - 1e-12 and max(normal) <= 0.021 + 1e-12
    assert min(normal) < 0.0161 and max(normal) > 0.0209
    assert statistics.fmean(normal) == pytest.approx(0.0185, abs=5e-5)
    # 0.5 gaps per second over ~380 s: ~190 gaps (Poisson, std ~14), each 21-200 ms.
    total = sum(intervals)
    assert len(gaps) == pytest.approx(0.5 * total, abs=60)
    assert max(gaps) <= 0.2 and max(gaps) > 0.19
    assert take(schedule, 50) == intervals[:50]  # seeded


@pytest.mark.parametrize(('kwargs', 'message'), [
    ({'rate': 0.0}, 'odom_rate must be finite and > 0'),
    ({'rate': 50.0, 'jitter': 0.02}, r'odom_jitter must be < 1 / odom_rate = 0.02 s'),
    ({'gap_rate': 0.5, 'gap_max': 0.01}, 'odom_gap_max must be > 1 / odom_rate'),
    ({'gap_rate': -1.0}, 'odom_gap_rate must be finite and >= 0'),
    ({'gap_rate': 60.0, 'gap_max': 1.0}, r'odom_gap_rate must be <= odom_rate \(50\)'),
])
def test_schedule_errors(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        OdomSchedule(**kwargs)  # type: ignore[arg-type]


def skid_params() -> dict[str, object]:
    path = resolve_scenario_path('skid_steer')
    return merge_sections(load_parameter_file(path), str(path))


def test_the_named_configuration_is_the_held_out_base() -> None:
    config, schedule = base_from_params(skid_params())
    assert config.yaw_efficiency == pytest.approx(2 / 3, abs=1e-3)  # track x 1.5
    assert config.lateral_slip == 0.1 and config.odom_source == 'ground_truth'
    assert (config.linear_speed_max, config.linear_accel_max) == (1.0, 1.0)
    assert schedule.period - schedule.jitter == pytest.approx(0.016, abs=1e-4)
    assert schedule.period + schedule.jitter == pytest.approx(0.021, abs=1e-4)
    assert schedule.gap_max == 0.2
    mean = statistics.fmean(take(schedule, 20000))
    assert 1.0 / mean == pytest.approx(50.0, abs=2.5)  # about 50 Hz with the gaps
    with pytest.raises(ScenarioError,
                       match=r'^here: base\.yaw_efficiency: 1\.5 is outside \[0\.001, 1\]$'):
        base_from_params({**skid_params(), 'base.yaw_efficiency': 1.5}, where='here')


# -- the controller on the base ---------------------------------------------------------------

SCENARIO = load_scenario('skid_steer')
IDEAL = exact()


def simple_controller(gains: Gains, omega_scale: float = 1.0) -> Controller:
    """Return the law with alpha' = (alpha_k - alpha_k-1) / (t_k - t_k-1) of the measured alpha."""
    last: list[tuple[int, float]] = []

    def control(stamp_ns: int, pose: tuple[float, float, float], ref: ReferenceSample
                ) -> tuple[float, float]:
        e_x, e_y, e_theta = tracking_error(*pose, ref.x, ref.y, ref.theta)
        out = cascade_law(e_x, e_y, e_theta, ref.v, ref.omega, ref.dv, ref.domega,
                          gains.k_e, gains.k_mu)
        alpha_dot = 0.0
        if last:
            step = out.alpha - last[0][1]
            step = (step + math.pi) % (2 * math.pi) - math.pi
            alpha_dot = step / ((stamp_ns - last[0][0]) * 1e-9)
        last[:] = [(stamp_ns, out.alpha)]
        return out.v, (ref.omega + alpha_dot - 2 * gains.k_mu * out.mu) * omega_scale

    return control


def test_on_the_ideal_base_the_loop_is_the_pure_simulator() -> None:
    s = SCENARIO
    run = simulate_on_base(s.profile, s.gains, s.start, duration=s.duration, config=IDEAL,
                           schedule=OdomSchedule(1.0 / s.dt))
    pure = simulate_sampled(s.profile, s.gains, s.start, dt=s.dt, duration=s.duration)
    assert len(run.t) == len(pure.t)
    worst = max(math.hypot(run.truth[k, 0] - pure.x[k], run.truth[k, 1] - pure.y[k])
                for k in range(len(pure.t)))
    assert worst < 1e-9
    # The measured alpha' gives the same loop to a fraction of a millimetre there.
    measured = simulate_on_base(s.profile, s.gains, s.start, duration=s.duration,
                                config=IDEAL, schedule=OdomSchedule(1.0 / s.dt),
                                alpha_dot=AlphaDotConfig('measured'))
    assert abs(measured.after(15.0)[0] - run.after(15.0)[0]) < 1e-4


def run_on_skid(**options: object) -> tuple[float, float]:
    s = SCENARIO
    config, schedule = base_from_params(skid_params())
    return simulate_on_base(s.profile, s.gains, s.start, duration=s.duration, config=config,
                            schedule=schedule, **options).after(15.0)  # type: ignore[arg-type]


def test_the_tuned_controller_meets_the_target_on_the_skid_base() -> None:
    # The target on the held-out base: max <= 0.107 m, mean <= 0.060 m after 15 s,
    # against ground truth, with the shipped configuration's controller settings.
    params = skid_params()
    tuned = run_on_skid(alpha_dot=AlphaDotConfig(str(params['alpha_dot'])),
                        omega_scale=float(params['omega_scale']))  # type: ignore[arg-type]
    simple = run_on_skid(controller=simple_controller(SCENARIO.gains))
    analytic = run_on_skid()
    print(f'skid base, max / mean after 15 s: simple {simple[0]:.4f} / {simple[1]:.4f} m, '
          f'analytic {analytic[0]:.4f} / {analytic[1]:.4f} m, tuned {tuned[0]:.4f} / '
          f'{tuned[1]:.4f} m')
    assert tuned[0] <= 0.107 and tuned[1] <= 0.060
    assert tuned[0] <= simple[0] and tuned[1] <= simple[1]
    # On this base the paper's analytic alpha' is worse than the simple
    # finite difference, and the measured alpha' is at least as good as it.
    assert analytic[0] > simple[0] and analytic[1] > simple[1]
    measured = run_on_skid(alpha_dot=AlphaDotConfig('measured'))
    assert measured[0] <= simple[0] + 1e-4 and measured[1] <= simple[1] + 1e-4
    # With the same omega_scale, the measured alpha' still beats the analytic one.
    scaled = run_on_skid(omega_scale=1.5)
    assert tuned[0] < scaled[0] and tuned[1] < scaled[1]
    simple_scaled = run_on_skid(controller=simple_controller(SCENARIO.gains, 1.5))
    assert tuned[0] <= simple_scaled[0] + 1e-4 and tuned[1] <= simple_scaled[1] + 1e-4


def test_omega_scale_is_wrong_on_a_base_that_turns_as_told() -> None:
    # On the ideal base the scale overturns: the documented reason to keep it at 1 there.
    s = SCENARIO
    ideal = simulate_on_base(s.profile, s.gains, s.start, duration=s.duration, config=IDEAL,
                             schedule=OdomSchedule(50.0))
    scaled = simulate_on_base(s.profile, s.gains, s.start, duration=s.duration, config=IDEAL,
                              schedule=OdomSchedule(50.0), omega_scale=1.5)
    assert ideal.after(15.0)[0] < 0.002 < 0.02 < scaled.after(15.0)[0]


def test_latency_and_bad_options() -> None:
    s = SCENARIO
    with pytest.raises(ConfigError, match='latency must be finite and >= 0'):
        simulate_on_base(s.profile, s.gains, s.start, duration=1.0, latency=-1.0)
    run = simulate_on_base(s.profile, s.gains, s.start, duration=1.0, config=IDEAL,
                           schedule=OdomSchedule(50.0), latency=0.02)
    # A command a whole period late: the first step holds zero, so the robot has not moved.
    assert tuple(run.truth[1]) == pytest.approx((s.start.x, s.start.y, s.start.theta))
    x, y, theta = integrate_arc(s.start.x, s.start.y, s.start.theta, *run.command[0], 0.02)
    assert tuple(run.truth[2]) == pytest.approx((x, y, theta), abs=1e-12)
    with pytest.raises(ConfigError, match='no sample at or after t = 5 s'):
        run.after(5.0)
