"""The pure simulator: closed-loop identities, sampled vs continuous, and the paper's claims."""

from __future__ import annotations

import csv
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from helpers.sims import sampled, scenario

from unicycle_tracking.core.law.cascade import Gains
from unicycle_tracking.core.reference.constant import ConstantTwist
from unicycle_tracking.core.sim.pure import (
    CSV_COLUMNS, SimResult, StartPose, simulate_continuous, simulate_sampled)
from unicycle_tracking.core.study.metrics import decay_rate, settling_time, tracking_metrics


@lru_cache(maxsize=None)
def continuous(name: str) -> SimResult:
    sc = scenario(name)
    return simulate_continuous(sc.profile, sc.gains, sc.start, duration=sc.duration,
                               sample_dt=sc.dt)


@pytest.mark.parametrize('name', ['curvilinear', 'straight_test1', 'spiral_comparative'])
def test_mu_decays_exactly_exponentially(name: str) -> None:
    # Closed loop (24): mu' = -k_mu mu, so mu(t) = mu0 exp(-k_mu t).
    r = continuous(name)
    expected = r.mu[0] * np.exp(-scenario(name).gains.k_mu * r.t)
    assert np.max(np.abs(r.mu - expected)) < 1e-9


@pytest.mark.parametrize('name', ['curvilinear', 'straight_test1', 'straight_test2'])
def test_sampled_loop_stays_within_millimetres_of_continuous(name: str) -> None:
    s, c = sampled(name), continuous(name)
    gap = np.hypot(s.x - c.x, s.y - c.y)
    assert gap.max() < 5e-3
    assert gap.max() > 1e-5  # a zero-order hold is not the continuous loop: O(dt), not 0


def test_sampled_gap_shrinks_linearly_with_dt() -> None:
    sc = scenario('curvilinear')
    c = simulate_continuous(sc.profile, sc.gains, sc.start, duration=5.0, sample_dt=0.02)
    gaps = []
    for dt in (0.02, 0.01):
        s = simulate_sampled(sc.profile, sc.gains, sc.start, dt=dt, duration=5.0)
        step = int(round(0.02 / dt))
        gaps.append(np.max(np.hypot(s.x[::step] - c.x, s.y[::step] - c.y)))
    assert gaps[0] / gaps[1] == pytest.approx(2.0, rel=0.15)


@pytest.mark.parametrize('name', ['curvilinear', 'straight_test1'])
def test_reaches_the_reference_in_about_8_s(name: str) -> None:
    r = sampled(name)
    settle = settling_time(r.t, r.e_norm, 0.05)
    assert settle is not None and 7.0 <= settle <= 9.0


def test_curvilinear_speed_dips_first_because_the_robot_starts_ahead() -> None:
    r = sampled('curvilinear')
    first = r.t <= 3.0
    assert r.e_x[0] > 0  # ahead of the reference, in its frame
    assert np.min(r.v[first] - r.v_r[first]) < -0.3


def test_test2_decays_at_k_e_2_5_times_slower_than_test1() -> None:
    r1, r2 = continuous('straight_test1'), continuous('straight_test2')
    rate1 = decay_rate(r1.t, r1.e_norm, 12.0, 20.0)
    rate2 = decay_rate(r2.t, r2.e_norm, 25.0, 40.0)
    assert rate1 == pytest.approx(0.5, abs=0.01)
    assert rate2 == pytest.approx(0.2, abs=0.01)
    t1 = settling_time(r1.t, r1.e_norm, 0.05)
    t2 = settling_time(r2.t, r2.e_norm, 0.05)
    assert t1 is not None and t2 is not None and t2 / t1 > 2.0


def test_spiral_reaches_the_reference_in_about_4_s() -> None:
    r = sampled('spiral_comparative')
    settle = settling_time(r.t, r.e_norm, 0.01)
    assert settle is not None and settle <= 4.5


@pytest.mark.parametrize('name', ['curvilinear', 'straight_test1', 'straight_test2'])
def test_run_time_bounds_hold(name: str) -> None:
    r, sc = sampled(name), scenario(name)
    m = tracking_metrics(r.t, r.e_x, r.e_y, r.e_theta, r.mu, r.D, r.v, r.omega,
                         s=sc.bounds().s)
    assert m.within_s and m.d_positive and m.first_violation is None
    assert np.all(r.D > 0) and np.all(r.e_norm < sc.bounds().s)


def test_spiral_start_lies_outside_s() -> None:
    r, sc = sampled('spiral_comparative'), scenario('spiral_comparative')
    m = tracking_metrics(r.t, r.e_x, r.e_y, r.e_theta, r.mu, r.D, r.v, r.omega,
                         s=sc.bounds().s)
    assert m.first_violation is not None and m.first_violation.t == 0.0


def test_csv_columns_and_unwrapped_theta(tmp_path: Path) -> None:
    profile = ConstantTwist(1.0, 1.0)  # a unit circle: theta_r passes pi after 3.2 s
    r = simulate_sampled(profile, Gains(1.0, 2.0), StartPose(0.1, 0.0, 0.0), dt=0.05,
                         duration=10.0)
    path = r.write_csv(tmp_path / 'run.csv')
    with path.open() as stream:
        rows = list(csv.reader(stream))
    assert tuple(rows[0]) == CSV_COLUMNS
    data = np.array(rows[1:], dtype=float)
    assert len(data) == 201
    theta, theta_r = data[:, 3], data[:, 6]
    assert theta_r.max() > 9.0 and np.all(np.diff(theta_r) > 0)
    assert np.all(np.abs(np.diff(theta)) < 1.0)
    assert theta[-1] == pytest.approx(theta_r[-1], abs=0.05)


def test_settling_time_definition() -> None:
    t = np.arange(6.0)
    assert settling_time(t, np.array([5, 1, 0.5, 2, 0.1, 0.1]), 1.0) == 4.0
    assert settling_time(t, np.array([0.1] * 6), 1.0) == 0.0
    assert settling_time(t, np.array([0.1] * 5 + [3.0]), 1.0) is None
