"""The chaos soak's ROS-free parts: the seeded plan, the observer's judge, inspect's timeline.

The judge is fed hand-made streams whose verdicts are known by construction; the timeline
is read from a bag written here with known gaps and drop counts.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from unicycle_tracking.analysis.timeline import timeline
from unicycle_tracking.bag import BagWriter
from unicycle_tracking.chaos.invariants import NS, Judge, Limits
from unicycle_tracking.chaos.schedule import ODOM_FAULTS, PROCESS_FAULTS, Fault, Plan, Send, \
    arc_samples, make_plan
from unicycle_tracking.chaos.soak import account

Q = (0.0, 0.0, 0.0, 1.0)
T0 = 1_000 * NS


# -- the plan ------------------------------------------------------------------------------

def test_a_plan_is_a_function_of_its_seed() -> None:
    assert make_plan(3, 600.0) == make_plan(3, 600.0)
    assert make_plan(3, 600.0) != make_plan(4, 600.0)
    plan = make_plan(3, 600.0)
    assert Plan.from_json(plan.to_json()) == plan


@pytest.mark.parametrize('seed', range(20))
def test_plan_windows_are_in_bounds_and_odometry_faults_never_overlap(seed: int) -> None:
    plan = make_plan(seed, 300.0)
    odom = [f for f in plan.faults if f.kind in ODOM_FAULTS]
    for fault in plan.faults:
        low, high = {**ODOM_FAULTS, **PROCESS_FAULTS}[fault.kind]
        assert low <= fault.duration <= high
        assert 3.0 <= fault.t and fault.end <= plan.duration - 3.0
    for a, b in zip(odom, odom[1:]):
        assert a.end <= b.t
    assert plan.sends[0].t < 1.0 and not plan.sends[0].empty
    assert all(0.2 <= s.v <= 0.6 for s in plan.sends if not s.empty)


def test_a_ten_minute_plan_injects_every_kind() -> None:
    kinds = {f.kind for f in make_plan(1, 600.0).faults}
    assert kinds == set(ODOM_FAULTS) | set(PROCESS_FAULTS)


def test_arc_samples_are_exact_unicycle_arcs() -> None:
    # A full circle of radius 0.5 returns to its start; a straight line moves v * t.
    circle = arc_samples(Send(0.0, start=(1.0, 2.0, 0.3), v=0.5, omega=1.0,
                              length=2 * math.pi), step=0.01)
    assert circle[-1][1:3] == pytest.approx((1.0, 2.0), abs=1e-9)
    assert circle[-1][3] == pytest.approx(0.3 + 2 * math.pi)
    for _, x, y, *_ in circle:  # every sample on the circle about its centre
        centre = (1.0 - 0.5 * math.sin(0.3), 2.0 + 0.5 * math.cos(0.3))
        assert math.hypot(x - centre[0], y - centre[1]) == pytest.approx(0.5)
    line = arc_samples(Send(0.0, start=(0.0, 0.0, math.pi / 2), v=0.4, omega=0.0, length=3.0))
    assert line[-1][:3] == pytest.approx((3.0, 0.0, 1.2), abs=1e-12)


# -- the judge -----------------------------------------------------------------------------

LIMITS = Limits(v_max=1.0, omega_max=2.0, accel_max=1.0, alpha_max=4.0, odom_timeout=0.5,
                period=0.02, end_hold_time=1.0, slack=0.1)


def feed(judge: Judge, events: list[tuple[str, float, Any]]) -> list[Any]:
    """Events (kind, t s after T0, payload), each received at its stamp; judged at the end."""
    for kind, t, payload in events:
        ns = T0 + round(t * NS)
        if kind == 'odom':
            judge.odometry(ns, ns - round(payload * NS), 0.0, 0.0, Q)  # payload: its age
        elif kind == 'cmd':
            judge.command(ns, ns, *payload)
        elif kind == 'end':
            judge.end(ns, None if payload is None else T0 + round(payload * NS))
    last = max(t for _, t, _ in events)
    return judge.check(T0 + round((last + 10.0) * NS))


def odom_stream(t0: float, t1: float, rate: float = 50.0) -> list[tuple[str, float, Any]]:
    return [('odom', t0 + k / rate, 0.0) for k in range(int((t1 - t0) * rate) + 1)]


def test_commands_with_fresh_odometry_within_the_limits_break_nothing() -> None:
    events = odom_stream(0.0, 2.0)
    events += [('cmd', 0.01 + k * 0.02, (min(0.5, 0.02 * k), 0.1)) for k in range(90)]
    assert feed(Judge(LIMITS), sorted(events, key=lambda e: e[1])) == []


def test_non_finite_and_over_limit_commands_are_named() -> None:
    events = odom_stream(0.0, 1.0) + [('cmd', 0.2, (math.nan, 0.0)), ('cmd', 0.4, (0.0, 2.5))]
    found = feed(Judge(LIMITS), sorted(events, key=lambda e: e[1]))
    assert [v.invariant for v in found] == ['finite', 'limits']
    assert 'omega_max 2' in found[1].detail


def test_a_rate_jump_is_a_violation_but_a_stop_is_not() -> None:
    # 0.02 s at accel 1 allows 0.02 m/s; 0.1 is five times that. Back to zero is a stop.
    events = odom_stream(0.0, 1.0) + [('cmd', 0.50, (0.10, 0.0)), ('cmd', 0.52, (0.20, 0.0)),
                                      ('cmd', 0.54, (0.0, 0.0)), ('cmd', 0.56, (0.01, 0.0))]
    found = feed(Judge(LIMITS), sorted(events, key=lambda e: e[1]))
    assert [(v.invariant, round((v.stamp - T0) / NS, 2)) for v in found] == \
        [('limits', 0.52)]


def test_moving_on_stale_odometry_is_a_violation() -> None:
    # The odometry stops at 1.0 s; 0.62 s later (timeout 0.5 + period 0.02 + slack 0.1)
    # a command may still move, at 0.7 s it may not. Zero is always allowed.
    events = odom_stream(0.0, 1.0) + [('cmd', 1.6, (0.1, 0.0)), ('cmd', 1.7, (0.1, 0.0)),
                                      ('cmd', 1.8, (0.0, 0.0))]
    found = feed(Judge(LIMITS), sorted(events, key=lambda e: e[1]))
    assert [(v.invariant, round((v.stamp - T0) / NS, 2)) for v in found] == [('stale', 1.7)]
    assert '0.700 s old' in found[0].detail


def test_odometry_stamped_in_the_future_or_invalid_is_not_fresh() -> None:
    judge = Judge(LIMITS)
    judge.odometry(T0, T0 + 5 * NS, 0.0, 0.0, Q)                 # stamped 5 s ahead
    judge.odometry(T0, T0, math.nan, 0.0, Q)                     # NaN
    judge.odometry(T0, T0, 0.0, 0.0, (0.0, 0.0, 0.0, 2.0))       # not a unit quaternion
    judge.command(T0 + NS // 10, T0 + NS // 10, 0.01, 0.0)
    found = judge.check(T0 + 5 * NS)
    assert [v.invariant for v in found] == ['stale']
    assert judge.counts == {'odometry': 3, 'odometry_bad': 2, 'commands': 1}


def test_moving_after_the_announced_end_is_a_violation() -> None:
    # Announced end at 1.0 s; allowance: ramp v_max / accel_max 1 s + hold 1 s + 2 periods
    # + slack = 2.14 s, so 3.0 s is fine and 3.2 s is not.
    events = odom_stream(0.0, 4.0) + [('end', 0.0, 1.0), ('cmd', 3.0, (0.0, 0.01)),
                                      ('cmd', 3.2, (0.0, 0.01))]
    found = feed(Judge(LIMITS), sorted(events, key=lambda e: e[1]))
    assert [(v.invariant, round((v.stamp - T0) / NS, 1)) for v in found] == [('ended', 3.2)]


def test_a_stop_ends_the_reference_on_receipt() -> None:
    judge = Judge(LIMITS)
    judge.end(T0, T0 + 100 * NS)
    judge.end(T0 + NS, None)  # an empty trajectory at 1 s: nothing plays
    assert judge.ends[-1] == (T0 + NS, T0 + NS)


def test_an_old_answer_published_again_does_not_move_the_end() -> None:
    # Trajectory 3 ends at 5 s; goal 4 is accepted with an end at 20 s; then the answer to
    # a re-delivered trajectory 3 (received count 3) comes again, with its old end.
    judge = Judge(LIMITS)
    judge.status(T0, 3, T0 + 5 * NS)
    judge.status(T0 + NS, 4, T0 + 20 * NS)
    judge.status(T0 + 2 * NS, 3, T0 + 5 * NS)
    judge.status(T0 + 3 * NS, 4, T0 + 20 * NS)  # goal 4's own event: same count, kept
    assert judge.repeated_answers == 1
    assert judge._end_at(T0 + 2 * NS) == T0 + 20 * NS


def test_recovery_needs_a_moving_command_within_a_second_of_fresh_odometry() -> None:
    window = (T0 + round(0.5 * NS), T0 + NS, 'odom_drop')
    for moving, expected in ((True, []), (False, ['recovery'])):
        judge = Judge(LIMITS)
        judge.fault_window(*window)
        events = odom_stream(1.0, 3.0) + [('end', 0.0, 100.0)]
        events += [('cmd', 1.3 + 0.02 * k, (0.01 if moving else 0.0, 0.0)) for k in range(10)]
        assert [v.invariant for v in feed(judge, sorted(events, key=lambda e: e[1]))] == expected


def test_nothing_is_judged_before_its_lag() -> None:
    judge = Judge(LIMITS)
    judge.command(T0, T0, math.nan, 0.0)
    assert judge.check(T0 + NS // 2) == []
    assert [v.invariant for v in judge.check(T0 + NS)] == ['finite']


# -- the timeline and the accounting -------------------------------------------------------

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def _odometry(ns: int) -> Any:
    stamp = T['builtin_interfaces/msg/Time'](sec=ns // NS, nanosec=ns % NS)
    pose = T['geometry_msgs/msg/Pose'](
        position=T['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    vec = T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
    return T['nav_msgs/msg/Odometry'](
        header=T['std_msgs/msg/Header'](stamp=stamp, frame_id='odom'), child_frame_id='base',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](
            twist=T['geometry_msgs/msg/Twist'](linear=vec, angular=vec), covariance=np.zeros(36)))


def _diagnostics(ns: int, level: int, values: dict[str, str], name: str) -> Any:
    stamp = T['builtin_interfaces/msg/Time'](sec=ns // NS, nanosec=ns % NS)
    status = T['diagnostic_msgs/msg/DiagnosticStatus'](
        level=level, name=name, message='m', hardware_id='unicycle_tracking',
        values=[T['diagnostic_msgs/msg/KeyValue'](key=k, value=v) for k, v in values.items()])
    return T['diagnostic_msgs/msg/DiagnosticArray'](
        header=T['std_msgs/msg/Header'](stamp=stamp, frame_id=''), status=[status])


def write_bag(path: Path) -> Path:
    """Write /odom at 50 Hz for 10 s, silent over [4, 5) s, and /diagnostics.

    The controller's drops rise at 6 s (2 future) and 8 s (1 stale, 3 resent); a cmd_vel
    WARN comes at 7 s.
    """
    odom = 'nav_msgs/msg/Odometry'
    array = 'diagnostic_msgs/msg/DiagnosticArray'
    with BagWriter(path) as bag:
        bag.add_topic('/odom', odom)
        bag.add_topic('/diagnostics', array)
        records = [(T0 + k * 20_000_000, '/odom', odom) for k in range(501)
                   if not 4.0 <= k * 0.02 < 5.0]
        drops = {1: ('0', '0', '0'), 6: ('2', '0', '0'), 8: ('2', '1', '3'), 9: ('2', '1', '3')}
        diag = []
        for t, (future, stale, resent) in drops.items():
            diag.append((T0 + t * NS, _diagnostics(T0 + t * NS, 0, {
                'dropped_odom:future': future, 'dropped_odom:stale': stale, 'resent': resent},
                'tracking_controller: bound monitor')))
        diag.append((T0 + 7 * NS, _diagnostics(T0 + 7 * NS, 1, {}, 'unicycle_tracking_run: '
                                               'cmd_vel')))
        rows = [(ns, topic, bytes(TS.serialize_cdr(_odometry(ns), odom)))
                for ns, topic, _ in records]
        rows += [(ns, '/diagnostics', bytes(TS.serialize_cdr(msg, array))) for ns, msg in diag]
        for ns, topic, data in sorted(rows, key=lambda r: r[0]):
            bag.write(topic, ns, data)
    return path


def test_the_timeline_names_the_gap_the_drops_and_the_warning(tmp_path: Path) -> None:
    data = timeline(write_bag(tmp_path / 'bag'))
    assert data['start_ns'] == T0
    events = [(e['kind'], e['t'], e.get('topic'), e.get('detail', '').split(' (')[0])
              for e in data['events']]
    assert events == [
        ('gap', 3.98, '/odom', '1.020 s silent'),
        ('drop', 6.0, 'odom', 'future x2'),
        ('warning', 7.0, 'cmd_vel', 'm'),
        ('drop', 8.0, 'odom', 'stale x1'),
        ('repeat', 8.0, 'odom', 'exact repeats answered again x3'),
    ]
    # /odom runs to the bag's end (10 s, also the last status): no trailing silence.


def test_a_fault_window_is_seen_unseen_or_not_expected() -> None:
    events = [{'kind': 'gap', 't': 10.2, 'length': 0.5, 'topic': '/odom'},
              {'kind': 'drop', 't': 20.5, 'topic': 'odom', 'detail': 'future x3'}]
    # The soak's t = 0 is 10 s into the bag.
    assert account(Fault('odom_drop', 0.1, 0.5), 10.0, events)[0] == 'seen'
    assert account(Fault('odom_drop', 30.0, 0.5), 10.0, events)[0] == 'unseen'
    assert account(Fault('odom_future', 10.0, 0.2, {'offset': 5.0}), 10.0, events)[0] == 'seen'
    assert account(Fault('odom_future', 10.0, 0.2), 10.0, events[:1])[0] == 'unseen'
    assert account(Fault('cpu_hog', 0.0, 5.0), 10.0, events)[0] == 'not expected'
    # The generator stopped while it had nothing to publish: its topic was silent already.
    idle = [{'kind': 'gap', 't': 30.0, 'length': 40.0, 'topic': '/reference'}]
    assert account(Fault('sigstop', 30.0, 1.0, {'target': 'reference_generator'}), 10.0,
                   idle)[0] == 'idle'
    assert account(Fault('sigstop', 20.0, 1.0, {'target': 'reference_generator'}), 10.0,
                   [{'kind': 'gap', 't': 30.0, 'length': 1.0, 'topic': '/reference'}])[0] == 'seen'
    # A window shorter than a kind's shortest visible one may pass unseen.
    assert account(Fault('sigstop', 40.0, 0.06, {'target': 'tracking_controller'}), 10.0,
                   events)[0] == 'not expected'


def test_a_topic_silent_to_the_end_of_the_bag_is_a_gap(tmp_path: Path) -> None:
    # /reference at 50 Hz for 2 s, /odom for 5 s: /reference is silent for its last 3 s.
    odom = 'nav_msgs/msg/Odometry'
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/odom', odom)
        bag.add_topic('/reference', odom)
        rows = [(T0 + k * 20_000_000, '/odom') for k in range(251)]
        rows += [(T0 + k * 20_000_000, '/reference') for k in range(101)]
        for ns, topic in sorted(rows):
            bag.write(topic, ns, bytes(TS.serialize_cdr(_odometry(ns), odom)))
    events = timeline(tmp_path / 'bag')['events']
    assert [(e['topic'], e['t'], e['length']) for e in events] == [('/reference', 2.0, 3.0)]
    assert events[0]['detail'] == '3.000 s silent to the end of the bag'
