"""The figure-eight reference, in closed form."""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from ..errors import ProfileError
from .profile import Profile, ReferenceSample, planar_twist, require_finite

__all__ = ['FigureEight']


@dataclass(frozen=True)
class FigureEight(Profile):
    """x = cx + a sin(w t), y = cy + b sin(2 w t), w = 2 pi / period; v_r > 0 throughout.

    x' = a w cos(w t) and y' = 2 b w cos(2 w t) never vanish together, so the heading
    theta_r = atan2(y', x') (wrapped) and omega_r = (x' y'' - y' x'') / v^2 are defined.
    """

    a: float
    b: float
    period: float
    cx: float = 0.0
    cy: float = 0.0

    def __post_init__(self) -> None:
        require_finite(self, ('a', 'b', 'period', 'cx', 'cy'))
        if self.a <= 0.0 or self.b <= 0.0:
            raise ProfileError(f'figure-eight sizes must be > 0, got a={self.a}, b={self.b}')
        if self.period <= 0.0:
            raise ProfileError(f'figure-eight period must be > 0, got {self.period}')

    def _derivatives(self, t: float) -> tuple[float, ...]:
        w = 2.0 * math.pi / self.period
        a, b = self.a, self.b
        su, cu = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2 * w * t), math.cos(2 * w * t)
        x, y = self.cx + a * su, self.cy + b * s2
        x1, y1 = a * w * cu, 2 * b * w * c2
        x2, y2 = -a * w * w * su, -4 * b * w * w * s2
        x3, y3 = -a * w ** 3 * cu, -8 * b * w ** 3 * c2
        return x, y, x1, y1, x2, y2, x3, y3

    def sample(self, t: float) -> ReferenceSample:
        x, y, x1, y1, x2, y2, x3, y3 = self._derivatives(t)
        v2 = x1 * x1 + y1 * y1
        v = math.sqrt(v2)
        cross = x1 * y2 - y1 * x2
        dot = x1 * x2 + y1 * y2
        omega = cross / v2
        dv = dot / v
        # d/dt (cross / v2) with cross' = x' y''' - y' x''' and v2' = 2 (x' x'' + y' y'').
        domega = (x1 * y3 - y1 * x3) / v2 - cross * 2.0 * dot / (v2 * v2)
        return ReferenceSample(t, x, y, math.atan2(y1, x1), v, omega, dv, domega)

    def twist(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.twist_and_rates(t)[:2]

    def twist_and_rates(
        self, t: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        w = 2.0 * math.pi / self.period
        su, cu, s2, c2 = np.sin(w * t), np.cos(w * t), np.sin(2 * w * t), np.cos(2 * w * t)
        x1, y1 = self.a * w * cu, 2 * self.b * w * c2
        x2, y2 = -self.a * w * w * su, -4 * self.b * w * w * s2
        x3, y3 = -self.a * w ** 3 * cu, -8 * self.b * w ** 3 * c2
        return planar_twist(x1, y1, x2, y2, x3, y3)

    def envelope_horizon(self, duration: float) -> float:
        """Return at most one period: the twist is periodic."""
        return min(duration, self.period)
