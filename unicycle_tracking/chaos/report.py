"""The soak's end: the observer's verdicts, the bag's checks, inspect's account, the report.

After the run: `bag repair` on the bag (its recorder was SIGKILLed), the repaired bag read
message by message with rosbags and with mcap (both must read every message, and agree on
the count), `inspect --json --timeline` on it, and each fault window matched against the
timeline (chaos.soak.account). Then report.md (one page) and report.json in the output
folder.
"""

from __future__ import annotations

from collections import Counter
import json
from pathlib import Path
import subprocess
import sys
from typing import IO, Any

__all__ = ['finish', 'read_bag_both_ways']

NS = 1_000_000_000


def read_bag_both_ways(bag: Path) -> tuple[int, int]:
    """Messages in the bag as read by rosbags and by mcap (each reading every message)."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        by_rosbags = sum(1 for _ in reader.messages())
    by_mcap = 0
    for file in sorted(bag.glob('*.mcap')):
        with file.open('rb') as stream:
            by_mcap += sum(1 for _ in make_reader(stream).iter_messages())
    return by_rosbags, by_mcap


def _cli(*args: str, timeout: float = 600.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'unicycle_tracking.cli', *args], text=True,
                          capture_output=True, timeout=timeout, check=False)


def _observer(result: Any) -> None:
    log = result.out_dir / 'observer.jsonl'
    ended = False
    counts: dict[str, Any] = {}
    try:
        lines = log.read_text().splitlines()
    except OSError as exc:
        result.violations.append({'invariant': 'observer', 't': None,
                                  'detail': f'no observer log: {exc}'})
        return
    for line in lines:
        record = json.loads(line)
        if record['event'] == 'violation':
            result.violations.append({k: record[k] for k in ('invariant', 't', 'detail')})
        elif record['event'] == 'counts':
            counts = record
        elif record['event'] == 'end':
            ended = True
    result.figures['observer'] = {k: counts.get(k) for k in ('counts', 'foreign',
                                                             'repeated_answers', 'violations')}
    if not ended:
        result.violations.append({'invariant': 'observer', 't': None,
                                  'detail': 'the observer did not finish its log'})


def _bag(result: Any) -> dict[str, Any] | None:
    bag = result.bag
    if bag is None:
        result.violations.append({'invariant': 'bag', 't': None, 'detail': 'no bag was written'})
        return None
    repair = _cli('bag', 'repair', str(bag))
    result.figures['repair'] = (repair.stdout + repair.stderr).strip().splitlines()[-1:]
    if repair.returncode != 0:
        result.violations.append({'invariant': 'bag', 't': None,
                                  'detail': f'bag repair failed: {repair.stderr.strip()}'})
        return None
    try:
        by_rosbags, by_mcap = read_bag_both_ways(bag)
    except Exception as exc:  # any reader error is the finding
        result.violations.append({'invariant': 'bag', 't': None,
                                  'detail': f'the repaired bag does not read: {exc}'})
        return None
    result.figures['bag_messages'] = {'rosbags': by_rosbags, 'mcap': by_mcap}
    if by_rosbags != by_mcap or by_rosbags == 0:
        result.violations.append({'invariant': 'bag', 't': None, 'detail':
                                  f'rosbags read {by_rosbags} messages, mcap {by_mcap}'})
    inspect = _cli('inspect', str(bag), '--json', '--timeline')
    if inspect.returncode not in (0, 3):
        result.violations.append({'invariant': 'inspect', 't': None,
                                  'detail': f'inspect failed: {inspect.stderr.strip()[-300:]}'})
        return None
    parsed: dict[str, Any] = json.loads(inspect.stdout)
    return parsed


def _proxy_windows(result: Any) -> dict[int, int]:
    try:
        data = json.loads((result.out_dir / 'proxy.json').read_text())
    except (OSError, ValueError):
        return {}
    result.figures['proxy'] = data.get('counts')
    return {int(k): int(v) for k, v in (data.get('by_window') or {}).items()}


def finish(result: Any, out: IO[str]) -> None:
    from .schedule import ODOM_FAULTS
    from .soak import account
    _observer(result)
    report = _bag(result)
    accounted: Counter[str] = Counter()
    t0_ns = result.figures.get('t0_ns')
    if report is not None and t0_ns is not None:
        timeline = report.get('timeline') or {'start_ns': t0_ns, 'events': []}
        t0_bag = (t0_ns - timeline['start_ns']) / NS
        result.figures['timeline_events'] = Counter(e['kind'] for e in timeline['events'])
        met = _proxy_windows(result)
        stopped_at = result.figures.get('stopped_at', float('inf'))
        for index, (entry, fault) in enumerate(zip(result.faults, result.plan.faults)):
            if fault.t >= stopped_at:
                entry['inspect'] = 'not injected'  # the soak was stopped first
                accounted['not injected'] += 1
                continue
            verdict, what = account(fault, t0_bag, timeline['events'])
            if fault.kind in ODOM_FAULTS and met.get(index, 0) == 0:
                # No odometry reached the proxy in the window (the base was down or
                # stopped): there was nothing for the fault to act on.
                verdict, what = 'no input', what
            entry['odometry_met'] = met.get(index, 0)
            entry['inspect'] = verdict
            entry['found'] = what[:4]
            accounted[verdict] += 1
            if verdict == 'unseen':
                result.violations.append({'invariant': 'inspect', 't': fault.t, 'detail':
                                          f'inspect shows nothing in the window of '
                                          f'{fault.describe()}'})
        result.figures['tracking'] = report.get('tracking')
        result.figures['goals'] = Counter(g.get('outcome') for g in report.get('goals') or [])
    result.figures['accounted'] = dict(accounted)
    _write(result)
    status = 'PASSED' if not result.violations else f'FAILED ({len(result.violations)} broken)'
    print(f'chaos: {status}; report {result.out_dir / "report.md"}', file=out, flush=True)


def _write(result: Any) -> None:
    plan = result.plan
    kinds = Counter(f.kind if f.kind != 'sigstop' else f'sigstop:{f.params["target"]}'
                    for f in plan.faults)
    sends = Counter('refused' if s['exit'] not in (0, None) else
                    ('empty' if s['empty'] else 'accepted') for s in result.sends)
    data = {'seed': plan.seed, 'duration_s': plan.duration, 'faults_by_kind': dict(kinds),
            'sends': dict(sends), 'violations': result.violations, 'faults': result.faults,
            'notes': result.notes, 'figures': result.figures, 'send_answers': result.sends}
    (result.out_dir / 'report.json').write_text(json.dumps(data, indent=1, default=str))
    lines = [f'# Chaos soak: seed {plan.seed}, {plan.duration / 60:g} min',
             '',
             f'**{"PASSED" if not result.violations else "FAILED"}**: '
             f'{len(result.violations)} invariant(s) broken; {len(plan.faults)} faults '
             f'injected, {len(result.sends)} trajectories sent '
             f'({", ".join(f"{n} {k}" for k, n in sorted(sends.items()))}).',
             '',
             'Faults by kind: ' + ', '.join(f'{k} {n}' for k, n in sorted(kinds.items())) + '.',
             f'Observer: {json.dumps(result.figures.get("observer"), default=str)}.',
             f'Proxy: {json.dumps(result.figures.get("proxy"))}.',
             f'Bag: {json.dumps(result.figures.get("bag_messages"))} messages; repair: '
             f'{" ".join(result.figures.get("repair") or [])}',
             f'Inspect accounted: {json.dumps(result.figures.get("accounted"))}; timeline '
             f'{json.dumps(result.figures.get("timeline_events"), default=str)}.',
             f'Goals: {json.dumps(result.figures.get("goals"), default=str)}.',
             *(f'Note: {n}.' for n in result.notes),
             '', '## Invariants broken', '']
    lines += [f'- {v["invariant"]} at t = {v["t"]}: {v["detail"]}' for v in result.violations] \
        or ['- none']
    lines += ['', '## Faults', '', '| t (s) | fault | inspect | found in its window |',
              '|---:|---|---|---|']
    for entry, fault in zip(result.faults, plan.faults):
        found = '; '.join(entry.get('found') or []) or '-'
        lines.append(f'| {fault.t:.1f} | {fault.describe()} | {entry.get("inspect", "-")} | '
                     f'{found[:120]} |')
    (result.out_dir / 'report.md').write_text('\n'.join(lines) + '\n')
