"""`unicycle-tracking compare`: the laws side by side on one scenario, in numbers and figures.

The runs come from the pure simulator (core.study.comparison.run_pure) or, with the node stack,
from one recorded bag per law (run_stack: run.run_scenario with `law` and the gains as
parameter overrides, then analysis.reader.load_run on the bag). Both give SimResults, which
core.study.comparison.law_metrics measures the same way. Figures (matplotlib Agg, no pyplot):

- e_norm: ||e||(t) of every law, log scale, with the 5 cm and 1 cm lines;
- xy: the reference and every law's path in the plane;
- commands: v(t) (top) and omega(t) (bottom) of every law, the reference dashed.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import IO, Mapping

from matplotlib.figure import Figure
import numpy as np

from ..core.errors import CoreError
from ..core.filenames import plain_name_problem
from ..core.law.registry import LawGains
from ..core.params.scenario import Scenario
from ..core.study.comparison import LawRun, gains_dict, law_metrics
from .plots import DPI, REFERENCE, _figure

__all__ = ['COMPARE_FIGURES', 'CompareError', 'comparison_figures', 'comparison_table',
           'gains_line', 'run_stack', 'write_comparison_csv', 'write_comparison_plots']

COMPARE_FIGURES = ('e_norm', 'xy', 'commands')
COLOURS = {'cascade': 'tab:green', 'kanayama': 'tab:blue', 'linear_cascade': 'tab:orange'}
ROWS = (
    ('ts_5cm', 'settling to 5 cm', 's'),
    ('ts_1cm', 'settling to 1 cm', 's'),
    ('max_e', 'max ||e||', 'm'),
    ('iae', 'IAE, int ||e|| dt', 'm s'),
    ('effort', 'effort, int (v^2 + w^2) dt', ''),
    ('peak_v', 'peak v', 'm/s'),
    ('peak_omega', 'peak |omega|', 'rad/s'),
    ('saturated_s', 'time saturated', 's'),
    ('converged', 'converged (< 1 cm at the end)', ''),
)


class CompareError(CoreError):
    """A comparison output could not be written, or a stack run failed."""


def gains_line(law: str, gains: LawGains) -> str:
    """Return 'law: name = value, ...'."""
    return f'{law}: ' + ', '.join(f'{n} = {v:.4g}' for n, v in gains_dict(gains).items())


def _cell(key: str, value: object, unit: str) -> str:
    if key == 'converged':
        return 'yes' if value else 'NO'
    if value is None:
        return 'never'
    assert isinstance(value, float)
    return f'{value:.3f}' + (f' {unit}' if unit else '')


def comparison_table(scenario: Scenario, runs: Mapping[str, LawRun], source: str) -> str:
    """Return the table for people: the gains used, then one column per law."""
    lines = [f'{scenario.name}: {source}, dt = {scenario.dt:g} s, {scenario.duration:g} s',
             'gains (matched to k_e unless given; --gains overrides):']
    lines += [f'  {gains_line(law, run.gains)}' for law, run in runs.items()]
    laws = list(runs)
    width = max(len(label) for _, label, _ in ROWS)
    cells = {law: [_cell(key, getattr(runs[law].metrics, key), unit) for key, _, unit in ROWS]
             for law in laws}
    widths = {law: max(len(law), *(len(c) for c in cells[law])) for law in laws}
    lines.append('  '.join([' ' * width, *(law.rjust(widths[law]) for law in laws)]))
    for i, (_, label, _) in enumerate(ROWS):
        lines.append('  '.join([label.ljust(width),
                                *(cells[law][i].rjust(widths[law]) for law in laws)]))
    return '\n'.join(lines)


def comparison_figures(runs: Mapping[str, LawRun], *, title: str) -> dict[str, Figure]:
    """Return the figures of COMPARE_FIGURES by name (lines in the order of the laws)."""
    if not runs:
        raise ValueError('no run to plot')
    first = next(iter(runs.values())).result
    fig_e, (ax,) = _figure(title, r'$\|e\|(t)$ of every law (log scale)')
    for law, run in runs.items():
        r = run.result
        # A run that lands exactly on the reference would have log(0): floor at 1e-12 m.
        ax.plot(r.t, np.maximum(r.e_norm, 1e-12), color=COLOURS.get(law), label=law)
    for level, style in ((0.05, ':'), (0.01, '--')):
        ax.axhline(level, color='grey', linestyle=style, linewidth=1.0,
                   label=f'{level * 100:g} cm')
    ax.set_yscale('log')
    ax.set_xlabel('t [s]')
    ax.set_ylabel(r'$\|e\|$ [m]')
    ax.legend(loc='best', fontsize=8)

    fig_xy, (ax,) = _figure(title, 'paths in the plane')
    ax.plot(first.x_r, first.y_r, label='reference', **REFERENCE)
    for law, run in runs.items():
        ax.plot(run.result.x, run.result.y, color=COLOURS.get(law), label=law)
    ax.scatter([first.x[0]], [first.y[0]], color='black', marker='o', s=25, zorder=3,
               label='robot start')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.legend(loc='best', fontsize=8)

    fig_cmd, (top, bottom) = _figure(title, 'commands v and omega', rows=2)
    top.plot(first.t, first.v_r, label=r'$v_r$', **REFERENCE)
    bottom.plot(first.t, first.omega_r, label=r'$\omega_r$', **REFERENCE)
    for law, run in runs.items():
        top.plot(run.result.t, run.result.v, color=COLOURS.get(law), label=law)
        bottom.plot(run.result.t, run.result.omega, color=COLOURS.get(law), label=law)
    top.set_ylabel('v [m/s]')
    bottom.set_ylabel(r'$\omega$ [rad/s]')
    bottom.set_xlabel('t [s]')
    top.legend(loc='best', fontsize=8)
    return {'e_norm': fig_e, 'xy': fig_xy, 'commands': fig_cmd}


def write_comparison_plots(runs: Mapping[str, LawRun], folder: str | Path, *, title: str,
                           prefix: str = 'compare_') -> dict[str, Path]:
    """Write the figures as folder/<prefix><name>.png; return their paths."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        paths = {}
        for name, fig in comparison_figures(runs, title=title).items():
            path = folder / f'{prefix}{name}.png'
            fig.savefig(path, dpi=DPI, format='png')
            paths[name] = path
    except OSError as exc:
        raise CompareError(f'{folder}: cannot write the figures: {exc.strerror or exc}'
                           ) from None
    return paths


def write_comparison_csv(runs: Mapping[str, LawRun], folder: str | Path, *, stem: str
                         ) -> dict[str, Path]:
    """Write each law's run as folder/<stem>-<law>.csv in the simulator's columns."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise CompareError(f'{folder}: is a file; --csv takes a folder')
    problem = plain_name_problem(stem)
    if problem is not None:
        raise CompareError(f'the CSV name {problem}; it must be a plain file name')
    try:
        folder.mkdir(parents=True, exist_ok=True)
        return {law: run.result.write_csv(folder / f'{stem}-{law}.csv')
                for law, run in runs.items()}
    except OSError as exc:
        raise CompareError(f'{folder}: cannot write the CSV files: {exc.strerror or exc}'
                           ) from None


def run_stack(scenario: Scenario, scenario_path: Path, gains: Mapping[str, LawGains], *,
              bag_dir: Path, out: IO[str], domain: str | None = None) -> dict[str, LawRun]:
    """Run each law through the lockstep node stack, one bag per law; measure each bag.

    The law and every gain are passed to the nodes as parameter overrides, so the bag's
    run.json records them. Raises CompareError when a run fails.
    """
    from ..core.params.scenario import load_scenario
    from ..run import LauncherError, RunError, RunOptions, run_scenario
    from .reader import load_run

    stamp = _dt.datetime.now().strftime('%Y%m%d-%H%M%S')
    runs = {}
    for law, law_gains in gains.items():
        overrides: dict[str, object] = {'law': law}
        overrides.update({f'gains.{n}': v for n, v in gains_dict(law_gains).items()})
        for key in ('dt', 'duration'):
            overrides[key] = float(getattr(scenario, key))
        law_scenario = load_scenario(scenario_path, **overrides)
        options = RunOptions(scenario_path=scenario_path, scenario_name=scenario.name,
                             overrides=overrides, bag_dir=bag_dir,
                             bag_name=f'{stamp}-{scenario.name}-{law}')
        try:
            outcome = run_scenario(options, law_scenario, out=out, domain=domain)
        except (LauncherError, RunError) as exc:
            raise CompareError(f'{law}: {exc}') from None
        if outcome.status != 0 or outcome.plan.bag_path is None:
            raise CompareError(f'{law}: the stack run failed (status {outcome.status}); '
                               f'its logs are in {outcome.plan.log_dir}')
        data = load_run(outcome.plan.bag_path, scenario.gains)
        r = data.result
        runs[law] = LawRun(law, law_gains, r, law_metrics(
            r.t, r.e_x, r.e_y, r.v, r.omega, saturated_s=data.saturated_time))
        print(f'{law}: bag {outcome.plan.bag_path}', file=out)
    return runs
