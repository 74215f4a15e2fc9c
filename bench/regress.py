"""The regression check: the key figures of a run against the committed bench/results.json.

A figure regresses when it is more than 30 % worse than the committed one (a rate below
0.7 x, a time or ratio-to-floor above 1.3 x). The check runs only against results from the
same machine kind (CPU model and core count): figures from another machine say nothing
about this code. It is a loud warning from `make bench` (stderr and results.json's
`regressions`), never a failure and never part of CI: this VM's figures swing with its
neighbours, and the host speed (the calibration loop) is printed beside the verdict so that
a slow host is not mistaken for slow code.

The committed file is read from git (`git show HEAD:bench/results.json`), so a run compares
against what is committed even after an earlier run rewrote the working copy; outside a git
checkout the file on disk is used.
"""

from __future__ import annotations

import json
from pathlib import Path
import re
import subprocess
from typing import Any

THRESHOLD = 0.30
HIGHER, LOWER = 'higher is better', 'lower is better'

# (label, path in results['sections'], direction). A path missing on either side is skipped.
FIGURES: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ('core: cascade_law µs per call', ('core', 'law', 'cascade_law_us', 'median'), LOWER),
    ('core: simulate_sampled steps/s', ('core', 'simulator', 'steps_per_s', 'median'), HIGHER),
    ('core: batch N = 1e4 float64 steps/s',
     ('core', 'batch', 'sizes', '10000', 'float64', 'steps_per_s', 'median'), HIGHER),
    ('latency one process: p50 µs', ('latency', 'inproc', 'node', 'p50_us'), LOWER),
    ('latency one process: p50 ÷ raw floor', ('latency', 'inproc', 'ratio_p50'), LOWER),
    ('latency across processes: p50 µs', ('latency', 'processes', 'node', 'p50_us'), LOWER),
    ('latency across processes: p50 ÷ raw floor', ('latency', 'processes', 'ratio_p50'),
     LOWER),
    ('lockstep one process: stack steps/s',
     ('lockstep', 'inproc', 'stack', 'steps_per_s', 'median'), HIGHER),
    ('lockstep one process: stack CPU µs per step',
     ('lockstep', 'inproc', 'stack', 'cpu_us_per_step', 'median'), LOWER),
    ('lockstep one process: stack ÷ floor with the same outputs',
     ('lockstep', 'inproc', 'ratio_to_floor_outputs', 'of_medians'), HIGHER),
    ('lockstep one process: stack ÷ same-flow floor',
     ('lockstep', 'inproc', 'ratio_to_floor', 'of_medians'), HIGHER),
    ('lockstep three processes: stack steps/s',
     ('lockstep', 'processes', 'stack', 'steps_per_s', 'median'), HIGHER),
    # The minima too: a slow mode one run in four leaves the median where it was.
    ('lockstep one process: slowest repetition, steps/s',
     ('lockstep', 'inproc', 'stack', 'steps_per_s', 'min'), HIGHER),
    ('lockstep three processes: slowest repetition, steps/s',
     ('lockstep', 'processes', 'stack', 'steps_per_s', 'min'), HIGHER),
    ('lockstep three processes: CPU µs per step',
     ('lockstep', 'processes', 'stack', 'cpu_us_per_step', 'median'), LOWER),
    ('lockstep three processes: stack ÷ floor with the same outputs',
     ('lockstep', 'processes', 'ratio_to_floor_outputs', 'of_medians'), HIGHER),
    ('profile: controller µs per step (probes)',
     ('profile', 'probes', 'controller_us_per_step'), LOWER),
    ('freerun 500 Hz: CPU % of the three nodes',
     ('freerun', '500hz', 'cpu_percent_total'), LOWER),
    ('recorder: highest rate without drops',
     ('recorder', 'rate', 'highest_level_without_drops'), HIGHER),
)


def machine_kind(results: dict[str, Any]) -> tuple[str, int]:
    """Return what makes two runs comparable: the CPU model and the core count.

    The model's nominal frequency suffix (' @ 2.00GHz') is left out: the same VM type reports
    it on some hosts and not on others, and the host's actual speed is what the calibration
    loop records.
    """
    m = results.get('machine', {})
    model = re.sub(r'\s*@\s*[\d.]+\s*[GM]Hz\s*$', '', str(m.get('cpu_model')))
    return model, int(m.get('cores') or 0)


def committed(path: Path, root: Path) -> dict[str, Any] | None:
    """Return the committed results (git HEAD, else the file on disk), or None."""
    rel = path.relative_to(root).as_posix()
    try:
        done = subprocess.run(['git', 'show', f'HEAD:{rel}'], cwd=root, capture_output=True,
                              timeout=20)
        if done.returncode == 0:
            result: dict[str, Any] = json.loads(done.stdout)
            return result
    except (OSError, subprocess.TimeoutExpired, ValueError):
        pass
    try:
        result = json.loads(path.read_text(encoding='utf-8'))
        return result
    except (OSError, ValueError):
        return None


def _get(sections: dict[str, Any], path: tuple[str, ...]) -> float | None:
    node: Any = sections
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    if isinstance(node, bool) or not isinstance(node, (int, float)) or node != node:
        return None
    return float(node)


def compare(new: dict[str, Any], old: dict[str, Any] | None) -> dict[str, Any]:
    """Return the check's verdict: every compared figure, and the regressions among them."""
    if old is None:
        return {'checked': False, 'reason': 'no committed bench/results.json'}
    if machine_kind(new) != machine_kind(old):
        return {'checked': False,
                'reason': f'different machine kind: committed {machine_kind(old)}, '
                          f'this {machine_kind(new)}'}
    figures = []
    for label, path, direction in FIGURES:
        now, then = _get(new['sections'], path), _get(old.get('sections', {}), path)
        if now is None or then is None or then == 0.0:
            continue
        change = now / then - 1.0
        worse = -change if direction == HIGHER else change
        figures.append({'figure': label, 'committed': then, 'now': now,
                        'change': change, 'direction': direction,
                        'regressed': worse > THRESHOLD})
    calib_old = list(old.get('section_calibration_us', {}).values())
    calib_new = list(new.get('section_calibration_us', {}).values())
    host = (min(calib_new) / min(calib_old)) if calib_old and calib_new else None
    return {'checked': True, 'against': old.get('started'), 'suite_committed': old.get('suite'),
            'threshold': THRESHOLD, 'host_speed_ratio': host, 'figures': figures,
            'regressed': [f['figure'] for f in figures if f['regressed']]}


def warning(verdict: dict[str, Any]) -> str:
    """Return the loud warning for a verdict with regressions ('' when there are none)."""
    if not verdict.get('checked') or not verdict['regressed']:
        return ''
    rule = '!' * 78
    lines = [rule, f'bench: WARNING: {len(verdict["regressed"])} figure(s) regressed by more '
             f'than {THRESHOLD:.0%} against the committed bench/results.json',
             f'  (committed run of {verdict["against"]}, {verdict["suite_committed"]} suite; '
             'same machine kind)']
    for f in verdict['figures']:
        if f['regressed']:
            lines.append(f'  {f["figure"]}: {f["committed"]:.4g} -> {f["now"]:.4g} '
                         f'({f["change"]:+.0%}; {f["direction"]})')
    host = verdict['host_speed_ratio']
    if host is not None:
        lines.append(f'  host speed: the calibration loop took {host:.2f} x its committed time'
                     + (' (the host is slower now: part of this may be the host)'
                        if host > 1.15 else ''))
    lines.append('  check the load (results.json: machine, section_cpu) and re-run before '
                 'believing it.')
    lines.append(rule)
    return '\n'.join(lines)
