"""Retiming received trajectories: the speed floor v_min, time scaling to the limits, paths.

Assumption 1 of the paper needs v_r >= v_r,min > 0, and the cascade law's alpha =
atan2(N, D) turns the robot around where D = v_r - k_e e_x - omega_r e_y < 0, which any
robot a few millimetres ahead of a reference at rest causes. Planners' trajectories start
and end at rest. The generator therefore plays a received trajectory with its slow
stretches (planned speed below `trajectory.v_min`) run at v_min along the same path
(`floor_speed`):

    dt'/dt = min(1, v(t) / v_min),   t'(t_a) = t_a,

where t is the planner's time, t' the played time and t_a the first time the planned speed
reaches v_min. Wherever the planned speed is at least v_min the played reference is the
planned one, shifted by the time saved before it; the first slow stretch (the start from
rest) is played at v_min ending exactly at t_a, so up to there the planner's timing is kept
exactly, and the reference starts a little after the planned start (when the planned motion
has covered what v_min covers by t_a). The last slow stretch (the arrival at rest) arrives at
the final point at v_min, earlier than planned by what it saves; the controller's end
behaviour (stop, or hold) then brings the robot to rest there. A slow stretch in the middle
(a planned stop) is run through at v_min, and what follows moves earlier by the time saved:
split a trajectory at a stop to keep its timing. So v_r >= v_min on the whole played
trajectory (a blend onto it from the reference it replaces keeps at least v_min / 2 along
its path: core.trajectory.splice), its envelope has v_r,min = v_min, and the law never sees the
singular v_r = 0.

`time_scale` is the uniform time scaling of a trajectory to the limits (Hollerbach 1984,
"Dynamic scaling of manipulator trajectories"): playing it k times slower divides v_r and
omega_r by k and their rates by k^2, so the smallest k >= 1 that fits is
max(v/v_max, |omega|/omega_max, sqrt(|v'|/accel_max), sqrt(|omega'|/alpha_max)).

`speed_profile_times` times an untimed path: v(s) = min(v_max, sqrt(v_0^2 + 2 a s),
sqrt(v_1^2 + 2 a (L - s))) from a start speed v_0 (the current reference's speed for a
replanned path) to v_1 = v_min at its end. `project_on_polyline` finds where a replanned
path continues from: the point of the polyline nearest the current reference.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

__all__ = ['Peaks', 'floor_speed', 'limit_violations', 'peaks', 'project_on_polyline',
           'speed_profile_times', 'time_scale']

# Samples per second of the played (retimed) trajectory, and at most this many samples.
FLOOR_RATE = 50.0
FLOOR_SAMPLES_MAX = 40_000
# Planned-time grid for the integral of dt'/dt: this many points per played sample.
FLOOR_OVERSAMPLE = 8


def floor_speed(px: Any, py: Any, t_end: float, v_min: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Retime the planar curve (px(t), py(t)), t in [0, t_end], so its speed is >= v_min.

    px, py: splines of the planned trajectory (callable as f(t) and f(t, 1)). Returns
    (t', x, y, t'_0): samples evenly spaced in the played time t' (from t'_0 >= 0, in the
    planner's time), through the planned positions, with dt'/dt = min(1, v / v_min) (see
    the module docstring). A trajectory that never reaches v_min is played at v_min
    throughout from its planned start.
    """
    count = int(min(FLOOR_SAMPLES_MAX, max(64, math.ceil(t_end * FLOOR_RATE) + 1)))
    fine = np.linspace(0.0, t_end, FLOOR_OVERSAMPLE * count)
    speed = np.hypot(px(fine, 1), py(fine, 1))
    rate = np.minimum(1.0, speed / v_min)
    # t'(t) = t_a + integral from t_a of rate (trapezoids), t_a the first fast sample.
    played = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(fine))])
    fast = np.flatnonzero(speed >= v_min)
    shift = fine[fast[0]] - played[fast[0]] if fast.size else 0.0
    played = played + shift
    # Samples evenly spaced in t' (the quintic spline through them needs even spacing:
    # positions evenly spaced in t would crowd near a rest), mapped back to planned times.
    # played is non-decreasing; where the planned speed is zero at one grid point it still
    # rises through the neighbouring intervals, so the inverse is well defined.
    out_t = np.linspace(played[0], played[-1], count)
    planned = np.interp(out_t, played, fine)
    return out_t, np.asarray(px(planned), dtype=float), np.asarray(py(planned), dtype=float), \
        float(played[0])


class Peaks(NamedTuple):
    """The largest |v_r|, |omega_r|, |v_r'|, |omega_r'| of a trajectory and where (s)."""

    v: tuple[float, float]
    omega: tuple[float, float]
    accel: tuple[float, float]
    alpha: tuple[float, float]


def peaks(t: np.ndarray, v: np.ndarray, omega: np.ndarray, dv: np.ndarray,
          domega: np.ndarray) -> Peaks:
    """Return each quantity's largest magnitude and its time on the grid t."""
    def peak(values: np.ndarray) -> tuple[float, float]:
        i = int(np.argmax(np.abs(values)))
        return float(abs(values[i])), float(t[i])
    return Peaks(peak(v), peak(omega), peak(dv), peak(domega))


_LIMITS = (('v', 'v_max', '|v_r|', 'm/s', 1), ('omega', 'omega_max', '|omega_r|', 'rad/s', 1),
           ('accel', 'accel_max', "|v_r'|", 'm/s^2', 2),
           ('alpha', 'alpha_max', "|omega_r'|", 'rad/s^2', 2))
LIMIT_TOLERANCE = 1e-6  # relative: a reference exactly at a limit fits


def limit_violations(p: Peaks, limits: Any, t_offset: float = 0.0) -> list[str]:
    """Return one phrase per limit (limits.*: v_max, omega_max, ...) the peaks exceed."""
    out = []
    for field, name, what, unit, _ in _LIMITS:
        value, at = getattr(p, field)
        limit = getattr(limits, name)
        if math.isfinite(limit) and value > limit * (1.0 + LIMIT_TOLERANCE):
            out.append(f'needs {what} {value:.3g} {unit} at t = {at + t_offset:.2f} s; '
                       f'limits.{name} = {limit:g}')
    return out


def time_scale(p: Peaks, limits: Any) -> float:
    """Return the smallest k >= 1 such that the trajectory played k times slower fits."""
    k = 1.0
    for field, name, _, _, power in _LIMITS:
        limit = getattr(limits, name)
        if math.isfinite(limit):
            k = max(k, (getattr(p, field)[0] / limit) ** (1.0 / power))
    return k


def speed_profile_times(s: np.ndarray, length: float, v_start: float, v_end: float,
                        v_max: float, accel: float) -> np.ndarray:
    """Return the time at each arc length s in [0, length] of the speed profile.

    v(s) = min(v_max, sqrt(v_start^2 + 2 a s), sqrt(v_end^2 + 2 a (L - s))): up from
    v_start at accel a, cruise at v_max, down to v_end at the end. t(s) = integral of ds/v
    in closed form: (v(s) - v_start) / a on the way up, (s - s1) / v_max at cruise, and
    (v(s2) - v(s)) / a on the way down. A start too fast to slow down to v_end within the
    path (v_start^2 > v_end^2 + 2 a L) starts on the way down.
    """
    a = accel
    v_start = min(v_start, v_max)
    s = np.clip(np.asarray(s, dtype=float), 0.0, length)
    s_up = (v_max * v_max - v_start * v_start) / (2.0 * a)  # where the ramp up reaches v_max
    s_down = length - (v_max * v_max - v_end * v_end) / (2.0 * a)  # the ramp down from v_max
    if s_up <= s_down:
        s1, s2 = s_up, s_down
    else:  # no cruise: up and down meet
        s1 = s2 = (v_end * v_end - v_start * v_start + 2.0 * a * length) / (4.0 * a)
    s1, s2 = min(max(s1, 0.0), length), min(max(s2, 0.0), length)

    def up(u: np.ndarray | float) -> np.ndarray:
        return np.sqrt(v_start * v_start + 2.0 * a * np.asarray(u, dtype=float))

    def down(u: np.ndarray | float) -> np.ndarray:
        return np.sqrt(v_end * v_end + 2.0 * a * np.maximum(length - np.asarray(u), 0.0))

    t1 = float(up(s1) - v_start) / a
    cruise = max(v_max, 1e-12)
    t2 = t1 + (s2 - s1) / cruise
    out: np.ndarray = np.where(
        s <= s1, (up(s) - v_start) / a,
        np.where(s <= s2, t1 + (s - s1) / cruise, t2 + (down(s2) - down(s)) / a))
    return out


def project_on_polyline(x: np.ndarray, y: np.ndarray, qx: float, qy: float
                        ) -> tuple[int, float, float, float]:
    """Return (i, u, px, py): the point of the polyline nearest (qx, qy).

    It lies on segment i (from point i to i + 1) at fraction u in [0, 1]. The nearest of
    several equally near points is the first.
    """
    ax, ay = x[:-1], y[:-1]
    dx, dy = np.diff(x), np.diff(y)
    length2 = dx * dx + dy * dy
    u = np.where(length2 > 0.0,
                 ((qx - ax) * dx + (qy - ay) * dy) / np.where(length2 > 0.0, length2, 1.0),
                 0.0)
    u = np.clip(u, 0.0, 1.0)
    cx, cy = ax + u * dx, ay + u * dy
    i = int(np.argmin(np.hypot(cx - qx, cy - qy)))
    return i, float(u[i]), float(cx[i]), float(cy[i])
