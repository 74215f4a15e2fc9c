"""Plain-text and JSON summaries of bounds and runs, shared by the CLI commands."""

from __future__ import annotations

from typing import Any

from ..core.law.bounds import Q1_PRINTED, Q1_PROOF, BoundReport, StartCheck, check_start
from ..core.params.scenario import Scenario
from ..core.sim.pure import control
from ..core.study.metrics import TrackingMetrics
from ..core.study.paper import PRINTED_BOUNDS
from .text import num

__all__ = ['bounds_data', 'bounds_table', 'metrics_lines', 'start_check']


def start_check(scenario: Scenario, bounds: BoundReport) -> StartCheck:
    """Check the scenario's start state against the start conditions of `bounds`."""
    start = scenario.start
    _, out = control(scenario.profile, scenario.gains, 0.0, start.x, start.y, start.theta)
    return check_start(bounds, out.e_x, out.e_y, out.e_theta, out.mu)


_ROWS = (
    ('s', 's (51): ||e(t)|| <', 'm', None),
    ('e0', '||e(t0)|| < (54)', 'm', 'e0_norm'),
    ('mu0', '|mu(t0)| < (55)', 'rad', 'mu0'),
    ('alpha_max', 'alpha_max', 'rad', None),
    ('e_theta0', '|e_theta(t0)| <', 'rad', 'e_theta0'),
)
_FIELDS = {'s': 's', 'e0': 'e0_bound', 'mu0': 'mu0_bound', 'alpha_max': 'alpha_max',
           'e_theta0': 'e_theta0_bound'}
_OK = {'e0': 'e0_ok', 'mu0': 'mu0_ok', 'e_theta0': 'e_theta0_ok'}


def bounds_data(scenario: Scenario) -> dict[str, Any]:
    """Return the bounds of a scenario in both readings, the paper's numbers and the checks."""
    readings = {'proof': scenario.bounds(q1_factor=Q1_PROOF),
                'printed': scenario.bounds(q1_factor=Q1_PRINTED)}
    checks = {name: start_check(scenario, report) for name, report in readings.items()}
    printed = PRINTED_BOUNDS.get(scenario.name, {})
    rows = []
    for key, label, unit, start_field in _ROWS:
        row: dict[str, Any] = {'key': key, 'label': label, 'unit': unit, 'paper': printed.get(key)}
        for name, report in readings.items():
            row[name] = getattr(report, _FIELDS[key])
            if key in _OK:
                row[f'{name}_ok'] = getattr(checks[name], _OK[key])
        row['start'] = abs(getattr(checks['proof'], start_field)) if start_field else None
        rows.append(row)
    return {
        'scenario': scenario.name,
        'source': scenario.source,
        'gains': {'k_e': scenario.gains.k_e, 'k_mu': scenario.gains.k_mu},
        'envelope': {'v_r_min': scenario.envelope.v_r_min,
                     'v_r_max': scenario.envelope.v_r_max,
                     'omega_r_max': scenario.envelope.omega_r_max},
        'design_condition_k_mu_gt_k_e_over_2': scenario.gains.satisfies_design_condition,
        'rows': rows,
        'start_ok': {name: check.ok for name, check in checks.items()},
    }


def bounds_table(data: dict[str, Any]) -> str:
    """Format bounds_data() as a table for people."""
    env = data['envelope']
    lines = [
        f"bounds of Sec. 3.2.4 for {data['scenario']} ({data['source']})",
        f"  gains k_e = {data['gains']['k_e']:g}, k_mu = {data['gains']['k_mu']:g}; envelope "
        f"v_r in [{env['v_r_min']:.4g}, {env['v_r_max']:.4g}] m/s, "
        f"|omega_r| <= {env['omega_r_max']:.4g} rad/s",
        '',
        f"  {'bound':<22} {'proof':>8} {'printed':>9} {'paper':>7} {'start':>7}   start ok "
        '(proof / printed)',
    ]

    def verdict(row: dict[str, Any], name: str) -> str:
        if row[f'{name}_ok']:
            return 'yes'
        # |e_theta(t0)| < 2 mu-bound - alpha_max with a bound <= 0: no start satisfies it.
        return 'NO (empty)' if row['key'] == 'e_theta0' and row[name] <= 0.0 else 'NO'

    for row in data['rows']:
        ok = ''
        if 'proof_ok' in row:
            ok = f"{verdict(row, 'proof')} / {verdict(row, 'printed')}"
        # One space between columns at least: a long number never runs into the next.
        lines.append(
            f"  {row['label']:<22} {num(row['proof']):>8} {num(row['printed']):>9}"
            f" {num(row['paper'], '.2f'):>7} {num(row['start']):>7}   {ok}")
    lines += [
        '',
        '  proof: q1 = 2 v_r_max as the proof derives it; printed: q1 = v_r_max, the only',
        "  reading that reproduces the paper's printed mu bounds of Sec. 4.1 and Test 1.",
        "  Test 2's printed pair (6.56 m, 0.98 rad) follows from no single delta.",
        '  alpha_max = max |atan2(N, D)| over the box |e_x|, |e_y| < e0 bound / sqrt(2),',
        '  as in Sec. 4.',
    ]
    empty = [name for name in ('proof', 'printed')
             for row in data['rows'] if row['key'] == 'e_theta0' and row[name] <= 0.0]
    if empty:
        lines.append(f"  The e_theta(t0) condition is empty ({' and '.join(empty)}): "
                     '2 mu-bound < alpha_max, so the bounds')
        lines.append('  guarantee no start for these gains and this envelope, not even e = 0.')
    if not data['design_condition_k_mu_gt_k_e_over_2']:
        lines.append('  WARNING: k_mu <= k_e / 2 violates the design condition of the paper.')
    return '\n'.join(lines)


def metrics_lines(metrics: TrackingMetrics) -> list[str]:
    """Return the one-screen summary of a run."""
    def when(value: float | None) -> str:
        return 'never' if value is None else f'{value:.2f} s'

    if metrics.within_s is None:
        s_text = 'no bound s'
    else:
        s_text = f"||e|| < s = {metrics.s:.3f} m {'held' if metrics.within_s else 'VIOLATED'}"
    lines = [
        f'  samples {metrics.samples}, duration {metrics.duration:.2f} s',
        f'  ||e|| < 5 cm from {when(metrics.settle_5cm)}, < 1 cm from '
        f'{when(metrics.settle_1cm)}; |e_theta| < 0.01 rad from {when(metrics.settle_etheta)}',
        f'  max ||e|| {metrics.max_e:.4f} m, max |mu| {metrics.max_mu:.4f} rad, '
        f'min D {metrics.min_D:.4f} m/s',
        f'  peak v {metrics.peak_v:.3f} m/s, peak |omega| {metrics.peak_omega:.3f} rad/s, '
        f'IAE {metrics.iae:.4f} m s',
        f"  bounds: {s_text}; D > 0 {'held' if metrics.d_positive else 'VIOLATED'}",
    ]
    if metrics.first_violation is not None:
        v = metrics.first_violation
        lines.append(f'  first violation: {v.condition} fails at t = {v.t:.2f} s '
                     f'(value {v.value:.4g})')
    return lines
