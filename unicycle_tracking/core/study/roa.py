"""The region of attraction, measured: a sweep of initial errors on the batch simulator.

A sweep runs the sampled-data loop (core/sim/batch.py) from many initial errors
e0 = (e_x0, e_y0, e_theta0) in the paper's convention (17), taken against the reference at
t = 0. For each start it records:

- converged: ||e|| < threshold (1 cm) at the last sample;
- within_s and d_positive: ||e(t_k)|| < s (51) and D(t_k) > 0 at every sample (the run-time
  conditions behind the guarantee; D is the cascade law's, so d_positive is False for the
  baselines, whose D is not defined);
- which start conditions hold, (54), (55) and the e_theta(t0) bound, under both readings of
  q1 (READINGS: q1 = 2 v_r,max as the proof derives it, q1 = v_r,max as the paper's printed
  mu bounds need), as bits of `flags` (flag_bit).

The analytic region of a reading is the set where (54) and (55) hold: ||e0|| < e0_bound and
|mu0| < mu0_bound with mu0 = wrap(e_theta0 - alpha0) / 2. For each e0 in the disc the second
condition is an arc of e_theta0 of length 4 mu0_bound centred on alpha0, so the region's
volume is exactly pi e0_bound^2 4 mu0_bound (analytic_volume).

Starts come in two families, each split into chunks that are computed independently:
- the grid: cell centres of a box in (e_x0, e_y0, e_theta0) (RoaGrid), for the empirical
  region, its volume and its slices;
- `inside` random starts drawn uniformly from the union of the analytic regions of both
  readings, to test the guarantee densely. Chunk i draws from numpy's
  default_rng((seed, i)): any chunk can be recomputed alone, anywhere, in any order.

run_chunk(spec, i) is a pure function of a picklable RoaSpec and an index, so a sweep that
outgrows one machine maps it over the chunk indices with any engine (see docs/roa.md):
run_sweep(spec, mapper) takes the mapper, e.g. a ProcessPoolExecutor's map.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
import math
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np
import numpy.typing as npt

from ..errors import ConfigError
from ..law.bounds import BoundReport, compute_bounds
from ..law.cascade import Gains, pose_from_error
from ..law.registry import LawGains
from ..reference.envelope import Envelope
from ..sim.batch import BatchReference, simulate_batch

__all__ = [
    'CONDITIONS',
    'DEFAULT_SHAPE',
    'READINGS',
    'RoaChunk',
    'RoaGrid',
    'RoaResult',
    'RoaSpec',
    'analytic_volume',
    'default_duration',
    'default_grid',
    'flag_bit',
    'ray_sweep',
    'run_chunk',
    'run_sweep',
    'start_flags',
    'start_mu',
]

# q1 = factor * v_r,max: 2 as the proof derives it, 1 as the paper's printed numbers need.
READINGS = (2.0, 1.0)
CONDITIONS = ('e0', 'mu0', 'e_theta0')  # (54), (55), the e_theta(t0) bound
# The default grid: 64 x 64 cells in (e_x0, e_y0), 32 in e_theta0 (131072 starts).
DEFAULT_SHAPE = (64, 64, 32)
DEFAULT_CHUNK = 16384
_TWO_PI = 2.0 * math.pi

BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]


def flag_bit(q1_factor: float, condition: str) -> int:
    """Return the bit of `flags` that says whether `condition` holds under that reading."""
    return 1 << (3 * READINGS.index(q1_factor) + CONDITIONS.index(condition))


def _wrap(angle: FloatArray) -> FloatArray:
    """Wrap to (-pi, pi] like kinematics.wrap_angle."""
    wrapped = np.fmod(angle + math.pi, _TWO_PI)
    wrapped = np.where(wrapped <= 0.0, wrapped + _TWO_PI, wrapped)
    result: FloatArray = wrapped - math.pi
    return result


def start_mu(e0: FloatArray, cascade: Gains, v_r0: float, omega_r0: float) -> FloatArray:
    """Return mu(t0) = wrap(e_theta0 - atan2(N0, D0)) / 2 for starts e0 of shape (N, 3)."""
    e_x, e_y, e_theta = e0[:, 0], e0[:, 1], e0[:, 2]
    d = v_r0 - cascade.k_e * e_x - omega_r0 * e_y
    n = omega_r0 * e_x - cascade.k_e * e_y
    result: FloatArray = 0.5 * _wrap(e_theta - np.arctan2(n, d))
    return result


def start_flags(e0: FloatArray, cascade: Gains, v_r0: float, omega_r0: float,
                bounds: Sequence[BoundReport]) -> npt.NDArray[np.uint8]:
    """Return, per start, the bits of the conditions (54), (55), e_theta(t0) that hold.

    bounds: one BoundReport per reading, in the order of READINGS. Strict inequalities,
    as bounds.check_start.
    """
    norm = np.hypot(e0[:, 0], e0[:, 1])
    mu = np.abs(start_mu(e0, cascade, v_r0, omega_r0))
    theta = np.abs(e0[:, 2])
    flags = np.zeros(len(e0), dtype=np.uint8)
    for factor, report in zip(READINGS, bounds):
        for name, value, bound in (('e0', norm, report.e0_bound),
                                   ('mu0', mu, report.mu0_bound),
                                   ('e_theta0', theta, report.e_theta0_bound)):
            flags[value < bound] |= np.uint8(flag_bit(factor, name))
    return flags


def analytic_volume(report: BoundReport) -> float:
    """Return the volume of {||e0|| < e0_bound, |mu0| < mu0_bound} in (e_x0, e_y0, e_theta0)."""
    return math.pi * report.e0_bound ** 2 * min(4.0 * report.mu0_bound, _TWO_PI)


@dataclass(frozen=True)
class RoaGrid:
    """A box in (e_x0, e_y0, e_theta0) cut into shape cells; starts are the cell centres."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    shape: tuple[int, int, int] = DEFAULT_SHAPE

    def __post_init__(self) -> None:
        if len(self.lo) != 3 or len(self.hi) != 3 or len(self.shape) != 3:
            raise ConfigError('a grid needs three bounds and three counts (e_x, e_y, e_theta)')
        for axis, low, high in zip(CONDITIONS, self.lo, self.hi):
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise ConfigError(f'grid: {axis} range needs finite lo < hi, got {low}, {high}')
        if not -math.pi <= self.lo[2] < self.hi[2] <= math.pi:
            raise ConfigError(f'grid: e_theta range must lie in [-pi, pi], got '
                              f'[{self.lo[2]}, {self.hi[2]}]')
        for count in self.shape:
            if isinstance(count, bool) or not isinstance(count, int) or count < 1:
                raise ConfigError(f'grid: counts must be integers >= 1, got {self.shape}')

    @property
    def size(self) -> int:
        """Return the number of starts (cells)."""
        return self.shape[0] * self.shape[1] * self.shape[2]

    @property
    def cell_volume(self) -> float:
        """Return the volume of one cell (m^2 rad)."""
        return math.prod((h - lo) / n for lo, h, n in zip(self.lo, self.hi, self.shape))

    @property
    def volume(self) -> float:
        """Return the volume of the box (m^2 rad)."""
        return math.prod(h - lo for lo, h in zip(self.lo, self.hi))

    def axis(self, i: int) -> FloatArray:
        """Return the cell centres along axis i (0: e_x0, 1: e_y0, 2: e_theta0)."""
        lo, hi, n = self.lo[i], self.hi[i], self.shape[i]
        centres: FloatArray = lo + (np.arange(n, dtype=np.float64) + 0.5) * ((hi - lo) / n)
        return centres

    def points(self, start: int, stop: int) -> FloatArray:
        """Return the starts with flat (C-order) indices start..stop-1, shape (N, 3)."""
        index = np.arange(start, min(stop, self.size))
        i, j, k = np.unravel_index(index, self.shape)
        return np.column_stack([self.axis(0)[i], self.axis(1)[j], self.axis(2)[k]])


def default_grid(bounds: Sequence[BoundReport], *, scale: float = 3.0,
                 shape: tuple[int, int, int] = DEFAULT_SHAPE) -> RoaGrid:
    """Return the box |e_x0|, |e_y0| <= scale * the larger e0 bound, e_theta0 in [-pi, pi]."""
    if not (math.isfinite(scale) and scale > 0.0):
        raise ConfigError(f'grid scale must be finite and > 0, got {scale}')
    half = scale * max(report.e0_bound for report in bounds)
    return RoaGrid((-half, -half, -math.pi), (half, half, math.pi), shape)


def default_duration(duration: float, grid: RoaGrid, k_e: float, threshold: float) -> float:
    """Return a horizon long enough for the box's far corner: at least `duration`.

    The cascade law's ||e|| decays at the rate k_e late in a run, so from the box's largest
    ||e0|| = R the run needs about ln(R / threshold) / k_e, and two time constants more for
    the transient: the horizon is the larger of that (rounded up to 5 s) and `duration`.
    """
    far = math.hypot(max(abs(grid.lo[0]), abs(grid.hi[0])), max(abs(grid.lo[1]),
                                                                  abs(grid.hi[1])))
    needed = (math.log(max(far, threshold) / threshold) + 2.0) / k_e
    return max(duration, 5.0 * math.ceil(needed / 5.0))


@dataclass(frozen=True)
class RoaSpec:
    """Everything a chunk needs (picklable): the reference, the law, the bounds, the starts.

    gains: the law that runs. cascade: the cascade gains whose analytic region is checked
    (the scenario's). bounds: one BoundReport per reading of READINGS. inside: how many random
    starts to draw inside the union of the analytic regions; seed: their seed.
    """

    reference: BatchReference
    gains: LawGains
    cascade: Gains
    bounds: tuple[BoundReport, ...]
    grid: RoaGrid
    inside: int = 0
    seed: int = 0
    chunk_size: int = DEFAULT_CHUNK
    dtype: str = 'float64'
    threshold: float = 0.01

    def __post_init__(self) -> None:
        if len(self.bounds) != len(READINGS):
            raise ConfigError(f'a sweep needs one BoundReport per reading {READINGS}')
        if tuple(report.q1_factor for report in self.bounds) != READINGS:
            raise ConfigError(f'bounds must be in the order of READINGS {READINGS}')
        if self.inside < 0 or self.chunk_size < 1:
            raise ConfigError('inside must be >= 0 and chunk_size >= 1')
        if not (math.isfinite(self.threshold) and self.threshold > 0.0):
            raise ConfigError(f'threshold must be finite and > 0, got {self.threshold}')

    @classmethod
    def build(cls, reference: BatchReference, gains: LawGains, cascade: Gains,
              envelope: Envelope, grid: RoaGrid | None = None, **options: Any) -> RoaSpec:
        """Compute the bounds of both readings and, unless given, the default grid."""
        bounds = tuple(compute_bounds(cascade, envelope, q1_factor=f) for f in READINGS)
        return cls(reference, gains, cascade, bounds, grid or default_grid(bounds), **options)

    @property
    def grid_chunks(self) -> int:
        """Return the number of chunks of the grid."""
        return -(-self.grid.size // self.chunk_size)

    @property
    def inside_chunks(self) -> int:
        """Return the number of chunks of the random starts inside the analytic regions."""
        return -(-self.inside // self.chunk_size)

    @property
    def chunks(self) -> int:
        """Return the number of chunks: the grid's first, then the inside starts'."""
        return self.grid_chunks + self.inside_chunks

    @property
    def reference_start(self) -> tuple[float, float, float, float, float]:
        """Return (x_r, y_r, theta_r, v_r, omega_r) at t = 0."""
        ref = self.reference
        return (float(ref.x[0]), float(ref.y[0]), float(ref.theta[0]), float(ref.v[0]),
                float(ref.omega[0]))


def _inside_starts(spec: RoaSpec, index: int, count: int) -> FloatArray:
    """Draw `count` starts uniformly from the union of the readings' analytic regions.

    Uniform in (e, mu0) is uniform in (e, e_theta0) (e_theta0 = alpha0(e) + 2 mu0 has a
    constant Jacobian), so starts are drawn in the cylinder ||e|| < max e0 bound,
    |mu0| < max mu0 bound and those outside both regions are rejected.
    """
    rng = np.random.default_rng((spec.seed, index))
    radius = max(report.e0_bound for report in spec.bounds)
    mu_max = max(report.mu0_bound for report in spec.bounds)
    _, _, _, v_r0, omega_r0 = spec.reference_start
    k_e = spec.cascade.k_e
    kept: list[npt.NDArray[np.floating[Any]]] = []
    total = 0
    while total < count:
        m = 2 * (count - total) + 64
        r = radius * np.sqrt(rng.random(m))
        phi = rng.uniform(-math.pi, math.pi, m)
        mu = rng.uniform(-mu_max, mu_max, m)
        e_x, e_y = r * np.cos(phi), r * np.sin(phi)
        alpha = np.arctan2(omega_r0 * e_x - k_e * e_y, v_r0 - k_e * e_x - omega_r0 * e_y)
        e0 = np.column_stack([e_x, e_y, _wrap(alpha + 2.0 * mu)])
        keep = np.zeros(m, dtype=bool)
        for report in spec.bounds:
            keep |= (r < report.e0_bound) & (np.abs(mu) < report.mu0_bound)
        kept.append(e0[keep])
        total += int(keep.sum())
    return np.concatenate(kept)[:count]


def chunk_starts(spec: RoaSpec, index: int) -> tuple[str, int, FloatArray]:
    """Return (family, offset in the family, starts e0 of shape (N, 3)) of chunk `index`."""
    if not 0 <= index < spec.chunks:
        raise ConfigError(f'chunk index {index} is outside 0..{spec.chunks - 1}')
    if index < spec.grid_chunks:
        offset = index * spec.chunk_size
        return 'grid', offset, spec.grid.points(offset, offset + spec.chunk_size)
    local = index - spec.grid_chunks
    offset = local * spec.chunk_size
    count = min(spec.chunk_size, spec.inside - offset)
    return 'inside', offset, _inside_starts(spec, index, count)


@dataclass(frozen=True)
class RoaChunk:
    """What a chunk found, one value per start."""

    index: int
    family: str
    offset: int
    e0: FloatArray
    converged: BoolArray
    within_s: BoolArray
    d_positive: BoolArray
    flags: npt.NDArray[np.uint8]
    final_e: FloatArray
    max_e: FloatArray


def _simulate(spec: RoaSpec, e0: FloatArray) -> dict[str, Any]:
    """Run the batch loop from the error starts e0; return the per-start outcomes."""
    x_r, y_r, theta_r, v_r0, omega_r0 = spec.reference_start
    c, s = math.cos(theta_r), math.sin(theta_r)
    poses = np.column_stack([x_r + c * e0[:, 0] - s * e0[:, 1],
                             y_r + s * e0[:, 0] + c * e0[:, 1], theta_r + e0[:, 2]])
    result = simulate_batch(spec.reference, spec.gains, poses, dtype=np.dtype(spec.dtype),
                            settle_threshold=spec.threshold)
    final_e = result.e_norm.astype(np.float64)
    max_e = result.max_e.astype(np.float64)
    s_bound = spec.bounds[0].s
    return {
        'converged': final_e < spec.threshold,
        'within_s': max_e < s_bound,
        'd_positive': result.min_D > 0.0,  # NaN (the baselines) compares False
        'flags': start_flags(e0, spec.cascade, v_r0, omega_r0, spec.bounds),
        'final_e': final_e, 'max_e': max_e,
    }


def run_chunk(spec: RoaSpec, index: int) -> RoaChunk:
    """Compute chunk `index` of the sweep: a pure function of (spec, index)."""
    family, offset, e0 = chunk_starts(spec, index)
    return RoaChunk(index=index, family=family, offset=offset, e0=e0, **_simulate(spec, e0))


Mapper = Callable[[Callable[[int], RoaChunk], Iterable[int]], Iterable[RoaChunk]]


@dataclass(frozen=True)
class RoaResult:
    """A whole sweep: the grid's starts in flat grid order, then the inside starts."""

    spec: RoaSpec
    grid: dict[str, np.ndarray] = field(repr=False)
    inside: dict[str, np.ndarray] = field(repr=False)

    @classmethod
    def combine(cls, spec: RoaSpec, chunks: Iterable[RoaChunk]) -> RoaResult:
        """Assemble chunks (in any order, each once) into a result."""
        parts: dict[str, list[RoaChunk]] = {'grid': [], 'inside': []}
        seen: set[int] = set()
        for chunk in chunks:
            if chunk.index in seen:
                raise ConfigError(f'chunk {chunk.index} was given twice')
            seen.add(chunk.index)
            parts[chunk.family].append(chunk)
        if len(seen) != spec.chunks:
            missing = sorted(set(range(spec.chunks)) - seen)
            raise ConfigError(f'{len(missing)} chunk(s) missing, the first is {missing[0]}')
        names = ('e0', 'converged', 'within_s', 'd_positive', 'flags', 'final_e', 'max_e')

        def join(items: list[RoaChunk]) -> dict[str, np.ndarray]:
            items = sorted(items, key=lambda chunk: chunk.offset)
            if not items:
                return {'e0': np.zeros((0, 3)), 'converged': np.zeros(0, bool),
                        'within_s': np.zeros(0, bool), 'd_positive': np.zeros(0, bool),
                        'flags': np.zeros(0, np.uint8), 'final_e': np.zeros(0),
                        'max_e': np.zeros(0)}
            return {name: np.concatenate([getattr(c, name) for c in items]) for name in names}

        return cls(spec, join(parts['grid']), join(parts['inside']))

    def converged_cube(self) -> BoolArray:
        """Return the grid's converged flags shaped (n_x, n_y, n_theta)."""
        cube: BoolArray = self.grid['converged'].reshape(self.spec.grid.shape)
        return cube

    def region(self, family: str, q1_factor: float, conditions: Sequence[str] = ('e0', 'mu0')
               ) -> BoolArray:
        """Return which starts of a family satisfy every condition under that reading."""
        flags = getattr(self, family)['flags']
        mask = np.ones(len(flags), dtype=bool)
        for name in conditions:
            mask &= (flags & flag_bit(q1_factor, name)) != 0
        return mask

    def summary(self) -> dict[str, Any]:
        """Return the report's numbers as plain data (for JSON and the table)."""
        spec, grid = self.spec, self.spec.grid
        g = self.grid
        converged_volume = float(g['converged'].sum()) * grid.cell_volume
        held = g['converged'] & g['within_s'] & g['d_positive']
        held_volume = float(held.sum()) * grid.cell_volume
        readings: dict[str, Any] = {}
        for factor, report in zip(READINGS, spec.bounds):
            volume = analytic_volume(report)
            entry: dict[str, Any] = {
                'q1_factor': factor,
                'bounds': {'s': report.s, 'e0': report.e0_bound, 'mu0': report.mu0_bound,
                           'e_theta0': report.e_theta0_bound},
                'analytic_volume': volume,
                'analytic_volume_grid': float(self.region('grid', factor).sum())
                * grid.cell_volume,
                'volume_ratio': converged_volume / volume if volume > 0.0 else None,
                'volume_ratio_held': held_volume / volume if volume > 0.0 else None,
            }
            for key, conditions in (('region', ('e0', 'mu0')),
                                    ('region_e_theta0', ('e0', 'e_theta0'))):
                entry[key] = self._share(factor, conditions)
            readings[f'q1_factor_{factor:g}'] = entry
        edge = _touches_edge(self.converged_cube())
        held_edge = _touches_edge(held.reshape(grid.shape))
        return {
            'law': spec.gains.law,
            'gains': dict(zip(type(spec.gains).names, spec.gains.values())),
            'cascade_gains': {'k_e': spec.cascade.k_e, 'k_mu': spec.cascade.k_mu},
            'dt': spec.reference.dt,
            'duration': float(spec.reference.t[-1]),
            'steps': spec.reference.steps,
            'threshold': spec.threshold,
            'dtype': spec.dtype,
            'grid': {'lo': list(grid.lo), 'hi': list(grid.hi), 'shape': list(grid.shape),
                     'starts': grid.size, 'cell_volume': grid.cell_volume,
                     'volume': grid.volume},
            'inside': {'starts': spec.inside, 'seed': spec.seed},
            'chunks': spec.chunks,
            'empirical': {
                'converged_starts': int(g['converged'].sum()),
                'share_of_box': float(g['converged'].mean()) if grid.size else 0.0,
                'converged_volume': converged_volume,
                'reaches_box_edge': edge,
                'held_starts': int(held.sum()),
                'held_volume': held_volume,
                'held_reaches_box_edge': held_edge,
            },
            'readings': readings,
        }

    def _share(self, factor: float, conditions: Sequence[str]) -> dict[str, Any]:
        """Count the starts inside a region (grid and inside samples) and how they ended."""
        starts = converged = held = 0
        failures: list[dict[str, Any]] = []
        for family in ('grid', 'inside'):
            data = getattr(self, family)
            mask = self.region(family, factor, conditions)
            starts += int(mask.sum())
            converged += int((mask & data['converged']).sum())
            held += int((mask & data['within_s'] & data['d_positive']).sum())
            for i in np.flatnonzero(mask & ~data['converged'])[:max(0, 5 - len(failures))]:
                failures.append({'family': family, 'e0': [float(v) for v in data['e0'][i]],
                                 'final_e': float(data['final_e'][i]),
                                 'max_e': float(data['max_e'][i])})
        return {
            'starts': starts, 'converged': converged,
            'share_converged': converged / starts if starts else None,
            'run_time_conditions_held': held,
            'share_run_time_conditions_held': held / starts if starts else None,
            'failures': failures,
        }


def _touches_edge(cube: BoolArray) -> bool:
    """Whether any cell on the box's faces in e_x0 or e_y0 is set (e_theta0 wraps around)."""
    return bool(cube[0].any() or cube[-1].any() or cube[:, 0].any() or cube[:, -1].any())


def run_sweep(spec: RoaSpec, mapper: Mapper | None = None) -> RoaResult:
    """Run every chunk through mapper(function, indices) (builtin map by default)."""
    function = partial(run_chunk, spec)
    chunks = (mapper or map)(function, range(spec.chunks))
    return RoaResult.combine(spec, chunks)


def reachable_radius(duration: float, k_e: float, threshold: float) -> float:
    """Invert default_duration: the largest ||e0|| that a horizon `duration` leaves time for."""
    # Capped: beyond e^700 the radius is no bound (a horizon of hours), and exp overflows.
    return threshold * math.exp(min(700.0, max(0.0, k_e * duration - 2.0)))


def ray_sweep(spec: RoaSpec, *, directions: int = 8, e_theta0: float = 0.0,
              r_min: float | None = None, r_max: float | None = None,
              count: int = 200) -> list[dict[str, Any]]:
    """Along rays e0 = r (cos phi, sin phi, e_theta0), find the largest converging ||e0||.

    For each of `directions` angles phi = 2 pi j / directions, `count` radii spaced
    geometrically from r_min (default: a twentieth of the smaller e0 bound) to r_max
    (default: the smaller of 100 times the larger e0 bound and the radius the horizon leaves
    time for, reachable_radius with the cascade's k_e). Per ray:
    `largest_converged` is the largest radius below which every start converged (r_max when
    all did: `all_converged`, then the true radius is at least that); `largest_held` the same
    for converging with ||e|| < s and D > 0 throughout; `analytic` the largest radius on the
    ray inside each reading's analytic region ((54) and (55)), on the same radii.
    """
    if directions < 1 or count < 2:
        raise ConfigError('ray_sweep needs directions >= 1 and count >= 2')
    e0_bounds = [report.e0_bound for report in spec.bounds]
    if r_min is None:
        r_min = min(e0_bounds) / 20.0
    if r_max is None:
        horizon = float(spec.reference.t[-1])
        r_max = min(100.0 * max(e0_bounds),
                    reachable_radius(horizon, spec.cascade.k_e, spec.threshold))
    if r_min > 0.0 and math.isfinite(r_max) and r_max <= r_min:
        needed = (math.log(r_min / spec.threshold) + 2.0) / spec.cascade.k_e
        raise ConfigError(
            f'the horizon ({float(spec.reference.t[-1]):g} s) is too short for the rays: '
            f'from the smallest radius, {r_min:.3g} m, a run needs about {needed:.1f} s at '
            f'k_e = {spec.cascade.k_e:g} to converge below {spec.threshold:g} m; give '
            f'--horizon {5.0 * math.ceil(needed / 5.0):g} or more')
    if not (0.0 < r_min < r_max and math.isfinite(r_max)):
        raise ConfigError(f'ray_sweep needs 0 < r_min < r_max, got {r_min}, {r_max}')
    radii = np.geomspace(r_min, r_max, count)
    phis = _TWO_PI * np.arange(directions) / directions
    theta0 = float(_wrap(np.array([e_theta0]))[0])
    e0 = np.column_stack([np.outer(np.cos(phis), radii).ravel(),
                          np.outer(np.sin(phis), radii).ravel(),
                          np.full(directions * count, theta0)])
    out = _simulate(spec, e0)

    def largest(ok: BoolArray) -> float:
        bad = np.flatnonzero(~ok)
        if not bad.size:
            return float(r_max)
        return float(radii[bad[0] - 1]) if bad[0] > 0 else 0.0

    rays = []
    for j, phi in enumerate(phis):
        rows = slice(j * count, (j + 1) * count)
        conv = out['converged'][rows]
        held = conv & out['within_s'][rows] & out['d_positive'][rows]
        flags = out['flags'][rows]
        failed = np.flatnonzero(~conv)
        analytic = {}
        for factor in READINGS:
            inside = ((flags & flag_bit(factor, 'e0')) != 0) & (
                (flags & flag_bit(factor, 'mu0')) != 0)
            analytic[f'q1_factor_{factor:g}'] = largest(inside) if inside[0] else 0.0
        rays.append({
            'phi': float(phi), 'e_theta0': theta0, 'r_min': float(r_min),
            'r_max': float(r_max),
            'largest_converged': largest(conv), 'all_converged': not failed.size,
            'largest_held': largest(held),
            'first_failure': None if not failed.size else {
                'r': float(radii[failed[0]]),
                'final_e': float(out['final_e'][rows][failed[0]])},
            'analytic': analytic,
        })
    return rays


def iter_chunk_indices(spec: RoaSpec) -> Iterator[int]:
    """Yield the chunk indices (what a distributed map iterates over)."""
    yield from range(spec.chunks)


def pose_of(spec: RoaSpec, e0: Sequence[float]) -> tuple[float, float, float]:
    """Return the robot pose at t = 0 of the error start e0 (for a single-run replay)."""
    x_r, y_r, theta_r, _, _ = spec.reference_start
    return pose_from_error(e0[0], e0[1], e0[2], x_r, y_r, theta_r)
