"""Trajectories at run time, ROS-free: the timeline, validation, trimming, time parameterising.

Expectations are independent: exact circles and lines by formula, the trapezoid's closed
form by hand, joint_trajectory_controller's replacement rules written out as stamps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_tracking.core.kinematics import integrate_arc
from unicycle_tracking.core.law.cascade import Gains
from unicycle_tracking.core.reference.constant import ConstantTwist
from unicycle_tracking.core.trajectory.timeline import (
    PathTiming, Segment, Timeline, TrajectoryError, TrajectoryInput, TrajectoryManager,
    plan_segment, start_jump, trapezoid_times)

S = 1_000_000_000
NOW = 1_000 * S
FRAME = 'odom'
TIMING = PathTiming(v_max=0.5, accel_max=0.5, v_min=0.05)


def line(start_s: float, duration: float, *, x0: float = 0.0, y0: float = 0.0,
         v: float = 1.0) -> Segment:
    start = round(start_s * S)
    return Segment(start, start + round(duration * S), ConstantTwist(v, 0.0, x0, y0))


def circle_input(n: int = 21, *, radius: float = 2.0, speed: float = 1.0, dt: float = 0.5,
                 stamp_ns: int = 0, twist: bool = True, **changes: object) -> TrajectoryInput:
    """Return a circle counter-clockwise from (0, 0), heading +x, sampled every dt."""
    v = speed
    w = v / radius
    t = [k * dt for k in range(n)]
    poses = [integrate_arc(0.0, 0.0, 0.0, v, w, tk) for tk in t]
    fields: dict[str, object] = dict(
        frame_ids=(FRAME,), stamp_ns=stamp_ns, x=tuple(p[0] for p in poses),
        y=tuple(p[1] for p in poses), theta=tuple(p[2] for p in poses),
        time_from_start=tuple(t), v=(v,) * n if twist else None,
        omega=(w,) * n if twist else None)
    fields.update(changes)
    return TrajectoryInput(**fields)  # type: ignore[arg-type]


def plan(inp: TrajectoryInput, now_ns: int = NOW) -> Segment:
    return plan_segment(inp, now_ns=now_ns, frame_id=FRAME, timing=TIMING)


# ---------------------------------------------------------------------------------------
# The timeline: joint_trajectory_controller's replacement rules.

def test_a_new_trajectory_replaces_the_current_one_from_its_start() -> None:
    timeline = Timeline()
    timeline.replace(line(0.0, 10.0))
    timeline.replace(line(4.0, 3.0, y0=5.0))
    assert [(s.start_ns, s.end_ns) for s in timeline.segments] == [(0, 4 * S), (4 * S, 7 * S)]
    assert timeline.sample(4 * S - 1).y == 0.0  # the first one, up to the switch
    assert timeline.sample(4 * S).y == 5.0 and timeline.sample(4 * S).x == 0.0
    assert timeline.sample(7 * S).x == pytest.approx(3.0)
    assert timeline.sample(7 * S + 1) is None and timeline.end_ns == 7 * S
    # A third one starting before the second: the second is dropped from its start on.
    timeline.replace(line(2.0, 1.0, y0=9.0))
    assert [(s.start_ns, s.end_ns) for s in timeline.segments] == [(0, 2 * S), (2 * S, 3 * S)]


def test_a_pause_between_trajectories_ends_the_path() -> None:
    timeline = Timeline()
    timeline.replace(line(0.0, 2.0))
    timeline.replace(line(5.0, 1.0, y0=1.0))
    assert timeline.sample(3 * S) is None
    stamp, poses = timeline.path(1 * S)
    assert stamp == 0 and poses[-1][0] == 2 * S  # the current stretch ends at 2 s
    stamp, poses = timeline.path(3 * S)  # in the pause: the next stretch
    assert stamp == 5 * S and poses[0][0] == 5 * S and poses[-1][0] == 6 * S


def test_contiguous_trajectories_make_one_path_ending_at_the_last() -> None:
    timeline = Timeline()
    timeline.replace(line(0.0, 10.0))
    timeline.replace(line(4.0, 3.0, y0=5.0))
    stamp, poses = timeline.path(0)
    assert stamp == 4 * S  # the newest trajectory's start
    stamps = [p[0] for p in poses]
    assert stamps == sorted(set(stamps)) and stamps[0] == 0 and stamps[-1] == 7 * S
    assert max(np.diff(stamps)) <= round(0.1 * S)
    assert poses[-1][1:3] == pytest.approx((3.0, 5.0))


def test_an_empty_trajectory_stops_the_timeline_at_its_stamp() -> None:
    timeline = Timeline()
    timeline.replace(line(0.0, 10.0))
    timeline.stop_at(3 * S)
    assert timeline.end_ns == 3 * S and timeline.sample(3 * S + 1) is None
    assert timeline.path(2 * S)[1][-1][0] == 3 * S
    timeline.stop_at(0)
    assert timeline.path(5 * S) == (0, [])  # nothing left: an empty path at the stop


def test_long_paths_are_capped() -> None:
    timeline = Timeline()
    timeline.replace(line(0.0, 10_000.0))
    _, poses = timeline.path(0, max_poses=500)
    assert len(poses) <= 500 and poses[-1][0] == 10_000 * S


# ---------------------------------------------------------------------------------------
# Validation and the spline.

def test_a_timed_trajectory_follows_the_circle_between_its_points() -> None:
    segment = plan(circle_input(stamp_ns=NOW))
    assert (segment.start_ns, segment.end_ns, segment.offset) == (NOW, NOW + 10 * S, 0.0)
    worst = 0.0
    for t in np.linspace(0.0, 10.0, 201):
        x, y, theta = integrate_arc(0.0, 0.0, 0.0, 1.0, 0.5, t)
        ref = segment.sample(NOW + round(t * S))
        worst = max(worst, math.hypot(ref.x - x, ref.y - y))
        assert ref.v == pytest.approx(1.0, abs=2e-3)
        assert ref.omega == pytest.approx(0.5, abs=2e-2)
    assert worst < 1e-4


def test_zero_stamp_means_now_and_time_from_start_offsets_the_start() -> None:
    inp = circle_input(time_from_start=tuple(2.0 + 0.5 * k for k in range(21)))
    segment = plan(inp)
    assert segment.start_ns == NOW + 2 * S and segment.end_ns == NOW + 12 * S


def test_a_trajectory_that_started_in_the_past_is_trimmed_to_now() -> None:
    segment = plan(circle_input(stamp_ns=NOW - 3 * S))
    assert segment.start_ns == NOW and segment.end_ns == NOW + 7 * S
    assert segment.offset == pytest.approx(3.0)
    ref = segment.sample(NOW)  # where the circle is after 3 s
    x, y, _ = integrate_arc(0.0, 0.0, 0.0, 1.0, 0.5, 3.0)
    assert (ref.x, ref.y) == pytest.approx((x, y), abs=1e-4)


def test_two_points_are_densified_along_their_twist() -> None:
    # A straight line at 0.8 m/s given by its two ends: cubic Hermite with the given twist is
    # the line itself, so the spline is exact.
    inp = TrajectoryInput(frame_ids=(FRAME,), stamp_ns=NOW, x=(1.0, 5.0), y=(2.0, 2.0),
                          theta=(0.0, 0.0), time_from_start=(0.0, 5.0), v=(0.8, 0.8),
                          omega=(0.0, 0.0))
    segment = plan(inp)
    for t in (0.0, 1.3, 2.5, 5.0):
        ref = segment.sample(NOW + round(t * S))
        assert (ref.x, ref.y, ref.theta, ref.v) == pytest.approx((1.0 + 0.8 * t, 2.0, 0.0, 0.8),
                                                                abs=1e-9)


@pytest.mark.parametrize('changes, reason', [
    ({'frame_ids': ('map',)}, "frame_id 'map' is not the odometry frame 'odom'"),
    ({'frame_ids': ('',)}, "frame_id '' is not the odometry frame 'odom'"),
    ({'time_from_start': (0.0, 0.5, 0.5) + tuple(0.5 * k for k in range(3, 21))},
     r'non-monotonic time_from_start: repeated at points 1 and 2 \(0.5 s, 0.5 s\)'),
    ({'time_from_start': (0.0, 1.0, 0.7) + tuple(0.5 * k for k in range(3, 21))},
     r'non-monotonic time_from_start: decreasing at points 1 and 2'),
    ({'x': (0.0, math.nan) + (1.0,) * 19}, 'x is not finite at point 1'),
    ({'omega': (0.5,) * 20 + (math.inf,)}, 'omega is not finite at point 20'),
    ({'x': (0.0,), 'y': (0.0,), 'theta': (0.0,), 'time_from_start': (0.0,), 'v': (1.0,),
      'omega': (0.0,)}, 'a trajectory needs at least 2 points, got 1'),
    ({'v': (2.0,) * 21}, r'v at t = 0 is 2 m/s but the path moves at 1 m/s'),
    ({'theta': (1.0,) * 21}, 'differs from the path direction'),
])
def test_bad_trajectories_are_refused_with_the_reason(changes: dict[str, object],
                                                      reason: str) -> None:
    with pytest.raises(TrajectoryError, match=reason):
        plan(circle_input(stamp_ns=NOW, **changes))


def test_a_trajectory_that_ends_in_the_past_is_refused() -> None:
    with pytest.raises(TrajectoryError, match=r'the trajectory ends in the past \(5.000 s ago\)'):
        plan(circle_input(stamp_ns=NOW - 15 * S))


# ---------------------------------------------------------------------------------------
# nav_msgs/Path: stamped, or timed by the trapezoid.

def path_input(n: int, spacing: float, stamps: tuple[int, ...] | None = None
               ) -> TrajectoryInput:
    return TrajectoryInput(frame_ids=(FRAME,), stamp_ns=0, x=tuple(k * spacing for k in range(n)),
                           y=(0.0,) * n, theta=(0.3,) * n,  # orientations are not used
                           pose_stamps_ns=stamps or (0,) * n, use_heading=False, kind='Path')


def test_an_untimed_path_is_timed_by_the_trapezoid() -> None:
    # 4 m: ramps of (0.5^2 - 0.05^2) / (2 * 0.5) = 0.2475 m each, taking 0.9 s each;
    # cruise 3.505 m at 0.5 m/s: 7.01 s. Total 8.81 s.
    segment = plan(path_input(41, 0.1))
    assert (segment.end_ns - segment.start_ns) * 1e-9 == pytest.approx(0.9 + 0.9 + 7.01)
    middle = segment.sample(segment.start_ns + round(4.4 * S))
    assert middle.v == pytest.approx(0.5, abs=1e-3) and middle.theta == pytest.approx(0.0)
    assert segment.sample(segment.start_ns).v == pytest.approx(0.05, abs=0.02)
    assert segment.start_ns == NOW


def test_trapezoid_times_solve_ds_dt_equals_the_speed_profile() -> None:
    length = 0.4  # shorter than the two ramps (0.495 m): the peak is sqrt(0.05^2 + 0.5 * 0.4)
    s = np.linspace(0.0, length, 2001)
    t = trapezoid_times(s, length, TIMING)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    speed = np.diff(s) / np.diff(t)
    mid = 0.5 * (s[1:] + s[:-1])
    expected = np.sqrt(0.05 ** 2 + 2 * 0.5 * np.minimum(mid, length - mid))
    assert np.max(np.abs(speed - expected)) < 2e-3
    assert t[-1] == pytest.approx(2 * (0.45 - 0.05) / 0.5)


def test_a_stamped_path_plays_at_its_stamps() -> None:
    stamps = tuple(NOW + 2 * S + k * S // 2 for k in range(9))  # 0.5 m every 0.5 s: 1 m/s
    segment = plan(path_input(9, 0.5, stamps))
    assert segment.start_ns == NOW + 2 * S and segment.end_ns == NOW + 6 * S
    assert segment.sample(NOW + 4 * S).x == pytest.approx(2.0)


def test_a_path_with_some_stamps_zero_is_refused() -> None:
    stamps = (0,) + tuple(NOW + k * S for k in range(1, 9))
    with pytest.raises(TrajectoryError, match='pose stamps: 1 of 9 are zero'):
        plan(path_input(9, 0.5, stamps))


# ---------------------------------------------------------------------------------------
# The manager: accepted, refused (the timeline stays), the start-jump warning.

def manager() -> TrajectoryManager:
    m = TrajectoryManager(FRAME, timing=TIMING, gains=Gains(0.5, 3.3))
    m.timeline.replace(line(0.0, 2000.0))
    return m


def test_a_refused_trajectory_leaves_the_timeline_as_it_was() -> None:
    m = manager()
    before = (list(m.timeline.segments), m.timeline.version)
    decision = m.receive(circle_input(frame_ids=('map',)), NOW)
    assert not decision.accepted
    assert decision.message == "refused trajectory 1: frame_id 'map' is not the odometry " \
        "frame 'odom' (no tf2 here: transform it before sending)"
    assert (m.timeline.segments, m.timeline.version) == before
    assert (m.received, m.accepted, m.refused) == (1, 0, 1)


def test_accepted_trajectories_and_the_start_jump_warning() -> None:
    m = manager()
    on_it = m.timeline.sample(NOW)
    assert on_it is not None
    # A circle starting where the current reference is: no warning.
    near = circle_input(stamp_ns=NOW, x=tuple(on_it.x + x for x in circle_input().x),
                        y=tuple(on_it.y + y for y in circle_input().y))
    robot = (on_it.x, on_it.y, on_it.theta)  # the robot is on the current reference
    decision = m.receive(near, NOW, robot)
    assert decision.accepted and decision.warning == ''
    assert decision.message.startswith('trajectory 1: 21 points, from t = 1000.000 to 1010.000')
    # One starting far away (instead of it: a blend onto it from the first would be
    # refused): accepted, with a warning naming (54).
    m = manager()
    far = m.receive(circle_input(stamp_ns=NOW + S), NOW, robot)
    assert far.accepted and '(54)' in far.warning and 'admissible region' in far.warning
    assert m.timeline.end_ns == NOW + 11 * S
    # An empty one stops it now.
    stop = m.receive(TrajectoryInput(frame_ids=(FRAME,), stamp_ns=0, x=(), y=(), theta=()),
                     NOW + 2 * S)
    assert stop.accepted and m.timeline.end_ns == NOW + 2 * S


def test_start_jump_is_silent_without_the_robot_pose() -> None:
    assert start_jump(None, plan(circle_input(stamp_ns=NOW)), Gains(0.5, 3.3)) == ('', '')


def test_path_timing_is_validated() -> None:
    from unicycle_tracking.core.errors import ConfigError

    with pytest.raises(ConfigError, match='trajectory.v_min .* is above trajectory.v_max'):
        PathTiming(v_max=0.1, v_min=0.2)
    with pytest.raises(ConfigError, match='trajectory.accel_max must be finite and > 0'):
        PathTiming(accel_max=0.0)


def test_a_malformed_message_is_counted_as_refused() -> None:
    m = manager()
    decision = m.refuse('point 1 has 2 transforms; one (the base) is expected')
    assert not decision.accepted and decision.message == \
        'refused trajectory 1: point 1 has 2 transforms; one (the base) is expected'
    assert (m.received, m.accepted, m.refused) == (1, 0, 1) and len(m.timeline) == 1
