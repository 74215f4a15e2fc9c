"""Splicing a new trajectory onto the current reference without a jump: the blend.

When a received trajectory replaces the one playing at its start t_s, the reference does not
jump onto it (joint_trajectory_controller on Jazzy likewise bridges from the current state).
Over [t_s, t_s + T] (T = `trajectory.blend_time`) the reference position is

    p(t) = p_old(t) + b(tau) (p_new(t) - p_old(t)),   tau = (t - t_s) / T,
    b(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,

the quintic smoothstep: b(0) = 0, b(1) = 1, and b', b'' vanish at both ends. So p, p' and
p'' equal the old trajectory's at t_s and the new one's at t_s + T: the reference's pose,
heading and speed are continuous (C^1), and so are its accelerations v_r', omega_r'
(C^2) where both trajectories are. Heading and twist follow from the blended curve as for
any planar curve: theta = atan2(y', x'), v = |p'|, omega = (x' y'' - y' x'') / v^2,
v' = p' . p'' / v; omega' is the central difference of omega (1e-3 T apart). Past its end,
the old trajectory is extended by its last twist (an arc). A blend whose speed would fall
below v_min (the two trajectories move in opposite directions) is refused.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .kinematics import integrate_arc
from .profiles import Envelope, Profile, ReferenceSample

__all__ = ['Blend', 'smoothstep']

Sampler = Callable[[int], ReferenceSample]


def smoothstep(tau: float) -> tuple[float, float, float]:
    """Return b(tau), b'(tau), b''(tau) of the quintic smoothstep (derivatives in tau)."""
    tau = min(1.0, max(0.0, tau))
    t2 = tau * tau
    return (t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - tau) ** 2,
            60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau))


def _derivatives(s: ReferenceSample) -> tuple[float, float, float, float, float, float]:
    """Return (x, y, x', y', x'', y'') of a unicycle sample."""
    c, n = math.cos(s.theta), math.sin(s.theta)
    turn = s.v * s.omega
    return s.x, s.y, s.v * c, s.v * n, s.dv * c - turn * n, s.dv * n + turn * c


def extended(sampler: Sampler, end_ns: int) -> Sampler:
    """Return sampler, extended past end_ns by the last sample's twist (an exact arc)."""
    last = sampler(end_ns)

    def sample(stamp_ns: int) -> ReferenceSample:
        if stamp_ns <= end_ns:
            return sampler(stamp_ns)
        dt = (stamp_ns - end_ns) * 1e-9
        x, y, theta = integrate_arc(last.x, last.y, last.theta, last.v, last.omega, dt)
        return ReferenceSample(last.t + dt, x, y, theta, last.v, last.omega, 0.0, 0.0)
    return sample


class Blend(Profile):
    """The reference from old to new over [start_ns, start_ns + T]; t = 0 at start_ns."""

    def __init__(self, old: Sampler, new: Sampler, start_ns: int, duration: float) -> None:
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f'a blend lasts > 0 s, got {duration!r}')
        self.old, self.new = old, new
        self.start_ns = start_ns
        self.duration = float(duration)

    def _curve(self, t: float) -> tuple[float, float, float, float, float, float]:
        stamp = self.start_ns + round(t * 1e9)
        o = _derivatives(self.old(stamp))
        n = _derivatives(self.new(stamp))
        T = self.duration
        b, b1, b2 = smoothstep(t / T)
        b1, b2 = b1 / T, b2 / (T * T)
        dx, dy = n[0] - o[0], n[1] - o[1]
        dvx, dvy = n[2] - o[2], n[3] - o[3]
        dax, day = n[4] - o[4], n[5] - o[5]
        return (o[0] + b * dx, o[1] + b * dy,
                o[2] + b * dvx + b1 * dx, o[3] + b * dvy + b1 * dy,
                o[4] + b * dax + 2.0 * b1 * dvx + b2 * dx,
                o[5] + b * day + 2.0 * b1 * dvy + b2 * dy)

    def _twist(self, t: float) -> tuple[float, float, float, float, float, float]:
        x, y, x1, y1, x2, y2 = self._curve(t)
        v2 = x1 * x1 + y1 * y1
        v = math.sqrt(v2)
        if v2 == 0.0:
            return x, y, 0.0, 0.0, 0.0, 0.0
        return x, y, math.atan2(y1, x1), v, (x1 * y2 - y1 * x2) / v2, (x1 * x2 + y1 * y2) / v

    def sample(self, t: float) -> ReferenceSample:
        t = min(max(t, 0.0), self.duration)
        x, y, theta, v, omega, dv = self._twist(t)
        h = 1e-3 * self.duration
        a, b = max(0.0, t - h), min(self.duration, t + h)
        domega = (self._twist(b)[4] - self._twist(a)[4]) / (b - a)
        return ReferenceSample(t, x, y, theta, v, omega, dv, domega)

    def twist(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rows = [self._twist(float(tk)) for tk in np.ravel(t)]
        return (np.array([r[3] for r in rows], dtype=float),
                np.array([r[4] for r in rows], dtype=float))

    def envelope_horizon(self, duration: float) -> float:
        return min(duration, self.duration)

    def envelope(self, duration: float) -> Envelope:
        grid = np.linspace(0.0, self.envelope_horizon(duration), 201)
        v, omega = self.twist(grid)
        return Envelope(float(v.min()), float(v.max()), float(np.abs(omega).max()))

    def slowest(self, count: int = 101) -> tuple[float, float]:
        """Return the blend's lowest speed and its time (s from its start)."""
        grid = np.linspace(0.0, self.duration, count)
        v, _ = self.twist(grid)
        i = int(np.argmin(v))
        return float(v[i]), float(grid[i])
