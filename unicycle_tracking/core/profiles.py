"""Reference profiles: the virtual robot (16) as a function of time.

Every profile gives, at any t >= 0, the sample (x_r, y_r, theta_r, v_r, omega_r, v_r',
omega_r'). Poses are exact where a closed form exists (constant twist, figure-eight) and
otherwise come from a composite quadrature of the closed-form twist (a derivative-corrected
Lobatto rule from cached 50 ms panel boundaries, exact to degree 7), accurate to ~1e-14 m:
the reference is never integrated by holding its twist per step.
A profile's envelope (Assumption 1) is a certified bound of its twist over [0, duration],
computed without a grid that grows with the duration (envelope_range).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
import math
import sys
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np

from .csv_columns import read_csv_columns
from .errors import ProfileError
from .kinematics import integrate_arc

__all__ = [
    'ConstantTwist',
    'Envelope',
    'FigureEight',
    'Profile',
    'Rational',
    'ReferenceSample',
    'Sinusoid',
    'TermsProfile',
    'TimeSeries',
    'TrajectoryFile',
]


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


@dataclass(frozen=True)
class Envelope:
    """Assumption 1's envelope: v_r in [v_r_min, v_r_max], |omega_r| <= omega_r_max."""

    v_r_min: float
    v_r_max: float
    omega_r_max: float

    def __post_init__(self) -> None:
        for name in ('v_r_min', 'v_r_max', 'omega_r_max'):
            if not math.isfinite(getattr(self, name)):
                raise ProfileError(f'envelope {name} must be finite, got {getattr(self, name)}')
        if self.v_r_min <= 0.0:
            raise ProfileError(f'envelope v_r_min must be > 0 (Assumption 1), got {self.v_r_min}')
        if self.v_r_max < self.v_r_min:
            raise ProfileError(
                f'envelope v_r_max ({self.v_r_max}) is below v_r_min ({self.v_r_min})')
        if self.omega_r_max < 0.0:
            raise ProfileError(f'envelope omega_r_max must be >= 0, got {self.omega_r_max}')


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

        def part(index: int) -> _Function:
            def evaluate(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                both = self.twist_and_rates(t)
                return both[index], both[index + 2]

            return _Function(evaluate, *_estimate(evaluate, 0.0, end))

        v, omega = part(0), part(1)
        return _envelope_from(envelope_range(v, 0.0, end), envelope_range(omega, 0.0, end))


# ---------------------------------------------------------------------------------------
# Certified ranges of a smooth function of time, in memory that does not grow with the span.

ENVELOPE_INTERVALS = 2 ** 18  # at most this many first-level intervals over the span
_CHUNK = 4096  # intervals split at once (times _SPLIT: the working set of one step)
_SPLIT = 8  # an unresolved interval is split into this many
_OPEN = 2 ** 16  # unresolved intervals kept; beyond that the highest are settled as they are
_BUDGET = 2 ** 20  # evaluations per bound, after which the open intervals are settled
_FIRST_MARGIN = 0.01  # first-level intervals have an interpolation margin of about 1 %
_EPS = 8.0 * sys.float_info.epsilon  # rounding allowance, relative to the function's scale

Evaluate = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
Curvature = Callable[[np.ndarray, np.ndarray], np.ndarray]
Bounds = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class _Function:
    """A smooth f of time, vectorised over arrays of times or of intervals [a, b].

    evaluate(t) gives (f, f'); curvature(a, b) >= |f''| on each [a, b]; bounds(a, b), when
    given, are other bounds (low, high) of f on each [a, b], such as each term's own range.
    """

    evaluate: Evaluate
    curvature: Curvature
    scale: float = 1.0  # a bound of |f|, for the tolerances
    bounds: Bounds | None = None

    def negated(self) -> _Function:
        def evaluate(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            values, rates = self.evaluate(t)
            return -values, -rates

        bounds = self.bounds
        negated_bounds: Bounds | None = None
        if bounds is not None:
            def negated_bounds(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                low, high = bounds(a, b)
                return -high, -low

        return _Function(evaluate, self.curvature, self.scale, negated_bounds)


@dataclass(frozen=True)
class Range:
    """lower <= f <= upper on the span; f(t_min) = f_min is the lowest value found."""

    lower: float
    upper: float
    t_min: float
    f_min: float


def envelope_range(f: _Function, t0: float, t1: float, *, tolerance: float = 1e-9) -> Range:
    """Return certified bounds of f on [t0, t1] (rounding allowed for) by branch and bound.

    On [a, b] with |f''| <= m, f is at least min(f(a), f(b)) - m (b - a)^2 / 8 (the linear
    interpolation error), and exactly min(f(a), f(b)) when f' provably keeps its sign:
    f'(a), f'(b) of one sign with |f'(a) + f'(b)| > m (b - a); f.bounds can only raise that.
    The interval with the lowest bound is split first (best first), until every interval's
    margin is within tolerance * scale or its bound is above the lowest value found. The
    first level has at most ENVELOPE_INTERVALS intervals, made _CHUNK at a time; at most
    _OPEN stay unresolved, and after _BUDGET evaluations the rest are settled as they are:
    the bounds stay certified, only looser, and memory and time do not grow with t1 - t0.
    """
    low = _Search(f, t0, t1, tolerance).run()
    high = _Search(f.negated(), t0, t1, tolerance).run()
    pad = _EPS * max(1.0, f.scale)
    return Range(low[0] - pad, -high[0] + pad, low[2], low[1])


class _Search:
    """Best-first branch and bound for a certified lower bound of f on [t0, t1]."""

    def __init__(self, f: _Function, t0: float, t1: float, tolerance: float) -> None:
        self.f = f
        self.t0, self.t1 = t0, t1
        self.scale = max(1.0, f.scale)
        self.tol = tolerance * self.scale
        self.best = math.inf  # the lowest value of f found, at best_t
        self.best_t = t0
        self.bound = math.inf  # the lowest bound of the settled intervals
        self.budget = _BUDGET
        self.open = np.empty((7, 0))  # rows a, b, f(a), f(b), f'(a), f'(b), bound

    def run(self) -> tuple[float, float, float]:
        """Return (certified lower bound, lowest value found, its time)."""
        span = self.t1 - self.t0
        m_all = float(self.f.curvature(np.array([self.t0]), np.array([self.t1]))[0])
        n = 1
        if span > 0.0 and m_all > 0.0:
            first = math.sqrt(8.0 * _FIRST_MARGIN * self.scale / m_all)
            n = int(min(ENVELOPE_INTERVALS, max(1.0, math.ceil(span / first))))
        for start in range(0, n, _CHUNK):
            k = np.arange(start, min(n, start + _CHUNK) + 1, dtype=float)
            t = self.t0 + span * (k / n)
            values, rates = self.f.evaluate(t)
            self.budget -= len(t)
            self._add(t[:-1], t[1:], values[:-1], values[1:], rates[:-1], rates[1:])
        while self.open.shape[1]:
            self._settle(self.open[6] >= self.best)  # cannot hold anything lower
            if not self.open.shape[1]:
                break
            if self.budget <= 0:
                self._settle(np.ones(self.open.shape[1], dtype=bool))
                break
            self._split()
        return min(self.bound, self.best), self.best, self.best_t

    def _settle(self, which: np.ndarray) -> None:
        if which.any():
            self.bound = min(self.bound, float(self.open[6, which].min()))
            self.open = self.open[:, ~which]

    def _add(self, a: np.ndarray, b: np.ndarray, fa: np.ndarray, fb: np.ndarray,
             da: np.ndarray, db: np.ndarray) -> None:
        lowest = np.minimum(fa, fb)
        i = int(np.argmin(lowest))
        if lowest[i] < self.best:
            self.best, self.best_t = float(lowest[i]), float(a[i] if fa[i] <= fb[i] else b[i])
        h = b - a
        m = self.f.curvature(a, b)
        monotone = (((da > 0.0) & (db > 0.0) & (da + db > m * h))
                    | ((da < 0.0) & (db < 0.0) & (da + db < -m * h)))
        margin = np.where(monotone, 0.0, m * h * h / 8.0)
        low = lowest - margin
        if self.f.bounds is not None:
            low = np.maximum(low, self.f.bounds(a, b)[0])
        unresolved = (margin > self.tol) & (low < self.best)
        if not unresolved.all():
            self.bound = min(self.bound, float(low[~unresolved].min()))
        rows = np.vstack([a, b, fa, fb, da, db, low])[:, unresolved]
        self.open = np.hstack([self.open, rows])
        if self.open.shape[1] > _OPEN:
            order = np.argsort(self.open[6])
            self.bound = min(self.bound, float(self.open[6, order[_OPEN]]))
            self.open = self.open[:, order[:_OPEN]]

    def _split(self) -> None:
        count = self.open.shape[1]
        if count > _CHUNK:
            chosen = np.zeros(count, dtype=bool)
            chosen[np.argpartition(self.open[6], _CHUNK)[:_CHUNK]] = True
        else:
            chosen = np.ones(count, dtype=bool)
        a, b, fa, fb, da, db, _ = self.open[:, chosen]
        self.open = self.open[:, ~chosen]
        h = b - a
        inner = a[:, None] + h[:, None] * (np.arange(1, _SPLIT) / _SPLIT)
        fi, di = self.f.evaluate(inner.ravel())
        self.budget -= inner.size
        points = np.hstack([a[:, None], inner, b[:, None]])
        values = np.hstack([fa[:, None], fi.reshape(inner.shape), fb[:, None]])
        rates = np.hstack([da[:, None], di.reshape(inner.shape), db[:, None]])
        self._add(points[:, :-1].ravel(), points[:, 1:].ravel(), values[:, :-1].ravel(),
                  values[:, 1:].ravel(), rates[:, :-1].ravel(), rates[:, 1:].ravel())


def _estimate(evaluate: Evaluate, t0: float, t1: float,
              count: int = 2 ** 16) -> tuple[Curvature, float]:
    """Return (a constant |f''| bound, the scale of |f|) from a grid of count intervals.

    The bound is twice the largest second difference on the grid: an estimate, for profiles
    without closed-form derivative bounds.
    """
    largest, scale = 0.0, 0.0
    step = (t1 - t0) / count
    for first in range(0, count, _CHUNK):
        k = np.arange(first, min(count, first + _CHUNK) + 1, dtype=float)
        values, slopes = evaluate(t0 + (t1 - t0) * (k / count))
        scale = max(scale, float(np.max(np.abs(values))))
        if step > 0.0:
            largest = max(largest, float(np.max(np.abs(np.diff(slopes)))) / step)
    m = 2.0 * largest

    def curvature(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.full(np.shape(a), m)

    return curvature, scale


def _envelope_from(v: Range, omega: Range) -> Envelope:
    """Return the envelope of two twist ranges; ProfileError if v_r is not positive."""
    if not all(math.isfinite(x) for x in (v.lower, v.upper, omega.lower, omega.upper)):
        raise ProfileError('the reference twist is not finite on [0, duration]')
    if v.lower <= 0.0:
        if v.f_min <= 0.0:
            raise ProfileError(f'v_r must be > 0 (Assumption 1) but v_r({v.t_min:.3f} s) = '
                               f'{v.f_min:.6g} m/s')
        raise ProfileError(f'v_r must be > 0 (Assumption 1) but v_r falls to {v.f_min:.6g} m/s '
                           f'at {v.t_min:.3f} s (bound {v.lower:.3g})')
    return Envelope(v.lower, v.upper, max(omega.upper, -omega.lower, 0.0))


# ---------------------------------------------------------------------------------------
# Constant twist: lines and circles, exact.

@dataclass(frozen=True)
class ConstantTwist(Profile):
    """v_r, omega_r constant: a line (omega_r = 0) or a circle, from (x0, y0, theta0)."""

    v: float
    omega: float
    x0: float = 0.0
    y0: float = 0.0
    theta0: float = 0.0

    def __post_init__(self) -> None:
        _require_finite(self, ('v', 'omega', 'x0', 'y0', 'theta0'))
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


# ---------------------------------------------------------------------------------------
# Sums of terms: constant + sinusoids + rationals, for v_r and omega_r each.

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
        _require_finite(self, ('x0', 'y0', 'theta0'))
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
            pad = _EPS * max(1.0, series.scale())
            found = Range(low - pad, high + pad, 0.0, math.inf)
            if not exact or (series is self.v_r and found.lower <= 0.0):
                f = _Function(series.values_and_rates, series.curvature, series.scale(),
                              series.term_bounds)
                period = series.period()
                searched = envelope_range(f, 0.0, duration if period is None
                                          else min(duration, period))
                found = Range(max(found.lower, searched.lower), min(found.upper, searched.upper),
                              searched.t_min, searched.f_min)
            ranges.append(found)
        return _envelope_from(*ranges)


# ---------------------------------------------------------------------------------------
# Figure-eight, closed form.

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
        _require_finite(self, ('a', 'b', 'period', 'cx', 'cy'))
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
        return _planar_twist(x1, y1, x2, y2, x3, y3)

    def envelope_horizon(self, duration: float) -> float:
        """Return at most one period: the twist is periodic."""
        return min(duration, self.period)


# ---------------------------------------------------------------------------------------
# A time-stamped trajectory file, interpolated by a quintic spline of (x, y).

REST_SPEED = 1e-3  # m/s: TrajectoryFile(allow_rest=True) checks no heading slower than this


class TrajectoryFile(Profile):
    """A trajectory given as samples (t, x, y, theta[, v, omega]), e.g. from a CSV file.

    x(t) and y(t) are interpolated by quintic (C^4) splines; the pose, v_r = |p'|,
    theta_r = atan2(y', x'), omega_r and their derivatives all follow from the same
    splines, so the reference is an exact unicycle trajectory consistent with (16).
    The file's theta (and v, omega when given) are checked against the interpolation.
    """

    def __init__(
        self,
        t: Sequence[float],
        x: Sequence[float],
        y: Sequence[float],
        theta: Sequence[float],
        *,
        v: Sequence[float] | None = None,
        omega: Sequence[float] | None = None,
        source: str = 'trajectory',
        heading_tolerance: float = 0.2,
        check_until: float | None = None,
        allow_rest: bool = False,
        end_derivatives: tuple[tuple[float, ...], tuple[float, ...]] | None = None,
    ) -> None:
        """Interpolate the samples; check them over [0, check_until] (default: all of them).

        check_until is the time the trajectory is used for (a scenario's duration, from
        the first stamp): a recording that ends at rest after it is accepted.
        allow_rest: the speed may reach zero (a planner's trajectory from rest to rest,
        which core.retime then plays at v_r >= v_min); the heading and twist checks skip the
        samples at rest (slower than REST_SPEED), where the direction of motion is not
        defined. end_derivatives: ((x', y', x'', y'') at the first sample, the same at the
        last), imposed on the splines instead of the not-a-knot ends (a planner's rest).
        """
        from scipy.interpolate import make_interp_spline

        self.source = source
        arrays = {'t': t, 'x': x, 'y': y, 'theta': theta}
        if v is not None:
            arrays['v'] = v
        if omega is not None:
            arrays['omega'] = omega
        data = {key: np.asarray(value, dtype=float) for key, value in arrays.items()}
        n = len(data['t'])
        for key, values in data.items():
            if values.ndim != 1 or len(values) != n:
                raise ProfileError(f'{source}: column {key} has {len(values)} rows, t has {n}')
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                raise ProfileError(f'{source}: column {key} is not finite at row {bad[0] + 1}')
        if n < 6:
            raise ProfileError(f'{source}: needs at least 6 samples for a quintic spline, has {n}')
        steps = np.diff(data['t'])
        bad = np.flatnonzero(steps <= 0.0)
        if bad.size:
            i = int(bad[0])
            kind = 'duplicate' if steps[i] == 0.0 else 'unsorted'
            raise ProfileError(
                f'{source}: {kind} times at rows {i + 1} and {i + 2} '
                f'(t = {data["t"][i]:g}, {data["t"][i + 1]:g}); times must strictly increase')
        self.t0 = float(data['t'][0])
        self.t_end = float(data['t'][-1]) - self.t0
        tt = data['t'] - self.t0
        bc_x: Any = None
        bc_y: Any = None
        if end_derivatives is not None:
            (x1, y1, x2, y2), (x1e, y1e, x2e, y2e) = end_derivatives
            bc_x = ([(1, x1), (2, x2)], [(1, x1e), (2, x2e)])
            bc_y = ([(1, y1), (2, y2)], [(1, y1e), (2, y2e)])
        self._px = make_interp_spline(tt, data['x'], k=5, bc_type=bc_x)
        self._py = make_interp_spline(tt, data['y'], k=5, bc_type=bc_y)
        self._x0 = float(data['x'][0])
        self.allow_rest = allow_rest
        until = self.t_end if check_until is None else min(float(check_until), self.t_end)
        self._check(tt, data, heading_tolerance, until)

    def _check(self, tt: np.ndarray, data: dict[str, np.ndarray], tolerance: float,
               until: float) -> None:
        used = int(np.searchsorted(tt, until, side='right'))  # the rows up to `until`
        # 20 points per interval (at most 2e6: a file of 1e6 rows), for the speed and for
        # the direction of motion between rows.
        dense = np.linspace(0.0, until, min(2_000_000, max(1000, 20 * used)))
        v = np.hypot(self._px(dense, 1), self._py(dense, 1))
        if v.min() <= 1e-6 and not self.allow_rest:
            i = int(np.argmin(v))
            raise ProfileError(
                f'{self.source}: the interpolated speed reaches {v[i]:.3g} m/s at '
                f't = {dense[i] + self.t0:.3f} s; v_r must be > 0 (Assumption 1)')
        self._check_forwards(tt, data, dense)
        tt, data = tt[:used], {key: values[:used] for key, values in data.items()}
        if self.allow_rest:  # the checks below need a direction of motion
            moving = np.hypot(self._px(tt, 1), self._py(tt, 1)) > REST_SPEED
            tt, data = tt[moving], {key: values[moving] for key, values in data.items()}
            if not tt.size:
                return
        heading = np.arctan2(self._py(tt, 1), self._px(tt, 1))
        gap = np.abs((data['theta'] - heading + np.pi) % (2 * np.pi) - np.pi)
        i = int(np.argmax(gap))
        if gap[i] > tolerance:
            raise ProfileError(
                f'{self.source}: theta at t = {data["t"][i]:g} differs from the path direction '
                f'by {gap[i]:.3f} rad; a unicycle moves along its heading')
        speed, turn = self.twist(tt)
        for column, model, unit, verb in (('v', speed, 'm/s', 'moves'),
                                          ('omega', turn, 'rad/s', 'turns')):
            if column not in data:
                continue
            err = np.abs(data[column] - model)
            i = int(np.argmax(err))
            if err[i] > 0.05 * max(1.0, abs(float(model[i]))):
                raise ProfileError(
                    f'{self.source}: {column} at t = {data["t"][i]:g} is '
                    f'{data[column][i]:g} {unit} but the path {verb} at {model[i]:.4g} {unit}')

    def _check_forwards(self, tt: np.ndarray, data: dict[str, np.ndarray],
                        dense: np.ndarray) -> None:
        """Refuse an interpolation that runs backwards between two rows.

        Uneven samples (a slow stretch, a stop) make the quintic spline overshoot: between
        two rows it can turn back, where its heading flips by pi while the reference's
        omega_r stays small, and the law answers with a huge turn rate. The direction of
        motion must stay within 90 degrees of the chord from one row to the next.
        """
        i = np.clip(np.searchsorted(tt, dense, side='right') - 1, 0, len(tt) - 2)
        chord_x = data['x'][i + 1] - data['x'][i]
        chord_y = data['y'][i + 1] - data['y'][i]
        vx, vy = self._px(dense, 1), self._py(dense, 1)
        forwards = vx * chord_x + vy * chord_y
        backwards = forwards <= 0.0
        if self.allow_rest:  # at rest there is no direction; moving, it must be forwards
            backwards &= np.hypot(vx, vy) > REST_SPEED
        bad = np.flatnonzero(backwards)
        if not bad.size:
            return
        j, k = int(bad[0]), int(i[bad[0]])
        rows = (f'between the rows at t = {data["t"][k]:g} and {data["t"][k + 1]:g} s')
        if chord_x[j] == 0.0 and chord_y[j] == 0.0:
            raise ProfileError(
                f'{self.source}: the trajectory stops {rows} (the same position twice); '
                'v_r must be > 0 (Assumption 1): split the trajectory at the stop')
        raise ProfileError(
            f'{self.source}: the interpolated path runs backwards {rows} (at '
            f't = {dense[j] + self.t0:.3f} s): the samples are too uneven for the spline '
            '(a slow stretch or a stop between fast ones); resample them evenly in time, or '
            'split the trajectory at a stop')

    @classmethod
    def from_csv(cls, path: str, *, check_until: float | None = None) -> TrajectoryFile:
        """Read a CSV file with a header naming t, x, y, theta and optionally v, omega."""
        columns = read_csv_columns(path, ProfileError, what='trajectory file')
        header = list(columns)
        missing = [name for name in ('t', 'x', 'y', 'theta') if name not in header]
        if missing:
            raise ProfileError(
                f'{path}: the header must name t, x, y, theta (v, omega optional); '
                f'missing {", ".join(missing)}')
        unknown = [name for name in header if name not in ('t', 'x', 'y', 'theta', 'v', 'omega')]
        if unknown:
            raise ProfileError(f'{path}: unknown column(s) {", ".join(unknown)}')
        return cls(
            columns['t'], columns['x'], columns['y'], columns['theta'],
            v=columns.get('v'), omega=columns.get('omega'), source=path,
            check_until=check_until)

    def _check_time(self, t: float) -> None:
        if not 0.0 <= t <= self.t_end + 1e-9:
            raise ProfileError(
                f'{self.source}: t = {t:g} s is outside the trajectory (0 to {self.t_end:g} s '
                'after its first stamp)')

    def sample(self, t: float) -> ReferenceSample:
        self._check_time(t)
        x, x1, x2, x3 = (float(self._px(t, k)) for k in range(4))
        y, y1, y2, y3 = (float(self._py(t, k)) for k in range(4))
        v2 = x1 * x1 + y1 * y1
        v = math.sqrt(v2)
        cross = x1 * y2 - y1 * x2
        dot = x1 * x2 + y1 * y2
        omega = cross / v2
        domega = (x1 * y3 - y1 * x3) / v2 - cross * 2.0 * dot / (v2 * v2)
        return ReferenceSample(t, x, y, math.atan2(y1, x1), v, omega, dot / v, domega)

    def twist(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x1, y1 = self._px(t, 1), self._py(t, 1)
        x2, y2 = self._px(t, 2), self._py(t, 2)
        v2 = x1 * x1 + y1 * y1
        return np.sqrt(v2), (x1 * y2 - y1 * x2) / v2

    def poses(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (x, y, theta) at the times t, vectorised (t inside the trajectory)."""
        return (np.asarray(self._px(t), dtype=float), np.asarray(self._py(t), dtype=float),
                np.arctan2(self._py(t, 1), self._px(t, 1)))

    def twist_and_rates(
        self, t: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return _planar_twist(*(spline(t, k) for k in (1, 2, 3)
                               for spline in (self._px, self._py)))

    def envelope_horizon(self, duration: float) -> float:
        return min(duration, self.t_end)


def _rates(speed: float, theta: float, omega: float,
           dv: float) -> tuple[float, float, float, float]:
    """Return g = v (cos, sin) theta and g' = v' (cos, sin) theta + v omega (-sin, cos) theta."""
    c, s = math.cos(theta), math.sin(theta)
    turn = speed * omega
    return speed * c, speed * s, dv * c - turn * s, dv * s + turn * c


def _planar_twist(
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


def _require_finite(obj: object, names: Sequence[str]) -> None:
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise ProfileError(
                f'{type(obj).__name__}.{name} must be a finite number, got {value!r}')

