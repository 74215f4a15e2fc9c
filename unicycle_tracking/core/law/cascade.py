"""The tracking error (17) and the cascade law (19)-(23) of Petrov & Kralov (2025).

Inputs: the robot pose (x, y, theta), the reference sample (x_r, y_r, theta_r, v_r, omega_r)
with the reference accelerations (v_r', omega_r'), and the gains (k_e, k_mu).
Outputs: the command (v, omega) and every intermediate a monitor or a plot needs.
Signs follow docs/control_law.md. Everything is plain `math` on floats: this is
the hot path of the controller (about 1-2 us a call).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import ClassVar, NamedTuple

from ..errors import ConfigError
from ..kinematics import wrap_angle

__all__ = [
    'Gains',
    'LawOutput',
    'V_SINGULAR',
    'cascade_law',
    'error_norm',
    'pose_from_error',
    'tracking_error',
]

# Below this speed (m/s) the law is at its singular point D = N = 0: alpha = atan2(N, D) has
# no defined direction and alpha' grows like 1/v. There the law sets alpha' = 0, so that
# omega = omega_r - 2 k_mu mu turns the robot on the spot while v ~ 0 lets the position
# errors act through e_x' = -v_r + omega_r e_y, which moves (D, N) away from the origin.
V_SINGULAR = 1e-6


@dataclass(frozen=True)
class Gains:
    """Gains of the cascade law: k_e (1/s) on the position error, k_mu (1/s) on mu."""

    law: ClassVar[str] = 'cascade'
    names: ClassVar[tuple[str, ...]] = ('k_e', 'k_mu')

    k_e: float
    k_mu: float

    def __post_init__(self) -> None:
        for name in ('k_e', 'k_mu'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f'{name} must be a number, got {value!r}')
            if not math.isfinite(value) or value <= 0.0:
                raise ConfigError(f'{name} must be finite and > 0, got {value!r}')

    def values(self) -> tuple[float, ...]:
        """Return (k_e, k_mu), cascade_law's trailing arguments."""
        return (self.k_e, self.k_mu)

    @property
    def satisfies_design_condition(self) -> bool:
        """Whether k_mu > k_e / 2, the condition the paper states for its proof."""
        return self.k_mu > self.k_e / 2.0


class LawOutput(NamedTuple):
    """One evaluation of the cascade law. Units: m, rad, m/s, rad/s."""

    v: float
    omega: float
    e_x: float
    e_y: float
    e_theta: float
    mu: float
    alpha: float
    alpha_dot: float
    D: float
    N: float
    singular: bool


def tracking_error(
    x: float, y: float, theta: float, x_r: float, y_r: float, theta_r: float
) -> tuple[float, float, float]:
    """Return (e_x, e_y, e_theta) of (17): the robot expressed in the reference frame."""
    dx = x - x_r
    dy = y - y_r
    c = math.cos(theta_r)
    s = math.sin(theta_r)
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(theta - theta_r)


def pose_from_error(
    e_x: float, e_y: float, e_theta: float, x_r: float, y_r: float, theta_r: float
) -> tuple[float, float, float]:
    """Invert (17): the robot pose whose error against the reference is (e_x, e_y, e_theta)."""
    c = math.cos(theta_r)
    s = math.sin(theta_r)
    return x_r + c * e_x - s * e_y, y_r + s * e_x + c * e_y, theta_r + e_theta


def error_norm(e_x: float, e_y: float) -> float:
    """Return the position error norm ||e|| = sqrt(e_x^2 + e_y^2)."""
    return math.hypot(e_x, e_y)


def cascade_law(
    e_x: float,
    e_y: float,
    e_theta: float,
    v_r: float,
    omega_r: float,
    dv_r: float,
    domega_r: float,
    k_e: float,
    k_mu: float,
) -> LawOutput:
    """Evaluate (19)-(23) with the analytic alpha'.

    D = v_r - k_e e_x - omega_r e_y,  N = omega_r e_x - k_e e_y,
    v = sqrt(D^2 + N^2),  alpha = atan2(N, D),  mu = wrap(e_theta - alpha) / 2,
    omega = omega_r + alpha' - 2 k_mu mu,  alpha' = (N' D - N D') / v^2,
    with e_x', e_y' from (18) at this v. alpha' does not depend on omega.
    At the singular point v < V_SINGULAR the law sets alpha' = 0 (see V_SINGULAR).
    Gains are not validated here (this is the hot path): build them through Gains.
    """
    d = v_r - k_e * e_x - omega_r * e_y
    n = omega_r * e_x - k_e * e_y
    v = math.hypot(d, n)
    alpha = math.atan2(n, d)
    mu = 0.5 * wrap_angle(e_theta - alpha)
    singular = v < V_SINGULAR
    if singular:
        alpha_dot = 0.0
    else:
        ex_dot = -v_r + omega_r * e_y + v * math.cos(e_theta)
        ey_dot = -omega_r * e_x + v * math.sin(e_theta)
        n_dot = domega_r * e_x + omega_r * ex_dot - k_e * ey_dot
        d_dot = dv_r - k_e * ex_dot - domega_r * e_y - omega_r * ey_dot
        # Divide by v twice rather than by v*v, which underflows or overflows first.
        alpha_dot = ((n_dot * (d / v)) - (n * (d_dot / v))) / v
    omega = omega_r + alpha_dot - 2.0 * k_mu * mu
    return LawOutput(v, omega, e_x, e_y, e_theta, mu, alpha, alpha_dot, d, n, singular)
