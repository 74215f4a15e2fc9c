"""The plan of a run: which processes, with which arguments and environment (pure data).

`plan_run` builds it from the user's options and the scenario, with no side effects, so it
can be printed first and a user can rerun any node by hand.

A scenario whose generator waits for trajectories (`trajectory.initial: none`) makes a realtime
run a *bring-up*: it stays up, whatever the trajectories sent to it do, until Ctrl-C or
SIGTERM, or for `--duration` seconds if given (RunPlan.bringup, RunPlan.session_limit). In
lockstep nothing would answer the plant's first step until a trajectory arrives, so such a
run is refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import datetime as _dt
from pathlib import Path
from typing import Any

from ..core.naming import ROOT, resolve_name
from ..core.params.scenario import Scenario
from .launch import node_command

__all__ = ['NodeSpec', 'RunError', 'RunOptions', 'RunPlan', 'default_bag_name', 'is_bringup',
           'is_realtime', 'plan_run', 'record_topics']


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
    record_topics: tuple[str, ...] = ()  # recorded besides the stack's topics
    namespace: str = ROOT  # every node's, absolute (core.naming.check_namespace)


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
    # Beside the bag; None without a bag: execute() then uses a temporary one, removed after.
    log_dir: Path | None
    duration: float
    realtime: bool
    env: dict[str, str]
    lockstep_retry: float = 1.0  # the plant's re-send period; the watcher's stall unit
    cmd_vel_topic: str = '/cmd_vel'
    odom_topic: str = '/odom'
    # Variables removed from the environment of the children and of the run's own watcher.
    unset: tuple[str, ...] = ()
    # A bring-up (realtime, trajectory.initial none): up until interrupted, or for
    # session_limit seconds (run --duration) after the controller is active.
    bringup: bool = False
    session_limit: float | None = None
    namespace: str = ROOT  # the nodes' namespace; the watcher joins it


def _param(name: str, value: Any) -> list[str]:
    if isinstance(value, bool):
        text = 'true' if value else 'false'
    elif isinstance(value, float):
        text = repr(value)
    else:
        text = str(value)
    return ['-p', f'{name}:={text}']


def record_topics(options: RunOptions, scenario: Scenario) -> list[str]:
    """Return the extra topics to record: the scenario's extra_topics, then --record-topic."""
    topics: list[str] = []
    for topic in [*(scenario.params.get('extra_topics') or ()), *options.record_topics]:
        if topic not in topics:
            topics.append(topic)
    return topics


def default_bag_name(scenario: Scenario, namespace: str = ROOT) -> str:
    """Return the bag name of a run started now (execute.reserve_bag makes it unique).

    In a namespace the robot's name ends it: `<time>-<scenario>-r1`.
    """
    robot = '' if namespace == ROOT else '-' + namespace.strip('/').replace('/', '-')
    return f"{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}-{scenario.name}{robot}"


def is_bringup(options: RunOptions, scenario: Scenario) -> bool:
    """Whether the run is a bring-up (trajectory.initial none); RunError if not realtime."""
    if scenario.params.get('trajectory.initial') != 'none':
        return False
    if not is_realtime(options):
        raise RunError(
            f'{options.scenario_path}: trajectory.initial is none (the generator waits for '
            'trajectories sent at run time): run it in real time with --realtime (or --plant '
            "none); in lockstep nothing answers the plant's first step until one arrives")
    return True


def is_realtime(options: RunOptions) -> bool:
    """Whether the run is in real time (--realtime, or a real base with --plant none)."""
    return options.realtime or options.plant == 'none'


def plan_run(options: RunOptions, scenario: Scenario, *, domain_id: int,
             params_file: Path | None = None) -> RunPlan:
    """Build the processes and their arguments for a run (no side effects).

    In a namespace, `params_file` is the scenario written for that namespace's nodes
    (core.params.scenario.namespaced_parameter_tree), which rcl matches by fully qualified name.
    """
    name = options.bag_name or default_bag_name(scenario, options.namespace)
    realtime = is_realtime(options)
    bringup = is_bringup(options, scenario)
    bag_path = (options.bag_dir / name).resolve() if options.record else None
    log_dir = (bag_path.parent / f'{name}.logs') if bag_path else None
    namespace = options.namespace
    if namespace != ROOT and params_file is None:
        raise RunError(f'namespace {namespace}: the plan needs the namespaced parameter file')
    common = ['-r', f'__ns:={namespace}'] if namespace != ROOT else []
    common += ['--params-file', str((params_file or options.scenario_path).resolve())]
    trajectory = scenario.params.get('profile.path')
    if scenario.params.get('profile.type') == 'file' and trajectory \
            and not Path(trajectory).is_absolute():
        # A node resolves a relative path against its working directory; the scenario means
        # its own folder (as the offline tools read it): hand the nodes that file.
        common += _param('profile.path',
                         str((options.scenario_path.parent / trajectory).resolve()))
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
        extra = record_topics(options, scenario)
        if extra:
            rec += ['-p', 'extra_topics:=[' + ','.join(extra) + ']']
        if not realtime:
            rec += _param('use_sim_time', True)
        specs.append(('recorder', rec))
    specs.append(('reference_generator', list(common)))
    specs.append(('tracking_controller', [*common, *remaps]))
    if options.plant == 'kinematic':
        plant = [*common, *remaps]
        if not realtime:
            # The run's own watcher follows /clock; the recorder must hear the first step; and
            # the generator, which answers it, by name: the other /clock readers alone would
            # let the plant start before the generator's reader is matched, and a plant that
            # then stalls (SIGSTOP) cannot hand it the transient-local step 0 late.
            waited = ['unicycle_tracking_run', 'reference_generator'] \
                + (['recorder'] if bag_path is not None else [])
            plant += ['-p', 'wait_for_nodes:=[' + ','.join(waited) + ']']
        specs.append(('kinematic_plant', plant))
    elif options.plant != 'none':
        raise RunError(f'unknown plant {options.plant!r}: use kinematic or none')
    nodes = []
    for exe, args in specs:
        launcher, argv = node_command(exe, args, use_ros2_cli=options.use_ros2_cli)
        nodes.append(NodeSpec(exe, launcher, argv))
    env = {'ROS_DOMAIN_ID': str(domain_id)}
    if options.network:
        unset: tuple[str, ...] = ('ROS_AUTOMATIC_DISCOVERY_RANGE',)  # the user's LOCALHOST
    else:
        # On this host only: no discovery beyond it, and no RTPS to the user's static peers.
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        unset = ('ROS_STATIC_PEERS',)
    return RunPlan(nodes=nodes, bag_path=bag_path, log_dir=log_dir,
                   duration=scenario.duration, realtime=realtime, env=env, unset=unset,
                   lockstep_retry=float(scenario.params.get('lockstep_retry', 1.0)),
                   cmd_vel_topic=resolve_name(namespace, options.cmd_vel_topic),
                   odom_topic=resolve_name(namespace, options.odom_topic), bringup=bringup,
                   session_limit=float(options.overrides['duration'])
                   if bringup and 'duration' in options.overrides else None,
                   namespace=namespace)
