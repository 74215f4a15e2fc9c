"""A reference's envelope (Assumption 1), certified: bounds of its twist over [0, duration].

The bounds come from a branch and bound over the interval (envelope_range), whose memory and
time do not grow with the duration.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import sys
from typing import Callable

import numpy as np

from ..errors import ProfileError

__all__ = [
    'ENVELOPE_INTERVALS',
    'EPS',
    'Envelope',
    'Range',
    'SmoothFunction',
    'envelope_from',
    'envelope_range',
    'estimate_curvature',
]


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


# ---------------------------------------------------------------------------------------
# Certified ranges of a smooth function of time, in memory that does not grow with the span.

ENVELOPE_INTERVALS = 2 ** 18  # at most this many first-level intervals over the span
_CHUNK = 4096  # intervals split at once (times _SPLIT: the working set of one step)
_SPLIT = 8  # an unresolved interval is split into this many
_OPEN = 2 ** 16  # unresolved intervals kept; beyond that the highest are settled as they are
_BUDGET = 2 ** 20  # evaluations per bound, after which the open intervals are settled
_FIRST_MARGIN = 0.01  # first-level intervals have an interpolation margin of about 1 %
EPS = 8.0 * sys.float_info.epsilon  # rounding allowance, relative to the function's scale

Evaluate = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
Curvature = Callable[[np.ndarray, np.ndarray], np.ndarray]
Bounds = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class SmoothFunction:
    """A smooth f of time, vectorised over arrays of times or of intervals [a, b].

    evaluate(t) gives (f, f'); curvature(a, b) >= |f''| on each [a, b]; bounds(a, b), when
    given, are other bounds (low, high) of f on each [a, b], such as each term's own range.
    """

    evaluate: Evaluate
    curvature: Curvature
    scale: float = 1.0  # a bound of |f|, for the tolerances
    bounds: Bounds | None = None

    def negated(self) -> SmoothFunction:
        def evaluate(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            values, rates = self.evaluate(t)
            return -values, -rates

        bounds = self.bounds
        negated_bounds: Bounds | None = None
        if bounds is not None:
            def negated_bounds(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                low, high = bounds(a, b)
                return -high, -low

        return SmoothFunction(evaluate, self.curvature, self.scale, negated_bounds)


@dataclass(frozen=True)
class Range:
    """lower <= f <= upper on the span; f(t_min) = f_min is the lowest value found."""

    lower: float
    upper: float
    t_min: float
    f_min: float


def envelope_range(f: SmoothFunction, t0: float, t1: float, *, tolerance: float = 1e-9) -> Range:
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
    pad = EPS * max(1.0, f.scale)
    return Range(low[0] - pad, -high[0] + pad, low[2], low[1])


class _Search:
    """Best-first branch and bound for a certified lower bound of f on [t0, t1]."""

    def __init__(self, f: SmoothFunction, t0: float, t1: float, tolerance: float) -> None:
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


def estimate_curvature(evaluate: Evaluate, t0: float, t1: float,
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


def envelope_from(v: Range, omega: Range) -> Envelope:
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

