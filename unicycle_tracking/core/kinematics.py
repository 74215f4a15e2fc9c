"""Unicycle kinematics (15): angle wrapping and the exact arc over a zero-order-hold step.

State (x, y, theta) in metres and radians, input (v, omega) in m/s and rad/s (REP-103).
theta is never wrapped here: the plant keeps it continuous, and wrapping is done where an
angle difference is formed.
"""

from __future__ import annotations

import math

from .errors import ConfigError

__all__ = ['SMALL_TURN', 'integrate_arc', 'wrap_angle']

# Below this |omega * dt| the arc uses its Taylor series: sin(h)/h and (1 - cos h)/h lose
# digits to cancellation as h -> 0, while the series is accurate to 1e-19 there.
SMALL_TURN = 1e-4

_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.fmod(angle + math.pi, _TWO_PI)
    if wrapped <= 0.0:
        wrapped += _TWO_PI
    return wrapped - math.pi


def integrate_arc(
    x: float, y: float, theta: float, v: float, omega: float, dt: float
) -> tuple[float, float, float]:
    """Integrate (15) exactly over dt with (v, omega) held constant.

    For omega != 0 the robot moves on a circular arc; for omega -> 0 on a straight line.
    Both are one formula, written with the chord factors

        s(h) = sin(h) / h,   c(h) = (1 - cos(h)) / h,   h = omega * dt,

    so that dx, dy = v dt (s cos theta - c sin theta), v dt (s sin theta + c cos theta).
    When |h| < SMALL_TURN the factors come from their Taylor series instead of the
    divisions, so there is no 0/0 and no cancellation. A step that is not finite (v·dt,
    omega·dt or theta overflowed) raises ConfigError (a ValueError) naming the values.
    """
    h = omega * dt
    if not (math.isfinite(h) and math.isfinite(v * dt) and math.isfinite(theta)):
        raise ConfigError(f'cannot integrate a step of v = {v:g} m/s, omega = {omega:g} rad/s '
                          f'over dt = {dt:g} s from theta = {theta:g} rad: not finite')
    if abs(h) < SMALL_TURN:
        h2 = h * h
        s = 1.0 - h2 / 6.0 * (1.0 - h2 / 20.0)
        c = h / 2.0 * (1.0 - h2 / 12.0 * (1.0 - h2 / 30.0))
    else:
        s = math.sin(h) / h
        c = (1.0 - math.cos(h)) / h
    dist = v * dt
    cos_t = math.cos(theta)
    sin_t = math.sin(theta)
    return (
        x + dist * (s * cos_t - c * sin_t),
        y + dist * (s * sin_t + c * cos_t),
        theta + h,
    )
