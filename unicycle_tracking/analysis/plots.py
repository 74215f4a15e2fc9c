"""PNG figures of a run in the manner of the paper's (Figures 2-8), with matplotlib's Agg.

`run_figures` builds the figures of a SimResult (from the simulator or from a bag) and
returns them, so that tests can read back what was drawn (`ax.get_lines()[i].get_xydata()`);
`plot_run` also writes them as PNG files of FIGSIZE x DPI pixels. The figures:

- xy: the paths in the plane, robot (green) and reference (red dashed), start marked;
- errors: e_x, e_y (m) and mu (rad) against t;
- velocities: v and v_r (top), omega and omega_r (bottom): robot green, reference red dashed;
- e_theta: the orientation error against t;
- bounds: ||e|| with the bound s of (51) (top) and |mu| with the bound of (55) (bottom), the
  bounds dashed red as in Figure 5.

Lines are drawn in that order and nothing else is a Line2D, so get_lines()[0] of an axes is
its first curve. Figures are made without pyplot: no global state, nothing to close.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

from ..core.sim.pure import SimResult

__all__ = ['DPI', 'FIGSIZE', 'FIGURES', 'plot_run', 'run_figures']

FIGURES = ('xy', 'errors', 'velocities', 'e_theta', 'bounds')
FIGSIZE = (8.0, 5.0)
DPI = 100
ROBOT: dict[str, Any] = {'color': 'green', 'linewidth': 1.6}
REFERENCE: dict[str, Any] = {'color': 'red', 'linestyle': '--', 'linewidth': 1.4}
BOUND: dict[str, Any] = {'color': 'red', 'linestyle': '--', 'linewidth': 1.4}


def _figure(title: str, what: str, rows: int = 1) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=FIGSIZE, dpi=DPI, layout='constrained')
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, 1, k + 1) for k in range(rows)]
    fig.suptitle(f'{title}\n{what}', fontsize=11)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig, axes


def _xy(r: SimResult, title: str) -> Figure:
    fig, (ax,) = _figure(title, 'paths in the plane')
    ax.plot(r.x, r.y, label='robot (x, y)', **ROBOT)
    ax.plot(r.x_r, r.y_r, label=r'reference $(x_r, y_r)$', **REFERENCE)
    ax.scatter([r.x[0]], [r.y[0]], color='green', marker='o', s=25, zorder=3,
               label='robot start')
    ax.scatter([r.x_r[0]], [r.y_r[0]], color='red', marker='x', s=30, zorder=3,
               label='reference start')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.legend(loc='best', fontsize=8)
    return fig


def _errors(r: SimResult, title: str) -> Figure:
    fig, (ax,) = _figure(title, r'tracking errors $e_x$, $e_y$, $\mu$')
    ax.plot(r.t, r.e_x, color='tab:blue', label=r'$e_x$ [m]')
    ax.plot(r.t, r.e_y, color='tab:orange', label=r'$e_y$ [m]')
    ax.plot(r.t, r.mu, color='tab:purple', label=r'$\mu$ [rad]')
    ax.set_xlabel('t [s]')
    ax.set_ylabel(r'$e_x$, $e_y$ [m];  $\mu$ [rad]')
    ax.legend(loc='best', fontsize=8)
    return fig


def _velocities(r: SimResult, title: str) -> Figure:
    fig, (top, bottom) = _figure(title, 'linear and angular velocity', rows=2)
    top.plot(r.t, r.v, label='v (robot)', **ROBOT)
    top.plot(r.t, r.v_r, label=r'$v_r$ (reference)', **REFERENCE)
    top.set_ylabel('v [m/s]')
    top.legend(loc='best', fontsize=8)
    bottom.plot(r.t, r.omega, label=r'$\omega$ (robot)', **ROBOT)
    bottom.plot(r.t, r.omega_r, label=r'$\omega_r$ (reference)', **REFERENCE)
    bottom.set_ylabel(r'$\omega$ [rad/s]')
    bottom.set_xlabel('t [s]')
    bottom.legend(loc='best', fontsize=8)
    return fig


def _e_theta(r: SimResult, title: str) -> Figure:
    fig, (ax,) = _figure(title, r'orientation error $e_\theta$')
    ax.plot(r.t, r.e_theta, color='tab:blue', label=r'$e_\theta$')
    ax.set_xlabel('t [s]')
    ax.set_ylabel(r'$e_\theta$ [rad]')
    ax.legend(loc='best', fontsize=8)
    return fig


def _bounds(r: SimResult, title: str, s: float | None, mu_bound: float | None,
            mu_label: str) -> Figure:
    fig, (top, bottom) = _figure(title, r'$\|e\|$ and $|\mu|$ with their bounds', rows=2)
    span = [float(r.t[0]), float(r.t[-1])]
    top.plot(r.t, r.e_norm, color='tab:blue', label=r'$\|e\|$')
    if s is not None and np.isfinite(s):
        top.plot(span, [s, s], label=f'bound s = {s:.3f} m (51)', **BOUND)
    top.set_ylabel(r'$\|e\|$ [m]')
    top.set_ylim(bottom=0.0)
    top.legend(loc='best', fontsize=8)
    bottom.plot(r.t, np.abs(r.mu), color='tab:blue', label=r'$|\mu|$')
    if mu_bound is not None and np.isfinite(mu_bound):
        bottom.plot(span, [mu_bound, mu_bound],
                    label=f'bound {mu_bound:.3f} rad (55){mu_label}', **BOUND)
    bottom.set_ylabel(r'$|\mu|$ [rad]')
    bottom.set_xlabel('t [s]')
    bottom.set_ylim(bottom=0.0)
    bottom.legend(loc='best', fontsize=8)
    return fig


def run_figures(
    result: SimResult,
    *,
    title: str,
    s: float | None = None,
    mu_bound: float | None = None,
    mu_label: str = r', $q_1 = v_{r,max}$',
) -> dict[str, Figure]:
    """Return the figures of a run by name (FIGURES), not yet written.

    title names the scenario and gains (e.g. 'curvilinear: k_e = 0.5, k_mu = 3.3'); s and
    mu_bound are drawn as dashed red lines when given (mu_label describes the reading).
    """
    if len(result.t) == 0:
        raise ValueError('a run without samples has nothing to plot')
    return {
        'xy': _xy(result, title),
        'errors': _errors(result, title),
        'velocities': _velocities(result, title),
        'e_theta': _e_theta(result, title),
        'bounds': _bounds(result, title, s, mu_bound, mu_label),
    }


def plot_run(
    result: SimResult,
    folder: str | Path,
    *,
    title: str,
    s: float | None = None,
    mu_bound: float | None = None,
    prefix: str = '',
) -> dict[str, tuple[Path, Figure]]:
    """Write each figure as folder/<prefix><name>.png (folder made if needed).

    Return {name: (path, figure)}.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = {}
    for name, fig in run_figures(result, title=title, s=s, mu_bound=mu_bound).items():
        path = folder / f'{prefix}{name}.png'
        fig.savefig(path, dpi=DPI, format='png')
        written[name] = (path, fig)
    return written
