"""Trajectories at run time: validation, time parameterisation, and the generator's timeline.

A Timeline is a sequence of Segments in absolute time (integer nanoseconds, the stamps of
ROS messages). Each segment plays a Profile: at stamp s in [start_ns, end_ns] the reference
is profile.sample((s - start_ns) 1e-9 + offset). The scenario's profile is the first
segment; trajectories received at run time join it with joint_trajectory_controller's
semantics (`Timeline.replace`): a new trajectory replaces whatever was planned from its start
time on (after a blend from the current reference), one that starts in the past is trimmed
to now, and an empty one ends the timeline at its stamp (`Timeline.stop_at`; the
controller's end behaviour then applies).

A received trajectory (TrajectoryInput: what a trajectory_msgs/MultiDOFJointTrajectory or a
nav_msgs/Path says, decoded by ros.trajectory_msgs) becomes a TrajectoryFile profile: x(t) and
y(t) through its points by quintic splines, so pose and twist are continuous between points
(fewer than 6 points are first densified by cubic Hermite segments). `plan_segment` checks
it and refuses with a one-line reason (TrajectoryError), leaving the timeline as it was:
wrong frame, too few points, non-finite values, non-monotonic times, reverse motion (a
negative speed, a heading against the motion, a cusp), a stop in the middle, a trajectory
that ends in the past, one that needs more than limits.* (unless Acceptance.retime), one
whose start is farther than max_start_error from the robot. Rests at the ends are played at
v_min (core.trajectory.retime.floor_speed); an untimed Path (stamps all zero or all equal, as
Nav2's) is timed by core.trajectory.retime.speed_profile_times, from the current reference's speed
and its nearest point when it replaces one that plays. `TrajectoryManager` splices an accepted
trajectory onto the one it replaces with a blend (core.trajectory.splice), and records each one as
a goal with its outcome (core.trajectory.goals). A start outside the admissible region
(54)/(55)/e_theta(t0) of the bounds, for the robot's own error against the trajectory's own
envelope, is accepted with a warning. `plan` (a worker may run it: numpy and scipy only) and
`complete` (on the executor) split the work so that a long trajectory never pauses the reference.

`Timeline.path` is what `reference_path` (nav_msgs/Path) shows: the poses of the stretch of
contiguous segments that is current (or next), sampled every PATH_STEP seconds (coarser for
long trajectories, at most PATH_MAX_POSES poses) and always at each segment's exact end, so
the last pose's stamp is where the reference ends. The path's own stamp is the start of its
newest segment.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

from typing import NamedTuple, Sequence

import numpy as np
# Imported here, at start-up, not in the first trajectory's callback: the first import of
# scipy.interpolate takes up to seconds on a loaded machine, and the reference would stall.
from scipy.interpolate import make_interp_spline

from ..errors import ConfigError, CoreError, ProfileError
from ..kinematics import wrap_angle
from ..law.bounds import check_start, compute_bounds
from ..law.cascade import Gains, cascade_law, pose_from_error, tracking_error
from ..limits import CommandLimits
from ..reference.envelope import Envelope
from ..reference.profile import Profile, ReferenceSample
from ..reference.spline import REST_SPEED, TrajectoryFile
from .goals import GoalEvent, GoalTolerance, GoalTracker
from .retime import (
    Peaks, floor_speed, limit_violations, peaks, project_on_polyline, speed_profile_times,
    time_scale)
from .splice import Blend

__all__ = [
    'PATH_MAX_POSES', 'PATH_STEP', 'Acceptance', 'Decision', 'PathPose', 'PathTiming',
    'Segment', 'Timeline',
    'TrajectoryError', 'TrajectoryInput', 'TrajectoryManager', 'duration_ns', 'plan_segment',
    'start_jump', 'trapezoid_times']

PATH_STEP = 0.1
PATH_MAX_POSES = 2000

PathPose = tuple[int, float, float, float]  # (stamp_ns, x, y, theta)


@dataclass(frozen=True)
class Segment:
    """One trajectory on the timeline: `profile` from `offset` s on, played from start_ns."""

    start_ns: int
    end_ns: int
    profile: Profile
    offset: float = 0.0
    label: str = ''
    # received: a trajectory received at run time (or its blend), not the scenario's
    # profile; lead_in: the blend onto the segment after it (the same trajectory).
    received: bool = False
    lead_in: bool = False

    def __post_init__(self) -> None:
        if self.end_ns < self.start_ns:
            raise ValueError(f'a segment ends ({self.end_ns}) before it starts ({self.start_ns})')

    def sample(self, stamp_ns: int) -> ReferenceSample:
        """Return the reference at an absolute stamp inside the segment."""
        return self.profile.sample((stamp_ns - self.start_ns) * 1e-9 + self.offset)

    def poses(self, stamps_ns: Sequence[int]) -> list[PathPose]:
        """Return (stamp, x, y, theta) at stamps inside the segment (vectorised for files)."""
        if isinstance(self.profile, TrajectoryFile) and stamps_ns:
            t = (np.asarray(stamps_ns, dtype=np.int64) - self.start_ns) * 1e-9 + self.offset
            t = np.clip(t, 0.0, self.profile.t_end)
            x, y, theta = self.profile.poses(t)
            return [(s, float(a), float(b), float(c))
                    for s, a, b, c in zip(stamps_ns, x, y, theta)]
        if isinstance(self.profile, Blend):  # poses only: no twist rates
            return [(stamp, *self.profile.pose((stamp - self.start_ns) * 1e-9 + self.offset))
                    for stamp in stamps_ns]
        out = []
        for stamp in stamps_ns:
            ref = self.sample(stamp)
            out.append((stamp, ref.x, ref.y, ref.theta))
        return out

    def covers(self, stamp_ns: int) -> bool:
        """Whether the stamp lies in [start_ns, end_ns]."""
        return self.start_ns <= stamp_ns <= self.end_ns

    def truncated(self, end_ns: int) -> Segment:
        """Return the segment ending at min(end_ns, its own end)."""
        return replace(self, end_ns=min(self.end_ns, end_ns))


class Timeline:
    """Segments in time order; the latest segment that has started is the one that plays."""

    def __init__(self) -> None:
        self.segments: list[Segment] = []
        self.version = 0  # bumped on every change, so the path is republished

    def __len__(self) -> int:
        return len(self.segments)

    @property
    def end_ns(self) -> int | None:
        """Return where the timeline ends (None when it is empty)."""
        return self.segments[-1].end_ns if self.segments else None

    def segment_at(self, stamp_ns: int) -> Segment | None:
        """Return the segment that plays at stamp_ns, or None (before, between, after)."""
        for segment in reversed(self.segments):
            if segment.start_ns <= stamp_ns:
                return segment if stamp_ns <= segment.end_ns else None
        return None

    def sample(self, stamp_ns: int) -> ReferenceSample | None:
        """Return the reference at stamp_ns, or None where no segment plays."""
        segment = self.segment_at(stamp_ns)
        return None if segment is None else segment.sample(stamp_ns)

    def replace(self, segment: Segment, *following: Segment) -> None:
        """Let segment, and the contiguous segments after it, replace what is planned.

        Everything planned from segment's start on is replaced.
        """
        self.segments = [s.truncated(segment.start_ns) for s in self.segments
                         if s.start_ns < segment.start_ns]
        self.segments.append(segment)
        self.segments.extend(following)
        self.version += 1

    def stop_at(self, stamp_ns: int) -> None:
        """End the timeline at stamp_ns (an empty trajectory)."""
        self.segments = [s.truncated(stamp_ns) for s in self.segments if s.start_ns <= stamp_ns]
        self.version += 1

    def prune(self, before_ns: int) -> None:
        """Forget segments that ended before before_ns (the path no longer shows them)."""
        keep = [s for s in self.segments if s.end_ns >= before_ns]
        if len(keep) != len(self.segments):
            self.segments = keep

    def stretch(self, stamp_ns: int) -> list[Segment]:
        """Return the contiguous segments from the one playing at (or next after) stamp_ns."""
        first = next((i for i, s in enumerate(self.segments) if s.end_ns >= stamp_ns), None)
        if first is None:
            return []
        out = [self.segments[first]]
        for segment in self.segments[first + 1:]:
            if segment.start_ns > out[-1].end_ns:
                break  # a pause: the path shows it once the next stretch begins
            out.append(segment)
        return out

    def path(self, stamp_ns: int, *, step: float = PATH_STEP,
             max_poses: int = PATH_MAX_POSES) -> tuple[int, list[PathPose]]:
        """Return (the path's stamp, its poses) for the stretch current at stamp_ns.

        Without a stretch (the timeline has ended, or an empty trajectory stopped it) the
        poses are empty and the stamp is where the timeline ended (stamp_ns if it is empty).
        """
        segments = self.stretch(stamp_ns)
        if not segments:
            end = self.end_ns
            return (stamp_ns if end is None else min(end, stamp_ns)), []
        span = (segments[-1].end_ns - segments[0].start_ns) * 1e-9
        step = max(step, span / max(1, max_poses - 2 * len(segments)))
        step_ns = max(1, round(step * 1e9))
        poses: list[PathPose] = []
        for k, segment in enumerate(segments):
            end = segment.end_ns if k + 1 == len(segments) else \
                min(segment.end_ns, segments[k + 1].start_ns - 1)
            stamps = [s for s in list(range(segment.start_ns, end, step_ns)) + [end]
                      if not poses or s > poses[-1][0]]
            poses.extend(segment.poses(stamps))
        newest = segments[-1].start_ns
        if len(segments) > 1 and segments[-2].lead_in and segments[-2].end_ns == newest:
            newest = segments[-2].start_ns  # its blend is the newest trajectory's too
        return newest, poses


def duration_ns(seconds: float) -> int:
    """Return a non-negative duration in integer nanoseconds."""
    if not (math.isfinite(seconds) and seconds >= 0.0):
        raise ValueError(f'a duration must be finite and >= 0, got {seconds!r}')
    return round(seconds * 1e9)


# ---------------------------------------------------------------------------------------
# Received trajectories.


class TrajectoryError(CoreError, ValueError):
    """A received trajectory is refused; the message is the one-line reason."""


@dataclass(frozen=True)
class TrajectoryInput:
    """A received trajectory as its message gives it (no ROS types).

    stamp_ns: the header stamp (the start; 0 means now). frame_ids: the header's frame and
    any non-empty frame of its poses. Exactly one timing: time_from_start (s, per point, a
    MultiDOFJointTrajectory), or pose_stamps_ns (absolute, a Path; all zero, or all equal
    as Nav2's planners stamp them: untimed, to be timed by PathTiming). v, omega: the
    points' twist when given (checked against the spline; a rest at an end is imposed on
    it); dv, domega: their accelerations when given (used only at a rest end).
    use_heading: whether theta is checked against the path's direction (not for a Path,
    whose orientations planners often leave unset or set to the goal's).
    """

    frame_ids: tuple[str, ...]
    stamp_ns: int
    x: tuple[float, ...]
    y: tuple[float, ...]
    theta: tuple[float, ...]
    time_from_start: tuple[float, ...] | None = None
    pose_stamps_ns: tuple[int, ...] | None = None
    v: tuple[float, ...] | None = None
    omega: tuple[float, ...] | None = None
    use_heading: bool = True
    kind: str = 'trajectory'
    dv: tuple[float, ...] | None = None
    domega: tuple[float, ...] | None = None

    @property
    def empty(self) -> bool:
        """Whether the trajectory has no points (it stops the robot)."""
        return not self.x

    @property
    def untimed(self) -> bool:
        """Whether it is a Path whose pose stamps give no timing (all zero or all equal)."""
        stamps = self.pose_stamps_ns
        return self.time_from_start is None and (not stamps or len(set(stamps)) == 1)


@dataclass(frozen=True)
class PathTiming:
    """The time parameterisation of an untimed Path: speeds v_min..v_max, accel_max.

    v_min is also the speed floor of every received trajectory (core.trajectory.retime).
    """

    v_max: float = 0.5
    accel_max: float = 0.5
    v_min: float = 0.05

    def __post_init__(self) -> None:
        for name in ('v_max', 'accel_max', 'v_min'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f'trajectory.{name} must be finite and > 0, got {value!r}')
        if self.v_min > self.v_max:
            raise ConfigError(f'trajectory.v_min ({self.v_min}) is above trajectory.v_max '
                              f'({self.v_max})')


@dataclass(frozen=True)
class Acceptance:
    """How received trajectories are accepted and spliced (parameters trajectory.*, limits.*).

    limits: the reference's v_r, omega_r and their rates must fit limits.* (inf: none), or,
    with retime, the trajectory is played slower until it does (core.trajectory.retime.time_scale).
    blend_time (s): the splice onto a trajectory that replaces the playing one
    (core.trajectory.splice; 0: a jump). max_start_error (m): a trajectory whose start is farther
    than this from the robot's odometry is refused (inf: not checked).
    """

    limits: CommandLimits = CommandLimits()
    retime: bool = False
    blend_time: float = 1.0
    max_start_error: float = math.inf

    def __post_init__(self) -> None:
        if not (math.isfinite(self.blend_time) and self.blend_time >= 0.0):
            raise ConfigError(f'trajectory.blend_time must be finite and >= 0 (s), got '
                              f'{self.blend_time!r}')
        if math.isnan(self.max_start_error) or self.max_start_error <= 0.0:
            raise ConfigError(f'trajectory.max_start_error must be > 0 (m; inf: not checked), '
                              f'got {self.max_start_error!r}')


def trapezoid_times(s: np.ndarray, length: float, timing: PathTiming) -> np.ndarray:
    """Return the time at each arc length s of a trapezoidal speed profile over `length`.

    v(s) = min(v_max, sqrt(v0^2 + 2 a s), sqrt(v0^2 + 2 a (L - s))), v0 = v_min; the time is
    the closed-form integral of ds / v: (v(s) - v0) / a while accelerating, then s / v_max
    at cruise, and symmetrically while braking.
    """
    v0, vm, a = timing.v_min, timing.v_max, timing.accel_max
    ramp = (vm * vm - v0 * v0) / (2.0 * a)  # length of each ramp to v_max
    if 2.0 * ramp > length:  # no cruise: the peak is at the middle
        ramp = length / 2.0
        vm = math.sqrt(v0 * v0 + a * length)
    t_ramp = (vm - v0) / a
    cruise = length - 2.0 * ramp
    t_total = 2.0 * t_ramp + cruise / vm

    def up(u: np.ndarray) -> np.ndarray:
        out: np.ndarray = (np.sqrt(v0 * v0 + 2.0 * a * np.clip(u, 0.0, ramp)) - v0) / a
        return out

    s = np.asarray(s, dtype=float)
    t = np.where(s <= ramp, up(s), t_ramp + (s - ramp) / vm)
    out: np.ndarray = np.where(s >= length - ramp, t_total - up(length - s), t)
    return out


class Decision(NamedTuple):
    """What receive() made of a trajectory: accepted or not, a message, a warning.

    goal_id: the trajectory's id (the received count); events: the goals it decided
    (core.trajectory.goals: its own acceptance or refusal, and the goals it replaced or stopped).
    """

    accepted: bool
    message: str
    warning: str = ''
    goal_id: int = 0
    events: tuple[GoalEvent, ...] = ()


MIN_POINTS = 6  # a quintic spline needs 6
CONTINUES = 'continues from path point'  # the note of a replanned path (plan_segment)
# A replanned untimed path continues from its point nearest the playing reference only if
# that point is at most this far from it (m); else it starts at its first point.
REPLAN_DISTANCE = 0.5
# A trajectory that starts this close to the playing reference (m, rad, m/s) is not blended.
SPLICE_TOLERANCE = 1e-3
# A path whose direction turns by more than this between two chords turns back (a cusp).
CUSP_ANGLE = 2.0 * math.pi / 3.0
# A heading this far from the direction of motion is driving backwards.
REVERSE_ANGLE = 0.75 * math.pi


def _densify(t: np.ndarray, x: np.ndarray, y: np.ndarray, vx: np.ndarray, vy: np.ndarray
             ) -> tuple[np.ndarray, ...]:
    """Insert points on cubic Hermite segments until there are MIN_POINTS (mid-times)."""
    t, x, y, vx, vy = (np.array(a, dtype=float) for a in (t, x, y, vx, vy))
    while len(t) < MIN_POINTS:
        i = int(np.argmax(np.diff(t)))
        h = t[i + 1] - t[i]
        s = 0.5
        h00, h10, h01, h11 = (2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s,
                              -2 * s**3 + 3 * s**2, s**3 - s**2)
        d00, d10, d01, d11 = (6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1,
                              -6 * s**2 + 6 * s, 3 * s**2 - 2 * s)
        xm = h00 * x[i] + h10 * h * vx[i] + h01 * x[i + 1] + h11 * h * vx[i + 1]
        ym = h00 * y[i] + h10 * h * vy[i] + h01 * y[i + 1] + h11 * h * vy[i + 1]
        vxm = (d00 * x[i] + d01 * x[i + 1]) / h + d10 * vx[i] + d11 * vx[i + 1]
        vym = (d00 * y[i] + d01 * y[i + 1]) / h + d10 * vy[i] + d11 * vy[i + 1]
        t = np.insert(t, i + 1, t[i] + s * h)
        x, y = np.insert(x, i + 1, xm), np.insert(y, i + 1, ym)
        vx, vy = np.insert(vx, i + 1, vxm), np.insert(vy, i + 1, vym)
    return t, x, y, vx, vy


PATH_SAMPLE = 0.05  # s between the samples of a timed Path
PATH_SAMPLES_MAX = 20_000


def _timed_path(x: np.ndarray, y: np.ndarray, timing: PathTiming, v_start: float | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (t, x, y) samples of an untimed path (distinct consecutive poses), timed.

    The poses are joined by a spline in their chord length s (quintic from 6 poses on, of
    lower degree below), so corners are rounded; it is sampled every PATH_SAMPLE seconds of
    the speed profile's t(s) (core.trajectory.retime.speed_profile_times: from v_start, by default
    v_min, up to v_max at accel_max and down to v_min at its end), finely enough for the
    ramps.
    """
    chords = np.hypot(np.diff(x), np.diff(y))
    s = np.concatenate([[0.0], np.cumsum(chords)])
    length = float(s[-1])
    k = 5 if len(s) >= 6 else 3 if len(s) >= 4 else 1  # odd: scipy < 1.13 has no even k
    px, py = make_interp_spline(s, x, k=k), make_interp_spline(s, y, k=k)
    v0 = timing.v_min if v_start is None else v_start
    coarse = np.linspace(0.0, length, 2001)
    total = float(speed_profile_times(coarse, length, v0, timing.v_min, timing.v_max,
                                      timing.accel_max)[-1])
    count = int(min(PATH_SAMPLES_MAX, max(MIN_POINTS, math.ceil(total / PATH_SAMPLE) + 1)))
    # Invert t(s) on a fine grid of s (t is strictly increasing in s).
    fine = np.linspace(0.0, length, 20 * count)
    times = speed_profile_times(fine, length, v0, timing.v_min, timing.v_max, timing.accel_max)
    t = np.linspace(0.0, float(times[-1]), count)
    at = np.interp(t, times, fine)
    return t, np.asarray(px(at), dtype=float), np.asarray(py(at), dtype=float)


def _tangents(t: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray,
              v: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Return the velocity at each point: the given twist, else from the chords."""
    if v is not None:
        return v * np.cos(theta), v * np.sin(theta)
    return np.gradient(x, t), np.gradient(y, t)


class _Points(NamedTuple):
    """A received trajectory's points after the checks: planner time t (s from its base)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray | None
    omega: np.ndarray | None
    dv: np.ndarray | None
    domega: np.ndarray | None
    number: np.ndarray  # each point's number in the message

    def take(self, keep: np.ndarray) -> _Points:
        return _Points(*[None if a is None else a[keep] for a in self])  # type: ignore[arg-type]

    def scaled(self, k: float) -> _Points:
        """Return the points played k times slower (uniform time scaling)."""
        if k == 1.0:
            return self
        def div(a: np.ndarray | None, p: int) -> np.ndarray | None:
            return None if a is None else a / k ** p
        return self._replace(t=self.t * k, v=div(self.v, 1), omega=div(self.omega, 1),
                             dv=div(self.dv, 2), domega=div(self.domega, 2))


def _drop_repeats(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Return the mask of the poses kept: each pose that repeats the one before is dropped."""
    keep = np.ones(len(x), dtype=bool)
    keep[1:] = (np.diff(x) != 0.0) | (np.diff(y) != 0.0)
    return keep


def _drop_holds(points: _Points) -> tuple[_Points, int]:
    """Drop the points of a hold at either end (the same position as the next/previous).

    A trajectory that waits at its first position starts with the last of those points; one
    that waits at its last position ends with the first. A repeated position between
    moving points (a stop in the middle) is refused: the spline cannot stop there.
    """
    same = (np.diff(points.x) == 0.0) & (np.diff(points.y) == 0.0)
    n = len(points.x)
    first = 0
    while first < n - 1 and same[first]:
        first += 1
    last = n - 1
    while last > first and same[last - 1]:
        last -= 1
    if last == first:
        raise TrajectoryError('every point is at the same position: a trajectory must move')
    inner = np.flatnonzero(same[first:last]) + first
    if inner.size:
        i = int(inner[0])
        raise TrajectoryError(
            f'points {points.number[i]} and {points.number[i + 1]} are at the same position '
            '(a stop in the middle); split the trajectory at the stop')
    return points.take(np.arange(first, last + 1)), n - (last - first + 1)


def _check_cusps(x: np.ndarray, y: np.ndarray, number: np.ndarray) -> None:
    """Refuse a path that turns back (a cusp: a reversing manoeuvre)."""
    dx, dy = np.diff(x), np.diff(y)
    if len(dx) < 2:
        return
    turn = np.abs(np.arctan2(dx[:-1] * dy[1:] - dy[:-1] * dx[1:],
                             dx[:-1] * dx[1:] + dy[:-1] * dy[1:]))
    bad = np.flatnonzero(turn > CUSP_ANGLE)
    if bad.size:
        i = int(bad[0]) + 1
        raise TrajectoryError(
            f'reverse motion at point {number[i]} is not supported (the path turns back by '
            f'{math.degrees(float(turn[i - 1])):.0f} degrees there)')


def _rest_derivatives(p: _Points, v_min: float
                      ) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    """Return the spline's end derivatives where the given twist says an end is at rest.

    (x', y', x'', y'') at each end from the given v, omega (and v', omega' when given; else
    v' from the given speeds by finite differences), so that a planner's rest is kept by
    the spline instead of its not-a-knot ends. None without a twist or without a rest.
    """
    if p.v is None or p.omega is None or len(p.t) < MIN_POINTS:
        return None
    if min(abs(float(p.v[0])), abs(float(p.v[-1]))) >= v_min:
        return None
    speed, turn = p.v, p.omega
    dv = p.dv if p.dv is not None else np.gradient(speed, p.t)

    def at(i: int) -> tuple[float, ...]:
        c, s = math.cos(p.theta[i]), math.sin(p.theta[i])
        v, w, a = float(speed[i]), float(turn[i]), float(dv[i])
        return v * c, v * s, a * c - v * w * s, a * s + v * w * c
    return at(0), at(-1)


def _fit(p: _Points, label: str, use_heading: bool, v_min: float) -> TrajectoryFile:
    """Return the planned trajectory through the points (rest allowed), after its checks."""
    t, x, y, theta, v = p.t, p.x, p.y, p.theta, p.v
    omega = p.omega
    ends = _rest_derivatives(p, v_min)
    if len(t) < MIN_POINTS:
        vx, vy = _tangents(t, x, y, theta, v)
        t, x, y, vx, vy = _densify(t, x, y, vx, vy)
        theta = np.arctan2(vy, vx)
        v = np.hypot(vx, vy) if v is not None else None
        omega = None
    try:
        planned = TrajectoryFile(
            t.tolist(), x.tolist(), y.tolist(), theta.tolist(),
            v=None if v is None else v.tolist(), omega=None if omega is None else omega.tolist(),
            source=label, heading_tolerance=math.pi + 0.1, allow_rest=True,
            end_derivatives=ends)
    except ProfileError as exc:
        raise TrajectoryError(_unlabelled(exc, label)) from None
    tt = p.t - p.t[0]
    vx, vy = planned._px(tt, 1), planned._py(tt, 1)
    moving = np.hypot(vx, vy) > REST_SPEED
    if use_heading and moving.any():
        gap = np.abs((p.theta - np.arctan2(vy, vx) + np.pi) % (2 * np.pi) - np.pi)
        gap = np.where(moving, gap, 0.0)
        i = int(np.argmax(gap > 0.2))  # the first point off its direction of motion
        if gap[i] > REVERSE_ANGLE:
            raise TrajectoryError(
                f'reverse motion at point {p.number[i]} is not supported (its heading is '
                f'{gap[i]:.2f} rad from its direction of motion)')
        if gap[i] > 0.2:
            raise TrajectoryError(
                f'theta at point {p.number[i]} (t = {p.t[i]:g} s) differs from the path '
                f'direction by {gap[i]:.3f} rad; a unicycle moves along its heading')
    # A cusp with the speed through zero at a point: the direction of motion flips.
    dense = np.linspace(0.0, planned.t_end, max(1000, 20 * len(t)))
    dx, dy = planned._px(dense, 1), planned._py(dense, 1)
    speed = np.hypot(dx, dy)
    flips = np.flatnonzero((dx[:-1] * dx[1:] + dy[:-1] * dy[1:] < 0.0)
                           & (speed[:-1] > 0.0) & (speed[1:] > 0.0))
    if flips.size:
        at = float(dense[flips[0]]) + float(p.t[0])
        i = int(np.argmin(np.abs(p.t - at)))
        raise TrajectoryError(f'reverse motion at point {p.number[i]} is not supported (the '
                              f'trajectory turns back at t = {at:.3f} s)')
    return planned


def _played(p: _Points, label: str, use_heading: bool, timing: PathTiming
            ) -> TrajectoryFile:
    """Return the trajectory as played: the planned one with its slow stretches at v_min."""
    planned = _fit(p, label, use_heading, timing.v_min)
    dense = np.linspace(0.0, planned.t_end, max(1000, 20 * len(p.t)))
    if float(np.hypot(planned._px(dense, 1), planned._py(dense, 1)).min()) \
            >= timing.v_min * 0.98:  # at v_min to 2 % (a spline end): nothing to floor
        return planned
    t, x, y, t0 = floor_speed(planned._px, planned._py, planned.t_end, timing.v_min)
    theta = np.arctan2(np.gradient(y), np.gradient(x))
    try:
        return TrajectoryFile((t + planned.t0).tolist(), x.tolist(), y.tolist(), theta.tolist(),
                              source=label, heading_tolerance=math.pi + 0.1)
    except ProfileError as exc:
        raise TrajectoryError(f'{_unlabelled(exc, label)} (after playing its slow stretches '
                              'at trajectory.v_min)') from None


def _unlabelled(exc: Exception, label: str) -> str:
    """Return the profile's message without its source label (the answer names it once)."""
    text = str(exc)
    return text[len(label) + 2:] if text.startswith(f'{label}: ') else text


def _peaks(profile: TrajectoryFile) -> Peaks:
    grid = np.linspace(0.0, profile.t_end, max(2001, min(200_001, int(profile.t_end * 200))))
    return peaks(grid, *profile.twist_and_rates(grid))


def plan_segment(inp: TrajectoryInput, *, now_ns: int, frame_id: str, timing: PathTiming,
                 label: str = 'trajectory', acceptance: Acceptance | None = None,
                 continue_from: ReferenceSample | None = None,
                 notes: list[str] | None = None) -> Segment:
    """Validate a non-empty trajectory and return its Segment on the timeline (trimmed).

    Rest at the ends is allowed: slow stretches are played at timing.v_min
    (core.trajectory.retime). An untimed Path continues from continue_from (the reference playing
    now, if any): from its point nearest that reference, at that reference's speed. `acceptance`
    gives the limits the reference must fit (or is time-scaled to, with retime). Notes on what was
    changed (dropped repeats, retiming) are appended to `notes`.
    Raises TrajectoryError with the reason it is refused.
    """
    rules = acceptance or Acceptance()
    notes = [] if notes is None else notes
    for frame in inp.frame_ids:
        if frame != frame_id:
            raise TrajectoryError(f'frame_id {frame!r} is not the odometry frame {frame_id!r} '
                                  '(no tf2 here: transform it before sending)')
    n = len(inp.x)
    columns = {'x': inp.x, 'y': inp.y, 'theta': inp.theta, 'v': inp.v, 'omega': inp.omega,
               'dv': inp.dv, 'domega': inp.domega, 'time_from_start': inp.time_from_start}
    for name, values in columns.items():
        if values is None:
            continue
        if len(values) != n:
            raise TrajectoryError(f'{name} has {len(values)} values for {n} points')
        bad = [i for i, value in enumerate(values) if not math.isfinite(value)]
        if bad:
            raise TrajectoryError(f'{name} is not finite at point {bad[0]}')
    if n < 2:
        raise TrajectoryError(f'a trajectory needs at least 2 points, got {n}')

    def arr(a: Sequence[float] | None) -> np.ndarray | None:
        return None if a is None else np.asarray(a, dtype=float)
    points = _Points(np.zeros(n), np.asarray(inp.x, dtype=float),
                     np.asarray(inp.y, dtype=float), np.asarray(inp.theta, dtype=float),
                     arr(inp.v), arr(inp.omega), arr(inp.dv), arr(inp.domega), np.arange(n))
    if points.v is not None and np.any(points.v < 0.0):
        i = int(np.argmax(points.v < 0.0))
        raise TrajectoryError(f'reverse motion at point {i} is not supported (v = '
                              f'{points.v[i]:g} m/s)')
    base_ns = inp.stamp_ns if inp.stamp_ns != 0 else now_ns
    use_heading = inp.use_heading
    if inp.time_from_start is not None:
        t = np.asarray(inp.time_from_start, dtype=float)
        _check_increasing(t, 'time_from_start', [f'{value:g} s' for value in t])
        if t[0] < 0.0:
            raise TrajectoryError(f'time_from_start is negative at point 0 ({t[0]:g} s)')
        points = points._replace(t=t)
    elif inp.untimed:
        keep = _drop_repeats(points.x, points.y)
        points = points.take(keep)
        if not keep.all():
            notes.append(f'{int((~keep).sum())} repeated poses dropped')
        if len(points.x) < 2:
            raise TrajectoryError('the path has fewer than 2 distinct poses')
        _check_cusps(points.x, points.y, points.number)
        x, y, v_start = points.x, points.y, None
        near = None if continue_from is None else \
            project_on_polyline(x, y, continue_from.x, continue_from.y)
        if continue_from is not None and near is not None and \
                math.hypot(near[2] - continue_from.x, near[3] - continue_from.y) \
                <= REPLAN_DISTANCE:
            i, u, cx, cy = near
            x, y = np.concatenate([[cx], x[i + 1:]]), np.concatenate([[cy], y[i + 1:]])
            if len(x) > 1 and x[0] == x[1] and y[0] == y[1]:
                x, y = x[1:], y[1:]
            if len(x) < 2:
                raise TrajectoryError('the path ends where the current reference is: nothing '
                                      'is left to follow')
            v_start = min(timing.v_max, max(timing.v_min, continue_from.v))
            notes.append(f'{CONTINUES} {i} (+{u:.2f}) at {v_start:.2f} m/s')
        base_ns = now_ns
        t, x, y = _timed_path(x, y, timing, v_start)
        points = _Points(t, x, y, np.zeros_like(t), None, None, None, None,
                         np.zeros(len(t), dtype=int))
        use_heading = False
    else:
        stamps = inp.pose_stamps_ns or (0,) * n
        zero = [stamp == 0 for stamp in stamps]
        if any(zero):
            raise TrajectoryError(f'pose stamps: {sum(zero)} of {n} are zero; stamp every pose, '
                                  'or none (to time the path by trajectory.v_max and '
                                  'trajectory.accel_max)')
        t_ns = np.asarray(stamps, dtype=np.int64)
        _check_increasing(t_ns, 'pose stamps', [f'{stamp * 1e-9:.3f} s' for stamp in stamps])
        base_ns = int(t_ns[0])
        points = points._replace(t=(t_ns - t_ns[0]) * 1e-9)
    if inp.time_from_start is not None or not inp.untimed:
        points, held = _drop_holds(points)
        if held:
            notes.append(f'{held} points of a hold at its ends dropped')
    profile = _played(points, label, use_heading, timing)
    limits = rules.limits
    if limits.active:
        found = _peaks(profile)
        over = limit_violations(found, limits, profile.t0)
        # An untimed path is timed here: fitting it to the limits is part of its timing.
        retime = rules.retime or inp.untimed
        if over and retime:
            scale = time_scale(found, limits) * 1.001
            for _ in range(4):  # the speed floor can move the peaks: scale until it fits
                profile = _played(points.scaled(scale), label, use_heading, timing)
                found = _peaks(profile)
                over = limit_violations(found, limits, profile.t0)
                if not over:
                    break
                scale *= time_scale(found, limits) * 1.001
            if not over:
                notes.append(f'retimed {scale:.3g} times slower to fit limits.*')
            else:
                over = [f'even {scale:.2f} times slower it ' + over[0]] + over[1:]
        if over:
            hint = '' if retime else ' (trajectory.retime: true plays it slower to fit)'
            raise TrajectoryError('; '.join(over) + hint)
    start_ns = base_ns + round(profile.t0 * 1e9)
    end_ns = start_ns + round(profile.t_end * 1e9)
    if profile.t0 > float(points.t[0]) + 1e-9:
        notes.append(f'starts {profile.t0 - float(points.t[0]):.2f} s after its first point, '
                     f'at trajectory.v_min')
    if end_ns < now_ns:
        raise TrajectoryError(f'the trajectory ends in the past ({(now_ns - end_ns) * 1e-9:.3f} s '
                              'ago)')
    if start_ns < now_ns:  # trimmed: it plays from now, from where it would be now
        return Segment(now_ns, end_ns, profile, (now_ns - start_ns) * 1e-9, label, True)
    return Segment(start_ns, end_ns, profile, 0.0, label, True)


def _check_increasing(values: np.ndarray, name: str, shown: Sequence[str]) -> None:
    steps = np.diff(values)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        kind = 'repeated' if steps[i] == 0 else 'decreasing'
        raise TrajectoryError(f'non-monotonic {name}: {kind} at points {i} and {i + 1} '
                              f'({shown[i]}, {shown[i + 1]})')


def segment_envelope(segment: Segment) -> Envelope | None:
    """Return the envelope of a segment's trajectory from its start (None: none defined).

    Costly for long trajectories (tens of ms for 2000 points): the worker computes it.
    """
    try:
        return segment.profile.envelope(
            max((segment.end_ns - segment.start_ns) * 1e-9, 1e-3) + segment.offset)
    except CoreError:
        return None


def start_jump(robot: tuple[float, float, float] | None, segment: Segment, gains: Gains,
               q1_factor: float = 1.0, envelope: Envelope | None = None) -> tuple[str, str]:
    """Return (warning, note) on the robot's start against the bounds' admissible region.

    The error is the tracking error (17) of the robot's pose against the new trajectory at
    its (trimmed) start, checked against (54), (55) and the e_theta(t0) bound for the gains
    and the new trajectory's own envelope. The warning names each condition the start
    violates; where a condition is empty for these gains and envelope (its bound <= 0:
    no start is admissible) it is a note instead, as the bound monitor says it. ('', '')
    when admissible or without a robot pose.
    """
    if robot is None:
        return '', ''
    first = segment.sample(segment.start_ns)
    envelope = envelope or segment_envelope(segment)
    if envelope is None:
        return '', ''
    e_x, e_y, e_theta = tracking_error(*robot, first.x, first.y, first.theta)
    law = cascade_law(e_x, e_y, e_theta, first.v, first.omega, first.dv, first.domega,
                      gains.k_e, gains.k_mu)
    bounds = compute_bounds(gains, envelope, q1_factor=q1_factor)
    check = check_start(bounds, e_x, e_y, e_theta, law.mu)
    if check.ok:
        return '', ''
    failed = []
    empty = []
    if not check.e0_ok:
        failed.append(f'||e|| = {check.e0_norm:.3f} >= {bounds.e0_bound:.3f} (54)')
    if not check.mu0_ok:
        failed.append(f'|mu| = {abs(check.mu0):.3f} >= {bounds.mu0_bound:.3f} (55)')
    if not check.e_theta0_ok:
        if bounds.e_theta0_bound <= 0.0:
            empty.append('e_theta(t0)')
        else:
            failed.append(f'|e_theta| = {abs(e_theta):.3f} >= {bounds.e_theta0_bound:.3f}')
    note = ''
    if empty:
        note = (f"the bounds admit no start for these gains and this trajectory's envelope "
                f'(its {", ".join(empty)} condition is empty: v_r,min = '
                f'{envelope.v_r_min:.3g} m/s)')
    warning = ''
    if failed:
        warning = ('the robot starts outside the admissible region of the trajectory: '
                   + ', '.join(failed) + '; no exponential guarantee from its start')
    return warning, note


class Planned(NamedTuple):
    """What TrajectoryManager.plan made: the segment, notes, the envelope (or None)."""

    segment: Segment
    notes: list[str]
    envelope: Envelope | None


class TrajectoryManager:
    """The generator's timeline and the rules for trajectories received at run time."""

    def __init__(self, frame_id: str, *, timing: PathTiming | None = None,
                 gains: Gains | None = None, q1_factor: float = 1.0,
                 acceptance: Acceptance | None = None,
                 tolerance: GoalTolerance | None = None) -> None:
        self.frame_id = frame_id
        self.timing = timing or PathTiming()
        self.acceptance = acceptance or Acceptance()
        self.gains = gains
        self.q1_factor = q1_factor
        self.timeline = Timeline()
        self.goals = GoalTracker(tolerance)
        self.received = 0
        self.accepted = 0
        self.refused = 0
        self.last = ''

    def refuse(self, reason: str, now_ns: int = 0, kind: str = 'trajectory',
               goal_id: int | None = None) -> Decision:
        """Count a trajectory refused before it could be read (a malformed message).

        goal_id: its id if begin() already counted it.
        """
        if goal_id is None:
            goal_id = self.begin()
        self.refused += 1
        label = f'{kind} {goal_id}'
        self.last = f'refused {label}: {reason}'
        event = self.goals.refused(goal_id, label, reason, now_ns)
        return Decision(False, self.last, goal_id=goal_id, events=(event,))

    def cancel(self, goal_id: int, kind: str, why: str, now_ns: int) -> Decision:
        """Drop trajectory goal_id unplayed: an empty one came after it, before its plan.

        Its goal is `stopped`; it counts as refused (not played).
        """
        self.refused += 1
        label = f'{kind} {goal_id}'
        self.last = f'refused {label}: stopped {why}'
        return Decision(False, self.last, goal_id=goal_id,
                        events=(self.goals.cancelled(goal_id, label, why, now_ns),))

    def begin(self) -> int:
        """Count a received trajectory; return its goal id."""
        self.received += 1
        return self.received

    def plan(self, inp: TrajectoryInput, now_ns: int, goal_id: int,
             current: ReferenceSample | None = None) -> Planned:
        """Plan a non-empty trajectory without touching the timeline (a worker may call it).

        current: the reference playing at now_ns, from which an untimed path continues.
        Returns the segment, the notes on it and its envelope; raises TrajectoryError.
        """
        notes: list[str] = []
        segment = plan_segment(inp, now_ns=now_ns, frame_id=self.frame_id, timing=self.timing,
                               label=f'{inp.kind} {goal_id}', acceptance=self.acceptance,
                               continue_from=current if inp.untimed else None, notes=notes)
        return Planned(segment, notes, segment_envelope(segment) if self.gains else None)

    def receive(self, inp: TrajectoryInput, now_ns: int,
                robot: tuple[float, float, float] | None = None) -> Decision:
        """Validate and apply a received trajectory; the timeline is unchanged if refused.

        robot: the robot's latest pose (x, y, theta) in the odometry frame, for
        max_start_error and the start check; without it neither is checked.
        """
        return self.complete(inp, self.begin(), now_ns, robot)

    def complete(self, inp: TrajectoryInput, goal_id: int, now_ns: int,
                 robot: tuple[float, float, float] | None = None,
                 planned: Planned | TrajectoryError | None = None,
                 received_ns: int | None = None) -> Decision:
        """Apply trajectory goal_id (begin()), planned now or by a worker (plan()).

        planned: plan()'s result or its error; None plans it here, with the timeline now.
        received_ns: the now it was planned with; a trajectory stamped zero ("now") or an
        untimed path starts when it is applied, not that much earlier (no trim).
        """
        label = f'{inp.kind} {goal_id}'
        try:
            if inp.empty:
                stop = max(now_ns, inp.stamp_ns)
                self.timeline.stop_at(stop)
                events = self.goals.stopped(stop, now_ns, goal_id)
                events.append(self.goals.stop_goal(goal_id, label, stop, now_ns))
                self.accepted += 1
                message = f'{label}: empty: the reference ends at t = {stop * 1e-9:.3f} s'
                self.last = f'accepted {message}'
                return Decision(True, message, goal_id=goal_id, events=tuple(events))
            if planned is None:
                planned = self.plan(inp, now_ns, goal_id, self.timeline.sample(now_ns))
            if isinstance(planned, TrajectoryError):
                raise planned
            segment, notes, envelope = planned
            delay = 0 if received_ns is None else now_ns - received_ns
            # An untimed path from its first point (its timing is ours) starts when applied.
            # A trajectory stamped zero started on receipt (joint_trajectory_controller's
            # "now"): apply() trims it by the planning delay, as it trims a path that
            # continues from the reference (its start is where that was at receipt); a
            # Path's pose stamps are absolute.
            continued = any(note.startswith(CONTINUES) for note in notes)
            if delay > 0 and inp.untimed and not continued:
                segment = replace(segment, start_ns=segment.start_ns + delay,
                                  end_ns=segment.end_ns + delay)
            return self.apply(inp, segment, now_ns, robot, list(notes), goal_id, envelope)
        except TrajectoryError as exc:
            self.refused += 1
            self.last = f'refused {label}: {exc}'
            event = self.goals.refused(goal_id, label, str(exc), now_ns)
            return Decision(False, self.last, goal_id=goal_id, events=(event,))

    def apply(self, inp: TrajectoryInput, segment: Segment, now_ns: int,
              robot: tuple[float, float, float] | None, notes: list[str], goal_id: int,
              envelope: Envelope | None = None) -> Decision:
        """Check a planned segment against the robot, splice it in and record its goal.

        Raises TrajectoryError (the timeline unchanged).
        """
        label = segment.label
        if segment.start_ns < now_ns:  # planned a moment ago (a worker): trim to now
            if segment.end_ns < now_ns:
                raise TrajectoryError('the trajectory ended while it was being planned')
            segment = replace(segment, start_ns=now_ns,
                              offset=segment.offset + (now_ns - segment.start_ns) * 1e-9)
        first = segment.sample(segment.start_ns)
        limit = self.acceptance.max_start_error
        robot, where = self._robot_at(robot, now_ns, segment.start_ns)
        if robot is not None and math.isfinite(limit):
            distance = math.hypot(first.x - robot[0], first.y - robot[1])
            if distance > limit:
                raise TrajectoryError(
                    f'its start ({first.x:.3f}, {first.y:.3f}) is {distance:.3f} m from the '
                    f'robot{where} ({robot[0]:.3f}, {robot[1]:.3f}); '
                    f'trajectory.max_start_error is {limit:g} m')
        warning, note = start_jump(robot, segment, self.gains, self.q1_factor, envelope) \
            if self.gains is not None else ('', '')
        if note:
            notes.append(note)
        if robot is None and math.isfinite(limit):
            notes.append('no odometry yet: its start was not checked against the robot')
        segments = self._splice(segment, notes)
        self.timeline.replace(*segments)
        end = segment.sample(segment.end_ns)
        events = self.goals.accepted(goal_id, label, segment.start_ns, segment.end_ns,
                                     (end.x, end.y, end.theta), now_ns)
        trimmed = f', trimmed by {segment.offset:.3f} s' if segment.offset else ''
        message = (f'{label}: {len(inp.x)} points, from t = {segment.start_ns * 1e-9:.3f} '
                   f'to {segment.end_ns * 1e-9:.3f} s{trimmed}')
        if notes:
            message += '; ' + '; '.join(notes)
        self.accepted += 1
        self.timeline.prune(now_ns)
        self.last = f'accepted {message}'
        return Decision(True, message, warning, goal_id, tuple(events))

    def _robot_at(self, robot: tuple[float, float, float] | None, now_ns: int, start_ns: int
                  ) -> tuple[tuple[float, float, float] | None, str]:
        """Return where the robot will be at start_ns, and how that was found ('' : now).

        A trajectory that starts later, while the current one plays, starts where the
        current reference takes the robot: its error (17) against the reference now, put on
        the reference then.
        """
        if robot is None or start_ns <= now_ns:
            return robot, ''
        now, then = self.timeline.sample(now_ns), self.timeline.sample(start_ns)
        if now is None or then is None:
            return robot, ''
        error = tracking_error(*robot, now.x, now.y, now.theta)
        return (pose_from_error(*error, then.x, then.y, then.theta),
                ' (where the current reference takes it by then)')

    def _splice(self, segment: Segment, notes: list[str]) -> list[Segment]:
        """Return the segments that replace the timeline from segment's start.

        A blend comes first when another received trajectory plays then (core.trajectory.splice).
        Not from the scenario's profile: the controller may anchor that to the robot
        (anchor_to_robot), and a blend from where the profile is in the odometry frame
        would move the reference away from the robot. A blend that would run backwards,
        or need more than limits.*, is lengthened (2x, 4x blend_time) until it does not;
        else the trajectory is refused.
        """
        start = segment.start_ns
        old = self.timeline.segment_at(start)
        blend_time = min(self.acceptance.blend_time, (segment.end_ns - start) * 1e-9)
        if old is None or not old.received or blend_time <= 0.0:
            return [segment]
        a, b = old.sample(start), segment.sample(start)
        if math.hypot(a.x - b.x, a.y - b.y) <= SPLICE_TOLERANCE and \
                abs(wrap_angle(a.theta - b.theta)) <= SPLICE_TOLERANCE and \
                abs(a.v - b.v) <= SPLICE_TOLERANCE:
            return [segment]  # it starts on the current reference: nothing to bridge
        turn = abs(wrap_angle(b.theta - a.theta))
        if turn > 0.5 * math.pi:
            raise TrajectoryError(
                f"it starts {turn:.2f} rad off the current reference's heading: the blend "
                'from the current reference onto it would turn back; start it along the '
                'current motion, or send an empty trajectory first')
        problem = ''
        for scale in (1.0, 2.0, 4.0):
            length = min(scale * blend_time, (segment.end_ns - start) * 1e-9)
            blend = Blend(a, segment.sample, start, length)
            problem = blend.problem(0.5 * self.timing.v_min, self.acceptance.limits)
            if not problem:
                break
        if problem:
            raise TrajectoryError(f'the blend from the current reference onto it {problem} '
                                  f'(even over {length:.2f} s); start it nearer the current '
                                  'reference, or send an empty trajectory first')
        end = start + round(length * 1e9)
        notes.append(f'blended from the current reference over {length:.2f} s')
        return [Segment(start, end, blend, 0.0, f'{segment.label} (blend)', True, True),
                replace(segment, start_ns=end, offset=segment.offset + length)]
