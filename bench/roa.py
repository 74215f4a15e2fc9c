"""8. The region-of-attraction sweep: N initial errors x 2000 steps, as `roa` runs it.

The sweep of core.study.roa on the curvilinear scenario (20 s at dt = 0.01: 2000 steps), grids of
N = 1e4, 1e5 (quick) and 1e6 (full) starts on the default box, no extra inside starts,
float64, mapped over a process pool of one worker per CPU (analysis.roa.run_roa's path
without the rays). Figures: wall time, N x steps / wall, and how wall time scales with N
(the log-log slope between consecutive sizes: 1 is linear). Target: 1e6 x 2000 in 120 s.

On a shared machine the wall time depends on the neighbours, so the workers' own CPU time
is measured too (getrusage of the children, collected when the pool shuts down): CPU
seconds / workers is the wall time the sweep would take with the cores to itself.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import math
import os
import resource
import time
from typing import Any

from bench.common import fmt

SCENARIO = 'curvilinear'
TARGET_S = 120.0


def _shape(n: int) -> tuple[int, int, int]:
    """Return a grid of about n cells, twice as fine in e_x0, e_y0 as in e_theta0."""
    side = round((2 * n) ** (1 / 3))
    return side, side, max(1, round(n / (side * side)))


def _sweep(n: int, workers: int, dtype: str) -> dict[str, Any]:
    from unicycle_tracking.core.params.scenario import load_scenario
    from unicycle_tracking.core.sim.batch import BatchReference
    from unicycle_tracking.core.study.roa import RoaSpec, default_grid, run_sweep

    sc = load_scenario(SCENARIO, duration=20.0)
    reference = BatchReference.sample(sc.profile, dt=sc.dt, duration=sc.duration)
    spec = RoaSpec.build(reference, sc.gains, sc.gains, sc.envelope, dtype=dtype)
    spec = RoaSpec(reference, sc.gains, sc.gains, spec.bounds,
                   default_grid(spec.bounds, shape=_shape(n)), dtype=dtype)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        result = run_sweep(spec, pool.map)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    starts = spec.grid.size
    return {'starts': starts, 'shape': list(spec.grid.shape), 'steps': reference.steps,
            'chunks': spec.chunks, 'dtype': dtype, 'workers': workers, 'wall_s': wall,
            'steps_per_s': starts * reference.steps / wall, 'cpu_s': cpu,
            'steps_per_cpu_s': starts * reference.steps / cpu if cpu > 0 else math.nan,
            'wall_if_alone_s': cpu / workers,
            'share_converged': float(result.grid['converged'].mean())}


def measure(quick: bool) -> dict[str, Any]:
    """Run the sweeps; return the figures."""
    workers = os.cpu_count() or 1
    sizes = [10_000, 100_000] if quick else [10_000, 100_000, 1_000_000]
    runs = [_sweep(n, workers, 'float64') for n in sizes]
    if not quick:
        runs.append(_sweep(100_000, workers, 'float32'))
    f64 = [r for r in runs if r['dtype'] == 'float64']
    slopes = [math.log(b['wall_s'] / a['wall_s']) / math.log(b['starts'] / a['starts'])
              for a, b in zip(f64, f64[1:])]
    cpu_slopes = [math.log(b['cpu_s'] / a['cpu_s']) / math.log(b['starts'] / a['starts'])
                  for a, b in zip(f64, f64[1:])]
    largest = f64[-1]
    scale = 1e6 * 2000 / (largest['starts'] * largest['steps'])
    projected = largest['wall_s'] * scale
    return {'scenario': SCENARIO, 'runs': runs, 'wall_vs_n_slopes': slopes,
            'cpu_vs_n_slopes': cpu_slopes, 'projected_1e6_x_2000_s': projected,
            'projected_1e6_x_2000_alone_s': largest['wall_if_alone_s'] * scale,
            'target_s': TARGET_S, 'met': projected <= TARGET_S}


def rows(res: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Return (figure, value, target) rows for the results table."""
    out = []
    for run in res['runs']:
        size = f'1e{int(round(math.log10(run["starts"])))}'
        target = ''
        if run['dtype'] == 'float64' and run['starts'] >= 900_000:
            target = f'≤ {TARGET_S:.0f} s: {"met" if run["wall_s"] <= TARGET_S else "MISSED"}'
        out.append((f'8. roa sweep N ≈ {size} × {run["steps"]} steps, {run["dtype"]}, '
                    f'{run["workers"]} workers: wall (CPU / workers)',
                    f'{run["wall_s"]:.1f} s ({run["wall_if_alone_s"]:.1f} s); '
                    f'{fmt(run["steps_per_s"])} steps/s', target))
    slopes = ', '.join(f'{s:.2f}' for s in res['wall_vs_n_slopes'])
    cpu = ', '.join(f'{s:.2f}' for s in res['cpu_vs_n_slopes'])
    out.append(('8. roa wall / CPU time vs N (log-log slopes between sizes; 1 = linear)',
                f'{slopes} / {cpu}', ''))
    if not any(r['starts'] >= 900_000 for r in res['runs']):
        out.append(('8. roa 1e6 × 2000 projected from the largest size',
                    f'{res["projected_1e6_x_2000_s"]:.0f} s',
                    f'≤ {TARGET_S:.0f} s: {"met" if res["met"] else "MISSED"}'))
    return out
