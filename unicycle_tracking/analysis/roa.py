"""`unicycle-tracking roa`: the region of attraction of a scenario, measured and reported.

run_roa builds a core.study.roa.RoaSpec from a scenario (the default box is `scale` times the
larger e0 bound in e_x0 and e_y0, all of e_theta0; a horizon long enough for the box's far
corner), maps core.study.roa.run_chunk over the chunks on a backend (analysis.backend: a local
process pool of `workers`, or a Dask cluster; docs/scaling.md), adds the rays and the
timing, and returns a RoaReport: `data` is the JSON, `table()` the text.

The slice figure (roa_figure) shows, for a few fixed e_theta0, the grid's outcome per cell
(not converged / converged / converged with ||e|| < s and D > 0 throughout) with the
analytic boundary of (54) and (55) drawn over it for both readings of q1.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
import time
from typing import Any, Sequence

from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
import numpy as np

from ..core.errors import CoreError
from ..core.law.registry import LawGains
from ..core.params.scenario import Scenario
from ..core.reference.spline import TrajectoryFile
from ..core.sim.batch import BatchReference
from ..core.sim.pure import step_count
from ..core.study.roa import (
    DEFAULT_CHUNK, DEFAULT_SHAPE, READINGS, RoaResult, RoaSpec, default_duration, default_grid,
    flag_bit, ray_sweep, run_chunk, start_flags)
from .backend import Backend, check_size, run_chunks, write_atomic
from .plots import DPI
from .text import num

__all__ = ['RoaError', 'RoaReport', 'parse_grid', 'roa_figure', 'roa_table', 'run_roa',
           'write_roa_figure']

SLICES = (0.0, 0.3, 0.6, 1.0)  # e_theta0 (rad) of the slices: the paper's starts use 0.3, 0.6
THRESHOLD = 0.01  # converged: ||e|| below this (m) at the end


class RoaError(CoreError):
    """A sweep's input is invalid or its outputs cannot be written."""


def parse_grid(text: str) -> tuple[int, int, int]:
    """Parse 'NX,NY,NTHETA' (three integers >= 1)."""
    parts = text.split(',')
    try:
        counts = tuple(int(p) for p in parts)
    except ValueError:
        raise RoaError(f'--grid {text!r}: give three integers NX,NY,NTHETA') from None
    if len(counts) != 3 or min(counts) < 1:
        raise RoaError(f'--grid {text!r}: give three integers >= 1, NX,NY,NTHETA')
    return counts[0], counts[1], counts[2]


@dataclass
class RoaReport:
    """A measured region: the sweep, its summary, the rays, and how long it took."""

    scenario: Scenario
    result: RoaResult
    data: dict[str, Any] = field(default_factory=dict)

    def table(self) -> str:
        """Return the report for people."""
        return roa_table(self.data)


def run_roa(scenario: Scenario, gains: LawGains, *, shape: tuple[int, int, int] = DEFAULT_SHAPE,
            scale: float = 3.0, inside: int = 20_000, seed: int = 0,
            duration: float | None = None, backend: Backend | None = None,
            chunk_size: int = DEFAULT_CHUNK, dtype: str = 'float64',
            directions: int = 8) -> RoaReport:
    """Sweep the scenario's initial errors under `gains`' law; return the report.

    The analytic region is always the cascade law's, for the scenario's k_e, k_mu and
    envelope; `gains` may belong to any law (its empirical region is then measured
    against the cascade's bounds). backend: where the chunks run (default: this process).
    """
    backend = backend or Backend(progress=False)
    if seed < 0:
        raise RoaError(f'--seed must be >= 0, got {seed}')
    if duration is not None and not (math.isfinite(duration) and duration >= scenario.dt):
        raise RoaError(f'--horizon must be finite and at least dt = {scenario.dt:g} s, got '
                       f'{duration}')
    bounds = tuple(scenario.bounds(q1_factor=f) for f in READINGS)
    grid = default_grid(bounds, scale=scale, shape=shape)
    horizon = duration if duration is not None else default_duration(
        scenario.duration, grid, scenario.gains.k_e, THRESHOLD)
    if isinstance(scenario.profile, TrajectoryFile) and horizon > scenario.duration + 1e-9:
        # A file is checked (v_r > 0, forwards) over the scenario's duration only.
        if duration is not None:
            raise RoaError(f'--horizon {duration:g} s is longer than the trajectory file is '
                           f'used for (duration {scenario.duration:g} s, of '
                           f'{scenario.profile.t_end:g} s in the file): raise duration')
        horizon = scenario.duration  # the far corner may not converge in it: the rays say
    check_size(step_count(horizon, scenario.dt), grid.size + inside, what='roa')
    t0 = time.perf_counter()
    reference = BatchReference.sample(scenario.profile, dt=scenario.dt, duration=horizon)
    spec = RoaSpec(reference, gains, scenario.gains, bounds, grid, inside=inside, seed=seed,
                   chunk_size=chunk_size, dtype=dtype, threshold=THRESHOLD)
    started = time.perf_counter()
    chunks = run_chunks(run_chunk, spec, spec.chunks, backend)
    sweep_s = time.perf_counter() - started
    result = RoaResult.combine(spec, chunks)
    rays_started = time.perf_counter()
    rays = ray_sweep(spec, directions=directions)
    rays_s = time.perf_counter() - rays_started
    data = result.summary()
    starts = spec.grid.size + spec.inside
    data.update({
        'scenario': scenario.name,
        'rays': rays,
        'timing': {'sweep_s': sweep_s, 'rays_s': rays_s,
                   'total_s': time.perf_counter() - t0,
                   'workers': min(backend.workers, spec.chunks),
                   'backend': backend.describe(spec.chunks),
                   'starts': starts, 'steps_per_s': starts * spec.reference.steps / sweep_s},
    })
    return RoaReport(scenario, result, data)


def _share(entry: dict[str, Any]) -> str:
    if not entry['starts']:
        return 'empty (no start satisfies it)'
    share = entry['share_converged']
    held = entry['share_run_time_conditions_held']
    return (f'{entry["converged"]}/{entry["starts"]} converged ({100 * share:.2f} %), '
            f'||e|| < s and D > 0 held in {100 * held:.2f} %')


def roa_table(data: dict[str, Any]) -> str:
    """Return the text report of a sweep's JSON."""
    grid, emp = data['grid'], data['empirical']
    law = data['law']
    gains = ', '.join(f'{k} = {v:.4g}' for k, v in data['gains'].items())
    lines = [
        f'{data["scenario"]}: region of attraction of {law} ({gains}); analytic region: '
        f'cascade, k_e = {data["cascade_gains"]["k_e"]:g}, k_mu = '
        f'{data["cascade_gains"]["k_mu"]:g}',
        f'  {grid["starts"]} grid starts ({" x ".join(map(str, grid["shape"]))}) on '
        f'|e_x0|, |e_y0| <= {grid["hi"][0]:.3f} m, e_theta0 in [-pi, pi]; '
        f'{data["inside"]["starts"]} random starts inside the analytic regions (seed '
        f'{data["inside"]["seed"]}); dt = {data["dt"]:g} s, {data["duration"]:g} s; '
        f'converged = ||e|| < {data["threshold"] * 100:g} cm at the end',
    ]
    for entry in data['readings'].values():
        b = entry['bounds']
        reading = 'q1 = 2 v_r,max (proof)' if entry['q1_factor'] == 2.0 else \
            'q1 = v_r,max (printed numbers)'
        lines += [
            f'  {reading}: s = {b["s"]:.3f} m, ||e0|| < {b["e0"]:.3f} m, '
            f'|mu0| < {b["mu0"]:.3f} rad, |e_theta0| < {b["e_theta0"]:.3f} rad',
            f'    inside (54) and (55): {_share(entry["region"])}',
            f'    inside (54) and the e_theta(t0) bound: {_share(entry["region_e_theta0"])}',
            f'    analytic volume {entry["analytic_volume"]:.4g} m^2 rad; empirical / analytic '
            f'= {num(entry["volume_ratio"], ".1f")}'
            + (' (at least: every start of the box converged)' if emp['reaches_box_edge']
               else '')
            + f'; with ||e|| < s and D > 0 throughout: {num(entry["volume_ratio_held"], ".2f")}',
        ]
        for failure in entry['region']['failures']:
            e0 = ', '.join(f'{v:.4f}' for v in failure['e0'])
            lines.append(f'    NOT converged from e0 = ({e0}): ||e(T)|| = '
                         f'{failure["final_e"]:.4g} m')
    lines.append(f'  empirical: {emp["converged_starts"]}/{grid["starts"]} grid starts converged '
                 f'({100 * emp["share_of_box"]:.2f} % of the box), volume '
                 f'{emp["converged_volume"]:.4g}; with the run-time conditions held: '
                 f'{emp["held_volume"]:.4g}')
    lines.append('  largest ||e0|| that converges along rays at e_theta0 = '
                 f'{data["rays"][0]["e_theta0"]:g} (analytic radius: q1 = v_r,max / 2 v_r,max):')
    for ray in data['rays']:
        conv = ray['largest_converged']
        mark = '>= ' if ray['all_converged'] else ''
        a = ray['analytic']
        lines.append(f'    phi = {math.degrees(ray["phi"]):5.1f} deg: {mark}{conv:.3f} m '
                     f'(held: {ray["largest_held"]:.3f} m; analytic {a["q1_factor_1"]:.3f} / '
                     f'{a["q1_factor_2"]:.3f} m)')
    timing = data['timing']
    lines.append(f'  {timing["starts"]} starts x {data["steps"]} steps in '
                 f'{timing["sweep_s"]:.1f} s on {timing.get("backend", "1 process")}: '
                 f'{timing["steps_per_s"]:.3g} steps/s')
    return '\n'.join(lines)


def _analytic_mask(spec: RoaSpec, e_x: np.ndarray, e_y: np.ndarray, e_theta0: float,
                   factor: float) -> np.ndarray:
    e0 = np.column_stack([e_x.ravel(), e_y.ravel(), np.full(e_x.size, e_theta0)])
    _, _, _, v_r0, omega_r0 = spec.reference_start
    flags = start_flags(e0, spec.cascade, v_r0, omega_r0, spec.bounds)
    both = flag_bit(factor, 'e0') | flag_bit(factor, 'mu0')
    mask: np.ndarray = ((flags & both) == both).reshape(e_x.shape)
    return mask


def roa_figure(report: RoaReport, *, slices: Sequence[float] = SLICES) -> Figure:
    """Return the slice figure: outcome per grid cell at fixed e_theta0, analytic boundary."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    result = report.result
    spec, grid = result.spec, result.spec.grid
    cube = result.converged_cube().astype(np.int8)
    held = (result.grid['converged'] & result.grid['within_s'] & result.grid['d_positive'])
    cube = cube + held.reshape(grid.shape).astype(np.int8)
    thetas = grid.axis(2)
    fig = Figure(figsize=(10.0, 9.0), dpi=DPI, layout='constrained')
    FigureCanvasAgg(fig)
    fig.suptitle(f'{report.scenario.name}: region of attraction of {spec.gains.law}, slices at '
                 r'fixed $e_{\theta 0}$' + '\nanalytic boundary of (54) and (55): solid '
                 r'$q_1 = v_{r,max}$, dashed $q_1 = 2 v_{r,max}$', fontsize=11)
    cmap = ListedColormap(['#d9d9d9', '#9ecae1', '#3182bd'])
    xs, ys = grid.axis(0), grid.axis(1)
    fine = np.linspace(grid.lo[0], grid.hi[0], 301), np.linspace(grid.lo[1], grid.hi[1], 301)
    fx, fy = np.meshgrid(*fine, indexing='ij')
    start = report.scenario
    ref0 = start.profile.sample(0.0)
    e_start = _start_error(start, ref0)
    columns = 2
    rows = -(-len(slices) // columns)
    for n, wanted in enumerate(slices):
        k = int(np.argmin(np.abs(thetas - wanted)))
        theta = float(thetas[k])
        ax = fig.add_subplot(rows, columns, n + 1)
        ax.pcolormesh(xs, ys, cube[:, :, k].T, cmap=cmap, vmin=0, vmax=2, shading='nearest')
        for factor, style in ((1.0, '-'), (2.0, '--')):
            mask = _analytic_mask(spec, fx, fy, theta, factor)
            if mask.any() and not mask.all():
                ax.contour(fx, fy, mask.astype(float), levels=[0.5], colors='red',
                           linestyles=style, linewidths=1.4)
        ax.scatter([e_start[0]], [e_start[1]], marker='x', color='black', s=30, zorder=3)
        ax.set_title(rf'$e_{{\theta 0}}$ = {theta:.3f} rad', fontsize=10)
        ax.set_xlabel(r'$e_{x0}$ [m]')
        ax.set_ylabel(r'$e_{y0}$ [m]')
        ax.set_aspect('equal')
    fig.legend(handles=[
        Patch(color='#d9d9d9', label='not converged'),
        Patch(color='#9ecae1', label='converged (< 1 cm at the end)'),
        Patch(color='#3182bd', label=r'converged, $\|e\| < s$ and $D > 0$ throughout'),
        Line2D([], [], color='red', linestyle='-', label=r'(54)+(55), $q_1 = v_{r,max}$'),
        Line2D([], [], color='red', linestyle='--', label=r'(54)+(55), $q_1 = 2v_{r,max}$'),
        Line2D([], [], color='black', marker='x', linestyle='', label='the scenario start'),
    ], loc='outside lower center', ncols=3, fontsize=8)
    return fig


def _start_error(scenario: Scenario, ref0: Any) -> tuple[float, float, float]:
    from ..core.law.cascade import tracking_error

    s = scenario.start
    return tracking_error(s.x, s.y, s.theta, ref0.x, ref0.y, ref0.theta)


def write_roa_figure(report: RoaReport, folder: str | Path, *, name: str | None = None
                     ) -> Path:
    """Write the slice figure as folder/<name or roa_<scenario>.png>; return its path."""
    folder = Path(folder)
    path = folder / (name or f'roa_{report.scenario.name}.png')
    try:
        folder.mkdir(parents=True, exist_ok=True)
        figure = roa_figure(report)
        write_atomic(path, lambda tmp: figure.savefig(tmp, dpi=DPI, format='png'))
    except OSError as exc:
        raise RoaError(f'{folder}: cannot write the figure: {exc.strerror or exc}') from None
    return path
