"""The goal table of `inspect` (and of run's summary), from statuses written into a bag by hand.

The bag holds 4 s of a robot driving exactly on a straight reference, and the reference
generator's trajectory statuses of a session with seven trajectories received, as the
generator reports them (core.trajectory.goals' vocabulary) on /diagnostics and, latched, on
reference_trajectory/status. Some events are on one topic only, one is on neither (only a
later status's `goals` list tells it), and foreign statuses are mixed in. The expected rows
are written out by hand below.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from helpers.messages import S, T, TS, header as _header, odometry as _odometry

from unicycle_tracking.analysis.inspection import inspect_bag, session_summary
from unicycle_tracking.analysis.reader import read_goals
from unicycle_tracking.bag import BagWriter
from unicycle_tracking.cli import main

START = 7 * S  # the bag's first message (log time)
GAINS = ['--k-e', '0.5', '--k-mu', '3.3']


def _status(level: int, message: str, values: dict[str, str],
            name: str = 'reference_generator: trajectory',
            hardware_id: str = 'unicycle_tracking') -> Any:
    return T['diagnostic_msgs/msg/DiagnosticStatus'](
        level=level, name=name, message=message, hardware_id=hardware_id,
        values=[T['diagnostic_msgs/msg/KeyValue'](key=k, value=v) for k, v in values.items()])


def _values(received: int, goal_id: int, event: str, goals: str, **extra: str) -> dict[str, str]:
    return {'received': str(received), 'accepted': '0', 'refused': '0', 'end_ns': '',
            'goal_id': str(goal_id), 'goal_event': event, 'goals': goals, **extra}


# (s from the bag's start, where: 'both', 'diagnostics' or 'status', level, message, values)
EVENTS: list[tuple[float, str, int, str, dict[str, str]]] = [
    (0.0, 'status', 0, 'no trajectory received', _values(0, 0, '', '')),
    (0.5, 'both', 0, 'accepted MultiDOFJointTrajectory 1: 61 points',
     _values(1, 1, 'accepted', '1:active')),
    (1.0, 'both', 1, "refused Path 2: frame_id 'map' is not the odometry frame 'odom'",
     _values(2, 2, 'refused', '1:active 2:refused')),
    # Goal 3 replaces goal 1: the replaced event reached /diagnostics only (the latched
    # topic kept the acceptance that followed it).
    (1.5, 'diagnostics', 1, 'goal 1 replaced: by goal 3',
     _values(3, 1, 'replaced', '1:replaced 2:refused 3:active', goal_error_xy='0.2',
             goal_error_yaw='0.1')),
    (1.5, 'both', 0, 'accepted Path 3: 12 poses',
     _values(3, 3, 'accepted', '1:replaced 2:refused 3:active')),
    # Goal 3's success is in neither topic; goal 4's acceptance (with a warning) lists it.
    (2.5, 'both', 1, 'accepted MultiDOFJointTrajectory 4: 5 points; the start is outside '
                     'the admissible region',
     _values(4, 4, 'accepted', '1:replaced 2:refused 3:succeeded 4:active')),
    (3.0, 'both', 1, 'goal 4 missed: 0.034 m and 0.052 rad from its final pose 1 s after its end',
     _values(4, 4, 'missed', '1:replaced 2:refused 3:succeeded 4:missed',
             goal_error_xy='0.034', goal_error_yaw='0.052')),
    (3.3, 'both', 0, 'accepted MultiDOFJointTrajectory 5: 30 points',
     _values(5, 5, 'accepted', '1:replaced 2:refused 3:succeeded 4:missed 5:active')),
    # An empty trajectory (6) stops goal 5; its own goal (to end the reference) succeeds at
    # once, and its answer comes last, as the generator publishes them.
    (3.6, 'both', 1, 'goal 5 stopped: by an empty trajectory (goal 6)',
     _values(6, 5, 'stopped', '1:replaced 2:refused 3:succeeded 4:missed 5:stopped '
             '6:succeeded', goal_error_xy='nan', goal_error_yaw='nan')),
    (3.6, 'both', 0, 'goal 6 succeeded: the reference ends at t = 10.600 s',
     _values(6, 6, 'succeeded', '1:replaced 2:refused 3:succeeded 4:missed 5:stopped '
             '6:succeeded', goal_error_xy='nan', goal_error_yaw='nan')),
    (3.6, 'both', 0, 'accepted MultiDOFJointTrajectory 6: empty: the reference ends at '
                     't = 10.600 s',
     _values(6, 6, 'succeeded', '1:replaced 2:refused 3:succeeded 4:missed 5:stopped '
             '6:succeeded', goal_error_xy='nan', goal_error_yaw='nan')),
    (3.8, 'both', 0, 'accepted MultiDOFJointTrajectory 7: 9 points',
     _values(7, 7, 'accepted', '1:replaced 2:refused 3:succeeded 4:missed 5:stopped '
             '6:succeeded 7:active')),
    # A goal id only an acceptance names, never listed: no row.
    (3.9, 'status', 0, 'goal 12 accepted', _values(7, 12, 'accepted', '')),
]
FOREIGN = [  # not the generator's trajectory statuses: ignored
    (2.0, _status(1, 'goal 9 missed', _values(9, 9, 'missed', '9:missed'),
                  hardware_id='someone_else')),
    (2.1, _status(1, 'goal 8 missed', _values(8, 8, 'missed', '8:missed'),
                  name='reference_generator: bound monitor')),
]
EXPECTED = [  # id, kind, outcome, error_xy, error_yaw, accepted_t, decided_t, message
    # /diagnostics is written 1 ms after the latched status: the replaced event is on it only.
    (1, 'MultiDOFJointTrajectory', 'replaced', 0.2, 0.1, 0.5, 1.501,
     'goal 1 replaced: by goal 3'),
    (2, 'Path', 'refused', None, None, None, 1.0,
     "refused Path 2: frame_id 'map' is not the odometry frame 'odom'"),
    (3, 'Path', 'succeeded', None, None, 1.5, 2.5,
     'goal 3 succeeded (its report is not in the bag)'),
    (4, 'MultiDOFJointTrajectory', 'missed', 0.034, 0.052, 2.5, 3.0,
     'goal 4 missed: 0.034 m and 0.052 rad from its final pose 1 s after its end'),
    (5, 'MultiDOFJointTrajectory', 'stopped', None, None, 3.3, 3.6,
     'goal 5 stopped: by an empty trajectory (goal 6)'),
    (6, 'MultiDOFJointTrajectory (empty)', 'succeeded', None, None, 3.6, 3.6,
     'goal 6 succeeded: the reference ends at t = 10.600 s'),
    (7, 'MultiDOFJointTrajectory', 'active', None, None, 3.8, None, ''),
]
KEYS = ('id', 'kind', 'outcome', 'error_xy', 'error_yaw', 'accepted_t', 'decided_t', 'message')


def write_bag(path: Path, *, with_goals: bool = True, with_tracking: bool = True) -> Path:
    array = 'diagnostic_msgs/msg/DiagnosticArray'
    single = 'diagnostic_msgs/msg/DiagnosticStatus'
    records: list[tuple[int, str, str, Any]] = []
    if with_tracking:
        for k in range(201):  # 4 s at 50 Hz, the robot on the reference
            ns = START + k * 20_000_000
            x = 0.5 * k * 0.02
            records.append((ns, '/reference', 'nav_msgs/msg/Odometry', _odometry(ns, x, v=0.5)))
            records.append((ns, '/odom', 'nav_msgs/msg/Odometry', _odometry(ns, x, v=0.5)))
    else:
        records.append((START, '/odom', 'nav_msgs/msg/Odometry', _odometry(START, 0.0, v=0.5)))
    if with_goals:
        for t, where, level, message, values in EVENTS:
            ns = START + round(t * S)
            status = _status(level, message, values)
            if where in ('both', 'status'):
                records.append((ns, '/reference_trajectory/status', single, status))
            if where in ('both', 'diagnostics'):
                records.append((ns + 1_000_000, '/diagnostics', array,
                                T[array](header=_header(ns), status=[status])))
        for t, status in FOREIGN:
            ns = START + round(t * S)
            records.append((ns, '/diagnostics', array, T[array](header=_header(ns),
                                                                 status=[status])))
    with BagWriter(path) as bag:
        for topic, msgtype in dict.fromkeys((r[1], r[2]) for r in records):
            bag.add_topic(topic, msgtype)
        for ns, topic, msgtype, msg in sorted(records, key=lambda r: r[0]):
            bag.write(topic, ns, bytes(TS.serialize_cdr(msg, msgtype)))
    return path


def _approx(row: dict[str, Any]) -> tuple[Any, ...]:
    return tuple(round(v, 6) if isinstance(v, float) else v for v in (row[k] for k in KEYS))


def test_inspect_lists_each_goal_with_its_outcome(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / 'session')
    assert main(['inspect', str(bag), '--json', *GAINS]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [_approx(g) for g in data['goals']] == EXPECTED
    # A missed goal is a warning; the outcomes the operator caused (refused, replaced,
    # stopped) are in the table only; an accepted goal's own warning stays one.
    assert 'goal 4 missed: 0.034 m and 0.052 rad from its final pose 1 s after its end' \
        in data['warnings']
    assert not [w for w in data['warnings'] if 'replaced' in w or 'refused' in w
                or 'stopped' in w or 'goal 8' in w or 'goal 9' in w]
    assert 'reference_generator: trajectory: accepted MultiDOFJointTrajectory 4: 5 points; ' \
           'the start is outside the admissible region' in data['warnings']

    assert main(['inspect', str(bag), *GAINS]) == 0
    table = capsys.readouterr().out.splitlines()
    head = table.index("goals (the reference generator's statuses; the final pose's error in "
                       "m and rad; times in s from the bag's start)")
    rows = [line.split() for line in table[head + 2:head + 2 + len(EXPECTED)]]
    assert table[head + 1].split() == ['id', 'kind', 'outcome', 'xy', 'yaw', 'accepted',
                                       'decided']
    assert rows == [
        ['1', 'MultiDOFJointTrajectory', 'replaced', '0.200', '0.100', '0.50', '1.50'],
        ['2', 'Path', 'refused', '-', '-', '-', '1.00'],
        ['3', 'Path', 'succeeded', '-', '-', '1.50', '2.50'],
        ['4', 'MultiDOFJointTrajectory', 'missed', '0.034', '0.052', '2.50', '3.00'],
        ['5', 'MultiDOFJointTrajectory', 'stopped', '-', '-', '3.30', '3.60'],
        ['6', 'MultiDOFJointTrajectory', '(empty)', 'succeeded', '-', '-', '3.60', '3.60'],
        ['7', 'MultiDOFJointTrajectory', 'active', '(no', 'outcome', 'recorded)', '-', '-',
         '3.80', '-']]


def test_no_goal_table_without_goals(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / 'plain', with_goals=False)
    inspection = inspect_bag(bag, k_e=0.5, k_mu=3.3)
    assert inspection.as_dict()['goals'] == []
    assert 'goals (' not in inspection.table()
    assert inspection.as_dict()['tracking']['samples'] == 201
    assert math.isclose(inspection.as_dict()['tracking']['max_e'], 0.0, abs_tol=1e-12)


def test_a_session_that_tracked_nothing_still_lists_its_goals(tmp_path: Path) -> None:
    # A bring-up whose trajectories were all refused: no reference to track, goals to list.
    bag = write_bag(tmp_path / 'refused', with_tracking=False)
    (tmp_path / 'refused.logs').mkdir()  # the run.json `run` keeps beside its bag
    (tmp_path / 'refused.logs' / 'run.json').write_text(json.dumps(
        {'gains': {'k_e': 0.5, 'k_mu': 3.3}, 'realtime': True}))
    assert [_approx(g.as_dict()) for g in read_goals(bag)] == EXPECTED
    text, inspection = session_summary(bag)
    assert inspection is None
    lines = text.splitlines()
    assert lines[0].startswith('nothing tracked to summarise: ') and '/reference' in lines[0]
    assert lines[2].startswith('goals (') and len(lines) == 4 + len(EXPECTED)
    empty = write_bag(tmp_path / 'empty', with_tracking=False, with_goals=False)
    text, _ = session_summary(empty)
    assert text.splitlines()[-1] == ('no goals recorded (no trajectory was received, or the '
                                     'generator does not report goals)')
