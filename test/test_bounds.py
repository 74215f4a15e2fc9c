"""The bounds of Sec. 3.2.4 against the paper's numbers and their own definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_tracking.core.law.bounds import (
    Q1_PRINTED, Q1_PROOF, check_start, compute_bounds, d_positive, within_s)
from unicycle_tracking.core.law.cascade import Gains
from unicycle_tracking.core.reference.envelope import Envelope

CURVILINEAR = (Gains(0.5, 3.3), Envelope(1.5, 1.7, 0.5))
TEST1 = (Gains(0.5, 3.3), Envelope(1.6, 1.6, 0.0))
TEST2 = (Gains(0.2, 0.7), Envelope(1.6, 1.6, 0.0))


@pytest.mark.parametrize('case, s', [(CURVILINEAR, 2.12), (TEST1, 3.2), (TEST2, 8.0)])
def test_s_matches_the_paper(case: tuple[Gains, Envelope], s: float) -> None:
    assert compute_bounds(*case).s == pytest.approx(s, abs=5e-3)


def test_factor_two_reading_reproduces_section_4_1() -> None:
    report = compute_bounds(*CURVILINEAR, q1_factor=1.0)
    assert report.e0_bound == pytest.approx(1.71, abs=5e-3)
    assert report.mu0_bound == pytest.approx(0.50, abs=5e-3)


def test_factor_two_reading_reproduces_test1_mu_bound() -> None:
    assert compute_bounds(*TEST1, q1_factor=1.0).mu0_bound == pytest.approx(0.80, abs=0.015)


@pytest.mark.parametrize('case, mu', [(CURVILINEAR, 0.28), (TEST1, 0.44)])
def test_proof_reading_gives_the_spec_numbers(case: tuple[Gains, Envelope], mu: float) -> None:
    assert compute_bounds(*case, q1_factor=Q1_PROOF).mu0_bound == pytest.approx(mu, abs=5e-3)


@pytest.mark.parametrize('case', [CURVILINEAR, TEST1, TEST2])
@pytest.mark.parametrize('factor', [1.0, 2.0])
def test_mu_bound_is_the_fixed_point_of_55(case: tuple[Gains, Envelope], factor: float) -> None:
    gains, env = case
    r = compute_bounds(gains, env, q1_factor=factor)
    # Recompute (55) and (54) from the rho/beta/q definitions of the spec, not the code's.
    rho1 = rho2 = 1 / (2 * gains.k_e)
    rho4, beta = 1 / gains.k_e, gains.k_e
    q1 = factor * env.v_r_max
    q2 = 2 * math.sqrt(gains.k_e ** 2 + env.omega_r_max ** 2)
    delta = math.exp(rho4 * q2 * r.mu0_bound / (2 * rho1 * gains.k_mu))
    assert r.delta == pytest.approx(delta, rel=1e-12)
    assert r.mu0_bound == pytest.approx(2 * rho1 * beta * r.s / (rho4 * q1 * delta), rel=1e-12)
    assert r.e0_bound == pytest.approx(math.sqrt(rho1 / rho2) * r.s / delta, rel=1e-12)
    assert r.e_theta0_bound == pytest.approx(2 * r.mu0_bound - r.alpha_max)


@pytest.mark.parametrize('case', [CURVILINEAR, TEST1, TEST2])
def test_alpha_max_is_the_maximum_over_the_region(case: tuple[Gains, Envelope]) -> None:
    gains, env = case
    r = compute_bounds(gains, env, q1_factor=1.0)
    # A brute-force grid over the box |e_x|, |e_y| <= e0 / sqrt(2) and the envelope,
    # endpoints included: an independent maximum.
    half = r.e0_bound / np.sqrt(2.0)
    e_x, e_y, v_r, w_r = np.meshgrid(
        np.linspace(-half, half, 81), np.linspace(-half, half, 81),
        np.linspace(env.v_r_min, env.v_r_max, 7),
        np.linspace(-env.omega_r_max, env.omega_r_max, 7), indexing='ij')
    alpha = np.arctan2(w_r * e_x - gains.k_e * e_y, v_r - gains.k_e * e_x - w_r * e_y)
    sampled = np.abs(alpha).max()
    assert sampled <= r.alpha_max + 1e-12
    assert sampled == pytest.approx(r.alpha_max, abs=1e-12)


def test_factor_two_reading_is_near_the_printed_orientation_bounds() -> None:
    # The paper prints |e_theta(t0)| < 0.34 (4.1) and < 0.71 (Test 1) from the same box.
    assert compute_bounds(*CURVILINEAR, q1_factor=1.0).e_theta0_bound == \
        pytest.approx(0.34, abs=0.02)
    assert compute_bounds(*TEST1, q1_factor=1.0).e_theta0_bound == pytest.approx(0.71, abs=0.04)


def test_check_start_of_section_4_1() -> None:
    proof = compute_bounds(*CURVILINEAR, q1_factor=Q1_PROOF)
    printed = compute_bounds(*CURVILINEAR, q1_factor=Q1_PRINTED)
    e0 = math.hypot(1.2, 1.2)
    # The spec: the 4.1 start (mu0 = 0.42) violates the printed (55), satisfies the 0.50 one.
    assert not check_start(proof, 1.2, 1.2, 0.3, 0.420).mu0_ok
    assert check_start(printed, 1.2, 1.2, 0.3, 0.420).mu0_ok
    assert check_start(printed, 1.2, 1.2, 0.3, 0.420).e0_norm == pytest.approx(e0)
    assert check_start(printed, 1.2, 1.2, 0.3, 0.420).ok


def test_run_time_predicates() -> None:
    assert d_positive(1e-9) and not d_positive(0.0) and not d_positive(-0.1)
    assert within_s(2.0, 2.12) and not within_s(2.12, 2.12)
    assert not d_positive(math.nan) and not within_s(math.nan, 1.0)


def test_gains_out_of_any_range_are_an_error_not_a_traceback() -> None:
    from unicycle_tracking.core.errors import ConfigError

    with pytest.raises(ConfigError, match=r'the bounds cannot be computed for k_e = 1e\+20, '
                                          r'k_mu = 3.3 with this envelope'):
        compute_bounds(Gains(1e20, 3.3), Envelope(1.5, 1.5, 0.5))
