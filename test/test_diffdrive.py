"""The realistic differential-drive model (core.sim.diffdrive), without ROS."""

from __future__ import annotations

import math

from hypothesis import given, settings, strategies as st
import pytest

from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.kinematics import integrate_arc
from unicycle_tracking.core.params.schema import PARAMETERS
from unicycle_tracking.core.sim.diffdrive import (
    DEFAULT_POSE_COVARIANCE, DEFAULT_TWIST_COVARIANCE, DiffDriveConfig, DiffDriveModel,
    covariance_matrix, quantisation_bound)

IDEAL = DiffDriveConfig(motor_time_constant=0.0, ticks_per_rev=0, encoder_noise=0.0,
                        wheel_speed_max=math.inf)


def commands(t: float) -> tuple[float, float]:
    """Return a varied command: speed and turn rate change size and sign over time."""
    return 1.6 - 0.4 * math.sin(0.7 * t), 1.2 * math.sin(0.9 * t) + 0.3


def test_ideal_base_equals_the_unicycle() -> None:
    dt = 0.005
    model = DiffDriveModel(IDEAL, 1.2, -0.4, 0.3)
    x, y, theta = 1.2, -0.4, 0.3
    worst = 0.0
    for k in range(2000):  # 10 s
        v, omega = commands(k * dt)
        model.step(v, omega, dt)
        x, y, theta = integrate_arc(x, y, theta, v, omega, dt)
        worst = max(worst, math.hypot(model.x - x, model.y - y), abs(model.theta - theta))
        # Without quantisation or noise the odometry is the truth.
        worst = max(worst, math.hypot(model.odom_x - x, model.odom_y - y),
                    abs(model.odom_theta - theta))
        assert model.true_twist == pytest.approx((v, omega), abs=1e-9)
    assert worst < 1e-9
    # The odometry twist is the mean over its window (10 sub-steps).
    window = [commands(k * dt) for k in range(1990, 2000)]
    assert model.odom_twist == pytest.approx(
        (sum(c[0] for c in window) / 10, sum(c[1] for c in window) / 10), abs=1e-9)


def test_ideal_base_in_uneven_sub_steps_equals_the_unicycle() -> None:
    model = DiffDriveModel(IDEAL)
    x = y = theta = 0.0
    for k in range(300):
        v, omega = commands(k * 0.02)
        dt = 0.003 + 0.004 * ((k * 7) % 5)
        assert model.advance(v, omega, dt, max_step=0.005) == math.ceil(dt / 0.005 - 1e-9)
        x, y, theta = integrate_arc(x, y, theta, v, omega, dt)
    assert math.hypot(model.x - x, model.y - y) < 1e-9 and abs(model.theta - theta) < 1e-9


def test_motor_lag_reaches_63_percent_after_tau() -> None:
    cfg = DiffDriveConfig(motor_time_constant=0.05, ticks_per_rev=0)
    model = DiffDriveModel(cfg)
    target = cfg.wheel_targets(1.0, 0.0)
    assert target == pytest.approx((20.0, 20.0))
    model.advance(1.0, 0.0, 0.05, max_step=0.005)
    assert model.wheel_speed[0] / target[0] == pytest.approx(1.0 - math.exp(-1.0), abs=1e-12)
    assert model.true_twist[0] == pytest.approx(0.6321, abs=1e-4)
    # The wheel angle is the exact integral of the lagged speed: tau (e^-1) at t = tau.
    assert model.wheel_angle[1] == pytest.approx(20.0 * 0.05 * math.exp(-1.0), rel=1e-12)
    # The exact solution does not depend on the sub-step size.
    coarse = DiffDriveModel(cfg)
    coarse.step(1.0, 0.0, 0.05)
    assert coarse.wheel_speed == pytest.approx(model.wheel_speed, rel=1e-12)
    assert coarse.x == pytest.approx(model.x, rel=1e-12)
    # After 5 tau it is within 1 % of the target; with a zero command it decays the same way.
    model.advance(1.0, 0.0, 0.2, max_step=0.005)
    assert model.true_twist[0] == pytest.approx(1.0, abs=0.01)
    model.advance(0.0, 0.0, 0.05, max_step=0.005)
    assert model.true_twist[0] == pytest.approx((1.0 - math.exp(-5.0)) * math.exp(-1.0),
                                                rel=1e-12)


def test_wheel_speed_limit_keeps_the_curvature() -> None:
    cfg = DiffDriveConfig(wheel_speed_max=20.0, motor_time_constant=0.02)
    model = DiffDriveModel(cfg)
    top = 0.0
    for k in range(400):
        v, omega = 3.0 * math.sin(0.05 * k), 8.0 * math.cos(0.03 * k)
        model.step(v, omega, 0.005)
        left, right = cfg.wheel_targets(v, omega)
        assert max(abs(left), abs(right)) <= 20.0 + 1e-12
        if left != right and abs(v) > 1e-6:  # same curvature omega / v as the command
            body_v = cfg.wheel_radius * (left + right) / 2
            body_w = cfg.wheel_radius * (right - left) / cfg.wheel_separation
            assert body_w * v == pytest.approx(body_v * omega, rel=1e-9, abs=1e-12)
        top = max(top, *map(abs, model.wheel_speed))
    assert 19.0 < top <= 20.0 + 1e-12
    # Straight ahead the speed limit is r * wheel_speed_max.
    assert cfg.speed_max == pytest.approx(1.0)
    assert cfg.wheel_targets(5.0, 0.0) == pytest.approx((20.0, 20.0))


@settings(max_examples=25, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-6.0, 6.0), st.floats(0.0, 2 * math.pi))
def test_quantised_odometry_stays_within_the_derived_bound(v: float, omega: float,
                                                           theta: float) -> None:
    cfg = DiffDriveConfig(ticks_per_rev=256)  # coarse, so the error is visible
    model = DiffDriveModel(cfg, 0.0, 0.0, theta)
    worst_p = worst_th = 0.0
    for k in range(1000):  # 5 s at 200 Hz
        model.step(v + 0.3 * math.sin(0.01 * k), omega, 0.005)
        bound_p, bound_th = quantisation_bound(cfg, model.path_length, model.turning)
        err_p = math.hypot(model.odom_x - model.x, model.odom_y - model.y)
        err_th = abs(model.odom_theta - model.theta)
        assert err_th < bound_th + 1e-12
        assert err_p <= bound_p + 1e-12
        worst_p, worst_th = max(worst_p, err_p), max(worst_th, err_th)


def test_quantised_odometry_drifts_from_the_truth_but_not_its_heading() -> None:
    cfg = DiffDriveConfig()  # 4096 ticks/rev, r = 0.05 m: one tick is 0.077 mm at the rim
    model = DiffDriveModel(cfg)
    for k in range(4000):  # 20 s
        model.step(1.6, 0.5 * math.sin(0.25 * k * 0.005), 0.005)
    bound_p, bound_th = quantisation_bound(cfg, model.path_length, model.turning)
    err_p = math.hypot(model.odom_x - model.x, model.odom_y - model.y)
    assert 0.0 < err_p <= bound_p
    assert bound_th == pytest.approx(cfg.wheel_radius * 2 * math.pi / 4096 / 0.3)
    assert abs(model.odom_theta - model.theta) < bound_th
    assert bound_p < 0.01  # about 8 mm over 32 m


def test_noise_is_seeded_and_makes_odometry_drift() -> None:
    def run(seed: int) -> tuple[float, float, float]:
        model = DiffDriveModel(DiffDriveConfig(encoder_noise=1e-3, seed=seed))
        for _ in range(1000):
            model.step(1.0, 0.2, 0.005)
        return model.odom_pose

    assert run(3) == run(3)
    assert run(3) != run(4)
    model = DiffDriveModel(DiffDriveConfig(encoder_noise=1e-3, seed=3))
    model.advance(1.0, 0.2, 5.0, 0.005)
    assert math.hypot(model.odom_x - model.x, model.odom_y - model.y) > 1e-3


def test_at_rest_nothing_moves() -> None:
    model = DiffDriveModel(DiffDriveConfig(), 1.0, 2.0, 3.0)
    model.advance(0.0, 0.0, 2.0, 0.005)
    assert model.true_pose == (1.0, 2.0, 3.0) and model.odom_pose == (1.0, 2.0, 3.0)
    assert model.true_twist == (0.0, 0.0) and model.odom_twist == (0.0, 0.0)


def test_odom_twist_is_a_rolling_mean() -> None:
    model = DiffDriveModel(DiffDriveConfig(motor_time_constant=0.0, ticks_per_rev=0,
                                           velocity_window=4))
    for _ in range(10):
        model.step(1.0, 0.0, 0.01)
    model.step(2.0, 0.0, 0.01)
    # Three steps at 1 m/s and one at 2 m/s, equal lengths.
    assert model.odom_twist[0] == pytest.approx(1.25, abs=1e-12)


def test_covariance_defaults_and_layout() -> None:
    cfg = DiffDriveConfig()
    matrix = covariance_matrix(cfg.pose_covariance_diagonal)
    assert len(matrix) == 36 and matrix[0] == 1e-3 and matrix[35] == 1e-2
    assert sum(matrix) == pytest.approx(sum(DEFAULT_POSE_COVARIANCE))
    # The ROS parameter schema carries the same defaults as the model.
    assert tuple(PARAMETERS['base.pose_covariance_diagonal'].default) == \
        DEFAULT_POSE_COVARIANCE
    assert tuple(PARAMETERS['base.twist_covariance_diagonal'].default) == \
        DEFAULT_TWIST_COVARIANCE
    for name, field in (('wheel_radius', 'wheel_radius'),
                        ('wheel_separation', 'wheel_separation'),
                        ('wheel_speed_max', 'wheel_speed_max'),
                        ('motor_time_constant', 'motor_time_constant'),
                        ('encoder_ticks', 'ticks_per_rev'), ('encoder_noise', 'encoder_noise'),
                        ('seed', 'seed'), ('velocity_window', 'velocity_window')):
        assert PARAMETERS[f'base.{name}'].default == getattr(cfg, field), name


@pytest.mark.parametrize(('kwargs', 'message'), [
    ({'wheel_radius': 0.0}, 'wheel_radius must be finite and > 0, got 0.0'),
    ({'wheel_radius': math.nan}, 'wheel_radius must be finite and > 0'),
    ({'wheel_separation': -0.3}, 'wheel_separation must be finite and > 0, got -0.3'),
    ({'wheel_separation': math.inf}, 'wheel_separation must be finite and > 0'),
    ({'wheel_speed_max': 0.0}, r'wheel_speed_max must be finite and > 0 \(inf for none\)'),
    ({'motor_time_constant': -0.01}, 'motor_time_constant must be finite and >= 0'),
    ({'ticks_per_rev': -1}, 'ticks_per_rev must be >= 0, got -1'),
    ({'ticks_per_rev': 4096.0}, 'ticks_per_rev must be an integer, got float'),
    ({'ticks_per_rev': True}, 'ticks_per_rev must be an integer, got bool'),
    ({'encoder_noise': math.inf}, 'encoder_noise must be finite and >= 0'),
    ({'seed': -2}, 'seed must be >= 0'),
    ({'velocity_window': 0}, 'velocity_window must be >= 1, got 0'),
    ({'pose_covariance_diagonal': (1.0, 2.0)}, 'pose_covariance_diagonal needs 6 values'),
    ({'twist_covariance_diagonal': (0.0,) * 5 + (-1.0,)},
     'twist_covariance_diagonal entry must be finite and >= 0, got -1.0'),
    ({'wheel_radius': '0.05'}, 'wheel_radius must be a number, got str'),
])
def test_config_errors(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        DiffDriveConfig(**kwargs)  # type: ignore[arg-type]


def test_bad_inputs_are_errors() -> None:
    with pytest.raises(ConfigError, match='start x must be finite'):
        DiffDriveModel(DiffDriveConfig(), math.nan)
    model = DiffDriveModel()
    with pytest.raises(ConfigError, match='command must be finite'):
        model.step(math.inf, 0.0, 0.01)
    with pytest.raises(ConfigError, match='a step must be finite and > 0'):
        model.step(1.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match='max_step must be finite and > 0'):
        model.advance(1.0, 0.0, 1.0, 0.0)
    assert model.advance(1.0, 0.0, 0.0, 0.005) == 0
