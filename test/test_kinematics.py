"""Kinematics: angle wrapping and the exact arc against a fine Runge-Kutta integration."""

from __future__ import annotations

import math

from hypothesis import given, strategies as st
import pytest

from unicycle_tracking.core.kinematics import SMALL_TURN, integrate_arc, wrap_angle

angles = st.floats(-1e4, 1e4, allow_nan=False)


@given(angles)
def test_wrap_angle_range_and_equivalence(angle: float) -> None:
    wrapped = wrap_angle(angle)
    assert -math.pi < wrapped <= math.pi
    # Same direction: the difference is a whole number of turns.
    turns = (angle - wrapped) / (2 * math.pi)
    assert abs(turns - round(turns)) < 1e-9


def test_wrap_angle_edges() -> None:
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(0.0) == 0.0


def rk4_unicycle(x: float, y: float, theta: float, v: float, omega: float, dt: float,
                 steps: int = 2000) -> tuple[float, float, float]:
    """Classic RK4 on (15) with many substeps: an independent reference."""
    h = dt / steps

    def f(state: tuple[float, float, float]) -> tuple[float, float, float]:
        return v * math.cos(state[2]), v * math.sin(state[2]), omega

    state = (x, y, theta)
    for _ in range(steps):
        k1 = f(state)
        k2 = f(tuple(s + h / 2 * k for s, k in zip(state, k1)))  # type: ignore[arg-type]
        k3 = f(tuple(s + h / 2 * k for s, k in zip(state, k2)))  # type: ignore[arg-type]
        k4 = f(tuple(s + h * k for s, k in zip(state, k3)))  # type: ignore[arg-type]
        state = tuple(s + h / 6 * (a + 2 * b + 2 * c + d)  # type: ignore[assignment]
                      for s, a, b, c, d in zip(state, k1, k2, k3, k4))
    return state


@pytest.mark.parametrize('v, omega, dt', [
    (1.6, 0.0, 0.5), (1.0, 2.0, 1.0), (0.3, -3.0, 0.7), (-0.5, 0.8, 0.4),
    (1.2, 1e-6, 0.01), (2.0, SMALL_TURN / 0.1 * 0.999, 0.1), (2.0, SMALL_TURN / 0.1 * 1.001, 0.1)])
def test_arc_matches_fine_runge_kutta(v: float, omega: float, dt: float) -> None:
    exact = integrate_arc(0.3, -0.2, 0.9, v, omega, dt)
    reference = rk4_unicycle(0.3, -0.2, 0.9, v, omega, dt)
    for a, b in zip(exact, reference):
        assert a == pytest.approx(b, abs=1e-12)


def test_arc_closed_form_circle() -> None:
    # A quarter turn of radius r = v / omega from the origin heading +x ends at (r, r).
    v, omega = 2.0, 0.5
    r = v / omega
    x, y, theta = integrate_arc(0.0, 0.0, 0.0, v, omega, (math.pi / 2) / omega)
    assert (x, y, theta) == pytest.approx((r, r, math.pi / 2), abs=1e-12)


@given(st.floats(-3, 3), st.floats(-5, 5), st.floats(1e-4, 1.0))
def test_small_turn_branch_is_continuous(theta: float, v: float, dt: float) -> None:
    # Just below and just above the switch the two formulas agree to rounding.
    below = integrate_arc(0.0, 0.0, theta, v, SMALL_TURN * (1 - 1e-9) / dt, dt)
    above = integrate_arc(0.0, 0.0, theta, v, SMALL_TURN * (1 + 1e-9) / dt, dt)
    scale = abs(v) * dt + 1e-300
    assert abs(below[0] - above[0]) / scale < 1e-10
    assert abs(below[1] - above[1]) / scale < 1e-10


def test_theta_is_not_wrapped() -> None:
    _, _, theta = integrate_arc(0.0, 0.0, 3.0, 1.0, 1.0, 1.0)
    assert theta == pytest.approx(4.0)
