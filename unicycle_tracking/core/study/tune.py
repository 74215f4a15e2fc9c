"""Choosing gains: a grid of (k_e, k_mu) simulated from a set of starts, reduced per pair.

Every gain pair runs the batch sampled-data loop (core/sim/batch.py) under the scenario's
command limits from the same starts (common random numbers: pairs differ by their gains
only). Pairs are grouped into chunks of about CHUNK_ROBOTS robots (pairs x starts) that one
batch call simulates with per-start gains; run_chunk(spec, i) is a pure function of the
picklable TuneSpec and the index, and returns the per-pair reductions only (a few numbers
per pair, never a time series), so memory does not grow with the grid.

Per pair (PairMetrics): the 5 cm and 1 cm settling times (median and worst over the starts,
inf when a start never settles), the scenario's own start's settling times, max ||e||, the
effort int (v^2 + omega^2) dt (median), peak v and |omega|, the share of time saturated
(mean) and the share of starts converged (||e|| < 1 cm at the end). A start whose run is
not finite or leaves DIVERGED_E is diverged: the pair is then marked, and its figures are
over the starts that did not diverge.

Around the simulation, per pair (certify): the paper's bounds under both readings of q1
(core/law/bounds.py: s, the (54)/(55) bounds, whether the scenario's start satisfies (54) and
(55)) and the sampled loop's products k_e dt and k_mu dt (core/law/sampling.py). A pair past the
stability limit is not simulated.

pareto_front and recommend work on the finished rows: the fronts of the 5 cm settling time
(median) against the effort, the peak |omega| and the certified radius, and one pair picked
by the rule recommend states.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Sequence

import numpy as np
import numpy.typing as npt

from ..errors import ConfigError
from ..law.bounds import DEFAULT_Q1_FACTOR, Q1_PRINTED, Q1_PROOF, compute_bounds
from ..law.cascade import Gains
from ..law.registry import LawGains, matched_gains
from ..law.sampling import sampled_stability
from ..limits import CommandLimits
from ..reference.envelope import Envelope
from ..sim.batch import BatchReference, simulate_batch
from .roa import start_mu

__all__ = [
    'CHUNK_ROBOTS',
    'DIVERGED_E',
    'GainAxis',
    'PairMetrics',
    'TuneChunk',
    'TuneSpec',
    'certify',
    'pair_values',
    'pareto_front',
    'parse_axis',
    'random_starts',
    'recommend',
    'run_chunk',
]

CHUNK_ROBOTS = 8192  # robots (pairs x starts) per chunk: the batch loop's efficient width
DIVERGED_E = 1e3  # m: a run whose ||e|| exceeds this (or is not finite) diverged
CONVERGED = 0.01  # m at the end
SETTLE_COARSE, SETTLE_FINE = 0.05, 0.01
READINGS = {'printed': Q1_PRINTED, 'proof': Q1_PROOF}
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class GainAxis:
    """N gains from lo to hi (both included), spaced geometrically or linearly."""

    name: str
    lo: float
    hi: float
    count: int
    log: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 1:
            raise ConfigError(f'--{self.name}: the grid is empty (N = {self.count}); give '
                              'LO:HI:N with N >= 1')
        if not (math.isfinite(self.lo) and math.isfinite(self.hi)):
            raise ConfigError(f'--{self.name}: the range must be finite, got {self.lo}:'
                              f'{self.hi}')
        if self.lo <= 0.0:
            raise ConfigError(f'--{self.name}: gains must be > 0, got {self.lo:g}')
        if self.hi < self.lo or (self.hi == self.lo and self.count > 1):
            raise ConfigError(f'--{self.name} {self.lo:g}:{self.hi:g}:{self.count}: the range '
                              'is reversed or empty; give LO < HI (or one gain)')

    def values(self) -> list[float]:
        """Return the gains of the axis."""
        if self.count == 1:
            return [self.lo]
        space = np.geomspace if self.log else np.linspace
        values = space(self.lo, self.hi, self.count)
        values[0], values[-1] = self.lo, self.hi  # exact ends (geomspace rounds them)
        return [float(v) for v in values]


def parse_axis(text: str, name: str, *, log: bool = True) -> GainAxis:
    """Parse 'LO:HI:N' (or a single gain 'K') into a GainAxis of --name."""
    parts = text.split(':')
    try:
        if len(parts) == 1:
            lo = hi = float(parts[0])
            count = 1
        elif len(parts) == 3:
            lo, hi, count = float(parts[0]), float(parts[1]), int(parts[2])
        else:
            raise ValueError(text)
    except ValueError:
        raise ConfigError(f'--{name} {text!r}: give LO:HI:N (e.g. 0.2:2:8) or one gain') \
            from None
    return GainAxis(name, lo, hi, count, log)


def pair_values(law: str, k_e: float, k_mu: float, envelope: Envelope) -> tuple[float, ...]:
    """Return the gains of `law` for the pair: the cascade's, or a baseline's matched ones."""
    cascade = Gains(k_e, k_mu)
    if law == 'cascade':
        return tuple(cascade.values())
    return tuple(matched_gains(cascade, envelope)[law].values())


def random_starts(start: Sequence[float], box: Sequence[float], count: int, seed: int
                  ) -> FloatArray:
    """Return the poses: the scenario's `start` first, then `count` uniform in start +- box."""
    if count < 0:
        raise ConfigError(f'--starts must be >= 0, got {count}')
    if len(box) != 3 or not all(math.isfinite(b) and b >= 0.0 for b in box):
        raise ConfigError(f'--start-box needs three finite half-widths >= 0, got {list(box)}')
    rng = np.random.default_rng(seed)
    offsets = rng.uniform(-1.0, 1.0, (count, 3)) * np.asarray(box, dtype=np.float64)
    poses: FloatArray = np.vstack([np.asarray(start, dtype=np.float64)[np.newaxis, :],
                                   np.asarray(start, dtype=np.float64) + offsets])
    return poses


@dataclass(frozen=True)
class TuneSpec:
    """Everything a chunk needs (picklable): the reference, the law, the pairs, the starts.

    gains: the law's gains type and template (its values are replaced per pair); values:
    per simulated pair, the law's gain values (pair_values); starts: poses (S, 3), the
    scenario's first.
    """

    reference: BatchReference
    gains: LawGains
    values: tuple[tuple[float, ...], ...]
    starts: FloatArray
    limits: CommandLimits
    pairs_per_chunk: int

    @classmethod
    def build(cls, reference: BatchReference, gains: LawGains,
              values: Sequence[tuple[float, ...]], starts: FloatArray,
              limits: CommandLimits) -> TuneSpec:
        """Group the pairs so that a chunk simulates about CHUNK_ROBOTS robots."""
        per_chunk = max(1, CHUNK_ROBOTS // max(1, len(starts)))
        return cls(reference, gains, tuple(values), starts, limits, per_chunk)

    @property
    def chunks(self) -> int:
        """Return the number of chunks."""
        return -(-len(self.values) // self.pairs_per_chunk)


@dataclass(frozen=True)
class PairMetrics:
    """The simulated figures of one pair (s, m, m^2/s + rad^2/s, m/s, rad/s, shares)."""

    ts_5cm_median: float
    ts_5cm_worst: float
    ts_1cm_median: float
    ts_1cm_worst: float
    start_ts_5cm: float
    start_ts_1cm: float
    max_e: float
    effort: float
    peak_v: float
    peak_omega: float
    saturated: float
    converged: float
    diverged_starts: int


@dataclass(frozen=True)
class TuneChunk:
    """The reductions of one chunk: its first pair's index and one PairMetrics per pair."""

    index: int
    first: int
    metrics: tuple[PairMetrics, ...]


def _reduce(rows: dict[str, FloatArray]) -> PairMetrics:
    """Reduce one pair's per-start outcomes into its figures."""
    final = np.hypot(rows['e_x'], rows['e_y'])
    max_e = rows['max_e']
    ok = np.isfinite(final) & np.isfinite(max_e) & (max_e <= DIVERGED_E)
    for name in ('effort', 'peak_v', 'peak_omega', 'saturated'):
        ok &= np.isfinite(rows[name])

    def settle(name: str) -> FloatArray:
        times = np.where(np.isnan(rows[name]), math.inf, rows[name])
        result: FloatArray = np.where(ok, times, math.inf)
        return result

    def over_ok(values: FloatArray, reduce: Any) -> float:
        return float(reduce(values[ok])) if ok.any() else math.nan

    coarse, fine = settle('settle_time'), settle('settle_time_fine')
    return PairMetrics(
        ts_5cm_median=float(np.median(coarse)), ts_5cm_worst=float(coarse.max()),
        ts_1cm_median=float(np.median(fine)), ts_1cm_worst=float(fine.max()),
        start_ts_5cm=float(coarse[0]), start_ts_1cm=float(fine[0]),
        max_e=over_ok(max_e, np.max), effort=over_ok(rows['effort'], np.median),
        peak_v=over_ok(rows['peak_v'], np.max), peak_omega=over_ok(rows['peak_omega'], np.max),
        saturated=over_ok(rows['saturated'], np.mean),
        converged=float(np.mean(ok & (final < CONVERGED))),
        diverged_starts=int((~ok).sum()))


def run_chunk(spec: TuneSpec, index: int) -> TuneChunk:
    """Simulate the pairs of chunk `index` from every start: a pure function of (spec, index)."""
    if not 0 <= index < spec.chunks:
        raise ConfigError(f'chunk index {index} is outside 0..{spec.chunks - 1}')
    first = index * spec.pairs_per_chunk
    values = spec.values[first:first + spec.pairs_per_chunk]
    count = len(spec.starts)
    result = simulate_batch(
        spec.reference, spec.gains, np.tile(spec.starts, (len(values), 1)),
        gain_values=np.repeat(np.asarray(values, dtype=np.float64), count, axis=0),
        limits=spec.limits, full_metrics=True, settle_threshold=SETTLE_COARSE,
        fine_threshold=SETTLE_FINE, chunk=CHUNK_ROBOTS)
    names = ('e_x', 'e_y', 'max_e', 'settle_time', 'settle_time_fine', 'effort', 'peak_v',
             'peak_omega', 'saturated')
    arrays = {name: np.asarray(getattr(result, name), dtype=np.float64) for name in names}
    metrics = tuple(_reduce({name: a[j * count:(j + 1) * count] for name, a in arrays.items()})
                    for j in range(len(values)))
    return TuneChunk(index, first, metrics)


def certify(k_e: float, k_mu: float, envelope: Envelope, dt: float,
            start_error: tuple[float, float, float], v_r0: float, omega_r0: float
            ) -> dict[str, Any]:
    """Return the pair's bounds under both readings, its start check and k dt products."""
    cascade = Gains(k_e, k_mu)
    e_x, e_y, e_theta = start_error
    mu0 = float(start_mu(np.array([[e_x, e_y, e_theta]]), cascade, v_r0, omega_r0)[0])
    norm = math.hypot(e_x, e_y)
    readings: dict[str, Any] = {}
    for name, factor in READINGS.items():
        try:
            report = compute_bounds(cascade, envelope, q1_factor=factor)
        except ConfigError:  # delta overflows: no region to speak of
            readings[name] = {'q1_factor': factor, 's': None, 'e0': 0.0, 'mu0': 0.0,
                              'e_theta0': 0.0, 'start_certified': False}
            continue
        readings[name] = {
            'q1_factor': factor, 's': report.s, 'e0': report.e0_bound, 'mu0': report.mu0_bound,
            'e_theta0': report.e_theta0_bound,
            'start_certified': bool(norm < report.e0_bound and abs(mu0) < report.mu0_bound)}
    stability = sampled_stability(k_e, k_mu, dt)
    return {'readings': readings, 'start_mu0': mu0,
            'sampled': {'k_e_dt': stability.k_e_dt, 'k_mu_dt': stability.k_mu_dt,
                        'stable': stability.stable, 'rings': stability.caution}}


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Return the indices of the points no other point dominates (both coordinates minimised).

    A point dominates another when it is no worse in both and better in one. Points with a
    non-finite coordinate are left out. Sorted by the first coordinate.
    """
    finite = [i for i, (a, b) in enumerate(points) if math.isfinite(a) and math.isfinite(b)]
    order = sorted(finite, key=lambda i: (points[i][0], points[i][1]))
    front: list[int] = []
    best = math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def _key(row: dict[str, Any]) -> tuple[float, float]:
    metrics = row['metrics']
    return metrics['ts_5cm_worst'], metrics['effort']


def recommend(rows: Sequence[dict[str, Any]]) -> tuple[int | None, str]:
    """Return (index of the recommended row, the rule that picked it).

    The rule: among the pairs that were simulated, did not diverge, keep k dt <= 1 (no
    ringing), converged from every start and certify the scenario's start under the default
    reading of q1, the smallest worst-case 5 cm settling time, then the smallest effort.
    Each condition is dropped, last first, when no pair meets it, and the rule says so.
    """
    reading = 'printed' if DEFAULT_Q1_FACTOR == Q1_PRINTED else 'proof'
    conditions: list[tuple[str, Callable[[dict[str, Any]], bool]]] = [
        ('simulated and not diverged', lambda r: r['status'] == 'ok'),
        ('k·dt <= 1', lambda r: not r['sampled']['rings']),
        ('converged from every start', lambda r: r['metrics']['converged'] == 1.0),
        (f"the scenario's start certified (q1 {reading})",
         lambda r: r['readings'][reading]['start_certified']),
    ]
    for kept in range(len(conditions), 0, -1):
        active = conditions[:kept]
        chosen = [i for i, row in enumerate(rows) if all(test(row) for _, test in active)]
        if chosen:
            best = min(chosen, key=lambda i: _key(rows[i]))
            rule = ('among the pairs ' + ', '.join(name for name, _ in active)
                    + ': the smallest worst-case settling time to 5 cm, then the smallest '
                    'effort')
            dropped = [name for name, _ in conditions[kept:]]
            if dropped:
                rule += f" (no pair met: {'; '.join(dropped)})"
            return best, rule
    return None, 'no pair was simulated without diverging: nothing to recommend'
