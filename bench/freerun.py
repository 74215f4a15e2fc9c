"""6. The free-running loop (mode realtime) at 100 Hz and 500 Hz, as three processes.

plant_rate = reference_rate = control_rate = R, the controller on its timer
(control_trigger: timer), straight_test1 (the reference runs for 1000 s). Each node runs in
its own process through `python -m bench.freerun node NAME`, which is the executable's
main() with one addition: the node's periodic Ticker (the plant's integration step, the
generator's sample, the controller's law) records, for each tick, when it ran and how late
it was against its schedule (ros/runner.py keeps the phase and skips ticks missed by more
than a period). In a window after start-up the driver reads each process's CPU time from
/proc/<pid>/stat.

A tick is late when it starts more than half a period after it was due; a skipped tick
counts as late too. late share = (late + skipped) / ticks due in the window.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time
from typing import Any

from bench.common import (
    Proc, fmt, new_domain, percentile, ros_env, scenario_file, wait_for)

NODES = ('kinematic_plant', 'reference_generator', 'tracking_controller')
SCENARIO = 'straight_test1'
LATE_FRACTION = 0.5


# --- the child: one node with an instrumented ticker ----------------------------------------

def _node(name: str, stats: Path, ros_args: list[str], profile: Path | None = None) -> int:
    import importlib

    from unicycle_tracking.ros import runner

    module = importlib.import_module(f'unicycle_tracking.nodes.{name}')
    ticks: list[tuple[float, float]] = []  # (when it ran, lateness) of the main ticker
    skipped = [0]
    main_callbacks = ('_on_tick', '_control')
    original = runner.Ticker.run_if_due

    def run_if_due(self: Any, now: float) -> None:
        if now < self.next_due:
            return
        watched = getattr(self.callback, '__name__', '') in main_callbacks
        due = self.next_due
        original(self, now)
        if watched:
            ticks.append((now, now - due))
            # The runner moved next_due past now + period: the ticks in between were skipped.
            missed = round((self.next_due - due) / self.period) - 1
            if missed > 0:
                skipped[0] += missed

    runner.Ticker.run_if_due = run_if_due  # type: ignore[method-assign]
    if profile is None:
        status = module.main([sys.argv[0], *ros_args])
    else:
        import cProfile

        profiler = cProfile.Profile()
        status = profiler.runcall(module.main, [sys.argv[0], *ros_args])
        profiler.dump_stats(str(profile))
    stats.write_text(json.dumps({'ticks': ticks, 'skipped': skipped[0]}))
    return int(status)


# --- the driver -----------------------------------------------------------------------------

def _window_stats(ticks: list[list[float]], t0: float, t1: float, period: float
                  ) -> dict[str, Any]:
    inside = [(t, late) for t, late in ticks if t0 <= t < t1]
    lateness = [late for _, late in inside]
    due = (t1 - t0) / period
    flags = [x > LATE_FRACTION * period for x in lateness]
    late = sum(flags)
    # Late ticks in runs: one episode is one stall of the process (or of the VM).
    episodes = sum(1 for i, f in enumerate(flags) if f and (i == 0 or not flags[i - 1]))
    missing = max(0.0, due - len(inside))  # skipped ticks never ran
    return {
        'ticks': len(inside), 'rate_hz': len(inside) / (t1 - t0),
        'late': late, 'late_episodes': episodes, 'skipped_est': round(missing, 1),
        'late_share': (late + missing) / due if due else float('nan'),
        'lateness_p50_us': 1e6 * percentile(lateness, 50),
        'lateness_p99_us': 1e6 * percentile(lateness, 99),
        'lateness_max_us': 1e6 * max(lateness, default=float('nan'))}


def run_rate(rate: float, window: float, work: Path, *, profile: bool = False
             ) -> dict[str, Any]:
    """Run the three nodes at `rate` Hz; return per-node rate, lateness and CPU.

    With profile, each node also writes a cProfile to freerun-RATE-NAME.prof in work.
    """
    env = ros_env(new_domain())
    params = ['--params-file', str(scenario_file(SCENARIO)), '-p', 'mode:=realtime',
              '-p', 'duration:=1000.0', '-p', f'plant_rate:={rate}',
              '-p', f'reference_rate:={rate}', '-p', f'control_rate:={rate}',
              '-p', 'control_trigger:=timer']
    extra = {'tracking_controller': ['-p', 'autostart:=true']}
    procs: dict[str, Proc] = {}
    stats = {name: work / f'freerun-{rate:g}-{name}.json' for name in NODES}
    for name in NODES:
        stats[name].unlink(missing_ok=True)
        prof = ['--profile', str(work / f'freerun-{rate:g}-{name}.prof')] if profile else []
        argv = [sys.executable, '-m', 'bench.freerun', 'node', name, '--stats',
                str(stats[name]), *prof, '--ros-args', *params, *extra.get(name, [])]
        procs[name] = Proc(argv, env, work / f'freerun-{rate:g}-{name}.log')
    try:
        started = wait_for(
            lambda: 'reference starts now' in procs['reference_generator'].text()
            and 'activated' in procs['tracking_controller'].text(), 30.0)
        if not started:
            raise RuntimeError(f'free-running stack at {rate:g} Hz did not start; logs in {work}')
        time.sleep(1.0)  # let discovery and the first transients settle
        t0 = time.monotonic()
        cpu0 = {name: p.cpu_seconds() for name, p in procs.items()}
        time.sleep(window)
        t1 = time.monotonic()
        cpu1 = {name: p.cpu_seconds() for name, p in procs.items()}
    finally:
        for proc in procs.values():
            proc.stop()
    out: dict[str, Any] = {'rate_hz': rate, 'window_s': t1 - t0}
    period = 1.0 / rate
    for name in NODES:
        data = json.loads(stats[name].read_text()) if stats[name].exists() else {'ticks': []}
        node = _window_stats(data['ticks'], t0, t1, period)
        node['cpu_percent'] = 100.0 * (cpu1[name] - cpu0[name]) / (t1 - t0)
        out[name] = node
    out['late_share_max'] = max(out[n]['late_share'] for n in NODES)
    out['cpu_percent_total'] = sum(out[n]['cpu_percent'] for n in NODES)
    return out


def measure(quick: bool, work: Path) -> dict[str, Any]:
    """Measure 100 Hz and 500 Hz; return the figures."""
    window = 2.0 if quick else 8.0
    out: dict[str, Any] = {'scenario': SCENARIO, 'window_s': window,
                           'late_definition': f'> {LATE_FRACTION:g} period after due, or skipped',
                           'cpu_clock_ticks_per_s': os.sysconf('SC_CLK_TCK')}
    for rate in (100.0, 500.0):
        out[f'{rate:g}hz'] = run_rate(rate, window, work)
    out['target'] = {'late_share_max_500hz': 0.02}
    out['met'] = out['500hz']['late_share_max'] <= 0.02
    return out


def rows(res: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Return (figure, value, target) rows for the results table."""
    result = []
    for key in ('100hz', '500hz'):
        r = res[key]
        per = ', '.join(
            f'{short} {fmt(r[n]["rate_hz"])} Hz / {100 * r[n]["late_share"]:.1f} % / '
            f'{r[n]["cpu_percent"]:.0f} %'
            for n, short in zip(NODES, ('plant', 'reference', 'controller')))
        target = ''
        if key == '500hz':
            met = r['late_share_max'] <= 0.02
            target = f'≤ 2 % late: {"met" if met else "MISSED"}'
        result.append((f'6. free-running {key[:-2]} Hz, three processes: achieved rate / '
                       'late ticks / CPU', per, target))
        result.append((f'6. free-running {key[:-2]} Hz: tick lateness p50 / p99 (worst node)',
                       f'{max(r[n]["lateness_p50_us"] for n in NODES):.0f} / '
                       f'{max(r[n]["lateness_p99_us"] for n in NODES):.0f} µs', ''))
    return result


def main() -> None:
    argv = sys.argv[1:]
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    own = argv[:len(argv) - len(ros_args)]
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest='command', required=True)
    node = sub.add_parser('node')
    node.add_argument('name', choices=NODES)
    node.add_argument('--stats', type=Path, required=True)
    node.add_argument('--profile', type=Path, help='write a cProfile of the node here')
    args = parser.parse_args(own)
    sys.exit(_node(args.name, args.stats, ros_args, args.profile))


if __name__ == '__main__':
    main()
