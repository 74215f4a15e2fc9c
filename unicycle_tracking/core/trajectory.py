"""The reference generator's timeline of trajectories, and the path it publishes.

A Timeline is a sequence of Segments in absolute time (integer nanoseconds, the stamps of
ROS messages). Each segment plays a Profile: at stamp s in [start_ns, end_ns] the reference
is profile.sample((s - start_ns) 1e-9 + offset). The scenario's profile is the first
segment; trajectories received at run time join it with joint_trajectory_controller's
semantics (`Timeline.replace`): a new trajectory replaces whatever was planned from its start
time on, and an empty one ends the timeline at its stamp (`Timeline.stop_at`).

`Timeline.path` is what `reference_path` (nav_msgs/Path) shows: the poses of the stretch of
contiguous segments that is current (or next), sampled every PATH_STEP seconds (coarser for
long trajectories, at most PATH_MAX_POSES poses) and always at each segment's exact end, so
the last pose's stamp is where the reference ends. The path's own stamp is the start of its
newest segment.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from .profiles import Profile, ReferenceSample

__all__ = ['PATH_MAX_POSES', 'PATH_STEP', 'PathPose', 'Segment', 'Timeline', 'duration_ns']

PATH_STEP = 0.1
PATH_MAX_POSES = 5000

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
            stamps = list(range(segment.start_ns, end, step_ns)) + [end]
            for stamp in stamps:
                if poses and stamp <= poses[-1][0]:
                    continue
                ref = segment.sample(stamp)
                poses.append((stamp, ref.x, ref.y, ref.theta))
        return segments[-1].start_ns, poses


def duration_ns(seconds: float) -> int:
    """Return a non-negative duration in integer nanoseconds."""
    if not (math.isfinite(seconds) and seconds >= 0.0):
        raise ValueError(f'a duration must be finite and >= 0, got {seconds!r}')
    return round(seconds * 1e9)
