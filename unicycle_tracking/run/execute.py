"""`unicycle-tracking run`: each node as its own process, recorded, in order, nothing left behind.

The plan (run.plan) is pure data, printed first, so a user can rerun any node by hand.
`execute` then:
1. takes a ROS domain of its own (a lock under /tmp, so parallel runs never share one) and
   keeps DDS on localhost unless --network is given;
2. starts the recorder, the reference generator and the controller in one process group
   (each child also gets SIGTERM if this process dies), then waits until the graph is
   ready: every node up and the recorder subscribed to what exists;
3. lockstep: activates the (lifecycle) controller, then starts the plant, which owns sim
   time and begins once the controller, the reference generator and the recorder are
   matched; realtime: starts the plant (or, with --plant none, waits for the base), waits
   until the odometry reaches the controller and the recorder, then activates the
   controller, which starts the reference: its first sample has odometry;
4. shows progress until the last step (or, in realtime, the duration) has passed; in
   lockstep, sim time that stops advancing for a few lockstep_retry periods stops the run
   (exit 1, naming the node that did not answer; run.watch). A bring-up
   (trajectory.initial none) has no end of its own: it prints each trajectory status
   (goal accepted, succeeded, ...) and stays up until Ctrl-C or SIGTERM, or --duration;
5. stops the controller first (it sends its zero command), then the plant and the reference
   generator, then the recorder, which closes the bag last; then prints a summary.
A node that exits early stops the run (exit 1, naming it, with its last log lines); Ctrl-C
or SIGTERM shuts down in the same order and exits 130.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
from dataclasses import dataclass
import functools
import json
import os
from pathlib import Path
import shlex
import signal
import subprocess
import sys
import tempfile
from typing import IO, Any

from ..core.naming import ROOT, resolve_name
from ..core.params.scenario import Scenario
from .domain import domain_lease
from .plan import (NodeSpec, RunError, RunOptions, RunPlan, default_bag_name, is_bringup,
                   is_realtime, plan_run, record_topics)

__all__ = ['EXIT_BAD_INPUT', 'EXIT_INTERRUPTED', 'EXIT_NODE_FAILED', 'EXIT_NOT_TRACKED', 'EXIT_OK',
           'RUN_EXIT_CODES', 'RunOutcome', 'child_environment', 'execute', 'print_plan',
           'reserve_bag', 'run_scenario', 'write_run_info']

# run's exit statuses: 0 tracked to the end; 1 a node failed (or stopped the run: a stall, a
# start-up that never came); 2 bad input (the CLI's status for every user error); 3 nothing
# tracked, or a goal sent to a bring-up missed; 130 interrupted (Ctrl-C or SIGTERM).
EXIT_OK = 0
EXIT_NODE_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_NOT_TRACKED = 3
EXIT_INTERRUPTED = 130
RUN_EXIT_CODES = {
    EXIT_OK: 'tracked to the end', EXIT_NODE_FAILED: 'a node failed',
    EXIT_BAD_INPUT: 'bad input', EXIT_NOT_TRACKED: 'nothing tracked, or a goal missed',
    EXIT_INTERRUPTED: 'interrupted'}
STOP_TIMEOUT = 10.0


def _die_with_parent(signum: int = signal.SIGTERM) -> None:
    """In the child: get `signum` when the parent dies (Linux prctl PR_SET_PDEATHSIG)."""
    with contextlib.suppress(Exception):
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signum)


def child_environment(plan: RunPlan, base: dict[str, str] | None = None) -> dict[str, str]:
    """Return the environment of the run's processes: `base` (os.environ) with plan.env.

    The variables in plan.unset are removed: ROS_STATIC_PEERS on this host only (the
    default), the user's discovery range with --network.
    """
    env = {**(os.environ if base is None else base), **plan.env}
    for name in plan.unset:
        env.pop(name, None)
    return env


class Children:
    """The run's processes, all in one process group that this process leads from outside."""

    def __init__(self, log_dir: Path, env: dict[str, str]) -> None:
        self.log_dir = log_dir
        self.env = env
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.logs: dict[str, IO[bytes]] = {}
        self.pgid: int | None = None

    def start(self, spec: NodeSpec) -> None:
        from ..ros.runner import PARENT_GONE

        log = (self.log_dir / f'{spec.name}.log').open('wb')
        self.logs[spec.name] = log
        # If this process dies (even by SIGKILL), the nodes get SIGTERM, but the recorder gets
        # PARENT_GONE: it records the controller's zero command for a grace, then closes.
        proc = subprocess.Popen(
            spec.argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=self.env, process_group=0 if self.pgid is None else self.pgid,
            preexec_fn=functools.partial(
                _die_with_parent, PARENT_GONE if spec.name == 'recorder' else signal.SIGTERM))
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
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc.pid, signal.SIGCONT)  # a stopped (SIGSTOP) node takes it now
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
    unset = [name for name in plan.unset if name in os.environ]
    print(f'launcher: {launcher}' + (' (ros2 CLI on PATH)' if launcher == 'ros2 run' else
                                     ' (no ros2 CLI: lib/unicycle_tracking/<exe> from the '
                                     'ament index, as ros2 run does)'), file=out)
    print(f'environment: {env}' + (f'; unset: {" ".join(unset)}' if unset else ''), file=out)
    if unset:
        env = shlex.join(['env', *(a for name in unset for a in ('-u', name))]) + ' ' + env
    for node in plan.nodes:
        print(f'  {node.name}: {env} {shlex.join(node.argv)}', file=out)
    if plan.bag_path:
        print(f'recording to {plan.bag_path}', file=out)
    out.flush()


def execute(plan: RunPlan, *, out: IO[str] = sys.stdout, summary: bool = True) -> int:
    """Run the plan; return the exit status (0 ok, 1 a node failed, 130 interrupted).

    Node logs go to plan.log_dir, or (no bag) to a temporary directory removed at the end.
    """
    if plan.log_dir is not None:
        plan.log_dir.mkdir(parents=True, exist_ok=True)
        return _execute(plan, plan.log_dir, out)
    with tempfile.TemporaryDirectory(prefix='unicycle_tracking-', suffix='.logs') as tmp:
        return _execute(plan, Path(tmp), out)


def _execute(plan: RunPlan, log_dir: Path, out: IO[str]) -> int:
    from .deadline import ros_init_deadline
    from .watch import GraphWatcher

    children = Children(log_dir, child_environment(plan))
    interrupted = {'signal': ''}

    def on_signal(signum: int, frame: Any) -> None:
        interrupted['signal'] = signal.Signals(signum).name

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    with ros_init_deadline("creating the run's own ROS node",
                           plan.env.get('ROS_DOMAIN_ID', '0'), out=out):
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

        names = [n for n in by_name if n != 'kinematic_plant']
        watcher.wait_ready(names, check)
        if plan.realtime:
            # The reference starts when the controller is active: first the odometry must
            # flow (the plant, or the robot's base with --plant none) and reach the
            # controller and the recorder.
            if 'kinematic_plant' in by_name:
                children.start(by_name['kinematic_plant'])
            watcher.wait_odometry(names, check, out)
            watcher.activate_controller(check)
        else:
            # Lockstep: the plant owns time and steps once the controller is active.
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


def write_run_info(plan: RunPlan, options: RunOptions, scenario: Scenario) -> None:
    """Keep the scenario and the plan beside the bag, so that inspect knows the gains."""
    if plan.bag_path is None or plan.log_dir is None:
        return
    ns = plan.namespace
    info = {
        'scenario': scenario.name, 'scenario_file': str(options.scenario_path.resolve()),
        'overrides': options.overrides, 'realtime': plan.realtime, 'bringup': plan.bringup,
        'gains': {'k_e': scenario.gains.k_e, 'k_mu': scenario.gains.k_mu},
        'law': scenario.law,
        'law_gains': dict(zip(type(scenario.law_gains).names, scenario.law_gains.values())),
        'envelope': {'v_r_min': scenario.envelope.v_r_min,
                     'v_r_max': scenario.envelope.v_r_max,
                     'omega_r_max': scenario.envelope.omega_r_max},
        'dt': scenario.dt, 'duration': scenario.duration, 'env': plan.env,
        'namespace': plan.namespace,
        'topics': {'odom': plan.odom_topic, 'reference': resolve_name(ns, 'reference'),
                   'reference_accel': resolve_name(ns, 'reference/accel'),
                   'cmd_vel': plan.cmd_vel_topic},
        'record_topics': record_topics(options, scenario),
        'nodes': {n.name: n.argv for n in plan.nodes},
    }
    plan.log_dir.mkdir(parents=True, exist_ok=True)
    (plan.log_dir / 'run.json').write_text(json.dumps(info, indent=2) + '\n')



def reserve_bag(options: RunOptions, scenario: Scenario) -> RunOptions:
    """Create the run's bag folder and its logs folder exclusively; return the options with it.

    The name is the bag name (or a timestamped one), with -2, -3, ... appended while it is
    taken, so two runs in the same second and --bag-dir never share a bag or logs. Raises
    RunError in one line for a --bag-dir that cannot hold a bag.
    """
    if not options.record:
        return options
    folder = options.bag_dir
    base = options.bag_name or default_bag_name(scenario, options.namespace)
    try:
        if folder.exists() and not folder.is_dir():
            raise NotADirectoryError
        folder.mkdir(parents=True, exist_ok=True)
        for number in range(1, 1000):
            name = base if number == 1 else f'{base}-{number}'
            try:
                (folder / name).mkdir()
            except FileExistsError:
                continue
            try:
                (folder / f'{name}.logs').mkdir()
            except FileExistsError:
                (folder / name).rmdir()
                continue
            return dataclasses.replace(options, bag_name=name)
    except NotADirectoryError:
        raise RunError(f'--bag-dir {folder}: not a directory') from None
    except OSError as exc:
        raise RunError(f'--bag-dir {folder}: cannot create a bag there: '
                       f'{exc.strerror or exc}') from None
    raise RunError(f'--bag-dir {folder}: 999 bags named {base}[-N] already exist')


@dataclass(frozen=True)
class RunOutcome:
    """What run_scenario did: the plan it ran and the exit status."""

    plan: RunPlan
    status: int


def run_scenario(options: RunOptions, scenario: Scenario, *, out: IO[str] | None = None,
                 domain: str | None = None) -> RunOutcome:
    """Lease a domain, plan, print the plan, keep run.json beside the bag, and execute.

    The one way to run a scenario through the node stack: `run`, `reproduce` and
    `compare --stack` call it.
    `domain` is a ROS_DOMAIN_ID the user asked for (None: lease a free one). Must be called
    from the main thread (execute() handles signals). Raises RunError or LauncherError.
    """
    out = sys.stdout if out is None else out
    is_bringup(options, scenario)  # refused before anything is created
    namespace = options.namespace
    # A namespaced realtime run may share an exported domain with other namespaces' runs.
    share_as = namespace if namespace != ROOT and is_realtime(options) else None
    with domain_lease(domain, share_as=share_as) as leased, \
            tempfile.TemporaryDirectory(prefix='unicycle_tracking-params-') as scratch:
        options = reserve_bag(options, scenario)
        params_file = None
        if namespace != ROOT:
            folder = (options.bag_dir / f'{options.bag_name}.logs') if options.record \
                else Path(scratch)
            params_file = write_namespaced_parameters(options, folder)
        plan = plan_run(options, scenario, domain_id=leased, params_file=params_file)
        length = f'{scenario.duration:g} s' if not plan.bringup else (
            'bring-up until interrupted' if plan.session_limit is None
            else f'bring-up for {plan.session_limit:g} s')
        where = f' in namespace {namespace}' if namespace != ROOT else ''
        print(f'{scenario.name}{where}: {length} at dt = {scenario.dt:g} s, '
              f"{'realtime' if plan.realtime else 'lockstep sim time'}, "
              f'k_e = {scenario.gains.k_e:g}, k_mu = {scenario.gains.k_mu:g}', file=out)
        print_plan(plan, out)
        write_run_info(plan, options, scenario)
        return RunOutcome(plan, execute(plan, out=out))


def write_namespaced_parameters(options: RunOptions, folder: Path) -> Path:
    """Write the scenario for the nodes of options.namespace into `folder`; return the file.

    rcl gives a node only the sections of its fully qualified name and /**, so the plain
    node sections (and the namespace's own) are written under `/ns/node`.
    """
    import yaml

    from ..core.params.scenario import load_parameter_file, namespaced_parameter_tree

    tree = namespaced_parameter_tree(load_parameter_file(options.scenario_path),
                                     options.namespace)
    path = folder / 'parameters.yaml'
    folder.mkdir(parents=True, exist_ok=True)
    path.write_text(f'# {options.scenario_path.resolve()} for namespace {options.namespace}\n'
                    + yaml.safe_dump(tree, sort_keys=False))
    return path
