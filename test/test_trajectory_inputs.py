"""Trajectory inputs: files for `send` (core.trajectory.files) and the message conversions.

The conversions are checked by round trips through the messages `send` builds, and the
refusals by malformed messages built by hand.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from unicycle_tracking.core.kinematics import integrate_arc
from unicycle_tracking.core.params.scenario import load_scenario
from unicycle_tracking.core.sim.pure import simulate_sampled
from unicycle_tracking.core.trajectory.files import TrajectoryFileError, load_samples
from unicycle_tracking.core.trajectory.timeline import TrajectoryError


def test_a_simulator_csv_gives_its_reference_or_the_robot(tmp_path: Path) -> None:
    sc = load_scenario('curvilinear', duration=1.0)
    result = simulate_sampled(sc.profile, sc.gains, sc.start, dt=0.1, duration=1.0)
    path = result.write_csv(tmp_path / 'sim.csv')
    reference = load_samples(path)
    assert reference.t == pytest.approx([0.1 * k for k in range(11)])
    assert reference.x == pytest.approx(list(result.x_r)) and reference.v == \
        pytest.approx(list(result.v_r))
    assert 'reference columns' in reference.source
    robot = load_samples(path, robot=True)
    assert robot.x == pytest.approx(list(result.x)) and robot.omega == \
        pytest.approx(list(result.omega))


def test_a_profile_csv_is_shifted_to_start_at_zero(tmp_path: Path) -> None:
    path = tmp_path / 'p.csv'
    path.write_text('# a comment\nt,x,y,theta\n5.0,0.0,0.0,0.0\n5.5,0.5,0.0,0.0\n')
    samples = load_samples(path)
    assert samples.t == [0.0, 0.5] and samples.v is None and samples.x == [0.0, 0.5]


def test_a_yaml_profile_is_sampled_with_its_derivatives(tmp_path: Path) -> None:
    path = tmp_path / 'c.yaml'
    path.write_text('/**:\n  ros__parameters:\n    duration: 1.0\n    dt: 0.25\n'
                    '    profile: {type: constant_twist, v: 2.0, omega: 0.5}\n')
    samples = load_samples(path)
    assert samples.t == [0.0, 0.25, 0.5, 0.75, 1.0]
    x, y, theta = integrate_arc(0.0, 0.0, 0.0, 2.0, 0.5, 0.75)
    assert (samples.x[3], samples.y[3], samples.theta[3]) == pytest.approx((x, y, theta))
    assert samples.v == [2.0] * 5 and samples.dv == [0.0] * 5
    assert load_samples(path, step=0.4).t == pytest.approx([0.0, 0.4, 0.8, 1.0])


@pytest.mark.parametrize('name, text, message', [
    ('a.txt', 't,x\n', r'expected a \.csv or a \.yaml file'),
    ('a.csv', '', 'the file is empty'),
    ('a.csv', 't,u,v\n0,1,2\n', 'the header must name t, x, y, theta'),
    ('a.csv', 't,x,y,theta\n0,1,2\n', r'a.csv:2: expected 4 fields, got 3'),
    ('a.csv', 't,x,y,theta\n0,1,2,zz\n', r"a.csv:2: theta = 'zz' is not a number"),
])
def test_bad_files(tmp_path: Path, name: str, text: str, message: str) -> None:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(TrajectoryFileError, match=message):
        load_samples(path)


def test_robot_columns_need_a_simulator_csv(tmp_path: Path) -> None:
    path = tmp_path / 'p.csv'
    path.write_text('t,x,y,theta\n0,0,0,0\n')
    with pytest.raises(TrajectoryFileError, match='--robot needs a simulator CSV'):
        load_samples(path, robot=True)


# -- messages (need the ROS message packages) -------------------------------------------------

def test_multidof_round_trip() -> None:
    pytest.importorskip('trajectory_msgs')
    from unicycle_tracking.ros.trajectory_msgs import multidof_input, multidof_message

    msg = multidof_message('odom', 123, [0.0, 0.5], [1.0, 2.0], [3.0, 4.0], [0.25, -2.0],
                           [1.0, 1.1], [0.1, 0.2], [0.0, 0.0], [0.0, 0.0])
    assert msg.joint_names == ['base_link'] and len(msg.points[1].accelerations) == 1
    inp = multidof_input(msg)
    assert (inp.frame_ids, inp.stamp_ns, inp.time_from_start) == (('odom',), 123, (0.0, 0.5))
    assert inp.x == (1.0, 2.0) and inp.theta == pytest.approx((0.25, -2.0))
    assert inp.v == (1.0, 1.1) and inp.omega == (0.1, 0.2) and inp.use_heading


def test_malformed_multidof_messages_are_refused() -> None:
    pytest.importorskip('trajectory_msgs')
    from geometry_msgs.msg import Transform, Twist

    from unicycle_tracking.ros.trajectory_msgs import multidof_input, multidof_message

    two = multidof_message('odom', 0, [0.0, 1.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0])
    two.points[1].transforms = [Transform(), Transform()]
    with pytest.raises(TrajectoryError, match='point 1 has 2 transforms; one'):
        multidof_input(two)
    tilted = multidof_message('odom', 0, [0.0, 1.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0])
    tilted.points[0].transforms[0].rotation.w = 2.0
    with pytest.raises(TrajectoryError, match=r'point 0: the rotation is not a unit quaternion'):
        multidof_input(tilted)
    partial = multidof_message('odom', 0, [0.0, 1.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0])
    partial.points[0].velocities = [Twist()]
    with pytest.raises(TrajectoryError, match='1 of 2 points have a velocity'):
        multidof_input(partial)


def test_path_round_trip_keeps_stamps_and_pose_frames() -> None:
    pytest.importorskip('nav_msgs')
    from unicycle_tracking.ros.trajectory_msgs import path_input, path_message

    msg = path_message('odom', 7, [(0, 0.0, 0.0, 0.0), (0, 1.0, 0.0, math.pi / 2)])
    msg.poses[1].header.frame_id = 'map'
    inp = path_input(msg)
    assert inp.frame_ids == ('odom', 'map') and inp.pose_stamps_ns == (0, 0)
    assert inp.theta == pytest.approx((0.0, math.pi / 2)) and not inp.use_heading


@pytest.mark.parametrize('frame', ['odom', 'od', 'odom_frame_x', ''])
@pytest.mark.parametrize('count', [0, 1, 2, 7])
def test_the_path_codec_matches_rclpys_serialisation(frame: str, count: int) -> None:
    # Every alignment phase: frames of 0 to 12 characters, 0 to 7 poses.
    pytest.importorskip('nav_msgs')
    from nav_msgs.msg import Path as PathMsg
    from rclpy.serialization import deserialize_message, serialize_message

    from unicycle_tracking.ros.path_codec import decode_path_span, encode_path
    from unicycle_tracking.ros.trajectory_msgs import path_message

    poses = [(10**9 * k + 7, 0.1 * k, -0.2 * k, 0.3 * k) for k in range(count)]
    expected = path_message(frame, 123_456_789_012, poses)
    data = encode_path(frame, 123_456_789_012, poses)
    # Padding bytes are unspecified in CDR (rclpy leaves them as they were), so compare
    # what the bytes mean, and their layout through the length.
    assert deserialize_message(data, PathMsg) == expected
    assert len(data) == len(serialize_message(expected))
    last = poses[-1][0] if poses else 123_456_789_012
    assert decode_path_span(serialize_message(expected)) == (123_456_789_012, count, last)
    with pytest.raises(ValueError):
        decode_path_span(data[:-8] if count else b'\x00\x00\x00\x00' + data[4:])


def test_a_truncated_path_is_a_value_error() -> None:
    from unicycle_tracking.ros.path_codec import decode_path_span, encode_path

    data = encode_path('odom', 5, [(1, 0.0, 0.0, 0.0), (2, 1.0, 0.0, 0.0)])
    for cut in (len(data) - 1, len(data) - 60, 20):
        with pytest.raises(ValueError, match='truncated'):
            decode_path_span(data[:cut])


def test_raw_trajectories_decode_as_rclpy_reads_them() -> None:
    # The generator decodes received trajectories' bytes on its worker (ros.trajectory_msgs
    # decode_*): the same TrajectoryInput as from rclpy's own deserialisation.
    from rclpy.serialization import serialize_message

    from unicycle_tracking.core.trajectory.timeline import TrajectoryError
    from unicycle_tracking.ros.trajectory_msgs import (
        decode_multidof, decode_path, multidof_input, multidof_message, path_input,
        path_message)

    rng = __import__('random').Random(7)
    for n in (0, 1, 7, 300):
        t = sorted(rng.uniform(0.0, 50.0) for _ in range(n))
        xs, ys, th = ([rng.uniform(-5, 5) for _ in range(n)] for _ in range(3))
        twist = [rng.uniform(-1, 1) for _ in range(n)]
        for kwargs in ({}, {'v': twist, 'omega': twist},
                       {'v': twist, 'omega': twist, 'dv': twist, 'domega': twist}):
            msg = multidof_message('odom', rng.randrange(10**12), t, xs, ys, th,
                                   **kwargs)  # type: ignore[arg-type]
            assert decode_multidof(serialize_message(msg)) == multidof_input(msg)
        stamps = [rng.randrange(10**12) for _ in range(n)]
        path = path_message('map', rng.randrange(10**12), list(zip(stamps, xs, ys, th)))
        assert decode_path(serialize_message(path)) == path_input(path)
    data = serialize_message(multidof_message('odom', 0, [0.0, 1.0], [0, 1], [0, 0], [0, 0]))
    with pytest.raises(TrajectoryError, match='malformed MultiDOFJointTrajectory: .*truncated'):
        decode_multidof(data[:-12])
