"""alpha_dot: measured, the filtered derivative of alpha over uneven odometry stamps.

Expectations are independent of the filter's code: analytic derivatives of known alpha(t),
the exact response of a first-order low-pass to a ramp, and the law evaluated directly.
"""

from __future__ import annotations

import math
import random

from hypothesis import given, settings, strategies as st
import pytest

from helpers.messages import quaternion

from unicycle_tracking.core.controller.tracking import TrackingCore
from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.law.alpha_dot import AlphaDotConfig, MeasuredAlphaRate, with_alpha_dot
from unicycle_tracking.core.law.cascade import Gains, cascade_law, tracking_error
from unicycle_tracking.core.reference.envelope import Envelope
from unicycle_tracking.core.reference.profile import ReferenceSample

GAINS = Gains(0.5, 3.3)


def uneven_stamps(count: int, seed: int = 1, low: float = 0.016, high: float = 0.021
                  ) -> list[int]:
    """Return stamps (ns) 16-21 ms apart, as the held-out base's odometry."""
    rng = random.Random(seed)
    stamps = [1_000_000_000]
    for _ in range(count - 1):
        stamps.append(stamps[-1] + round(rng.uniform(low, high) * 1e9))
    return stamps


def test_plain_difference_on_uneven_stamps_is_the_midpoint_derivative() -> None:
    # alpha(t) = 0.4 sin(2 t) + 0.1 t; tau = 0: each output is the secant slope, which is
    # alpha' at the interval's midpoint to within max|alpha'''| h^2 / 24 = 3.2 h^2 / 24.
    def alpha(t: float) -> float:
        return 0.4 * math.sin(2 * t) + 0.1 * t

    def alpha_dot(t: float) -> float:
        return 0.8 * math.cos(2 * t) + 0.1

    rate = MeasuredAlphaRate(AlphaDotConfig('measured', time_constant=0.0))
    stamps = uneven_stamps(500)
    previous = None
    for stamp in stamps:
        t = stamp * 1e-9
        value = rate.update(stamp, alpha(t), analytic=alpha_dot(t))
        if previous is None:
            assert value == alpha_dot(t)  # the first sample: the analytic value, no spike
        else:
            h = t - previous
            assert value == pytest.approx(alpha_dot(previous + h / 2),
                                          abs=3.2 * h * h / 24 + 1e-9)
        previous = t


def test_filtered_ramp_converges_exactly_as_a_first_order_lag() -> None:
    # alpha = a t: every difference is exactly a, so y_k - a = (y_0 - a) prod exp(-h_i / tau)
    # over uneven h_i, starting from the analytic value y_0 given at the first sample.
    a, tau, y0 = 0.3, 0.05, -0.2
    rate = MeasuredAlphaRate(AlphaDotConfig('measured', time_constant=tau))
    stamps = uneven_stamps(60, seed=4)
    assert rate.update(stamps[0], a * stamps[0] * 1e-9, analytic=y0) == y0
    elapsed = 0.0
    for stamp, before in zip(stamps[1:], stamps):
        elapsed += (stamp - before) * 1e-9
        value = rate.update(stamp, a * stamp * 1e-9, analytic=123.0)  # ignored when running
        # prod exp(-h_i / tau) = exp(-elapsed / tau), whatever the spacing.
        assert value == pytest.approx(a + (y0 - a) * math.exp(-elapsed / tau), abs=1e-9)


def test_filtered_sinusoid_has_the_low_pass_gain_and_phase() -> None:
    # alpha = sin(w t): the continuous low-pass of alpha' gives w / sqrt(1 + (w tau)^2)
    # cos(w t - atan(w tau)). Each secant is the mean of alpha' over its interval, held over
    # that interval, which is what the exact discretisation assumes: no extra delay.
    w, tau = 2.0, 0.1
    rate = MeasuredAlphaRate(AlphaDotConfig('measured', time_constant=tau))
    gain, lag = w / math.sqrt(1 + (w * tau) ** 2), math.atan(w * tau)
    worst = 0.0
    stamps = uneven_stamps(1500, seed=9)
    for k, stamp in enumerate(stamps):
        t = stamp * 1e-9
        value = rate.update(stamp, math.sin(w * t), analytic=w * math.cos(w * t))
        if k > 200:  # 20 tau: the start has died out
            expected = gain * math.cos(w * t - lag)
            worst = max(worst, abs(value - expected))
    assert worst < 2e-3 * w  # 0.2 % of the amplitude: the discretisation and the jitter


def test_a_gap_restarts_at_the_analytic_value() -> None:
    rate = MeasuredAlphaRate(AlphaDotConfig('measured', time_constant=0.0, max_gap=0.1))
    assert rate.update(0, 0.0, analytic=5.0) == 5.0
    assert rate.update(20_000_000, 0.02, analytic=5.0) == pytest.approx(1.0)
    # 0.2 s without odometry: the difference over it is stale, take the analytic value.
    assert rate.update(220_000_000, 0.5, analytic=-0.7) == -0.7
    assert rate.update(240_000_000, 0.52, analytic=5.0) == pytest.approx(1.0)
    assert rate.restarts == 2
    # A duplicate or older stamp restarts too (the core drops those before).
    assert rate.update(240_000_000, 0.6, analytic=0.25) == 0.25


def test_the_difference_is_taken_across_the_wrap() -> None:
    rate = MeasuredAlphaRate(AlphaDotConfig('measured', time_constant=0.0))
    rate.update(0, math.pi - 0.01, analytic=1.0)
    assert rate.update(20_000_000, -math.pi + 0.01, analytic=0.0) == pytest.approx(1.0)


def test_singular_point_and_reset() -> None:
    rate = MeasuredAlphaRate(AlphaDotConfig('measured', time_constant=0.0))
    rate.update(0, 0.0, analytic=0.0)
    assert rate.update(20_000_000, 3.0, analytic=0.0, singular=True) == 0.0
    assert rate.update(40_000_000, 0.1, analytic=0.3) == 0.3  # restarted after it
    rate.reset()
    assert rate.update(60_000_000, 0.5, analytic=-0.1) == -0.1


@settings(max_examples=50, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-0.5, 0.5), st.floats(-3.0, 3.0))
def test_with_alpha_dot_replaces_only_the_feed_forward(e_x: float, e_y: float, e_theta: float,
                                                       alpha_dot: float) -> None:
    out = cascade_law(e_x, e_y, e_theta, 0.8, 0.2, 0.01, -0.02, GAINS.k_e, GAINS.k_mu)
    new = with_alpha_dot(out, 0.2, GAINS.k_mu, alpha_dot)
    assert new.omega == pytest.approx(0.2 + alpha_dot - 2 * GAINS.k_mu * out.mu, abs=1e-12)
    assert new.alpha_dot == alpha_dot
    assert new._replace(omega=out.omega, alpha_dot=out.alpha_dot) == out


@pytest.mark.parametrize(('kwargs', 'message'), [
    ({'mode': 'finite'}, 'alpha_dot must be one of analytic, measured'),
    ({'time_constant': -0.1}, 'alpha_dot_time_constant must be finite and >= 0'),
    ({'time_constant': math.inf}, 'alpha_dot_time_constant must be finite'),
    ({'max_gap': 0.0}, 'alpha_dot_max_gap must be finite and > 0, got 0.0'),
])
def test_config_errors(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        AlphaDotConfig(**kwargs)  # type: ignore[arg-type]


# -- in the controller core -------------------------------------------------------------------

def step(core: TrackingCore, stamp: int, pose: tuple[float, float, float],
         ref: ReferenceSample) -> tuple[float, float]:
    core.accept_reference_pose(stamp, ref.x, ref.y, quaternion(ref.theta), ref.v, ref.omega)
    core.accept_reference_accel(stamp, ref.dv, ref.domega)
    assert core.accept_odometry(stamp, pose[0], pose[1], quaternion(pose[2])) == ''
    result = core.compute()
    assert result is not None
    return result.v, result.omega


def test_core_uses_the_measured_alpha_dot_and_no_spike_at_the_first_sample() -> None:
    envelope = Envelope(0.7, 0.9, 0.3)
    measured = TrackingCore(GAINS, envelope, exact_alignment=True,
                            alpha_dot=AlphaDotConfig('measured', time_constant=0.0))
    analytic = TrackingCore(GAINS, envelope, exact_alignment=True)
    scaled = TrackingCore(GAINS, envelope, exact_alignment=True, omega_scale=1.5)
    stamps = uneven_stamps(30, seed=2)
    previous_alpha: tuple[int, float] | None = None
    for k, stamp in enumerate(stamps):
        t = stamp * 1e-9
        ref = ReferenceSample(t, 0.8 * t, 0.0, 0.0, 0.8, 0.1, 0.0, 0.0)
        pose = (0.8 * t + 0.3 * math.cos(t), 0.2 + 0.1 * math.sin(3 * t), 0.1 * math.cos(t))
        e = tracking_error(*pose, ref.x, ref.y, ref.theta)
        out = cascade_law(*e, ref.v, ref.omega, ref.dv, ref.domega, GAINS.k_e, GAINS.k_mu)
        if previous_alpha is None:
            alpha_dot = out.alpha_dot  # first sample: the analytic alpha'
        else:
            alpha_dot = (out.alpha - previous_alpha[1]) / ((stamp - previous_alpha[0]) * 1e-9)
        previous_alpha = (stamp, out.alpha)
        v, omega = step(measured, stamp, pose, ref)
        assert v == out.v
        assert omega == pytest.approx(ref.omega + alpha_dot - 2 * GAINS.k_mu * out.mu,
                                      abs=1e-9)
        assert step(analytic, stamp, pose, ref) == (out.v, out.omega)
        assert step(scaled, stamp, pose, ref) == (out.v, 1.5 * out.omega)
        if k == 0:
            assert (v, omega) == (out.v, out.omega)
    # New gains move alpha by a step that is not motion: the filter restarts.
    restarts = measured.alpha_rate.restarts if measured.alpha_rate else -1
    measured.set_gains(Gains(0.6, 3.3))
    t = (stamps[-1] + 20_000_000) * 1e-9
    ref = ReferenceSample(t, 0.8 * t, 0.0, 0.0, 0.8, 0.1, 0.0, 0.0)
    pose = (0.8 * t + 0.3, 0.2, 0.1)
    e = tracking_error(*pose, ref.x, ref.y, ref.theta)
    out = cascade_law(*e, ref.v, ref.omega, ref.dv, ref.domega, 0.6, 3.3)
    assert step(measured, stamps[-1] + 20_000_000, pose, ref) == (out.v, out.omega)
    assert measured.alpha_rate is not None and measured.alpha_rate.restarts == restarts + 1


def test_core_rejects_a_bad_omega_scale() -> None:
    with pytest.raises(ConfigError, match='omega_scale must be finite and > 0, got 0.0'):
        TrackingCore(GAINS, Envelope(0.7, 0.9, 0.3), omega_scale=0.0)
