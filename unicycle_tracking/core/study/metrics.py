"""Tracking metrics of a run: settling times, error integrals, peaks and bound checks."""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math

import numpy as np

__all__ = ['BoundViolation', 'TrackingMetrics', 'decay_rate', 'settling_time', 'tracking_metrics']


def settling_time(t: np.ndarray, signal: np.ndarray, threshold: float) -> float | None:
    """Return the first time after which |signal| stays below threshold, None if never.

    That is t[k] for the smallest k with |signal[j]| < threshold for every j >= k.
    """
    above = np.flatnonzero(~(np.abs(signal) < threshold))
    if above.size == 0:
        return float(t[0])
    last = int(above[-1])
    return float(t[last + 1]) if last + 1 < len(t) else None


def decay_rate(t: np.ndarray, signal: np.ndarray, start: float, end: float | None = None) -> float:
    """Least-squares exponential rate r of |signal| ~ C exp(-r t) on [start, end]."""
    mask = (t >= start) if end is None else (t >= start) & (t <= end)
    values = np.abs(signal[mask])
    if values.size < 2 or np.any(values <= 0.0):
        raise ValueError('decay_rate needs at least two positive samples in the window')
    slope = np.polyfit(t[mask], np.log(values), 1)[0]
    return float(-slope)


@dataclass(frozen=True)
class BoundViolation:
    """The first sample where a run-time condition failed."""

    condition: str
    t: float
    value: float


@dataclass(frozen=True)
class TrackingMetrics:
    """Summary numbers of a run; times in s, distances in m, angles in rad."""

    samples: int
    duration: float
    settle_5cm: float | None
    settle_1cm: float | None
    settle_etheta: float | None
    max_e: float
    iae: float
    ise: float
    max_mu: float
    min_D: float
    peak_v: float
    peak_omega: float
    effort: float
    s: float | None
    within_s: bool | None
    d_positive: bool
    first_violation: BoundViolation | None

    def as_dict(self) -> dict[str, object]:
        """Return the metrics as plain data (for JSON)."""
        return asdict(self)


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    if len(t) < 2:
        return 0.0
    return float(np.sum((y[1:] + y[:-1]) * np.diff(t)) / 2.0)


def tracking_metrics(
    t: np.ndarray,
    e_x: np.ndarray,
    e_y: np.ndarray,
    e_theta: np.ndarray,
    mu: np.ndarray,
    D: np.ndarray,
    v: np.ndarray,
    omega: np.ndarray,
    *,
    s: float | None = None,
) -> TrackingMetrics:
    """Compute the metrics of a run.

    Control effort is the integral of v^2 + omega^2 (m^2/s + rad^2/s).
    The first violation is the earliest sample with D <= 0 or (given s) ||e|| >= s.
    """
    e = np.hypot(e_x, e_y)
    violation = None
    candidates = []
    bad_d = np.flatnonzero(~(D > 0.0))
    if bad_d.size:
        k = int(bad_d[0])
        candidates.append(BoundViolation('D > 0', float(t[k]), float(D[k])))
    within = None
    if s is not None and math.isfinite(s):
        bad_s = np.flatnonzero(~(e < s))
        within = bad_s.size == 0
        if bad_s.size:
            k = int(bad_s[0])
            candidates.append(BoundViolation('||e|| < s', float(t[k]), float(e[k])))
    if candidates:
        violation = min(candidates, key=lambda c: c.t)
    return TrackingMetrics(
        samples=len(t),
        duration=float(t[-1] - t[0]) if len(t) else 0.0,
        settle_5cm=settling_time(t, e, 0.05),
        settle_1cm=settling_time(t, e, 0.01),
        settle_etheta=settling_time(t, e_theta, 0.01),
        max_e=float(e.max()),
        iae=_trapezoid(e, t),
        ise=_trapezoid(e * e, t),
        max_mu=float(np.abs(mu).max()),
        min_D=float(D.min()),
        peak_v=float(np.abs(v).max()),
        peak_omega=float(np.abs(omega).max()),
        effort=_trapezoid(v * v + omega * omega, t),
        s=s,
        within_s=within,
        d_positive=bad_d.size == 0,
        first_violation=violation,
    )
