"""The soak: the realtime stack on the emulated skid-steer base, under a seeded fault plan.

Processes (each its own, on one leased ROS domain kept on this host):
- `unicycle-tracking run config/chaos.yaml --plant none`: generator, controller, recorder
  (and the run's watcher), on `odom` and `cmd_vel`;
- `diff_drive_base` on `base/odom` and `base/cmd_vel` (respawned after a SIGKILL: its
  odometry restarts at the origin);
- `chaos.proxy` between them, with the plan's odometry faults;
- `chaos.observer`, which judges the invariants as the run goes and writes its own log;
- `chaos.foreign`, a second cmd_vel publisher in its fault windows;
- while a fault needs one, a CPU hog; and `unicycle-tracking send` for each run-time
  trajectory (arcs, replacements, empty ones).

At the end the recorder is SIGKILLed, the run stopped, the bag repaired (`bag repair`),
read with rosbags and with mcap, and `inspect --json` asked to account for every fault
window (`timeline`: the drops, gaps and stalls it found). The report (report.md and
report.json in the output folder) lists each fault, when it happened, what the stack did
and every invariant broken; the exit status is 0 only when none was.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import IO, Any

from ..run.domain import LEASE_ENV, DomainLease, domain_lease
from ..run.execute import _die_with_parent
from ..run.launch import find_executable
from .schedule import LEAD, Fault, Plan, Send, arc_samples, make_plan

__all__ = ['EXPECTED', 'SoakResult', 'account', 'soak']

NS = 1_000_000_000
HOG = 'import time\nend = time.monotonic() + 60.0\nwhile time.monotonic() < end:\n    pass\n'
START_TIMEOUT = 60.0   # s for the stack to come up (bring-up: controller active)
STOP_TIMEOUT = 30.0    # s for the run to stop after SIGINT
RUN_NODES = ('reference_generator', 'tracking_controller', 'recorder')

# What inspect's timeline must show in a fault's window, by kind: one of these finding
# kinds ('drop', 'gap', 'warning') on one of these topics ('' any), and the shortest window
# it can be expected for (s; a shorter one may pass unseen: below detection).
EXPECTED: dict[str, tuple[tuple[str, ...], tuple[str, ...], float]] = {
    'odom_drop': (('gap',), ('odom',), 0.1),
    'odom_delay': (('gap', 'drop'), ('odom', ''), 0.0),
    'odom_duplicate': (('drop', 'repeat'), ('',), 0.0),
    'odom_reorder': (('drop',), ('',), 0.0),
    'odom_future': (('drop',), ('',), 0.0),
    'odom_past': (('drop',), ('',), 0.0),
    'odom_nan': (('drop',), ('',), 0.0),
    'odom_quaternion': (('drop',), ('',), 0.0),
    'kill_base': (('gap',), ('odom', 'base/odom'), 0.0),
    'foreign_cmd_vel': (('warning',), ('cmd_vel',), 1.0),
    'sigstop:reference_generator': (('gap',), ('reference',), 0.1),
    'sigstop:tracking_controller': (('gap',), ('cmd_vel',), 0.1),
    'sigstop:diff_drive_base': (('gap',), ('odom', 'base/odom'), 0.1),
    'sigstop:recorder': (('gap',), ('',), 0.2),
}


@dataclass
class SoakResult:
    plan: Plan
    out_dir: Path
    violations: list[dict[str, Any]] = field(default_factory=list)
    faults: list[dict[str, Any]] = field(default_factory=list)
    sends: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    bag: Path | None = None
    figures: dict[str, Any] = field(default_factory=dict)
    interrupted: bool = False

    @property
    def status(self) -> int:
        """Return 1 with an invariant broken, else 130 if interrupted, else 0."""
        return 1 if self.violations else (130 if self.interrupted else 0)


def _fault_key(fault: Fault) -> str:
    return f'{fault.kind}:{fault.params["target"]}' if fault.kind == 'sigstop' else fault.kind


def account(fault: Fault, t0_bag: float, timeline: list[dict[str, Any]]) -> tuple[str, list[str]]:
    """Match a fault window to inspect's timeline: its verdict, and what was found in it.

    'seen', 'unseen' (an invariant broken), 'not expected' (a kind or a window too short to
    show), or 'idle' (the topic it would show on was silent before the window began).

    t0_bag: the soak's start on the timeline's axis (s). The window is widened by 1.5 s after
    its end (a delayed message, a respawn, a queue drained late, a status sent once a second).
    """
    expected = EXPECTED.get(_fault_key(fault))
    a, b = t0_bag + fault.t - 0.05, t0_bag + fault.end + 1.5
    found = [e for e in timeline if e['t'] <= b and e['t'] + e.get('length', 0.0) >= a]
    what = [f"{e['kind']} {e.get('topic', '')} {e.get('detail', '')}".strip() for e in found]
    if expected is None:
        return 'not expected', what
    kinds, topics, shortest = expected
    if fault.kind == 'odom_delay' and fault.params.get('delay', 0.0) < 0.1:
        return 'not expected', what
    hit = [e for e in found if e['kind'] in kinds
           and ('' in topics or e.get('topic', '').strip('/') in topics)]
    ordered = [w for e, w in zip(found, what) if e in hit] + \
        [w for e, w in zip(found, what) if e not in hit]
    if hit and all(e['kind'] == 'gap' and e['t'] < a - 0.2 for e in hit):
        # The topic was silent already before the fault (nothing playing: a generator or a
        # controller with nothing to say): a stop of its publisher cannot show.
        return 'idle', ordered
    if hit:  # what answers the fault first
        return 'seen', ordered
    return ('unseen' if fault.duration >= shortest else 'not expected'), what


class _Procs:
    """The soak's processes, each started with PDEATHSIG, logs in out_dir/logs."""

    def __init__(self, env: dict[str, str], logs: Path) -> None:
        self.env, self.logs = env, logs
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        logs.mkdir(parents=True, exist_ok=True)

    def start(self, name: str, argv: list[str], *, pipe: bool = False) -> subprocess.Popen[bytes]:
        log = (self.logs / f'{name}.log').open('ab')
        proc = subprocess.Popen(argv, env=self.env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE if pipe else log,
                                stderr=subprocess.STDOUT, preexec_fn=_die_with_parent)
        log.close()
        self.procs[name] = proc
        return proc

    def stop(self, name: str, timeout: float = 10.0) -> int | None:
        proc = self.procs.get(name)
        if proc is None:
            return None
        if proc.poll() is None:
            with _suppress():
                os.kill(proc.pid, signal.SIGCONT)
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return proc.returncode

    def kill_all(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()


class _suppress:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: Any) -> bool:
        return exc[0] is not None and issubclass(exc[0], (OSError, ProcessLookupError))


def children_named(parent: int) -> dict[str, int]:
    """Return the run's node processes (children of `parent`) by node name, from /proc."""
    found: dict[str, int] = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text()
            ppid = int(stat.rsplit(')', 1)[1].split()[1])
            if ppid != parent:
                continue
            cmdline = (entry / 'cmdline').read_bytes().split(b'\0')
        except (OSError, ValueError, IndexError):
            continue
        for arg in cmdline[:3]:
            name = Path(arg.decode(errors='replace')).name
            if name in RUN_NODES:
                found[name] = int(entry.name)
    return found


def _write_trajectory(send: Send, folder: Path, index: int) -> Path:
    path = folder / f'send{index:03d}.csv'
    rows = arc_samples(send)
    path.write_text('t,x,y,theta,v,omega\n' + ''.join(
        ','.join(f'{value:.6f}' for value in row) + '\n' for row in rows))
    return path


def soak(minutes: float, seed: int, out_dir: Path, *, scenario: Path | None = None,
         out: IO[str] = sys.stdout) -> SoakResult:
    """Run the soak; return its result (the report is written to out_dir)."""
    if scenario is None:
        from ..core.params.scenario import resolve_scenario_path
        scenario = resolve_scenario_path('chaos')
    plan = make_plan(seed, minutes * 60.0)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'plan.json').write_text(plan.to_json())
    result = SoakResult(plan, out_dir)
    t0_file = out_dir / 't0'
    t0_file.unlink(missing_ok=True)
    traj_dir = out_dir / 'trajectories'
    traj_dir.mkdir(exist_ok=True)
    stop = {'signal': ''}

    def on_signal(signum: int, frame: Any) -> None:
        stop['signal'] = signal.Signals(signum).name

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        _leased(plan, scenario, out_dir, t0_file, traj_dir, result, stop, out)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    _finish(result, out)
    return result


def _leased(plan: Plan, scenario: Path, out_dir: Path, t0_file: Path, traj_dir: Path,
            result: SoakResult, stop: dict[str, str], out: IO[str]) -> None:
    with domain_lease(None) as domain:
        env = dict(os.environ)
        env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        if not DomainLease.inherited(domain):
            env[LEASE_ENV] = f'{domain}:{os.getpid()}'
        env.pop('ROS_NAMESPACE', None)
        env['PYTHONUNBUFFERED'] = '1'
        print(f'chaos: seed {plan.seed}, {plan.duration / 60:g} min, {len(plan.faults)} faults, '
              f'{len(plan.sends)} sends, ROS_DOMAIN_ID={domain}, output in {out_dir}',
              file=out, flush=True)
        procs = _Procs(env, out_dir / 'logs')
        try:
            _soak(plan, scenario, out_dir, t0_file, traj_dir, procs, result, stop, out)
        finally:
            procs.kill_all()


def _base_argv(scenario: Path) -> list[str]:
    return [str(find_executable('diff_drive_base')), '--ros-args', '--params-file',
            str(scenario), '-r', 'odom:=base/odom', '-r', 'cmd_vel:=base/cmd_vel',
            '-r', 'base/ground_truth:=base/ground_truth']


def _soak(plan: Plan, scenario: Path, out_dir: Path, t0_file: Path, traj_dir: Path,
          procs: _Procs, result: SoakResult, stop: dict[str, str], out: IO[str]) -> None:
    py = sys.executable
    common = ['--plan', str(out_dir / 'plan.json'), '--t0-file', str(t0_file)]
    procs.start('observer', [py, '-m', 'unicycle_tracking.chaos.observer', *common,
                             '--scenario', str(scenario),
                             '--log', str(out_dir / 'observer.jsonl')])
    procs.start('proxy', [py, '-m', 'unicycle_tracking.chaos.proxy', *common,
                          '--log', str(out_dir / 'proxy.json')])
    procs.start('foreign', [py, '-m', 'unicycle_tracking.chaos.foreign', *common])
    base = procs.start('diff_drive_base', _base_argv(scenario))
    bags = out_dir / 'bags'
    run = procs.start('run', [py, '-m', 'unicycle_tracking.cli', 'run', str(scenario),
                              '--plant', 'none', '--duration', f'{plan.duration + 3600:g}',
                              '--bag-dir', str(bags), '--record-topic', 'base/odom',
                              '--record-topic', 'base/ground_truth'], pipe=True)
    active = threading.Event()
    lines: list[str] = []

    def relay() -> None:
        assert run.stdout is not None
        with (out_dir / 'logs' / 'run.log').open('w') as log:
            for raw in run.stdout:
                line = raw.decode(errors='replace').rstrip('\n')
                log.write(line + '\n')
                log.flush()
                lines.append(line)
                if 'the controller is active' in line:
                    active.set()

    relay_thread = threading.Thread(target=relay, daemon=True)
    relay_thread.start()
    deadline = time.monotonic() + START_TIMEOUT
    while not active.is_set():
        if run.poll() is not None or time.monotonic() > deadline:
            result.violations.append({'invariant': 'start', 't': None, 'detail':
                                      'the stack did not come up within '
                                      f'{START_TIMEOUT:g} s: ' + ' | '.join(lines[-5:])})
            return
        time.sleep(0.05)
    nodes = children_named(run.pid)
    missing = [n for n in RUN_NODES if n not in nodes]
    if missing:
        result.violations.append({'invariant': 'start', 't': None,
                                  'detail': f'no process found for {", ".join(missing)}'})
        return
    t0 = time.time_ns() + NS // 2
    tmp = t0_file.with_name('t0.tmp')
    tmp.write_text(str(t0))
    os.replace(tmp, t0_file)
    print(f'chaos: the stack is up (pids {nodes}); faults start now', file=out, flush=True)

    def now_t() -> float:
        return (time.time_ns() - t0) / NS

    # The actions, in time order: (t, order, what, payload).
    actions: list[tuple[float, int, str, Any]] = []
    for i, fault in enumerate(plan.faults):
        if fault.kind in ('sigstop', 'kill_base', 'cpu_hog'):  # the others run themselves
            actions.append((fault.t, 0, 'begin', (i, fault)))
            actions.append((fault.end, 1, 'end', (i, fault)))
    for i, send in enumerate(plan.sends):
        actions.append((send.t, 2, 'send', (i, send)))
    actions.sort(key=lambda a: (a[0], a[1]))
    stopped: dict[int, int] = {}
    helpers: dict[int, subprocess.Popen[bytes]] = {}
    senders: list[tuple[int, Send, subprocess.Popen[bytes], float]] = []
    controller_pid = nodes['tracking_controller']
    for fault in plan.faults:
        result.faults.append({'kind': fault.kind, 't': fault.t, 'duration': fault.duration,
                              'params': dict(fault.params)})
    k = 0
    last_progress = 0.0
    while now_t() < plan.duration:
        if stop['signal']:
            result.notes.append(f'{stop["signal"]} at t = {now_t():.1f} s: the soak stopped '
                                'early, and was judged up to there')
            result.interrupted = True
            result.figures['stopped_at'] = round(now_t(), 3)
            print(f'chaos: {stop["signal"]}: stopping the soak in order', file=out, flush=True)
            break
        t = now_t()
        while k < len(actions) and actions[k][0] <= t:
            _, _, what, payload = actions[k]
            k += 1
            index, item = payload
            if what == 'send':
                # An arc starts at a set time (LEAD s after its sending), however late a
                # loaded host starts this process: where it starts matches the arc before.
                argv = [sys.executable, '-m', 'unicycle_tracking.cli', 'send', '--timeout', '20']
                if item.empty:
                    argv.append('--stop')
                else:
                    start_ns = t0 + round((item.t + LEAD) * NS)
                    argv += [str(_write_trajectory(item, traj_dir, index)),
                             '--at', f'{start_ns / NS:.6f}']
                senders.append((index, item, subprocess.Popen(
                    argv, env=procs.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent), t))
            elif what == 'begin':
                _begin(item, index, nodes, procs, stopped, helpers, result)
            else:
                _end(item, index, scenario, procs, stopped, helpers, result)
        if run.poll() is not None:
            result.violations.append({'invariant': 'alive', 't': round(t, 3), 'detail':
                                      f'the run exited early (status {run.returncode}): '
                                      + ' | '.join(lines[-5:])})
            break
        if not _alive(controller_pid):
            result.violations.append({'invariant': 'alive', 't': round(t, 3),
                                      'detail': 'the controller process died'})
            break
        for entry in list(senders):
            if entry[2].poll() is not None:
                senders.remove(entry)
                _record_send(result, *entry)
        if t - last_progress >= 60.0:
            last_progress = t
            print(f'chaos: t = {t:.0f} s of {plan.duration:g} s, {k} of {len(actions)} '
                  'actions done', file=out, flush=True)
        time.sleep(0.01)
    # Leave nothing stopped or running that the plan started.
    for pid in stopped.values():
        with _suppress():
            os.kill(pid, signal.SIGCONT)
    for proc in helpers.values():
        if proc.poll() is None:
            proc.kill()
    for entry in senders:
        try:
            entry[2].wait(12)
        except subprocess.TimeoutExpired:
            entry[2].kill()
            entry[2].wait()
        _record_send(result, *entry)
    alive_at_end = _alive(controller_pid)
    if not alive_at_end and not any(v['invariant'] == 'alive' for v in result.violations):
        result.violations.append({'invariant': 'alive', 't': round(now_t(), 3),
                                  'detail': 'the controller process died'})
    # The recorder is killed hard: bag repair must recover the bag.
    recorder = children_named(run.pid).get('recorder')
    if recorder is not None:
        with _suppress():
            os.kill(recorder, signal.SIGKILL)
        result.notes.append(f'recorder SIGKILLed at t = {now_t():.1f} s')
    time.sleep(0.5)
    code = procs.stop('run', STOP_TIMEOUT)
    relay_thread.join(timeout=5)
    result.notes.append(f'run exit status {code} (the recorder was killed)')
    for name in ('diff_drive_base', 'proxy', 'foreign', 'observer'):
        procs.stop(name)
    result.figures['t0_ns'] = t0
    result.bag = next(iter(sorted(p for p in bags.iterdir() if p.is_dir()
                                  and not p.name.endswith('.logs'))), None) \
        if bags.is_dir() else None
    del base


def _alive(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != 'Z'


def _begin(fault: Fault, index: int, nodes: dict[str, int], procs: _Procs,
           stopped: dict[int, int], helpers: dict[int, subprocess.Popen[bytes]],
           result: SoakResult) -> None:
    if fault.kind == 'sigstop':
        target = fault.params['target']
        pid = procs.procs['diff_drive_base'].pid if target == 'diff_drive_base' \
            else nodes[target]
        with _suppress():
            os.kill(pid, signal.SIGSTOP)
            stopped[index] = pid
    elif fault.kind == 'kill_base':
        procs.procs['diff_drive_base'].kill()
        procs.procs['diff_drive_base'].wait()
    elif fault.kind == 'cpu_hog':
        helpers[index] = subprocess.Popen([sys.executable, '-c', HOG],
                                          stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent)


def _end(fault: Fault, index: int, scenario: Path, procs: _Procs, stopped: dict[int, int],
         helpers: dict[int, subprocess.Popen[bytes]], result: SoakResult) -> None:
    if fault.kind == 'sigstop' and index in stopped:
        with _suppress():
            os.kill(stopped.pop(index), signal.SIGCONT)
    elif fault.kind == 'kill_base':
        procs.start('diff_drive_base', _base_argv(scenario))
    elif index in helpers:
        proc = helpers.pop(index)
        proc.kill()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _record_send(result: SoakResult, index: int, send: Send, proc: subprocess.Popen[bytes],
                 t: float) -> None:
    text = proc.stdout.read().decode(errors='replace').strip() if proc.stdout else ''
    result.sends.append({'t': t, 'empty': send.empty, 'exit': proc.returncode,
                         'answer': text.splitlines()[-1] if text else ''})


def _finish(result: SoakResult, out: IO[str]) -> None:
    """Read the observer's log, check the bag, account for the faults, write the report."""
    from .report import finish
    finish(result, out)
