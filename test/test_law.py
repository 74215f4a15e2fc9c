"""The error transform (17) and the cascade law (19)-(23)."""

from __future__ import annotations

import math

from hypothesis import given, strategies as st
import pytest

from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.kinematics import wrap_angle
from unicycle_tracking.core.law.cascade import (
    Gains, V_SINGULAR, cascade_law, pose_from_error, tracking_error)

coord = st.floats(-1e3, 1e3, allow_nan=False)
angle = st.floats(-50.0, 50.0, allow_nan=False)


@given(coord, coord, angle, coord, coord, angle)
def test_error_transform_round_trips(x: float, y: float, th: float,
                                     xr: float, yr: float, thr: float) -> None:
    e = tracking_error(x, y, th, xr, yr, thr)
    x2, y2, th2 = pose_from_error(*e, xr, yr, thr)
    assert x2 == pytest.approx(x, abs=1e-9)
    assert y2 == pytest.approx(y, abs=1e-9)
    assert math.cos(th2 - th) == pytest.approx(1.0, abs=1e-12)


def test_error_transform_by_hand() -> None:
    # Reference at (1, 2) heading +90 deg; robot 1 m to its right, i.e. at (2, 2).
    e_x, e_y, e_theta = tracking_error(2.0, 2.0, 0.0, 1.0, 2.0, math.pi / 2)
    assert (e_x, e_y) == pytest.approx((0.0, -1.0), abs=1e-15)
    assert e_theta == pytest.approx(-math.pi / 2)


def test_paper_start_of_section_4_1() -> None:
    # Hand values: D = 1.6 - 0.5*1.2 = 1.0, N = -0.5*1.2 = -0.6, alpha = atan2(-0.6, 1),
    # mu = (0.3 - alpha) / 2 = 0.420 as printed in the paper.
    out = cascade_law(1.2, 1.2, 0.3, 1.6, 0.0, -0.1, 0.125, 0.5, 3.3)
    assert out.D == pytest.approx(1.0)
    assert out.N == pytest.approx(-0.6)
    assert out.v == pytest.approx(math.hypot(1.0, 0.6))
    assert out.alpha == pytest.approx(math.atan2(-0.6, 1.0))
    assert out.mu == pytest.approx(0.420, abs=5e-4)
    assert not out.singular


@pytest.mark.parametrize('e, mu0', [((-1.7, -1.7, 0.6), 0.133), ((-4.5, -4.5, 0.6), 0.127)])
def test_paper_starts_of_section_4_2(e: tuple[float, float, float], mu0: float) -> None:
    k_e = 0.5 if mu0 == 0.133 else 0.2
    out = cascade_law(*e, 1.6, 0.0, 0.0, 0.0, k_e, 3.3)
    assert out.mu == pytest.approx(mu0, abs=5e-4)


def derivative_inputs() -> st.SearchStrategy[tuple[float, ...]]:
    return st.tuples(
        st.floats(-2, 2), st.floats(-2, 2), st.floats(-3, 3),  # e
        st.floats(0.5, 2.0), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1),  # ref
        st.floats(0.1, 2.0))  # k_e


@given(derivative_inputs())
def test_alpha_dot_matches_finite_difference(args: tuple[float, ...]) -> None:
    e_x, e_y, e_th, v_r, w_r, dv_r, dw_r, k_e = args
    out = cascade_law(e_x, e_y, e_th, v_r, w_r, dv_r, dw_r, k_e, 1.0)
    if out.v < 0.05:
        return  # near the singular point the difference quotient is ill-conditioned
    # Move the state along (18) at the law's v and the reference along its derivatives.
    ex_dot = -v_r + w_r * e_y + out.v * math.cos(e_th)
    ey_dot = -w_r * e_x + out.v * math.sin(e_th)
    h = 1e-6

    def alpha_at(s: float) -> float:
        d = (v_r + s * dv_r) - k_e * (e_x + s * ex_dot) - (w_r + s * dw_r) * (e_y + s * ey_dot)
        n = (w_r + s * dw_r) * (e_x + s * ex_dot) - k_e * (e_y + s * ey_dot)
        return math.atan2(n, d)

    numeric = wrap_angle(alpha_at(h) - alpha_at(-h)) / (2 * h)  # atan2 may cross +-pi
    assert out.alpha_dot == pytest.approx(numeric, rel=1e-5, abs=1e-5)


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@given(finite, finite, st.floats(-1e3, 1e3), finite, finite, finite, finite,
       st.floats(1e-3, 1e2), st.floats(1e-3, 1e2))
def test_outputs_are_finite_everywhere(e_x: float, e_y: float, e_theta: float, v_r: float,
                                      omega_r: float, dv_r: float, domega_r: float,
                                      k_e: float, k_mu: float) -> None:
    # Covers D <= 0 (e.g. large e_x) and the neighbourhood of D = N = 0.
    out = cascade_law(e_x, e_y, e_theta, v_r, omega_r, dv_r, domega_r, k_e, k_mu)
    for value in out[:-1]:
        assert math.isfinite(value)
    assert -math.pi / 2 < out.mu <= math.pi / 2 + 1e-15


def test_d_negative_uses_atan2() -> None:
    # Robot far ahead: D = 1 - 0.5 * 4 < 0, alpha is near pi, not the arctan's -0.
    out = cascade_law(4.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.5, 1.0)
    assert out.D < 0
    assert abs(out.alpha) == pytest.approx(math.pi)
    assert out.v == pytest.approx(1.0)


def test_mu_is_wrapped_difference() -> None:
    # e_theta - alpha = 3.0 - (-0.5) = 3.5 > pi: wrap first, then halve (pitfall 2).
    out = cascade_law(0.0, 1.0, 3.0, 1.0, 0.0, 0.0, 0.0, 0.5, 1.0)
    assert out.alpha == pytest.approx(math.atan2(-0.5, 1.0))
    assert out.mu == pytest.approx((3.0 - out.alpha - 2 * math.pi) / 2)


def test_singular_point_is_guarded() -> None:
    # D = N = 0: e_x = v_r / k_e with omega_r = 0.
    out = cascade_law(2.0, 0.0, 0.4, 1.0, 0.0, 0.3, 0.2, 0.5, 2.0)
    assert out.singular
    assert out.v < V_SINGULAR
    assert out.alpha_dot == 0.0
    assert out.omega == pytest.approx(0.0 - 2.0 * 2.0 * out.mu)


@pytest.mark.parametrize('k_e, k_mu, message', [
    (0.0, 1.0, 'k_e must be finite and > 0'), (-1.0, 1.0, 'k_e must be finite and > 0'),
    (1.0, 0.0, 'k_mu must be finite and > 0'), (math.nan, 1.0, 'k_e must be finite'),
    (1.0, math.inf, 'k_mu must be finite'), ('1', 1.0, 'k_e must be a number')])
def test_bad_gains_are_rejected(k_e: float, k_mu: float, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        Gains(k_e, k_mu)


def test_design_condition() -> None:
    assert Gains(0.5, 3.3).satisfies_design_condition
    assert not Gains(1.0, 0.4).satisfies_design_condition
