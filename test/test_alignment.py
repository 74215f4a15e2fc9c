"""ReferenceBuffer: aligning reference samples of real profiles to odometry stamps.

Samples of the Sec. 4.1 profile (v_r = 1.6 - 0.1 sin t, omega_r = 0.5 sin(0.25 t)) and of a
figure-eight are fed every h = 0.01 s (stamps in integer ns); every answer of the buffer is
compared with the profile's exact sample at the requested instant.

Error bounds used below (h = 0.01 s, so h^4 / 384 = 2.6e-11 s^4):
- Cubic Hermite interpolation with exact end slopes: |f - H| <= max|f''''| h^4 / 384.
  For 4.1, |x''''|, |y''''| <= |d^3/dt^3 (v e^{i theta})| <= 0.95 m/s^4 (sum of the terms
  v w^3 + 3 v w w' + v w'' + 3 v' w^2 + 3 v' w' + 3 v'' w + v''' with v <= 1.7, |v^(k)| <= 0.1,
  |w| <= 0.5, |w'| <= 0.125, |w''| <= 0.03125), so the position error is < 2.5e-11 m; the
  heading has theta'''' = w''' <= 0.0079 rad/s^4, so < 2.1e-13 rad. dv, domega are
  interpolated linearly: error <= max|f''| h^2 / 8 (v''' <= 0.1: 1.25e-6 m/s^2).
- Extrapolation by tau along the arc with the twist at mid-step: the heading is
  theta + w tau + w' tau^2 / 2, exact to |w''| tau^3 / 6; v + v' tau is exact to
  |v''| tau^2 / 2; expanding the position integral, the O(tau^2) terms cancel and the error
  is tau^3 |v''/6 + i (w v' - v w') / 12| + O(tau^4) <= 0.039 tau^3 for 4.1.
"""

from __future__ import annotations

import math

from hypothesis import given, settings, strategies as st
import pytest

from unicycle_tracking.core.kinematics import wrap_angle
from unicycle_tracking.core.reference.alignment import ReferenceBuffer
from unicycle_tracking.core.reference.constant import ConstantTwist
from unicycle_tracking.core.reference.figure_eight import FigureEight
from unicycle_tracking.core.reference.profile import Profile, ReferenceSample
from unicycle_tracking.core.reference.terms import Sinusoid, TermsProfile, TimeSeries

H_NS = 10_000_000  # h = 0.01 s
H = H_NS * 1e-9
COUNT = 1001  # samples at 0, h, ..., 10 s

# Sec. 4.1 (docs/control_law.md): v_r = 1.6 - 0.1 sin t, omega_r = 0.5 sin(0.25 t).
V41 = TimeSeries(1.6, (Sinusoid(-0.1, 1.0),))
W41 = TimeSeries(0.0, (Sinusoid(0.5, 0.25),))
# Derivative bounds of the 4.1 twist: |v''| <= 0.1, |w''| <= 0.5 * 0.25^2, |w'| <= 0.125.
V2_MAX, W1_MAX, W2_MAX = 0.1, 0.125, 0.5 * 0.25 ** 2
V_MAX, V1_MAX, W_MAX = 1.7, 0.1, 0.5

# The figure-eight's heading atan2(y', x') crosses +-pi at w t = 3 pi / 4, t = 3/8 period:
# with a 29 s period that is 10.875 s, between the samples at 10.87 s and 10.88 s.
EIGHT = FigureEight(2.0, 1.0, 29.0)
WRAP_STEP = 1087


def curvilinear() -> TermsProfile:
    return TermsProfile(V41, W41)


def fill(profile: Profile, count: int = COUNT, max_extrapolation: float = 0.1
         ) -> ReferenceBuffer:
    buffer = ReferenceBuffer(capacity=max(count, 2), max_extrapolation=max_extrapolation)
    for k in range(count):
        assert buffer.add(k * H_NS, profile.sample(k * H_NS * 1e-9))
    return buffer


def sample_at(profile: Profile, stamp_ns: int) -> ReferenceSample:
    return profile.sample(stamp_ns * 1e-9)


PROFILE41 = curvilinear()
BUFFER41 = fill(PROFILE41)  # read-only below: no test adds to it


@pytest.fixture
def buffer41() -> ReferenceBuffer:
    return BUFFER41


# -- exact stamps ----------------------------------------------------------------------------

@pytest.mark.parametrize('k', [0, 1, 377, COUNT - 1])
def test_exact_stamp_returns_the_stored_sample(buffer41: ReferenceBuffer, k: int) -> None:
    expected = sample_at(curvilinear(), k * H_NS)
    for exact in (False, True):
        got = buffer41.at(k * H_NS, exact=exact)
        assert got == expected  # field by field, bit for bit


def test_exact_stamp_returns_the_very_object_added() -> None:
    buffer = ReferenceBuffer()
    samples = [PROFILE41.sample(k * H) for k in range(3)]
    for k, sample in enumerate(samples):
        buffer.add(k * H_NS, sample)
    assert all(buffer.at(k * H_NS) is sample for k, sample in enumerate(samples))


# -- interpolation ---------------------------------------------------------------------------

def test_interpolation_between_samples_of_the_curvilinear_profile(
        buffer41: ReferenceBuffer) -> None:
    profile = curvilinear()
    worst = dict.fromkeys(('pos', 'theta', 'v', 'omega', 'dv', 'domega', 't'), 0.0)
    for k in range(0, COUNT - 1, 13):
        for part in (1, 250, 500, 731, 999):
            stamp = k * H_NS + part * H_NS // 1000
            got = buffer41.at(stamp)
            assert got is not None
            want = sample_at(profile, stamp)
            worst['pos'] = max(worst['pos'], math.hypot(got.x - want.x, got.y - want.y))
            worst['theta'] = max(worst['theta'], abs(wrap_angle(got.theta - want.theta)))
            worst['v'] = max(worst['v'], abs(got.v - want.v))
            worst['omega'] = max(worst['omega'], abs(got.omega - want.omega))
            worst['dv'] = max(worst['dv'], abs(got.dv - want.dv))
            worst['domega'] = max(worst['domega'], abs(got.domega - want.domega))
            worst['t'] = max(worst['t'], abs(got.t - stamp * 1e-9))
    # Hermite bound max|f''''| h^4 / 384 (module docstring), with 2x margin for rounding.
    h4 = H ** 4 / 384.0
    assert worst['pos'] <= 2 * 0.95 * math.sqrt(2) * h4  # < 7e-11 m
    assert worst['theta'] <= 2 * 0.0079 * h4 + 1e-15
    assert worst['v'] <= 2 * 0.1 * h4 + 1e-15  # v'''' = 0.1 sin t
    assert worst['omega'] <= 2 * 0.5 * 0.25 ** 4 * h4 + 1e-15
    # dv, domega are linear in between: max|f''| h^2 / 8.
    assert worst['dv'] <= 0.1 * H ** 2 / 8 * 1.01
    assert worst['domega'] <= 0.5 * 0.25 ** 3 * H ** 2 / 8 * 1.01
    assert worst['t'] <= 1e-12


def test_interpolation_between_samples_of_a_figure_eight() -> None:
    buffer = fill(EIGHT, 1500)
    for k in range(0, 1499, 11):
        for part in (1, 333, 500, 999):
            stamp = k * H_NS + part * H_NS // 1000
            got = buffer.at(stamp)
            assert got is not None
            want = sample_at(EIGHT, stamp)
            assert math.hypot(got.x - want.x, got.y - want.y) < 1e-10
            assert abs(wrap_angle(got.theta - want.theta)) < 1e-8
            assert got.v == pytest.approx(want.v, abs=1e-8)
            assert got.omega == pytest.approx(want.omega, abs=1e-8)


def test_interpolation_error_is_fourth_order_in_the_spacing() -> None:
    # At the midpoint the Hermite error is f''''(xi) h^4 / 384: halving h divides it by ~16.
    profile = curvilinear()
    errors = []
    for h_ns in (400_000_000, 200_000_000, 100_000_000):
        t0 = 3_000_000_000
        buffer = ReferenceBuffer()
        buffer.add(t0, sample_at(profile, t0))
        buffer.add(t0 + h_ns, sample_at(profile, t0 + h_ns))
        got = buffer.at(t0 + h_ns // 2)
        want = sample_at(profile, t0 + h_ns // 2)
        assert got is not None
        errors.append(math.hypot(got.x - want.x, got.y - want.y))
    for coarse, fine in zip(errors, errors[1:]):
        assert 14.0 < coarse / fine < 18.0


@settings(max_examples=60, deadline=None)
@given(st.integers(min_value=0, max_value=(COUNT - 1) * H_NS))
def test_any_stamp_inside_the_buffer_is_within_the_hermite_bound(stamp: int) -> None:
    got = BUFFER41.at(stamp)
    want = sample_at(PROFILE41, stamp)
    assert got is not None
    assert math.hypot(got.x - want.x, got.y - want.y) < 1e-10
    assert abs(wrap_angle(got.theta - want.theta)) < 1e-12


def test_heading_interpolation_across_the_wrap_of_a_figure_eight() -> None:
    buffer = fill(EIGHT, 1100)
    before, after = buffer.at(WRAP_STEP * H_NS), buffer.at((WRAP_STEP + 1) * H_NS)
    assert before is not None and after is not None
    # The stored headings lie on both sides of the cut: about -3.14 and +3.14.
    assert before.theta < -3.0 and after.theta > 3.0
    for part in (1, 250, 500, 750, 999):
        stamp = WRAP_STEP * H_NS + part * H_NS // 1000
        got = buffer.at(stamp)
        want = sample_at(EIGHT, stamp)
        assert got is not None
        assert abs(wrap_angle(got.theta - want.theta)) < 1e-8
        assert math.hypot(got.x - want.x, got.y - want.y) < 1e-10


def test_heading_interpolation_across_the_wrap_of_a_circle() -> None:
    # A circle at omega = 1 rad/s through theta = pi, stored with wrapped headings: the exact
    # heading in between is theta0 + t (mod 2 pi), not the average of +3.14 and -3.14.
    circle = ConstantTwist(1.0, 1.0, theta0=math.pi - 0.004)
    buffer = ReferenceBuffer()
    for k in range(2):
        s = circle.sample(k * H)
        buffer.add(k * H_NS, s._replace(theta=wrap_angle(s.theta)))
    assert buffer.at(0).theta > 3.1 > -3.1 > buffer.at(H_NS).theta  # type: ignore[union-attr]
    got = buffer.at(H_NS // 2)
    assert got is not None
    assert abs(wrap_angle(got.theta - (math.pi - 0.004 + 0.005))) < 1e-12
    assert math.cos(got.theta) == pytest.approx(math.cos(math.pi + 0.001), abs=1e-12)
    # Position: the Hermite bound with |p''''| = v omega^3 = 1 m/s^4 (the error reaches it).
    want = circle.sample(0.5 * H)
    assert math.hypot(got.x - want.x, got.y - want.y) <= 1.01 * H ** 4 / 384


# -- extrapolation ---------------------------------------------------------------------------

@pytest.mark.parametrize('tau_ms', [1, 3, 5, 10])
def test_extrapolation_a_few_ms_past_the_last_sample(
        buffer41: ReferenceBuffer, tau_ms: int) -> None:
    profile = curvilinear()
    last = (COUNT - 1) * H_NS
    stamp = last + tau_ms * 1_000_000
    got = buffer41.at(stamp)
    assert got is not None
    want = sample_at(profile, stamp)
    tau = tau_ms * 1e-3
    assert got.t == pytest.approx(stamp * 1e-9, abs=1e-12)
    # Leading-order bounds of the module docstring (+ a little for rounding and O(tau^4)).
    lead = V2_MAX / 6 + (W_MAX * V1_MAX + V_MAX * W1_MAX) / 12  # = 0.0385 m/s^3
    assert math.hypot(got.x - want.x, got.y - want.y) <= 1.05 * lead * tau ** 3 + 1e-14
    assert abs(wrap_angle(got.theta - want.theta)) <= W2_MAX * tau ** 3 / 6 * 1.01 + 1e-15
    assert abs(got.v - want.v) <= V2_MAX * tau ** 2 / 2 * 1.01 + 1e-15
    assert abs(got.omega - want.omega) <= W2_MAX * tau ** 2 / 2 * 1.01 + 1e-15
    # The twist derivatives are held.
    assert got.dv == PROFILE41.sample(last * 1e-9).dv


def test_extrapolation_stops_at_max_extrapolation(buffer41: ReferenceBuffer) -> None:
    last = (COUNT - 1) * H_NS
    assert buffer41.at(last + 100_000_000) is not None  # default 0.1 s: allowed up to it
    assert buffer41.at(last + 100_000_001) is None
    assert buffer41.at(last + 5_000_000_000) is None
    short = fill(curvilinear(), 10, max_extrapolation=0.005)
    assert short.at(9 * H_NS + 5_000_000) is not None
    assert short.at(9 * H_NS + 5_000_001) is None


@pytest.mark.parametrize('seconds', [0.005, 0.1, 0.29, 1.001, 1.003])
def test_max_extrapolation_is_inclusive_to_the_nanosecond(seconds: float) -> None:
    # 'at most max_extrapolation': a stamp exactly that far ahead is still predicted.
    buffer = fill(curvilinear(), 3, max_extrapolation=seconds)
    last = 2 * H_NS
    ahead = round(seconds * 1e9)
    assert buffer.at(last + ahead) is not None
    assert buffer.at(last + ahead + 1) is None


def test_before_the_first_sample_and_empty_buffer_give_none() -> None:
    buffer = ReferenceBuffer()
    assert buffer.at(0) is None
    assert buffer.latest_stamp is None
    profile = curvilinear()
    for k in range(5, 10):
        buffer.add(k * H_NS, sample_at(profile, k * H_NS))
    assert buffer.at(5 * H_NS - 1) is None
    assert buffer.at(0) is None
    assert buffer.at(5 * H_NS) is not None


def test_exact_mode_answers_only_matching_stamps(buffer41: ReferenceBuffer) -> None:
    assert buffer41.at(500 * H_NS + 1, exact=True) is None
    assert buffer41.at(500 * H_NS + H_NS // 2, exact=True) is None
    assert buffer41.at((COUNT - 1) * H_NS + 1_000_000, exact=True) is None  # no extrapolation
    assert buffer41.at(-H_NS, exact=True) is None
    assert buffer41.at(500 * H_NS, exact=True) == sample_at(curvilinear(), 500 * H_NS)


# -- add(): order and capacity ---------------------------------------------------------------

def test_duplicate_and_out_of_order_samples_are_rejected() -> None:
    profile = curvilinear()
    buffer = ReferenceBuffer()
    first, second = profile.sample(0.0), profile.sample(H)
    assert buffer.add(0, first)
    assert buffer.add(H_NS, second)
    other = profile.sample(2 * H)
    assert not buffer.add(H_NS, other)  # duplicate stamp
    assert not buffer.add(H_NS // 2, other)  # older than the newest
    assert not buffer.add(-1, other)
    assert len(buffer) == 2
    assert buffer.latest_stamp == H_NS
    assert buffer.at(H_NS) == second  # the rejected sample did not replace the stored one
    assert buffer.at(0) == first


def test_capacity_keeps_only_the_newest_samples() -> None:
    profile = curvilinear()
    buffer = ReferenceBuffer(capacity=8)
    for k in range(20):
        assert buffer.add(k * H_NS, sample_at(profile, k * H_NS))
        assert len(buffer) == min(k + 1, 8)
    assert buffer.latest_stamp == 19 * H_NS
    assert buffer.at(12 * H_NS) == sample_at(profile, 12 * H_NS)  # the oldest one kept
    assert buffer.at(11 * H_NS) is None  # dropped: too old now
    assert buffer.at(11 * H_NS + H_NS // 2) is None
    buffer.clear()
    assert len(buffer) == 0 and buffer.at(19 * H_NS) is None


@pytest.mark.parametrize('capacity', [1, 0, -3])
def test_capacity_below_two_is_refused(capacity: int) -> None:
    with pytest.raises(ValueError, match='capacity'):
        ReferenceBuffer(capacity=capacity)
