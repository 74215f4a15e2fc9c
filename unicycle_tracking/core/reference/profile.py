"""The reference robot (16) as a function of time: the sample, and the Profile interface.

Every profile gives, at any t >= 0, the sample (x_r, y_r, theta_r, v_r, omega_r, v_r',
omega_r'). Poses are exact where a closed form exists (constant twist, figure-eight) and
otherwise come from a quadrature of the closed-form twist (core.reference.terms): the
reference is never integrated by holding its twist per step.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
import math
from typing import NamedTuple, Sequence

import numpy as np

from ..errors import ProfileError
from .envelope import (Envelope, SmoothFunction, envelope_from, envelope_range,
                       estimate_curvature)

__all__ = ['Profile', 'ReferenceSample', 'planar_twist', 'require_finite']


class ReferenceSample(NamedTuple):
    """The reference robot at time t: pose, twist and the twist's time derivatives."""

    t: float
    x: float
    y: float
    theta: float
    v: float
    omega: float
    dv: float
    domega: float


class Profile(ABC):
    """A reference trajectory. Subclasses give the twist; the pose follows from it."""

    @abstractmethod
    def sample(self, t: float) -> ReferenceSample:
        """Return the reference at time t (seconds since the start of the profile)."""

    @abstractmethod
    def twist(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (v_r, omega_r) at the times t, vectorised."""

    def twist_and_rates(
        self, t: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return (v_r, omega_r, v_r', omega_r') at the times t, vectorised."""
        rows = [self.sample(float(x)) for x in np.ravel(t)]
        table = np.array([[r.v, r.omega, r.dv, r.domega] for r in rows], dtype=float)
        table = table.reshape(-1, 4)
        return table[:, 0], table[:, 1], table[:, 2], table[:, 3]

    def envelope_horizon(self, duration: float) -> float:
        """Return the end of the interval whose twist range is that of [0, duration]."""
        return duration

    def envelope(self, duration: float) -> Envelope:
        """Bound (v_r, omega_r) over [0, duration]: v_r_min below, v_r_max and |omega_r| above.

        Generic rule (subclasses with closed-form derivative bounds do better): the twist and
        its rates on a grid of at most ENVELOPE_INTERVALS intervals over the horizon, with
        the interpolation margin from the grid's largest second difference (doubled), refined
        near the extremes; see envelope_range. Memory does not grow with the duration.
        Raises ProfileError when v_r is not positive somewhere in that interval.
        """
        end = self.envelope_horizon(duration)

        def part(index: int) -> SmoothFunction:
            def evaluate(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                both = self.twist_and_rates(t)
                return both[index], both[index + 2]

            return SmoothFunction(evaluate, *estimate_curvature(evaluate, 0.0, end))

        v, omega = part(0), part(1)
        return envelope_from(envelope_range(v, 0.0, end), envelope_range(omega, 0.0, end))


def planar_twist(
    x1: np.ndarray, y1: np.ndarray, x2: np.ndarray, y2: np.ndarray, x3: np.ndarray,
    y3: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return (v, omega, v', omega') of a planar curve from its first three derivatives."""
    v2 = x1 * x1 + y1 * y1
    v = np.sqrt(v2)
    cross = x1 * y2 - y1 * x2
    dot = x1 * x2 + y1 * y2
    domega = (x1 * y3 - y1 * x3) / v2 - cross * 2.0 * dot / (v2 * v2)
    return v, cross / v2, dot / v, domega


def require_finite(obj: object, names: Sequence[str]) -> None:
    """Raise ProfileError unless each of the attributes `names` of obj is a finite number."""
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise ProfileError(
                f'{type(obj).__name__}.{name} must be a finite number, got {value!r}')

