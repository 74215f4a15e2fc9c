"""The figures: valid PNG files of the documented size, and what is drawn is the run's data."""

from __future__ import annotations

import math
from pathlib import Path
import struct

from matplotlib.colors import to_rgba
import numpy as np
import pytest

from unicycle_tracking.analysis.plots import DPI, FIGSIZE, FIGURES, plot_run, run_figures
from unicycle_tracking.core.sim.pure import SimResult

SCENARIO, DURATION = 'curvilinear', 6.0  # the `sim` fixture's run
TITLE = 'curvilinear: k_e = 0.5, k_mu = 3.3'
S, MU_BOUND = 2.121, 0.503


def png_size(path: Path) -> tuple[int, int]:
    """Return (width, height) from a PNG's IHDR chunk, after checking the signature."""
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n', f'{path} is not a PNG'
    length, kind = struct.unpack('>I4s', data[8:16])
    assert kind == b'IHDR' and length == 13
    width, height = struct.unpack('>II', data[16:24])
    assert data[-8:-4] == b'IEND'  # complete file
    return width, height


def xy(line: object) -> np.ndarray:
    data: np.ndarray = line.get_xydata()  # type: ignore[attr-defined]
    return data


def test_every_figure_is_a_png_of_the_documented_size(sim: SimResult, tmp_path: Path) -> None:
    written = plot_run(sim, tmp_path / 'new' / 'folder', title=TITLE, s=S, mu_bound=MU_BOUND)
    assert tuple(written) == FIGURES
    for name, (path, fig) in written.items():
        assert path == tmp_path / 'new' / 'folder' / f'{name}.png'
        assert png_size(path) == (round(FIGSIZE[0] * DPI), round(FIGSIZE[1] * DPI))
        assert TITLE in fig.get_suptitle()


def test_xy_paths(sim: SimResult) -> None:
    fig = run_figures(sim, title=TITLE)['xy']
    (ax,) = fig.axes
    robot, ref = ax.get_lines()
    assert np.array_equal(xy(robot), np.column_stack([sim.x, sim.y]))
    assert np.array_equal(xy(ref), np.column_stack([sim.x_r, sim.y_r]))
    assert to_rgba(robot.get_color()) == to_rgba('green')
    assert robot.get_linestyle() == '-'
    assert to_rgba(ref.get_color()) == to_rgba('red') and ref.get_linestyle() == '--'
    assert ax.get_xlabel() == 'x [m]' and ax.get_ylabel() == 'y [m]'
    # The robot starts at the start pose of the scenario, ahead of the reference.
    assert xy(robot)[0] == pytest.approx([1.2, 1.2])
    assert xy(ref)[0] == pytest.approx([0.0, 0.0])


def test_errors_against_time(sim: SimResult) -> None:
    (ax,) = run_figures(sim, title=TITLE)['errors'].axes
    e_x, e_y, mu = ax.get_lines()
    for line, values, label in ((e_x, sim.e_x, '$e_x$ [m]'), (e_y, sim.e_y, '$e_y$ [m]'),
                                (mu, sim.mu, r'$\mu$ [rad]')):
        assert np.array_equal(xy(line), np.column_stack([sim.t, values]))
        assert line.get_label() == label
    assert ax.get_xlabel() == 't [s]'
    assert '[m]' in ax.get_ylabel() and '[rad]' in ax.get_ylabel()
    # mu decays as mu0 exp(-k_mu t) (closed loop (24)); sampled at dt = 0.01 s the decay is
    # a few per cent faster after 1 s (zero-order hold, O(k_mu dt) per step).
    k = int(np.searchsorted(sim.t, 1.0))
    assert xy(mu)[k, 1] == pytest.approx(sim.mu[0] * math.exp(-3.3 * sim.t[k]), rel=0.1)


def test_velocities(sim: SimResult) -> None:
    top, bottom = run_figures(sim, title=TITLE)['velocities'].axes
    v, v_r = top.get_lines()
    w, w_r = bottom.get_lines()
    assert np.array_equal(xy(v), np.column_stack([sim.t, sim.v]))
    assert np.array_equal(xy(v_r), np.column_stack([sim.t, 1.6 - 0.1 * np.sin(sim.t)]))
    assert np.array_equal(xy(w), np.column_stack([sim.t, sim.omega]))
    assert np.allclose(xy(w_r)[:, 1], 0.5 * np.sin(0.25 * sim.t), atol=1e-12)
    for robot, ref in ((v, v_r), (w, w_r)):
        assert to_rgba(robot.get_color()) == to_rgba('green')
        assert to_rgba(ref.get_color()) == to_rgba('red') and ref.get_linestyle() == '--'
    assert top.get_ylabel() == 'v [m/s]' and bottom.get_ylabel() == r'$\omega$ [rad/s]'
    assert bottom.get_xlabel() == 't [s]'
    # The dip of Sec. 4.1: the robot starts ahead, so it slows down below v_r first.
    assert np.min(xy(v)[:, 1] - xy(v_r)[:, 1]) < -0.3


def test_e_theta(sim: SimResult) -> None:
    (ax,) = run_figures(sim, title=TITLE)['e_theta'].axes
    (line,) = ax.get_lines()
    assert np.array_equal(xy(line), np.column_stack([sim.t, sim.e_theta]))
    assert xy(line)[0, 1] == pytest.approx(0.3)
    assert ax.get_ylabel() == r'$e_\theta$ [rad]' and ax.get_xlabel() == 't [s]'


def test_bounds_figure(sim: SimResult) -> None:
    top, bottom = run_figures(sim, title=TITLE, s=S, mu_bound=MU_BOUND)['bounds'].axes
    e, s = top.get_lines()
    mu, mu_bound = bottom.get_lines()
    assert np.allclose(xy(e)[:, 1], np.sqrt(sim.e_x ** 2 + sim.e_y ** 2), rtol=0, atol=1e-15)
    assert np.array_equal(xy(mu)[:, 1], np.abs(sim.mu))
    assert np.array_equal(xy(s), [[0.0, S], [sim.t[-1], S]])
    assert np.array_equal(xy(mu_bound), [[0.0, MU_BOUND], [sim.t[-1], MU_BOUND]])
    for bound in (s, mu_bound):
        assert to_rgba(bound.get_color()) == to_rgba('red') and bound.get_linestyle() == '--'
    assert top.get_ylabel() == r'$\|e\|$ [m]' and bottom.get_ylabel() == r'$|\mu|$ [rad]'
    assert '2.121 m' in s.get_label() and '0.503 rad' in mu_bound.get_label()
    # Both stay below their bounds in Sec. 4.1 (in the printed, q1 = v_r_max reading).
    assert xy(e)[:, 1].max() < S and xy(mu)[:, 1].max() < MU_BOUND


def test_no_bound_no_line(sim: SimResult) -> None:
    top, bottom = run_figures(sim, title=TITLE)['bounds'].axes
    assert len(top.get_lines()) == 1 and len(bottom.get_lines()) == 1


def test_an_empty_run_is_refused(sim: SimResult) -> None:
    empty = SimResult(**{name: getattr(sim, name)[:0] for name in SimResult.__dataclass_fields__})
    with pytest.raises(ValueError, match='nothing to plot'):
        run_figures(empty, title=TITLE)
