"""9. The gain tuning: P gain pairs x 1000 starts x 2000 steps, as `tune` runs it.

analysis.tune.run_tune on the curvilinear scenario (20 s at dt = 0.01: 2000 steps), a
geometric grid of k_e in [0.2, 2] x k_mu in [0.5, 5] (no pair near the sampled loop's
limit: every pair is simulated), the scenario's start and 999 random starts, under its
limits, in float64, on the local process pool of analysis/backend.py. The full run measures
400 pairs (8e8 steps) with 2 workers, then, while the suite's deadline leaves time, 64
pairs (8 chunks) with 1 and with 2 workers (the speed-up); --quick measures 64 pairs with 2
workers and projects. Beside it, roa's batch loop on 2e4 starts (bench/roa.py's sweep, one
chunk in one process) gives the cost per step of the same loop without per-start gains,
limits and the command figures.

Figures: wall time, the workers' CPU time (getrusage of the children, collected when the
pool shuts down; CPU / workers is the wall time with the cores to itself), and ns per step
(CPU time / steps). Target: 400 x 1000 x 2000 in 60 s of wall time with 2 workers.
"""

from __future__ import annotations

import math
import resource
import time
from typing import Any

from bench.common import fmt, time_left

SCENARIO = 'curvilinear'
TARGET_S = 60.0
SPEEDUP_S = 30.0  # the two 64-pair runs take about 12 s; skipped when the suite is late
STARTS = 1000


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _tune(pairs_side: int, workers: int) -> dict[str, Any]:
    from unicycle_tracking.analysis.backend import Backend
    from unicycle_tracking.analysis.tune import run_tune
    from unicycle_tracking.core.params.scenario import load_scenario
    from unicycle_tracking.core.study.tune import parse_axis

    sc = load_scenario(SCENARIO, duration=20.0)
    k_e = parse_axis(f'0.2:2:{pairs_side}', 'k-e')
    k_mu = parse_axis(f'0.5:5:{pairs_side}', 'k-mu')
    before = _children_cpu()
    own = time.process_time()
    t0 = time.perf_counter()
    report = run_tune(sc, k_e, k_mu, starts=STARTS - 1,
                      backend=Backend(workers=workers, progress=False))
    wall = time.perf_counter() - t0
    cpu = _children_cpu() - before + (time.process_time() - own)
    data = report.data
    steps = data['grid']['simulated'] * data['starts']['count'] * data['steps']
    return {'pairs': data['grid']['pairs'], 'starts': data['starts']['count'],
            'steps': data['steps'], 'chunks': data['grid']['chunks'], 'workers': workers,
            'wall_s': wall, 'cpu_s': cpu, 'wall_if_alone_s': cpu / workers,
            'steps_total': steps, 'ns_per_step': 1e9 * cpu / steps,
            'steps_per_s': steps / wall, 'recommended': data['recommended']}


def _roa_cost() -> dict[str, Any]:
    from bench.roa import _sweep

    run = _sweep(20_000, 1, 'float64')
    steps = run['starts'] * run['steps']
    return {'starts': run['starts'], 'steps': run['steps'], 'cpu_s': run['cpu_s'],
            'ns_per_step': 1e9 * run['cpu_s'] / steps if run['cpu_s'] > 0 else math.nan}


def measure(quick: bool) -> dict[str, Any]:
    """Run the tunings; return the figures."""
    runs = [_tune(8, 2)] if quick else [_tune(20, 2)]
    if not quick and time_left() > SPEEDUP_S:
        runs += [_tune(8, 1), _tune(8, 2)]
    largest = max(runs, key=lambda r: r['steps_total'])
    scale = 400 * STARTS * 2000 / largest['steps_total']
    small = {r['workers']: r for r in runs if r['pairs'] == 64}
    speedup = small[1]['wall_s'] / small[2]['wall_s'] if 1 in small and 2 in small else None
    return {'scenario': SCENARIO, 'runs': runs, 'roa': _roa_cost(),
            'projected_400_s': largest['wall_s'] * scale,
            'projected_400_alone_s': largest['wall_if_alone_s'] * scale,
            'speedup_2_vs_1': speedup, 'target_s': TARGET_S,
            'met': largest['wall_s'] * scale <= TARGET_S}


def rows(res: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Return (figure, value, target) rows for the results table."""
    out = []
    for run in res['runs']:
        target = ''
        if run['pairs'] >= 400:
            target = f'≤ {TARGET_S:.0f} s: {"met" if run["wall_s"] <= TARGET_S else "MISSED"}'
        out.append((f'9. tune {run["pairs"]} pairs × {run["starts"]} starts × {run["steps"]} '
                    f'steps, {run["workers"]} workers: wall (CPU / workers)',
                    f'{run["wall_s"]:.1f} s ({run["wall_if_alone_s"]:.1f} s); '
                    f'{fmt(run["steps_per_s"])} steps/s, {run["ns_per_step"]:.0f} ns/step CPU',
                    target))
    roa = res['roa']
    out.append(('9. roa batch loop, 2e4 starts, for comparison: CPU per step',
                f'{roa["ns_per_step"]:.0f} ns/step', ''))
    if res['speedup_2_vs_1'] is not None:
        out.append(('9. tune 64 pairs (8 chunks): wall with 1 worker / with 2',
                    f'{res["speedup_2_vs_1"]:.2f}×', ''))
    if not any(r['pairs'] >= 400 for r in res['runs']):
        out.append(('9. tune 400 × 1000 × 2000 projected from the largest run',
                    f'{res["projected_400_s"]:.0f} s',
                    f'≤ {TARGET_S:.0f} s: {"met" if res["met"] else "MISSED"}'))
    return out
