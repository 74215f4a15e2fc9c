"""`unicycle-tracking run`: each node as its own process, recorded, in order, nothing left behind.

The plan (which processes, which arguments, which environment) is pure data, built by
`plan_run` and printed first, so a user can rerun any node by hand. `execute` then:
1. takes a ROS domain of its own (a lock under /tmp, so parallel runs never share one) and
   keeps DDS on localhost unless --network is given;
2. starts the recorder, the reference generator and the controller in one process group
   (each child also gets SIGTERM if this process dies), then waits until the graph is
   ready: every node up and the recorder subscribed to what exists;
3. activates the (lifecycle) controller, then starts the plant, which owns sim time and
   begins once the controller, the reference generator and the recorder are matched;
4. shows progress until the last step (or, in realtime, the duration) has passed;
5. stops the controller first (it sends its zero command), then the plant and the reference
   generator, then the recorder, which closes the bag last; then prints a summary.
A node that exits early stops the run (exit 1, naming it, with its last log lines); Ctrl-C
or SIGTERM shuts down in the same order and exits 130.
"""

from __future__ import annotations

import contextlib
import ctypes
from dataclasses import dataclass, field
import datetime as _dt
import fcntl
import json
import os
from pathlib import Path
import random
import shlex
import signal
import subprocess
import sys
from typing import IO, Any, Iterator

from .core.scenario import Scenario
from .launching import node_command

__all__ = ['RunError', 'RunOptions', 'RunPlan', 'execute', 'plan_run']

EXIT_INTERRUPTED = 130
STOP_TIMEOUT = 10.0
LOCK_DIR = Path('/tmp/unicycle_tracking-domains')


class RunError(RuntimeError):
    """The run could not start or a node failed; the message names the node."""


@dataclass(frozen=True)
class RunOptions:
    """What the user asked for (None: take the scenario's value)."""

    scenario_path: Path
    scenario_name: str
    overrides: dict[str, Any] = field(default_factory=dict)
    realtime: bool = False
    record: bool = True
    bag_dir: Path = Path('bags')
    bag_name: str | None = None
    network: bool = False
    plant: str = 'kinematic'
    odom_topic: str = 'odom'
    cmd_vel_topic: str = 'cmd_vel'
    cmd_vel_type: str | None = None
    use_ros2_cli: bool | None = None


@dataclass(frozen=True)
class NodeSpec:
    """One process of the run."""

    name: str
    launcher: str
    argv: list[str]


@dataclass(frozen=True)
class RunPlan:
    """Everything execute() needs, printable."""

    nodes: list[NodeSpec]
    bag_path: Path | None
    log_dir: Path
    duration: float
    realtime: bool
    env: dict[str, str]


def _param(name: str, value: Any) -> list[str]:
    if isinstance(value, bool):
        text = 'true' if value else 'false'
    elif isinstance(value, float):
        text = repr(value)
    else:
        text = str(value)
    return ['-p', f'{name}:={text}']


def plan_run(options: RunOptions, scenario: Scenario, *, domain_id: int) -> RunPlan:
    """Build the processes and their arguments for a run (no side effects)."""
    stamp = _dt.datetime.now().strftime('%Y%m%d-%H%M%S')
    name = options.bag_name or f'{stamp}-{scenario.name}'
    bag_path = (options.bag_dir / name).resolve() if options.record else None
    log_dir = (bag_path.parent / f'{name}.logs') if bag_path else Path(f'/tmp/{name}.logs')
    realtime = options.realtime or options.plant == 'none'
    common = ['--params-file', str(options.scenario_path.resolve())]
    for key, value in options.overrides.items():
        common += _param(key, value)
    common += _param('mode', 'realtime' if realtime else 'lockstep')
    if options.cmd_vel_type:
        common += _param('cmd_vel_type', options.cmd_vel_type)
    remaps = []
    if options.odom_topic != 'odom':
        remaps += ['-r', f'odom:={options.odom_topic}']
    if options.cmd_vel_topic != 'cmd_vel':
        remaps += ['-r', f'cmd_vel:={options.cmd_vel_topic}']
    specs: list[tuple[str, list[str]]] = []
    if bag_path is not None:
        rec = [*common, *_param('bag_path', str(bag_path)), *remaps]
        if not realtime:
            rec += _param('use_sim_time', True)
        specs.append(('recorder', rec))
    specs.append(('reference_generator', list(common)))
    specs.append(('tracking_controller', [*common, *remaps]))
    if options.plant == 'kinematic':
        plant = [*common, *remaps]
        if not realtime:
            # The run's own watcher follows /clock; the recorder must hear the first step.
            waited = ['unicycle_tracking_run'] + (['recorder'] if bag_path is not None else [])
            plant += ['-p', 'wait_for_nodes:=[' + ','.join(waited) + ']']
        specs.append(('kinematic_plant', plant))
    elif options.plant != 'none':
        raise RunError(f'unknown plant {options.plant!r}: use kinematic or none')
    nodes = []
    for exe, args in specs:
        launcher, argv = node_command(exe, args, use_ros2_cli=options.use_ros2_cli)
        nodes.append(NodeSpec(exe, launcher, argv))
    env = {'ROS_DOMAIN_ID': str(domain_id)}
    if not options.network:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return RunPlan(nodes=nodes, bag_path=bag_path, log_dir=log_dir,
                   duration=scenario.duration, realtime=realtime, env=env)


@contextlib.contextmanager
def domain_lease(requested: str | None) -> Iterator[int]:
    """Yield the ROS_DOMAIN_ID to use: the user's, or one no other run here holds."""
    if requested:
        yield int(requested)
        return
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    candidates = list(range(1, 101))
    random.SystemRandom().shuffle(candidates)
    for domain in candidates:
        handle = (LOCK_DIR / f'{domain}.lock').open('w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        try:
            yield domain
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    raise RunError('no free ROS domain in 1-100: too many runs at once')


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the parent dies (Linux prctl PR_SET_PDEATHSIG)."""
    with contextlib.suppress(Exception):
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)


class Children:
    """The run's processes, all in one process group that this process leads from outside."""

    def __init__(self, log_dir: Path, env: dict[str, str]) -> None:
        self.log_dir = log_dir
        self.env = env
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.logs: dict[str, IO[bytes]] = {}
        self.pgid: int | None = None

    def start(self, spec: NodeSpec) -> None:
        log = (self.log_dir / f'{spec.name}.log').open('wb')
        self.logs[spec.name] = log
        proc = subprocess.Popen(
            spec.argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=self.env, process_group=0 if self.pgid is None else self.pgid,
            preexec_fn=_die_with_parent)
        if self.pgid is None:
            self.pgid = proc.pid
        self.procs[spec.name] = proc

    def tail(self, name: str, lines: int = 15) -> str:
        path = self.log_dir / f'{name}.log'
        text = path.read_text(errors='replace') if path.exists() else ''
        return '\n'.join(text.splitlines()[-lines:])

    def exited(self) -> list[str]:
        return [name for name, proc in self.procs.items() if proc.poll() is not None]

    def stop(self, name: str, timeout: float = STOP_TIMEOUT) -> int | None:
        proc = self.procs.get(name)
        if proc is None:
            return None
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return proc.returncode

    def kill_all(self) -> None:
        if self.pgid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.pgid, signal.SIGKILL)
        for proc in self.procs.values():
            with contextlib.suppress(Exception):
                proc.wait(timeout=5)
        for log in self.logs.values():
            log.close()


class _Interrupted(Exception):
    pass


def print_plan(plan: RunPlan, out: IO[str]) -> None:
    """Print the launcher and each node's exact command."""
    launcher = plan.nodes[0].launcher if plan.nodes else '-'
    env = ' '.join(f'{k}={v}' for k, v in plan.env.items())
    print(f'launcher: {launcher}' + (' (ros2 CLI on PATH)' if launcher == 'ros2 run' else
                                     ' (no ros2 CLI: lib/unicycle_tracking/<exe> from the '
                                     'ament index, as ros2 run does)'), file=out)
    print(f'environment: {env}', file=out)
    for node in plan.nodes:
        print(f'  {node.name}: {env} {shlex.join(node.argv)}', file=out)
    if plan.bag_path:
        print(f'recording to {plan.bag_path}', file=out)
    out.flush()


def execute(plan: RunPlan, *, out: IO[str] = sys.stdout, summary: bool = True) -> int:
    """Run the plan; return the exit status (0 ok, 1 a node failed, 130 interrupted)."""
    from .monitor_node import GraphWatcher

    plan.log_dir.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, **plan.env}
    if 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in plan.env:
        env.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
    children = Children(plan.log_dir, env)
    interrupted = {'signal': ''}

    def on_signal(signum: int, frame: Any) -> None:
        interrupted['signal'] = signal.Signals(signum).name

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    os.environ.update(plan.env)
    watcher = GraphWatcher(plan)
    status = 0
    failed: str | None = None
    try:
        by_name = {n.name: n for n in plan.nodes}
        for name in ('recorder', 'reference_generator', 'tracking_controller'):
            if name in by_name:
                children.start(by_name[name])

        def check() -> None:
            if interrupted['signal']:
                raise _Interrupted(interrupted['signal'])
            gone = children.exited()
            if gone:
                raise RunError(gone[0])

        watcher.wait_ready([n for n in by_name if n != 'kinematic_plant'], check)
        watcher.activate_controller(check)
        if 'kinematic_plant' in by_name:
            children.start(by_name['kinematic_plant'])
        watcher.follow(check, out)
    except _Interrupted as exc:
        print(f'\n{exc}: stopping the run in order', file=out)
        status = EXIT_INTERRUPTED
    except RunError as exc:
        failed = str(exc)
        status = 1
    finally:
        watcher.close()
        codes = {}
        for name in ('tracking_controller', 'kinematic_plant', 'reference_generator',
                     'recorder'):
            codes[name] = children.stop(name)
        children.kill_all()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if failed is not None:
        if failed in children.procs:
            code = codes.get(failed)
            print(f'error: node {failed} exited early (status {code}); its last lines:',
                  file=out)
            print('\n'.join('    ' + line for line in children.tail(failed).splitlines()),
                  file=out)
        else:
            print(f'error: {failed}', file=out)
        return status
    bad = {n: c for n, c in codes.items() if c not in (None, 0)}
    if bad and status == 0:
        for name, code in bad.items():
            print(f'error: node {name} exited with status {code}; its last lines:', file=out)
            print(children.tail(name), file=out)
        return 1
    if plan.bag_path is not None:
        print(f'bag: {plan.bag_path} (node logs in {plan.log_dir})', file=out)
    return status


def _absolute(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


def write_run_info(plan: RunPlan, options: RunOptions, scenario: Scenario) -> None:
    """Keep the scenario and the plan beside the bag, so that inspect knows the gains."""
    if plan.bag_path is None:
        return
    info = {
        'scenario': scenario.name, 'scenario_file': str(options.scenario_path.resolve()),
        'overrides': options.overrides, 'realtime': plan.realtime,
        'gains': {'k_e': scenario.gains.k_e, 'k_mu': scenario.gains.k_mu},
        'envelope': {'v_r_min': scenario.envelope.v_r_min,
                     'v_r_max': scenario.envelope.v_r_max,
                     'omega_r_max': scenario.envelope.omega_r_max},
        'dt': scenario.dt, 'duration': scenario.duration, 'env': plan.env,
        'topics': {'odom': _absolute(options.odom_topic), 'reference': '/reference',
                   'reference_accel': '/reference/accel',
                   'cmd_vel': _absolute(options.cmd_vel_topic)},
        'nodes': {n.name: n.argv for n in plan.nodes},
    }
    plan.log_dir.mkdir(parents=True, exist_ok=True)
    (plan.log_dir / 'run.json').write_text(json.dumps(info, indent=2) + '\n')

