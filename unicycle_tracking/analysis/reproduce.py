"""`unicycle-tracking reproduce`: the paper's Sec. 4 through the node stack, claim by claim.

Each of the four scenarios (4.1 curvilinear, 4.2 Test 1 and Test 2, 4.3 spiral) is run
through the node stack by the orchestrator in lockstep sim time and recorded to
`DIR/bags/<scenario>`; every bag is then inspected (e, mu, alpha, D recomputed from the
recorded poses) and drawn to `DIR/figures/<scenario>/`. `DIR/REPORT.md` gives, for each of
the paper's claims, its words or number, the measured value and a verdict (agrees, partly,
disagrees, or inconclusive when a --quick run is too short to tell); `DIR/reproduce.json`
holds the same as data, with every inspection.

The bound numbers (and the bounds drawn) are those of the shipped scenarios over their full
duration, whatever the length of the run: the envelope of the reference depends on it.

Beyond the paper's own figures, two more sections test its comparative claims:
- the laws compared (analysis.compare, pure simulator: the lockstep stack equals it to
  1e-9 m, see the tests): on the 4.3 spiral the cascade law beside the linear cascaded law
  of Panteley et al. (1998) at matched gains, a comparison of the same kind as the paper's
  with its ref. [26], not a reproduction of [26]; and on the straight lines of Test 1 and
  Test 2 all three laws, where linear_cascade (which needs a persistently exciting omega_r)
  does not converge;
- the region of attraction measured (analysis.roa) for the four scenarios, against the
  analytic bounds (54), (55), and whether Test 2's region is more than twice Test 1's.
Their claims are in `beyond` of reproduce.json, apart from the paper's Sec. 4 claims.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import datetime as _dt
import io
import math
from pathlib import Path
import time
from typing import IO, Any, Callable

import numpy as np

from ..core.bounds import Q1_PROOF
from ..core.comparison import comparison_data
from ..core.errors import CoreError
from ..core.metrics import decay_rate
from ..core.paper import PRINTED_BOUNDS
from ..core.scenario import Scenario, load_scenario, resolve_scenario_path
from .inspection import Inspection, inspect_bag
from .jsonout import dumps
from .report import bounds_data, bounds_table

__all__ = [
    'FULL_DURATION',
    'QUICK_DURATION',
    'SCENARIOS',
    'Claim',
    'ReproduceError',
    'ReproduceResult',
    'evaluate_claims',
    'reproduce',
    'run_scenario',
]

SCENARIOS = ('curvilinear', 'straight_test1', 'straight_test2', 'spiral_comparative')
SECTIONS = {'curvilinear': '4.1', 'straight_test1': '4.2 Test 1',
            'straight_test2': '4.2 Test 2', 'spiral_comparative': '4.3'}
# None: the scenario's own duration (20, 20, 40 and 15 s).
FULL_DURATION: dict[str, float | None] = {name: None for name in SCENARIOS}
# Quick: long enough for the start-up claims (the first 3 s of 4.1) and 4.3's settling.
QUICK_DURATION: dict[str, float | None] = {
    'curvilinear': 3.0, 'straight_test1': 2.0, 'straight_test2': 2.0,
    'spiral_comparative': 5.0}
VERDICTS = ('agrees', 'partly', 'disagrees', 'inconclusive')
# A printed bound (two decimals) agrees within 2 % (or 0.01), is close within 5 %.
AGREE_REL, AGREE_ABS, CLOSE_REL = 0.02, 0.01, 0.05
DECAY_TOLERANCE = 0.10
BOUND_KEYS = (('s', 's', 'm'), ('e0', '||e(t0)||', 'm'), ('mu0', '|mu(t0)|', 'rad'),
              ('alpha_max', 'alpha_max', 'rad'), ('e_theta0', '|e_theta(t0)|', 'rad'))


class ReproduceError(CoreError):
    """A run of the reproduction failed, or its output folder cannot be used."""


@dataclass(frozen=True)
class Claim:
    """One claim of the paper, what we measured, and whether they agree."""

    key: str
    section: str
    claim: str
    paper: str
    criterion: str
    measured: str
    verdict: str
    note: str = ''


@dataclass
class ReproduceResult:
    """What reproduce() produced."""

    out_dir: Path
    report: Path
    claims: list[Claim]
    inspections: dict[str, Inspection]
    figures: dict[str, dict[str, Path]]
    wall: dict[str, float] = field(default_factory=dict)
    total_wall: float = 0.0
    quick: bool = False
    beyond: list[Claim] = field(default_factory=list)
    comparisons: dict[str, Any] = field(default_factory=dict)
    roa: dict[str, Any] = field(default_factory=dict)
    beyond_figures: dict[str, dict[str, Path]] = field(default_factory=dict)


# ---------------------------------------------------------------------------------------
# Running.

def run_scenario(name: str, bags_dir: Path, *, duration: float | None = None,
                 out: IO[str] | None = None) -> Path:
    """Run one scenario through the node stack in lockstep, recorded; return the bag.

    The run leases a ROS domain of its own; the orchestrator's output goes to `out`. Must be
    called from the main thread (execute() handles signals).
    """
    from ..run import EXIT_INTERRUPTED, LauncherError, RunError, RunOptions
    from ..run import run_scenario as run_stack

    path = resolve_scenario_path(name)
    overrides: dict[str, Any] = {} if duration is None else {'duration': float(duration)}
    scenario = load_scenario(path, **overrides)
    options = RunOptions(scenario_path=path, scenario_name=scenario.name, overrides=overrides,
                         bag_dir=bags_dir, bag_name=name)
    try:
        outcome = run_stack(options, scenario, out=out or io.StringIO())
    except (LauncherError, RunError) as exc:
        raise ReproduceError(f'{name}: {exc}') from None
    plan, status = outcome.plan, outcome.status
    if status == EXIT_INTERRUPTED:
        raise KeyboardInterrupt
    if status != 0 or plan.bag_path is None:
        raise ReproduceError(f'{name}: the run failed (status {status}); node logs in '
                             f'{plan.log_dir}')
    return plan.bag_path


def _run_logged(name: str, bags_dir: Path, duration: float | None,
                log_path: Path) -> tuple[Path, float]:
    """Run a scenario with its output in log_path; return (bag, wall seconds)."""
    started = time.monotonic()
    with log_path.open('w', encoding='utf-8') as stream:
        bag = run_scenario(name, bags_dir, duration=duration, out=stream)
    return bag, time.monotonic() - started


def _run_all(names: list[str], bags_dir: Path, durations: dict[str, float | None],
             logs: Path, jobs: int, say: Callable[[str], None]) -> dict[str, tuple[Path, float]]:
    """Run the scenarios, `jobs` at a time (each in a process of its own when jobs > 1)."""
    runs: dict[str, tuple[Path, float]] = {}
    if jobs <= 1:
        for name in names:
            say(f'{name}: running through the node stack (lockstep)')
            runs[name] = _run_logged(name, bags_dir, durations[name], logs / f'{name}.txt')
            say(f'  {name}: done in {runs[name][1]:.1f} s wall')
        return runs
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    say(f"running {', '.join(names)} through the node stack (lockstep), {jobs} at a time")
    context = multiprocessing.get_context('spawn')  # no fork of a process that has DDS threads
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = {name: pool.submit(_run_logged, name, bags_dir, durations[name],
                                     logs / f'{name}.txt') for name in names}
        for name, future in futures.items():
            runs[name] = future.result()
            say(f'  {name}: done in {runs[name][1]:.1f} s wall')
    return runs


# ---------------------------------------------------------------------------------------
# Claims.

def _fmt(value: float | None, digits: int = 2, unit: str = 's') -> str:
    return 'never' if value is None else f'{value:.{digits}f} {unit}'.rstrip()


def _settle_claim(key: str, section: str, insp: Inspection, paper: str, which: str,
                  lo: float, hi: float) -> Claim:
    tr = insp.metrics
    value = tr.settle_5cm if which == '5cm' else tr.settle_1cm
    limit = '5 cm' if which == '5cm' else '1 cm'
    measured = (f'||e|| < 5 cm from {_fmt(tr.settle_5cm)}, < 1 cm from {_fmt(tr.settle_1cm)} '
                f'(run of {tr.duration:g} s)')
    if value is None:
        verdict = 'inconclusive' if tr.duration < hi else 'disagrees'
        note = (f'the run ({tr.duration:g} s) is too short to settle' if verdict ==
                'inconclusive' else f'||e|| did not stay below {limit} within the run')
    else:
        verdict = 'agrees' if lo <= value <= hi else 'disagrees'
        note = ''
    return Claim(key, section, f'the robot reaches the reference in about '
                 f'{(lo + hi) / 2:g} s', paper,
                 f'||e|| < {limit} settling time within {lo:g}-{hi:g} s', measured, verdict, note)


def _dip_claim(insp: Inspection) -> Claim:
    r = insp.run.result
    window = r.t <= 3.0 + 1e-9
    diff = (r.v - r.v_r)[window]
    k = int(np.argmin(diff))
    dip, e_x0 = float(diff[k]), float(r.e_x[0])
    verdict = 'agrees' if dip < 0.0 and e_x0 > 0.0 else 'disagrees'
    return Claim(
        'speed_dip', '4.1', 'the speed dips at the start because the robot starts ahead',
        '"The decrease in speed of the mobile robot in the first seconds is due to the '
        'initial conditions, in which it is situated ahead of the virtual robot." (4.1.2)',
        'min(v - v_r) over the first 3 s < 0 and e_x(0) > 0',
        f'min(v - v_r) = {dip:.3f} m/s at t = {float(r.t[window][k]):.2f} s; e_x(0) = '
        f'{e_x0:.3f} m', verdict,
        '' if r.t[-1] >= 3.0 else f'only the first {float(r.t[-1]):g} s were recorded')


def _late_rate(insp: Inspection) -> tuple[float | None, str]:
    """Return the decay rate of ||e|| from the 5 cm settling time to the end, or a reason."""
    r, tr = insp.run.result, insp.metrics
    if tr.settle_5cm is None or float(r.t[-1]) - tr.settle_5cm < 2.0:
        return None, 'the run ends before ||e|| has 2 s below 5 cm'
    try:
        return decay_rate(r.t, r.e_norm, tr.settle_5cm), ''
    except ValueError as exc:
        return None, str(exc)


def _slower_claims(t1: Inspection, t2: Inspection) -> list[Claim]:
    paper = ('"in the second test, the convergence rate decreases by a little more than two '
             'times, which is approximately proportional to the decrease in the values of the '
             'controller gains" (4.2.2 b)')
    a, b = t1.metrics, t2.metrics
    if a.settle_5cm is None or b.settle_5cm is None:
        ratio_claim = Claim(
            'slower_test2', '4.2 Test 2', 'Test 2 converges a little more than 2x slower',
            paper, 'settling time (||e|| < 5 cm) of Test 2 / Test 1 > 2',
            f'Test 1 settles at {_fmt(a.settle_5cm)}, Test 2 at {_fmt(b.settle_5cm)}',
            'inconclusive', 'the runs are too short to settle')
    else:
        ratio = b.settle_5cm / a.settle_5cm
        extra = ''
        if a.settle_1cm and b.settle_1cm:
            extra = f'; at 1 cm: {b.settle_1cm:.2f} / {a.settle_1cm:.2f} s = ' \
                    f'{b.settle_1cm / a.settle_1cm:.2f}'
        note = ''
        if ratio > 3.0:
            note = 'more than "a little more than two times": the ratio of the gains k_e ' \
                   'is 2.5, and Test 2 also starts farther away'
        ratio_claim = Claim(
            'slower_test2', '4.2 Test 2', 'Test 2 converges a little more than 2x slower',
            paper, 'settling time (||e|| < 5 cm) of Test 2 / Test 1 > 2',
            f'{b.settle_5cm:.2f} s / {a.settle_5cm:.2f} s = {ratio:.2f}{extra}',
            'agrees' if ratio > 2.0 else 'disagrees', note)
    rates = []
    reasons = []
    verdict = 'agrees'
    for insp in (t1, t2):
        rate, reason = _late_rate(insp)
        k_e = insp.source.gains.k_e
        if rate is None:
            verdict = 'inconclusive'
            reasons.append(f'{insp.source.name}: {reason}')
            rates.append(f'{insp.source.name}: - (k_e = {k_e:g})')
            continue
        rates.append(f'{insp.source.name}: {rate:.4f} 1/s (k_e = {k_e:g})')
        if abs(rate - k_e) > DECAY_TOLERANCE * k_e and verdict == 'agrees':
            verdict = 'disagrees'
    rate_claim = Claim(
        'decay_rate', '4.2 Test 1/2', 'the late decay rate of ||e|| is about k_e (0.5 vs 0.2)',
        paper, f'least-squares rate of ||e|| after it settles below 5 cm within '
        f'{DECAY_TOLERANCE:.0%} of k_e', '; '.join(rates), verdict, '; '.join(reasons))
    return [ratio_claim, rate_claim]


def _region_claim(b1: dict[str, Any], b2: dict[str, Any]) -> Claim:
    rows1 = {row['key']: row for row in b1['rows']}
    rows2 = {row['key']: row for row in b2['rows']}
    parts, larger = [], {}
    for key, label in (('e0', '||e(t0)||'), ('mu0', '|mu(t0)|')):
        for reading in ('proof', 'printed'):
            v1, v2 = rows1[key][reading], rows2[key][reading]
            larger[(key, reading)] = v2 > v1
            parts.append(f'{label} ({reading}): {v2:.3f} vs {v1:.3f} ({v2 / v1:.2f}x)')
    e0 = all(larger[('e0', r)] for r in ('proof', 'printed'))
    mu0 = all(larger[('mu0', r)] for r in ('proof', 'printed'))
    verdict = 'agrees' if e0 and mu0 else 'partly' if e0 or mu0 else 'disagrees'
    note = ''
    if e0 and not mu0:
        note = ('the position bound (54) grows by more than 2x, as the paper says, but the '
                'orientation bound (55) shrinks in both readings (smaller k_mu makes delta '
                'grow faster with mu0); only the printed 0.98 rad is larger than 0.80')
    return Claim(
        'region_test2', '4.2 Test 2', 'Test 2 has a larger admissible start region',
        '"at the expense of the more than two times larger domain of the initial conditions" '
        '(4.2.2 b); printed bounds 6.56 m, 0.98 rad vs Test 1 2.51 m, 0.80 rad',
        'the e0 (54) and mu0 (55) bounds of Test 2 larger than those of Test 1',
        'Test 2 vs Test 1: ' + '; '.join(parts), verdict, note)


def _below_claim(runs: dict[str, Inspection], bounds: dict[str, dict[str, Any]]) -> Claim:
    parts, notes = [], []
    verdict = 'agrees'
    for name in ('curvilinear', 'straight_test1', 'straight_test2'):
        if name not in runs:
            continue
        r = runs[name].run.result
        rows = {row['key']: row for row in bounds[name]['rows']}
        s = rows['s']['proof']
        max_e, max_mu = float(r.e_norm.max()), float(np.abs(r.mu).max())
        mu_printed, mu_proof = rows['mu0']['printed'], rows['mu0']['proof']
        ok = max_e < s and max_mu < mu_printed
        parts.append(f'{SECTIONS[name]}: max ||e|| {max_e:.3f} < s {s:.3f} m '
                     f"{'yes' if max_e < s else 'NO'}, max |mu| {max_mu:.3f} < {mu_printed:.3f} "
                     f"rad {'yes' if max_mu < mu_printed else 'NO'}")
        if not ok:
            verdict = 'disagrees'
        if max_mu >= mu_proof:
            notes.append(f'{SECTIONS[name]}: |mu| {max_mu:.3f} exceeds the proof bound '
                         f'{mu_proof:.3f} rad (q1 = 2 v_r,max)')
    return Claim(
        'below_bounds', '4.1, 4.2', '||e|| and |mu| stay below their bounds',
        '"the value of the position error two-norm ||e|| is below the bound determined in '
        '(57)"; "|mu(t)| is below the specified bound" (4.1.2, Figure 5)',
        'max ||e|| < s (51) and max |mu| < the (55) bound, q1 = v_r,max reading (the '
        "paper's printed numbers)", '; '.join(parts), verdict,
        ('; '.join(notes) + "; the paper's 0.50 rad is the q1 = v_r,max reading")
        if notes else '')


def _agreement(value: float, printed: float) -> str:
    diff = abs(value - printed)
    if diff <= max(AGREE_ABS, AGREE_REL * abs(printed)):
        return 'agrees'
    if diff <= CLOSE_REL * abs(printed):
        return 'close'
    return 'differs'


def bound_rows(bounds: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Return one row per printed bound number: ours in both readings and the agreement."""
    rows = []
    for name, data in bounds.items():
        printed = PRINTED_BOUNDS.get(name, {})
        for row in data['rows']:
            if row['key'] not in printed:
                continue
            p = printed[row['key']]
            rows.append({'scenario': name, 'key': row['key'], 'label': row['label'],
                         'unit': row['unit'], 'paper': p, 'proof': row['proof'],
                         'printed': row['printed'],
                         'proof_verdict': _agreement(row['proof'], p),
                         'printed_verdict': _agreement(row['printed'], p)})
    return rows


def delta_rows(scenarios: dict[str, Scenario]) -> list[dict[str, Any]]:
    """Return the delta that each printed number implies, to test the printed pairs.

    A pair (e0, mu0) follows from one delta if s / e0 (54), k_e s / (q1 mu0) (55) and
    exp(q2 mu0 / k_mu) (the definition of delta) agree.
    """
    rows = []
    for name, sc in scenarios.items():
        printed = PRINTED_BOUNDS.get(name, {})
        if 'e0' not in printed or 'mu0' not in printed:
            continue
        b = sc.bounds(q1_factor=Q1_PROOF)
        k_e, k_mu = sc.gains.k_e, sc.gains.k_mu
        e0, mu0 = printed['e0'], printed['mu0']
        rows.append({
            'scenario': name, 'paper_e0': e0, 'paper_mu0': mu0,
            'delta_from_e0': b.s / e0,
            'delta_from_mu0_proof': k_e * b.s / (2.0 * sc.envelope.v_r_max * mu0),
            'delta_from_mu0_printed': k_e * b.s / (sc.envelope.v_r_max * mu0),
            'delta_definition': math.exp(b.q2 * mu0 / k_mu)})
    return rows


def _numbers_claim(rows: list[dict[str, Any]], deltas: list[dict[str, Any]]) -> Claim:
    s_ok = all(r['proof_verdict'] == 'agrees' for r in rows if r['key'] == 's')
    mu_rows = {r['scenario']: r for r in rows if r['key'] == 'mu0'}
    printed_mu = [n for n, r in mu_rows.items() if r['printed_verdict'] == 'agrees']
    proof_mu = [n for n, r in mu_rows.items() if r['proof_verdict'] == 'agrees']
    inconsistent = [d['scenario'] for d in deltas if _spread(d) > 0.1]
    counts = {}
    for reading in ('proof', 'printed'):
        verdicts = [r[f'{reading}_verdict'] for r in rows]
        counts[reading] = ', '.join(f'{verdicts.count(v)} {v}' for v in
                                    ('agrees', 'close', 'differs') if verdicts.count(v))
    measured = (f"s agrees in all three ({'yes' if s_ok else 'NO'}); mu0 bound agrees with "
                f"q1 = v_r,max for {', '.join(SECTIONS[n] for n in printed_mu) or 'none'} and "
                f"with "
                f"q1 = 2 v_r,max for {', '.join(SECTIONS[n] for n in proof_mu) or 'none'}; "
                f"of {len(rows)} printed numbers: proof {counts['proof']}; printed "
                f"{counts['printed']}")
    if s_ok and len(printed_mu) == 2 and not proof_mu and inconsistent == ['straight_test2']:
        verdict = 'partly'
    elif s_ok and len(printed_mu) == len(mu_rows):
        verdict = 'agrees'
    else:
        verdict = 'partly' if s_ok else 'disagrees'
    note = ('The printed mu bounds of 4.1 and Test 1 come out only if (55) is evaluated with '
            'q1 = v_r,max, half the q1 = 2 v_r,max that the proof derives (the printed '
            "reading); Test 2's printed pair (6.56 m, 0.98 rad) follows from no single delta "
            '(see the delta table); alpha_max and the e_theta bounds differ by a few '
            'hundredths (the paper does not say over which set it takes alpha_max).')
    return Claim(
        'bound_numbers', '4.1, 4.2', "the bound numbers agree with the paper's",
        's = 2.12, 3.2, 8.0; ||e(t0)|| < 1.71, 2.51, 6.56 m; |mu(t0)| < 0.50, 0.80, 0.98 rad; '
        '|e_theta(t0)| < 0.34, 0.71, 1.02 rad; alpha_max < 0.66 rad (4.1)',
        f'within {AGREE_REL:.0%} (or {AGREE_ABS:g}) agrees, within {CLOSE_REL:.0%} close',
        measured, verdict, note)


def _spread(row: dict[str, Any]) -> float:
    """Return how far apart the deltas of a printed pair are, at best over the readings."""
    best = math.inf
    for reading in ('proof', 'printed'):
        values = [row['delta_from_e0'], row[f'delta_from_mu0_{reading}'],
                  row['delta_definition']]
        best = min(best, (max(values) - min(values)) / min(values))
    return best


def evaluate_claims(runs: dict[str, Inspection],
                    bounds: dict[str, dict[str, Any]] | None = None) -> list[Claim]:
    """Return the claims of Sec. 4, evaluated on the inspected runs (by scenario name)."""
    scenarios = {name: load_scenario(name) for name in SCENARIOS}
    if bounds is None:
        bounds = {name: bounds_data(sc) for name, sc in scenarios.items()}
    claims = [
        _settle_claim('settle_4.1', '4.1', runs['curvilinear'],
                      '"It takes about 8 s before the reference trajectory is successfully '
                      'tracked" (4.1.2)', '5cm', 7.0, 9.0),
        _dip_claim(runs['curvilinear']),
        _settle_claim('settle_test1', '4.2 Test 1', runs['straight_test1'],
                      '"the mobile robot reaches the reference trajectory after approximately '
                      '8 s" (4.2.2 a)', '5cm', 7.0, 9.0),
        *_slower_claims(runs['straight_test1'], runs['straight_test2']),
        _region_claim(bounds['straight_test1'], bounds['straight_test2']),
        _settle_claim('settle_4.3', '4.3', runs['spiral_comparative'],
                      '"the mobile robot reaches the reference trajectory after approximately '
                      '4 s compared to approximately 6 s in [26]" (4.3.2)', '1cm', 3.0, 5.0),
        _below_claim(runs, bounds),
        _numbers_claim(bound_rows({n: bounds[n] for n in PRINTED_BOUNDS}),
                       delta_rows({n: scenarios[n] for n in PRINTED_BOUNDS})),
    ]
    return claims


# ---------------------------------------------------------------------------------------
# Beyond the paper: the laws compared, and the region of attraction measured.

COMPARE_LAWS = {
    'spiral_comparative': ('cascade', 'linear_cascade'),
    'straight_test1': ('cascade', 'kanayama', 'linear_cascade'),
    'straight_test2': ('cascade', 'kanayama', 'linear_cascade'),
}
# The roa sweeps: the default grid, or a small one for --quick (the horizons stay full).
ROA_FULL: dict[str, Any] = {'shape': (64, 64, 32), 'inside': 20_000, 'directions': 8}
ROA_QUICK: dict[str, Any] = {'shape': (10, 10, 4), 'inside': 600, 'directions': 4}


def run_comparisons(out_dir: Path) -> tuple[dict[str, Any], dict[str, dict[str, Path]]]:
    """Run the laws of COMPARE_LAWS on their scenarios (pure simulator); draw the figures."""
    from ..core.comparison import comparison_gains, run_pure
    from .compare import write_comparison_plots

    runs, figures = {}, {}
    for name, laws in COMPARE_LAWS.items():
        sc = load_scenario(name)
        runs[name] = run_pure(sc, comparison_gains(sc, list(laws)))
        paths = write_comparison_plots(runs[name], out_dir / 'figures' / 'compare' / name,
                                       title=f'{SECTIONS[name]} {name}: the laws compared '
                                             '(matched gains)')
        figures[f'compare:{name}'] = paths
    return runs, figures


def run_regions(out_dir: Path, *, quick: bool, say: Callable[[str], None]
                ) -> tuple[dict[str, Any], dict[str, dict[str, Path]]]:
    """Measure the region of attraction of the cascade law for the four scenarios."""
    import os

    from .backend import Backend
    from .roa import run_roa, write_roa_figure

    options = ROA_QUICK if quick else ROA_FULL
    reports, figures = {}, {}
    for name in SCENARIOS:
        sc = load_scenario(name)
        say(f'{name}: measuring the region of attraction ({options["shape"]} grid, '
            f'{options["inside"]} starts inside the analytic region)')
        report = run_roa(sc, sc.gains, shape=options['shape'], inside=options['inside'],
                         directions=options['directions'],
                         backend=Backend(workers=os.cpu_count() or 1, progress=False))
        reports[name] = report
        figures[f'roa:{name}'] = {'slices': write_roa_figure(report, out_dir / 'figures' /
                                                             'roa')}
        say(f'  {name}: {report.data["timing"]["starts"]} starts in '
            f'{report.data["timing"]["sweep_s"]:.1f} s')
    return reports, figures


def _metric(runs: dict[str, Any], law: str, key: str) -> Any:
    return getattr(runs[law].metrics, key)


def _comparative_claim(runs: dict[str, Any]) -> Claim:
    c, lin = (_metric(runs, law, 'ts_1cm') for law in ('cascade', 'linear_cascade'))
    measured = (f'||e|| < 1 cm from {_fmt(c)} (cascade) and {_fmt(lin)} (linear_cascade, '
                f'matched gains {_gain_text(runs["linear_cascade"].gains)})')
    if c is None or lin is None:
        verdict = 'disagrees' if c is None else 'agrees'
    else:
        verdict = 'agrees' if c < lin else 'disagrees'
    return Claim(
        'compare_4.3', '4.3', 'the cascade law reaches the spiral sooner than a cascaded '
        'design that needs persistent excitation',
        '"approximately 4 s compared to approximately 6 s in [26]" (4.3.2); [26] is not '
        'printed, so the linear cascaded law of Panteley et al. (1998) stands in for it',
        'settling time to 1 cm of cascade < that of linear_cascade, same spiral, same start',
        measured, verdict, "a comparison of the same kind as the paper's, not a "
        'reproduction of [26]')


def _straight_claim(t1: dict[str, Any], t2: dict[str, Any]) -> Claim:
    parts, ok = [], True
    for name, runs in (('Test 1', t1), ('Test 2', t2)):
        conv = {law: _metric(runs, law, 'converged') for law in runs}
        final = runs['linear_cascade'].result.e_norm[-1]
        parts.append(f'{name}: cascade {"converges" if conv["cascade"] else "does NOT"}, '
                     f'kanayama {"converges" if conv["kanayama"] else "does NOT"}, '
                     f'linear_cascade {"converges" if conv["linear_cascade"] else "does not"}'
                     f' (||e|| = {final:.3f} m at the end)')
        ok = ok and conv['cascade'] and not conv['linear_cascade']
    return Claim(
        'straight_lines', '1, 4.2', 'on a straight line the cascade law converges where a '
        'cascaded design that needs a persistently exciting omega_r does not',
        'the introduction: cascaded designs [..] need omega_r persistently exciting; the '
        'paper\'s law "tracks straight lines" (Sec. 4.2)',
        'converged (||e|| < 1 cm at the end): cascade yes, linear_cascade no, on both lines',
        '; '.join(parts), 'agrees' if ok else 'disagrees',
        'Kanayama (1990), not a cascaded design, converges on straight lines too')


def _gain_text(gains: Any) -> str:
    return ', '.join(f'{n} = {v:.3g}' for n, v in zip(type(gains).names, gains.values()))


def _guarantee_claim(reports: dict[str, Any]) -> Claim:
    parts, ok, notes = [], True, []
    for name, report in reports.items():
        shares = []
        for key, entry in report.data['readings'].items():
            region = entry['region']
            if not region['starts']:
                continue
            shares.append(f'{key.replace("q1_factor_", "q1 x")}: {region["converged"]}/'
                          f'{region["starts"]}')
            if region['share_converged'] != 1.0 or region['share_run_time_conditions_held'] != 1.0:
                ok = False
                notes.append(f'{name}: {region["failures"][:1]}')
        parts.append(f'{SECTIONS[name]}: ' + ', '.join(shares))
    return Claim(
        'roa_guarantee', '3.2.4', 'every start inside (54) and (55) converges, with '
        '||e|| < s and D > 0 throughout',
        'Theorem: exponential convergence from the region (54), (55) (Sec. 3.2.4)',
        'share of the starts inside the analytic region (grid cells and random starts, both '
        'readings of q1) that converge and keep ||e|| < s, D > 0: 100 %',
        '; '.join(parts), 'agrees' if ok else 'disagrees', '; '.join(notes))


def _larger_claim(t1: dict[str, Any], t2: dict[str, Any]) -> Claim:
    parts = []
    ratios = {}
    for key in ('q1_factor_1', 'q1_factor_2'):
        a, b = t1['readings'][key], t2['readings'][key]
        ratios[key] = b['analytic_volume'] / a['analytic_volume']
        parts.append(f'analytic volume ({key.replace("q1_factor_", "q1 x")}): '
                     f'{b["analytic_volume"]:.1f} vs {a["analytic_volume"]:.1f} '
                     f'({ratios[key]:.2f}x)')
    held = t2['empirical']['held_volume'] / t1['empirical']['held_volume']
    parts.append(f'empirical, converged with ||e|| < s and D > 0 throughout: '
                 f'{t2["empirical"]["held_volume"]:.1f} vs {t1["empirical"]["held_volume"]:.1f}'
                 f' ({held:.2f}x)')
    r1 = float(np.median([ray['largest_held'] for ray in t1['rays']]))
    r2 = float(np.median([ray['largest_held'] for ray in t2['rays']]))
    parts.append(f'held radius along rays (median): {r2:.2f} vs {r1:.2f} m ({r2 / r1:.2f}x)')
    converged_all = all(d['empirical']['reaches_box_edge'] and
                        all(ray['all_converged'] for ray in d['rays']) for d in (t1, t2))
    verdict = 'agrees' if min(*ratios.values(), held) > 2.0 else 'disagrees'
    note = ''
    if converged_all:
        reach1 = t1['rays'][0]['r_max']
        reach2 = t2['rays'][0]['r_max']
        note = ('in the sense of convergence alone neither region is bounded by what was '
                'tested: every start of both boxes converged, and every ray up to '
                f'{reach1:.1f} m (Test 1) and {reach2:.1f} m (Test 2), so "larger" holds for '
                'the guaranteed region and for the set where its run-time conditions hold')
    return Claim(
        'roa_test2_larger', '4.2 Test 2', "Test 2's region of initial conditions is more "
        "than twice Test 1's",
        '"at the expense of the more than two times larger domain of the initial conditions" '
        '(4.2.2 b)',
        'Test 2 / Test 1 > 2 for the analytic volume (both readings) and the measured volume '
        'where convergence with ||e|| < s, D > 0 holds',
        '; '.join(parts), verdict, note)


def evaluate_beyond(comparisons: dict[str, Any], regions: dict[str, Any]) -> list[Claim]:
    """Return the claims of the comparison and region sections."""
    claims = []
    if comparisons:
        claims += [_comparative_claim(comparisons['spiral_comparative']),
                   _straight_claim(comparisons['straight_test1'],
                                   comparisons['straight_test2'])]
    if regions:
        claims += [_guarantee_claim(regions),
                   _larger_claim(regions['straight_test1'].data,
                                 regions['straight_test2'].data)]
    return claims


def _beyond_lines(out_dir: Path, result: ReproduceResult) -> list[str]:
    """Return the report's sections beyond the paper."""
    from .compare import comparison_table

    lines = ['## Beyond the paper', '',
             "The paper's comparative claims, tested with laws the paper does not run: the "
             'laws side by side (`unicycle-tracking compare`, pure simulator, matched gains; '
             'the lockstep stack equals the simulator to 1e-9 m) and the region of '
             'attraction measured (`unicycle-tracking roa`).', '',
             '| # | section | claim | paper | criterion | measured | verdict |',
             '|---|---|---|---|---|---|---|']
    for k, c in enumerate(result.beyond, 1):
        lines.append(f'| B{k} | {_md(c.section)} | {_md(c.claim)} | {_md(c.paper)} | '
                     f'{_md(c.criterion)} | {_md(c.measured)} | **{c.verdict}** |')
    notes = [(k, c) for k, c in enumerate(result.beyond, 1) if c.note]
    if notes:
        lines += ['', 'Notes:', '']
        lines += [f'B{k}. ({c.key}) {c.note}' for k, c in notes]
    if result.comparisons:
        lines += ['', '### The laws compared', '']
        for name, runs in result.comparisons.items():
            lines += [f'#### {SECTIONS[name]}: {name}', '', '```',
                      comparison_table(load_scenario(name), runs, 'pure simulator'), '```',
                      '']
            for fig, path in result.beyond_figures.get(f'compare:{name}', {}).items():
                lines.append(f'![{name} {fig}]({path.relative_to(out_dir).as_posix()})')
            lines.append('')
    if result.roa:
        lines += ['### The region of attraction', '',
                  'Per scenario: the cascade law from a grid of initial errors on a box three '
                  'times the analytic region (all of e_theta0) and from random starts inside '
                  'the analytic region of either reading of q1. Converged: ||e|| < 1 cm at the '
                  "end of a horizon long enough for the box's far corner. Held: converged "
                  'with ||e|| < s and D > 0 at every sample.', '']
        for name, report in result.roa.items():
            lines += [f'#### {SECTIONS[name]}: {name}', '', '```', report.table(), '```', '']
            for fig, path in result.beyond_figures.get(f'roa:{name}', {}).items():
                lines.append(f'![{name} {fig}]({path.relative_to(out_dir).as_posix()})')
            lines.append('')
    return lines


# ---------------------------------------------------------------------------------------
# The report.

def _md(text: str) -> str:
    return text.replace('|', '\\|')


def _num(value: float | None, digits: int = 3) -> str:
    return '-' if value is None else f'{value:.{digits}f}'


def write_report(out_dir: Path, result: ReproduceResult,
                 bounds: dict[str, dict[str, Any]]) -> Path:
    """Write DIR/REPORT.md and DIR/reproduce.json."""
    lines = [
        '# Reproducing Petrov & Kralov (2025), Sec. 4, through the ROS 2 node stack',
        '',
        f"Generated by `unicycle-tracking reproduce{' --quick' if result.quick else ''}` on "
        f"{_dt.datetime.now().isoformat(timespec='seconds')} in {result.total_wall:.1f} s.",
        'Each scenario ran through the node stack (reference_generator, tracking_controller, '
        'kinematic_plant, recorder; one process each) in lockstep sim time, was recorded to '
        '`bags/<scenario>`, and was inspected from its bag: e, mu, alpha and D are recomputed '
        "from the recorded poses with the core, exactly as for a real robot's bag.",
    ]
    if result.quick:
        lines += ['', '**Quick mode**: the runs are shortened (' + ', '.join(
            f'{n} {QUICK_DURATION[n]:g} s' for n in SCENARIOS) + '), so claims about '
            'settling times and decay rates that need longer runs are inconclusive.']
    lines += ['', '## Claims', '',
              '| # | section | claim | paper | criterion | measured | verdict |',
              '|---|---|---|---|---|---|---|']
    for k, c in enumerate(result.claims, 1):
        lines.append(f'| {k} | {_md(c.section)} | {_md(c.claim)} | {_md(c.paper)} | '
                     f'{_md(c.criterion)} | {_md(c.measured)} | **{c.verdict}** |')
    notes = [(k, c) for k, c in enumerate(result.claims, 1) if c.note]
    if notes:
        lines += ['', 'Notes:', '']
        lines += [f'{k}. ({c.key}) {c.note}' for k, c in notes]
    header = ('scenario', 'section', 'recorded', 'steps (missed, re-sent)', 'wall',
              '||e|| < 5 cm', '||e|| < 1 cm', '|e_theta| < 0.01', 'max ||e|| [m]',
              'max |mu| [rad]', 'min D [m/s]', 'peak v [m/s]', 'peak |omega| [rad/s]')
    lines += ['', '## Runs', '', '| ' + ' | '.join(_md(h) for h in header) + ' |',
              '|' + '---|' * len(header)]
    for name, insp in result.inspections.items():
        m, ls = insp.metrics, insp.health.lockstep
        steps = '- (-, -)' if ls is None else \
            f'{ls.distinct_odom_stamps} ({ls.missed_steps}, {ls.duplicate_odom})'
        lines.append(
            f'| {name} | {SECTIONS[name]} | {m.duration:g} s | {steps} | '
            f'{result.wall.get(name, 0.0):.1f} s | {_fmt(m.settle_5cm)} | '
            f'{_fmt(m.settle_1cm)} | {_fmt(m.settle_etheta)} | {m.max_e:.3f} | '
            f'{m.max_mu:.3f} | {m.min_D:.3f} | {m.peak_v:.3f} | {m.peak_omega:.3f} |')
    rows = bound_rows({n: bounds[n] for n in PRINTED_BOUNDS})
    lines += ['', '## Bound numbers', '',
              "Ours with the paper's formulas (q1 = 2 v_r,max, as the proof derives it) and in "
              'the printed reading (q1 = v_r,max), beside the printed values; '
              f'agrees: within {AGREE_REL:.0%} or {AGREE_ABS:g}; close: within '
              f'{CLOSE_REL:.0%}.', '',
              '| scenario | bound | paper | proof | verdict | printed | verdict |',
              '|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f"| {r['scenario']} | {_md(r['label'])} | {r['paper']:.2f} | "
                     f"{r['proof']:.3f} | {r['proof_verdict']} | {r['printed']:.3f} | "
                     f"{r['printed_verdict']} |")
    deltas = delta_rows({n: load_scenario(n) for n in PRINTED_BOUNDS})
    lines += ['', 'Does a printed pair (||e(t0)||, |mu(t0)|) follow from one delta? It does '
              'if s / e0 (54), k_e s / (q1 mu0) (55) and exp(q2 mu0 / k_mu) (the '
              'definition of delta) agree:', '',
              '| scenario | paper e0, mu0 | s / e0 | (55), q1 = 2 v_r,max | (55), q1 = v_r,max '
              '| exp(q2 mu0 / k_mu) |', '|---|---|---|---|---|---|']
    for d in deltas:
        lines.append(f"| {d['scenario']} | {d['paper_e0']:.2f} m, {d['paper_mu0']:.2f} rad | "
                     f"{d['delta_from_e0']:.3f} | {d['delta_from_mu0_proof']:.3f} | "
                     f"{d['delta_from_mu0_printed']:.3f} | {d['delta_definition']:.3f} |")
    lines += ['', 'The bounds as `unicycle-tracking bounds` prints them:', '']
    for name in SCENARIOS:
        lines += ['```', bounds_table(bounds[name]), '```', '']
    lines += ['## Figures', '',
              'Robot green, reference red dashed; bounds dashed red (s of (51), and the (55) '
              'bound in the q1 = v_r,max reading that the paper prints).', '']
    for name, figures in result.figures.items():
        lines += [f'### {SECTIONS[name]}: {name}', '']
        for fig, path in figures.items():
            rel = path.relative_to(out_dir).as_posix()
            lines.append(f'![{name} {fig}]({rel})')
        lines.append('')
    lines += _beyond_lines(out_dir, result)
    lines += ['## Loop health', '']
    for name, insp in result.inspections.items():
        h = insp.health
        lat = h.latency_s
        odom = h.topics.get('/odom')
        lines.append(f"- {name}: {insp.metrics.samples} samples; odom "
                     f"{_num(odom.rate_hz if odom else None, 1)} Hz (sim time); "
                     f"latency p50/p99/max {_num(lat.p50 if lat else None, 4)}/"
                     f"{_num(lat.p99 if lat else None, 4)}/{_num(lat.max if lat else None, 4)}"
                     f" s ({h.latency_clock} clock); dropped "
                     f"{h.controller.dropped if h.controller.dropped is not None else '-'}; "
                     f"warnings: {'; '.join(insp.warnings) or 'none'}")
    report = out_dir / 'REPORT.md'
    report.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    data = {
        'schema_version': 1, 'quick': result.quick, 'total_wall_s': result.total_wall,
        'wall_s': result.wall, 'claims': [asdict(c) for c in result.claims],
        'bound_numbers': rows, 'deltas': deltas,
        'figures': {n: {f: str(p.relative_to(out_dir)) for f, p in figs.items()}
                    for n, figs in result.figures.items()},
        'inspections': {n: i.as_dict() for n, i in result.inspections.items()},
        'beyond': [asdict(c) for c in result.beyond],
        'comparisons': {n: comparison_data(runs) for n, runs in result.comparisons.items()},
        'roa': {n: report.data for n, report in result.roa.items()},
        'beyond_figures': {n: {f: str(p.relative_to(out_dir)) for f, p in figs.items()}
                           for n, figs in result.beyond_figures.items()},
    }
    (out_dir / 'reproduce.json').write_text(dumps(data) + '\n',
                                            encoding='utf-8')
    return report


def reproduce(out_dir: str | Path, *, quick: bool = False, jobs: int | None = None,
              progress: Callable[[str], None] | None = None,
              beyond: bool = True) -> ReproduceResult:
    """Run, inspect and draw the four scenarios; write DIR/REPORT.md; return the result.

    jobs runs are made at a time, each in a process of its own (default: all four with
    --quick, whose runs are mostly start-up, else 2); the orchestrator's output of each run
    is in DIR/logs/<scenario>.txt. progress receives one line per step. beyond: also the
    sections beyond the paper (the laws compared, the regions of attraction).
    """
    from .plots import plot_run

    say = progress or (lambda line: None)
    out = Path(out_dir)
    bags = out / 'bags'
    if bags.exists() and any(bags.iterdir()):
        raise ReproduceError(f'{out}: holds bags of an earlier reproduction; give another '
                             f'--out or remove {bags}')
    try:
        for folder in (bags, out / 'figures', out / 'logs'):
            folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReproduceError(f'{out}: cannot create the folder: {exc.strerror}') from None
    if jobs is None:
        jobs = len(SCENARIOS) if quick else 2
    durations = QUICK_DURATION if quick else FULL_DURATION
    scenarios = {name: load_scenario(name) for name in SCENARIOS}
    bounds = {name: bounds_data(sc) for name, sc in scenarios.items()}
    result = ReproduceResult(out_dir=out, report=out / 'REPORT.md', claims=[],
                             inspections={}, figures={}, quick=quick)
    started = time.monotonic()
    runs = _run_all(list(SCENARIOS), bags.resolve(), durations, out / 'logs', jobs, say)
    for name in SCENARIOS:
        bag, result.wall[name] = runs[name]
        insp = inspect_bag(bag)
        result.inspections[name] = insp
        rows = {row['key']: row for row in bounds[name]['rows']}
        written = plot_run(insp.run.result, out / 'figures' / name, title=insp.title,
                           s=rows['s']['printed'], mu_bound=rows['mu0']['printed'])
        result.figures[name] = {fig: path for fig, (path, _) in written.items()}
        m = insp.metrics
        say(f'{name}: {m.samples} samples over {m.duration:g} s; ||e|| < 5 cm from '
            f'{_fmt(m.settle_5cm)}, < 1 cm from {_fmt(m.settle_1cm)}')
    result.claims = evaluate_claims(result.inspections, bounds)
    if beyond:
        say('the laws compared (pure simulator)')
        result.comparisons, figures = run_comparisons(out)
        result.beyond_figures.update(figures)
        result.roa, figures = run_regions(out, quick=quick, say=say)
        result.beyond_figures.update(figures)
        result.beyond = evaluate_beyond(result.comparisons, result.roa)
    result.total_wall = time.monotonic() - started
    write_report(out, result, bounds)
    return result


def summary_lines(result: ReproduceResult) -> list[str]:
    """Return one line per claim, for the command line."""
    claims = [*result.claims, *result.beyond]
    width = max(len(c.key) for c in claims)
    lines = [f'  {c.verdict:<12} {c.key:<{width}}  {c.measured}' for c in claims]
    return lines + [f'wrote {result.report} ({result.total_wall:.1f} s)']
