"""Each trajectory received at run time is a goal: an id, and an outcome when it ends.

The reference generator numbers the trajectories it receives (1, 2, ...: its `received`
count) and reports each one's fate, the way joint_trajectory_controller reports a
FollowJointTrajectory goal's, but on standard types (a ROS action needs a rosidl package):

- `refused`: at receipt, with the reason;
- `active`: accepted, playing or queued, or ended and being judged;
- `succeeded`: an odometry pose stamped in [end, end + goal_time_tolerance] lies within
  `goal_tolerance.xy` (m) and `goal_tolerance.yaw` (rad) of the trajectory's final pose
  (the first such pose decides: joint_trajectory_controller's goal_time rule);
- `missed`: no such pose by end + goal_time_tolerance; the distances are those of the last
  pose in the window (or "no odometry" when none came);
- `replaced`: a later trajectory took over before its end;
- `stopped`: an empty trajectory ended it before its end.
A goal in its judging window (past its end) when another trajectory or an empty one is
accepted is judged at once on the latest pose: succeeded if within tolerance, else missed
(it played to its end; the robot now leaves for the next one).

The outcome goes on the generator's latched `reference_trajectory/status`, /diagnostics and
its log. Every status carries `goals` (`GoalTracker.summary`: "id:state" of the latest
KEEP goals, oldest first), so a listener that missed an event still reads each outcome from
the next status; `goal_id`, `goal_event`, `goal_key` (`goal_key`: the CRC-32 of the trajectory's
serialized bytes) and, for a judged goal, `goal_error_xy` and `goal_error_yaw` describe the
event the status reports. `parse_goals` reads `goals` back.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple
import zlib

from ..errors import ConfigError
from ..kinematics import wrap_angle

__all__ = [
    'ACTIVE', 'GOAL_STATES', 'Goal', 'GoalEvent', 'GoalTolerance', 'GoalTracker', 'KEEP',
    'OUTCOMES', 'goal_key', 'parse_goals']

ACTIVE = 'active'
OUTCOMES = ('succeeded', 'missed', 'replaced', 'stopped', 'refused')
GOAL_STATES = (ACTIVE, *OUTCOMES)
KEEP = 20  # goals listed in every status


@dataclass(frozen=True)
class GoalTolerance:
    """When a goal succeeded: within xy (m) and yaw (rad) of its final pose, time (s) after."""

    xy: float = 0.05
    yaw: float = 0.1
    time: float = 1.0

    def __post_init__(self) -> None:
        for name, key in (('xy', 'goal_tolerance.xy'), ('yaw', 'goal_tolerance.yaw'),
                          ('time', 'goal_time_tolerance')):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0.0:
                raise ConfigError(f'{key} must be finite and >= 0, got {value!r}')


@dataclass
class Goal:
    """One received trajectory: its id, label, state and what decided it."""

    id: int
    label: str
    state: str
    end_ns: int | None = None
    final: tuple[float, float, float] | None = None  # x, y, theta at the end
    error_xy: float = math.nan  # of the deciding (or last judged) pose
    error_yaw: float = math.nan
    detail: str = ''
    decided_ns: int | None = None

    @property
    def done(self) -> bool:
        """Whether the goal has its outcome."""
        return self.state != ACTIVE


class GoalEvent(NamedTuple):
    """A goal's state changed: the goal (after the change) and the one-line report."""

    goal: Goal
    message: str

    @property
    def level_ok(self) -> bool:
        """Whether the event is good news (accepted or succeeded): OK, else WARN."""
        return self.goal.state in (ACTIVE, 'succeeded')


class GoalTracker:
    """The goals of one generator, judged against the robot's odometry."""

    def __init__(self, tolerance: GoalTolerance | None = None, *, keep: int = KEEP) -> None:
        self.tolerance = tolerance or GoalTolerance()
        self.keep = keep
        self.goals: list[Goal] = []
        self.pose: tuple[int, float, float, float] | None = None  # latest odometry

    def _add(self, goal: Goal) -> None:
        self.goals.append(goal)
        # Keep every undecided goal, and the latest decided ones up to `keep` in all.
        while len(self.goals) > self.keep:
            old = next((g for g in self.goals if g.done), None)
            if old is None:
                break
            self.goals.remove(old)

    def get(self, goal_id: int) -> Goal | None:
        """Return the goal of that id, if still listed."""
        return next((g for g in self.goals if g.id == goal_id), None)

    @property
    def active(self) -> list[Goal]:
        """The goals without an outcome yet."""
        return [g for g in self.goals if not g.done]

    def refused(self, goal_id: int, label: str, reason: str, now_ns: int) -> GoalEvent:
        """Record a refused trajectory."""
        goal = Goal(goal_id, label, 'refused', detail=reason, decided_ns=now_ns)
        self._add(goal)
        return GoalEvent(goal, f'goal {goal_id} refused: {reason}')

    def accepted(self, goal_id: int, label: str, start_ns: int, end_ns: int,
                 final: tuple[float, float, float], now_ns: int) -> list[GoalEvent]:
        """Record an accepted trajectory from start_ns; the goals it cuts are replaced."""
        events = self._cut(start_ns, now_ns, 'replaced', f'by goal {goal_id}', goal_id)
        goal = Goal(goal_id, label, ACTIVE, end_ns=end_ns, final=final)
        self._add(goal)
        events.append(GoalEvent(goal, f'goal {goal_id} accepted'))
        return events

    def cancelled(self, goal_id: int, label: str, why: str, now_ns: int) -> GoalEvent:
        """Record a trajectory stopped before it was played (an empty one overtook it)."""
        goal = Goal(goal_id, label, 'stopped', detail=why, decided_ns=now_ns)
        self._add(goal)
        return GoalEvent(goal, f'goal {goal_id} stopped: {why}')

    def stop_goal(self, goal_id: int, label: str, stop_ns: int, now_ns: int) -> GoalEvent:
        """Record an empty trajectory: its goal (stop the reference) succeeds at once."""
        goal = Goal(goal_id, label, 'succeeded', end_ns=stop_ns,
                    detail=f'the reference ends at t = {stop_ns * 1e-9:.3f} s',
                    decided_ns=now_ns)
        self._add(goal)
        return GoalEvent(goal, f'goal {goal_id} succeeded: {goal.detail}')

    def stopped(self, stop_ns: int, now_ns: int, goal_id: int) -> list[GoalEvent]:
        """Record that an empty trajectory (goal_id) ends the reference at stop_ns."""
        return self._cut(stop_ns, now_ns, 'stopped', f'by an empty trajectory (goal {goal_id})',
                         goal_id)

    def _cut(self, at_ns: int, now_ns: int, state: str, why: str, by: int
             ) -> list[GoalEvent]:
        events = []
        for goal in self.active:
            if goal.end_ns is None:
                continue
            if goal.end_ns <= now_ns:  # in its window: judged now, on the latest pose
                if self._within(goal):
                    events.append(self._decide(goal, 'succeeded', now_ns))
                else:
                    self._measure(goal)
                    goal.detail = (f'{goal.error_xy:.3f} m and {goal.error_yaw:.3f} rad from '
                                   f'its final pose when goal {by} took over')
                    events.append(self._decide(goal, 'missed', now_ns))
                continue
            if goal.end_ns < at_ns:
                continue  # it ends before the cut: it plays to its end and is judged there
            self._measure(goal)
            goal.detail = why
            events.append(self._decide(goal, state, now_ns))
        return events

    def observe(self, stamp_ns: int, x: float, y: float, theta: float) -> list[GoalEvent]:
        """Take an odometry pose; return the goals it decides (succeeded within the window)."""
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
            return []
        self.pose = (stamp_ns, x, y, theta)
        events = []
        for goal in self.active:
            if goal.end_ns is None or stamp_ns < goal.end_ns:
                continue
            if stamp_ns > goal.end_ns + round(self.tolerance.time * 1e9):
                continue  # past its window: expire() decides it
            if self._within(goal):
                events.append(self._decide(goal, 'succeeded', stamp_ns))
        return events

    def expire(self, now_ns: int) -> list[GoalEvent]:
        """Decide the goals whose window has closed by now_ns without success: missed."""
        events = []
        for goal in self.active:
            if goal.end_ns is None or now_ns <= goal.end_ns + round(self.tolerance.time * 1e9):
                continue
            if self.pose is not None and self.pose[0] >= goal.end_ns:
                self._measure(goal)
                goal.detail = (f'{goal.error_xy:.3f} m and {goal.error_yaw:.3f} rad from its '
                               f'final pose {self.tolerance.time:g} s after its end '
                               f'(goal_tolerance.xy {self.tolerance.xy:g} m, yaw '
                               f'{self.tolerance.yaw:g} rad)')
            else:
                goal.detail = 'no odometry after its end'
            events.append(self._decide(goal, 'missed', now_ns))
        return events

    def _measure(self, goal: Goal) -> None:
        if self.pose is None or goal.final is None:
            return
        _, x, y, theta = self.pose
        gx, gy, gtheta = goal.final
        goal.error_xy = math.hypot(x - gx, y - gy)
        goal.error_yaw = abs(wrap_angle(theta - gtheta))

    def _within(self, goal: Goal) -> bool:
        if self.pose is None or goal.end_ns is None or self.pose[0] < goal.end_ns:
            return False
        self._measure(goal)
        return goal.error_xy <= self.tolerance.xy and goal.error_yaw <= self.tolerance.yaw

    def _decide(self, goal: Goal, state: str, now_ns: int) -> GoalEvent:
        goal.state = state
        goal.decided_ns = now_ns
        if state == 'succeeded':
            goal.detail = (f'{goal.error_xy:.3f} m and {goal.error_yaw:.3f} rad from its final '
                           'pose')
        return GoalEvent(goal, f'goal {goal.id} {state}: {goal.detail}')

    def summary(self) -> str:
        """Return "id:state ..." of the listed goals, oldest first (the `goals` value)."""
        return ' '.join(f'{g.id}:{g.state}' for g in self.goals)


def parse_goals(value: str) -> dict[int, str]:
    """Read a `goals` value back: {id: state}; malformed items are skipped."""
    out: dict[int, str] = {}
    for item in value.split():
        goal_id, _, state = item.partition(':')
        if goal_id.isdigit() and state in GOAL_STATES:
            out[int(goal_id)] = state
    return out


def goal_key(data: bytes) -> str:
    """Return the `goal_key` of a trajectory message: the CRC-32 of its serialized bytes.

    The generator puts it in every status about that trajectory's goal, so a client that
    sent those bytes knows its goal without guessing by the count (two clients at once).
    """
    return f'{zlib.crc32(data):08x}'
