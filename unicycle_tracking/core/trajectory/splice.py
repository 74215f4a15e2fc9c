"""Splicing a new trajectory onto the current reference without a jump: the blend.

When a received trajectory replaces the one playing at its start t_s, the reference does not
jump onto it: like joint_trajectory_controller on Jazzy, it bridges from the current state.
The current reference's state at t_s, its pose p0, velocity p0' and acceleration p0''
(from v_r, theta_r, omega_r, v_r'), is carried on as q(t) = p0 + p0' t + p0'' t^2 / 2, and
over [t_s, t_s + T] (T = `trajectory.blend_time`) the reference position is

    p(t) = q(t) + b(tau) (p_new(t) - q(t)),   tau = (t - t_s) / T,
    b(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,

the quintic smoothstep: b(0) = 0, b(1) = 1, and b', b'' vanish at both ends. So p, p' and
p'' equal the current reference's at t_s and the new trajectory's at t_s + T: the
reference's pose, heading and speed are continuous (C^1), and so are its accelerations
v_r', omega_r' (C^2) where the new trajectory is. Heading and twist follow from the blended
curve as for any planar curve: theta = atan2(y', x'), v = |p'|, omega = (x' y'' - y' x'')
/ v^2, v' = p' . p'' / v; omega' is the central difference of omega (1e-3 T apart). The
blend depends only on the state at t_s and on the new trajectory, so blends never nest
(a replacement during a blend starts from the blend's state).

`Blend.problem` checks a blend on a grid of BLEND_CHECKS points: it must move forwards
(its velocity's component along both the old heading and the new trajectory's heading at
least a given speed: a blend onto a start far behind the current reference would run
backwards), and fit limits.* (v, |omega|, and their rates by differences between points).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from ..reference.envelope import Envelope
from ..reference.profile import Profile, ReferenceSample

__all__ = ['BLEND_CHECKS', 'Blend', 'smoothstep']

Sampler = Callable[[int], ReferenceSample]
BLEND_CHECKS = 41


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


class Blend(Profile):
    """The reference from the current state onto new over [start_ns, start_ns + T]."""

    def __init__(self, current: ReferenceSample, new: Sampler, start_ns: int,
                 duration: float) -> None:
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f'a blend lasts > 0 s, got {duration!r}')
        self.state = _derivatives(current)
        self.heading = current.theta
        self.new = new
        self.start_ns = start_ns
        self.duration = float(duration)

    def _curve(self, t: float) -> tuple[tuple[float, ...], ReferenceSample]:
        x0, y0, vx, vy, ax, ay = self.state
        o = (x0 + vx * t + 0.5 * ax * t * t, y0 + vy * t + 0.5 * ay * t * t,
             vx + ax * t, vy + ay * t, ax, ay)
        sample = self.new(self.start_ns + round(t * 1e9))
        n = _derivatives(sample)
        T = self.duration
        b, b1, b2 = smoothstep(t / T)
        b1, b2 = b1 / T, b2 / (T * T)
        dx, dy = n[0] - o[0], n[1] - o[1]
        dvx, dvy = n[2] - o[2], n[3] - o[3]
        dax, day = n[4] - o[4], n[5] - o[5]
        return (o[0] + b * dx, o[1] + b * dy,
                o[2] + b * dvx + b1 * dx, o[3] + b * dvy + b1 * dy,
                o[4] + b * dax + 2.0 * b1 * dvx + b2 * dx,
                o[5] + b * day + 2.0 * b1 * dvy + b2 * dy), sample

    def _twist(self, t: float) -> tuple[float, float, float, float, float, float]:
        (x, y, x1, y1, x2, y2), _ = self._curve(t)
        v2 = x1 * x1 + y1 * y1
        v = math.sqrt(v2)
        if v2 == 0.0:
            return x, y, 0.0, 0.0, 0.0, 0.0
        return x, y, math.atan2(y1, x1), v, (x1 * y2 - y1 * x2) / v2, (x1 * x2 + y1 * y2) / v

    def pose(self, t: float) -> tuple[float, float, float]:
        """Return (x, y, theta) at t (for the path: without the twist's rates)."""
        x, y, theta, _, _, _ = self._twist(min(max(t, 0.0), self.duration))
        return x, y, theta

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
        grid = np.linspace(0.0, self.envelope_horizon(duration), BLEND_CHECKS)
        v, omega = self.twist(grid)
        return Envelope(float(v.min()), float(v.max()), float(np.abs(omega).max()))

    def problem(self, forwards: float, limits: Any) -> str:
        """Return what is wrong with the blend ('' if nothing): backwards, or over limits.*.

        forwards: the least speed along both headings (the current reference's at the
        start, the new trajectory's at each point) the blend must keep.
        """
        grid = np.linspace(0.0, self.duration, BLEND_CHECKS)
        c0, s0 = math.cos(self.heading), math.sin(self.heading)
        speeds, turns = [], []
        for t in grid:
            (_, _, x1, y1, x2, y2), new = self._curve(float(t))
            along = min(x1 * c0 + y1 * s0,
                        x1 * math.cos(new.theta) + y1 * math.sin(new.theta))
            if along < forwards:
                return (f'would slow to {along:.3f} m/s along its path at {t:.2f} s (it '
                        'would run backwards)')
            v2 = x1 * x1 + y1 * y1
            speeds.append(math.sqrt(v2))
            turns.append((x1 * y2 - y1 * x2) / v2)
        v, w = np.array(speeds), np.array(turns)
        dt = float(grid[1] - grid[0])
        for name, values, limit in (('v_max', np.abs(v), limits.v_max),
                                    ('omega_max', np.abs(w), limits.omega_max),
                                    ('accel_max', np.abs(np.diff(v)) / dt, limits.accel_max),
                                    ('alpha_max', np.abs(np.diff(w)) / dt, limits.alpha_max)):
            if math.isfinite(limit) and values.max() > limit * (1.0 + 1e-3):
                return f'needs {values.max():.3g} against limits.{name} = {limit:g}'
        return ''
