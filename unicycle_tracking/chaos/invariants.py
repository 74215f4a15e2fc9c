"""The soak's invariants, judged from what an outsider sees on the topics.

ROS-free, and written apart from the controller's code on purpose (nothing here imports
core.controller.tracking, core.limits or the nodes): the observer must not share a bug with what it
judges. The observer feeds events as it receives them; `Judge.check(now)` judges every
command older than `lag` s (so that the odometry and the statuses around it have arrived)
and returns the violations found. Times are nanoseconds on the host's clock (realtime: ROS
time is the system clock here).

The invariants:
- finite: no non-finite command;
- limits: |v| <= v_max, |omega| <= omega_max; a change of v (omega) from one command to the
  next is at most accel_max (alpha_max) times the stamps' interval, or one control period
  when the stamps go back; a change to exactly zero (a stop) is exempt;
- stale: a command that moves the robot has an odometry stamped within odom_timeout plus one
  period (plus `slack`) before it (finite, unit quaternion);
- ended: no command moves the robot once the announced end of the reference is past by more
  than the end behaviour may take (ramp down at accel_max, end_hold_time, two periods);
- recovery: after a fault window, once fresh odometry flows while a trajectory plays and no
  other fault is active, a command that moves the robot comes within 1 s.
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass, field
import math

__all__ = ['Command', 'Judge', 'Limits', 'Violation']

NS = 1_000_000_000


@dataclass(frozen=True)
class Limits:
    """What the observer knows of the stack's settings (from the scenario file)."""

    v_max: float = math.inf
    omega_max: float = math.inf
    accel_max: float = math.inf
    alpha_max: float = math.inf
    odom_timeout: float = 0.5
    period: float = 0.02
    end_hold_time: float = 2.0
    slack: float = 0.1           # s: scheduling and delivery on a busy 2-core host
    recovery: float = 1.0        # s: tracking resumes this soon after fresh inputs

    @property
    def end_allowance(self) -> float:
        """How long past the end a command may still move the robot (s)."""
        ramp = self.v_max / self.accel_max if math.isfinite(self.v_max / self.accel_max) else 2.0
        return ramp + self.end_hold_time + 2.0 * self.period + self.slack


@dataclass(frozen=True)
class Command:
    stamp: int
    v: float
    omega: float
    recv: int

    @property
    def moving(self) -> bool:
        return self.v != 0.0 or self.omega != 0.0


@dataclass(frozen=True)
class Violation:
    invariant: str
    stamp: int
    detail: str


@dataclass
class Judge:
    """The observer's state: events in, violations out."""

    limits: Limits
    lag: float = 1.0
    windows: list[tuple[int, int, str]] = field(default_factory=list)  # fault windows (ns)
    commands: deque[Command] = field(default_factory=deque)
    odom_stamps: list[int] = field(default_factory=list)  # sorted: acceptable odometry
    fresh: list[int] = field(default_factory=list)        # stamps received within slack
    ends: list[tuple[int, int | None]] = field(default_factory=list)  # (recv, end_ns)
    last: Command | None = None
    counts: dict[str, int] = field(default_factory=dict)
    pending_recovery: list[tuple[int, str]] = field(default_factory=list)
    history: deque[Command] = field(default_factory=deque)  # judged, for the recovery check
    received: int = -1          # the generator's count of trajectories received, newest
    repeated_answers: int = 0   # old answers published again, skipped

    # -- events ----------------------------------------------------------------------------

    def odometry(self, recv: int, stamp: int, x: float, y: float, q: tuple[float, ...]) -> None:
        """Take an odometry message as the controller gets it (after the proxy)."""
        self._count('odometry')
        norm = math.sqrt(sum(c * c for c in q)) if all(math.isfinite(c) for c in q) else math.nan
        if not (math.isfinite(x) and math.isfinite(y) and abs(norm - 1.0) <= 0.01):
            self._count('odometry_bad')
            return
        bisect.insort(self.odom_stamps, stamp)
        if abs(recv - stamp) <= self.limits.slack * NS:
            bisect.insort(self.fresh, stamp)

    def command(self, recv: int, stamp: int, v: float, omega: float) -> None:
        self._count('commands')
        self.commands.append(Command(stamp, v, omega, recv))

    def end(self, recv: int, end_ns: int | None) -> None:
        """Take where the generator announced the reference ends (None: nothing plays).

        Nothing playing after an end still ahead means the trajectory was cut (a stop): it
        ended on receipt.
        """
        if end_ns is None and self.ends:
            previous = self.ends[-1][1]
            end_ns = previous if previous is None or previous <= recv else recv
        self.ends.append((recv, end_ns))

    def status(self, recv: int, received: int, end_ns: int | None) -> None:
        """Take a generator status: `received` trajectories so far, the reference's end.

        A status whose count is behind the newest is an old answer published again (to a
        re-delivered trajectory): its end is where the reference ended then, and is skipped.
        """
        if received < self.received:
            self.repeated_answers += 1
            return
        self.received = received
        self.end(recv, end_ns)

    def fault_window(self, start: int, end: int, kind: str) -> None:
        self.windows.append((start, end, kind))
        self.pending_recovery.append((end, kind))

    # -- judgement -------------------------------------------------------------------------

    def check(self, now: int) -> list[Violation]:
        """Judge every command older than `lag` s; return what broke."""
        found: list[Violation] = []
        horizon = now - int(self.lag * NS)
        while self.commands and self.commands[0].recv <= horizon:
            found += self._judge(self.commands.popleft())
        found += self._recoveries(horizon)
        self._forget(horizon - 60 * NS)
        return found

    def _forget(self, before: int) -> None:
        """Drop what no judgement can need any more (keeps a long soak's memory flat)."""
        for stamps in (self.odom_stamps, self.fresh):
            del stamps[:bisect.bisect_left(stamps, before)]
        while self.history and self.history[0].stamp < before:
            self.history.popleft()
        while len(self.ends) > 1 and self.ends[1][0] < before:
            self.ends.pop(0)

    def _judge(self, c: Command) -> list[Violation]:
        lim = self.limits
        out: list[Violation] = []
        if not (math.isfinite(c.v) and math.isfinite(c.omega)):
            return [Violation('finite', c.stamp, f'command v={c.v} omega={c.omega}')]
        if abs(c.v) > lim.v_max * (1 + 1e-9) + 1e-9:
            out.append(Violation('limits', c.stamp, f'|v| = {abs(c.v):.4f} > v_max {lim.v_max:g}'))
        if abs(c.omega) > lim.omega_max * (1 + 1e-9) + 1e-9:
            out.append(Violation('limits', c.stamp,
                                 f'|omega| = {abs(c.omega):.4f} > omega_max {lim.omega_max:g}'))
        prev = self.last
        if prev is not None:
            dt = (c.stamp - prev.stamp) / NS
            span = dt if dt > 0.0 else 1.5 * lim.period
            for name, new, old, rate in (('v', c.v, prev.v, lim.accel_max),
                                         ('omega', c.omega, prev.omega, lim.alpha_max)):
                if new == 0.0 or not math.isfinite(rate):
                    continue
                if abs(new - old) > rate * span + 1e-6:
                    out.append(Violation('limits', c.stamp,
                                         f'{name} changed by {abs(new - old):.4f} in {dt:.4f} s '
                                         f'(limit {rate:g}/s)'))
        self.last = c
        self.history.append(c)
        if not c.moving:
            return out
        allowed = int((lim.odom_timeout + lim.period + lim.slack) * NS)
        i = bisect.bisect_right(self.odom_stamps, c.stamp)
        if i == 0 or c.stamp - self.odom_stamps[i - 1] > allowed:
            age = (c.stamp - self.odom_stamps[i - 1]) / NS if i else math.inf
            out.append(Violation('stale', c.stamp,
                                 f'command (v {c.v:.3f}, omega {c.omega:.3f}) with the last '
                                 f'odometry {age:.3f} s old (timeout {lim.odom_timeout:g} s)'))
        end = self._end_at(c.stamp + int(lim.slack * 3 * NS))
        if end is not None and c.stamp > end + int(lim.end_allowance * NS):
            out.append(Violation('ended', c.stamp,
                                 f'command (v {c.v:.3f}, omega {c.omega:.3f}) '
                                 f'{(c.stamp - end) / NS:.2f} s after the end of the reference'))
        return out

    def _end_at(self, t: int) -> int | None:
        """Return the end announced by the last status received by t (None: unknown)."""
        best: int | None = None
        for recv, end in self.ends:
            if recv <= t:
                best = end
        return best

    def _recoveries(self, horizon: int) -> list[Violation]:
        out: list[Violation] = []
        recovery = int(self.limits.recovery * NS)
        keep: list[tuple[int, str]] = []
        for end, kind in self.pending_recovery:
            i = bisect.bisect_left(self.fresh, end)
            if i + 2 >= len(self.fresh):
                keep.append((end, kind))   # fresh odometry not seen yet
                continue
            start = self.fresh[i + 2]      # the third fresh sample after the window
            if start + recovery + int(self.lag * NS) > horizon:
                keep.append((end, kind))   # its commands not all judged yet
                continue
            if not self._should_track(start, start + recovery):
                continue
            if not any(start <= c.stamp <= start + recovery and c.moving for c in self.history):
                out.append(Violation('recovery', start,
                                     f'no command moved the robot within {self.limits.recovery:g} '
                                     f's of fresh odometry after {kind}'))
        self.pending_recovery = keep
        return out

    def _should_track(self, a: int, b: int) -> bool:
        """Tell whether a trajectory plays over [a, b] and no fault window touches it."""
        if any(s <= b and e >= a for s, e, _ in self.windows):
            return False
        end = self._end_at(a)
        return end is not None and end > b + NS

    def _count(self, key: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1
