"""Constant twist: lines and circles, exact."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ProfileError
from ..kinematics import integrate_arc
from .envelope import Envelope
from .profile import Profile, ReferenceSample, require_finite

__all__ = ['ConstantTwist']


@dataclass(frozen=True)
class ConstantTwist(Profile):
    """v_r, omega_r constant: a line (omega_r = 0) or a circle, from (x0, y0, theta0)."""

    v: float
    omega: float
    x0: float = 0.0
    y0: float = 0.0
    theta0: float = 0.0

    def __post_init__(self) -> None:
        require_finite(self, ('v', 'omega', 'x0', 'y0', 'theta0'))
        if self.v <= 0.0:
            raise ProfileError(f'v_r must be > 0 (Assumption 1), got {self.v}')

    def sample(self, t: float) -> ReferenceSample:
        x, y, theta = integrate_arc(self.x0, self.y0, self.theta0, self.v, self.omega, t)
        return ReferenceSample(t, x, y, theta, self.v, self.omega, 0.0, 0.0)

    def twist(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.full_like(t, self.v, dtype=float), np.full_like(t, self.omega, dtype=float)

    def twist_and_rates(
        self, t: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        v, omega = self.twist(t)
        return v, omega, np.zeros_like(v), np.zeros_like(v)

    def envelope(self, duration: float) -> Envelope:
        """Return the exact envelope: the twist is constant."""
        return Envelope(self.v, self.v, abs(self.omega))
