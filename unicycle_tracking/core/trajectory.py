"""Trajectories at run time: validation, time parameterisation, and the generator's timeline.

A Timeline is a sequence of Segments in absolute time (integer nanoseconds, the stamps of
ROS messages). Each segment plays a Profile: at stamp s in [start_ns, end_ns] the reference
is profile.sample((s - start_ns) 1e-9 + offset). The scenario's profile is the first
segment; trajectories received at run time join it with joint_trajectory_controller's
semantics (`Timeline.replace`): a new trajectory replaces whatever was planned from its start
time on, one that starts in the past is trimmed to now, and an empty one ends the timeline
at its stamp (`Timeline.stop_at`; the controller's end behaviour then applies).

A received trajectory (TrajectoryInput: what a trajectory_msgs/MultiDOFJointTrajectory or a
nav_msgs/Path says, converted by ros.trajectory_msgs) becomes a TrajectoryFile profile: x(t)
and y(t) through its points by quintic splines, so pose and twist are continuous between
points (fewer than 6 points are first densified by cubic Hermite segments). A Path whose
pose stamps are all zero is timed by `PathTiming`: a trapezoidal speed profile along its
chord length, from v_min up to v_max at accel_max and back down to v_min at its end (v_r > 0
throughout, as Assumption 1 needs). `TrajectoryManager.receive` validates and refuses with
a one-line reason (TrajectoryError), leaving the timeline as it was: wrong frame, too few
points, non-finite values, non-monotonic times, a trajectory that ends in the past, or one
the spline cannot follow (speed reaching zero, a heading off the path's direction). A start
far from the current reference (outside the admissible region (54)/(55)/e_theta(t0) of the
bounds, for the trajectory's own envelope) is accepted with a warning.

`Timeline.path` is what `reference_path` (nav_msgs/Path) shows: the poses of the stretch of
contiguous segments that is current (or next), sampled every PATH_STEP seconds (coarser for
long trajectories, at most PATH_MAX_POSES poses) and always at each segment's exact end, so
the last pose's stamp is where the reference ends. The path's own stamp is the start of its
newest segment.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from typing import NamedTuple, Sequence

import numpy as np
# Imported here, at start-up, not in the first trajectory's callback: the first import of
# scipy.interpolate takes up to seconds on a loaded machine, and the reference would stall.
from scipy.interpolate import make_interp_spline

from .bounds import check_start, compute_bounds
from .errors import ConfigError, CoreError, ProfileError
from .law import Gains, cascade_law, tracking_error
from .profiles import Profile, ReferenceSample, TrajectoryFile

__all__ = [
    'PATH_MAX_POSES', 'PATH_STEP', 'Decision', 'PathPose', 'PathTiming', 'Segment', 'Timeline',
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
        return Segment(self.start_ns, min(self.end_ns, end_ns), self.profile, self.offset,
                       self.label)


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

    def replace(self, segment: Segment) -> None:
        """Let segment replace everything planned from its start on."""
        self.segments = [s.truncated(segment.start_ns) for s in self.segments
                         if s.start_ns < segment.start_ns]
        self.segments.append(segment)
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
        return segments[-1].start_ns, poses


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
    MultiDOFJointTrajectory), or pose_stamps_ns (absolute, a Path; all zero: to be timed by
    PathTiming). v, omega: the points' twist when given (checked against the spline).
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

    @property
    def empty(self) -> bool:
        """Whether the trajectory has no points (it stops the robot)."""
        return not self.x


@dataclass(frozen=True)
class PathTiming:
    """The time parameterisation of an untimed Path: speeds v_min..v_max, accel_max."""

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
    """What receive() made of a trajectory: accepted or not, a message, a warning."""

    accepted: bool
    message: str
    warning: str = ''


MIN_POINTS = 6  # a quintic spline needs 6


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


def _timed_path(x: np.ndarray, y: np.ndarray, timing: PathTiming
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (t, x, y) samples of an untimed path, timed by the trapezoid (PathTiming).

    The poses are joined by a spline in their chord length s (quintic from 6 poses on, of
    lower degree below), so corners are rounded; it is sampled every PATH_SAMPLE seconds of
    the trapezoid's t(s), finely enough for the ramps.
    """
    chords = np.hypot(np.diff(x), np.diff(y))
    if np.any(chords <= 0.0):
        i = int(np.argmax(chords <= 0.0))
        raise TrajectoryError(f'poses {i} and {i + 1} coincide; an untimed path needs '
                              'distinct poses')
    s = np.concatenate([[0.0], np.cumsum(chords)])
    length = float(s[-1])
    k = min(5, len(s) - 1)
    px, py = make_interp_spline(s, x, k=k), make_interp_spline(s, y, k=k)
    total = float(trapezoid_times(np.array([length]), length, timing)[0])
    count = int(min(PATH_SAMPLES_MAX, max(MIN_POINTS, math.ceil(total / PATH_SAMPLE) + 1)))
    # Invert t(s) on a fine grid of s (t is strictly increasing in s).
    fine = np.linspace(0.0, length, 20 * count)
    t = np.linspace(0.0, total, count)
    at = np.interp(t, trapezoid_times(fine, length, timing), fine)
    return t, np.asarray(px(at), dtype=float), np.asarray(py(at), dtype=float)


def _tangents(t: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray,
              v: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Return the velocity at each point: the given twist, else from the chords."""
    if v is not None:
        return v * np.cos(theta), v * np.sin(theta)
    return np.gradient(x, t), np.gradient(y, t)


def plan_segment(inp: TrajectoryInput, *, now_ns: int, frame_id: str, timing: PathTiming,
                 label: str = 'trajectory') -> Segment:
    """Validate a non-empty trajectory and return its Segment on the timeline (trimmed).

    Raises TrajectoryError with the reason it is refused.
    """
    for frame in inp.frame_ids:
        if frame != frame_id:
            raise TrajectoryError(f'frame_id {frame!r} is not the odometry frame {frame_id!r}')
    n = len(inp.x)
    columns = {'x': inp.x, 'y': inp.y, 'theta': inp.theta, 'v': inp.v, 'omega': inp.omega,
               'time_from_start': inp.time_from_start}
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
    x, y, theta = (np.asarray(a, dtype=float) for a in (inp.x, inp.y, inp.theta))
    v = None if inp.v is None else np.asarray(inp.v, dtype=float)
    omega = None if inp.omega is None else np.asarray(inp.omega, dtype=float)
    base_ns = inp.stamp_ns if inp.stamp_ns != 0 else now_ns
    if inp.time_from_start is not None:
        t = np.asarray(inp.time_from_start, dtype=float)
        _check_increasing(t, 'time_from_start', [f'{value:g} s' for value in t])
        if t[0] < 0.0:
            raise TrajectoryError(f'time_from_start is negative at point 0 ({t[0]:g} s)')
    else:
        stamps = inp.pose_stamps_ns or (0,) * n
        zero = [stamp == 0 for stamp in stamps]
        if all(zero):
            t, x, y = _timed_path(x, y, timing)
            theta = np.zeros_like(t)  # not checked (use_heading is false for a Path)
            v = omega = None
        elif any(zero):
            raise TrajectoryError(f'pose stamps: {sum(zero)} of {n} are zero; stamp every pose, '
                                  'or none (to time the path by trajectory.v_max and '
                                  'trajectory.accel_max)')
        else:
            t_ns = np.asarray(stamps, dtype=np.int64)
            _check_increasing(t_ns, 'pose stamps', [f'{stamp * 1e-9:.3f} s' for stamp in stamps])
            base_ns = int(t_ns[0])
            t = (t_ns - t_ns[0]) * 1e-9
    start_ns = base_ns + round(float(t[0]) * 1e9)
    if len(t) < MIN_POINTS:
        vx, vy = _tangents(t, x, y, theta, v)
        t, x, y, vx, vy = _densify(t, x, y, vx, vy)
        theta = np.arctan2(vy, vx)
        v = np.hypot(vx, vy) if v is not None else None
        omega = None
    try:
        profile = TrajectoryFile(t.tolist(), x.tolist(), y.tolist(), theta.tolist(),
                                 v=None if v is None else v.tolist(),
                                 omega=None if omega is None else omega.tolist(), source=label,
                                 heading_tolerance=0.2 if inp.use_heading else math.pi + 0.1)
    except ProfileError as exc:
        raise TrajectoryError(str(exc)) from None
    end_ns = start_ns + round(profile.t_end * 1e9)
    if end_ns < now_ns:
        raise TrajectoryError(f'the trajectory ends in the past ({(now_ns - end_ns) * 1e-9:.3f} s '
                              'ago)')
    if start_ns < now_ns:  # trimmed: it plays from now, from where it would be now
        return Segment(now_ns, end_ns, profile, (now_ns - start_ns) * 1e-9, label)
    return Segment(start_ns, end_ns, profile, 0.0, label)


def _check_increasing(values: np.ndarray, name: str, shown: Sequence[str]) -> None:
    steps = np.diff(values)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        kind = 'repeated' if steps[i] == 0 else 'decreasing'
        raise TrajectoryError(f'non-monotonic {name}: {kind} at points {i} and {i + 1} '
                              f'({shown[i]}, {shown[i + 1]})')


def start_jump(current: ReferenceSample | None, segment: Segment, gains: Gains,
               q1_factor: float = 1.0) -> str:
    """Return a warning if segment starts outside the admissible region around current.

    current stands for the robot (it tracks the current reference). The error is the
    tracking error (17) of current against the new trajectory at its (trimmed) start, and it
    is checked against (54), (55) and the e_theta(t0) bound for the gains and the new
    trajectory's own envelope. '' when admissible or when there is no current reference.
    """
    if current is None:
        return ''
    first = segment.sample(segment.start_ns)
    try:
        envelope = segment.profile.envelope(
            max((segment.end_ns - segment.start_ns) * 1e-9, 1e-3) + segment.offset)
    except CoreError:
        return ''
    e_x, e_y, e_theta = tracking_error(current.x, current.y, current.theta, first.x, first.y,
                                       first.theta)
    law = cascade_law(e_x, e_y, e_theta, first.v, first.omega, first.dv, first.domega,
                      gains.k_e, gains.k_mu)
    bounds = compute_bounds(gains, envelope, q1_factor=q1_factor)
    check = check_start(bounds, e_x, e_y, e_theta, law.mu)
    if check.ok:
        return ''
    failed = []
    if not check.e0_ok:
        failed.append(f'||e|| = {check.e0_norm:.3f} >= {bounds.e0_bound:.3f} (54)')
    if not check.mu0_ok:
        failed.append(f'|mu| = {abs(check.mu0):.3f} >= {bounds.mu0_bound:.3f} (55)')
    if not check.e_theta0_ok:
        failed.append(f'|e_theta| = {abs(e_theta):.3f} >= {bounds.e_theta0_bound:.3f}')
    return ('the trajectory starts outside the admissible region around the current '
            'reference: ' + ', '.join(failed) + '; no exponential guarantee from its start')


class TrajectoryManager:
    """The generator's timeline and the rules for trajectories received at run time."""

    def __init__(self, frame_id: str, *, timing: PathTiming | None = None,
                 gains: Gains | None = None, q1_factor: float = 1.0) -> None:
        self.frame_id = frame_id
        self.timing = timing or PathTiming()
        self.gains = gains
        self.q1_factor = q1_factor
        self.timeline = Timeline()
        self.received = 0
        self.accepted = 0
        self.refused = 0
        self.last = ''

    def refuse(self, reason: str) -> Decision:
        """Count a trajectory refused before it could be read (a malformed message)."""
        self.received += 1
        self.refused += 1
        self.last = f'refused a trajectory: {reason}'
        return Decision(False, self.last)

    def receive(self, inp: TrajectoryInput, now_ns: int,
                last: ReferenceSample | None = None) -> Decision:
        """Validate and apply a received trajectory; the timeline is unchanged if refused.

        The start-jump warning compares the new trajectory's start with the timeline's
        reference at that time, or with `last` (the last sample published) where nothing
        plays then; with neither it is skipped.
        """
        self.received += 1
        label = f'{inp.kind} {self.received}'
        try:
            if inp.empty:
                stop = max(now_ns, inp.stamp_ns)
                self.timeline.stop_at(stop)
                decision = Decision(True, f'{label}: empty: the reference ends at '
                                          f't = {stop * 1e-9:.3f} s')
            else:
                segment = plan_segment(inp, now_ns=now_ns, frame_id=self.frame_id,
                                       timing=self.timing, label=label)
                current = self.timeline.sample(segment.start_ns) or last
                warning = start_jump(current, segment, self.gains, self.q1_factor) \
                    if self.gains is not None else ''
                self.timeline.replace(segment)
                trimmed = f', trimmed by {segment.offset:.3f} s' if segment.offset else ''
                decision = Decision(
                    True, f'{label}: {len(inp.x)} points, from t = {segment.start_ns * 1e-9:.3f} '
                          f'to {segment.end_ns * 1e-9:.3f} s{trimmed}', warning)
        except TrajectoryError as exc:
            self.refused += 1
            self.last = f'refused {label}: {exc}'
            return Decision(False, self.last)
        self.accepted += 1
        self.timeline.prune(now_ns)
        self.last = f'accepted {decision.message}'
        return decision
