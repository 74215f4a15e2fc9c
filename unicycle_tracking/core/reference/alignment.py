"""Aligning reference samples with odometry stamps (free-running mode).

The controller must compare the robot at the odometry's stamp with the reference at that
same instant, not with whichever reference sample arrived last. ReferenceBuffer keeps the
recent samples by stamp and answers `at(stamp)`:

- an exact stamp match returns that sample unchanged (lockstep mode is always exact);
- a stamp between two samples is interpolated by cubic Hermite polynomials that use each
  sample's derivatives (position with (v cos theta, v sin theta), heading with omega, v and
  omega with v', omega'), so the error is O(h^4) for a sample spacing h;
- a stamp newer than the last sample by at most `max_extrapolation` is predicted from the last
  sample along the exact arc with the twist advanced by its derivatives;
- anything else (too old, too far ahead, empty buffer) returns None: the controller then
  treats the reference as missing.
"""

from __future__ import annotations

import bisect
import math

from ..kinematics import integrate_arc, wrap_angle
from .profile import ReferenceSample

__all__ = ['MAX_EXTRAPOLATION', 'ReferenceBuffer']

# How far (s) past its last sample the reference is predicted: the controller's and the
# analysis's one default.
MAX_EXTRAPOLATION = 0.1


def _hermite(p0: float, m0: float, p1: float, m1: float, h: float, s: float) -> float:
    s2 = s * s
    s3 = s2 * s
    return ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * h * m0
            + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * h * m1)


class ReferenceBuffer:
    """Recent reference samples keyed by stamp (int nanoseconds), oldest first."""

    def __init__(self, *, capacity: int = 512,
                 max_extrapolation: float = MAX_EXTRAPOLATION) -> None:
        if capacity < 2:
            raise ValueError(f'capacity must be >= 2, got {capacity}')
        self._stamps: list[int] = []
        self._samples: list[ReferenceSample] = []
        self._capacity = capacity
        self._max_extrapolation_ns = round(max_extrapolation * 1e9)

    def __len__(self) -> int:
        return len(self._stamps)

    @property
    def latest_stamp(self) -> int | None:
        """Return the stamp of the newest sample, or None."""
        return self._stamps[-1] if self._stamps else None

    def add(self, stamp_ns: int, sample: ReferenceSample) -> bool:
        """Append a sample; return False (and keep nothing) if its stamp is not the newest."""
        if self._stamps and stamp_ns <= self._stamps[-1]:
            return False
        self._stamps.append(stamp_ns)
        self._samples.append(sample)
        if len(self._stamps) > self._capacity:
            drop = len(self._stamps) - self._capacity
            del self._stamps[:drop]
            del self._samples[:drop]
        return True

    def clear(self) -> None:
        """Forget every sample."""
        self._stamps.clear()
        self._samples.clear()

    def at(self, stamp_ns: int, *, exact: bool = False) -> ReferenceSample | None:
        """Return the reference at stamp_ns (see the module docstring), or None.

        With exact=True only a sample with exactly that stamp is returned (lockstep).
        """
        stamps = self._stamps
        if not stamps:
            return None
        i = bisect.bisect_left(stamps, stamp_ns)
        if i < len(stamps) and stamps[i] == stamp_ns:
            return self._samples[i]
        if exact:
            return None
        if i == len(stamps):
            ahead = stamp_ns - stamps[-1]
            if ahead > self._max_extrapolation_ns:
                return None
            return self._extrapolate(self._samples[-1], ahead * 1e-9)
        if i == 0:
            return None
        return self._interpolate(self._samples[i - 1], self._samples[i],
                                 (stamp_ns - stamps[i - 1]) / (stamps[i] - stamps[i - 1]),
                                 (stamps[i] - stamps[i - 1]) * 1e-9)

    @staticmethod
    def _extrapolate(last: ReferenceSample, tau: float) -> ReferenceSample:
        v_mid = last.v + 0.5 * last.dv * tau
        w_mid = last.omega + 0.5 * last.domega * tau
        x, y, theta = integrate_arc(last.x, last.y, last.theta, v_mid, w_mid, tau)
        return ReferenceSample(last.t + tau, x, y, theta, last.v + last.dv * tau,
                               last.omega + last.domega * tau, last.dv, last.domega)

    @staticmethod
    def _interpolate(a: ReferenceSample, b: ReferenceSample, s: float, h: float
                     ) -> ReferenceSample:
        theta_b = a.theta + wrap_angle(b.theta - a.theta)
        x = _hermite(a.x, a.v * math.cos(a.theta), b.x, b.v * math.cos(b.theta), h, s)
        y = _hermite(a.y, a.v * math.sin(a.theta), b.y, b.v * math.sin(b.theta), h, s)
        theta = _hermite(a.theta, a.omega, theta_b, b.omega, h, s)
        v = _hermite(a.v, a.dv, b.v, b.dv, h, s)
        omega = _hermite(a.omega, a.domega, b.omega, b.domega, h, s)
        return ReferenceSample(a.t + s * (b.t - a.t), x, y, theta, v, omega,
                               a.dv + s * (b.dv - a.dv), a.domega + s * (b.domega - a.domega))
