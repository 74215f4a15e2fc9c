"""The sampled loop's stability limit: k_mu·dt = 2, checked on the sampled simulator."""

from __future__ import annotations

import math

import pytest

from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.law.cascade import Gains
from unicycle_tracking.core.law.sampling import (
    STABILITY_LIMIT, check_sampled_stability, sampled_stability)
from unicycle_tracking.core.reference.constant import ConstantTwist
from unicycle_tracking.core.sim.pure import StartPose, simulate_sampled


def late_heading_error(k_mu_dt: float) -> float:
    """Return the largest heading error over steps 150–200 of a line, started 0.1 rad off."""
    dt = 0.01
    result = simulate_sampled(ConstantTwist(1.0, 0.0), Gains(k_e=0.5, k_mu=k_mu_dt / dt),
                              StartPose(0.0, 0.0, -0.1), dt=dt, duration=2.0)
    return float(abs(result.e_theta[150:]).max())


def test_mu_converges_below_the_limit_and_diverges_above_it() -> None:
    # mu[k+1] = (1 − k_mu dt) mu[k]: a factor of 0.9 per step at 1.9, of 1.1 at 2.1.
    below, above = late_heading_error(1.9), late_heading_error(2.1)
    assert below < 1e-4, below
    assert not math.isfinite(above) or above > 0.5, above


def test_products_and_levels() -> None:
    s = sampled_stability(0.5, 3.3, 0.01)
    assert (s.k_e_dt, s.k_mu_dt) == pytest.approx((0.005, 0.033))
    assert s.stable and not s.caution
    assert sampled_stability(1.0, 150.0, 0.01).caution
    assert sampled_stability(1.0, 150.0, 0.01).stable
    assert not sampled_stability(1.0, STABILITY_LIMIT / 0.01, 0.01).stable


def test_check_names_both_products() -> None:
    with pytest.raises(ConfigError, match=r'k_mu·dt = 2\.5.*stable below 2'):
        check_sampled_stability(0.5, 250.0, 0.01)
    assert check_sampled_stability(0.5, 3.3, 0.01).worst == pytest.approx(0.033)
