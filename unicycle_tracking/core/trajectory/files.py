"""Trajectory files for `unicycle-tracking send`: CSV (simulator or profile columns) or YAML.

- A simulator CSV (`simulate --out`, `inspect --csv`: columns t, x, y, theta, x_r, y_r,
  theta_r, v, omega, v_r, omega_r, ...) gives its reference (x_r, y_r, theta_r, v_r, omega_r),
  or with robot=True the robot's own path (x, y, theta, v, omega): a teach-and-repeat
  recording.
- A profile CSV (the `profile.type: file` format: t, x, y, theta and optionally v, omega).
- A YAML scenario: its profile sampled every `step` seconds (default: its dt) over its
  duration, with the twist and its derivatives.
Times are shifted so that the first sample is at t = 0 (the trajectory starts at its stamp).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

from ..csv_columns import read_csv_columns
from ..errors import CoreError

__all__ = ['Samples', 'TrajectoryFileError', 'load_samples']

SIM_REFERENCE = ('t', 'x_r', 'y_r', 'theta_r', 'v_r', 'omega_r')
SIM_ROBOT = ('t', 'x', 'y', 'theta', 'v', 'omega')


class TrajectoryFileError(CoreError, ValueError):
    """A trajectory file cannot be read; the message names the file and the problem."""


class Samples(NamedTuple):
    """A trajectory as samples: t from 0 (s), pose, and (optionally) twist and its rates."""

    t: list[float]
    x: list[float]
    y: list[float]
    theta: list[float]
    v: list[float] | None = None
    omega: list[float] | None = None
    dv: list[float] | None = None
    domega: list[float] | None = None
    source: str = ''


def load_samples(path: str | Path, *, robot: bool = False, step: float | None = None
                 ) -> Samples:
    """Read a trajectory file (see the module docstring) into Samples."""
    path = Path(path)
    if not path.is_file():
        raise TrajectoryFileError(f'{path}: no such file')
    if path.suffix in ('.yaml', '.yml'):
        return _from_scenario(path, step)
    if path.suffix != '.csv':
        raise TrajectoryFileError(f'{path}: expected a .csv or a .yaml file')
    columns = read_csv_columns(path, TrajectoryFileError)
    if all(name in columns for name in SIM_REFERENCE):
        names = SIM_ROBOT if robot else SIM_REFERENCE
        what = 'the robot columns' if robot else 'the reference columns'
    elif all(name in columns for name in ('t', 'x', 'y', 'theta')):
        if robot:
            raise TrajectoryFileError(f'{path}: --robot needs a simulator CSV (x_r, ... '
                                      'columns); this is a profile CSV')
        names = ('t', 'x', 'y', 'theta', 'v', 'omega')
        what = 'a profile CSV'
    else:
        raise TrajectoryFileError(
            f"{path}: the header must name t, x, y, theta (a profile CSV) or the simulator's "
            f'columns; it has {", ".join(columns) or "nothing"}')
    t = columns[names[0]]
    if not t:
        raise TrajectoryFileError(f'{path}: no rows')
    t0 = t[0]
    optional = [columns.get(name) for name in names[4:]]
    return Samples([ti - t0 for ti in t], columns[names[1]], columns[names[2]],
                   columns[names[3]], optional[0], optional[1], source=f'{path} ({what})')


def _from_scenario(path: Path, step: float | None) -> Samples:
    from ..params.scenario import load_scenario

    scenario = load_scenario(path)
    h = scenario.dt if step is None else step
    if not (math.isfinite(h) and h > 0.0):
        raise TrajectoryFileError(f'--step must be finite and > 0, got {h!r}')
    count = int(math.floor(scenario.duration / h + 1e-9)) + 1
    times = [k * h for k in range(count)]
    if times[-1] < scenario.duration - 1e-9:
        times.append(scenario.duration)
    rows = [scenario.profile.sample(t) for t in times]
    return Samples(times, [r.x for r in rows], [r.y for r in rows], [r.theta for r in rows],
                   [r.v for r in rows], [r.omega for r in rows], [r.dv for r in rows],
                   [r.domega for r in rows], source=f'{path} (the profile of {scenario.name}, '
                                                     f'every {h:g} s)')
