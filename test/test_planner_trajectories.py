"""What planners send, ROS-free: rest at the ends, Nav2 paths, limits, splices, goals.

Expectations are independent of the code under test: the quintic time law of a rest-to-rest
line in closed form, hand-made Nav2-style paths, finite differences of the published
reference for its continuity and its limits, and the goal rules written out as stamps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers.messages import quaternion

from unicycle_tracking.core.controller.tracking import TrackingCore
from unicycle_tracking.core.law.cascade import Gains
from unicycle_tracking.core.limits import CommandLimits
from unicycle_tracking.core.reference.constant import ConstantTwist
from unicycle_tracking.core.reference.envelope import Envelope
from unicycle_tracking.core.trajectory.goals import GoalTolerance, GoalTracker, parse_goals
from unicycle_tracking.core.trajectory.retime import speed_profile_times
from unicycle_tracking.core.trajectory.timeline import (
    Acceptance, PathTiming, TrajectoryError, TrajectoryInput, TrajectoryManager, plan_segment)

S = 1_000_000_000
MS = 1_000_000
NOW = 1_000 * S
FRAME = 'odom'
TIMING = PathTiming(v_max=0.5, accel_max=0.5, v_min=0.05)


def rest_to_rest(length: float = 2.0, duration: float = 10.0, n: int = 21, *,
                 twist: bool = True, y: float = 0.0) -> TrajectoryInput:
    """Return a line along +x timed by the quintic s(tau) = L (10 tau^3 - 15 tau^4 + 6 tau^5)."""
    t = np.linspace(0.0, duration, n)
    tau = t / duration
    s = length * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    v = length / duration * 30 * tau**2 * (1 - tau) ** 2
    a = length / duration**2 * 60 * tau * (1 - tau) * (1 - 2 * tau)
    zeros = (0.0,) * n
    return TrajectoryInput(
        frame_ids=(FRAME,), stamp_ns=0, x=tuple(s), y=(y,) * n, theta=zeros,
        time_from_start=tuple(t), v=tuple(v) if twist else None,
        omega=zeros if twist else None, dv=tuple(a) if twist else None,
        domega=zeros if twist else None, kind='MultiDOFJointTrajectory')


def quintic_s(t: float, length: float = 2.0, duration: float = 10.0) -> tuple[float, float]:
    tau = t / duration
    return (length * (10 * tau**3 - 15 * tau**4 + 6 * tau**5),
            length / duration * 30 * tau**2 * (1 - tau) ** 2)


def path_input(x: list[float], y: list[float], stamps: list[int] | None = None,
               stamp_ns: int = 0) -> TrajectoryInput:
    n = len(x)
    return TrajectoryInput(frame_ids=(FRAME,), stamp_ns=stamp_ns, x=tuple(x), y=tuple(y),
                           theta=(0.0,) * n, pose_stamps_ns=tuple(stamps or (0,) * n),
                           use_heading=False, kind='Path')


def manager(**acceptance: object) -> TrajectoryManager:
    return TrajectoryManager(FRAME, timing=TIMING, gains=Gains(0.5, 3.3),
                             acceptance=Acceptance(**acceptance),  # type: ignore[arg-type]
                             tolerance=GoalTolerance(0.01, 0.02, 1.0))


def samples(m: TrajectoryManager, start: int, end: int, step: int = S // 100) -> list:
    return [m.timeline.sample(t) for t in range(start, end + 1, step)]


# ---------------------------------------------------------------------------------------
# Rest at the ends.

@pytest.mark.parametrize('twist', [True, False])
def test_a_rest_to_rest_line_is_accepted_and_keeps_its_timing_above_v_min(twist: bool) -> None:
    m = manager()
    decision = m.receive(rest_to_rest(twist=twist), NOW, (0.0, 0.0, 0.0))
    assert decision.accepted, decision.message
    assert decision.message.count('MultiDOFJointTrajectory 1') == 1
    start, end = m.timeline.segments[0].start_ns, m.timeline.end_ns
    assert end is not None
    # The planned speed reaches v_min at t_a: 6 tau^2 (1 - tau)^2 = 0.05 (by bisection here).
    lo, hi = 0.0, 5.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if quintic_s(mid)[1] < 0.05 else (lo, mid)
    t_a = hi
    s_a = quintic_s(t_a)[0]
    # Played at v_min up to t_a: it starts s_a / v_min before t_a, at the first point.
    assert (start - NOW) * 1e-9 == pytest.approx(t_a - s_a / 0.05, abs=2e-3)
    first, last = m.timeline.sample(start), m.timeline.sample(end)
    assert first is not None and last is not None
    assert (first.x, first.y) == pytest.approx((0.0, 0.0), abs=1e-4)
    assert (last.x, last.y, last.theta) == pytest.approx((2.0, 0.0, 0.0), abs=1e-4)
    assert first.v == pytest.approx(0.05, rel=0.02) and last.v == pytest.approx(0.05, rel=0.02)
    # Between: the planner's own timing, exactly, wherever it is at least v_min.
    for t in (2.0, 5.0, 7.5):
        ref = m.timeline.sample(NOW + round(t * S))
        assert ref is not None
        assert (ref.x, ref.v) == pytest.approx(quintic_s(t), abs=2e-4)
    speeds = [r.v for r in samples(m, start, end)]
    assert min(speeds) >= 0.05 * 0.99 and max(speeds) == pytest.approx(0.375, rel=1e-3)


def test_reverse_motion_is_refused_with_the_point() -> None:
    m = manager()
    n = 21
    inp = rest_to_rest()
    flipped = TrajectoryInput(**{**inp.__dict__, 'theta': (math.pi,) * n})
    decision = m.receive(flipped, NOW)
    assert not decision.accepted
    assert 'reverse motion at point 1 is not supported' in decision.message
    negative = TrajectoryInput(**{**inp.__dict__, 'v': inp.v[:17] + (-0.1,) * 4})
    assert 'reverse motion at point 17 is not supported (v = -0.1 m/s)' in \
        m.receive(negative, NOW).message
    # A cusp: out along +x and back the same way (a Path, untimed).
    x = [0.1 * k for k in range(11)] + [1.0 - 0.1 * k for k in range(1, 6)]
    decision = m.receive(path_input(x, [0.0] * len(x)), NOW)
    assert not decision.accepted
    assert 'reverse motion at point 10 is not supported' in decision.message
    assert len(m.timeline) == 0


# ---------------------------------------------------------------------------------------
# Nav2 paths as they come.

def test_a_nav2_path_with_equal_stamps_and_a_repeated_goal_is_timed() -> None:
    m = manager()
    x = [0.05 * k for k in range(41)] + [2.0]  # the goal pose twice
    stamp = NOW - S // 10  # planned 0.1 s ago: every pose stamped with the header's stamp
    decision = m.receive(path_input(x, [0.0] * 42, [stamp] * 42, stamp_ns=stamp), NOW,
                         (0.0, 0.0, 0.0))
    assert decision.accepted, decision.message
    assert '1 repeated poses dropped' in decision.message
    (segment,) = m.timeline.segments
    assert segment.start_ns == NOW  # untimed: it starts now
    expected = float(speed_profile_times(np.array([2.0]), 2.0, 0.05, 0.05, 0.5, 0.5)[0])
    assert (segment.end_ns - segment.start_ns) * 1e-9 == pytest.approx(expected, abs=0.06)
    # The closed form: ramps of (0.5^2 - 0.05^2) / 1 = 0.2475 m in 0.9 s, cruise 1.505 m.
    assert expected == pytest.approx(2 * 0.9 + 1.505 / 0.5)


def test_the_start_at_zero_error_gives_no_false_warning() -> None:
    m = manager()
    x = [0.05 * k for k in range(41)]
    decision = m.receive(path_input(x, [0.0] * 41), NOW, (0.0, 0.0, 0.0))
    assert decision.accepted and decision.warning == ''
    assert '>= -' not in decision.message


def test_a_replanned_path_continues_at_the_current_speed_from_the_nearest_point() -> None:
    m = manager()
    x = [0.1 * k for k in range(101)]  # 10 m along +x
    assert m.receive(path_input(x, [0.0] * 101), NOW).accepted
    later = NOW + 5 * S
    current = m.timeline.sample(later)
    assert current is not None and current.v == pytest.approx(0.5)  # cruising
    # The planner replans the same path 1 s later (from its start, as Nav2 does).
    decision = m.receive(path_input(x, [0.0] * 101), later)
    assert decision.accepted and 'continues from path point' in decision.message
    after = m.timeline.sample(later)
    assert after is not None
    assert after.x == pytest.approx(current.x, abs=1e-3)
    assert after.v == pytest.approx(0.5, abs=1e-3)
    # It never goes back: the reference moves forwards at 0.5 m/s on.
    xs = [r.x for r in samples(m, later, later + 2 * S)]
    assert all(b > a for a, b in zip(xs, xs[1:]))
    assert xs[-1] - xs[0] == pytest.approx(1.0, abs=1e-2)


def stair(steps: int = 4, size: float = 0.5) -> tuple[list[float], list[float]]:
    x, y = [0.0], [0.0]
    for _ in range(steps):
        x.append(x[-1] + size)
        y.append(y[-1])
        x.append(x[-1])
        y.append(y[-1] + size)
    return x, y


def test_a_stair_step_path_is_refused_by_the_limits() -> None:
    # An untimed path is timed to fit the limits; but the spline rounds these corners to a
    # few centimetres, tighter than v_min / omega_max = 3.3 cm: no slower timing fits them.
    x, y = stair()
    limits = CommandLimits(v_max=0.5, omega_max=1.5, accel_max=1.0, alpha_max=3.0)
    refused = manager(limits=limits).receive(path_input(x, y), NOW)
    assert not refused.accepted
    assert 'times slower it needs |omega_r|' in refused.message
    assert 'limits.omega_max = 1.5' in refused.message


def test_a_timed_circle_too_tight_for_the_limits_is_refused_unless_retimed() -> None:
    # Radius 0.25 m at 0.5 m/s: omega_r = 2 rad/s; played 4/3 times slower it fits 1.5.
    t = [0.1 * k for k in range(40)]
    poses = [(0.25 * math.sin(2.0 * tk), 0.25 - 0.25 * math.cos(2.0 * tk), 2.0 * tk) for tk in t]
    inp = TrajectoryInput(frame_ids=(FRAME,), stamp_ns=0, x=tuple(p[0] for p in poses),
                          y=tuple(p[1] for p in poses), theta=tuple(p[2] for p in poses),
                          time_from_start=tuple(t))
    limits = CommandLimits(omega_max=1.5)
    refused = manager(limits=limits).receive(inp, NOW)
    assert not refused.accepted
    assert 'needs |omega_r| 2 rad/s' in refused.message and 'limits.omega_max = 1.5' in \
        refused.message and 'trajectory.retime: true plays it slower' in refused.message
    m = manager(limits=limits, retime=True)
    decision = m.receive(inp, NOW)
    assert decision.accepted and 'retimed 1.33 times slower' in decision.message
    segment = m.timeline.segments[0]
    assert (segment.end_ns - segment.start_ns) * 1e-9 == pytest.approx(3.9 * 4 / 3, rel=2e-3)


def test_a_tight_arc_path_is_timed_to_fit_the_limits() -> None:
    # A quarter circle of radius 0.25 m: at 0.5 m/s it needs omega_r = 2 rad/s.
    a = np.linspace(0.0, math.pi / 2, 40)
    x = list(np.concatenate([np.linspace(-1.0, -0.05, 20), 0.25 * np.sin(a),
                             np.full(20, 0.25) + 0 * a[:20]]))
    y = list(np.concatenate([np.zeros(20), 0.25 - 0.25 * np.cos(a),
                             0.30 + np.linspace(0.0, 1.0, 20)]))
    limits = CommandLimits(v_max=0.5, omega_max=1.5, accel_max=1.0, alpha_max=3.0)
    m = manager(limits=limits)
    decision = m.receive(path_input(x, y), NOW)
    assert decision.accepted, decision.message
    assert 'times slower to fit limits' in decision.message
    # Independently: finite differences of the played reference stay within the limits.
    start, end = m.timeline.segments[0].start_ns, m.timeline.end_ns
    assert end is not None
    dt = 0.005
    refs = samples(m, start, end, round(dt * S))
    v = np.array([r.v for r in refs])
    w = np.array([r.omega for r in refs])
    assert v.max() <= 0.5 * 1.001 and np.abs(w).max() <= 1.5 * 1.001
    assert np.abs(np.diff(v) / dt).max() <= 1.0 * 1.02
    assert np.abs(np.diff(w) / dt).max() <= 3.0 * 1.02
    # The heading follows the path: x' = v cos theta between samples.
    xs = np.array([r.x for r in refs])
    th = np.array([r.theta for r in refs])
    assert np.abs(np.diff(xs) / dt - (v * np.cos(th))[:-1]).max() < 0.02


# ---------------------------------------------------------------------------------------
# Splices: no jump, no reverse, start checked against the robot.

def line_input(y: float, speed: float = 0.3, duration: float = 20.0, x0: float = 0.0
               ) -> TrajectoryInput:
    t = [0.5 * k for k in range(int(duration / 0.5) + 1)]
    n = len(t)
    return TrajectoryInput(frame_ids=(FRAME,), stamp_ns=0,
                           x=tuple(x0 + speed * tk for tk in t), y=(y,) * n, theta=(0.0,) * n,
                           time_from_start=tuple(t), v=(speed,) * n, omega=(0.0,) * n)


def test_a_parallel_replacement_is_blended_without_a_jump() -> None:
    m = manager(blend_time=1.0)
    assert m.receive(line_input(0.0), NOW).accepted
    switch = NOW + 5 * S
    here = m.timeline.sample(switch)
    assert here is not None
    decision = m.receive(line_input(0.10, x0=here.x), switch, (here.x, here.y, here.theta))
    assert decision.accepted and 'blended' in decision.message
    dt = 0.01
    refs = samples(m, switch - S, switch + 3 * S, round(dt * S))
    steps = [math.hypot(b.x - a.x, b.y - a.y) for a, b in zip(refs, refs[1:])]
    assert max(steps) < 0.3 * dt * 1.2  # no jump: at most the speed's own step (+20 %)
    # C^1: heading and speed continuous (no step larger than their rates allow).
    assert max(abs(b.theta - a.theta) for a, b in zip(refs, refs[1:])) < 0.02
    assert max(abs(b.v - a.v) for a, b in zip(refs, refs[1:])) < 0.01
    # On the old line before, the new one after the blend (exactly), and never backwards.
    before = m.timeline.sample(switch - S // 2)
    after = m.timeline.sample(switch + round(1.5 * S))
    assert before is not None and before.y == pytest.approx(0.0, abs=1e-9)
    assert after is not None and after.y == pytest.approx(0.10, abs=1e-9)
    assert after.x == pytest.approx(here.x + 0.3 * 1.5, abs=1e-6)
    assert all(b.x > a.x for a, b in zip(refs, refs[1:]))
    # reference_path's stamp is where the newest trajectory starts: its blend's start.
    assert m.timeline.path(switch)[0] == switch


def test_a_replacement_far_behind_is_blended_longer_so_it_never_runs_backwards() -> None:
    # The same line at 0.5 m/s, 0.5 m behind: over 1 s the blend's speed along the line
    # would be 0.5 - 0.5 * 30 tau^2 (1 - tau)^2 / 1, down to -0.44 m/s; over 2 s, >= 0.03.
    m = manager(blend_time=1.0)
    assert m.receive(line_input(0.0, speed=0.5), NOW).accepted
    switch = NOW + 5 * S
    here = m.timeline.sample(switch)
    assert here is not None
    decision = m.receive(line_input(0.0, speed=0.5, x0=here.x - 0.5), switch)
    assert decision.accepted and 'blended from the current reference over 2.00 s' in \
        decision.message
    refs = samples(m, switch, switch + 3 * S)
    assert all(b.x > a.x for a, b in zip(refs, refs[1:]))
    assert min(r.v for r in refs) >= 0.025 and all(abs(r.theta) < 1e-6 for r in refs)
    # With 4 s at most not enough (2 m behind): refused, the timeline as it was.
    before = list(m.timeline.segments)
    far = m.receive(line_input(0.0, speed=0.5, x0=here.x - 2.0), switch)
    assert not far.accepted and 'would run backwards' in far.message
    assert m.timeline.segments == before


def test_a_start_far_from_the_robot_is_refused() -> None:
    m = manager(max_start_error=1.0)
    decision = m.receive(line_input(0.0, x0=50.0), NOW, (0.0, 0.0, 0.0))
    assert not decision.accepted
    assert 'is 50.000 m from the robot (0.000, 0.000); trajectory.max_start_error is 1 m' in \
        decision.message
    assert m.receive(line_input(0.0, x0=0.3), NOW, (0.0, 0.0, 0.0)).accepted


def test_a_replacement_that_turns_back_is_refused() -> None:
    m = manager()
    assert m.receive(line_input(0.0), NOW).accepted
    here = m.timeline.sample(NOW + 5 * S)
    assert here is not None
    back = TrajectoryInput(frame_ids=(FRAME,), stamp_ns=0,
                           x=tuple(here.x - 0.3 * 0.5 * k for k in range(21)), y=(0.0,) * 21,
                           theta=(math.pi,) * 21,
                           time_from_start=tuple(0.5 * k for k in range(21)))
    decision = m.receive(back, NOW + 5 * S)
    assert not decision.accepted and 'the blend from the current reference onto it would ' \
        'turn back' in decision.message


# ---------------------------------------------------------------------------------------
# Goals.

def test_goal_outcomes_follow_the_rules() -> None:
    g = GoalTracker(GoalTolerance(0.05, 0.1, 1.0))
    g.accepted(1, 'a', NOW, NOW + 10 * S, (2.0, 0.0, 0.0), NOW)
    assert parse_goals(g.summary()) == {1: 'active'}
    assert g.observe(NOW + 9 * S, 2.0, 0.0, 0.0) == []  # before the end: not judged
    assert g.observe(NOW + 10 * S, 1.90, 0.0, 0.0) == []  # 0.10 m off: not yet
    (event,) = g.observe(NOW + 10 * S + S // 2, 1.97, 0.01, 0.05)
    assert event.goal.state == 'succeeded' and event.goal.error_xy == pytest.approx(
        math.hypot(0.03, 0.01))
    # Missed: never within the tolerance by end + 1 s; the distances of the last pose.
    g.accepted(2, 'b', NOW + 20 * S, NOW + 30 * S, (4.0, 0.0, 0.0), NOW + 11 * S)
    g.observe(NOW + 30 * S + S // 2, 3.8, 0.0, 0.0)
    assert g.expire(NOW + 31 * S) == []  # the window is still open
    (event,) = g.expire(NOW + 31 * S + 1)
    assert event.goal.state == 'missed' and '0.200 m and 0.000 rad' in event.message
    # Replaced, stopped, refused.
    g.accepted(3, 'c', NOW + 40 * S, NOW + 50 * S, (5.0, 0.0, 0.0), NOW + 32 * S)
    (replaced, accepted) = g.accepted(4, 'd', NOW + 45 * S, NOW + 60 * S, (6.0, 0.0, 0.0),
                                      NOW + 45 * S)
    assert replaced.goal.id == 3 and replaced.goal.state == 'replaced'
    (stopped,) = g.stopped(NOW + 50 * S, NOW + 50 * S, 5)
    assert stopped.goal.id == 4 and stopped.goal.state == 'stopped'
    g.refused(6, 'e', 'bad', NOW + 51 * S)
    assert parse_goals(g.summary()) == {1: 'succeeded', 2: 'missed', 3: 'replaced',
                                        4: 'stopped', 6: 'refused'}


def test_a_goal_in_its_window_when_replaced_is_judged_on_the_latest_pose() -> None:
    g = GoalTracker(GoalTolerance(0.05, 0.1, 1.0))
    g.accepted(1, 'a', NOW, NOW + 10 * S, (2.0, 0.0, 0.0), NOW)
    g.observe(NOW + 10 * S, 1.5, 0.0, 0.0)  # not there yet at the end
    g.observe(NOW + 10 * S + S // 10, 1.99, 0.0, 0.0)  # now it is: succeeded
    assert g.get(1).state == 'succeeded'  # type: ignore[union-attr]
    g.accepted(2, 'b', NOW + 11 * S, NOW + 20 * S, (3.0, 0.0, 0.0), NOW + 11 * S)
    g.observe(NOW + 20 * S, 2.5, 0.0, 0.0)  # its window is open, 0.5 m off
    (event, _) = g.accepted(3, 'c', NOW + 20 * S + S // 2, NOW + 30 * S, (4.0, 0.0, 0.0),
                            NOW + 20 * S + S // 2)
    assert event.goal.id == 2 and event.goal.state == 'missed'
    assert event.message == ('goal 2 missed: 0.500 m and 0.000 rad from its final pose when '
                             'goal 3 took over')


def test_plan_segment_refuses_a_stop_in_the_middle() -> None:
    inp = line_input(0.0)
    x = list(inp.x)
    x[10] = x[9]
    with pytest.raises(TrajectoryError, match='points 9 and 10 are at the same position'):
        plan_segment(TrajectoryInput(**{**inp.__dict__, 'x': tuple(x), 'v': None,
                                        'omega': None}),
                     now_ns=NOW, frame_id=FRAME, timing=TIMING)


# ---------------------------------------------------------------------------------------
# The end of a trajectory that ends at rest (core.controller.tracking, core.controller.ending).

def _slow_core(**options: object) -> tuple[TrackingCore, ConstantTwist]:
    line = ConstantTwist(0.05, 0.0)  # at v_min: the end of a planner's trajectory
    core = TrackingCore(Gains(0.5, 3.3), Envelope(0.05, 0.05, 0.0), exact_alignment=True,
                        **options)  # type: ignore[arg-type]
    for k in range(101):
        r = line.sample(0.01 * k)
        core.accept_reference_pose(k * 10 * MS, r.x, r.y, (0.0, 0.0, 0.0, 1.0), r.v, r.omega)
        core.accept_reference_accel(k * 10 * MS, 0.0, 0.0)
    core.set_trajectory(1000 * MS, 0, (0.05, 0.0, 0.0))  # ends at (0.05, 0) after 1 s
    return core, line


def test_past_the_end_the_robot_turns_in_place_to_the_final_heading() -> None:
    core, _ = _slow_core()
    x, y, theta = 0.05, 0.0, 0.05  # at the final point, 0.05 rad off its heading
    h, turned = 0.01, []
    for k in range(100, 200):
        core.accept_odometry(k * 10 * MS, x, y, quaternion(theta))
        step = core.compute()
        if step is None:
            break
        if k > 100:
            assert step.v == 0.0  # in place
            if step.omega != 0.0:
                # omega = -k_mu e_theta, so e_theta decays as (1 - k_mu h)^k by hand
                assert step.omega == pytest.approx(-3.3 * theta, rel=1e-9)
                turned.append(theta)
        theta += step.omega * h
    assert turned and turned[0] > 0.01  # off by more than end_yaw_tolerance at the end
    assert abs(theta) <= 0.005 + 1e-9  # until within half of end_yaw_tolerance (0.01)
    expected = math.ceil(math.log(0.005 / turned[0]) / math.log(1 - 3.3 * h))
    assert len(turned) == pytest.approx(expected, abs=1)


def test_the_arrival_caps_the_speed_by_the_distance_left() -> None:
    core, line = _slow_core(limits=CommandLimits(accel_max=1.0))
    # At t = 0.9 s (in the last second; v_r = 0.05 <= 0.1) the robot leads the reference
    # (0.045 m) and is 0.1 mm short of the final point (0.05 m).
    assert line.sample(0.9).v == 0.05
    core.accept_odometry(900 * MS, 0.05 - 1e-4, 0.0, quaternion(0.0))
    step = core.compute()
    assert step is not None
    # The law asks v = D = 0.05 - k_e e_x = 0.045; the cap is sqrt(2 * 1.0 * 1e-4).
    assert step.v == pytest.approx(math.sqrt(2 * 1.0 * 1e-4), rel=1e-9)
    assert 'arrival' in step.saturated
    core.accept_odometry(910 * MS, 0.05 + 1e-4, 0.0, quaternion(0.0))
    step = core.compute()
    # Past the final point the cap is zero: the rate limit brings it down by 1.0 x 10 ms.
    assert step is not None and step.v == pytest.approx(max(0.0, math.sqrt(2e-4) - 0.01))


def test_inspect_counts_a_ramp_and_a_turn_after_the_end_as_no_driving() -> None:
    from unicycle_tracking.analysis.reader import end_of_run

    end = 1000 * MS
    odom = [(k * 10 * MS, 0.0, 0.0, 0.0, 0) for k in range(90, 130)]
    ramp = [(end + k * 10 * MS, 0.04 - 0.01 * k, 0.0, 0) for k in range(1, 5)]  # slowing
    turn = [(end + k * 10 * MS, 0.0, -0.1, 0) for k in range(5, 10)]
    stop = [(end + k * 10 * MS, 0.0, 0.0, 0) for k in range(10, 20)]
    again = [(end + 200 * MS, 0.2, 0.0, 0)]  # it drives again: counted
    result = end_of_run(odom, end, ramp + turn + stop)
    assert (result.driving, result.turning, result.stop_ns) == (0, 5, end + 40 * MS)
    assert end_of_run(odom, end, ramp + turn + stop + again).driving == 1


def test_send_finds_its_own_goal_by_its_key_when_another_client_sends_too() -> None:
    from unicycle_tracking.core.trajectory.goals import goal_key
    from unicycle_tracking.tools.send import GoalWatch

    ours, theirs = goal_key(b'our trajectory'), goal_key(b'their trajectory')
    assert ours != theirs and len(ours) == 8
    watch = GoalWatch(4, ours)
    # Another client's trajectory (goal 5) was answered first; ours is goal 6.
    watch.feed('accepted Path 5: ...', {'received': '5', 'goal_id': '5', 'goal_event':
                                         'accepted', 'goal_key': theirs, 'goals': '5:active'})
    assert not watch.answered
    watch.feed('goal 5 replaced: by goal 6', {'received': '6', 'goal_id': '5', 'goal_event':
                                              'replaced', 'goal_key': theirs,
                                              'goals': '5:replaced 6:active'})
    watch.feed('accepted Path 6: ...', {'received': '6', 'goal_id': '6', 'goal_event':
                                        'accepted', 'goal_key': ours,
                                        'goals': '5:replaced 6:active'})
    assert watch.answered and watch.accepted and watch.goal_id == 6
    watch.feed('goal 6 succeeded: ...', {'received': '6', 'goal_id': '6', 'goal_event':
                                         'succeeded', 'goal_key': ours, 'goals': '6:succeeded'})
    assert watch.outcome == 'succeeded'
    # An empty trajectory's goal succeeds at once: its answer carries the outcome (its own
    # event's status may have been overwritten before it was read).
    stop = GoalWatch(6, goal_key(b'stop'))
    stop.feed('accepted MultiDOFJointTrajectory 7: empty: the reference ends at t = 1 s',
              {'received': '7', 'goal_id': '7', 'goal_event': 'succeeded',
               'goal_key': goal_key(b'stop'), 'goals': '6:stopped 7:succeeded'})
    assert (stop.answered, stop.goal_id, stop.outcome) == (True, 7, 'succeeded')
    # The same stop sent again soon after: the generator takes the identical bytes for a
    # re-delivery and publishes its old answer again (received still 7): that is the answer.
    again = GoalWatch(7, goal_key(b'stop'))
    again.feed('goal 7 succeeded: ...', {'received': '7', 'goal_id': '7',
                                         'goal_event': 'succeeded', 'goal_key': theirs})
    assert not again.answered  # someone else's bytes
    again.feed('accepted MultiDOFJointTrajectory 7: empty: the reference ends at t = 1 s',
               {'received': '7', 'goal_id': '7', 'goal_event': 'succeeded',
                'goal_key': goal_key(b'stop'), 'goals': '6:stopped 7:succeeded',
                'end_ns': '1000000000'})
    assert (again.answered, again.accepted, again.goal_id, again.outcome, again.end_ns) == \
        (True, True, 7, 'succeeded', 1_000_000_000)
    assert again.message.endswith('(an identical trajectory was already received: answered '
                                  'again, no new goal)')
