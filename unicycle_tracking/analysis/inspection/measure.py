"""The inspection: read a bag, recompute the run with the core, and measure it.

`inspect_bag` returns an Inspection, whose `as_dict()` is the JSON of `inspect --json`
(docs/inspect_json.md) and whose `table()` is the text for people.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
import tempfile
from typing import Any, Mapping

import numpy as np

from ...core.errors import CoreError
from ...core.law.bounds import (
    DEFAULT_Q1_FACTOR, READINGS, BoundReport, check_start, compute_bounds)
from ...core.naming import check_namespace
from ...core.reference.envelope import Envelope
from ...core.study.metrics import TrackingMetrics, tracking_metrics
from ..goal_log import goal_lines
from ..jsonout import plain
from ..reader import BagReadError, RunData, TopicNames, load_run, read_goals
from .errors import REPAIR_HINT, InspectError
from .gains import GainSource, envelope_of, resolve_gains
from .health import LoopHealth, lockstep_health, loop_health, run_mode
from .locate import locate_bag, salvaged_copy
from .run_info import recorded_namespace
from .run_warnings import run_warnings
from .table import format_table
from .topics import topic_names

__all__ = ['SCHEMA_VERSION', 'Inspection', 'inspect_bag', 'session_summary']

SCHEMA_VERSION = 1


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
        return run_mode(self.source, self.run, self.names.odom)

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
        """Return the documented JSON (docs/inspect_json.md)."""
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
        """Return the end of the run (docs/inspect_json.md), or None."""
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
        from ..plots import plot_run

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
    return envelope_of({'v_r_min': float(np.min(r.v_r)), 'v_r_max': float(np.max(r.v_r)),
                      'omega_r_max': float(np.max(np.abs(r.omega_r)))})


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
    names, topics_source = topic_names(folder, state, names, topic_overrides or {},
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
            target, warning = salvaged_copy(folder, Path(tmp))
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
            target, warning = salvaged_copy(folder, Path(tmp))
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
    mode = run_mode(source, run, names.odom)
    lockstep = lockstep_health(source, run, mode)
    health = loop_health(run, samples, mode, lockstep)
    warnings.extend(run_warnings(run, names, mode, lockstep))
    return Inspection(bag=bag if bag.is_dir() else bag.parent, inspected=target,
                      source=source, names=names, run=run, metrics=metrics, health=health,
                      bounds=bounds, warnings=warnings)
