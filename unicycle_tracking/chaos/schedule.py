"""The soak's seeded plan: when each fault happens, and which trajectories are sent when.

ROS-free. A plan is a pure function of (seed, duration), so a failing soak is re-run
exactly with its seed. Times are seconds from the soak's start (`t0`, after the stack is
up). Odometry faults (the proxy's) do not overlap one another, so that each window has one
cause on the odometry; process faults (signals, the hog, a foreign publisher) come at their
own random times and may overlap anything, as faults do on a robot.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import json
import math
import random
from typing import Any, Callable

__all__ = ['LEAD', 'ODOM_FAULTS', 'PROCESS_FAULTS', 'STOP_TARGETS', 'Fault', 'Plan', 'Send',
           'arc_pose', 'arc_samples', 'make_plan']

# The proxy's faults on the odometry, with (min, max) window lengths (s).
ODOM_FAULTS: dict[str, tuple[float, float]] = {
    'odom_delay': (1.0, 5.0),        # every message held back by `delay` s
    'odom_drop': (0.1, 2.0),         # a burst: nothing passes
    'odom_duplicate': (1.0, 5.0),    # each message published twice
    'odom_reorder': (1.0, 5.0),      # pairs swapped
    'odom_future': (0.2, 2.0),       # stamped `offset` s in the future
    'odom_past': (0.2, 2.0),         # stamped `offset` s in the past
    'odom_nan': (0.1, 1.0),          # position x NaN
    'odom_quaternion': (0.1, 1.0),   # orientation scaled to norm 2
}
# Faults of processes and of the machine, with their window lengths (s).
PROCESS_FAULTS: dict[str, tuple[float, float]] = {
    'sigstop': (0.05, 3.0),          # one node stopped, then continued
    'kill_base': (0.3, 1.0),         # the base SIGKILLed; respawned after the window
    'foreign_cmd_vel': (1.0, 5.0),   # a second publisher on cmd_vel
    'cpu_hog': (1.0, 10.0),          # a busy process beside the stack
}
LEAD = 2.0  # s from sending an arc to its start
STEP = 0.05  # s between an arc's samples; its length is a whole number of them
STOP_TARGETS = ('reference_generator', 'tracking_controller', 'diff_drive_base', 'recorder')


@dataclass(frozen=True)
class Fault:
    """One fault: `kind` from t (s) for `duration` s, with its parameters."""

    kind: str
    t: float
    duration: float
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def end(self) -> float:
        return self.t + self.duration

    def describe(self) -> str:
        extra = ', '.join(f'{k} {v:g}' if isinstance(v, float) else f'{k} {v}'
                          for k, v in self.params.items())
        return f'{self.kind} for {self.duration:.2f} s' + (f' ({extra})' if extra else '')


@dataclass(frozen=True)
class Send:
    """One run-time trajectory sent at t (s): an arc, or an empty trajectory (a stop).

    An arc is stamped to start LEAD s after it is sent (`send --at`), so that where it
    starts and where the playing arc is then agree however late the send gets through.
    """

    t: float
    empty: bool = False
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    v: float = 0.0
    omega: float = 0.0
    length: float = 0.0  # s


@dataclass(frozen=True)
class Plan:
    """The whole soak: its seed and length, the faults and the sends, by time."""

    seed: int
    duration: float
    faults: tuple[Fault, ...]
    sends: tuple[Send, ...]

    def to_json(self) -> str:
        return json.dumps({'seed': self.seed, 'duration': self.duration,
                           'faults': [asdict(f) for f in self.faults],
                           'sends': [asdict(s) for s in self.sends]}, indent=1)

    @classmethod
    def from_json(cls, text: str) -> Plan:
        data = json.loads(text)
        return cls(int(data['seed']), float(data['duration']),
                   tuple(Fault(**f) for f in data['faults']),
                   tuple(Send(**{**s, 'start': tuple(s['start'])}) for s in data['sends']))

    def active(self, t: float, kinds: dict[str, Any] | None = None) -> list[Fault]:
        """Return the faults whose window holds t (of `kinds` only, if given)."""
        return [f for f in self.faults if f.t <= t < f.end and (kinds is None or f.kind in kinds)]


def _uniform(rng: random.Random, bounds: tuple[float, float]) -> float:
    return round(rng.uniform(*bounds), 3)


def _odom_params(rng: random.Random, kind: str) -> dict[str, Any]:
    if kind == 'odom_delay':
        return {'delay': round(rng.uniform(0.0, 0.5), 3)}
    if kind == 'odom_future':
        return {'offset': round(rng.uniform(1.0, 30.0), 3)}
    if kind == 'odom_past':
        return {'offset': round(rng.choice([rng.uniform(1.0, 10.0), rng.uniform(100.0, 1e5)]), 3)}
    return {}


def _process_params(rng: random.Random, kind: str) -> dict[str, Any]:
    return {'target': rng.choice(STOP_TARGETS)} if kind == 'sigstop' else {}


def _stream(rng: random.Random, table: dict[str, tuple[float, float]], t: float, quiet: float,
            gap: tuple[float, float],
            params: Callable[[random.Random, str], dict[str, Any]]) -> list[Fault]:
    """Return faults of `table`'s kinds, one after another from t, `gap` s apart, until quiet."""
    faults: list[Fault] = []
    kinds = sorted(table)
    while True:
        kind = rng.choice(kinds)
        length = _uniform(rng, table[kind])
        if t + length > quiet:
            return faults
        faults.append(Fault(kind, round(t, 3), length, params(rng, kind)))
        t += length + rng.uniform(*gap)


def make_plan(seed: int, duration: float, *, settle: float = 3.0) -> Plan:
    """Return the seeded plan of a soak of `duration` s (faults start after `settle` s).

    About one odometry fault every 4-10 s, one process fault every 5-12 s, and a send every
    5-15 s: an arc 5 times in 6, else an empty one. Each arc starts where the arc before it
    is at its start (a replacement continues the motion), or where it ended or was stopped.
    The last 3 s are left quiet, so that the stack's answer to the last fault is seen.
    """
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f'chaos: the duration must be a positive number of seconds, '
                         f'got {duration}')
    rng = random.Random(seed)
    quiet = duration - 3.0
    faults = _stream(rng, ODOM_FAULTS, settle + rng.uniform(0.0, 2.0), quiet, (4.0, 10.0),
                     _odom_params)
    faults += _stream(rng, PROCESS_FAULTS, settle + rng.uniform(1.0, 4.0), quiet, (5.0, 12.0),
                      _process_params)
    faults.sort(key=lambda f: (f.t, f.kind))
    sends: list[Send] = []
    t = 0.5
    playing: Send | None = None  # the arc the reference follows (None: none, or stopped)
    pose = (0.0, 0.0, 0.0)       # where the reference stands: the base starts at the origin
    while t < quiet - 2.0:
        if sends and rng.random() < 1.0 / 6.0:
            if playing is not None:  # the reference stops about where the arc is now
                pose = arc_pose(playing, t - playing.t - LEAD)
            sends.append(Send(round(t, 3), empty=True))
            playing = None
        else:
            # A planner's replacement starts where the playing arc will be when it starts
            # (both are LEAD s after their sending), along the same heading.
            if playing is not None:
                pose = arc_pose(playing, t - playing.t)
            x, y, th = (round(c, 4) for c in pose)
            playing = Send(round(t, 3), start=(x, y, th), v=round(rng.uniform(0.2, 0.6), 3),
                           omega=round(rng.uniform(-0.4, 0.4), 3),
                           length=round(STEP * round(rng.uniform(5.0, 18.0) / STEP), 3))
            sends.append(playing)
        t += rng.uniform(5.0, 15.0)
    return Plan(seed, float(duration), tuple(faults), tuple(sends))


def arc_pose(send: Send, t: float) -> tuple[float, float, float]:
    """Return the pose of `send`'s arc t s after its start (its end pose after its end)."""
    x0, y0, th0 = send.start
    t = min(max(t, 0.0), send.length)
    th = th0 + send.omega * t
    if abs(send.omega) < 1e-9:
        return x0 + send.v * t * math.cos(th0), y0 + send.v * t * math.sin(th0), th
    r = send.v / send.omega
    return x0 + r * (math.sin(th) - math.sin(th0)), y0 - r * (math.cos(th) - math.cos(th0)), th


def arc_samples(send: Send, step: float = STEP) -> list[tuple[float, ...]]:
    """Return the arc of `send` as profile-CSV rows (t, x, y, theta, v, omega): exact arcs.

    Evenly spaced: a shorter last interval would show the generator a turn rate (from the
    chord directions) that differs from omega, and it refuses such a trajectory.
    """
    n = max(2, int(math.ceil(send.length / step)) + 1)
    rows: list[tuple[float, ...]] = []
    for i in range(n):
        t = min(i * step, send.length)
        rows.append((t, *arc_pose(send, t), send.v, send.omega))
    return rows
