"""The `unicycle-tracking` command: a thin argparse layer over the core and the tools."""

from __future__ import annotations

import argparse
import contextlib
import os
from pathlib import Path
import sys
from typing import TYPE_CHECKING, Any, Callable, Sequence

from .analysis.jsonout import dumps
from .core.errors import CoreError
from .core.params.scenario import SHIPPED_SCENARIOS, Scenario, load_scenario, sampling_warning
from .core.sim.pure import simulate_continuous, simulate_sampled
from .core.study.metrics import tracking_metrics

if TYPE_CHECKING:
    from .analysis.backend import Backend

__all__ = ['main']


class UserError(Exception):
    """A mistake in the command line or its inputs: printed as `error: ...`, exit 2."""


def _scenario(args: argparse.Namespace) -> Scenario:
    overrides = {}
    for name in ('dt', 'duration'):
        value = getattr(args, name, None)
        if value is not None:
            overrides[name] = float(value)
    scenario = load_scenario(args.scenario, **overrides)
    warning = sampling_warning(scenario)
    if warning is not None:
        print(f'warning: {warning}', file=sys.stderr)
    return scenario


def _gain_flags(args: argparse.Namespace) -> None:
    """Check --k-e and --k-mu themselves, so that a bad one names the flag, not a file."""
    from .core.params.schema import GAIN_MAX

    for flag, value in (('--k-e', args.k_e), ('--k-mu', args.k_mu)):
        if value is not None and not 0.0 < value <= GAIN_MAX:
            raise UserError(f'{flag} must be > 0 and at most {GAIN_MAX:g} (1/s), got {value:g}')


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run the pure simulator, write the CSV and print a summary."""
    scenario = _scenario(args)
    out = Path(args.out)
    if not out.parent.is_dir():
        raise UserError(f'{out}: the folder {out.parent} does not exist')
    if out.is_dir():
        raise UserError(f'{out}: is a folder; give the CSV file to write')
    gains = scenario.law_gains  # the scenario's law (cascade unless `law:` says otherwise)
    from .core.study.comparison import scenario_limits

    limits = scenario_limits(scenario)  # as the controller applies them (and compare)
    if args.continuous:
        if limits.active:
            print(f'{scenario.name}: note: the limits.* of the scenario are not applied in '
                  '--continuous (the sampled loop and the stack apply them)')
        result = simulate_continuous(scenario.profile, gains, scenario.start,
                                     duration=scenario.duration, sample_dt=scenario.dt)
    else:
        result = simulate_sampled(scenario.profile, gains, scenario.start,
                                  dt=scenario.dt, duration=scenario.duration, limits=limits)
    from .analysis.report import metrics_lines

    try:
        result.write_csv(out)
    except OSError as exc:
        raise UserError(f'{out}: cannot write the CSV: {exc.strerror}') from exc
    mode = 'continuous (DOP853)' if args.continuous else f'sampled, dt = {scenario.dt:g} s'
    if scenario.law != 'cascade':
        from .analysis.compare import comparison_table, gains_line
        from .core.study.comparison import LawRun, law_metrics

        print(f'{scenario.name}: pure simulation, {mode}, {gains_line(scenario.law, gains)}; '
              "the paper's bounds do not apply")
        run = LawRun(scenario.law, gains, result, law_metrics(
            result.t, result.e_x, result.e_y, result.v, result.omega))
        print('\n'.join(comparison_table(scenario, {scenario.law: run}, 'pure simulator'
                                          ).splitlines()[3:]))
        print(f'  wrote {out}')
        return 0
    metrics = tracking_metrics(result.t, result.e_x, result.e_y, result.e_theta, result.mu,
                               result.D, result.v, result.omega, s=scenario.bounds().s)
    print(f'{scenario.name}: pure simulation, {mode}, k_e = {scenario.gains.k_e:g}, '
          f'k_mu = {scenario.gains.k_mu:g}')
    print('\n'.join(metrics_lines(metrics)))
    print(f'  wrote {out}')
    return 0


def cmd_bounds(args: argparse.Namespace) -> int:
    """Print the bounds table of a scenario."""
    from .analysis.report import bounds_data, bounds_table

    data = bounds_data(_scenario(args))
    print(dumps(data) if args.json else bounds_table(data))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    """Run a scenario through the three nodes as processes, recorded to a bag."""
    from .core.params.scenario import resolve_scenario_path
    from .run import (EXIT_INTERRUPTED, EXIT_NOT_TRACKED, LauncherError, RunError, RunOptions,
                      run_scenario)

    _gain_flags(args)
    overrides: dict[str, object] = {}
    for name, key in (('duration', 'duration'), ('dt', 'dt'), ('k_e', 'gains.k_e'),
                      ('k_mu', 'gains.k_mu')):
        value = getattr(args, name)
        if value is not None:
            overrides[key] = float(value)
    if args.start is not None:
        overrides.update({'start.x': args.start[0], 'start.y': args.start[1],
                          'start.theta': args.start[2]})
    path = resolve_scenario_path(args.scenario)
    namespace = _run_namespace(args.namespace)
    scenario = load_scenario(path, namespace=namespace, **overrides)
    options = RunOptions(
        scenario_path=path, scenario_name=scenario.name, overrides=overrides,
        realtime=args.realtime, record=not args.no_record, bag_dir=Path(args.bag_dir),
        network=args.network, plant=args.plant, odom_topic=args.odom_topic,
        cmd_vel_topic=args.cmd_vel_topic, cmd_vel_type=args.cmd_vel_type,
        record_topics=tuple(_topic_names(args.record_topic or [], '--record-topic')),
        namespace=namespace)
    try:
        outcome = run_scenario(options, scenario, domain=os.environ.get('ROS_DOMAIN_ID'))
    except (LauncherError, RunError) as exc:
        raise UserError(str(exc)) from None
    plan, status = outcome.plan, outcome.status
    if plan.bag_path is None:
        return _said(status, 'not recorded, so not checked' if status == 0 else '')
    inspection = None
    missed: list[str] = []
    if plan.bringup and status in (0, EXIT_INTERRUPTED):
        # A bring-up ends at Ctrl-C, and may have tracked nothing: that is no error.
        from .analysis.inspection import recorded_namespace, session_summary
        from .analysis.reader import read_goals

        text, inspection = session_summary(plan.bag_path)
        with contextlib.suppress(CoreError):
            missed = [f'goal {g.id} {g.outcome}' for g in read_goals(
                plan.bag_path, recorded_namespace(plan.bag_path)) if g.outcome == 'missed']
    elif status == 0:
        from .analysis.inspection import inspect_bag

        try:
            inspection = inspect_bag(plan.bag_path)  # gains from the run.json beside the bag
        except CoreError as exc:
            print(f'summary of {plan.bag_path.name}: nothing tracked: {exc}')
            return _said(EXIT_NOT_TRACKED, 'nothing tracked')
        text = inspection.table()
    else:
        return _said(status, '')
    print(f'summary of {plan.bag_path.name} (recomputed from the bag):')
    print(text)
    if args.plots and inspection is not None:
        folder = plan.bag_path.parent / f'{plan.bag_path.name}.plots'
        paths = inspection.write_plots(folder)
        print(f'figures: {folder} ({", ".join(sorted(p.name for p in paths.values()))})')
    if missed and status == 0:
        return _said(EXIT_NOT_TRACKED, ', '.join(missed))
    return _said(status, '')


def _said(status: int, why: str) -> int:
    """Print run's last line, the exit status and what it means (RUN_EXIT_CODES)."""
    from .run import RUN_EXIT_CODES

    meaning = RUN_EXIT_CODES.get(status, 'a node failed')
    print(f'run: exit {status}: {meaning}' + (f' ({why})' if why else ''))
    return status


def cmd_fleet(args: argparse.Namespace) -> int:
    """Run several robots at once on one ROS domain, a namespace and a bag each."""
    from .run import LauncherError, RunError
    from .run.fleet import load_fleet, run_fleet

    plan = load_fleet(args.file)
    try:
        return run_fleet(plan, domain=os.environ.get('ROS_DOMAIN_ID'))
    except (LauncherError, RunError) as exc:
        raise UserError(str(exc)) from None


def cmd_chaos(args: argparse.Namespace) -> int:
    """Soak the realtime stack under a seeded random fault plan; 0 only if nothing broke."""
    import random
    import time

    from .chaos.soak import soak
    from .run import LauncherError, RunError

    if not (args.minutes > 0.0 and args.minutes < 1e4):
        raise UserError(f'--minutes must be in (0, 10000), got {args.minutes:g}')
    seed = args.seed if args.seed is not None else random.SystemRandom().randrange(1 << 31)
    out = Path(args.out) if args.out else \
        Path('bags') / f'chaos-{time.strftime("%Y%m%d-%H%M%S")}-seed{seed}'
    try:
        return soak(args.minutes, seed, out).status
    except (LauncherError, RunError) as exc:
        raise UserError(str(exc)) from None


def _run_namespace(given: str | None) -> str:
    """Return run's namespace: --namespace, else ROS_NAMESPACE, else the root (absolute)."""
    from .core.naming import check_namespace

    if given is not None:
        return check_namespace(given, '--namespace')
    return check_namespace(os.environ.get('ROS_NAMESPACE', ''), 'ROS_NAMESPACE')


def _topic_names(topics: list[str], flag: str) -> list[str]:
    """Check topic names given on the command line (one-line error for a bad one)."""
    import re

    for topic in topics:
        if not re.fullmatch(r'~?/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*', topic):
            raise UserError(f'{flag} {topic!r}: not a valid ROS topic name')
    return topics


def cmd_bag_repair(args: argparse.Namespace) -> int:
    """Recover a bag whose recorder was killed."""
    from .bag import BagError, repair_bag

    if not args.bag.strip():
        raise UserError('BAG is empty; give the bag folder or its .mcap file')
    try:
        report = repair_bag(args.bag)
    except BagError as exc:
        raise UserError(str(exc)) from None
    print(report.summary())
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    """Print the metrics, bounds and loop health of a recorded bag."""
    from .analysis.inspection import SeveralRobotsError, inspect_bag

    _gain_flags(args)
    if not args.bag.strip():
        raise UserError('BAG is empty; give the bag folder or its .mcap file')
    # Only the flags given replace topics: the rest come from run.json, else the bag's types.
    overrides = {role: value for role, value in (
        ('odom', args.odom_topic), ('reference', args.reference_topic),
        ('reference_accel', args.reference_accel_topic), ('cmd_vel', args.cmd_vel_topic))
        if value is not None}

    def inspect(namespace: str | None) -> Any:
        return inspect_bag(args.bag, scenario=args.scenario, k_e=args.k_e, k_mu=args.k_mu,
                           salvage=args.salvage, topic_overrides=overrides, namespace=namespace)

    try:
        inspection = inspect(args.namespace)
    except SeveralRobotsError as several:
        # One inspection per robot, each named (its files get the namespace in their names).
        robots = [(ns, inspect(ns)) for ns in several.namespaces]
        for ns, each in robots:
            tag = ns.strip('/').replace('/', '-')
            if args.csv:
                csv = Path(args.csv)
                each.write_csv(csv.with_name(f'{csv.stem}-{tag}{csv.suffix}'))
            if args.plots:
                each.write_plots(args.plots, prefix=f'{tag}-')
        if args.json:
            print(dumps({'robots': [{'namespace': ns, **each.as_dict()} for ns, each in robots]}))
        else:
            print(f'{len(robots)} robots in the bag: {", ".join(several.namespaces)} '
                  '(inspect one with --namespace)')
            for ns, each in robots:
                print(f'\n=== robot {ns} ===\n{each.table()}')
        return 0
    if args.csv:
        inspection.write_csv(args.csv)
    if args.plots:
        inspection.write_plots(args.plots)
    if not args.timeline:
        print(dumps(inspection.as_dict()) if args.json else inspection.table())
        return 0
    from .analysis.timeline import format_timeline, timeline

    events = timeline(inspection.inspected)
    if args.json:
        print(dumps({**inspection.as_dict(), 'timeline': events}))
    else:
        print(inspection.table() + '\n' + format_timeline(events))
    return 0


def cmd_send(args: argparse.Namespace) -> int:
    """Publish a trajectory file (or an empty trajectory) to a running reference generator."""
    from .core.trajectory.files import Samples, load_samples
    from .tools import ToolError
    from .tools.send import EXIT_CODES, EXIT_NO_OUTCOME, SendResult, send_samples

    if args.stop:
        if args.file is not None:
            raise UserError('give FILE or --stop, not both')
        samples = Samples([], [], [], [])
    elif args.file is None:
        raise UserError('give the trajectory FILE to send (or --stop for an empty one)')
    else:
        samples = load_samples(args.file, robot=args.robot, step=args.step)
    if not args.timeout > 0:
        raise UserError(f'--timeout must be > 0, got {args.timeout:g}')
    if args.delay is not None and args.at is not None:
        raise UserError('give --delay or --at, not both')

    def answered(result: SendResult) -> None:
        # The answer, then the goal's id (the generator's count of trajectories received).
        if result.accepted:
            print(result.message)
        if result.goal_id is not None:
            line = f'goal id: {result.goal_id}'
            if args.wait and result.accepted:
                line += ': waiting for its outcome'
                if result.end_ns is not None:
                    import time

                    ends = (result.end_ns - time.time_ns()) * 1e-9
                    line += (f' (its trajectory ends in {ends:.1f} s, then up to '
                             f'--timeout {args.timeout:g} s)' if ends > 0 else
                             f' (up to --timeout {args.timeout:g} s)')
            print(line, flush=True)

    try:
        result = send_samples(samples, frame_id=args.frame, as_path=args.as_path == 'path',
                              untimed=args.untimed, delay=args.delay, at=args.at,
                              empty=args.stop, namespace=args.namespace, timeout=args.timeout,
                              wait=args.wait, on_answer=answered)
    except ToolError as exc:
        raise UserError(str(exc)) from None
    if not result.accepted:
        raise UserError(f'the reference generator {result.message}')
    if not args.wait:
        return 0
    if result.outcome is None:
        print(f'error: {result.outcome_message}', file=sys.stderr)
        return EXIT_NO_OUTCOME
    print(result.outcome_message)
    return EXIT_CODES[result.outcome]


def cmd_activate(args: argparse.Namespace) -> int:
    """Configure and activate a lifecycle node (the controller), waiting for it."""
    from .tools import ToolError
    from .tools.activate import activate_node

    if not args.timeout > 0:
        raise UserError(f'--timeout must be > 0, got {args.timeout:g}')
    try:
        print(activate_node(args.node, timeout=args.timeout))
    except ToolError as exc:
        raise UserError(str(exc)) from None
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Run the scenario under each law; print the table (or JSON), write figures and CSVs."""
    from .analysis.compare import (
        comparison_table, run_stack, write_comparison_csv, write_comparison_plots)
    from .core.law.registry import LAW_NAMES, parse_gain_overrides
    from .core.params.scenario import resolve_scenario_path
    from .core.study.comparison import comparison_data, comparison_gains, parse_laws, run_pure

    if args.bag_dir is not None and not args.stack:
        raise UserError('--bag-dir is for the bags of --stack; the pure simulator writes none')
    scenario = _scenario(args)
    laws = parse_laws(args.laws) if args.laws is not None else list(LAW_NAMES)
    overrides = parse_gain_overrides(args.gains) if args.gains else {}
    gains = comparison_gains(scenario, laws, overrides)
    # With --json, stdout carries the JSON only (gains included); the rest goes to stderr.
    talk = sys.stderr if args.json else sys.stdout
    if args.stack and (args.scheduler is not None or args.workers is not None):
        raise UserError('--scheduler and --workers are for the pure runs, not --stack')
    if args.stack:
        runs = run_stack(scenario, resolve_scenario_path(args.scenario), gains,
                         bag_dir=Path(args.bag_dir or 'bags'), out=talk,
                         domain=os.environ.get('ROS_DOMAIN_ID'))
        source = 'lockstep node stack, one bag per law'
    else:
        from .analysis.backend import run_chunks
        from .core.study.comparison import run_law

        backend = _backend(args, 'compare', workers=1, progress=False)
        runs = run_pure(scenario, gains, lambda spec: run_chunks(run_law, spec, len(spec.laws),
                                                                 backend))
        source = 'pure simulator (sampled data)'
    if args.json:
        print(dumps(comparison_data(runs)))
    else:
        print(comparison_table(scenario, runs, source))
    if args.plots:
        paths = write_comparison_plots(runs, args.plots, title=f'{scenario.name}: {source}')
        print(f'figures: {", ".join(str(p) for p in paths.values())}', file=talk)
    if args.csv:
        paths = write_comparison_csv(runs, args.csv, stem=scenario.name)
        print(f'csv: {", ".join(str(p) for p in paths.values())}', file=talk)
    return 0


def _backend(args: argparse.Namespace, label: str, *, workers: int | None = None,
             progress: bool = True) -> Backend:
    """Return where a sweep's chunks run: --scheduler, else --workers local processes."""
    from .analysis.backend import Backend

    if args.workers is not None:
        workers = args.workers
    elif workers is None:
        workers = os.cpu_count() or 1
    return Backend(workers=workers, scheduler=args.scheduler,
                   progress=progress and not getattr(args, 'quiet', False), label=label)


def _add_backend_options(parser: argparse.ArgumentParser, workers_help: str) -> None:
    parser.add_argument('--workers', type=int, metavar='N', help=workers_help)
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='run the chunks on a Dask cluster (tcp://host:8786), or `local` '
                             'for a LocalCluster of --workers processes (docs/scaling.md)')


def cmd_roa(args: argparse.Namespace) -> int:
    """Sweep the initial errors of a scenario; print the region report (or JSON)."""
    from .analysis.roa import parse_grid, run_roa, write_roa_figure
    from .core.study.roa import DEFAULT_SHAPE

    scenario = _scenario(args)
    law = args.law or scenario.law
    gains = scenario.gains_for(law)
    shape = parse_grid(args.grid) if args.grid else DEFAULT_SHAPE
    talk = sys.stderr if args.json else sys.stdout
    for name, value in (('--inside', args.inside), ('--chunk', args.chunk),
                        ('--rays', args.rays)):
        if value < (0 if name == '--inside' else 1):
            raise UserError(f'{name} must be >= {0 if name == "--inside" else 1}, got {value}')
    report = run_roa(scenario, gains, shape=shape, scale=args.scale, inside=args.inside,
                     seed=args.seed, duration=args.horizon, backend=_backend(args, 'roa'),
                     chunk_size=args.chunk, dtype='float32' if args.float32 else 'float64',
                     directions=args.rays)
    if args.plots:
        path = write_roa_figure(report, args.plots)
        report.data['figure'] = str(path)
        print(f'figure: {path}', file=talk)
    print(dumps(report.data) if args.json else report.table())
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    """Simulate a grid of gains under the scenario's limits; report, recommend, write."""
    from .analysis.tune import DEFAULT_BOX, parse_box, run_tune
    from .core.study.tune import parse_axis

    scenario = _scenario(args)
    log = not args.linear
    axes = []
    for name, text, own in (('k-e', args.k_e, scenario.gains.k_e),
                            ('k-mu', args.k_mu, scenario.gains.k_mu)):
        axes.append(parse_axis(text if text is not None else f'{own / 4:g}:{own * 4:g}:5',
                               name, log=log))
    box = parse_box(args.start_box) if args.start_box is not None else DEFAULT_BOX
    talk = sys.stderr if args.json else sys.stdout
    report = run_tune(scenario, axes[0], axes[1], law=args.law, starts=args.starts, box=box,
                      seed=args.seed, backend=_backend(args, 'tune'))
    if args.csv:
        print(f'csv: {report.write_csv(args.csv)}', file=talk)
    if args.plots:
        paths = report.write_plots(args.plots)
        print(f'figures: {", ".join(str(p) for p in paths.values())}', file=talk)
    if args.write_scenario:
        print(f'scenario: {report.write_scenario(args.write_scenario)}', file=talk)
    print(dumps(report.data) if args.json else report.table())
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run the paper's four scenarios through the stack and write DIR/REPORT.md."""
    from .analysis.reproduce import reproduce, summary_lines

    result = reproduce(args.out, quick=args.quick, jobs=args.jobs,
                       progress=lambda line: print(line, flush=True))
    print('\n'.join(summary_lines(result)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog='unicycle-tracking',
        description='Exponential trajectory tracking (Petrov & Kralov 2025) for ROS 2.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    scenario_help = f'a shipped scenario ({", ".join(SHIPPED_SCENARIOS)}) or a YAML path'

    simulate = sub.add_parser('simulate', help='run the pure simulator (no ROS)')
    simulate.add_argument('scenario', metavar='SCENARIO', help=scenario_help)
    simulate.add_argument('--dt', type=float, help='step (s); default from the scenario')
    simulate.add_argument('--duration', type=float, help='length (s); default from the scenario')
    simulate.add_argument('--continuous', action='store_true',
                          help='integrate the continuous-time loop instead of the sampled one')
    simulate.add_argument('--out', required=True, metavar='FILE.csv',
                          help='CSV to write (an existing file is overwritten)')
    simulate.set_defaults(func=cmd_simulate)

    bounds = sub.add_parser('bounds', help='print the bounds of Sec. 3.2.4 for a scenario')
    bounds.add_argument('scenario', metavar='SCENARIO', help=scenario_help)
    bounds.add_argument('--json', action='store_true', help='machine-readable output')
    bounds.set_defaults(func=cmd_bounds)

    run = sub.add_parser('run', help='run a scenario through the node stack, recorded')
    run.add_argument('scenario', metavar='SCENARIO', help=scenario_help)
    run.add_argument('--duration', type=float,
                     help='length (s); a bring-up (trajectory.initial none): how long it '
                          'stays up after the controller is active (default: until Ctrl-C)')
    run.add_argument('--dt', type=float, help='step (s)')
    run.add_argument('--k-e', dest='k_e', type=float, help='override k_e')
    run.add_argument('--k-mu', dest='k_mu', type=float, help='override k_mu')
    run.add_argument('--start', type=float, nargs=3, metavar=('X', 'Y', 'THETA'),
                     help='override the robot start pose')
    run.add_argument('--realtime', action='store_true',
                     help='free-running at wall-clock rates instead of lockstep sim time')
    run.add_argument('--bag-dir', default='bags', help='folder for the bag (default bags/)')
    run.add_argument('--no-record', action='store_true', help='do not record a bag')
    run.add_argument('--network', action='store_true',
                     help='allow DDS beyond localhost (default: ROS_AUTOMATIC_DISCOVERY_RANGE='
                          'LOCALHOST)')
    run.add_argument('--plant', choices=('kinematic', 'none'), default='kinematic',
                     help='none: drive a real base (implies --realtime)')
    run.add_argument('--odom-topic', default='odom', help='odometry topic (default odom)')
    run.add_argument('--cmd-vel-topic', default='cmd_vel', help='command topic')
    run.add_argument('--plots', action='store_true',
                     help='also write the figures of the run beside its bag')
    run.add_argument('--record-topic', action='append', metavar='T',
                     help="also record topic T (repeatable): a base's ground truth, /tf, /imu")
    run.add_argument('--namespace', metavar='NS',
                     help='start every node in namespace NS (one robot of several on a domain; '
                     'default $ROS_NAMESPACE, else none); see docs/fleet.md')
    run.add_argument('--cmd-vel-type', choices=('twist', 'twist_stamped'),
                     help='command message type (default: the scenario, else twist_stamped)')
    run.set_defaults(func=cmd_run)

    inspect = sub.add_parser('inspect', help='metrics, bounds and loop health of a recorded bag')
    inspect.add_argument('bag', metavar='BAG', help='the bag folder (or its .mcap file)')
    inspect.add_argument('--json', action='store_true', help='machine-readable output')
    inspect.add_argument('--plots', metavar='DIR',
                         help='write PNG figures into DIR (overwriting figures of the same '
                              'names)')
    inspect.add_argument('--csv', metavar='FILE',
                         help="write the time series (simulate's CSV); an existing FILE is "
                              'overwritten')
    inspect.add_argument('--scenario', metavar='SCENARIO',
                         help=f'gains and envelope from {scenario_help} (default: the '
                              'run.json beside the bag)')
    inspect.add_argument('--k-e', dest='k_e', type=float, help='k_e (overrides the source)')
    inspect.add_argument('--k-mu', dest='k_mu', type=float, help='k_mu (overrides the source)')
    topics_help = ' (default: run.json beside the bag, else found by type in the bag)'
    inspect.add_argument('--odom-topic', help='odometry topic' + topics_help)
    inspect.add_argument('--reference-topic', help='reference topic' + topics_help)
    inspect.add_argument('--reference-accel-topic', help='reference accelerations' + topics_help)
    inspect.add_argument('--cmd-vel-topic', help='command topic' + topics_help)
    inspect.add_argument('--namespace', metavar='NS',
                         help="the robot to inspect (default: run.json's, else the one the "
                         "bag's topics show; a bag of several robots is inspected per robot)")
    inspect.add_argument('--salvage', action='store_true',
                         help='inspect a repaired temporary copy of an unfinished bag')
    inspect.add_argument('--timeline', action='store_true',
                         help="also list when the gaps, the controller's drops and the nodes' "
                         'warnings happened (analysis/timeline.py)')
    inspect.set_defaults(func=cmd_inspect)

    send = sub.add_parser(
        'send', help='publish a trajectory file to a running stack',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='exit status: 0 accepted (with --wait: succeeded); 2 refused, or an error '
               '(no generator, no answer, usage);\nwith --wait: 3 missed, 4 replaced, 5 '
               "stopped, 6 no outcome within --timeout after the trajectory's end")
    send.add_argument('file', metavar='FILE', nargs='?',
                      help='a CSV (simulator or profile columns) or a YAML scenario (its profile)')
    send.add_argument('--robot', action='store_true',
                      help="a simulator CSV: send the robot's path (x, y, theta, v, omega), not "
                           'the reference')
    send.add_argument('--step', type=float, metavar='S',
                      help='a YAML profile: sample every S seconds (default: its dt)')
    send.add_argument('--delay', type=float, metavar='S',
                      help='start S seconds from now (default: stamp zero, i.e. on receipt)')
    send.add_argument('--at', type=float, metavar='T',
                      help="start at T (seconds on the stack's clock, e.g. the epoch)")
    send.add_argument('--as', dest='as_path', choices=('multidof', 'path'), default='multidof',
                      help='trajectory_msgs/MultiDOFJointTrajectory (default) or nav_msgs/Path')
    send.add_argument('--untimed', action='store_true',
                      help='with --as path: zero pose stamps (timed by trajectory.v_max, '
                           'accel_max)')
    send.add_argument('--stop', action='store_true',
                      help='send an empty trajectory: the robot stops (end behaviour)')
    send.add_argument('--frame', default='odom', help='frame_id (default odom)')
    send.add_argument('--namespace', default='', help="the stack's namespace (default none)")
    send.add_argument('--wait', action='store_true',
                      help="then wait for the goal's outcome (succeeded, missed, replaced, "
                           'stopped) and exit with it (below)')
    send.add_argument('--timeout', type=float, default=20.0, metavar='S',
                      help='wait this long for the generator and its answer (default 20); '
                           "with --wait, also for the outcome after the trajectory's end")
    send.set_defaults(func=cmd_send)

    activate = sub.add_parser('activate',
                              help='configure and activate the controller (lifecycle), waiting')
    activate.add_argument('--node', default='tracking_controller',
                          help='the lifecycle node (default tracking_controller)')
    activate.add_argument('--timeout', type=float, default=30.0, metavar='S',
                          help='give up after S seconds (default 30)')
    activate.set_defaults(func=cmd_activate)

    compare = sub.add_parser('compare', help='run a scenario under each tracking law, side '
                                             'by side')
    compare.add_argument('scenario', metavar='SCENARIO', help=scenario_help)
    compare.add_argument('--laws', metavar='L1,L2', help='laws to compare (default: cascade,'
                                                         'kanayama,linear_cascade)')
    compare.add_argument('--gains', metavar='LAW:NAME=VALUE,...', action='append',
                         help='override gains, e.g. kanayama:k_x=1.0,k_y=0.5,linear_cascade:c3=0'
                              ' (default: matched to k_e, see docs/laws.md); repeatable, merged; '
                              'each gain once')
    compare.add_argument('--stack', action='store_true',
                         help='run each law through the lockstep node stack, one bag per law')
    compare.add_argument('--bag-dir', help='with --stack: folder for the bags (default bags/)')
    compare.add_argument('--dt', type=float, help='step (s); default from the scenario')
    compare.add_argument('--duration', type=float, help='length (s); default from the scenario')
    _add_backend_options(compare, 'processes for the pure runs, one law each (default 1)')
    compare.add_argument('--json', action='store_true', help='machine-readable output')
    compare.add_argument('--plots', metavar='DIR',
                         help='write the overlaid figures into DIR (overwriting figures of '
                              'the same names)')
    compare.add_argument('--csv', metavar='DIR',
                         help="write each law's run into DIR/<scenario>-<law>.csv (existing "
                              'files of those names are overwritten)')
    compare.set_defaults(func=cmd_compare)

    roa = sub.add_parser('roa', help='measure the region of attraction against the bounds')
    roa.add_argument('scenario', metavar='SCENARIO', help=scenario_help)
    roa.add_argument('--law', choices=('cascade', 'kanayama', 'linear_cascade'),
                     help="the law that runs (default: the scenario's law); the analytic "
                          "region is always the cascade law's")
    roa.add_argument('--grid', metavar='NX,NY,NTHETA',
                     help='grid cells in e_x0, e_y0, e_theta0 (default 64,64,32)')
    roa.add_argument('--scale', type=float, default=3.0,
                     help='the box is SCALE times the larger e0 bound (default 3)')
    roa.add_argument('--inside', type=int, default=20_000, metavar='N',
                     help='random starts inside the analytic regions (default 20000)')
    roa.add_argument('--seed', type=int, default=0, help='seed of the random starts')
    roa.add_argument('--horizon', type=float, metavar='S',
                     help='length of each run (default: long enough for the far corner)')
    roa.add_argument('--dt', type=float, help='step (s); default from the scenario')
    _add_backend_options(roa, 'processes (default: the number of CPUs)')
    roa.add_argument('--chunk', type=int, default=16384, metavar='N', help='starts per chunk')
    roa.add_argument('--rays', type=int, default=8, metavar='N', help='directions of the rays')
    roa.add_argument('--float32', action='store_true',
                     help='simulate in float32 (faster; errors within 2e-3)')
    roa.add_argument('--json', action='store_true', help='machine-readable output')
    roa.add_argument('--plots', metavar='DIR', help='write the slice figure into DIR')
    roa.add_argument('--quiet', action='store_true', help='no progress lines')
    roa.set_defaults(func=cmd_roa)

    tune = sub.add_parser('tune', help="choose gains for the scenario's trajectory and limits "
                                       '(docs/tune.md)')
    tune.add_argument('scenario', metavar='SCENARIO', help=scenario_help)
    tune.add_argument('--k-e', dest='k_e', metavar='LO:HI:N',
                      help="k_e grid (default: the scenario's k_e / 4 to x 4, 5 values)")
    tune.add_argument('--k-mu', dest='k_mu', metavar='LO:HI:N',
                      help="k_mu grid (default: the scenario's k_mu / 4 to x 4, 5 values)")
    tune.add_argument('--linear', action='store_true',
                      help='space the grids linearly (default: geometrically)')
    tune.add_argument('--law', choices=('cascade', 'kanayama', 'linear_cascade'),
                      default='cascade',
                      help="the law simulated (a baseline's gains are matched to each pair)")
    tune.add_argument('--starts', type=int, default=50, metavar='N',
                      help="random starts besides the scenario's own (default 50)")
    tune.add_argument('--start-box', metavar='DX,DY,DTHETA',
                      help="half-widths of the random starts' box around the scenario's "
                           'start (default 0.5,0.5,0.3)')
    tune.add_argument('--seed', type=int, default=0, help='seed of the random starts')
    tune.add_argument('--dt', type=float, help='step (s); default from the scenario')
    tune.add_argument('--duration', type=float, help='length (s); default from the scenario')
    _add_backend_options(tune, 'processes (default: the number of CPUs)')
    tune.add_argument('--json', action='store_true', help='machine-readable output')
    tune.add_argument('--csv', metavar='FILE', help='write one line per gain pair')
    tune.add_argument('--plots', metavar='DIR', help='write the heat maps and Pareto fronts')
    tune.add_argument('--write-scenario', metavar='FILE',
                      help='write the scenario with the recommended gains (for run)')
    tune.add_argument('--quiet', action='store_true', help='no progress bar')
    tune.set_defaults(func=cmd_tune)

    reproduce = sub.add_parser('reproduce',
                               help="run the paper's scenarios through the stack, check claims")
    reproduce.add_argument('--out', default='reproduction', metavar='DIR',
                           help='output folder (default reproduction/)')
    reproduce.add_argument('--quick', action='store_true',
                           help='short runs: checks the structure, not the settling claims')
    reproduce.add_argument('--jobs', type=int, metavar='N',
                           help='runs at a time (default 4 with --quick, else 2)')
    reproduce.set_defaults(func=cmd_reproduce)

    fleet = sub.add_parser('fleet', help='several robots on one domain, a namespace each '
                           '(docs/fleet.md)')
    fleet.add_argument('file', metavar='FILE', help='the fleet file (robots, scenario, starts)')
    fleet.set_defaults(func=cmd_fleet)

    chaos = sub.add_parser('chaos', help='soak the realtime stack under random faults '
                           '(docs/chaos.md)')
    chaos.add_argument('--minutes', type=float, default=10.0, help='length (default 10)')
    chaos.add_argument('--seed', type=int, help="the fault plan's seed (default: random, "
                       'printed; the same seed gives the same plan)')
    chaos.add_argument('--out', metavar='DIR', help='output folder (default '
                       'bags/chaos-<time>-seed<seed>): plan, logs, bag, report.md')
    chaos.set_defaults(func=cmd_chaos)

    bag = sub.add_parser('bag', help='bag tools')
    bag_sub = bag.add_subparsers(dest='bag_command', metavar='TOOL', required=True)
    repair = bag_sub.add_parser('repair', help='recover a bag whose recorder was killed')
    repair.add_argument('bag', metavar='BAG', help='the bag folder (or its .mcap file)')
    repair.set_defaults(func=cmd_bag_repair)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `unicycle-tracking`; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except (UserError, CoreError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. piped into head
        sys.stderr.close()
        return 0


if __name__ == '__main__':
    sys.exit(main())
