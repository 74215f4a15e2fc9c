"""The claims of the paper's Sec. 4, evaluated on the inspected runs and the bound numbers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...core.law.bounds import Q1_PROOF
from ...core.params.scenario import Scenario, load_scenario
from ...core.study.metrics import decay_rate
from ...core.study.paper import PRINTED_BOUNDS
from ..inspection import Inspection
from ..report import bounds_data
from ..text import when
from .result import SCENARIOS, SECTIONS, Claim

__all__ = ['AGREE_ABS', 'AGREE_REL', 'CLOSE_REL', 'DECAY_TOLERANCE', 'bound_rows', 'delta_rows',
           'evaluate_claims']

# A printed bound (two decimals) agrees within 2 % (or 0.01), is close within 5 %.
AGREE_REL, AGREE_ABS, CLOSE_REL = 0.02, 0.01, 0.05
DECAY_TOLERANCE = 0.10


def _settle_claim(key: str, section: str, insp: Inspection, paper: str, which: str,
                  lo: float, hi: float) -> Claim:
    tr = insp.metrics
    value = tr.settle_5cm if which == '5cm' else tr.settle_1cm
    limit = '5 cm' if which == '5cm' else '1 cm'
    measured = (f'||e|| < 5 cm from {when(tr.settle_5cm)}, < 1 cm from {when(tr.settle_1cm)} '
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
            f'Test 1 settles at {when(a.settle_5cm)}, Test 2 at {when(b.settle_5cm)}',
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

