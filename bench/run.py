"""The benchmark suite: `make bench` (under 5 minutes) or `make bench-quick` (under 60 s).

    python bench/run.py [--quick]
                        [--only core,latency,lockstep,profile,ablation,freerun,recorder,roa,tune]
                        [--no-readme] [--keep]

Writes bench/results.json (bench/results-quick.json with --quick; with --only, which runs
some sections, bench/results-partial.json) with the machine, the software versions and every
figure, prints the results table, and (complete full runs only, unless --no-readme) replaces
the table between `<!-- bench:begin -->` and `<!-- bench:end -->` in bench/README.md. It
warns loudly when a key figure is more than 30 % worse than in the committed
bench/results.json of the same machine kind (bench/regress.py). Figures are medians over
repetitions with their range; ratios are measured against floors run in the same
invocation, interleaved. See bench/README.md.
"""

from __future__ import annotations

import argparse
from datetime import datetime, timezone
import json
import os
from pathlib import Path
import shutil
import sys
import tempfile
import time
import traceback
from typing import Any, Callable

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import ablation, core, freerun, hotpath, latency, lockstep, recording  # noqa: E402
from bench import regress, roa, tune  # noqa: E402
from bench.common import (  # noqa: E402
    DEADLINE, ROOT, calibration_us, cpu_counters, cpu_share, machine)

SECTIONS: dict[str, tuple[Callable[[bool, Path], dict[str, Any]],
                          Callable[[dict[str, Any]], list[tuple[str, str, str]]]]] = {
    'core': (lambda quick, work: core.measure(quick), core.rows),
    'latency': (latency.measure, latency.rows),
    'lockstep': (lockstep.measure, lockstep.rows),
    'profile': (hotpath.measure, hotpath.rows),
    'ablation': (ablation.measure, ablation.rows),
    'freerun': (freerun.measure, freerun.rows),
    'recorder': (recording.measure, recording.rows),
    'roa': (lambda quick, work: roa.measure(quick), roa.rows),
    'tune': (lambda quick, work: tune.measure(quick), tune.rows),
}
# Evidence, not targets: left out of --quick to keep it under a minute.
FULL_ONLY = {'ablation'}
BEGIN, END = '<!-- bench:begin -->', '<!-- bench:end -->'
RESULTS = ROOT / 'bench' / 'results.json'
QUICK_RESULTS = ROOT / 'bench' / 'results-quick.json'
PARTIAL_RESULTS = ROOT / 'bench' / 'results-partial.json'
README = ROOT / 'bench' / 'README.md'


def table(results: dict[str, Any], quick_wall: float | None) -> str:
    """Return the markdown results table (with a line on the machine and the run)."""
    m = results['machine']
    calib = list(results['section_calibration_us'].values()) or [float('nan')]
    lines = [
        f'Measured {results["finished"][:16].replace("T", " ")} UTC on {m["cpu_model"]}, '
        f'{m["cores"]} cores, {m["memory_gib"]} GiB; Python {m["python"]}, numpy '
        f'{m["numpy"]}, rclpy {m["rclpy"]}, {m["rmw"].split()[0]} (Fast DDS {m["fastrtps"]}). '
        + (f'Full run {results["wall_s"]:.0f} s' if results['suite'] == 'full'
           else f'Quick run {results["wall_s"]:.0f} s')
        + (f', quick run {quick_wall:.0f} s'
           if quick_wall is not None and results['suite'] == 'full' else '')
        + f'; load average before/after {m["load_average_at_start"][0]:.2f} / '
        f'{results["load_average_at_end"][0]:.2f}, CPU steal '
        f'{results["machine_cpu_during_run"]["steal_percent"]:.1f} %; a fixed Python loop '
        f'took {min(calib):.0f}–{max(calib):.0f} µs at the starts of the sections (host '
        'speed). Values: median (min–max) over repetitions.',
        '',
        '| figure | value | target |',
        '|---|---|---|',
    ]
    for name in SECTIONS:
        section = results['sections'].get(name)
        if section is None:
            continue
        if 'error' in section:
            lines.append(f'| {name} | failed: {section["error"].splitlines()[0][:120]} | |')
            continue
        for figure, value, target in SECTIONS[name][1](section):
            lines.append(f'| {figure} | {value} | {target} |')
    return '\n'.join(lines)


def update_readme(text: str) -> bool:
    """Replace the table between the markers in bench/README.md; warn, skip if they are absent."""
    try:
        readme = README.read_text(encoding='utf-8')
    except OSError as exc:
        print(f'bench: warning: cannot read {README}: {exc}; README not updated',
              file=sys.stderr)
        return False
    begin, end = readme.find(BEGIN), readme.find(END)
    if begin < 0 or end < begin:
        print(f'bench: warning: {README.name} has no {BEGIN} ... {END} markers; '
              'README not updated', file=sys.stderr)
        return False
    new = readme[:begin + len(BEGIN)] + '\n' + text + '\n' + readme[end:]
    if new != readme:
        tmp = README.with_name(README.name + '.bench-tmp')
        tmp.write_text(new, encoding='utf-8')
        tmp.replace(README)
    return True


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='the < 60 s version')
    parser.add_argument('--only', default='', help='comma-separated sections: '
                        + ', '.join(SECTIONS))
    parser.add_argument('--no-readme', action='store_true', help='do not touch bench/README.md')
    parser.add_argument('--keep', action='store_true', help='keep the work directory (logs)')
    args = parser.parse_args()
    only = [s for s in args.only.split(',') if s] or [
        s for s in SECTIONS if not (args.quick and s in FULL_ONLY)]
    unknown = [s for s in only if s not in SECTIONS]
    if unknown:
        parser.error(f'unknown section(s): {", ".join(unknown)}')
    work = Path(tempfile.mkdtemp(prefix='unicycle-bench-'))
    started = time.monotonic()
    # Optional evidence (the processes ablation, the recording floor) is skipped when the
    # suite runs late, so that it stays within its 5 minutes (1 minute with --quick).
    DEADLINE[0] = started + (55.0 if args.quick else 285.0)
    results: dict[str, Any] = {
        'suite': 'quick' if args.quick else 'full',
        'started': datetime.now(timezone.utc).isoformat(timespec='seconds'),
        'machine': machine(), 'sections': {}, 'section_wall_s': {}, 'section_cpu': {},
        'section_calibration_us': {}}
    print(f'bench: {results["suite"]} run, sections {", ".join(only)}; logs in {work}',
          flush=True)
    failed = False
    run_cpu = cpu_counters()
    for name in only:
        results['section_calibration_us'][name] = round(calibration_us(), 1)
        t0 = time.monotonic()
        cpu0 = cpu_counters()
        print(f'bench: {name} ...', flush=True)
        try:
            results['sections'][name] = SECTIONS[name][0](args.quick, work)
        except Exception:  # a failed section is reported, the others still run
            failed = True
            results['sections'][name] = {'error': traceback.format_exc()}
            print(f'bench: {name} failed:\n{traceback.format_exc()}', file=sys.stderr)
        results['section_wall_s'][name] = round(time.monotonic() - t0, 1)
        # The whole machine's load meanwhile (ours included): evidence of neighbours.
        results['section_cpu'][name] = cpu_share(cpu0, cpu_counters())
        print(f'bench: {name} done in {results["section_wall_s"][name]:.0f} s', flush=True)
    results['wall_s'] = round(time.monotonic() - started, 1)
    results['finished'] = datetime.now(timezone.utc).isoformat(timespec='seconds')
    results['load_average_at_end'] = list(os.getloadavg())
    results['machine_cpu_during_run'] = cpu_share(run_cpu, cpu_counters())
    results['work_dir'] = str(work) if args.keep else None
    # Against the committed full results, on the same machine kind: a warning, not a failure.
    results['regressions'] = regress.compare(results, regress.committed(RESULTS, ROOT))
    # A run of some sections only never replaces the suite's results.
    complete = set(only) == set(SECTIONS) - (FULL_ONLY if args.quick else set())
    out = (QUICK_RESULTS if args.quick else RESULTS) if complete else PARTIAL_RESULTS
    out.write_text(json.dumps(results, indent=1, sort_keys=False) + '\n', encoding='utf-8')
    quick_wall = results['wall_s'] if args.quick else None
    if not args.quick and QUICK_RESULTS.exists():
        try:
            quick_wall = json.loads(QUICK_RESULTS.read_text())['wall_s']
        except (OSError, ValueError, KeyError):
            quick_wall = None
    text = table(results, quick_wall)
    print()
    print(text)
    print(f'\nbench: wrote {out.relative_to(ROOT)} ({results["wall_s"]:.0f} s)')
    verdict = results['regressions']
    loud = regress.warning(verdict)
    if loud:
        print(loud, file=sys.stderr, flush=True)
    elif verdict['checked']:
        print(f'bench: regression check: {len(verdict["figures"])} figures against the '
              f'committed bench/results.json, none worse by more than '
              f'{regress.THRESHOLD:.0%}')
    else:
        print(f'bench: regression check skipped: {verdict["reason"]}')
    if not args.quick and not args.no_readme and complete:
        if update_readme(text):
            print(f'bench: updated the table in {README.relative_to(ROOT)}')
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
