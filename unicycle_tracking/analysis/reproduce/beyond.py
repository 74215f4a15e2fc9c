"""Beyond the paper: the laws compared, and the region of attraction measured, as claims."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np

from ...core.params.scenario import load_scenario
from ..text import when
from .result import SCENARIOS, SECTIONS, Claim

__all__ = ['COMPARE_LAWS', 'ROA_FULL', 'ROA_QUICK', 'evaluate_beyond', 'run_comparisons',
           'run_regions']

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
    from ...core.study.comparison import comparison_gains, run_pure
    from ..compare import write_comparison_plots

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

    from ..backend import Backend
    from ..roa import run_roa, write_roa_figure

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
    measured = (f'||e|| < 1 cm from {when(c)} (cascade) and {when(lin)} (linear_cascade, '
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

