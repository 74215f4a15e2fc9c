"""A time-stamped trajectory file, interpolated by a quintic spline of (x, y)."""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..csv_columns import read_csv_columns
from ..errors import ProfileError
from .profile import Profile, ReferenceSample, planar_twist

__all__ = ['REST_SPEED', 'TrajectoryFile']


REST_SPEED = 1e-3  # m/s: TrajectoryFile(allow_rest=True) checks no heading slower than this


class TrajectoryFile(Profile):
    """A trajectory given as samples (t, x, y, theta[, v, omega]), e.g. from a CSV file.

    x(t) and y(t) are interpolated by quintic (C^4) splines; the pose, v_r = |p'|,
    theta_r = atan2(y', x'), omega_r and their derivatives all follow from the same
    splines, so the reference is an exact unicycle trajectory consistent with (16).
    The file's theta (and v, omega when given) are checked against the interpolation.
    """

    def __init__(
        self,
        t: Sequence[float],
        x: Sequence[float],
        y: Sequence[float],
        theta: Sequence[float],
        *,
        v: Sequence[float] | None = None,
        omega: Sequence[float] | None = None,
        source: str = 'trajectory',
        heading_tolerance: float = 0.2,
        check_until: float | None = None,
        allow_rest: bool = False,
        end_derivatives: tuple[tuple[float, ...], tuple[float, ...]] | None = None,
    ) -> None:
        """Interpolate the samples; check them over [0, check_until] (default: all of them).

        check_until is the time the trajectory is used for (a scenario's duration, from
        the first stamp): a recording that ends at rest after it is accepted.
        allow_rest: the speed may reach zero (a planner's trajectory from rest to rest,
        which core.trajectory.retime then plays at v_r >= v_min); the heading and twist checks skip
        the samples at rest (slower than REST_SPEED), where the direction of motion is not
        defined. end_derivatives: ((x', y', x'', y'') at the first sample, the same at the
        last), imposed on the splines instead of the not-a-knot ends (a planner's rest).
        """
        from scipy.interpolate import make_interp_spline

        self.source = source
        arrays = {'t': t, 'x': x, 'y': y, 'theta': theta}
        if v is not None:
            arrays['v'] = v
        if omega is not None:
            arrays['omega'] = omega
        data = {key: np.asarray(value, dtype=float) for key, value in arrays.items()}
        n = len(data['t'])
        for key, values in data.items():
            if values.ndim != 1 or len(values) != n:
                raise ProfileError(f'{source}: column {key} has {len(values)} rows, t has {n}')
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                raise ProfileError(f'{source}: column {key} is not finite at row {bad[0] + 1}')
        if n < 6:
            raise ProfileError(f'{source}: needs at least 6 samples for a quintic spline, has {n}')
        steps = np.diff(data['t'])
        bad = np.flatnonzero(steps <= 0.0)
        if bad.size:
            i = int(bad[0])
            kind = 'duplicate' if steps[i] == 0.0 else 'unsorted'
            raise ProfileError(
                f'{source}: {kind} times at rows {i + 1} and {i + 2} '
                f'(t = {data["t"][i]:g}, {data["t"][i + 1]:g}); times must strictly increase')
        self.t0 = float(data['t'][0])
        self.t_end = float(data['t'][-1]) - self.t0
        tt = data['t'] - self.t0
        bc_x: Any = None
        bc_y: Any = None
        if end_derivatives is not None:
            (x1, y1, x2, y2), (x1e, y1e, x2e, y2e) = end_derivatives
            bc_x = ([(1, x1), (2, x2)], [(1, x1e), (2, x2e)])
            bc_y = ([(1, y1), (2, y2)], [(1, y1e), (2, y2e)])
        self._px = make_interp_spline(tt, data['x'], k=5, bc_type=bc_x)
        self._py = make_interp_spline(tt, data['y'], k=5, bc_type=bc_y)
        self._x0 = float(data['x'][0])
        self.allow_rest = allow_rest
        until = self.t_end if check_until is None else min(float(check_until), self.t_end)
        self._check(tt, data, heading_tolerance, until)

    def _check(self, tt: np.ndarray, data: dict[str, np.ndarray], tolerance: float,
               until: float) -> None:
        used = int(np.searchsorted(tt, until, side='right'))  # the rows up to `until`
        # 20 points per interval (at most 2e6: a file of 1e6 rows), for the speed and for
        # the direction of motion between rows.
        dense = np.linspace(0.0, until, min(2_000_000, max(1000, 20 * used)))
        v = np.hypot(self._px(dense, 1), self._py(dense, 1))
        if v.min() <= 1e-6 and not self.allow_rest:
            i = int(np.argmin(v))
            raise ProfileError(
                f'{self.source}: the interpolated speed reaches {v[i]:.3g} m/s at '
                f't = {dense[i] + self.t0:.3f} s; v_r must be > 0 (Assumption 1)')
        self._check_forwards(tt, data, dense)
        tt, data = tt[:used], {key: values[:used] for key, values in data.items()}
        if self.allow_rest:  # the checks below need a direction of motion
            moving = np.hypot(self._px(tt, 1), self._py(tt, 1)) > REST_SPEED
            tt, data = tt[moving], {key: values[moving] for key, values in data.items()}
            if not tt.size:
                return
        heading = np.arctan2(self._py(tt, 1), self._px(tt, 1))
        gap = np.abs((data['theta'] - heading + np.pi) % (2 * np.pi) - np.pi)
        i = int(np.argmax(gap))
        if gap[i] > tolerance:
            raise ProfileError(
                f'{self.source}: theta at t = {data["t"][i]:g} differs from the path direction '
                f'by {gap[i]:.3f} rad; a unicycle moves along its heading')
        speed, turn = self.twist(tt)
        for column, model, unit, verb in (('v', speed, 'm/s', 'moves'),
                                          ('omega', turn, 'rad/s', 'turns')):
            if column not in data:
                continue
            err = np.abs(data[column] - model)
            i = int(np.argmax(err))
            if err[i] > 0.05 * max(1.0, abs(float(model[i]))):
                raise ProfileError(
                    f'{self.source}: {column} at t = {data["t"][i]:g} is '
                    f'{data[column][i]:g} {unit} but the path {verb} at {model[i]:.4g} {unit}')

    def _check_forwards(self, tt: np.ndarray, data: dict[str, np.ndarray],
                        dense: np.ndarray) -> None:
        """Refuse an interpolation that runs backwards between two rows.

        Uneven samples (a slow stretch, a stop) make the quintic spline overshoot: between
        two rows it can turn back, where its heading flips by pi while the reference's
        omega_r stays small, and the law answers with a huge turn rate. The direction of
        motion must stay within 90 degrees of the chord from one row to the next.
        """
        i = np.clip(np.searchsorted(tt, dense, side='right') - 1, 0, len(tt) - 2)
        chord_x = data['x'][i + 1] - data['x'][i]
        chord_y = data['y'][i + 1] - data['y'][i]
        vx, vy = self._px(dense, 1), self._py(dense, 1)
        forwards = vx * chord_x + vy * chord_y
        backwards = forwards <= 0.0
        if self.allow_rest:  # at rest there is no direction; moving, it must be forwards
            backwards &= np.hypot(vx, vy) > REST_SPEED
        bad = np.flatnonzero(backwards)
        if not bad.size:
            return
        j, k = int(bad[0]), int(i[bad[0]])
        rows = (f'between the rows at t = {data["t"][k]:g} and {data["t"][k + 1]:g} s')
        if chord_x[j] == 0.0 and chord_y[j] == 0.0:
            raise ProfileError(
                f'{self.source}: the trajectory stops {rows} (the same position twice); '
                'v_r must be > 0 (Assumption 1): split the trajectory at the stop')
        raise ProfileError(
            f'{self.source}: the interpolated path runs backwards {rows} (at '
            f't = {dense[j] + self.t0:.3f} s): the samples are too uneven for the spline '
            '(a slow stretch or a stop between fast ones); resample them evenly in time, or '
            'split the trajectory at a stop')

    @classmethod
    def from_csv(cls, path: str, *, check_until: float | None = None) -> TrajectoryFile:
        """Read a CSV file with a header naming t, x, y, theta and optionally v, omega."""
        columns = read_csv_columns(path, ProfileError, what='trajectory file')
        header = list(columns)
        missing = [name for name in ('t', 'x', 'y', 'theta') if name not in header]
        if missing:
            raise ProfileError(
                f'{path}: the header must name t, x, y, theta (v, omega optional); '
                f'missing {", ".join(missing)}')
        unknown = [name for name in header if name not in ('t', 'x', 'y', 'theta', 'v', 'omega')]
        if unknown:
            raise ProfileError(f'{path}: unknown column(s) {", ".join(unknown)}')
        return cls(
            columns['t'], columns['x'], columns['y'], columns['theta'],
            v=columns.get('v'), omega=columns.get('omega'), source=path,
            check_until=check_until)

    def _check_time(self, t: float) -> None:
        if not 0.0 <= t <= self.t_end + 1e-9:
            raise ProfileError(
                f'{self.source}: t = {t:g} s is outside the trajectory (0 to {self.t_end:g} s '
                'after its first stamp)')

    def sample(self, t: float) -> ReferenceSample:
        self._check_time(t)
        x, x1, x2, x3 = (float(self._px(t, k)) for k in range(4))
        y, y1, y2, y3 = (float(self._py(t, k)) for k in range(4))
        v2 = x1 * x1 + y1 * y1
        v = math.sqrt(v2)
        cross = x1 * y2 - y1 * x2
        dot = x1 * x2 + y1 * y2
        omega = cross / v2
        domega = (x1 * y3 - y1 * x3) / v2 - cross * 2.0 * dot / (v2 * v2)
        return ReferenceSample(t, x, y, math.atan2(y1, x1), v, omega, dot / v, domega)

    def twist(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x1, y1 = self._px(t, 1), self._py(t, 1)
        x2, y2 = self._px(t, 2), self._py(t, 2)
        v2 = x1 * x1 + y1 * y1
        return np.sqrt(v2), (x1 * y2 - y1 * x2) / v2

    def poses(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (x, y, theta) at the times t, vectorised (t inside the trajectory)."""
        return (np.asarray(self._px(t), dtype=float), np.asarray(self._py(t), dtype=float),
                np.arctan2(self._py(t, 1), self._px(t, 1)))

    def twist_and_rates(
        self, t: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return planar_twist(*(spline(t, k) for k in (1, 2, 3)
                               for spline in (self._px, self._py)))

    def envelope_horizon(self, duration: float) -> float:
        return min(duration, self.t_end)
