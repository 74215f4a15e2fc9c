"""`unicycle-tracking tune`: gains for a scenario's trajectory and limits, chosen and shown.

run_tune builds a core.study.tune.TuneSpec from a scenario (its reference over its duration, its
limits.*, its start and `starts` random starts around it), certifies every pair of the grid
(the bounds of both readings, k dt against the sampled loop's limit), simulates the pairs
that the sampled loop can run on a backend (analysis.backend), and returns a TuneReport:
`data` is the JSON (one row per pair, the Pareto fronts, the recommended pair and its
rule), `table()` the text, and write_csv, write_plots (heat maps over the grid of the
settling time, the saturated share and the certified radius; the Pareto fronts) and
write_scenario (the scenario file with the recommended gains) its files, each written
through a temporary file and a rename.
"""

from __future__ import annotations

import csv
from dataclasses import asdict, dataclass, field
import math
from pathlib import Path
import time
from typing import Any, Sequence

from matplotlib.figure import Figure
import numpy as np

from ..core.errors import CoreError
from ..core.law.bounds import DEFAULT_Q1_FACTOR, Q1_PRINTED
from ..core.law.cascade import tracking_error
from ..core.law.registry import law_spec
from ..core.params.scenario import Scenario, resolve_scenario_path
from ..core.sim.batch import BatchReference
from ..core.sim.pure import step_count
from ..core.study.comparison import scenario_limits
from ..core.study.tune import (
    GainAxis, TuneSpec, certify, pair_values, pareto_front, random_starts, recommend, run_chunk)
from .backend import Backend, check_size, run_chunks, write_atomic
from .plots import DPI
from .text import MISSING

__all__ = ['TuneError', 'TuneReport', 'parse_box', 'run_tune']

DEFAULT_BOX = (0.5, 0.5, 0.3)  # m, m, rad: half-widths of the random starts' box
READING = 'printed' if DEFAULT_Q1_FACTOR == Q1_PRINTED else 'proof'
CSV_COLUMNS = (
    'k_e', 'k_mu', 'status', 'ts_5cm_median', 'ts_5cm_worst', 'ts_1cm_median', 'ts_1cm_worst',
    'start_ts_5cm', 'start_ts_1cm', 'max_e', 'effort', 'peak_v', 'peak_omega', 'saturated',
    'converged', 'diverged_starts', 'k_e_dt', 'k_mu_dt', 'start_mu0',
    's', 'e0_printed', 'mu0_printed', 'start_certified_printed',
    'e0_proof', 'mu0_proof', 'start_certified_proof')


class TuneError(CoreError):
    """A tuning's input is invalid or its outputs cannot be written."""


def parse_box(text: str) -> tuple[float, float, float]:
    """Parse 'DX,DY,DTHETA' (three finite half-widths >= 0)."""
    try:
        box = tuple(float(p) for p in text.split(','))
    except ValueError:
        raise TuneError(f'--start-box {text!r}: give three numbers DX,DY,DTHETA') from None
    if len(box) != 3 or not all(math.isfinite(b) and b >= 0.0 for b in box):
        raise TuneError(f'--start-box {text!r}: give three finite half-widths >= 0')
    return box[0], box[1], box[2]


@dataclass
class TuneReport:
    """A finished tuning: the scenario, the JSON data and the grid's axes."""

    scenario: Scenario
    k_e: list[float]
    k_mu: list[float]
    data: dict[str, Any] = field(default_factory=dict)

    def table(self) -> str:
        """Return the report for people."""
        return tune_table(self.data)

    def write_csv(self, path: str | Path) -> Path:
        """Write one line per pair (CSV_COLUMNS; empty cells for 'none')."""
        def write(tmp: Path) -> None:
            with tmp.open('w', newline='') as stream:
                writer = csv.writer(stream)
                writer.writerow(CSV_COLUMNS)
                for row in self.data['pairs']:
                    writer.writerow(['' if v is None else v for v in _flat(row)])

        return _written(Path(path), write)

    def write_plots(self, folder: str | Path) -> dict[str, Path]:
        """Write the heat maps and the Pareto fronts into folder; return their paths."""
        folder = Path(folder)
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise TuneError(f'{folder}: cannot create the folder: {exc.strerror}') from None
        paths = {}
        for name, fig in (('heatmaps', heatmap_figure(self)), ('pareto', pareto_figure(self))):
            path = folder / f'tune_{self.scenario.name}_{name}.png'
            paths[name] = _written(path, lambda tmp, f=fig: f.savefig(tmp, dpi=DPI,
                                                                      format='png'))
        return paths

    def write_scenario(self, path: str | Path) -> Path:
        """Write the scenario file with the recommended pair's gains (for `run`)."""
        import yaml

        chosen = self.data['recommended']
        if chosen is None:
            raise TuneError('--write-scenario: no pair was recommended (see the rule)')
        source = resolve_scenario_path(self.scenario.source)
        try:
            document = yaml.safe_load(source.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise TuneError(f'{source}: cannot read the scenario: {exc}') from None
        params = next((v['ros__parameters'] for v in document.values()
                       if isinstance(v, dict) and 'ros__parameters' in v), None)
        if params is None:
            raise TuneError(f'{source}: no ros__parameters block to put the gains in')
        gains = params.setdefault('gains', {})
        gains.update(chosen['gains'])
        if self.data['law'] != 'cascade' or 'law' in params:
            params['law'] = self.data['law']  # the gains belong to the law that was tuned
        header = (f'# {self.scenario.name} with the gains that `unicycle-tracking tune` '
                  f'recommended:\n# {self.data["rule"]}\n')
        text = header + yaml.safe_dump(document, sort_keys=False)
        return _written(Path(path), lambda tmp: tmp.write_text(text))


def _written(path: Path, write: Any) -> Path:
    if not path.parent.is_dir():
        raise TuneError(f'{path}: the folder {path.parent} does not exist')
    try:
        return write_atomic(path, write)
    except OSError as exc:
        raise TuneError(f'{path}: cannot write it: {exc.strerror or exc}') from None


def _flat(row: dict[str, Any]) -> list[Any]:
    m = row['metrics'] or {}
    printed, proof = row['readings']['printed'], row['readings']['proof']
    values = [row['k_e'], row['k_mu'], row['status'],
              *(m.get(k) for k in CSV_COLUMNS[3:16]),
              row['sampled']['k_e_dt'], row['sampled']['k_mu_dt'], row['start_mu0'],
              printed['s'], printed['e0'], printed['mu0'], printed['start_certified'],
              proof['e0'], proof['mu0'], proof['start_certified']]
    return [None if isinstance(v, float) and not math.isfinite(v) else v for v in values]


def run_tune(scenario: Scenario, k_e: GainAxis, k_mu: GainAxis, *, law: str = 'cascade',
             starts: int = 50, box: Sequence[float] = DEFAULT_BOX, seed: int = 0,
             backend: Backend | None = None) -> TuneReport:
    """Certify and simulate every pair of the grid; return the report."""
    backend = backend or Backend(progress=False)
    law_spec(law)
    if starts < 1:
        raise TuneError(f'--starts must be >= 1, got {starts}')
    if seed < 0:
        raise TuneError(f'--seed must be >= 0, got {seed}')
    grid = [(a, b) for a in k_e.values() for b in k_mu.values()]
    poses = random_starts((scenario.start.x, scenario.start.y, scenario.start.theta), box,
                          starts, seed)
    steps = step_count(scenario.duration, scenario.dt)
    check_size(steps, len(grid) * len(poses), what='tune')
    t0 = time.perf_counter()
    reference = BatchReference.sample(scenario.profile, dt=scenario.dt,
                                      duration=scenario.duration)
    ref0 = scenario.profile.sample(0.0)
    start_error = tracking_error(scenario.start.x, scenario.start.y, scenario.start.theta,
                                 ref0.x, ref0.y, ref0.theta)
    rows = []
    for a, b in grid:
        row = {'k_e': a, 'k_mu': b, **certify(a, b, scenario.envelope, scenario.dt,
                                             start_error, ref0.v, ref0.omega)}
        row['gains'] = dict(zip(law_spec(law).gain_names,
                                pair_values(law, a, b, scenario.envelope)))
        row['status'] = 'ok' if row['sampled']['stable'] else 'past_stability_limit'
        row['metrics'] = None
        rows.append(row)
    simulated = [i for i, row in enumerate(rows) if row['status'] == 'ok']
    template = scenario.gains_for(law)
    spec = TuneSpec.build(reference, template,
                          [tuple(rows[i]['gains'].values()) for i in simulated], poses,
                          scenario_limits(scenario))
    started = time.perf_counter()
    for chunk in run_chunks(run_chunk, spec, spec.chunks, backend):
        for offset, metrics in enumerate(chunk.metrics):
            row = rows[simulated[chunk.first + offset]]
            row['metrics'] = asdict(metrics)
            if metrics.diverged_starts:
                row['status'] = 'diverged'
    sweep_s = time.perf_counter() - started
    report = TuneReport(scenario, k_e.values(), k_mu.values())
    report.data = _data(scenario, law, rows, poses, box, seed, spec, backend, {
        'sweep_s': sweep_s, 'total_s': time.perf_counter() - t0,
        'steps_per_s': len(simulated) * len(poses) * steps / sweep_s if sweep_s > 0 else None})
    return report


def _data(scenario: Scenario, law: str, rows: list[dict[str, Any]], poses: np.ndarray,
          box: Sequence[float], seed: int, spec: TuneSpec, backend: Backend,
          timing: dict[str, Any]) -> dict[str, Any]:
    chosen, rule = recommend(rows)
    ok = [i for i, row in enumerate(rows) if row['status'] == 'ok']

    def front(other: Any) -> list[int]:
        points = [(rows[i]['metrics']['ts_5cm_median'], other(rows[i])) for i in ok]
        return [ok[j] for j in pareto_front(points)]

    limits = spec.limits
    return {
        'scenario': scenario.name, 'law': law, 'dt': scenario.dt, 'duration': scenario.duration,
        'steps': spec.reference.steps,
        'limits': {'v_max': limits.v_max, 'omega_max': limits.omega_max,
                   'accel_max': limits.accel_max, 'alpha_max': limits.alpha_max},
        'starts': {'count': len(poses), 'random': len(poses) - 1, 'box': list(box),
                   'seed': seed},
        'grid': {'pairs': len(rows), 'simulated': sum(r['metrics'] is not None for r in rows),
                 'chunks': spec.chunks},
        'pairs': rows,
        'pareto': {
            'reading': READING,
            'settling_vs_effort': front(lambda r: r['metrics']['effort']),
            'settling_vs_peak_omega': front(lambda r: r['metrics']['peak_omega']),
            'settling_vs_certified_radius': front(lambda r: -r['readings'][READING]['e0']),
        },
        'recommended': None if chosen is None else {
            'index': chosen, 'k_e': rows[chosen]['k_e'], 'k_mu': rows[chosen]['k_mu'],
            'gains': rows[chosen]['gains']},
        'rule': rule,
        'timing': {**timing, 'backend': backend.describe(spec.chunks)},
    }


def _t(value: float | None) -> str:
    return 'never' if value is None or not math.isfinite(value) else f'{value:.2f}'


def _share(value: float | None) -> str:
    return MISSING if value is None or not math.isfinite(value) else f'{100 * value:.0f}%'


def _g(value: float | None, digits: int = 3) -> str:
    return MISSING if value is None or not math.isfinite(value) else f'{value:.{digits}g}'


def tune_table(data: dict[str, Any]) -> str:
    """Return the text report of a tuning's JSON."""
    lim = data['limits']
    limits = ', '.join(f'{k} = {v:g}' for k, v in lim.items() if v is not None
                       and math.isfinite(v)) or 'none'
    st = data['starts']
    lines = [
        f'{data["scenario"]}: tuning {data["law"]} over {data["grid"]["pairs"]} gain pairs '
        f'({data["grid"]["simulated"]} simulated), dt = {data["dt"]:g} s, '
        f'{data["duration"]:g} s; limits: {limits}',
        f'  starts: the scenario\'s and {st["random"]} random in +-('
        f'{", ".join(map(str, st["box"]))}) (seed {st["seed"]}); settling: median / worst '
        'over the starts; e0 cert and start: (54)+(55), q1 = v_r,max (printed) / 2 v_r,max '
        '(proof)',
        '',
        f'{"k_e":>7} {"k_mu":>7} {"ke·dt":>6} {"kmu·dt":>6} {"ts5 med/worst":>14} '
        f'{"ts1 med/worst":>14} {"max|e|":>7} {"effort":>7} {"v pk":>5} {"|w| pk":>6} '
        f'{"sat":>5} {"conv":>5} {"e0 cert":>13} {"start":>7}  status',
    ]
    chosen = data['recommended']['index'] if data['recommended'] else None
    for i, row in enumerate(data['pairs']):
        m = row['metrics'] or {}
        pr, pf = row['readings']['printed'], row['readings']['proof']
        cert = ('yes' if pr['start_certified'] else 'no') + '/' + \
            ('yes' if pf['start_certified'] else 'no')
        status = row['status'] + (' (rings: k·dt > 1)' if row['sampled']['rings'] and
                                  row['status'] == 'ok' else '')
        lines.append(
            f'{row["k_e"]:7.3g} {row["k_mu"]:7.3g} {row["sampled"]["k_e_dt"]:6.3f} '
            f'{row["sampled"]["k_mu_dt"]:6.3f} '
            f'{_t(m.get("ts_5cm_median")) + "/" + _t(m.get("ts_5cm_worst")):>14} '
            f'{_t(m.get("ts_1cm_median")) + "/" + _t(m.get("ts_1cm_worst")):>14} '
            f'{_g(m.get("max_e")):>7} {_g(m.get("effort")):>7} {_g(m.get("peak_v")):>5} '
            f'{_g(m.get("peak_omega")):>6} '
            f'{_share(m.get("saturated")):>5} {_share(m.get("converged")):>5} '
            f'{_g(pr["e0"]) + "/" + _g(pf["e0"]):>13} {cert:>7}  '
            f'{status}{"  <- recommended" if i == chosen else ""}')
    lines.append('')
    pareto = data['pareto']
    for key, label in (('settling_vs_effort', 'effort'),
                       ('settling_vs_peak_omega', 'peak |omega|'),
                       ('settling_vs_certified_radius', 'certified radius')):
        pairs = ', '.join(f'({data["pairs"][i]["k_e"]:.3g}, {data["pairs"][i]["k_mu"]:.3g})'
                          for i in pareto[key])
        lines.append(f'  Pareto front, median 5 cm settling vs {label}: {pairs or "empty"}')
    rec = data['recommended']
    if rec is None:
        lines.append(f'  recommended: none ({data["rule"]})')
    else:
        lines.append(f'  recommended: k_e = {rec["k_e"]:.4g}, k_mu = {rec["k_mu"]:.4g} '
                     f'({", ".join(f"{k} = {v:.4g}" for k, v in rec["gains"].items())})')
        lines.append(f'    rule: {data["rule"]}')
    timing = data['timing']
    lines.append(f'  simulated in {timing["sweep_s"]:.1f} s on {timing["backend"]}'
                 + (f': {timing["steps_per_s"]:.3g} steps/s' if timing['steps_per_s'] else ''))
    return '\n'.join(lines)


def _grid(report: TuneReport, value: Any) -> np.ndarray:
    """Return value(row) on the (k_e, k_mu) grid, NaN where it has none."""
    cube = np.full((len(report.k_e), len(report.k_mu)), np.nan)
    for n, row in enumerate(report.data['pairs']):
        got = value(row)
        if got is not None and math.isfinite(got):
            cube[n // len(report.k_mu), n % len(report.k_mu)] = got
    return cube


def heatmap_figure(report: TuneReport) -> Figure:
    """Return the heat maps over the gain grid: settling time, saturation, certified radius."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=(15.0, 4.8), dpi=DPI, layout='constrained')
    FigureCanvasAgg(fig)
    fig.suptitle(f'{report.scenario.name}: {report.data["law"]} over the gain grid '
                 '(blank: not simulated or never settled; x: past the sampled limit)',
                 fontsize=11)
    panels = (
        ('median settling time to 5 cm [s]', lambda r: (r['metrics'] or {}).get('ts_5cm_median')),
        ('share of time saturated', lambda r: (r['metrics'] or {}).get('saturated')),
        (f'certified radius e0 bound [m], q1 {READING}',
         lambda r: r['readings'][READING]['e0']),
    )
    # Cells on the grid's indices, labelled with the gains (the spacing may be geometric).
    x, y = np.arange(len(report.k_e)), np.arange(len(report.k_mu))
    past = _grid(report, lambda r: 1.0 if r['status'] == 'past_stability_limit' else None)
    step_x, step_y = max(1, len(x) // 8), max(1, len(y) // 8)
    for n, (title, value) in enumerate(panels):
        ax = fig.add_subplot(1, 3, n + 1)
        cube = _grid(report, value)
        mesh = ax.pcolormesh(x, y, cube.T, shading='nearest', cmap='viridis')
        fig.colorbar(mesh, ax=ax)
        bad = np.argwhere(past == 1.0)
        if bad.size:
            ax.scatter(x[bad[:, 0]], y[bad[:, 1]], marker='x', color='red', s=30)
        if cube.size <= 100:
            for i, j in np.argwhere(np.isfinite(cube)):
                ax.text(i, j, f'{cube[i, j]:.3g}', ha='center', va='center', fontsize=7,
                        color='white')
        ax.set_xticks(x[::step_x], [f'{v:.3g}' for v in report.k_e[::step_x]])
        ax.set_yticks(y[::step_y], [f'{v:.3g}' for v in report.k_mu[::step_y]])
        ax.set_xlabel('$k_e$')
        ax.set_ylabel(r'$k_\mu$')
        ax.set_title(title, fontsize=10)
    return fig


def pareto_figure(report: TuneReport) -> Figure:
    """Return the three Pareto fronts: settling time against effort, peak |omega|, radius."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    data = report.data
    rows = data['pairs']
    fig = Figure(figsize=(15.0, 4.8), dpi=DPI, layout='constrained')
    FigureCanvasAgg(fig)
    fig.suptitle(f'{report.scenario.name}: Pareto fronts (grey: every simulated pair; line: '
                 'the front; star: recommended)', fontsize=11)
    ok = [i for i, row in enumerate(rows) if row['status'] == 'ok']
    chosen = data['recommended']['index'] if data['recommended'] else None
    for n, (key, label, other) in enumerate((
            ('settling_vs_effort', r'effort $\int (v^2 + \omega^2) dt$',
             lambda r: r['metrics']['effort']),
            ('settling_vs_peak_omega', r'peak $|\omega|$ [rad/s]',
             lambda r: r['metrics']['peak_omega']),
            ('settling_vs_certified_radius', f'certified radius [m], q1 {READING}',
             lambda r: r['readings'][READING]['e0']))):
        ax = fig.add_subplot(1, 3, n + 1)
        ax.scatter([other(rows[i]) for i in ok],
                   [rows[i]['metrics']['ts_5cm_median'] for i in ok], color='0.7', s=12)
        front = data['pareto'][key]
        ax.plot([other(rows[i]) for i in front],
                [rows[i]['metrics']['ts_5cm_median'] for i in front], 'o-', color='tab:blue')
        if chosen is not None and math.isfinite(rows[chosen]['metrics']['ts_5cm_median']):
            ax.scatter([other(rows[chosen])], [rows[chosen]['metrics']['ts_5cm_median']],
                       marker='*', s=150, color='tab:red', zorder=3)
        ax.set_xlabel(label)
        ax.set_ylabel('median settling time to 5 cm [s]')
        ax.grid(True, alpha=0.3)
    return fig
