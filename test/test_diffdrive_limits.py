"""The base's speed limiter (base.linear_accel_max, .angular_accel_max), by hand-computed sums."""

from __future__ import annotations

import math

import pytest

from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.sim.diffdrive import DiffDriveConfig, DiffDriveModel

H = 0.005  # one sub-step (the default physics rate, 200 Hz)


def ideal(**limits: float) -> DiffDriveModel:
    return DiffDriveModel(DiffDriveConfig(motor_time_constant=0.0, ticks_per_rev=0, **limits))


def test_the_command_ramps_at_the_acceleration_limit() -> None:
    model = ideal(linear_accel_max=2.0)
    model.advance(1.0, 0.0, 0.5, H)  # 100 sub-steps: the speed after k of them is 2 k H
    assert model.true_twist[0] == pytest.approx(1.0)
    # Distance: H * sum_{k=1}^{100} 2 k H = 2 H^2 * 5050.
    assert model.path_length == pytest.approx(2 * H * H * 5050, rel=1e-12)
    # Braking from 1 m/s to rest takes the same 100 sub-steps: H * sum_{k=0}^{99} 2 k H.
    start = model.path_length
    model.advance(0.0, 0.0, 1.0, H)
    assert model.true_twist[0] == 0.0
    assert model.path_length - start == pytest.approx(2 * H * H * 4950, rel=1e-12)
    assert model.path_length - start <= 1.0 ** 2 / (2 * 2.0)  # v^2 / (2 a)


def test_the_turn_rate_ramps_at_its_own_limit() -> None:
    model = ideal(angular_accel_max=4.0)
    model.advance(0.0, 1.0, 0.1, H)  # 20 sub-steps: omega = 4 k H, up to 0.4 rad/s
    assert model.true_twist[1] == pytest.approx(0.4)
    assert model.turning == pytest.approx(4 * H * H * 210, rel=1e-12)


def test_without_limits_the_command_passes_unchanged() -> None:
    model = ideal()
    model.advance(0.3, 0.7, 0.1, H)
    assert model.true_twist == pytest.approx((0.3, 0.7), rel=1e-12)


@pytest.mark.parametrize('name', ['linear_accel_max', 'angular_accel_max'])
@pytest.mark.parametrize('value', [0.0, -1.0, math.nan])
def test_bad_limits(name: str, value: float) -> None:
    with pytest.raises(ConfigError, match=f'{name} must be finite and > 0'):
        DiffDriveConfig(**{name: value})
