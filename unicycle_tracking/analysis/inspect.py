"""`unicycle-tracking inspect`: the metrics, bounds and loop health of a recorded run.

A bag recorded by this stack, or one that holds only the reference, odometry and cmd_vel
(a real robot), is read by `analysis.load_run`, which recomputes e, mu, alpha and D from the
poses with the core; the numbers are the same either way. The gains come from
`<bag>.logs/run.json` beside the bag (written by `unicycle-tracking run`), else from a
scenario (`--scenario NAME|PATH`) or from `--k-e`/`--k-mu`; explicit flags win over run.json.

JSON (`inspect_bag(...).as_dict()`, `inspect --json`), schema_version 1. Keys are only
added within a version; a key that changes meaning or goes away bumps the version. Units:
m, rad, s; null where a value does not exist (e.g. a settling time never reached).

- schema_version: 1
- bag: the bag folder given (absolute); inspected: the folder read (a repaired temporary
  copy with --salvage, else the bag)
- scenario: name or null; scenario_file: path or null
- gains: {k_e, k_mu}; gains_source: 'run.json <path>', 'scenario <path>' or 'command line'
- envelope: {v_r_min, v_r_max, omega_r_max} or null; envelope_source: 'scenario',
  'run.json' or 'recorded reference'
- mode: 'lockstep', 'realtime' or null (unknown); dt, duration: the run's step and length
  from run.json or the scenario, or null
- topics_used: {odom, reference, reference_accel, cmd_vel}: the names read;
  topics_source: where they came from: 'run.json', 'by type' (no run.json: the one Odometry
  besides the reference, the one Twist/TwistStamped, the AccelStamped), 'defaults' or
  'arguments', with ' + command line' when flags replaced some
- tracking: {samples, duration, settle_5cm, settle_1cm, settle_etheta (first times after
  which ||e|| < 0.05 m, ||e|| < 0.01 m, |e_theta| < 0.01 rad hold), max_e, iae (integral of
  ||e||, m s), ise (of ||e||^2, m^2 s), max_mu, min_D (m/s), peak_v, peak_omega (of |omega|),
  effort (integral of v^2 + omega^2)}
- bounds: {s (51) or null, within_s: ||e|| < s held (null without s), d_positive: D > 0
  held, first_violation: {condition, t, value} or null, start: {e0_norm, mu0, e_theta0 of
  the first sample, q1_factor: the default reading (1.0, q1 = v_r_max, as the bound monitor
  and the paper's printed numbers), ok: that reading's verdict, readings: {printed (q1 =
  v_r_max), proof (q1 = 2 v_r_max): {q1_factor, e0_bound, mu0_bound, e_theta0_bound,
  alpha_max, e0_ok, mu0_ok, e_theta0_ok, ok}}} or null without an envelope}
- health: {
    topics: {name: {type, count, rate_hz, max_gap_s, gaps}}: from receipt (log) times, i.e.
      the recorder's clock (sim time in lockstep); gaps counts intervals longer than
      gap_factor times the topic's median interval;
    gap_factor: 2.0;
    lockstep: {expected_samples (round(duration / dt) + 1), distinct_odom_stamps,
      missed_steps, duplicate_odom} or null (realtime, or dt/duration unknown);
    odom_non_finite: poses with NaN/Inf (skipped); missing_reference: odometry samples
      inside the reference's span without a reference at their stamp (skipped);
      odom_before_reference, odom_after_reference: odometry before the trajectory started
      (before activation) and after it ended (not tracked, not a fault); cmd_vel_unmatched:
      samples without a command at or after their stamp (v, omega then are the law's);
    latency_s: {count, p50, p99, max} of command receipt minus odometry receipt, or null;
    latency_clock: 'sim' (lockstep: the recorder's sim clock, so usually 0), 'wall' or
      'unknown';
    controller: {dropped, non_finite, dropped_by_reason, source} as the controller reported
      them on /tracking/state and /diagnostics (nulls when it did not);
    node_warnings: {status name: message} of the last WARN or ERROR of each /diagnostics
      status other than the controller's bound monitor (e.g. a second cmd_vel publisher)}
- end: {reference_end_t: where the trajectory ended (the last pose of reference_path when
  the bag has it, as the controller stops there; else the last reference sample), stop_t:
  the first zero command stamped
  after it (null: none), stop_delay_s: stop_t - reference_end_t, driving_after_end:
  commands that move the robot stamped after the first odometry past the end (not a stop
  within the rate limits, not a turn in place), turning_after_end: commands turning in
  place to the final heading (v = 0), moved_after_end_m:
  odometry path length after the end, odom_after_end: odometry samples after it,
  stopped_before_end_t: the controller's last command, a zero stamped before the end (the
  run was stopped first; null otherwise)}; times on the tracking's t axis
- goals: [{id, kind, outcome, error_xy, error_yaw, accepted_t, decided_t, message}]: each
  trajectory the reference generator received at run time, from its statuses on
  /diagnostics and reference_trajectory/status (analysis.goal_log); kind
  'MultiDOFJointTrajectory', 'Path' or null; outcome succeeded, missed, replaced, stopped,
  refused or 'active' (no outcome recorded: the bag ended first); error_xy (m), error_yaw
  (rad): the deciding pose's distance from the goal's final pose, null when unknown;
  accepted_t, decided_t: s from the bag's start (its first message), null when not
  recorded; message: the generator's report of the outcome. [] when the bag has none
- warnings: [str]
- outputs: {csv, plots: {name: path}} (only when written)
"""

from __future__ import annotations

import contextlib
from dataclasses import asdict, dataclass, field
import json
import math
from pathlib import Path
import shutil
import tempfile
from typing import Any, Mapping

import numpy as np

from .goal_log import goal_lines
from .jsonout import plain
from .reader import (
    GAP_FACTOR, BagReadError, ControllerReport, RunData, TopicNames, TopicStats, load_run,
    read_goals)
from .text import num, verdict, when
from ..bag.writer import MCAP_MAGIC
from ..core.bounds import DEFAULT_Q1_FACTOR, READINGS, BoundReport, check_start, compute_bounds
from ..core.drops import drop_hint
from ..core.errors import CoreError
from ..core.law import Gains
from ..core.naming import ROOT, check_namespace, resolve_name
from ..core.metrics import TrackingMetrics, tracking_metrics
from ..core.profiles import Envelope
from ..core.scenario import Scenario, load_scenario, resolve_scenario_path
from ..core.simulator import SimResult, step_count

__all__ = [
    'DEFAULT_Q1_FACTOR',
    'SCHEMA_VERSION',
    'GainSource',
    'InspectError',
    'Inspection',
    'LatencyStats',
    'LockstepHealth',
    'LoopHealth',
    'find_topics',
    'format_table',
    'inspect_bag',
    'locate_bag',
    'resolve_gains',
    'run_info_path',
    'session_summary',
]

SCHEMA_VERSION = 1
REPAIR_HINT = 'run `unicycle-tracking bag repair {bag}` (or inspect it with --salvage)'


class InspectError(CoreError):
    """A bag or its gains cannot be inspected; the message is one line."""


class SeveralRobotsError(InspectError):
    """The bag holds several robots' stacks (namespaces) and none was chosen."""

    def __init__(self, folder: Path, namespaces: list[str]) -> None:
        super().__init__(f'{folder}: the bag holds {len(namespaces)} robots '
                         f'({", ".join(namespaces)}) and no run.json: choose one with '
                         '--namespace')
        self.namespaces = namespaces


@dataclass(frozen=True)
class GainSource:
    """Where the gains, the envelope and the run's timing came from."""

    gains: Gains
    source: str
    scenario: Scenario | None = None
    name: str | None = None
    envelope: Envelope | None = None
    envelope_source: str | None = None
    dt: float | None = None
    duration: float | None = None
    realtime: bool | None = None
    law: str = 'cascade'  # the law the run used (run.json); the bounds are the cascade's


# ---------------------------------------------------------------------------------------
# Finding the bag and checking that it can be read.

def run_info_path(bag: Path) -> Path:
    """Return where `unicycle-tracking run` keeps run.json for a bag folder."""
    return bag.parent / f'{bag.name}.logs' / 'run.json'


# Bag files rosbags reads that are not plain MCAP: SQLite, and files compressed whole
# (`ros2 bag record --compression-mode file`).
OTHER_STORAGE = ('.db3', '.db3.zstd', '.mcap.zstd')


def _mcap_state(file: Path) -> str:
    """Return 'ok', 'empty', 'not-mcap', 'unreadable' or 'unfinished' for one .mcap file.

    Finished means the file ends with the footer magic and a summary that reads (perhaps
    without statistics: a writer may leave them out), which is what a recorder that was
    killed never writes.
    """
    from mcap.reader import make_reader

    try:
        with file.open('rb') as stream:
            head = stream.read(len(MCAP_MAGIC))
            if not head:
                return 'empty'
            if head != MCAP_MAGIC:
                return 'not-mcap'
            stream.seek(0, 2)
            if stream.tell() < 2 * len(MCAP_MAGIC):
                return 'unfinished'
            stream.seek(-len(MCAP_MAGIC), 2)
            if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                return 'unfinished'
            stream.seek(0)
            try:
                make_reader(stream).get_summary()  # None: a finished file without summary
            except Exception:  # mcap raises several types for a damaged summary
                return 'unfinished'
    except OSError:
        return 'unreadable'
    return 'ok'


def locate_bag(path: str | Path) -> tuple[Path, str]:
    """Return (bag folder, state) for a bag folder or its .mcap file.

    state is 'ok' or 'unfinished' (an MCAP file without summary or a bag without
    metadata.yaml: what a killed recorder leaves). Raises InspectError for a missing path,
    an empty folder, an empty or non-MCAP file.
    """
    path = Path(path)
    if not path.exists():
        raise InspectError(f'{path}: no such bag')
    if path.is_file() and path.suffix != '.mcap' and (path.parent / 'metadata.yaml').exists() \
            and path.name.endswith(OTHER_STORAGE):
        return path.parent, _folder_state(path.parent)  # a file of an SQLite or compressed bag
    if path.is_file():
        state = _mcap_state(path)
        if state == 'empty':
            raise InspectError(f'{path}: the file is empty (0 bytes), not a bag')
        if state in ('not-mcap', 'unreadable'):
            raise InspectError(f'{path}: not a bag: not an MCAP file '
                               '(it does not start with the MCAP magic)')
        bag = path.parent
        if not (bag / 'metadata.yaml').exists():
            return bag, 'unfinished'
        return bag, _folder_state(bag)
    if not path.is_dir():
        raise InspectError(f'{path}: not a bag folder or an MCAP file')
    if not any(path.iterdir()):
        raise InspectError(f'{path}: the folder is empty, not a bag')
    return path, _folder_state(path)


def _folder_state(bag: Path) -> str:
    files = sorted(p for p in bag.glob('*.mcap') if p.is_file())
    has_meta = (bag / 'metadata.yaml').exists()
    if not files:
        if has_meta and any(p.name.endswith(OTHER_STORAGE) for p in bag.iterdir()):
            return 'ok'  # an SQLite bag, or a file-compressed one: rosbags reads them
        others = ', '.join(sorted(p.name for p in bag.iterdir())[:5])
        raise InspectError(f'{bag}: not a bag: no .mcap file in the folder (it has: {others})')
    for file in files:
        state = _mcap_state(file)
        if state == 'empty':
            raise InspectError(f'{file}: the file is empty (0 bytes); the recorder wrote '
                               'nothing, there is nothing to inspect')
        if state in ('not-mcap', 'unreadable'):
            raise InspectError(f'{file}: not an MCAP file (it does not start with the MCAP '
                               'magic); is this a bag?')
        if state == 'unfinished':
            return 'unfinished'
    return 'ok' if has_meta else 'unfinished'


def _salvaged_copy(bag: Path, workdir: Path) -> tuple[Path, str]:
    """Repair a copy of the bag in workdir; return it and a warning for the output."""
    from ..bag import BagError, repair_bag

    copy = workdir / bag.name
    copy.mkdir()
    for item in bag.iterdir():
        if item.is_file() and (item.suffix in ('.mcap', '.yaml')):
            shutil.copy2(item, copy / item.name)
    try:
        report = repair_bag(copy)
    except BagError as exc:
        raise InspectError(f'{bag}: cannot salvage the bag: {exc}') from None
    lost = sum(f.messages_lost for f in report.files)
    return copy, (f'the bag is unfinished or damaged: inspected a repaired temporary copy '
                  f'({report.message_count} messages recovered, '
                  + (f'{lost} lost in corrupt chunks, ' if lost else '')
                  + f'{report.bytes_discarded} bytes discarded); '
                  f'run `unicycle-tracking bag repair {bag}` to fix it')


# ---------------------------------------------------------------------------------------
# Gains.

def _recorded_names(bag: Path) -> TopicNames | None:
    """Return the topic names a `run` wrote into its run.json (remapped odom/cmd_vel)."""
    path = run_info_path(bag)
    if not path.is_file():
        return None
    try:
        topics = _load_run_json(path).get('topics')
    except (InspectError, AttributeError):
        return None  # _read_run_info says what is wrong with it
    if not isinstance(topics, dict):
        return None
    default = TopicNames()
    return TopicNames(**{k: str(topics.get(k, getattr(default, k)))
                         for k in ('odom', 'reference', 'reference_accel', 'cmd_vel')},
                      namespace=recorded_namespace(bag))


def recorded_namespace(bag: Path) -> str:
    """Return the namespace a `run` recorded in its run.json (the root without one)."""
    with contextlib.suppress(OSError, UnicodeDecodeError, json.JSONDecodeError,
                             AttributeError, CoreError):
        return check_namespace(str(json.loads(
            run_info_path(bag).read_text(encoding='utf-8')).get('namespace') or '/'))
    return ROOT


def names_in(namespace: str) -> TopicNames:
    """Return the stack's topic names in `namespace` (run's, unremapped)."""
    return TopicNames(resolve_name(namespace, 'odom'), resolve_name(namespace, 'reference'),
                      resolve_name(namespace, 'reference/accel'),
                      resolve_name(namespace, 'cmd_vel'), namespace=namespace)


def _load_run_json(path: Path) -> Any:
    """Parse a run.json: a regular file of at most 1 MiB; InspectError naming the problem."""
    from ..core.textfiles import SCENARIO_FILE_LIMIT, read_bounded

    data = read_bounded(path, limit=SCENARIO_FILE_LIMIT, what='run.json', error=InspectError)
    try:
        return json.loads(data.decode('utf-8'))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        # RecursionError: nesting deeper than the interpreter's stack (a hostile file).
        problem = 'nested too deep' if isinstance(exc, RecursionError) else exc
        raise InspectError(f'{path}: cannot read run.json: {problem}') from None


def _read_run_info(path: Path) -> dict[str, Any]:
    info = _load_run_json(path)
    if not isinstance(info, dict) or not isinstance(info.get('gains'), dict):
        raise InspectError(f'{path}: run.json has no gains')
    return info


def _envelope(data: Any) -> Envelope | None:
    try:
        return Envelope(float(data['v_r_min']), float(data['v_r_max']),
                        float(data['omega_r_max']))
    except (CoreError, KeyError, TypeError, ValueError):
        return None


def resolve_gains(
    bag: Path, *, scenario: str | None = None, k_e: float | None = None,
    k_mu: float | None = None,
) -> GainSource:
    """Return the gains for a bag: --scenario, else run.json, else --k-e/--k-mu.

    --k-e/--k-mu override whichever source gives the rest. Raises InspectError if there
    is no source of gains.
    """
    gain_overrides = {k: v for k, v in (('gains.k_e', k_e), ('gains.k_mu', k_mu))
                      if v is not None}
    flags = ' (gains from --k-e/--k-mu)' if gain_overrides else ''
    sc: Scenario | None
    if scenario is not None:
        path = resolve_scenario_path(scenario)
        sc = load_scenario(path, **{k: float(v) for k, v in gain_overrides.items()})
        return GainSource(sc.gains, f'scenario {path}{flags}', sc, sc.name, sc.envelope,
                          'scenario', sc.dt, sc.duration, None)
    info_path = run_info_path(bag)
    if info_path.exists():
        info = _read_run_info(info_path)
        try:
            gains = Gains(float(info['gains']['k_e']), float(info['gains']['k_mu']))
            if gain_overrides:
                gains = Gains(float(gain_overrides.get('gains.k_e', gains.k_e)),
                              float(gain_overrides.get('gains.k_mu', gains.k_mu)))
        except (CoreError, KeyError, TypeError, ValueError) as exc:
            raise InspectError(f'{info_path}: bad gains in run.json: {exc}') from None
        try:
            overrides = {str(k): v for k, v in dict(info.get('overrides') or {}).items()}
            sc = load_scenario(info['scenario_file'], namespace=recorded_namespace(bag),
                               **overrides)
        except (CoreError, KeyError, TypeError, ValueError):
            sc = None  # the scenario file moved: run.json alone still has what we need
        envelope = _envelope(info.get('envelope') or {})
        env_source = 'run.json'
        if envelope is None and sc is not None:
            envelope, env_source = sc.envelope, 'scenario'

        def num(key: str) -> float | None:
            value = info.get(key)
            return float(value) if isinstance(value, (int, float)) else None

        realtime = info.get('realtime')
        law = info.get('law')
        return GainSource(gains, f'run.json {info_path}{flags}', sc,
                          info.get('scenario') or (sc.name if sc else None), envelope,
                          env_source if envelope is not None else None, num('dt'),
                          num('duration'), realtime if isinstance(realtime, bool) else None,
                          law if isinstance(law, str) else 'cascade')
    if k_e is not None and k_mu is not None:
        try:
            gains = Gains(float(k_e), float(k_mu))
        except CoreError as exc:
            raise InspectError(f'bad gains: {exc}') from None
        return GainSource(gains, 'command line')
    missing = 'give both --k-e and --k-mu' if gain_overrides else \
        'give --scenario NAME|PATH or --k-e and --k-mu'
    raise InspectError(f'{bag}: no gains to recompute the run with: no run.json beside the '
                       f'bag ({info_path}); {missing}')


# ---------------------------------------------------------------------------------------
# Loop health: what the reader's one pass saw, and what it means for the run's mode.

@dataclass(frozen=True)
class LockstepHealth:
    """Lockstep steps against the odometry recorded (expected: round(duration / dt) + 1)."""

    expected_samples: int
    distinct_odom_stamps: int
    missed_steps: int
    duplicate_odom: int


@dataclass(frozen=True)
class LatencyStats:
    """Command receipt minus odometry receipt (s), over the samples with a command."""

    count: int
    p50: float
    p99: float
    max: float


@dataclass(frozen=True)
class LoopHealth:
    """The `health` part of an inspection (see the module docstring for each field)."""

    topics: dict[str, TopicStats]
    gap_factor: float
    lockstep: LockstepHealth | None
    odom_non_finite: int
    missing_reference: int
    odom_before_reference: int
    odom_after_reference: int
    cmd_vel_unmatched: int
    latency_s: LatencyStats | None
    latency_clock: str
    controller: ControllerReport
    node_warnings: dict[str, str]

    def as_dict(self) -> dict[str, Any]:
        """Return the documented JSON of the health part."""
        return asdict(self)


# ---------------------------------------------------------------------------------------
# The inspection.

@dataclass
class Inspection:
    """A recorded run, its metrics and its loop health; `as_dict()` is the JSON."""

    bag: Path
    inspected: Path
    source: GainSource
    names: TopicNames
    run: RunData
    metrics: TrackingMetrics
    health: LoopHealth
    bounds: dict[str, BoundReport] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    outputs: dict[str, Any] = field(default_factory=dict)
    topics_source: str = 'arguments'

    @property
    def title(self) -> str:
        """Return 'scenario: k_e = ..., k_mu = ...' for figure titles."""
        g = self.source.gains
        return f'{self.source.name or self.bag.name}: k_e = {g.k_e:g}, k_mu = {g.k_mu:g}'

    @property
    def mode(self) -> str | None:
        """Return 'lockstep', 'realtime' or None (unknown)."""
        return _mode(self.source, self.run, self.names.odom)

    def start_check(self, reading: str = 'printed') -> dict[str, Any] | None:
        """Return the start check of one reading as plain data (None without bounds)."""
        report = self.bounds.get(reading)
        if report is None:
            return None
        r = self.run.result
        check = check_start(report, float(r.e_x[0]), float(r.e_y[0]), float(r.e_theta[0]),
                            float(r.mu[0]))
        return {'q1_factor': report.q1_factor, 'e0_bound': report.e0_bound,
                'mu0_bound': report.mu0_bound, 'e_theta0_bound': report.e_theta0_bound,
                'alpha_max': report.alpha_max, 'e0_ok': check.e0_ok, 'mu0_ok': check.mu0_ok,
                'e_theta0_ok': check.e_theta0_ok, 'ok': check.ok}

    def as_dict(self) -> dict[str, Any]:
        """Return the documented JSON (see the module docstring)."""
        m = self.metrics.as_dict()
        tracking = {k: m[k] for k in (
            'samples', 'duration', 'settle_5cm', 'settle_1cm', 'settle_etheta', 'max_e', 'iae',
            'ise', 'max_mu', 'min_D', 'peak_v', 'peak_omega', 'effort')}
        r = self.run.result
        start = None
        if self.bounds:
            readings = {name: self.start_check(name) for name in READINGS}
            default = readings[next(n for n, f in READINGS.items() if f == DEFAULT_Q1_FACTOR)]
            start = {'e0_norm': float(math.hypot(r.e_x[0], r.e_y[0])), 'mu0': float(r.mu[0]),
                     'e_theta0': float(r.e_theta[0]), 'q1_factor': DEFAULT_Q1_FACTOR,
                     'ok': default['ok'] if default else None,
                     'readings': readings}
        env = self.source.envelope
        data = {
            'schema_version': SCHEMA_VERSION,
            'bag': str(self.bag.resolve()),
            'inspected': str(self.inspected.resolve()),
            'scenario': self.source.name,
            'scenario_file': self.source.scenario.source if self.source.scenario else None,
            'gains': {'k_e': self.source.gains.k_e, 'k_mu': self.source.gains.k_mu},
            'gains_source': self.source.source,
            'envelope': None if env is None else {
                'v_r_min': env.v_r_min, 'v_r_max': env.v_r_max, 'omega_r_max': env.omega_r_max},
            'envelope_source': self.source.envelope_source,
            'mode': self.mode,
            'dt': self.source.dt,
            'duration': self.source.duration,
            'topics_used': {'odom': self.names.odom, 'reference': self.names.reference,
                            'reference_accel': self.names.reference_accel,
                            'cmd_vel': self.names.cmd_vel},
            'topics_source': self.topics_source,
            'tracking': tracking,
            'bounds': {'s': m['s'], 'within_s': m['within_s'], 'd_positive': m['d_positive'],
                       'first_violation': m['first_violation'], 'start': start},
            'health': self.health.as_dict(),
            'end': self.end_data(),
            'goals': [g.as_dict() for g in self.run.goals],
            'warnings': list(self.warnings),
        }
        if self.outputs:
            data['outputs'] = self.outputs
        cleaned: dict[str, Any] = plain(data)
        return cleaned

    def end_data(self) -> dict[str, Any] | None:
        """Return the end of the run (see the module docstring), or None."""
        end = self.run.end
        if end is None:
            return None

        def t(ns: int | None) -> float | None:
            return None if ns is None else (ns - self.run.t0_ns) * 1e-9

        return {'reference_end_t': t(end.reference_end_ns), 'stop_t': t(end.stop_ns),
                'stop_delay_s': None if end.stop_ns is None
                else (end.stop_ns - end.reference_end_ns) * 1e-9,
                'driving_after_end': end.driving, 'turning_after_end': end.turning,
                'moved_after_end_m': end.moved,
                'odom_after_end': end.odom_after,
                'stopped_before_end_t': t(end.stopped_before_end_ns)}

    # -- outputs ---------------------------------------------------------------------------

    def write_csv(self, path: str | Path) -> Path:
        """Write the time series in the simulator's CSV columns."""
        path = Path(path)
        if path.is_dir():
            raise InspectError(f'{path}: is a folder; give the CSV file to write')
        if not path.parent.is_dir():
            raise InspectError(f'{path}: the folder {path.parent} does not exist')
        try:
            self.run.result.write_csv(path)
        except OSError as exc:
            raise InspectError(f'{path}: cannot write the CSV: {exc.strerror}') from None
        self.outputs['csv'] = str(path)
        return path

    def write_plots(self, folder: str | Path, *, prefix: str = '') -> dict[str, Path]:
        """Write the PNG figures (see plots.plot_run) into folder; return their paths."""
        from .plots import plot_run

        folder = Path(folder)
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InspectError(f'{folder}: cannot create the folder: {exc.strerror}') from None
        mu_bound = self.bounds.get('printed')
        try:
            written = plot_run(self.run.result, folder, title=self.title, s=self.metrics.s,
                               mu_bound=mu_bound.mu0_bound if mu_bound else None,
                               prefix=prefix)
        except OSError as exc:
            raise InspectError(f'{folder}: cannot write the figures: {exc}') from None
        paths = {name: path for name, (path, _) in written.items()}
        self.outputs['plots'] = {name: str(p) for name, p in paths.items()}
        return paths

    def table(self) -> str:
        """Return the compact table for people."""
        return format_table(self.as_dict())


def _recorded_envelope(run: RunData) -> Envelope | None:
    r = run.result
    return _envelope({'v_r_min': float(np.min(r.v_r)), 'v_r_max': float(np.max(r.v_r)),
                      'omega_r_max': float(np.max(np.abs(r.omega_r)))})


def _normal(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


def inspect_bag(
    bag: str | Path,
    *,
    scenario: str | None = None,
    k_e: float | None = None,
    k_mu: float | None = None,
    names: TopicNames | None = None,
    salvage: bool = False,
    topic_overrides: Mapping[str, str] | None = None,
    namespace: str | None = None,
) -> Inspection:
    """Read a bag, recompute the run with the core and measure it.

    The topics: `names` if given; else run.json's, else found by type in the bag (see
    find_topics), else the defaults; `topic_overrides` ({role: name}) replace single ones.
    `namespace` chooses the robot: its topics, and only its statuses on /diagnostics (by
    default run.json's namespace, else the one the bag's topics show; SeveralRobotsError
    when they show several).

    Raises InspectError (a CoreError) with a one-line message for a bag that cannot be
    read, lacks the topics, or has no source of gains. An unfinished bag (killed recorder)
    is an error that names `unicycle-tracking bag repair`, unless salvage=True: then a
    repaired temporary copy is inspected and the bag is left as it is.
    """
    folder, state = locate_bag(bag)
    names, topics_source = _topic_names(folder, state, names, topic_overrides or {},
                                        None if namespace is None else check_namespace(
                                            namespace, '--namespace'))
    source = resolve_gains(folder, scenario=scenario, k_e=k_e, k_mu=k_mu)
    warnings: list[str] = []
    with tempfile.TemporaryDirectory(prefix='unicycle-inspect-') as tmp:
        target = folder
        if state == 'unfinished':
            if not salvage:
                raise InspectError(
                    f'{folder}: unfinished bag (an MCAP file without its summary, or no '
                    'metadata.yaml: was the recorder killed?); '
                    + REPAIR_HINT.format(bag=folder))
            target, warning = _salvaged_copy(folder, Path(tmp))
            warnings.append(warning)
        while True:
            try:
                run = load_run(target, source.gains, names=names)
                break
            except BagReadError as exc:
                error = str(exc).replace(str(target), str(folder))
            except ImportError:
                raise  # a broken install, not a damaged bag: say so with the traceback
            except Exception as exc:  # rosbags raises many types for damaged data
                error = f'{folder}: cannot read the bag: {exc}; ' + REPAIR_HINT.format(bag=folder)
            if not salvage or target != folder:
                raise InspectError(error) from None
            # A finished bag with damaged data (a chunk's CRC): inspect a repaired copy.
            target, warning = _salvaged_copy(folder, Path(tmp))
            warnings.append(warning)
    inspection = _measure(Path(bag), target, source, names, run, warnings)
    inspection.topics_source = topics_source
    return inspection


def session_summary(bag: Path) -> tuple[str, Inspection | None]:
    """Return the summary of a bring-up's bag, and its inspection if it has one.

    A bring-up may have tracked nothing (no trajectory came, or none while the robot's
    odometry was recorded): then the summary says why, with the goal table if there are
    goals, instead of failing.
    """
    try:
        inspection = inspect_bag(bag)
    except CoreError as exc:
        try:
            folder = locate_bag(bag)[0]
            goals = [g.as_dict() for g in read_goals(folder, recorded_namespace(folder))]
        except CoreError:
            goals = []
        lines = [f'nothing tracked to summarise: {exc}']
        if goals:
            lines += ['', *goal_lines(goals)]
        else:
            lines.append('no goals recorded (no trajectory was received, or the generator does '
                         'not report goals)')
        return '\n'.join(lines), None
    return inspection.table(), inspection


def _mode(source: GainSource, run: RunData, odom_topic: str) -> str | None:
    """Return 'lockstep' or 'realtime' as run.json (or the scenario) says, else a guess.

    The guess: lockstep when the bag has one /clock message per odometry message (the
    plant publishes /clock with each step's odometry, and only in lockstep). A simulator's
    /clock (Gazebo's, at its own rate) beside the odometry does not make a run lockstep.
    """
    if source.realtime is not None:
        return 'realtime' if source.realtime else 'lockstep'
    clock, odom = run.topics.get('/clock'), run.topics.get(odom_topic)
    if clock is not None and odom is not None and odom.count > 0 \
            and abs(clock.count - odom.count) <= max(2, 0.02 * odom.count):
        return 'lockstep'
    return None


ROLES = ('odom', 'reference', 'reference_accel', 'cmd_vel')
ODOMETRY = 'nav_msgs/msg/Odometry'
TWISTS = ('geometry_msgs/msg/Twist', 'geometry_msgs/msg/TwistStamped')
ACCEL = 'geometry_msgs/msg/AccelStamped'


def _topic_names(folder: Path, state: str, names: TopicNames | None,
                 overrides: Mapping[str, str], namespace: str | None = None
                 ) -> tuple[TopicNames, str]:
    """Return the topics to read and where they came from (see inspect_bag)."""
    unknown = sorted(set(overrides) - set(ROLES))
    if unknown:
        raise InspectError(f'unknown topic role(s) {", ".join(unknown)}')
    if names is not None:
        source = 'arguments'
    else:
        recorded = _recorded_names(folder)
        if recorded is not None and namespace in (None, recorded.namespace):
            names, source = recorded, 'run.json'
        elif namespace is not None:
            names, source = names_in(namespace), f'namespace {namespace}'
        else:
            found = find_topics(folder, overrides) if state == 'ok' else None
            names, source = (found, 'by type') if found is not None else \
                (TopicNames(), 'defaults')
    if overrides:
        names = TopicNames(**{**{r: getattr(names, r) for r in ROLES}, **overrides},
                           namespace=names.namespace)
        source += ' + command line'
    return TopicNames(*(_normal(getattr(names, r)) for r in ROLES),
                      namespace=names.namespace), source


def find_topics(folder: Path, given: Mapping[str, str] | None = None) -> TopicNames | None:
    """Find the four topics of a bag by their types (a bag without run.json).

    Roles in `given` ({role: name}, from flags) are taken as they are.
    The reference is /reference (else the one Odometry topic ending in /reference), the
    odometry the one other Odometry topic (or /odom among several), the command the one
    Twist or TwistStamped topic (or /cmd_vel among several), the accelerations /reference/accel
    or the one AccelStamped topic. Returns None for a bag that cannot be read here (the
    reader reports it). Raises InspectError when a choice is ambiguous, naming the flag.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    try:
        with AnyReader([folder], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
    except Exception:  # rosbags raises several types; load_run reports them
        return None
    default = TopicNames()
    given = {role: _normal(name) for role, name in (given or {}).items()}

    def pick(role: str, candidates: list[str], what: str) -> str:
        if role in given:
            return given[role]
        preferred = getattr(default, role)
        if len(candidates) == 1:
            return candidates[0]
        if preferred in candidates or not candidates:
            return preferred
        raise InspectError(f'{folder}: the bag has several {what} topics '
                           f'({", ".join(sorted(candidates))}) and no run.json: choose one '
                           f'with --{role.replace("_", "-")}-topic')

    odometry = sorted(t for t, m in types.items() if m == ODOMETRY)
    robots = sorted({t.rpartition('/')[0] or ROOT for t in odometry if t.endswith('/reference')})
    if len(robots) > 1 and 'reference' not in given:
        raise SeveralRobotsError(folder, robots)
    if len(robots) == 1 and robots[0] != ROOT and not given:
        return names_in(robots[0])  # one robot, in a namespace
    reference = pick('reference', [t for t in odometry if t.endswith('/reference')],
                     'reference')
    odom = pick('odom', [t for t in odometry if t != reference], 'odometry')
    cmd = pick('cmd_vel', sorted(t for t, m in types.items() if m in TWISTS), 'command')
    accel = pick('reference_accel', sorted(t for t, m in types.items() if m == ACCEL),
                 'reference acceleration')
    return TopicNames(odom, reference, accel, cmd)


def _measure(bag: Path, target: Path, source: GainSource, names: TopicNames, run: RunData,
             warnings: list[str]) -> Inspection:
    r = run.result
    envelope = source.envelope
    if envelope is None:
        envelope = _recorded_envelope(run)
        if envelope is not None:
            source = GainSource(source.gains, source.source, source.scenario, source.name,
                                envelope, 'recorded reference', source.dt, source.duration,
                                source.realtime, source.law)
        else:
            warnings.append('no envelope (v_r_min <= 0 in the recorded reference): no bounds')
    bounds = {}
    if source.law != 'cascade':
        warnings.append(f"the run used the {source.law} law: the paper's bounds do not apply "
                        'to it; mu, alpha, D and the bound checks here are those of the cascade '
                        f'law with k_e = {source.gains.k_e:g}, k_mu = {source.gains.k_mu:g}, '
                        'recomputed from the poses')
    if envelope is not None:
        bounds = {name: compute_bounds(source.gains, envelope, q1_factor=f)
                  for name, f in READINGS.items()}
    s = bounds['printed'].s if bounds else None
    metrics = tracking_metrics(r.t, r.e_x, r.e_y, r.e_theta, r.mu, r.D, r.v, r.omega, s=s)
    samples = len(r.t)
    if samples < 2:
        warnings.append(f'only {samples} tracking sample: no duration, rates, settling or '
                        'error integrals can be measured; the metrics describe its instant')
    mode = _mode(source, run, names.odom)
    lockstep = None
    if mode == 'lockstep' and source.dt and source.duration:
        expected = step_count(source.duration, source.dt) + 1
        distinct = run.distinct_odom_stamps
        lockstep = LockstepHealth(expected, distinct, max(0, expected - distinct),
                                  run.odom_messages - distinct)
        if expected > distinct:
            warnings.append(f'lockstep: {expected - distinct} of {expected} steps missing '
                            'from the odometry')
    lat = run.latencies
    health = LoopHealth(
        topics=run.topics, gap_factor=GAP_FACTOR, lockstep=lockstep,
        odom_non_finite=run.odom_non_finite, missing_reference=run.missing_reference,
        odom_before_reference=run.before_reference, odom_after_reference=run.after_reference,
        cmd_vel_unmatched=samples - int(lat.size),
        latency_s=None if lat.size == 0 else LatencyStats(
            int(lat.size), float(np.percentile(lat, 50)), float(np.percentile(lat, 99)),
            float(lat.max())),
        latency_clock={'lockstep': 'sim', 'realtime': 'wall'}.get(mode or '', 'unknown'),
        controller=run.controller, node_warnings=run.node_warnings)
    cmd_stats = run.topics.get(names.cmd_vel)
    if cmd_stats is None or cmd_stats.count == 0:
        warnings.append(f"no {names.cmd_vel} messages: v and omega are the law's, recomputed")
    if names.reference_accel not in run.topics:
        warnings.append(f"no {names.reference_accel}: alpha' without the reference "
                        'accelerations (e, mu, alpha, D are unaffected)')
    if run.missing_reference:
        warnings.append(f'{run.missing_reference} odometry samples inside the trajectory had '
                        'no reference at their stamp and were skipped')
    for name, message in run.node_warnings.items():
        warnings.append(f'{name}: {message}')
    end = run.end
    if end is not None and end.odom_after and end.stop_ns is None \
            and end.stopped_before_end_ns is None:
        warnings.append(f'no zero command after the reference ended; the robot moved '
                        f'{end.moved:.3f} m after it (odometry)')
    warnings.extend(_controller_warnings(run, names))
    cmd_stats = run.topics.get(names.cmd_vel)
    if cmd_stats is not None and cmd_stats.count:
        warnings.extend(_motion_warnings(r, names))
    if run.odom_non_finite:
        warnings.append(f'{run.odom_non_finite} odometry poses were not finite and were '
                        'skipped')
    repeated = run.odom_messages - run.distinct_odom_stamps
    if repeated and mode != 'lockstep':  # in lockstep a repeat is a re-sent step
        warnings.append(f'{repeated} of {run.odom_messages} odometry messages repeat an '
                        'earlier stamp and were skipped (is the odometry stamped per message?)')
    warnings.extend(run.warnings)
    warnings.extend(f'{g.message or f"goal {g.id} missed"}' for g in run.goals
                    if g.outcome == 'missed')
    return Inspection(bag=bag if bag.is_dir() else bag.parent, inspected=target,
                      source=source, names=names, run=run, metrics=metrics, health=health,
                      bounds=bounds, warnings=warnings)


def _controller_warnings(run: RunData, names: TopicNames) -> list[str]:
    """Say what the controller dropped and when it stopped the robot, from its reports."""
    out = []
    for key, n in run.controller.dropped_by_reason.items():
        topic, _, reason = key.partition(':')
        if n and topic == 'odom':
            out.append(f'the controller dropped {n} {names.odom} messages: '
                       f'{drop_hint(reason)}')
    for stamp, message in run.controller_errors:
        if stamp < run.t0_ns:
            continue  # before tracking: waiting for the first odometry after activation
        out.append(f'the controller reported ERROR at t = {(stamp - run.t0_ns) * 1e-9:.2f} s: '
                   f'{message}')
    return out


def _motion_warnings(r: SimResult, names: TopicNames) -> list[str]:
    """Say when the commands did not drive the robot: all zero, or the robot did not move."""
    if len(r.t) < 2:
        return []
    commanded = float(np.sum(np.abs(r.v[:-1]) * np.diff(r.t)))  # distance commanded (m)
    moved = float(np.sum(np.hypot(np.diff(r.x), np.diff(r.y))))
    if not np.any(r.v) and not np.any(r.omega):
        return [f'every command on {names.cmd_vel} was zero: the robot was not driven '
                '(was its odometry dropped, or stale? see above)']
    if commanded > 0.5 and moved < 0.05 * commanded:
        return [f'the robot moved {moved:.3f} m while commanded {commanded:.3f} m: does the '
                f'base receive {names.cmd_vel} (its type, its remap)?']
    return []


# ---------------------------------------------------------------------------------------
# The table for people.

def _end_line(end: dict[str, Any]) -> str:
    line = f"end       the reference ended at t = {end['reference_end_t']:.2f} s"
    if end.get('stopped_before_end_t') is not None:
        line += (f"; the run was stopped before: the last command, zero, at "
                 f"t = {end['stopped_before_end_t']:.3f} s")
    if not end['odom_after_end']:
        return line + ' (no odometry after it)'
    if end['stop_t'] is not None:
        line += (f"; zero commanded at t = {end['stop_t']:.3f} s "
                 f"({end['stop_delay_s'] * 1e3:.0f} ms later)")
    else:
        line += '; NO zero command after it'
    if end['driving_after_end']:
        line += f" ({end['driving_after_end']} non-zero commands after it)"
    if end.get('turning_after_end'):
        line += f"; it turned in place to the final heading ({end['turning_after_end']} commands)"
    return line + f"; the robot moved {end['moved_after_end_m']:.3f} m after the end (odometry)"


_TOPIC_SOURCES = {'run.json': 'from run.json', 'by type': 'found by type in the bag',
                  'defaults': 'the defaults', 'arguments': 'as given'}


def format_table(data: dict[str, Any]) -> str:
    """Format the JSON of an inspection as a compact table."""
    g, tr, b, h = data['gains'], data['tracking'], data['bounds'], data['health']
    timing = ''
    if data['dt'] is not None:
        timing = f", dt = {data['dt']:g} s, duration {data['duration']:g} s"
    lines = [
        f"bag       {data['bag']}",
        f"scenario  {data['scenario'] or '-'}: k_e = {g['k_e']:g}, k_mu = {g['k_mu']:g} "
        f"(from {data['gains_source']})",
        f"mode      {data['mode'] or 'unknown'}{timing}",
        f"topics    odom {data['topics_used']['odom']}, reference "
        f"{data['topics_used']['reference']}, cmd_vel {data['topics_used']['cmd_vel']} "
        f"({_TOPIC_SOURCES.get(data['topics_source'].split(' + ')[0], '?')}"
        f"{'; flags replaced some' if ' + ' in data['topics_source'] else ''})",
        '',
        'tracking (e, mu, alpha, D recomputed from the poses with the core)',
        f"  samples {tr['samples']}, {tr['duration']:.2f} s",
        f"  ||e|| < 5 cm from {when(tr['settle_5cm'])}, < 1 cm from "
        f"{when(tr['settle_1cm'])}; |e_theta| < 0.01 rad from {when(tr['settle_etheta'])}",
        f"  max ||e|| {num(tr['max_e'], '.4f', 'm')}; IAE {num(tr['iae'], '.4f', 'm s')}, "
        f"ISE {num(tr['ise'], '.4f', 'm^2 s')}",
        f"  max |mu| {num(tr['max_mu'], '.4f', 'rad')}, min D {num(tr['min_D'], '.4f', 'm/s')}",
        f"  peak v {num(tr['peak_v'], '.3f', 'm/s')}, peak |omega| "
        f"{num(tr['peak_omega'], '.3f', 'rad/s')}, effort {num(tr['effort'], '.3f')} "
        '(int v^2 + omega^2 dt)',
        '',
        'bounds',
    ]
    if b['s'] is None:
        lines.append('  no envelope: no bound s')
    else:
        lines.append(f"  (51) ||e|| < s = {b['s']:.3f} m: "
                     f"{'held' if b['within_s'] else 'VIOLATED'}; D > 0: "
                     f"{'held' if b['d_positive'] else 'VIOLATED'}")
    v = b['first_violation']
    lines.append('  first violation: none' if v is None else
                 f"  first violation: {v['condition']} fails at t = {v['t']:.2f} s "
                 f"(value {num(v['value'], '.4g')})")
    start = b['start']
    if start is not None:
        lines.append(f"  start: ||e(t0)|| {start['e0_norm']:.3f} m, |mu(t0)| "
                     f"{abs(start['mu0']):.3f} rad, |e_theta(t0)| {abs(start['e_theta0']):.3f} "
                     f'rad (envelope from {data["envelope_source"]})')
        for name, label in (('printed', 'q1 = v_r,max (default)'),
                            ('proof', 'q1 = 2 v_r,max (the proof)')):
            r = start['readings'][name]
            lines.append(
                f"    {label:<26} (54) < {r['e0_bound']:.3f} {verdict(r['e0_ok'])}, "
                f"(55) < {r['mu0_bound']:.3f} {verdict(r['mu0_ok'])}, "
                + (f"e_theta < {r['e_theta0_bound']:.3f} {verdict(r['e_theta0_ok'])}"
                   if r['e_theta0_bound'] > 0.0 else 'e_theta: empty (no start satisfies it)'))
    # Columns as wide as the longest name (at least 20 and 36), so that none runs into the next.
    width = max([20, *(len(topic) + 2 for topic in h['topics'])])
    type_width = max([36, *(len(t['type'] or '-') + 2 for t in h['topics'].values())])
    lines += ['', 'loop health (receipt times of the recorder'
              + (', on the sim clock, which it receives in bursts: a gap here is the '
                 "recorder's, missed steps are counted below)" if data['mode'] == 'lockstep'
                 else ')'),
              f"  {'topic':<{width}}{'type':<{type_width}}{'count':>7}{'rate Hz':>9}"
              f"{'max gap s':>11}{'gaps':>6}"]
    for topic, t in h['topics'].items():
        lines.append(f"  {topic:<{width}}{t['type'] or '-':<{type_width}}{t['count']:>7}"
                     f"{num(t['rate_hz'], '.1f'):>9}{num(t['max_gap_s'], '.3f'):>11}"
                     f"{t['gaps']:>6}")
    ls = h['lockstep']
    if ls is not None:
        lines.append(f"  lockstep: {ls['distinct_odom_stamps']} of {ls['expected_samples']} "
                     f"steps recorded, {ls['missed_steps']} missed, {ls['duplicate_odom']} "
                     're-sent')
    lat = h['latency_s']
    if lat is not None:
        lines.append(f"  control latency ({h['latency_clock']} clock, receipt of cmd_vel minus "
                     f"odom): p50 {lat['p50'] * 1e3:.2f} ms, p99 {lat['p99'] * 1e3:.2f} ms, "
                     f"max {lat['max'] * 1e3:.2f} ms over {lat['count']}")
    c = h['controller']
    lines.append(f"  skipped: {h['odom_non_finite']} non-finite poses, "
                 f"{h['missing_reference']} without reference, {h['cmd_vel_unmatched']} "
                 'without command')
    if h['odom_before_reference'] or h['odom_after_reference']:
        lines.append(f"  not tracked: {h['odom_before_reference']} odometry samples before the "
                     f"trajectory started, {h['odom_after_reference']} after it ended")
    if c['dropped'] is not None:
        reasons = ', '.join(f'{k} {n}' for k, n in c['dropped_by_reason'].items() if n)
        lines.append(f"  controller reported {c['dropped']} dropped inputs "
                     f"({c['non_finite']} non-finite){'; ' + reasons if reasons else ''}")
    end = data.get('end')
    if end is not None:
        lines += ['', _end_line(end)]
    if data.get('goals'):
        lines += ['', *goal_lines(data['goals'])]
    for warning in data['warnings']:
        lines.append(f'warning: {warning}')
    for path in data.get('outputs', {}).get('plots', {}).values():
        lines.append(f'wrote {path}')
    if 'csv' in data.get('outputs', {}):
        lines.append(f"wrote {data['outputs']['csv']}")
    return '\n'.join(lines)
