"""Sums of terms: constant + sinusoids + rationals, for v_r and omega_r each.

theta_r is the closed-form integral of omega_r; x_r, y_r come from a composite quadrature of
the closed-form twist (a derivative-corrected Lobatto rule from cached 50 ms panel
boundaries, exact to degree 7), accurate to ~1e-14 m. The envelope is each term's range,
tightened by the certified search of core.reference.envelope.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import NamedTuple

import numpy as np

from ..errors import ProfileError
from .envelope import EPS, Envelope, Range, SmoothFunction, envelope_from, envelope_range
from .profile import Profile, ReferenceSample, require_finite

__all__ = ['Rational', 'Sinusoid', 'TermsProfile', 'TimeSeries']


@dataclass(frozen=True)
class Sinusoid:
    """amplitude * sin(frequency * t + phase); frequency in rad/s."""

    amplitude: float
    frequency: float
    phase: float = 0.0


@dataclass(frozen=True)
class Rational:
    """a + b / (t + c), with c > 0 so that it is defined for every t >= 0."""

    a: float
    b: float
    c: float

    def __post_init__(self) -> None:
        if not self.c > 0.0:
            raise ProfileError(f'a rational term a + b/(t + c) needs c > 0, got c = {self.c}')


@dataclass(frozen=True)
class TimeSeries:
    """f(t) = constant + sum of sinusoids + sum of rationals, with f', and its integral."""

    constant: float = 0.0
    sinusoids: tuple[Sinusoid, ...] = ()
    rationals: tuple[Rational, ...] = ()

    def __post_init__(self) -> None:
        values = [self.constant]
        for s in self.sinusoids:
            values += [s.amplitude, s.frequency, s.phase]
        for r in self.rationals:
            values += [r.a, r.b, r.c]
        if not all(math.isfinite(value) for value in values):
            raise ProfileError(f'every coefficient must be finite: {self}')

    def value(self, t: float) -> float:
        """Return f(t)."""
        total = self.constant
        for s in self.sinusoids:
            total += s.amplitude * math.sin(s.frequency * t + s.phase)
        for r in self.rationals:
            total += r.a + r.b / (t + r.c)
        return total

    def derivative(self, t: float) -> float:
        """Return f'(t)."""
        total = 0.0
        for s in self.sinusoids:
            total += s.amplitude * s.frequency * math.cos(s.frequency * t + s.phase)
        for r in self.rationals:
            total -= r.b / (t + r.c) ** 2
        return total

    def integral(self, t: float) -> float:
        """Return the closed-form integral of f from 0 to t."""
        total = self.constant * t
        for s in self.sinusoids:
            if s.frequency == 0.0:
                total += s.amplitude * math.sin(s.phase) * t
            else:
                total -= s.amplitude / s.frequency * (
                    math.cos(s.frequency * t + s.phase) - math.cos(s.phase))
        for r in self.rationals:
            total += r.a * t + r.b * math.log((t + r.c) / r.c)
        return total

    def values(self, t: np.ndarray) -> np.ndarray:
        """Return f at the times t, vectorised."""
        total = np.full_like(t, self.constant, dtype=float)
        for s in self.sinusoids:
            total += s.amplitude * np.sin(s.frequency * t + s.phase)
        for r in self.rationals:
            total += r.a + r.b / (t + r.c)
        return total

    def values_and_rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return f and f' at the times t, vectorised."""
        rates = np.zeros_like(t, dtype=float)
        for s in self.sinusoids:
            rates += s.amplitude * s.frequency * np.cos(s.frequency * t + s.phase)
        for r in self.rationals:
            rates -= r.b / (t + r.c) ** 2
        return self.values(t), rates

    def curvature(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Return a bound of |f''| on each [a, b] (a >= 0): sum A f^2 + sum 2 |b| / (a + c)^3."""
        bound = np.full_like(a, sum(abs(s.amplitude) * s.frequency ** 2 for s in self.sinusoids),
                             dtype=float)
        for r in self.rationals:
            bound += 2.0 * abs(r.b) / (a + r.c) ** 3
        return bound

    def scale(self) -> float:
        """Return a bound of |f| for t >= 0."""
        return (abs(self.constant) + sum(abs(s.amplitude) for s in self.sinusoids)
                + sum(abs(r.a) + abs(r.b) / r.c for r in self.rationals))

    def term_bounds(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (low, high) of f on each [a, b], from each term's own range (vectorised)."""
        low = np.full_like(a, self.constant, dtype=float)
        high = low.copy()
        for s in self.sinusoids:
            u0, u1 = s.frequency * a + s.phase, s.frequency * b + s.phase
            least, most = _sine_ranges(np.minimum(u0, u1), np.maximum(u0, u1))
            amplitude = abs(s.amplitude)
            if s.amplitude < 0.0:
                least, most = -most, -least
            low += amplitude * least
            high += amplitude * most
        for r in self.rationals:
            ends_a, ends_b = r.b / (a + r.c), r.b / (b + r.c)
            low += r.a + np.minimum(ends_a, ends_b)
            high += r.a + np.maximum(ends_a, ends_b)
        return low, high

    def period(self) -> float | None:
        """Return a period of f when it has one (no rational terms, commensurate frequencies).

        The frequencies must be integer multiples of a common one up to 1e-12 (relative),
        with ratios of denominators up to 1000.
        """
        from fractions import Fraction

        if any(r.b != 0.0 for r in self.rationals):
            return None
        frequencies = [abs(s.frequency) for s in self.sinusoids
                       if s.amplitude != 0.0 and s.frequency != 0.0]
        if not frequencies:
            return None
        base = frequencies[0]
        ratios = [Fraction(f / base).limit_denominator(1000) for f in frequencies]
        if any(abs(float(q) * base - f) > 1e-12 * f for q, f in zip(ratios, frequencies)):
            return None
        denominator = math.lcm(*(q.denominator for q in ratios))
        numerator = math.gcd(*(q.numerator * (denominator // q.denominator) for q in ratios))
        return 2.0 * math.pi / (base * numerator / denominator)

    def term_range(self, t1: float) -> tuple[float, float, bool]:
        """Return (low, high, exact): the sum of each term's own range over [0, t1].

        low <= f <= high on [0, t1]; the bounds are attained (exact) when at most one term
        varies, since a sum's extremes need not coincide.
        """
        low = high = self.constant
        varying = 0
        for s in self.sinusoids:
            if s.amplitude == 0.0:
                continue
            if s.frequency == 0.0:
                low += s.amplitude * math.sin(s.phase)
                high += s.amplitude * math.sin(s.phase)
                continue
            least, most = _sine_range(s.phase, s.phase + s.frequency * t1)
            varying += 1
            low += s.amplitude * (least if s.amplitude > 0.0 else most)
            high += s.amplitude * (most if s.amplitude > 0.0 else least)
        for r in self.rationals:
            ends = (r.b / r.c, r.b / (t1 + r.c))
            low += r.a + min(ends)
            high += r.a + max(ends)
            varying += r.b != 0.0
        return low, high, varying <= 1


def _sine_ranges(u0: np.ndarray, u1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (min, max) of sin over each [u0, u1] (u0 <= u1), vectorised."""
    ends_0, ends_1 = np.sin(u0), np.sin(u1)

    def reaches(peak: float) -> np.ndarray:  # a peak + 2 pi k in [u0, u1]
        return peak + 2.0 * math.pi * np.ceil((u0 - peak) / (2.0 * math.pi)) <= u1

    return (np.where(reaches(1.5 * math.pi), -1.0, np.minimum(ends_0, ends_1)),
            np.where(reaches(0.5 * math.pi), 1.0, np.maximum(ends_0, ends_1)))


def _sine_range(u0: float, u1: float) -> tuple[float, float]:
    """Return (min, max) of sin over the interval between u0 and u1."""
    u0, u1 = min(u0, u1), max(u0, u1)
    ends = (math.sin(u0), math.sin(u1))

    def reaches(peak: float) -> bool:  # a peak + 2 pi k in [u0, u1]
        return peak + 2.0 * math.pi * math.ceil((u0 - peak) / (2.0 * math.pi)) <= u1

    return (-1.0 if reaches(1.5 * math.pi) else min(ends),
            1.0 if reaches(0.5 * math.pi) else max(ends))


# The rule for one step [a, b] of the position integral (h = b - a, m the midpoint):
#     h (37/270 (g(a) + g(b)) + 49/135 (g(m - u) + g(m + u))) + h^2/180 (g'(a) - g'(b)),
# u = h / (2 sqrt 7): Lobatto's idea with the end derivatives as well (Hermite), exact for
# polynomials of degree 7, the error ~1e-9 h^9 |g^(8)|.
_INNER = 0.5 / math.sqrt(7.0)
_W_END, _W_INNER, _W_RATE = 37.0 / 270.0, 49.0 / 135.0, 1.0 / 180.0


class _Anchor(NamedTuple):
    """The position integral at time t, with the integrand g there and its rate g'."""

    t: float
    x: float
    y: float
    g: tuple[float, float, float, float]  # v_r (cos, sin) theta_r and its time derivative


@dataclass(frozen=True)
class TermsProfile(Profile):
    """v_r(t) and omega_r(t) given as TimeSeries; theta_r in closed form, x_r, y_r by quadrature.

    The position integral of g = v_r (cos, sin) theta_r is kept at panel boundaries (every
    `panel` seconds, each from the one before); a sample integrates from the boundary below
    it by the rule above, which uses g and g' = v_r' (cos, sin) - v_r omega_r (sin, -cos) at
    both ends: the boundary's are cached, and the sample's own are what the sample computes
    anyway (v_r, v_r', omega_r, theta_r). So a sample costs two new evaluations of the twist
    (8 before, with 8-point Gauss-Legendre), and its value does not depend on which samples
    came before: the same t gives the same bits, in any order.
    """

    v_r: TimeSeries
    omega_r: TimeSeries
    x0: float = 0.0
    y0: float = 0.0
    theta0: float = 0.0
    panel: float = 0.05
    _cache: list[_Anchor] = field(default_factory=list, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        require_finite(self, ('x0', 'y0', 'theta0'))
        if self.v_r.value(0.0) <= 0.0:
            raise ProfileError(
                f'v_r must be > 0 (Assumption 1) but v_r(0) = {self.v_r.value(0.0):.6g} m/s')
        if not (isinstance(self.panel, float) and 0.0 < self.panel <= 1.0):
            raise ProfileError(f'TermsProfile.panel must be in (0, 1] s, got {self.panel!r}')
        self._cache.append(_Anchor(0.0, 0.0, 0.0, self._integrand(0.0)))

    def _theta(self, t: float) -> float:
        return self.theta0 + self.omega_r.integral(t)

    def _integrand(self, t: float) -> tuple[float, float, float, float]:
        """Return g = v_r (cos, sin) theta_r at t and its rate g'."""
        return _rates(self.v_r.value(t), self._theta(t), self.omega_r.value(t),
                      self.v_r.derivative(t))

    def _step(self, start: _Anchor, t: float,
              g: tuple[float, float, float, float]) -> tuple[float, float]:
        """Return the integral at t (where the integrand is g) from start, by the rule above."""
        a, x, y, ga = start
        h = t - a
        mid, off = a + 0.5 * h, _INNER * h
        value, integral, theta0 = self.v_r.value, self.omega_r.integral, self.theta0
        s1, s2 = value(mid - off), value(mid + off)
        th1, th2 = theta0 + integral(mid - off), theta0 + integral(mid + off)
        sx = (_W_END * (ga[0] + g[0]) + _W_RATE * h * (ga[2] - g[2])
              + _W_INNER * (s1 * math.cos(th1) + s2 * math.cos(th2)))
        sy = (_W_END * (ga[1] + g[1]) + _W_RATE * h * (ga[3] - g[3])
              + _W_INNER * (s1 * math.sin(th1) + s2 * math.sin(th2)))
        return x + h * sx, y + h * sy

    def _position(self, t: float, g: tuple[float, float, float, float]) -> tuple[float, float]:
        k = int(t // self.panel)
        cache = self._cache
        while len(cache) <= k:
            end = len(cache) * self.panel
            g_end = self._integrand(end)
            cache.append(_Anchor(end, *self._step(cache[-1], end, g_end), g_end))
        anchor = cache[k]
        x, y = self._step(anchor, t, g) if t > anchor.t else (anchor.x, anchor.y)
        return self.x0 + x, self.y0 + y

    def sample(self, t: float) -> ReferenceSample:
        if t < 0.0:
            raise ProfileError(f'a profile starts at t = 0; got t = {t}')
        speed, theta = self.v_r.value(t), self._theta(t)
        omega, dv = self.omega_r.value(t), self.v_r.derivative(t)
        x, y = self._position(t, _rates(speed, theta, omega, dv))
        return ReferenceSample(t, x, y, theta, speed, omega, dv, self.omega_r.derivative(t))

    def twist(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.v_r.values(t), self.omega_r.values(t)

    def twist_and_rates(
        self, t: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        v, dv = self.v_r.values_and_rates(t)
        omega, domega = self.omega_r.values_and_rates(t)
        return v, omega, dv, domega

    def envelope(self, duration: float) -> Envelope:
        """Bound the twist over [0, duration]: each term's range, tightened by branch and bound.

        A sum of one varying term has the exact range of that term (TimeSeries.term_range);
        otherwise envelope_range searches with the closed-form bound of |f''|, so the result is
        certified. Memory and time do not grow with the duration (see envelope_range).
        """
        ranges = []
        for series in (self.v_r, self.omega_r):
            low, high, exact = series.term_range(duration)
            pad = EPS * max(1.0, series.scale())
            found = Range(low - pad, high + pad, 0.0, math.inf)
            if not exact or (series is self.v_r and found.lower <= 0.0):
                f = SmoothFunction(series.values_and_rates, series.curvature, series.scale(),
                              series.term_bounds)
                period = series.period()
                searched = envelope_range(f, 0.0, duration if period is None
                                          else min(duration, period))
                found = Range(max(found.lower, searched.lower), min(found.upper, searched.upper),
                              searched.t_min, searched.f_min)
            ranges.append(found)
        return envelope_from(*ranges)


def _rates(speed: float, theta: float, omega: float,
           dv: float) -> tuple[float, float, float, float]:
    """Return g = v (cos, sin) theta and g' = v' (cos, sin) theta + v omega (-sin, cos) theta."""
    c, s = math.cos(theta), math.sin(theta)
    turn = speed * omega
    return speed * c, speed * s, dv * c - turn * s, dv * s + turn * c

