"""Reference profiles: the virtual robot (16) as a function of time.

Every profile gives, at any t >= 0, the sample (x_r, y_r, theta_r, v_r, omega_r, v_r',
omega_r'). Poses are exact where a closed form exists (constant twist, figure-eight) and
otherwise come from composite 8-point Gauss-Legendre quadrature of the closed-form twist,
accurate to ~1e-14 m: the reference is never integrated by holding its twist per step.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
import math
from typing import NamedTuple, Sequence

import numpy as np

from .errors import ProfileError
from .kinematics import integrate_arc

__all__ = [
    'ConstantTwist',
    'Envelope',
    'FigureEight',
    'Profile',
    'Rational',
    'ReferenceSample',
    'Sinusoid',
    'TermsProfile',
    'TimeSeries',
    'TrajectoryFile',
]


class ReferenceSample(NamedTuple):
    """The reference robot at time t: pose, twist and the twist's time derivatives."""

    t: float
    x: float
    y: float
    theta: float
    v: float
    omega: float
    dv: float
    domega: float


@dataclass(frozen=True)
class Envelope:
    """Assumption 1's envelope: v_r in [v_r_min, v_r_max], |omega_r| <= omega_r_max."""

    v_r_min: float
    v_r_max: float
    omega_r_max: float

    def __post_init__(self) -> None:
        for name in ('v_r_min', 'v_r_max', 'omega_r_max'):
            if not math.isfinite(getattr(self, name)):
                raise ProfileError(f'envelope {name} must be finite, got {getattr(self, name)}')
        if self.v_r_min <= 0.0:
            raise ProfileError(f'envelope v_r_min must be > 0 (Assumption 1), got {self.v_r_min}')
        if self.v_r_max < self.v_r_min:
            raise ProfileError(
                f'envelope v_r_max ({self.v_r_max}) is below v_r_min ({self.v_r_min})')
        if self.omega_r_max < 0.0:
            raise ProfileError(f'envelope omega_r_max must be >= 0, got {self.omega_r_max}')


class Profile(ABC):
    """A reference trajectory. Subclasses give the twist; the pose follows from it."""

    @abstractmethod
    def sample(self, t: float) -> ReferenceSample:
        """Return the reference at time t (seconds since the start of the profile)."""

    @abstractmethod
    def twist(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (v_r, omega_r) at the times t, vectorised."""

    def envelope(self, duration: float, *, samples_per_second: int = 200) -> Envelope:
        """Measure the envelope of (v_r, omega_r) over [0, duration] on a dense grid.

        Raises ProfileError when v_r is not positive somewhere in that interval.
        """
        count = max(2, int(math.ceil(duration * samples_per_second)) + 1)
        t = np.linspace(0.0, duration, count)
        v, omega = self.twist(t)
        worst = int(np.argmin(v))
        if not np.all(np.isfinite(v)) or not np.all(np.isfinite(omega)):
            raise ProfileError('the reference twist is not finite on [0, duration]')
        if v[worst] <= 0.0:
            raise ProfileError(
                f'v_r must be > 0 (Assumption 1) but v_r({t[worst]:.3f} s) = {v[worst]:.6g} m/s')
        return Envelope(float(v.min()), float(v.max()), float(np.abs(omega).max()))


# ---------------------------------------------------------------------------------------
# Constant twist: lines and circles, exact.

@dataclass(frozen=True)
class ConstantTwist(Profile):
    """v_r, omega_r constant: a line (omega_r = 0) or a circle, from (x0, y0, theta0)."""

    v: float
    omega: float
    x0: float = 0.0
    y0: float = 0.0
    theta0: float = 0.0

    def __post_init__(self) -> None:
        _require_finite(self, ('v', 'omega', 'x0', 'y0', 'theta0'))
        if self.v <= 0.0:
            raise ProfileError(f'v_r must be > 0 (Assumption 1), got {self.v}')

    def sample(self, t: float) -> ReferenceSample:
        x, y, theta = integrate_arc(self.x0, self.y0, self.theta0, self.v, self.omega, t)
        return ReferenceSample(t, x, y, theta, self.v, self.omega, 0.0, 0.0)

    def twist(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.full_like(t, self.v, dtype=float), np.full_like(t, self.omega, dtype=float)


# ---------------------------------------------------------------------------------------
# Sums of terms: constant + sinusoids + rationals, for v_r and omega_r each.

@dataclass(frozen=True)
class Sinusoid:
    """amplitude * sin(frequency * t + phase); frequency in rad/s."""

    amplitude: float
    frequency: float
    phase: float = 0.0


@dataclass(frozen=True)
class Rational:
    """a + b / (t + c), with c > 0 so that it is defined for every t >= 0."""

    a: float
    b: float
    c: float

    def __post_init__(self) -> None:
        if not self.c > 0.0:
            raise ProfileError(f'a rational term a + b/(t + c) needs c > 0, got c = {self.c}')


@dataclass(frozen=True)
class TimeSeries:
    """f(t) = constant + sum of sinusoids + sum of rationals, with f', and its integral."""

    constant: float = 0.0
    sinusoids: tuple[Sinusoid, ...] = ()
    rationals: tuple[Rational, ...] = ()

    def __post_init__(self) -> None:
        values = [self.constant]
        for s in self.sinusoids:
            values += [s.amplitude, s.frequency, s.phase]
        for r in self.rationals:
            values += [r.a, r.b, r.c]
        if not all(math.isfinite(value) for value in values):
            raise ProfileError(f'every coefficient must be finite: {self}')

    def value(self, t: float) -> float:
        """Return f(t)."""
        total = self.constant
        for s in self.sinusoids:
            total += s.amplitude * math.sin(s.frequency * t + s.phase)
        for r in self.rationals:
            total += r.a + r.b / (t + r.c)
        return total

    def derivative(self, t: float) -> float:
        """Return f'(t)."""
        total = 0.0
        for s in self.sinusoids:
            total += s.amplitude * s.frequency * math.cos(s.frequency * t + s.phase)
        for r in self.rationals:
            total -= r.b / (t + r.c) ** 2
        return total

    def integral(self, t: float) -> float:
        """Return the closed-form integral of f from 0 to t."""
        total = self.constant * t
        for s in self.sinusoids:
            if s.frequency == 0.0:
                total += s.amplitude * math.sin(s.phase) * t
            else:
                total -= s.amplitude / s.frequency * (
                    math.cos(s.frequency * t + s.phase) - math.cos(s.phase))
        for r in self.rationals:
            total += r.a * t + r.b * math.log((t + r.c) / r.c)
        return total

    def values(self, t: np.ndarray) -> np.ndarray:
        """Return f at the times t, vectorised."""
        total = np.full_like(t, self.constant, dtype=float)
        for s in self.sinusoids:
            total += s.amplitude * np.sin(s.frequency * t + s.phase)
        for r in self.rationals:
            total += r.a + r.b / (t + r.c)
        return total


# Nodes and weights of 8-point Gauss-Legendre on [0, 1]: exact for polynomials of degree 15.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_NODES = tuple(float(x) for x in (_GL_X + 1.0) / 2.0)
_GL_WEIGHTS = tuple(float(w) for w in _GL_W / 2.0)


@dataclass(frozen=True)
class TermsProfile(Profile):
    """v_r(t) and omega_r(t) given as TimeSeries; theta_r in closed form, x_r, y_r by quadrature.

    The position integral is cached at panel boundaries every `panel` seconds, so a sample
    costs one 8-point quadrature over at most one panel (plus the panels added once).
    """

    v_r: TimeSeries
    omega_r: TimeSeries
    x0: float = 0.0
    y0: float = 0.0
    theta0: float = 0.0
    panel: float = 0.05
    _cache: list[tuple[float, float]] = field(
        default_factory=lambda: [(0.0, 0.0)], init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _require_finite(self, ('x0', 'y0', 'theta0'))
        if self.v_r.value(0.0) <= 0.0:
            raise ProfileError(
                f'v_r must be > 0 (Assumption 1) but v_r(0) = {self.v_r.value(0.0):.6g} m/s')

    def _theta(self, t: float) -> float:
        return self.theta0 + self.omega_r.integral(t)

    def _segment(self, a: float, b: float) -> tuple[float, float]:
        """Return the integral of v_r (cos, sin) theta_r over [a, b] (relative to x0, y0)."""
        h = b - a
        sx = 0.0
        sy = 0.0
        for node, weight in zip(_GL_NODES, _GL_WEIGHTS):
            tau = a + h * node
            speed = self.v_r.value(tau)
            theta = self._theta(tau)
            sx += weight * speed * math.cos(theta)
            sy += weight * speed * math.sin(theta)
        return sx * h, sy * h

    def _position(self, t: float) -> tuple[float, float]:
        k = int(t // self.panel)
        cache = self._cache
        while len(cache) <= k:
            i = len(cache)
            dx, dy = self._segment((i - 1) * self.panel, i * self.panel)
            px, py = cache[-1]
            cache.append((px + dx, py + dy))
        px, py = cache[k]
        start = k * self.panel
        if t > start:
            dx, dy = self._segment(start, t)
            px += dx
            py += dy
        return self.x0 + px, self.y0 + py

    def sample(self, t: float) -> ReferenceSample:
        if t < 0.0:
            raise ProfileError(f'a profile starts at t = 0; got t = {t}')
        x, y = self._position(t)
        return ReferenceSample(
            t, x, y, self._theta(t), self.v_r.value(t), self.omega_r.value(t),
            self.v_r.derivative(t), self.omega_r.derivative(t))

    def twist(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.v_r.values(t), self.omega_r.values(t)


# ---------------------------------------------------------------------------------------
# Figure-eight, closed form.

@dataclass(frozen=True)
class FigureEight(Profile):
    """x = cx + a sin(w t), y = cy + b sin(2 w t), w = 2 pi / period; v_r > 0 throughout.

    x' = a w cos(w t) and y' = 2 b w cos(2 w t) never vanish together, so the heading
    theta_r = atan2(y', x') (wrapped) and omega_r = (x' y'' - y' x'') / v^2 are defined.
    """

    a: float
    b: float
    period: float
    cx: float = 0.0
    cy: float = 0.0

    def __post_init__(self) -> None:
        _require_finite(self, ('a', 'b', 'period', 'cx', 'cy'))
        if self.a <= 0.0 or self.b <= 0.0:
            raise ProfileError(f'figure-eight sizes must be > 0, got a={self.a}, b={self.b}')
        if self.period <= 0.0:
            raise ProfileError(f'figure-eight period must be > 0, got {self.period}')

    def _derivatives(self, t: float) -> tuple[float, ...]:
        w = 2.0 * math.pi / self.period
        a, b = self.a, self.b
        su, cu = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2 * w * t), math.cos(2 * w * t)
        x, y = self.cx + a * su, self.cy + b * s2
        x1, y1 = a * w * cu, 2 * b * w * c2
        x2, y2 = -a * w * w * su, -4 * b * w * w * s2
        x3, y3 = -a * w ** 3 * cu, -8 * b * w ** 3 * c2
        return x, y, x1, y1, x2, y2, x3, y3

    def sample(self, t: float) -> ReferenceSample:
        x, y, x1, y1, x2, y2, x3, y3 = self._derivatives(t)
        v2 = x1 * x1 + y1 * y1
        v = math.sqrt(v2)
        cross = x1 * y2 - y1 * x2
        dot = x1 * x2 + y1 * y2
        omega = cross / v2
        dv = dot / v
        # d/dt (cross / v2) with cross' = x' y''' - y' x''' and v2' = 2 (x' x'' + y' y'').
        domega = (x1 * y3 - y1 * x3) / v2 - cross * 2.0 * dot / (v2 * v2)
        return ReferenceSample(t, x, y, math.atan2(y1, x1), v, omega, dv, domega)

    def twist(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = 2.0 * math.pi / self.period
        x1, y1 = self.a * w * np.cos(w * t), 2 * self.b * w * np.cos(2 * w * t)
        x2, y2 = -self.a * w * w * np.sin(w * t), -4 * self.b * w * w * np.sin(2 * w * t)
        v2 = x1 * x1 + y1 * y1
        return np.sqrt(v2), (x1 * y2 - y1 * x2) / v2


# ---------------------------------------------------------------------------------------
# A time-stamped trajectory file, interpolated by a quintic spline of (x, y).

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
    ) -> None:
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
        self._px = make_interp_spline(tt, data['x'], k=5)
        self._py = make_interp_spline(tt, data['y'], k=5)
        self._x0 = float(data['x'][0])
        self._check(tt, data, heading_tolerance)

    def _check(self, tt: np.ndarray, data: dict[str, np.ndarray], tolerance: float) -> None:
        dense = np.linspace(0.0, self.t_end, max(1000, 20 * len(tt)))
        v, _ = self.twist(dense)
        if v.min() <= 1e-6:
            i = int(np.argmin(v))
            raise ProfileError(
                f'{self.source}: the interpolated speed reaches {v[i]:.3g} m/s at '
                f't = {dense[i] + self.t0:.3f} s; v_r must be > 0 (Assumption 1)')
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

    @classmethod
    def from_csv(cls, path: str) -> TrajectoryFile:
        """Read a CSV file with a header naming t, x, y, theta and optionally v, omega."""
        import csv

        try:
            with open(path, newline='', encoding='utf-8') as stream:
                # Keep each row's line number in the file (comment lines are skipped).
                rows = [(number, next(csv.reader([line]), []))
                        for number, line in enumerate(stream, start=1)
                        if line.strip() and not line.startswith('#')]
        except OSError as exc:
            raise ProfileError(f'{path}: cannot read the trajectory file: {exc.strerror}') from exc
        except UnicodeDecodeError as exc:
            raise ProfileError(f'{path}: not a UTF-8 text file ({exc.reason})') from None
        if not rows:
            raise ProfileError(f'{path}: the trajectory file is empty')
        header = [name.strip() for name in rows[0][1]]
        missing = [name for name in ('t', 'x', 'y', 'theta') if name not in header]
        if missing:
            raise ProfileError(
                f'{path}: the header must name t, x, y, theta (v, omega optional); '
                f'missing {", ".join(missing)}')
        unknown = [name for name in header if name not in ('t', 'x', 'y', 'theta', 'v', 'omega')]
        if unknown:
            raise ProfileError(f'{path}: unknown column(s) {", ".join(unknown)}')
        columns: dict[str, list[float]] = {name: [] for name in header}
        for number, row in rows[1:]:
            if len(row) != len(header):
                raise ProfileError(
                    f'{path}:{number}: expected {len(header)} fields, got {len(row)}')
            for name, text in zip(header, row):
                try:
                    columns[name].append(float(text))
                except ValueError:
                    raise ProfileError(
                        f'{path}:{number}: {name} = {text.strip()!r} is not a number') from None
        return cls(
            columns['t'], columns['x'], columns['y'], columns['theta'],
            v=columns.get('v'), omega=columns.get('omega'), source=path)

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


def _require_finite(obj: object, names: Sequence[str]) -> None:
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise ProfileError(
                f'{type(obj).__name__}.{name} must be a finite number, got {value!r}')

