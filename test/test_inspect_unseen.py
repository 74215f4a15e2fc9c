"""`inspect` on bags this stack did not record: bad values, unset stamps, other clocks, gaps.

Each bag holds one simulated run (simulate_sampled) written message by message, then damaged
in one way. The expectation is the same run's clean bag: inspect must skip exactly the
damaged messages, say so, and give the clean bag's numbers for the rest; or refuse the bag
with a message that names the cause.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, NamedTuple

import numpy as np
import pytest

from helpers.messages import (
    T, TS, header as _header, odometry as _odometry, pose as _pose, time_msg as _time,
    vector3 as _vec)

from unicycle_tracking.analysis.inspection import InspectError, inspect_bag
from unicycle_tracking.bag import BagWriter
from unicycle_tracking.cli import main
from unicycle_tracking.core.params.scenario import load_scenario
from unicycle_tracking.core.sim.pure import SimResult, step_time_ns

SCENARIO = 'curvilinear'
DURATION = 12.0
DT_NS = 10_000_000
GAINS = ('--k-e', '0.5', '--k-mu', '3.3')
WALL_NS = 1_765_000_000_000_000_000  # the recorder's clock in wall time (2025-12)


class Record(NamedTuple):
    topic: str
    msgtype: str
    log_ns: int
    msg: Any  # a message object, or raw CDR bytes


def records(result: SimResult, *, twist_cmd: bool = False) -> list[Record]:
    """Return the run as a real robot's bag would hold it: log time = stamp, command 2 ms on."""
    sc = load_scenario(SCENARIO)
    out = []
    for k in range(len(result.t)):
        ns = step_time_ns(k, 0.01)
        ref = sc.profile.sample(result.t[k])
        out.append(Record('/reference', 'nav_msgs/msg/Odometry', ns, _odometry(
            ns, result.x_r[k], result.y_r[k], result.theta_r[k], result.v_r[k],
            result.omega_r[k])))
        out.append(Record('/reference/accel', 'geometry_msgs/msg/AccelStamped', ns,
                          T['geometry_msgs/msg/AccelStamped'](
                              header=_header(ns), accel=T['geometry_msgs/msg/Accel'](
                                  linear=_vec(ref.dv), angular=_vec(z=ref.domega)))))
        out.append(Record('/odom', 'nav_msgs/msg/Odometry', ns, _odometry(
            ns, result.x[k], result.y[k], result.theta[k], result.v[k], result.omega[k])))
        twist = T['geometry_msgs/msg/Twist'](linear=_vec(result.v[k]),
                                             angular=_vec(z=result.omega[k]))
        if twist_cmd:
            out.append(Record('/cmd_vel', 'geometry_msgs/msg/Twist', ns + 2_000_000, twist))
        else:
            out.append(Record('/cmd_vel', 'geometry_msgs/msg/TwistStamped', ns + 2_000_000,
                              T['geometry_msgs/msg/TwistStamped'](header=_header(ns),
                                                                  twist=twist)))
    return out


def write(path: Path, recs: list[Record]) -> Path:
    with BagWriter(path) as bag:
        for topic, msgtype in dict.fromkeys((r.topic, r.msgtype) for r in recs):
            bag.add_topic(topic, msgtype)
        for r in sorted(recs, key=lambda r: r.log_ns):
            data = r.msg if isinstance(r.msg, bytes) else bytes(TS.serialize_cdr(r.msg, r.msgtype))
            bag.write(r.topic, r.log_ns, data)
    return path


def damaged(recs: list[Record], topic: str, every: int,
            change: Callable[[Record], Record | None]) -> tuple[list[Record], int]:
    """Apply change to every `every`-th message of topic; return the records and the count."""
    out, seen, hit = [], 0, 0
    for r in recs:
        if r.topic == topic:
            seen += 1
            if seen % every == 0:
                hit += 1
                new = change(r)
                if new is not None:
                    out.append(new)
                continue
        out.append(r)
    return out, hit


def inspected(bag: Path) -> dict[str, Any]:
    return inspect_bag(bag, k_e=0.5, k_mu=3.3).as_dict()


@pytest.fixture(scope='module')
def clean(tmp_path_factory: pytest.TempPathFactory, sim: SimResult) -> dict[str, Any]:
    return inspected(write(tmp_path_factory.mktemp('clean') / 'bag', records(sim)))


def _set_ref_x(value: float) -> Callable[[Record], Record]:
    def change(r: Record) -> Record:
        r.msg.pose.pose.position.x = value
        return r
    return change


@pytest.mark.parametrize('value', [math.nan, math.inf])
def test_non_finite_reference_samples_are_skipped_and_counted(
        tmp_path: Path, sim: SimResult, clean: dict[str, Any], value: float,
        capsys: pytest.CaptureFixture[str]) -> None:
    recs, hit = damaged(records(sim), '/reference', 100, _set_ref_x(value))
    bag = write(tmp_path / 'bag', recs)
    data = inspected(bag)
    # Their odometry is inside the trajectory: tracked against the neighbours' interpolation.
    assert data['tracking']['samples'] == clean['tracking']['samples']
    assert data['tracking']['max_e'] == pytest.approx(clean['tracking']['max_e'], abs=1e-9)
    assert data['tracking']['iae'] == pytest.approx(clean['tracking']['iae'], rel=1e-4)
    assert data['bounds']['within_s'] is True and data['bounds']['d_positive'] is True
    assert data['envelope_source'] == clean['envelope_source']
    assert f'/reference: {hit} messages skipped (non-finite sample)' in data['warnings']
    # The table prints (it crashed on a null violation value before).
    assert main(['inspect', str(bag), *GAINS]) == 0
    assert 'non-finite sample' in capsys.readouterr().out


def test_invalid_odometry_orientation_and_bad_commands_are_counted(
        tmp_path: Path, sim: SimResult, clean: dict[str, Any]) -> None:
    def zero_quaternion(r: Record) -> Record:
        r.msg.pose.pose.orientation = T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0,
                                                                        w=0.0)
        return r

    def nan_command(r: Record) -> Record:
        r.msg.twist.linear.x = math.nan
        return r

    recs, quats = damaged(records(sim), '/odom', 50, zero_quaternion)
    recs, cmds = damaged(recs, '/cmd_vel', 70, nan_command)
    data = inspected(write(tmp_path / 'bag', recs))
    assert data['tracking']['samples'] == clean['tracking']['samples'] - quats
    warnings = data['warnings']
    assert f'/odom: {quats} messages skipped (orientation not a unit quaternion)' in warnings
    assert f'/cmd_vel: {cmds} messages skipped (non-finite command)' in warnings
    # A NaN command leaves the command metrics intact: peak v is the clean one (the
    # skipped commands' odometry samples take the next command, as an unanswered one does).
    assert data['tracking']['peak_v'] == pytest.approx(clean['tracking']['peak_v'], abs=1e-9)
    assert math.isfinite(data['tracking']['effort'])


def test_an_undecodable_message_is_skipped_not_the_whole_bag(
        tmp_path: Path, sim: SimResult, clean: dict[str, Any]) -> None:
    def truncate(r: Record) -> Record:
        return r._replace(msg=bytes(TS.serialize_cdr(r.msg, r.msgtype))[:40])

    recs, hit = damaged(records(sim), '/odom', 400, truncate)
    data = inspected(write(tmp_path / 'bag', recs))
    assert hit == 3
    assert data['tracking']['samples'] == clean['tracking']['samples'] - hit
    assert '/odom: 3 messages skipped (undecodable)' in data['warnings']


def test_a_needed_topic_of_another_type_is_named_with_the_flag(tmp_path: Path,
                                                               sim: SimResult) -> None:
    def as_pose(r: Record) -> Record:
        return r._replace(msgtype='geometry_msgs/msg/PoseStamped',
                          msg=T['geometry_msgs/msg/PoseStamped'](header=r.msg.header,
                                                                 pose=r.msg.pose.pose))

    recs = [as_pose(r) if r.topic == '/reference' else r for r in records(sim)]
    with pytest.raises(InspectError) as info:
        inspected(write(tmp_path / 'bag', recs))
    assert '/reference is geometry_msgs/msg/PoseStamped; inspect needs ' \
           'nav_msgs/msg/Odometry there (choose another topic with --reference-topic)' \
           in str(info.value)


@pytest.mark.parametrize('topics', [('/odom',), ('/odom', '/reference', '/reference/accel',
                                                 '/cmd_vel')])
def test_unset_header_stamps_are_refused(tmp_path: Path, sim: SimResult,
                                         topics: tuple[str, ...]) -> None:
    def unstamped(r: Record) -> Record:
        if r.topic in topics and hasattr(r.msg, 'header'):
            r.msg.header.stamp = _time(0)
        return r

    recs = [unstamped(r) for r in records(sim)]
    with pytest.raises(InspectError) as info:
        inspected(write(tmp_path / 'bag', recs))
    count = len(sim.t)
    assert f'the {count} messages on /odom all carry the stamp 0 s: their header stamps ' \
           'are not set' in str(info.value)


def test_an_unstamped_twist_is_placed_by_its_receipt_on_the_odometrys_clock(
        tmp_path: Path, sim: SimResult, clean: dict[str, Any]) -> None:
    """Sim-time stamps, wall-clock receipts (ros2 bag record beside Gazebo), Twist commands."""
    recs = [r._replace(log_ns=r.log_ns + WALL_NS) for r in records(sim, twist_cmd=True)]
    data = inspected(write(tmp_path / 'bag', recs))
    tr, ref = data['tracking'], clean['tracking']
    for key in ('samples', 'peak_v', 'peak_omega', 'effort', 'max_e'):
        assert tr[key] == pytest.approx(ref[key], rel=1e-9), key
    latency = data['health']['latency_s']
    assert latency['p50'] == pytest.approx(0.002, abs=1e-6)  # the 2 ms written above
    assert latency['max'] == pytest.approx(0.002, abs=1e-6)
    assert any('unstamped Twist' in w for w in data['warnings'])


def test_odometry_in_a_reference_gap_is_not_tracked(tmp_path: Path, sim: SimResult,
                                                    clean: dict[str, Any]) -> None:
    """4 s without reference (a stalled generator): no interpolation across it."""
    gap = (8_000_000_000, 12_000_000_000)  # exclusive: samples at 8 s and 12 s stay
    recs = [r for r in records(sim)
            if not (r.topic.startswith('/reference') and gap[0] < r.log_ns < gap[1])]
    data = inspected(write(tmp_path / 'bag', recs))
    inside = sum(1 for t in sim.t if gap[0] < round(t * 1e9) < gap[1])
    assert inside == 399
    assert data['health']['missing_reference'] == inside
    assert data['tracking']['samples'] == clean['tracking']['samples'] - inside
    assert f'{inside} odometry samples inside the trajectory had no reference at their ' \
           'stamp and were skipped' in data['warnings']
    # A short gap (a lost sample or two, 30 ms) is still interpolated across.
    short = [r for r in records(sim) if not (r.topic.startswith('/reference')
                                             and 5_000_000_000 < r.log_ns < 5_030_000_000)]
    assert inspected(write(tmp_path / 'short', short))['health']['missing_reference'] == 0


def test_repeated_odometry_stamps_are_said_outside_lockstep(tmp_path: Path, sim: SimResult,
                                                            clean: dict[str, Any]) -> None:
    recs = records(sim)
    recs += [r._replace(log_ns=r.log_ns + 1) for r in recs if r.topic == '/odom']
    data = inspected(write(tmp_path / 'bag', recs))
    assert data['tracking']['samples'] == clean['tracking']['samples']
    n = len(sim.t)
    assert f'{n} of {2 * n} odometry messages repeat an earlier stamp and were skipped ' \
           '(is the odometry stamped per message?)' in data['warnings']


def test_a_simulators_clock_does_not_make_a_bag_lockstep(tmp_path: Path,
                                                         sim: SimResult) -> None:
    """Gazebo's /clock at 1 kHz beside 100 Hz odometry: mode unknown, not lockstep."""
    clock = [Record('/clock', 'rosgraph_msgs/msg/Clock', ns, T['rosgraph_msgs/msg/Clock'](
        clock=_time(ns))) for ns in range(0, round(DURATION * 1e9) + 1, 1_000_000)]
    data = inspected(write(tmp_path / 'gazebo', records(sim) + clock))
    assert data['mode'] is None
    per_step = [Record('/clock', 'rosgraph_msgs/msg/Clock', step_time_ns(k, 0.01),
                       T['rosgraph_msgs/msg/Clock'](clock=_time(step_time_ns(k, 0.01))))
                for k in range(len(sim.t))]
    assert inspected(write(tmp_path / 'lockstep', records(sim) + per_step))['mode'] == 'lockstep'


def test_stamps_on_two_clocks_name_both_spans(tmp_path: Path, sim: SimResult) -> None:
    recs = [r._replace(msg=_restamped(r.msg, WALL_NS)) if r.topic == '/odom' else r
            for r in records(sim)]
    with pytest.raises(InspectError) as info:
        inspected(write(tmp_path / 'bag', recs))
    message = str(info.value)
    assert 'no odometry sample has a reference at its stamp (odometry stamped ' \
           '1765000000.000 to 1765000012.000 s, the reference 0.000 to 12.000 s: are both ' \
           'stamped on the same clock?)' in message


def _restamped(msg: Any, offset_ns: int) -> Any:
    stamp = msg.header.stamp
    msg.header.stamp = _time(stamp.sec * 1_000_000_000 + stamp.nanosec + offset_ns)
    return msg


def test_a_missing_topic_names_the_flag(tmp_path: Path, sim: SimResult) -> None:
    recs = [r._replace(topic='/planner/ref') if r.topic == '/reference' else r
            for r in records(sim)]
    with pytest.raises(InspectError, match=r'the bag has no /reference topic \(it has: .*'
                                           r'/planner/ref.*; name the topic with '
                                           r'--reference-topic\)'):
        inspect_bag(write(tmp_path / 'bag', recs), k_e=0.5, k_mu=3.3)


# -- storage: what rosbag2 writes besides plain MCAP --------------------------------------

def write_rosbag2(path: Path, recs: list[Record], *, storage: str = 'mcap',
                  compressed: bool = False, custom: tuple[str, str] | None = None) -> Path:
    """Write the records with rosbags' own rosbag2 Writer (as `ros2 bag record` would).

    custom: (definition, RIHS01 hash) of an extra topic /wheel_ticks of a custom type, with
    three messages of raw bytes.
    """
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    if compressed:  # --compression-mode file --compression-format zstd
        writer.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
    with writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=TS)
                 for topic, msgtype in dict.fromkeys((r.topic, r.msgtype) for r in recs)}
        for r in sorted(recs, key=lambda r: r.log_ns):
            writer.write(conns[r.topic], r.log_ns, bytes(TS.serialize_cdr(r.msg, r.msgtype)))
        if custom is not None:
            ticks = writer.add_connection('/wheel_ticks', 'my_robot_msgs/msg/WheelTicks',
                                          msgdef=custom[0], rihs01=custom[1])
            for k in range(3):
                writer.write(ticks, k * 1_000_000_000, b'\x00\x01\x00\x00' + bytes(8))
    return path


@pytest.mark.parametrize('definition, digest', [
    # A definition whose hash is not the one recorded (the publisher's package version
    # differed from the recording host's), and one that does not parse.
    ('int32 left\nint32 right\n', 'RIHS01_' + 'ab' * 32),
    ('int32 left\nthis is not a field\n', 'RIHS01_' + 'ab' * 32),
])
def test_a_topic_of_a_custom_type_the_bag_cannot_describe_does_not_refuse_the_bag(
        tmp_path: Path, sim: SimResult, clean: dict[str, Any], definition: str,
        digest: str) -> None:
    bag = write_rosbag2(tmp_path / 'bag', records(sim), custom=(definition, digest))
    data = inspected(bag)
    assert data['tracking']['samples'] == clean['tracking']['samples']
    assert data['tracking']['iae'] == pytest.approx(clean['tracking']['iae'], rel=1e-12)
    (note,) = [w for w in data['warnings'] if 'message definitions' in w]
    assert note.endswith('read with the standard ROS 2 Jazzy types; not read: '
                         '/wheel_ticks (my_robot_msgs/msg/WheelTicks)')


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_file_compressed_bag_is_read(tmp_path: Path, sim: SimResult, clean: dict[str, Any],
                                       storage: str) -> None:
    bag = write_rosbag2(tmp_path / 'bag', records(sim), storage=storage, compressed=True)
    (file,) = [p for p in bag.iterdir() if p.name != 'metadata.yaml']
    assert file.name.endswith('.zstd')
    for path in (bag, file):  # the folder, or the bag's file
        data = inspected(path)
        assert data['tracking']['samples'] == clean['tracking']['samples']
        assert data['tracking']['iae'] == pytest.approx(clean['tracking']['iae'], rel=1e-12)


def test_an_sqlite_bags_file_is_read_as_its_folder(tmp_path: Path, sim: SimResult,
                                                   clean: dict[str, Any]) -> None:
    bag = write_rosbag2(tmp_path / 'bag', records(sim), storage='sqlite3', compressed=False)
    (db3,) = bag.glob('*.db3')
    assert inspected(db3)['tracking']['samples'] == clean['tracking']['samples']


def test_a_finished_mcap_without_statistics_is_not_called_unfinished(
        tmp_path: Path, sim: SimResult, clean: dict[str, Any]) -> None:
    """Another writer may leave the summary's statistics out; the file still ends finished."""
    from mcap.reader import make_reader
    from mcap.writer import Writer as McapWriter

    bag = write(tmp_path / 'bag', records(sim))
    (file,) = bag.glob('*.mcap')
    plain = file.with_suffix('.tmp')
    with file.open('rb') as src, plain.open('wb') as dst:
        reader, out = make_reader(src), McapWriter(dst, use_statistics=False)
        out.start(profile='ros2', library='test')
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages():
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = out.register_schema(schema.name, schema.encoding,
                                                         schema.data)
            if channel.id not in channels:
                channels[channel.id] = out.register_channel(
                    channel.topic, channel.message_encoding, schemas.get(channel.schema_id, 0),
                    channel.metadata)
            out.add_message(channels[channel.id], message.log_time, message.data,
                            message.publish_time)
        out.finish()
    plain.replace(file)
    with file.open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is None
    assert inspected(bag)['tracking']['samples'] == clean['tracking']['samples']


# -- an anchored run (anchor_to_robot: the controller moves the reference onto the robot) --

def _diagnostics(ns: int, values: dict[str, str]) -> Record:
    status = T['diagnostic_msgs/msg/DiagnosticStatus'](
        level=0, name='tracking_controller: bound monitor', message='OK',
        hardware_id='unicycle_tracking',
        values=[T['diagnostic_msgs/msg/KeyValue'](key=k, value=v) for k, v in values.items()])
    return Record('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', ns,
                  T['diagnostic_msgs/msg/DiagnosticArray'](header=_header(ns), status=[status]))


def test_an_anchored_run_is_measured_against_the_reference_the_controller_tracked(
        tmp_path: Path, sim: SimResult, clean: dict[str, Any]) -> None:
    """The robot far from the origin: the bag's /reference is the unanchored one."""
    from unicycle_tracking.core.controller.tracking import TrackingCore
    from unicycle_tracking.core.geometry import anchored_pose
    from unicycle_tracking.core.reference.envelope import Envelope

    # The controller's own anchor: the first reference sample onto the robot's pose.
    core = TrackingCore(load_scenario(SCENARIO).gains, Envelope(1.0, 2.0, 1.0))
    core.request_anchor()
    robot = (100.0, -50.0, 3.0)
    half = robot[2] / 2.0
    assert core.accept_odometry(0, robot[0], robot[1], (0.0, 0.0, math.sin(half),
                                                        math.cos(half))) == ''
    x_r, y_r, theta_r = sim.x_r[0], sim.y_r[0], sim.theta_r[0]
    assert core.accept_reference_pose(0, x_r, y_r, (0.0, 0.0, math.sin(theta_r / 2),
                                                    math.cos(theta_r / 2)), 1.0, 0.0) == ''
    values = core.status().values
    assert core.anchor is not None and values['anchor_stamp'] == '0'
    assert values['anchor_until'] == '-1'

    def moved(r: Record) -> Record:  # the robot as it drove: the run, under the anchor
        if r.topic == '/odom':
            p = r.msg.pose.pose
            theta = 2.0 * math.atan2(p.orientation.z, p.orientation.w)
            x, y, th = anchored_pose(core.anchor, p.position.x, p.position.y, theta)
            r.msg.pose.pose = _pose(x, y, th)
        return r

    recs = [moved(r) for r in records(sim)]
    unanchored = inspected(write(tmp_path / 'plain', recs))
    assert unanchored['tracking']['max_e'] > 100.0  # what inspect said before
    recs.append(_diagnostics(500_000_000, values))
    data = inspected(write(tmp_path / 'anchored', recs))
    for key in ('samples', 'max_e', 'iae', 'settle_5cm', 'settle_1cm', 'max_mu', 'min_D'):
        assert data['tracking'][key] == pytest.approx(clean['tracking'][key], abs=1e-6), key
    assert any('anchored to the robot (1 anchor on /diagnostics)' in w
               for w in data['warnings'])


# -- what the controller reported, and commands that did not drive the robot --------------

def test_the_controllers_odometry_drops_and_errors_are_warnings(tmp_path: Path, sim: SimResult
                                                                ) -> None:
    """A base whose clock is 0.3 s ahead: the controller dropped odometry and stopped."""
    recs = records(sim) + [
        _diagnostics(3_000_000_000, {'dropped': '659', 'dropped_odom:future': '659'}),
        _diagnostics_error(4_000_000_000, 'odometry stale: none fresh for 0.27 s > '
                                          'odom_timeout = 0.25 s; commanding zero'),
        _diagnostics_error(5_000_000_000, 'odometry stale: none fresh for 1.27 s > '
                                          'odom_timeout = 0.25 s; commanding zero')]
    warnings = inspected(write(tmp_path / 'bag', recs))['warnings']
    assert 'the controller dropped 659 /odom messages: stamped more than odom_timeout ahead ' \
           "of the controller's clock: check the clocks (chrony)" in warnings
    # One warning per kind of error, the first: not one per diagnostics message.
    assert [w for w in warnings if 'ERROR' in w] == [
        'the controller reported ERROR at t = 4.00 s: odometry stale: none fresh for 0.27 s '
        '> odom_timeout = 0.25 s; commanding zero']


def _diagnostics_error(ns: int, message: str) -> Record:
    record = _diagnostics(ns, {})
    status = record.msg.status[0]
    status.level, status.message = 2, message
    return record


def _zero_commands(r: Record) -> Record:
    if r.topic == '/cmd_vel':
        r.msg.twist.linear.x = r.msg.twist.angular.z = 0.0
    return r


def test_commands_that_never_drove_the_robot_are_said(tmp_path: Path, sim: SimResult) -> None:
    zeros = [_zero_commands(r) for r in records(sim)]
    assert 'every command on /cmd_vel was zero: the robot was not driven (was its odometry ' \
           'dropped, or stale? see above)' in inspected(write(tmp_path / 'zero', zeros))[
               'warnings']

    def parked(r: Record) -> Record:  # a base that ignores its commands
        if r.topic == '/odom':
            r.msg.pose.pose = _pose(sim.x[0], sim.y[0], sim.theta[0])
        return r

    data = inspected(write(tmp_path / 'parked', [parked(r) for r in records(sim)]))
    (warning,) = [w for w in data['warnings'] if 'the robot moved' in w]
    commanded = float(np.sum(np.abs(sim.v[:-1]) * np.diff(sim.t)))
    assert warning == f'the robot moved 0.000 m while commanded {commanded:.3f} m: does the ' \
                      'base receive /cmd_vel (its type, its remap)?'
    clean = inspected(write(tmp_path / 'clean', records(sim)))['warnings']
    assert not any('the robot moved' in w or 'every command' in w for w in clean)


def test_a_run_stopped_before_the_reference_ended_is_not_a_missing_stop(
        tmp_path: Path, sim: SimResult) -> None:
    """Ctrl-C at 8 s: the last command is the controller's exit zero; the rest went on."""
    stop = 8_000_000_000
    recs = [r for r in records(sim) if not (r.topic == '/cmd_vel' and r.log_ns > stop)]
    last = max(i for i, r in enumerate(recs) if r.topic == '/cmd_vel')
    recs[last] = _zero_commands(recs[last])
    end = step_time_ns(len(sim.t) - 1, 0.01)
    recs += [Record('/odom', 'nav_msgs/msg/Odometry', ns, _odometry(
        ns, sim.x[-1], sim.y[-1], sim.theta[-1], 0.0, 0.0))
        for ns in range(end + DT_NS, end + 50 * DT_NS, DT_NS)]
    data = inspected(write(tmp_path / 'bag', recs))
    assert data['end']['odom_after_end'] == 49
    assert not any('no zero command after the reference ended' in w for w in data['warnings'])
    assert data['end']['stopped_before_end_t'] == pytest.approx(7.99, abs=1e-9)
    # A run that went to its end: the exit zero is stamped like the last step, not before.
    whole = records(sim)
    last_cmd = max(i for i, r in enumerate(whole) if r.topic == '/cmd_vel')
    whole.append(_zero_commands(records(sim)[last_cmd])._replace(
        log_ns=whole[last_cmd].log_ns + 1))
    assert inspected(write(tmp_path / 'whole', whole))['end']['stopped_before_end_t'] is None
    # Without the zero, the same bag is a robot that was not stopped.
    recs[last] = records(sim)[last]
    assert recs[last].topic == '/cmd_vel'
    data = inspected(write(tmp_path / 'driving', recs))
    assert any('no zero command after the reference ended' in w for w in data['warnings'])


def test_the_end_is_the_announced_one_when_the_bag_has_the_reference_path(
        tmp_path: Path, sim: SimResult) -> None:
    """The controller stops at reference_path's last pose; the last sample came 20 ms before.

    The command answering the odometry just before the end, stamped after the last sample
    but before the announced end, is not a command 'after the end'.
    """
    recs = [r for r in records(sim) if not (r.topic.startswith('/reference')
                                            and r.log_ns > 11_980_000_000)]
    end_ns = 12_000_000_000
    pose = T['geometry_msgs/msg/PoseStamped'](header=_header(end_ns), pose=_pose(0, 0, 0))
    recs.append(Record('/reference_path', 'nav_msgs/msg/Path', 0, T['nav_msgs/msg/Path'](
        header=_header(0), poses=[pose])))
    data = inspected(write(tmp_path / 'bag', recs))
    assert data['end']['reference_end_t'] == pytest.approx(12.0)
    assert data['end']['driving_after_end'] == 0
    without = [r for r in recs if r.topic != '/reference_path']
    end = inspected(write(tmp_path / 'without', without))['end']
    assert end['reference_end_t'] == pytest.approx(11.98)  # the last sample


def test_an_unstamped_twist_answers_the_latest_odometry_even_when_receipts_lag(
        tmp_path: Path, sim: SimResult, clean: dict[str, Any]) -> None:
    """A lockstep recorder on the sim clock logs odometry k at t(k-1) and its command at t(k).

    Adding the receipt gap to the odometry's stamp would place command k at t(k+1).
    """
    # Logged on a clock one step behind for odometry k (at t(k-1) + 10 ms shift), command k
    # at t(k) + 10 ms, like odometry k+1, after which it still comes (it caused it).
    shift = {'/odom': 0, '/cmd_vel': 8_000_000}
    recs = [r._replace(log_ns=r.log_ns + shift.get(r.topic, 10_000_000))
            for r in records(sim, twist_cmd=True)]
    data = inspected(write(tmp_path / 'bag', recs))
    for key in ('samples', 'peak_v', 'peak_omega', 'effort'):
        assert data['tracking'][key] == pytest.approx(clean['tracking'][key], rel=1e-12), key


def test_a_duration_off_the_step_grid_is_not_a_stop_before_the_end(tmp_path: Path,
                                                                   sim: SimResult) -> None:
    """reference_path ends at the duration (12.005 s); the last step and its zero at 12 s."""
    recs = records(sim)
    last_cmd = max(i for i, r in enumerate(recs) if r.topic == '/cmd_vel')
    recs.append(_zero_commands(records(sim)[last_cmd])._replace(
        log_ns=recs[last_cmd].log_ns + 1))
    pose = T['geometry_msgs/msg/PoseStamped'](header=_header(12_005_000_000),
                                             pose=_pose(0, 0, 0))
    recs.append(Record('/reference_path', 'nav_msgs/msg/Path', 0, T['nav_msgs/msg/Path'](
        header=_header(0), poses=[pose])))
    end = inspected(write(tmp_path / 'bag', recs))['end']
    assert end['reference_end_t'] == pytest.approx(12.005)
    assert end['stopped_before_end_t'] is None
