"""The inspection's table for people, formatted from its JSON (docs/inspect_json.md)."""

from __future__ import annotations

from typing import Any

from ..goal_log import goal_lines
from ..text import num, verdict, when

__all__ = ['format_table']


def _end_line(end: dict[str, Any]) -> str:
    line = f"end       the reference ended at t = {end['reference_end_t']:.2f} s"
    if end.get('stopped_before_end_t') is not None:
        line += (f"; the run was stopped before: the last command, zero, at "
                 f"t = {end['stopped_before_end_t']:.3f} s")
    if not end['odom_after_end']:
        return line + ' (no odometry after it)'
    if end['stop_t'] is not None:
        line += (f"; zero commanded at t = {end['stop_t']:.3f} s "
                 f"({end['stop_delay_s'] * 1e3:.0f} ms later)")
    else:
        line += '; NO zero command after it'
    if end['driving_after_end']:
        line += f" ({end['driving_after_end']} non-zero commands after it)"
    if end.get('turning_after_end'):
        line += f"; it turned in place to the final heading ({end['turning_after_end']} commands)"
    return line + f"; the robot moved {end['moved_after_end_m']:.3f} m after the end (odometry)"


_TOPIC_SOURCES = {'run.json': 'from run.json', 'by type': 'found by type in the bag',
                  'defaults': 'the defaults', 'arguments': 'as given'}


def format_table(data: dict[str, Any]) -> str:
    """Format the JSON of an inspection as a compact table."""
    g, tr, b, h = data['gains'], data['tracking'], data['bounds'], data['health']
    timing = ''
    if data['dt'] is not None:
        timing = f", dt = {data['dt']:g} s, duration {data['duration']:g} s"
    lines = [
        f"bag       {data['bag']}",
        f"scenario  {data['scenario'] or '-'}: k_e = {g['k_e']:g}, k_mu = {g['k_mu']:g} "
        f"(from {data['gains_source']})",
        f"mode      {data['mode'] or 'unknown'}{timing}",
        f"topics    odom {data['topics_used']['odom']}, reference "
        f"{data['topics_used']['reference']}, cmd_vel {data['topics_used']['cmd_vel']} "
        f"({_TOPIC_SOURCES.get(data['topics_source'].split(' + ')[0], '?')}"
        f"{'; flags replaced some' if ' + ' in data['topics_source'] else ''})",
        '',
        'tracking (e, mu, alpha, D recomputed from the poses with the core)',
        f"  samples {tr['samples']}, {tr['duration']:.2f} s",
        f"  ||e|| < 5 cm from {when(tr['settle_5cm'])}, < 1 cm from "
        f"{when(tr['settle_1cm'])}; |e_theta| < 0.01 rad from {when(tr['settle_etheta'])}",
        f"  max ||e|| {num(tr['max_e'], '.4f', 'm')}; IAE {num(tr['iae'], '.4f', 'm s')}, "
        f"ISE {num(tr['ise'], '.4f', 'm^2 s')}",
        f"  max |mu| {num(tr['max_mu'], '.4f', 'rad')}, min D {num(tr['min_D'], '.4f', 'm/s')}",
        f"  peak v {num(tr['peak_v'], '.3f', 'm/s')}, peak |omega| "
        f"{num(tr['peak_omega'], '.3f', 'rad/s')}, effort {num(tr['effort'], '.3f')} "
        '(int v^2 + omega^2 dt)',
        '',
        'bounds',
    ]
    if b['s'] is None:
        lines.append('  no envelope: no bound s')
    else:
        lines.append(f"  (51) ||e|| < s = {b['s']:.3f} m: "
                     f"{'held' if b['within_s'] else 'VIOLATED'}; D > 0: "
                     f"{'held' if b['d_positive'] else 'VIOLATED'}")
    v = b['first_violation']
    lines.append('  first violation: none' if v is None else
                 f"  first violation: {v['condition']} fails at t = {v['t']:.2f} s "
                 f"(value {num(v['value'], '.4g')})")
    start = b['start']
    if start is not None:
        lines.append(f"  start: ||e(t0)|| {start['e0_norm']:.3f} m, |mu(t0)| "
                     f"{abs(start['mu0']):.3f} rad, |e_theta(t0)| {abs(start['e_theta0']):.3f} "
                     f'rad (envelope from {data["envelope_source"]})')
        for name, label in (('printed', 'q1 = v_r,max (default)'),
                            ('proof', 'q1 = 2 v_r,max (the proof)')):
            r = start['readings'][name]
            lines.append(
                f"    {label:<26} (54) < {r['e0_bound']:.3f} {verdict(r['e0_ok'])}, "
                f"(55) < {r['mu0_bound']:.3f} {verdict(r['mu0_ok'])}, "
                + (f"e_theta < {r['e_theta0_bound']:.3f} {verdict(r['e_theta0_ok'])}"
                   if r['e_theta0_bound'] > 0.0 else 'e_theta: empty (no start satisfies it)'))
    # Columns as wide as the longest name (at least 20 and 36), so that none runs into the next.
    width = max([20, *(len(topic) + 2 for topic in h['topics'])])
    type_width = max([36, *(len(t['type'] or '-') + 2 for t in h['topics'].values())])
    lines += ['', 'loop health (receipt times of the recorder'
              + (', on the sim clock, which it receives in bursts: a gap here is the '
                 "recorder's, missed steps are counted below)" if data['mode'] == 'lockstep'
                 else ')'),
              f"  {'topic':<{width}}{'type':<{type_width}}{'count':>7}{'rate Hz':>9}"
              f"{'max gap s':>11}{'gaps':>6}"]
    for topic, t in h['topics'].items():
        lines.append(f"  {topic:<{width}}{t['type'] or '-':<{type_width}}{t['count']:>7}"
                     f"{num(t['rate_hz'], '.1f'):>9}{num(t['max_gap_s'], '.3f'):>11}"
                     f"{t['gaps']:>6}")
    ls = h['lockstep']
    if ls is not None:
        lines.append(f"  lockstep: {ls['distinct_odom_stamps']} of {ls['expected_samples']} "
                     f"steps recorded, {ls['missed_steps']} missed, {ls['duplicate_odom']} "
                     're-sent')
    lat = h['latency_s']
    if lat is not None:
        lines.append(f"  control latency ({h['latency_clock']} clock, receipt of cmd_vel minus "
                     f"odom): p50 {lat['p50'] * 1e3:.2f} ms, p99 {lat['p99'] * 1e3:.2f} ms, "
                     f"max {lat['max'] * 1e3:.2f} ms over {lat['count']}")
    c = h['controller']
    lines.append(f"  skipped: {h['odom_non_finite']} non-finite poses, "
                 f"{h['missing_reference']} without reference, {h['cmd_vel_unmatched']} "
                 'without command')
    if h['odom_before_reference'] or h['odom_after_reference']:
        lines.append(f"  not tracked: {h['odom_before_reference']} odometry samples before the "
                     f"trajectory started, {h['odom_after_reference']} after it ended")
    if c['dropped'] is not None:
        reasons = ', '.join(f'{k} {n}' for k, n in c['dropped_by_reason'].items() if n)
        lines.append(f"  controller reported {c['dropped']} dropped inputs "
                     f"({c['non_finite']} non-finite){'; ' + reasons if reasons else ''}")
    end = data.get('end')
    if end is not None:
        lines += ['', _end_line(end)]
    if data.get('goals'):
        lines += ['', *goal_lines(data['goals'])]
    for warning in data['warnings']:
        lines.append(f'warning: {warning}')
    for path in data.get('outputs', {}).get('plots', {}).values():
        lines.append(f'wrote {path}')
    if 'csv' in data.get('outputs', {}):
        lines.append(f"wrote {data['outputs']['csv']}")
    return '\n'.join(lines)
