"""`unicycle-tracking fleet FILE`: several robots on one ROS domain, one namespace each.

A fleet file names the robots and what differs between them:

    scenario: curvilinear          # every robot's, unless a robot names its own
    duration: 20.0                 # optional: every run's --duration
    bag_dir: bags                  # optional (default bags/)
    robots:
      - name: r1                   # its namespace, /r1
        start: [1.2, 1.2, 0.3]     # optional: the plant's start (run --start)
      - name: r2
        scenario: config/r2.yaml   # optional: its own scenario
        plant: none                # optional: a real base on /r2/odom and /r2/cmd_vel
        odom_topic: odom           # optional, resolved in the robot's namespace
        cmd_vel_topic: cmd_vel
        record_topics: [/r1/odom]  # optional: recorded besides the robot's own topics

Each robot is one `unicycle-tracking run --realtime --namespace /NAME`, a process of its own
with its own bag (`<bag_dir>/<time>-<scenario>-<name>`) and summary, its output prefixed
with `[name]`. The fleet holds one
domain (the exported ROS_DOMAIN_ID, else a free one) and hands it down to the runs, so
nothing else on this host joins it. Lockstep is not offered: /clock is global, and two
lockstep robots would step each other's sim time. Ctrl-C or SIGTERM reaches every run,
which stops its controller first (its last command is zero) and closes its bag; the fleet
then exits 130. Otherwise it exits 0 if every run did, else 1.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from typing import IO, Any, Mapping

from ..core.errors import ConfigError
from ..core.naming import check_namespace
from .domain import LEASE_ENV, DomainLease, domain_lease
from .execute import EXIT_INTERRUPTED, _die_with_parent

__all__ = ['FleetError', 'FleetPlan', 'Robot', 'load_fleet', 'robot_command', 'run_fleet']

# Seconds a run may take to stop in order after the fleet passed it SIGINT (then SIGKILL).
STOP_TIMEOUT = 30.0
_ROBOT_KEYS = {'name', 'scenario', 'start', 'plant', 'odom_topic', 'cmd_vel_topic',
               'record_topics'}
_FLEET_KEYS = {'scenario', 'duration', 'bag_dir', 'robots'}
_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


class FleetError(ConfigError):
    """A fleet file is malformed; the message names the file, the robot and the key."""


@dataclass(frozen=True)
class Robot:
    """One robot of the fleet: its name (namespace /name) and what its run is given."""

    name: str
    scenario: str
    start: tuple[float, float, float] | None = None
    plant: str = 'kinematic'
    odom_topic: str = 'odom'
    cmd_vel_topic: str = 'cmd_vel'
    record_topics: tuple[str, ...] = ()

    @property
    def namespace(self) -> str:
        """The robot's namespace."""
        return '/' + self.name


@dataclass(frozen=True)
class FleetPlan:
    """The fleet file, checked."""

    robots: list[Robot]
    duration: float | None = None
    bag_dir: Path = Path('bags')
    source: str = ''


def load_fleet(path: str | Path) -> FleetPlan:
    """Read and check a fleet file (FleetError in one line naming what is wrong)."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FleetError(f'{path}: no such fleet file')
    try:
        tree = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        reason = ' '.join(str(exc).split())
        raise FleetError(f'{path}: not a readable YAML fleet file: {reason}') from None
    return fleet_from_tree(tree, str(path), base_dir=path.parent)


def fleet_from_tree(tree: Any, where: str, *, base_dir: Path = Path('.')) -> FleetPlan:
    """Check a parsed fleet file (see the module's docstring)."""
    _check_mapping(tree, _FLEET_KEYS, where, 'a fleet file is a mapping with a robots list')
    robots = tree.get('robots')
    if not isinstance(robots, list) or not robots:
        raise FleetError(f'{where}: robots must be a non-empty list of robots')
    duration = tree.get('duration')
    if duration is not None and (isinstance(duration, bool) or not isinstance(
            duration, (int, float)) or not 0 < float(duration) < 1e7):
        raise FleetError(f'{where}: duration must be a positive number of seconds, '
                         f'got {duration!r}')
    default = tree.get('scenario')
    checked: list[Robot] = []
    for index, item in enumerate(robots):
        robot = _robot(item, f'{where}: robots[{index}]', default, base_dir)
        if any(r.name == robot.name for r in checked):
            raise FleetError(f'{where}: robots[{index}]: the name {robot.name!r} is given '
                             'twice; each robot needs a namespace of its own')
        checked.append(robot)
    bag_dir = tree.get('bag_dir', 'bags')
    if not isinstance(bag_dir, str) or not bag_dir:
        raise FleetError(f'{where}: bag_dir must be a folder name')
    return FleetPlan(checked, None if duration is None else float(duration), Path(bag_dir),
                     where)


def _check_mapping(tree: Any, keys: set[str], where: str, what: str) -> None:
    """Refuse a non-mapping (saying `what` it must be) or a mapping with unknown keys."""
    if not isinstance(tree, Mapping):
        raise FleetError(f'{where}: {what}')
    unknown = sorted(set(map(str, tree)) - keys)
    if unknown:
        raise FleetError(f'{where}: unknown key(s) {", ".join(unknown)}; use '
                         f'{", ".join(sorted(keys))}')


def _robot(item: Any, where: str, default: Any, base_dir: Path) -> Robot:
    _check_mapping(item, _ROBOT_KEYS, where, 'a robot is a mapping with at least a name')
    name = item.get('name')
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise FleetError(f'{where}: name must be a plain ROS name (letters, digits, '
                         f"underscores; the robot's namespace), got {name!r}")
    where = f'{where} ({name})'
    scenario = item.get('scenario', default)
    if not isinstance(scenario, str) or not scenario:
        raise FleetError(f'{where}: no scenario: give one for the fleet or for the robot')
    if scenario.endswith(('.yaml', '.yml')) and not Path(scenario).is_absolute():
        scenario = str(base_dir / scenario)  # relative to the fleet file, as its readers mean
    start = item.get('start')
    if start is not None:
        if not isinstance(start, list) or len(start) != 3 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in start):
            raise FleetError(f'{where}: start must be [x, y, theta], got {start!r}')
        start = tuple(float(v) for v in start)
    plant = item.get('plant', 'kinematic')
    if plant not in ('kinematic', 'none'):
        raise FleetError(f'{where}: plant must be kinematic or none, got {plant!r}')
    topics = {}
    for key in ('odom_topic', 'cmd_vel_topic'):
        value = item.get(key, key.removesuffix('_topic'))
        if not isinstance(value, str) or not re.fullmatch(
                r'/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*', value):
            raise FleetError(f'{where}: {key} must be a ROS topic name, got {value!r}')
        topics[key] = value
    record = item.get('record_topics') or []
    if not isinstance(record, list) or not all(isinstance(t, str) and t for t in record):
        raise FleetError(f'{where}: record_topics must be a list of topic names')
    return Robot(name, scenario, start, plant, topics['odom_topic'], topics['cmd_vel_topic'],
                 tuple(record))


def robot_command(plan: FleetPlan, robot: Robot) -> list[str]:
    """Return the `unicycle-tracking run` command line of one robot."""
    exe = shutil.which('unicycle-tracking')
    argv = [exe] if exe else [sys.executable, '-m', 'unicycle_tracking.cli']
    argv += ['run', robot.scenario, '--realtime', '--namespace', robot.namespace,
             '--bag-dir', str(plan.bag_dir)]
    if plan.duration is not None:
        argv += ['--duration', repr(plan.duration)]
    if robot.start is not None:
        argv += ['--start', *(repr(v) for v in robot.start)]
    if robot.plant != 'kinematic':
        argv += ['--plant', robot.plant]
    if robot.odom_topic != 'odom':
        argv += ['--odom-topic', robot.odom_topic]
    if robot.cmd_vel_topic != 'cmd_vel':
        argv += ['--cmd-vel-topic', robot.cmd_vel_topic]
    for topic in robot.record_topics:
        argv += ['--record-topic', topic]
    return argv


def _relay(name: str, stream: IO[bytes], out: IO[str], lock: threading.Lock) -> None:
    """Copy one run's output to `out`, each line prefixed with the robot's name."""
    for raw in iter(stream.readline, b''):
        line = raw.decode(errors='replace').rstrip('\n')
        with lock:
            print(f'[{name}] {line}', file=out, flush=True)
    stream.close()


def run_fleet(plan: FleetPlan, *, out: IO[str] = sys.stdout, domain: str | None = None) -> int:
    """Run every robot at once on one domain; return 0, 1 (a run failed) or 130."""
    for robot in plan.robots:
        check_namespace(robot.namespace)
    interrupted = {'signal': ''}

    def on_signal(signum: int, frame: Any) -> None:
        interrupted['signal'] = signal.Signals(signum).name

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    procs: dict[str, subprocess.Popen[bytes]] = {}
    relays: list[threading.Thread] = []
    lock = threading.Lock()
    try:
        with domain_lease(domain) as leased:
            env = dict(os.environ)
            env['ROS_DOMAIN_ID'] = str(leased)
            if not DomainLease.inherited(leased):  # else the runs inherit it as the fleet did
                env[LEASE_ENV] = f'{leased}:{os.getpid()}'
            env.pop('ROS_NAMESPACE', None)
            print(f'fleet of {len(plan.robots)} robots on ROS_DOMAIN_ID={leased}: '
                  + ', '.join(r.namespace for r in plan.robots), file=out, flush=True)
            for robot in plan.robots:
                if interrupted['signal']:
                    break
                # Its own process group: a terminal's Ctrl-C reaches the fleet, which passes
                # it on once, rather than every run twice. A fleet that dies (even by
                # SIGKILL) stops its runs: each gets SIGTERM and stops in order.
                proc = subprocess.Popen(robot_command(plan, robot), env=env,
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        stdin=subprocess.DEVNULL, process_group=0,
                                        preexec_fn=_die_with_parent)
                procs[robot.name] = proc
                assert proc.stdout is not None
                relay = threading.Thread(target=_relay, args=(robot.name, proc.stdout, out, lock),
                                         daemon=True)
                relay.start()
                relays.append(relay)
            stopping_since: float | None = None
            while any(p.poll() is None for p in procs.values()):
                if interrupted['signal'] and stopping_since is None:
                    with lock:
                        print(f'{interrupted["signal"]}: stopping every robot', file=out,
                              flush=True)
                    for proc in procs.values():
                        if proc.poll() is None:
                            proc.send_signal(signal.SIGINT)
                    stopping_since = time.monotonic()
                if stopping_since is not None and time.monotonic() - stopping_since > STOP_TIMEOUT:
                    for proc in procs.values():
                        if proc.poll() is None:
                            proc.kill()
                time.sleep(0.05)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
            proc.wait()
        for relay in relays:
            relay.join(timeout=5)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    codes = {name: proc.returncode for name, proc in procs.items()}
    print('fleet: ' + ', '.join(f'{name} exit {code}' for name, code in codes.items()),
          file=out, flush=True)
    if interrupted['signal']:
        return EXIT_INTERRUPTED
    return 0 if all(code == 0 for code in codes.values()) else 1
