"""Loop health: what the reader's one pass saw, and what it means for the run's mode."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ...core.sim.pure import step_count
from ..reader import GAP_FACTOR, ControllerReport, RunData, TopicStats
from .gains import GainSource

__all__ = ['LatencyStats', 'LockstepHealth', 'LoopHealth', 'lockstep_health', 'loop_health',
           'run_mode']


@dataclass(frozen=True)
class LockstepHealth:
    """Lockstep steps against the odometry recorded (expected: round(duration / dt) + 1)."""

    expected_samples: int
    distinct_odom_stamps: int
    missed_steps: int
    duplicate_odom: int


@dataclass(frozen=True)
class LatencyStats:
    """Command receipt minus odometry receipt (s), over the samples with a command."""

    count: int
    p50: float
    p99: float
    max: float


@dataclass(frozen=True)
class LoopHealth:
    """The `health` part of an inspection (docs/inspect_json.md gives each field)."""

    topics: dict[str, TopicStats]
    gap_factor: float
    lockstep: LockstepHealth | None
    odom_non_finite: int
    missing_reference: int
    odom_before_reference: int
    odom_after_reference: int
    cmd_vel_unmatched: int
    latency_s: LatencyStats | None
    latency_clock: str
    controller: ControllerReport
    node_warnings: dict[str, str]

    def as_dict(self) -> dict[str, Any]:
        """Return the documented JSON of the health part."""
        return asdict(self)


def run_mode(source: GainSource, run: RunData, odom_topic: str) -> str | None:
    """Return 'lockstep' or 'realtime' as run.json (or the scenario) says, else a guess.

    The guess: lockstep when the bag has one /clock message per odometry message (the
    plant publishes /clock with each step's odometry, and only in lockstep). A simulator's
    /clock (Gazebo's, at its own rate) beside the odometry does not make a run lockstep.
    """
    if source.realtime is not None:
        return 'realtime' if source.realtime else 'lockstep'
    clock, odom = run.topics.get('/clock'), run.topics.get(odom_topic)
    if clock is not None and odom is not None and odom.count > 0 \
            and abs(clock.count - odom.count) <= max(2, 0.02 * odom.count):
        return 'lockstep'
    return None


def lockstep_health(source: GainSource, run: RunData, mode: str | None
                    ) -> LockstepHealth | None:
    """Return the lockstep steps against the odometry recorded (None: realtime, or unknown)."""
    if mode == 'lockstep' and source.dt and source.duration:
        expected = step_count(source.duration, source.dt) + 1
        distinct = run.distinct_odom_stamps
        return LockstepHealth(expected, distinct, max(0, expected - distinct),
                              run.odom_messages - distinct)
    return None


def loop_health(run: RunData, samples: int, mode: str | None,
                lockstep: LockstepHealth | None) -> LoopHealth:
    """Return the `health` part of an inspection of a run of `samples` tracking samples."""
    lat = run.latencies
    return LoopHealth(
        topics=run.topics, gap_factor=GAP_FACTOR, lockstep=lockstep,
        odom_non_finite=run.odom_non_finite, missing_reference=run.missing_reference,
        odom_before_reference=run.before_reference, odom_after_reference=run.after_reference,
        cmd_vel_unmatched=samples - int(lat.size),
        latency_s=None if lat.size == 0 else LatencyStats(
            int(lat.size), float(np.percentile(lat, 50)), float(np.percentile(lat, 99)),
            float(lat.max())),
        latency_clock={'lockstep': 'sim', 'realtime': 'wall'}.get(mode or '', 'unknown'),
        controller=run.controller, node_warnings=run.node_warnings)
