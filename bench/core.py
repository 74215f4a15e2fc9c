"""1-3. The ROS-free core: the law per call, the pure simulator, the batch simulator.

1. cascade_law (the analytic alpha') per call, by timeit over many calls, the best of each
   repetition's loops divided by the loop count; repetitions give the range.
2. simulate_sampled on the curvilinear scenario (20 s at dt = 0.01: 2000 steps), a fresh
   profile each time: closed-loop steps per second. Also TermsProfile.sample alone at the
   same 2001 stamps, in order, as the generator samples it: microseconds per sample.
3. core.sim.batch.simulate_batch over N starts (uniform within 0.5 m and 0.5 rad of the paper's
   start), float64 and float32 interleaved, the reference sampled once beforehand (its cost
   is reported apart): N x steps / wall time.
"""

from __future__ import annotations

import math
import time
import timeit
from typing import Any

import numpy as np

from bench.common import fmt, fmt_spread, spread

SCENARIO = 'curvilinear'


def _law(reps: int, number: int) -> dict[str, Any]:
    from unicycle_tracking.core.kinematics import integrate_arc
    from unicycle_tracking.core.law.cascade import cascade_law, tracking_error

    args = (0.12, -0.07, 0.21, 1.6, 0.3, -0.05, 0.02, 0.5, 3.3)
    law = [t / number * 1e6 for t in timeit.repeat(
        lambda: cascade_law(*args), number=number, repeat=reps)]
    pose = (1.0, 2.0, 0.3, 1.1, 1.9, 0.25)
    err = [t / number * 1e6 for t in timeit.repeat(
        lambda: tracking_error(*pose), number=number, repeat=reps)]
    arc = [t / number * 1e6 for t in timeit.repeat(
        lambda: integrate_arc(1.0, 2.0, 0.3, 1.6, 0.4, 0.01), number=number, repeat=reps)]
    return {'cascade_law_us': spread(law), 'tracking_error_us': spread(err),
            'integrate_arc_us': spread(arc), 'calls_per_repetition': number}


def _simulator(reps: int) -> dict[str, Any]:
    from unicycle_tracking.core.params.scenario import load_scenario
    from unicycle_tracking.core.sim.pure import simulate_sampled

    rates = []
    steps = 0
    for _ in range(reps):
        sc = load_scenario(SCENARIO, duration=20.0)
        t0 = time.perf_counter()
        result = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt,
                                  duration=sc.duration)
        wall = time.perf_counter() - t0
        steps = len(result.t) - 1
        rates.append(steps / wall)
    return {'steps': steps, 'steps_per_s': spread(rates)}


def _reference(reps: int) -> dict[str, Any]:
    from unicycle_tracking.core.params.scenario import load_scenario
    from unicycle_tracking.core.reference.terms import TermsProfile
    from unicycle_tracking.core.sim.pure import step_time_ns

    base = load_scenario(SCENARIO, duration=20.0).profile
    assert isinstance(base, TermsProfile)
    times = [step_time_ns(k, 0.01) * 1e-9 for k in range(2001)]
    per = []
    for _ in range(reps):
        profile = TermsProfile(base.v_r, base.omega_r, base.x0, base.y0, base.theta0)
        t0 = time.perf_counter()
        for t in times:
            profile.sample(t)
        per.append((time.perf_counter() - t0) / len(times) * 1e6)
    return {'samples': len(times), 'us_per_sample': spread(per)}


def _batch(sizes: list[tuple[int, float, int]]) -> dict[str, Any]:
    from unicycle_tracking.core.params.scenario import load_scenario
    from unicycle_tracking.core.sim.batch import DEFAULT_CHUNK, BatchReference, simulate_batch

    out: dict[str, Any] = {'chunk': DEFAULT_CHUNK, 'sizes': {}}
    rng = np.random.default_rng(2025)
    for n, duration, reps in sizes:
        sc = load_scenario(SCENARIO, duration=duration)
        t0 = time.perf_counter()
        ref = BatchReference.sample(sc.profile, dt=sc.dt, duration=sc.duration)
        ref_s = time.perf_counter() - t0
        starts = np.column_stack([sc.start.x + rng.uniform(-0.5, 0.5, n),
                                  sc.start.y + rng.uniform(-0.5, 0.5, n),
                                  sc.start.theta + rng.uniform(-0.5, 0.5, n)])
        figures: dict[str, Any] = {'steps': ref.steps, 'reference_sampling_s': ref_s}
        rates: dict[str, list[float]] = {'float64': [], 'float32': []}
        settled = {}
        for rep in range(reps):
            for dtype in (('float64', 'float32') if rep % 2 == 0 else ('float32', 'float64')):
                t0 = time.perf_counter()
                result = simulate_batch(ref, sc.gains, starts, dtype=np.dtype(dtype))
                wall = time.perf_counter() - t0
                rates[dtype].append(n * ref.steps / wall)
                settled[dtype] = float(np.mean(~np.isnan(result.settle_time)))
        for dtype, values in rates.items():
            figures[dtype] = {'steps_per_s': spread(values),
                              'seconds_for_run': n * ref.steps / spread(values)['median'],
                              'share_settled_5cm': settled[dtype]}
        out['sizes'][str(n)] = figures
    return out


def measure(quick: bool) -> dict[str, Any]:
    """Run 1-3; return the figures."""
    if quick:
        law = _law(5, 50_000)
        sim = _simulator(3)
        reference = _reference(5)
        batch = _batch([(1000, 20.0, 2), (10_000, 20.0, 2), (100_000, 2.0, 1)])
    else:
        law = _law(7, 200_000)
        sim = _simulator(5)
        reference = _reference(15)
        batch = _batch([(1000, 20.0, 5), (10_000, 20.0, 3), (100_000, 20.0, 2)])
    n4 = batch['sizes']['10000']['float64']['steps_per_s']['median']
    return {
        'scenario': SCENARIO, 'law': law, 'simulator': sim, 'reference': reference,
        'batch': batch,
        'batch_speedup_vs_simulator_1e4_float64': n4 / sim['steps_per_s']['median'],
        'target': {'cascade_law_us_max': 3.0, 'batch_steps_per_s_min_1e4': 2e7},
        'met': {'law': law['cascade_law_us']['median'] <= 3.0, 'batch': n4 >= 2e7},
    }


def rows(res: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Return (figure, value, target) rows for the results table."""
    law = res['law']['cascade_law_us']
    result = [
        ('1. cascade_law per call (analytic α′)', fmt_spread(law, 3, 'µs'),
         f'≤ 3 µs: {"met" if law["median"] <= 3.0 else "MISSED"}'),
        ('1. tracking_error / integrate_arc per call',
         f'{fmt(res["law"]["tracking_error_us"]["median"])} / '
         f'{fmt(res["law"]["integrate_arc_us"]["median"])} µs', ''),
        (f'2. simulate_sampled, one trajectory ({res["simulator"]["steps"]} steps)',
         fmt_spread(res['simulator']['steps_per_s'], 3, 'steps/s'), ''),
    ]
    if 'reference' in res:
        result.append(('2. TermsProfile.sample per control step (curvilinear, in order)',
                       fmt_spread(res['reference']['us_per_sample'], 3, 'µs'), ''))
    for n, fig in res['batch']['sizes'].items():
        size = f'1e{int(round(math.log10(int(n))))}'
        f64 = fig['float64']['steps_per_s']
        f32 = fig['float32']['steps_per_s']
        target = ''
        if n == '10000':
            target = f'≥ 2e7: {"met" if f64["median"] >= 2e7 else "MISSED"}'
        result.append((
            f'3. batch N = {size} × {fig["steps"]} steps: float64 / float32 steps/s',
            f'{fmt_spread(f64)} / {fmt_spread(f32)}', target))
    fig = res['batch']['sizes']['10000']
    result.append(('3. batch N = 1e4 × 2000 steps, float64: wall time (reference sampled once: '
                   f'{fig["reference_sampling_s"] * 1e3:.0f} ms)',
                   f'{fig["float64"]["seconds_for_run"]:.2f} s '
                   f'(×{fmt(res["batch_speedup_vs_simulator_1e4_float64"])} simulate_sampled)',
                   f'≤ 1 s: {"met" if fig["float64"]["seconds_for_run"] <= 1.0 else "MISSED"}'))
    return result
