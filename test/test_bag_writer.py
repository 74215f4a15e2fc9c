"""BagWriter: bags that rosbags and mcap read back, with rosbag2 Jazzy's metadata and schemas."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Message
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbag2Reader
import yaml

from unicycle_tracking.bag import (
    BagExistsError,
    BagWriter,
    BagWriterClosedError,
    DuplicateTopicError,
    InvalidQosError,
    InvalidTopicError,
    UnknownMessageTypeError,
    UnknownTopicError,
    qos_profile,
    read_counts,
    read_metadata,
)
from unicycle_tracking.bag.schemas import dump_qos_profiles, dump_yaml, jazzy_typestore

TS = jazzy_typestore()
T = TS.types

TOPICS = {
    '/odom': 'nav_msgs/msg/Odometry',
    '/cmd_vel': 'geometry_msgs/msg/TwistStamped',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
COUNTS = {'/odom': 50, '/cmd_vel': 40, '/clock': 100, '/diagnostics': 5}
T0 = 1_700_000_000_000_000_000


def stamp(ns: int) -> Any:
    return T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)


def header(ns: int) -> Any:
    return T['std_msgs/msg/Header'](stamp=stamp(ns), frame_id='odom')


def vector(x: float, y: float = 0.0, z: float = 0.0) -> Any:
    return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)


def twist(v: float, w: float) -> Any:
    return T['geometry_msgs/msg/Twist'](linear=vector(v), angular=vector(0.0, 0.0, w))


def make(topic: str, i: int, ns: int) -> Any:
    if topic == '/odom':
        pose = T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=0.01 * i, y=-0.02 * i, z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
        return T['nav_msgs/msg/Odometry'](
            header=header(ns), child_frame_id='base_link',
            pose=T['geometry_msgs/msg/PoseWithCovariance'](
                pose=pose, covariance=np.full(36, float(i))),
            twist=T['geometry_msgs/msg/TwistWithCovariance'](
                twist=twist(0.5, 0.1 * i), covariance=np.zeros(36)))
    if topic == '/cmd_vel':
        return T['geometry_msgs/msg/TwistStamped'](header=header(ns), twist=twist(0.3, -0.1 * i))
    if topic == '/clock':
        return T['rosgraph_msgs/msg/Clock'](clock=stamp(ns))
    status = T['diagnostic_msgs/msg/DiagnosticStatus'](
        level=b'\x01'[0], name='tracking', message=f'step {i}', hardware_id='sim',
        values=[T['diagnostic_msgs/msg/KeyValue'](key='error', value=str(0.5 / (i + 1)))])
    return T['diagnostic_msgs/msg/DiagnosticArray'](header=header(ns), status=[status])


def schedule() -> list[tuple[int, str, int]]:
    """Return (time, topic, index) for every message, interleaved in time order."""
    events = []
    for topic, count in COUNTS.items():
        period = 1_000_000_000 // count
        events += [(T0 + i * period + len(topic), topic, i) for i in range(count)]
    return sorted(events)


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp('bags') / 'run'
    with BagWriter(path, custom_data={'scenario': 'curvilinear'}) as writer:
        for topic, msgtype in TOPICS.items():
            writer.add_topic(topic, msgtype, offered_qos_profiles=[qos_profile(depth=10)])
        for ns, topic, i in schedule():
            data = TS.serialize_cdr(make(topic, i, ns), TOPICS[topic])
            writer.write(topic, ns, bytes(data))
        assert writer.counts == COUNTS
    assert writer.closed
    return path


def test_layout_and_counts(bag: Path) -> None:
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'run_0.mcap']
    assert read_counts(bag) == COUNTS


def test_rosbags_anyreader_uses_only_the_bag_definitions(bag: Path) -> None:
    events = schedule()
    with AnyReader([bag]) as reader:  # no default typestore: types come from the bag
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
        assert {c.topic: c.msgcount for c in reader.connections} == COUNTS
        seen = []
        for connection, timestamp, raw in reader.messages():
            msg: Any = reader.deserialize(raw, connection.msgtype)
            seen.append((timestamp, connection.topic))
            if connection.topic == '/diagnostics':
                assert msg.status[0].name == 'tracking'
                assert msg.status[0].values[0].key == 'error'
            elif connection.topic == '/odom':
                assert msg.child_frame_id == 'base_link'
                assert msg.pose.covariance.shape == (36,)
            elif connection.topic == '/clock':
                assert msg.clock.sec * 10**9 + msg.clock.nanosec == timestamp
    assert seen == [(ns, topic) for ns, topic, _ in events]


def test_rosbags_rosbag2_reader_and_qos(bag: Path) -> None:
    with Rosbag2Reader(bag) as reader:
        assert reader.message_count == sum(COUNTS.values())
        assert reader.ros_distro == 'jazzy'
        assert not reader.compression_mode
        for connection in reader.connections:
            qos = connection.ext.offered_qos_profiles
            assert len(qos) == 1 and qos[0].depth == 10
            assert qos[0].reliability.name == 'RELIABLE'
            assert connection.digest.startswith('RIHS01_')


def test_metadata_yaml_is_rosbag2_jazzy(bag: Path) -> None:
    text = (bag / 'metadata.yaml').read_text()
    assert text.startswith('rosbag2_bagfile_information:\n  version: 9\n')
    assert '  compression_format: ""\n' in text and text.endswith('ros_distro: jazzy')
    info = read_metadata(bag)
    assert list(info) == [
        'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
        'topics_with_message_count', 'compression_format', 'compression_mode',
        'relative_file_paths', 'files', 'custom_data', 'ros_distro']
    events = schedule()
    start, end = events[0][0], events[-1][0]
    assert info['storage_identifier'] == 'mcap'
    assert info['starting_time'] == {'nanoseconds_since_epoch': start}
    assert info['duration'] == {'nanoseconds': end - start}
    assert info['message_count'] == len(events)
    assert info['relative_file_paths'] == ['run_0.mcap']
    assert info['files'] == [{'path': 'run_0.mcap',
                              'starting_time': {'nanoseconds_since_epoch': start},
                              'duration': {'nanoseconds': end - start},
                              'message_count': len(events)}]
    by_name = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert {name: t['message_count'] for name, t in by_name.items()} == COUNTS
    odom = by_name['/odom']['topic_metadata']
    assert odom['type'] == 'nav_msgs/msg/Odometry' and odom['serialization_format'] == 'cdr'
    assert odom['type_description_hash'] == TS.hash_rihs01('nav_msgs/msg/Odometry')
    assert odom['offered_qos_profiles'][0]['history'] == 'unknown'
    assert odom['offered_qos_profiles'][0]['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert info['custom_data'] == {'scenario': 'curvilinear'}


def test_mcap_summary_schemas_channels_and_metadata_record(bag: Path) -> None:
    with (bag / 'run_0.mcap').open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == sum(COUNTS.values())
        assert summary.chunk_indexes, 'the file must be chunked'
        counts = {summary.channels[cid].topic: n
                  for cid, n in summary.statistics.channel_message_counts.items()}
        assert counts == COUNTS
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == 'cdr'
            assert schema.encoding == 'ros2msg' and schema.name == TOPICS[channel.topic]
            assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert channel.metadata['topic_type_hash'] == TS.hash_rihs01(schema.name)
            assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['depth'] == 10
        odom_schema = next(s for s in summary.schemas.values() if s.name.endswith('Odometry'))
        text = odom_schema.data.decode()
        assert text.startswith('std_msgs/Header header\n')
        for dep in ('std_msgs/Header', 'builtin_interfaces/Time', 'geometry_msgs/Point',
                    'geometry_msgs/TwistWithCovariance', 'geometry_msgs/Vector3'):
            assert f'{"=" * 80}\nMSG: {dep}\n' in text
        decoded = 0
        for _, channel, message, ros_msg in reader.iter_decoded_messages():
            decoded += 1
            assert message.log_time == message.publish_time
            if channel.topic == '/cmd_vel':
                assert ros_msg.header.frame_id == 'odom'
        assert decoded == sum(COUNTS.values())
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    serialized = yaml.safe_load(records['rosbag2']['serialized_metadata'])
    assert serialized['version'] == 9 and serialized['message_count'] == sum(COUNTS.values())
    assert serialized['ros_distro'] == 'jazzy'


def stream_messages(path: Path) -> int:
    """Count the messages on disk as a reader of a killed writer's file would find them."""
    count = 0
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                count += isinstance(record, Message)
        except Exception:  # a truncated tail: what is before it is what counts
            pass
    return count


def test_flush_interval_bounds_what_is_only_in_memory(tmp_path: Path) -> None:
    data = bytes(TS.serialize_cdr(make('/clock', 0, T0), 'rosgraph_msgs/msg/Clock'))
    with BagWriter(tmp_path / 'every', flush_interval=0) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for i in range(5):
            writer.write('/clock', T0 + i, data)
            assert stream_messages(writer.mcap_path) == i + 1
    with BagWriter(tmp_path / 'hourly', flush_interval=3600) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for i in range(5):
            writer.write('/clock', T0 + i, data)
        assert stream_messages(writer.mcap_path) == 0
        assert writer.maybe_flush() is False
        writer.flush()
        assert stream_messages(writer.mcap_path) == 5
    assert read_counts(tmp_path / 'hourly') == {'/clock': 5}


def test_empty_bag_is_valid(tmp_path: Path) -> None:
    (tmp_path / 'empty').mkdir()  # an existing empty directory is accepted
    with BagWriter(tmp_path / 'empty') as writer:
        writer.add_topic('/odom', 'nav_msgs/Odometry')
    info = read_metadata(tmp_path / 'empty')
    assert info['message_count'] == 0
    assert info['starting_time'] == {'nanoseconds_since_epoch': 2**63 - 1}
    assert read_counts(tmp_path / 'empty') == {'/odom': 0}
    with AnyReader([tmp_path / 'empty']) as reader:
        assert [c.msgtype for c in reader.connections] == ['nav_msgs/msg/Odometry']


def test_bad_input_gives_specific_errors(tmp_path: Path) -> None:
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'keep.txt').write_text('x')
    with pytest.raises(BagExistsError, match='not empty'):
        BagWriter(tmp_path / 'full')
    with pytest.raises(BagExistsError, match='not a directory'):
        BagWriter(tmp_path / 'full' / 'keep.txt')
    with pytest.raises(ValueError, match='flush_interval'):
        BagWriter(tmp_path / 'a', flush_interval=-1)
    with pytest.raises(ValueError, match='compression'):
        BagWriter(tmp_path / 'a', compression='bz2')
    writer = BagWriter(tmp_path / 'b')
    with pytest.raises(UnknownMessageTypeError, match='not in the ROS 2 Jazzy type store'):
        writer.add_topic('/x', 'nope_msgs/msg/Nothing')
    with pytest.raises(UnknownMessageTypeError, match='malformed'):
        writer.add_topic('/x', 'Odometry')
    with pytest.raises(InvalidTopicError, match='fully qualified'):
        writer.add_topic('odom', 'nav_msgs/msg/Odometry')
    with pytest.raises(InvalidQosError, match='unknown policy'):
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry',
                         offered_qos_profiles=[{**qos_profile(), 'reliability': 'sometimes'}])
    first = writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
    assert writer.add_topic('/odom', 'nav_msgs/msg/Odometry') is first
    with pytest.raises(DuplicateTopicError, match='was added as nav_msgs/msg/Odometry'):
        writer.add_topic('/odom', 'geometry_msgs/msg/TwistStamped')
    with pytest.raises(UnknownTopicError, match="'/cmd_vel' was not added"):
        writer.write('/cmd_vel', 0, b'')
    with pytest.raises(ValueError, match='timestamp_ns'):
        writer.write('/odom', -1, b'')
    with pytest.raises(TypeError, match='timestamp_ns'):
        writer.write('/odom', 1.5, b'')  # type: ignore[arg-type]
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(BagWriterClosedError, match='closed'):
        writer.write('/odom', 0, b'')


def test_qos_text_matches_rosbag2_yaml_cpp_layout() -> None:
    text = dump_qos_profiles([qos_profile(history='keep_last', depth=7)])
    assert text == (
        '- history: keep_last\n  depth: 7\n  reliability: reliable\n  durability: volatile\n'
        '  deadline:\n    sec: 9223372036\n    nsec: 854775807\n'
        '  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n'
        '  liveliness: automatic\n'
        '  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n'
        '  avoid_ros_namespace_conventions: false')
    assert dump_qos_profiles('') == '[]'
    # Version 8 integers (as in older bags) read as the same profile.
    old = ('- history: 1\n  depth: 7\n  reliability: 1\n  durability: 2\n'
           '  deadline:\n    sec: 9223372036\n    nsec: 854775807\n'
           '  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n'
           '  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n'
           '  avoid_ros_namespace_conventions: false')
    assert dump_qos_profiles(old) == text
    assert dump_yaml({'a': '', 'b': None, 'c': 'true', 'd': '/x', 'e': '1.5'}) == \
        'a: ""\nb: ~\nc: "true"\nd: /x\ne: "1.5"'
