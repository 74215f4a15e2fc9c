"""The vectorised batch simulator: the pure simulator's loop for N starts at once.

float64 must reproduce simulate_sampled (and tracking_metrics on its result) to 1e-9 for
every start. float32 rounds positions of tens of metres to about 2e-6 m per step, which the
closed loop corrects like any small disturbance; the stated tolerance for float32 is 2e-3
(m, rad) on poses, errors and max ||e||, and two samples on settling times.
"""

from __future__ import annotations

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from helpers.sims import scenario

from unicycle_tracking.core.law.cascade import Gains
from unicycle_tracking.core.law.registry import matched_gains
from unicycle_tracking.core.limits import CommandLimits
from unicycle_tracking.core.params.scenario import Scenario
from unicycle_tracking.core.reference.constant import ConstantTwist
from unicycle_tracking.core.reference.profile import Profile
from unicycle_tracking.core.sim.batch import (
    BatchReference, BatchResult, SERIES_LIMIT, simulate_batch)
from unicycle_tracking.core.sim.pure import SimResult, StartPose, simulate_sampled
from unicycle_tracking.core.study.comparison import LawMetrics, law_metrics
from unicycle_tracking.core.study.metrics import TrackingMetrics, tracking_metrics

F64_TOL = 1e-9
F32_TOL = 2e-3
SCENARIOS = ('curvilinear', 'straight_test1', 'straight_test2', 'spiral_comparative')


def starts_for(sc: Scenario) -> np.ndarray:
    """Return the paper's start and a few others near the reference's start, headings too."""
    x0, y0, th0 = sc.start.x, sc.start.y, sc.start.theta
    ref = sc.profile.sample(0.0)
    return np.array([
        [x0, y0, th0],
        [x0 + 0.4, y0 - 0.3, th0 - 0.5],
        [ref.x - 0.2, ref.y + 0.5, ref.theta + 2.5],
        [ref.x, ref.y, ref.theta],          # on the reference: stays there
        [ref.x + 0.7, ref.y - 0.9, ref.theta - 3.0],
    ])


def pure(profile: Profile, gains: Gains, start: np.ndarray, dt: float, duration: float
         ) -> tuple[SimResult, TrackingMetrics]:
    r = simulate_sampled(profile, gains, StartPose(*map(float, start)), dt=dt,
                         duration=duration)
    return r, tracking_metrics(r.t, r.e_x, r.e_y, r.e_theta, r.mu, r.D, r.v, r.omega)


def assert_matches(batch: BatchResult, i: int, r: SimResult, m: TrackingMetrics,
                   tol: float, settle_tol: float, *, cascade: bool = True) -> None:
    got = {'x': batch.x[i], 'y': batch.y[i], 'theta': batch.theta[i], 'e_x': batch.e_x[i],
           'e_y': batch.e_y[i], 'e_theta': batch.e_theta[i], 'mu': batch.mu[i],
           'max_e': batch.max_e[i], 'min_D': batch.min_D[i]}
    want = {'x': r.x[-1], 'y': r.y[-1], 'theta': r.theta[-1], 'e_x': r.e_x[-1],
            'e_y': r.e_y[-1], 'e_theta': r.e_theta[-1], 'mu': r.mu[-1], 'max_e': m.max_e,
            'min_D': m.min_D}
    if not cascade:  # mu and D are the cascade law's: NaN for the baselines, in both
        for key in ('mu', 'min_D'):
            assert math.isnan(got.pop(key)) and math.isnan(want.pop(key)), key
    for key in got:
        assert abs(float(got[key]) - float(want[key])) <= tol, (key, i, got[key], want[key])
    settle = float(batch.settle_time[i])
    if m.settle_5cm is None:
        assert math.isnan(settle) or settle_tol > 0.0, (i, settle)
    else:
        assert abs(settle - m.settle_5cm) <= settle_tol + 1e-12, (i, settle, m.settle_5cm)


@pytest.mark.parametrize('name', SCENARIOS)
def test_float64_equals_the_pure_simulator(name: str) -> None:
    sc = scenario(name, 10.0)
    starts = starts_for(sc)
    batch = simulate_batch(sc.profile, sc.gains, starts, dt=sc.dt, duration=sc.duration)
    assert batch.steps == 1000 and batch.size == len(starts)
    assert batch.t_final == pytest.approx(10.0)
    for i, start in enumerate(starts):
        r, m = pure(sc.profile, sc.gains, start, sc.dt, sc.duration)
        assert_matches(batch, i, r, m, F64_TOL, 0.0)


@pytest.mark.parametrize('law', ['kanayama', 'linear_cascade'])
@pytest.mark.parametrize('name', SCENARIOS)
def test_every_law_equals_the_pure_simulator(name: str, law: str) -> None:
    sc = scenario(name, 10.0)
    gains = matched_gains(sc.gains, sc.envelope)[law]
    starts = starts_for(sc)
    for dtype, tol, settle_tol in ((np.float64, F64_TOL, 0.0), (np.float32, F32_TOL, 2 * sc.dt)):
        batch = simulate_batch(sc.profile, gains, starts, dt=sc.dt, duration=sc.duration,
                               dtype=dtype)
        for i, start in enumerate(starts):
            r, m = pure(sc.profile, gains, start, sc.dt, sc.duration)
            assert_matches(batch, i, r, m, tol, settle_tol, cascade=False)


@pytest.mark.parametrize('law', ['kanayama', 'linear_cascade'])
def test_every_law_at_large_turns_and_heading_pi(law: str) -> None:
    # dt = 0.3 s (|omega| dt past the series' range) and e_theta = pi exactly at t = 0.
    sc = scenario('straight_test1', 3.0)
    gains = matched_gains(sc.gains, sc.envelope)[law]
    starts = np.array([[-0.5, 0.4, 2.5], [0.3, -0.2, -2.8], [0.2, 0.1, math.pi]])
    batch = simulate_batch(sc.profile, gains, starts, dt=0.3, duration=3.0)
    for i, start in enumerate(starts):
        r, m = pure(sc.profile, gains, start, 0.3, 3.0)
        assert_matches(batch, i, r, m, F64_TOL, 0.0, cascade=False)


@pytest.mark.parametrize('name', SCENARIOS)
def test_float32_is_within_its_tolerance(name: str) -> None:
    sc = scenario(name, 10.0)
    starts = starts_for(sc)
    batch = simulate_batch(sc.profile, sc.gains, starts, dt=sc.dt, duration=sc.duration,
                           dtype=np.float32)
    for i, start in enumerate(starts):
        r, m = pure(sc.profile, sc.gains, start, sc.dt, sc.duration)
        assert_matches(batch, i, r, m, F32_TOL, 2 * sc.dt)


def test_dtype_is_preserved() -> None:
    sc = scenario('curvilinear', 1.0)
    for dtype in (np.float32, np.float64):
        batch = simulate_batch(sc.profile, sc.gains, starts_for(sc), dt=sc.dt,
                               duration=sc.duration, dtype=dtype)
        assert batch.dtype == np.dtype(dtype)
        for field in ('x', 'y', 'theta', 'e_x', 'e_y', 'e_theta', 'mu', 'max_e',
                      'settle_time', 'min_D'):
            assert getattr(batch, field).dtype == np.dtype(dtype), field
        assert batch.e_norm.dtype == np.dtype(dtype)


def test_one_start_is_the_n_equals_1_case() -> None:
    sc = scenario('spiral_comparative', 3.0)
    starts = starts_for(sc)
    many = simulate_batch(sc.profile, sc.gains, starts, dt=sc.dt, duration=sc.duration)
    for i, start in enumerate(starts):
        one = simulate_batch(sc.profile, sc.gains, start, dt=sc.dt, duration=sc.duration)
        assert one.size == 1
        for field in ('x', 'y', 'e_x', 'e_theta', 'max_e', 'min_D'):
            assert abs(getattr(one, field)[0] - getattr(many, field)[i]) < 1e-12


def test_chunks_do_not_change_the_result() -> None:
    sc = scenario('curvilinear', 2.0)
    rng = np.random.default_rng(7)
    starts = np.column_stack([sc.start.x + rng.uniform(-1, 1, 50),
                              sc.start.y + rng.uniform(-1, 1, 50), rng.uniform(-3, 3, 50)])
    ref = BatchReference.sample(sc.profile, dt=sc.dt, duration=sc.duration)
    whole = simulate_batch(ref, sc.gains, starts)
    for chunk in (1, 7, 49):
        parts = simulate_batch(ref, sc.gains, starts, chunk=chunk)
        np.testing.assert_allclose(parts.x, whole.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(parts.max_e, whole.max_e, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(parts.settle_time, whole.settle_time)


def test_a_reference_sampled_once_is_reused() -> None:
    sc = scenario('curvilinear', 2.0)
    ref = BatchReference.sample(sc.profile, dt=sc.dt, duration=sc.duration)
    assert ref.steps == 200 and len(ref.t) == 201
    a = simulate_batch(ref, sc.gains, starts_for(sc))
    b = simulate_batch(sc.profile, sc.gains, starts_for(sc), dt=sc.dt, duration=sc.duration)
    np.testing.assert_array_equal(a.x, b.x)
    with pytest.raises(ValueError, match='differs'):
        simulate_batch(ref, sc.gains, starts_for(sc), dt=0.02)


def test_singular_start_matches_the_law() -> None:
    # Straight line v_r = 1.6, k_e = 0.5: a robot 3.2 m ahead has D = N = 0 (v = 0) at t = 0.
    profile = ConstantTwist(1.6, 0.0)
    gains = Gains(0.5, 3.3)
    starts = np.array([[3.2, 0.0, 0.0], [3.2, 0.0, 1.0], [3.2, 0.0, -2.0]])
    batch = simulate_batch(profile, gains, starts, dt=0.01, duration=3.0)
    for i, start in enumerate(starts):
        r, m = pure(profile, gains, start, 0.01, 3.0)
        assert r.v[0] == 0.0
        assert_matches(batch, i, r, m, F64_TOL, 0.0)


def test_large_turns_per_step_use_the_closed_form() -> None:
    # dt = 0.3 s with a 2.5 rad heading error: |omega| dt is well past the series' range.
    sc = scenario('straight_test1', 3.0)
    starts = np.array([[-0.5, 0.4, 2.5], [0.3, -0.2, -2.8]])
    batch = simulate_batch(sc.profile, sc.gains, starts, dt=0.3, duration=3.0)
    for i, start in enumerate(starts):
        r, m = pure(sc.profile, sc.gains, start, 0.3, 3.0)
        assert np.max(np.abs(r.omega[:-1])) * 0.3 > SERIES_LIMIT
        assert_matches(batch, i, r, m, F64_TOL, 0.0)


def test_unsettled_states_have_nan_settling_time() -> None:
    sc = scenario('straight_test2', 2.0)  # settles after ~24 s
    batch = simulate_batch(sc.profile, sc.gains, starts_for(sc)[:2], dt=sc.dt,
                           duration=sc.duration)
    assert np.all(np.isnan(batch.settle_time))
    on_ref = simulate_batch(sc.profile, sc.gains, starts_for(sc)[3], dt=sc.dt,
                            duration=sc.duration)
    assert on_ref.settle_time[0] == 0.0 and on_ref.max_e[0] < 1e-12


@settings(max_examples=25, deadline=None)
@given(x=st.floats(-1.5, 1.5), y=st.floats(-1.5, 1.5), theta=st.floats(-3.1, 3.1))
def test_any_start_matches_the_pure_simulator(x: float, y: float, theta: float) -> None:
    sc = scenario('curvilinear', 1.0)
    start = np.array([sc.start.x + x, sc.start.y + y, theta])
    batch = simulate_batch(sc.profile, sc.gains, start, dt=sc.dt, duration=sc.duration)
    r, m = pure(sc.profile, sc.gains, start, sc.dt, sc.duration)
    assert_matches(batch, 0, r, m, F64_TOL, 0.0)


def test_bad_arguments_are_rejected() -> None:
    sc = scenario('curvilinear', 1.0)
    with pytest.raises(ValueError, match='float64 or float32'):
        simulate_batch(sc.profile, sc.gains, [0.0, 0.0, 0.0], dt=0.01, duration=1.0,
                       dtype=np.int32)
    with pytest.raises(ValueError, match='shape'):
        simulate_batch(sc.profile, sc.gains, [[0.0, 0.0]], dt=0.01, duration=1.0)
    with pytest.raises(ValueError, match='dt and duration'):
        simulate_batch(sc.profile, sc.gains, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='settle_threshold'):
        simulate_batch(sc.profile, sc.gains, [0.0, 0.0, 0.0], dt=0.01, duration=1.0,
                       settle_threshold=0.0)


def _law_run(sc: Scenario, gains: Gains, pose: np.ndarray,
             limits: CommandLimits | None) -> LawMetrics:
    result = simulate_sampled(sc.profile, gains, StartPose(*map(float, pose)), dt=sc.dt,
                              duration=sc.duration, limits=limits)
    return law_metrics(result.t, result.e_x, result.e_y, result.v, result.omega,
                       saturated_s=result.saturated_time)


@pytest.mark.parametrize('limited', [False, True])
def test_full_metrics_and_limits_equal_compare_figures(limited: bool) -> None:
    """Effort, peaks, both settling times and the saturated share, as compare measures them.

    The oracle is simulate_sampled with CommandLimits.apply, one start at a time, measured by
    comparison.law_metrics on the whole time series; the batch keeps running reductions.
    """
    sc = scenario('curvilinear', 20.0)
    limits = CommandLimits(v_max=1.9, omega_max=1.2, accel_max=2.0, alpha_max=4.0) \
        if limited else None
    poses = starts_for(sc)
    batch = simulate_batch(sc.profile, sc.gains, poses, dt=sc.dt, duration=sc.duration,
                           limits=limits, full_metrics=True)
    saturated_any = False
    for i, pose in enumerate(poses):
        m = _law_run(sc, sc.gains, pose, limits)
        for got, want in ((batch.settle_time[i], m.ts_5cm),
                          (batch.settle_time_fine[i], m.ts_1cm)):
            assert (math.isnan(got) and want is None) or got == pytest.approx(want, abs=1e-9)
        assert batch.effort[i] == pytest.approx(m.effort, rel=1e-9)
        assert batch.peak_v[i] == pytest.approx(m.peak_v, rel=1e-9)
        assert batch.peak_omega[i] == pytest.approx(m.peak_omega,
                                                    rel=1e-9)
        share = m.saturated_s / sc.duration
        assert batch.saturated[i] == pytest.approx(share, abs=1e-9)
        assert batch.max_e[i] == pytest.approx(m.max_e, rel=1e-9)
        saturated_any |= share > 0.0
    assert saturated_any == limited  # the limits act, and only when given


def test_per_start_gains_equal_one_batch_per_gain_pair() -> None:
    """A batch over a grid of gain pairs gives each start what a batch of its own gains does."""
    sc = scenario('curvilinear', 10.0)
    poses = starts_for(sc)
    pairs = [(0.5, 3.3), (1.0, 1.5), (0.25, 6.0)]
    values = np.array([pair for pair in pairs for _ in poses])
    mixed = simulate_batch(sc.profile, sc.gains, np.tile(poses, (len(pairs), 1)), dt=sc.dt,
                           duration=sc.duration, gain_values=values, full_metrics=True)
    for j, (k_e, k_mu) in enumerate(pairs):
        alone = simulate_batch(sc.profile, Gains(k_e, k_mu), poses, dt=sc.dt,
                               duration=sc.duration, full_metrics=True)
        rows = slice(j * len(poses), (j + 1) * len(poses))
        for name in ('x', 'y', 'theta', 'max_e', 'min_D', 'effort', 'peak_omega'):
            np.testing.assert_allclose(getattr(mixed, name)[rows], getattr(alone, name),
                                       rtol=1e-11, atol=1e-11, err_msg=name)
    same = simulate_batch(sc.profile, sc.gains, poses, dt=sc.dt, duration=sc.duration,
                          gain_values=np.tile(sc.gains.values(), (len(poses), 1)))
    plain = simulate_batch(sc.profile, sc.gains, poses, dt=sc.dt, duration=sc.duration)
    for name in ('x', 'y', 'theta', 'max_e', 'settle_time', 'min_D'):  # the same arithmetic
        assert np.array_equal(getattr(same, name), getattr(plain, name), equal_nan=True)
    for law in ('kanayama', 'linear_cascade'):  # the baselines take per-start gains too
        matched = [matched_gains(Gains(*pair), sc.envelope)[law] for pair in pairs]
        mixed = simulate_batch(sc.profile, matched[0], np.tile(poses, (len(pairs), 1)),
                               dt=sc.dt, duration=sc.duration,
                               gain_values=[g.values() for g in matched for _ in poses])
        for j, gains in enumerate(matched):
            alone = simulate_batch(sc.profile, gains, poses, dt=sc.dt, duration=sc.duration)
            rows = slice(j * len(poses), (j + 1) * len(poses))
            for name in ('x', 'y', 'theta', 'max_e'):
                np.testing.assert_allclose(getattr(mixed, name)[rows], getattr(alone, name),
                                           rtol=1e-11, atol=1e-11, err_msg=f'{law} {name}')
    with pytest.raises(ValueError, match='gain_values must have shape'):
        simulate_batch(sc.profile, sc.gains, poses, dt=sc.dt, duration=1.0,
                       gain_values=np.ones((1, 2)))
