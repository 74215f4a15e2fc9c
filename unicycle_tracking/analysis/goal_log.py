"""The goals of a recorded run: one row per trajectory received, from the generator's statuses.

The reference generator reports each goal's events (core.trajectory.goals) on /diagnostics and on
its latched `reference_trajectory/status`; both are recorded, so each event is usually in the bag
twice. GoalLog takes every status named '<node>: trajectory' (hardware_id unicycle_tracking),
in the bag's order, and keeps per goal:

- its outcome: the terminal event's (`goal_event` succeeded, missed, replaced, stopped,
  refused), else the latest state the `goals` summaries list ('active' when none is
  terminal: a goal still running, or judged after the bag ended);
- when it was accepted and decided (the first receipt of that event, else of the first
  summary that lists the state), in seconds from the bag's start (its first message);
- its final error (`goal_error_xy`, `goal_error_yaw`; None when unknown) and the one-line
  report of the deciding event;
- its kind: the message type its answer ("accepted MultiDOFJointTrajectory 3: ...",
  "refused Path 4: ...") names, with ' (empty)' for an empty trajectory, whose goal (to end
  the reference) succeeds at once; None when the answer is not in the bag.

An id that only an 'accepted' event names and no `goals` summary ever lists gets no row.
Statuses without the goal vocabulary (a generator that predates it) give no rows. ROS-free:
the reader feeds it plain values.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import re
from typing import Any, Mapping, Sequence

from ..core.trajectory.goals import ACTIVE, OUTCOMES, parse_goals
from .text import num

__all__ = ['GoalLog', 'GoalRow', 'TRAJECTORY_STATUS', 'goal_lines', 'is_trajectory_status']

TRAJECTORY_STATUS = ': trajectory'  # the suffix of the generator's status name
HARDWARE_ID = 'unicycle_tracking'
NO_OUTCOME = 'active (no outcome recorded)'
_KIND = re.compile(r'^(?:accepted|refused) (MultiDOFJointTrajectory|Path) \d+(: empty\b)?')


def is_trajectory_status(name: str, hardware_id: str) -> bool:
    """Whether a DiagnosticStatus is a reference generator's trajectory status."""
    return name.endswith(TRAJECTORY_STATUS) and hardware_id == HARDWARE_ID


@dataclass(frozen=True)
class GoalRow:
    """One goal of the bag (times in s from the bag's start; None: unknown or not yet)."""

    id: int
    kind: str | None
    outcome: str  # one of core.trajectory.goals.OUTCOMES, or 'active' (no outcome recorded)
    error_xy: float | None
    error_yaw: float | None
    accepted_t: float | None
    decided_t: float | None
    message: str

    def as_dict(self) -> dict[str, Any]:
        """Return the row as the JSON of `inspect --json` (`goals`)."""
        return {'id': self.id, 'kind': self.kind, 'outcome': self.outcome,
                'error_xy': self.error_xy, 'error_yaw': self.error_yaw,
                'accepted_t': self.accepted_t, 'decided_t': self.decided_t,
                'message': self.message}


def _int(text: str | None) -> int | None:
    return int(text) if text is not None and text.isdigit() else None


def _float(text: str | None) -> float | None:
    try:
        value = float(text) if text is not None else math.nan
    except ValueError:
        return None
    return value if math.isfinite(value) else None


class GoalLog:
    """Collects the trajectory statuses of a bag, in the order recorded."""

    def __init__(self, namespace: str = '/') -> None:
        self.namespace = namespace  # the robot whose statuses are added (the reader filters)
        # The first receipt of each (goal id, event): (log ns, message, values).
        self.events: dict[tuple[int, str], tuple[int, str, Mapping[str, str]]] = {}
        # Per goal id, the states the summaries listed: {state: first log ns}, and the latest.
        self.listed: dict[int, dict[str, int]] = {}
        self.latest: dict[int, str] = {}
        # The generator's answer to each trajectory: (log ns, message "accepted ..." or
        # "refused ...").
        self.answers: dict[int, tuple[int, str]] = {}
        self.vocabulary = False  # a status carried `goals` or `goal_event`

    def add(self, log_ns: int, name: str, hardware_id: str, message: str,
            values: Mapping[str, str]) -> None:
        """Take one status (any status: others than the generator's are ignored)."""
        if not is_trajectory_status(name, hardware_id):
            return
        if 'goals' not in values and 'goal_event' not in values:
            return
        self.vocabulary = True
        goal_id, event = _int(values.get('goal_id')), values.get('goal_event', '')
        if goal_id is not None and event in (*OUTCOMES, 'accepted'):
            if _KIND.match(message):
                self.answers.setdefault(goal_id, (log_ns, message))
                if event != 'accepted':  # an answer that is also the outcome: an empty one
                    self.events.setdefault((goal_id, event), (log_ns, message, dict(values)))
            else:
                self.events.setdefault((goal_id, event), (log_ns, message, dict(values)))
        for gid, state in parse_goals(values.get('goals', '')).items():
            self.listed.setdefault(gid, {}).setdefault(state, log_ns)
            self.latest[gid] = state

    def rows(self, start_ns: int) -> list[GoalRow]:
        """Return one row per goal, by id; times in s from start_ns (the bag's start)."""
        def t(ns: int | None) -> float | None:
            return None if ns is None else (ns - start_ns) * 1e-9

        ids = set(self.listed) | {gid for gid, event in self.events if event != 'accepted'}
        out = []
        for gid in sorted(ids):
            terminal = next(((event, self.events[(gid, event)]) for event in OUTCOMES
                             if (gid, event) in self.events), None)
            listed = self.listed.get(gid, {})
            answer = self.answers.get(gid)
            kind = None
            accepted_ns = listed.get(ACTIVE)
            if answer is not None:
                found = _KIND.match(answer[1])
                if found is not None:
                    kind = found.group(1) + (' (empty)' if found.group(2) else '')
                if answer[1].startswith('accepted'):
                    accepted_ns = answer[0]
            if terminal is not None:
                outcome, (decided_ns, message, values) = terminal
                if accepted_ns is not None and accepted_ns > decided_ns:
                    accepted_ns = decided_ns  # an empty one: its answer follows its outcome
                out.append(GoalRow(gid, kind, outcome, _float(values.get('goal_error_xy')),
                                   _float(values.get('goal_error_yaw')), t(accepted_ns),
                                   t(decided_ns), message))
                continue
            state = self.latest.get(gid, ACTIVE)
            decided = listed.get(state) if state != ACTIVE else None
            out.append(GoalRow(gid, kind, state, None, None, t(accepted_ns), t(decided),
                               '' if state == ACTIVE else
                               f'goal {gid} {state} (its report is not in the bag)'))
        return out


def goal_lines(goals: Sequence[Mapping[str, Any]]) -> list[str]:
    """Format the `goals` of an inspection (GoalRow.as_dict) as a table; [] without goals."""
    if not goals:
        return []
    width = max(len(NO_OUTCOME), *(len(g['outcome']) for g in goals)) + 2
    kinds = max(len('kind'), *(len(g['kind'] or '-') for g in goals)) + 2
    lines = ["goals (the reference generator's statuses; the final pose's error in m and "
             "rad; times in s from the bag's start)",
             f"  {'id':>4}  {'kind':<{kinds}}{'outcome':<{width}}{'xy':>7}{'yaw':>7}"
             f"{'accepted':>10}{'decided':>10}"]
    for g in goals:
        outcome = NO_OUTCOME if g['outcome'] == ACTIVE else g['outcome']
        lines.append(f"  {g['id']:>4}  {g['kind'] or '-':<{kinds}}{outcome:<{width}}"
                     f"{num(g['error_xy'], '.3f'):>7}{num(g['error_yaw'], '.3f'):>7}"
                     f"{num(g['accepted_t'], '.2f'):>10}{num(g['decided_t'], '.2f'):>10}")
    return lines
