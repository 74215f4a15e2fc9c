"""The lockstep protocol's decisions: the plant's steps, the answers to them, /clock ticks.

In lockstep the plant owns time. At step k it publishes /clock and odometry stamped
t_k = k dt (core.sim.pure.step_time_ns), waits for the command that answers t_k, holds it
over [t_k, t_k+1) and only then advances. A step left unanswered for `retry` seconds is sent
again, identical (a stalled or paused peer); the controller answers a re-sent step again and
the reference generator skips a /clock tick it has answered already.

- `PlantSteps`: the plant's side (when to start, when to re-send, which command answers the
  step: accepted, late, or rejected);
- `resent_answer`: the controller's answer to a re-sent step;
- `clock_tick`: the reference generator's judgement of a /clock stamp.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

from .sim.pure import step_time_ns

__all__ = ['Answer', 'PlantSteps', 'Resent', 'Tick', 'Watch', 'clock_tick', 'resent_answer']


class Answer(str, Enum):
    """The plant's verdict on a command received in lockstep."""

    IGNORED = 'ignored'  # before the start or after the finish: no step is waiting
    LATE = 'late'  # the second answer to a re-sent step, already applied
    REJECTED = 'rejected'  # stamped with a time this plant never sent
    STEP = 'step'  # the answer to the current step


@dataclass(frozen=True)
class Watch:
    """What the plant's periodic watch decides: wait, start, or re-send the current step."""

    action: str  # 'wait', 'start' or 'resend'
    waited: float = 0.0  # resend: seconds since the step was last sent


class PlantSteps:
    """The plant's lockstep state: the current step k of `steps`, and its counters.

    Times are steady-clock seconds. `watch_period` is how often the plant calls watch():
    a gap of more than 4 periods between two calls means this process itself was stalled,
    and the answer may be waiting in its queue, so that call re-sends nothing.
    """

    def __init__(self, dt: float, steps: int, *, retry: float, watch_period: float,
                 now: float) -> None:
        self.dt = dt
        self.steps = steps
        self.retry = retry
        self.watch_period = watch_period
        self.k = 0
        self.started = False
        self.finished = False
        self.sent_at = 0.0  # steady time the current step was last sent
        self.resent = 0  # steps sent again for want of an answer
        self.late = 0  # answers to a step already advanced past
        self._watched_at = now

    @property
    def stamp_ns(self) -> int:
        """The current step's time t_k (ns)."""
        return step_time_ns(self.k, self.dt)

    def watch(self, now: float, peers_ready: Callable[[], bool]) -> Watch:
        """Decide at `now` whether to start (once peers_ready()) or to re-send the step.

        peers_ready is asked only before the start, and only when the watch would start.
        """
        stalled = now - self._watched_at > 4 * self.watch_period
        self._watched_at = now
        if self.finished or (stalled and self.started):
            return Watch('wait')
        if not self.started:
            if not peers_ready():
                return Watch('wait')
            self.started = True
            return Watch('start')
        waited = now - self.sent_at
        if waited > self.retry:
            self.resent += 1
            return Watch('resend', waited)
        return Watch('wait')

    def sent(self, now: float) -> None:
        """Note that the current step went out at `now`."""
        self.sent_at = now

    def judge(self, stamp_ns: int | None) -> Answer:
        """Judge a command stamped stamp_ns (None: a plain Twist, which answers any step)."""
        if not self.started or self.finished:
            return Answer.IGNORED
        if stamp_ns is not None and stamp_ns != self.stamp_ns:
            if stamp_ns < self.stamp_ns:
                self.late += 1
                return Answer.LATE
            return Answer.REJECTED
        return Answer.STEP

    def advance(self) -> bool:
        """Take the current step's answer: return whether to integrate it and send the next.

        The answer to the last step finishes the run instead.
        """
        if self.k >= self.steps:
            self.finished = True
            return False
        self.k += 1
        return True


class Resent(str, Enum):
    """The controller's answer to a re-sent step."""

    NONE = 'none'  # inactive, or a plain Twist, which the plant would take for the next answer
    REPEAT = 'repeat'  # the command already sent for that stamp, again
    COMPUTE = 'compute'  # no command for that stamp went out (e.g. before activation): now


def resent_answer(stamp_ns: int, last_stamp_ns: int | None, *, active: bool,
                  stamped: bool) -> Resent:
    """Return how to answer the step stamped stamp_ns, sent again by the plant.

    last_stamp_ns: the stamp of the last command computed (None: none yet).
    """
    if not active:
        return Resent.NONE
    if last_stamp_ns is not None and last_stamp_ns == stamp_ns:
        # Only a stamped command can be told apart from the next step's answer.
        return Resent.REPEAT if stamped else Resent.NONE
    return Resent.COMPUTE


class Tick(str, Enum):
    """The reference generator's judgement of a /clock stamp."""

    NEW = 'new'  # past the last one answered: publish the sample for it
    REPEAT = 'repeat'  # the last one answered, re-sent by the plant: skip it
    BACK = 'back'  # before the last one answered: skip it, and say so


def clock_tick(stamp_ns: int, answered_ns: int | None) -> Tick:
    """Judge a /clock stamp against the last one answered (None: none yet)."""
    if answered_ns is None or stamp_ns > answered_ns:
        return Tick.NEW
    return Tick.REPEAT if stamp_ns == answered_ns else Tick.BACK
