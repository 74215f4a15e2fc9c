"""repair_bag: recovering what a SIGKILLed BagWriter had flushed, and refusing bad input."""

from __future__ import annotations

from io import BytesIO
import os
from pathlib import Path
import random
import shutil
import signal
import struct
import subprocess
import sys
import time

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
import pytest
from rosbags.highlevel import AnyReader

from unicycle_tracking.bag import (
    BagError,
    BagNotFoundError,
    BagWriter,
    EmptyBagError,
    NotAnMcapError,
    read_counts,
    read_metadata,
    repair_bag,
)
from unicycle_tracking.bag.schemas import jazzy_typestore

ROOT = Path(__file__).resolve().parents[1]
TS = jazzy_typestore()
T = TS.types
FLUSH_INTERVAL = 0.1

# The child writes three topics as fast as a light throttle allows, and after every flush
# prints how many messages that flush handed to the OS; the parent SIGKILLs it.
CHILD = r'''
import sys, time
import numpy as np
from unicycle_tracking.bag import BagWriter
from unicycle_tracking.bag.schemas import jazzy_typestore

ts = jazzy_typestore()
T = ts.types
clock = bytes(ts.serialize_cdr(T['rosgraph_msgs/msg/Clock'](
    clock=T['builtin_interfaces/msg/Time'](sec=1, nanosec=2)), 'rosgraph_msgs/msg/Clock'))
odom = bytes(ts.serialize_cdr(T['nav_msgs/msg/Odometry'](
    header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=1, nanosec=2),
                                    frame_id='odom'),
    child_frame_id='base_link',
    pose=T['geometry_msgs/msg/PoseWithCovariance'](
        pose=T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
        covariance=np.zeros(36)),
    twist=T['geometry_msgs/msg/TwistWithCovariance'](
        twist=T['geometry_msgs/msg/Twist'](
            linear=T['geometry_msgs/msg/Vector3'](x=0.5, y=0.0, z=0.0),
            angular=T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.1)),
        covariance=np.zeros(36))), 'nav_msgs/msg/Odometry'))
writer = BagWriter(sys.argv[1], flush_interval=float(sys.argv[2]))
topics = [('/clock', 'rosgraph_msgs/msg/Clock', clock), ('/odom', 'nav_msgs/msg/Odometry', odom),
          ('/tracking/state', 'nav_msgs/msg/Odometry', odom)]
for name, msgtype, _ in topics:
    writer.add_topic(name, msgtype)
print('ready', flush=True)
reported = 0
i = 0
while True:
    name, _, data = topics[i % 3]
    writer.write(name, time.time_ns(), data)
    i += 1
    if writer.flushed_count != reported:
        reported = writer.flushed_count
        print('flushed', reported, flush=True)
    if i % 20 == 0:
        time.sleep(0.001)
'''


def flushed_reports(path: Path) -> list[int]:
    lines = path.read_text().splitlines()
    return [int(line.split()[1]) for line in lines if line.startswith('flushed ')]


def test_recovers_everything_flushed_before_sigkill(tmp_path: Path) -> None:
    bag = tmp_path / 'killed'
    out, err = tmp_path / 'child.out', tmp_path / 'child.err'
    env = {**os.environ, 'PYTHONPATH': str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', '')}
    with out.open('w') as stdout, err.open('w') as stderr:
        child = subprocess.Popen([sys.executable, '-c', CHILD, str(bag), str(FLUSH_INTERVAL)],
                                 stdout=stdout, stderr=stderr, env=env, cwd=ROOT)
    try:
        deadline = time.monotonic() + 30.0
        while 'ready' not in out.read_text():
            assert child.poll() is None, err.read_text()
            assert time.monotonic() < deadline, 'the child did not start'
            time.sleep(0.02)
        started = time.monotonic()
        while time.monotonic() - started < 1.5 or len(flushed_reports(out)) < 3:
            assert child.poll() is None, err.read_text()
            assert time.monotonic() < deadline, 'the child did not flush'
            time.sleep(0.02)
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    reported = flushed_reports(out)[-1]  # printed after its flush, so before the kill
    assert reported > 0
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(BagError, match='without summary; repair'):
        read_counts(bag)

    report = repair_bag(bag)

    assert not report.already_ok and report.metadata_written
    assert report.message_count >= reported
    assert set(report.messages) == {'/clock', '/odom', '/tracking/state'}
    assert report.files[0].backup_path == bag / 'killed_0.mcap.broken'
    assert report.files[0].backup_path.stat().st_size > 0
    assert 'recovered' in report.summary() and '\n' not in report.summary()
    assert read_counts(bag) == report.messages
    info = read_metadata(bag)
    assert info['version'] == 9 and info['message_count'] == report.message_count
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == report.message_count
        connection, _, raw = next(reader.messages())
        reader.deserialize(raw, connection.msgtype)
    assert repair_bag(bag).already_ok  # a second run finds nothing to do


def clock_data() -> bytes:
    msg = T['rosgraph_msgs/msg/Clock'](clock=T['builtin_interfaces/msg/Time'](sec=3, nanosec=4))
    return bytes(TS.serialize_cdr(msg, 'rosgraph_msgs/msg/Clock'))


def unfinished_bag(path: Path, count: int) -> Path:
    """Write ``count`` messages in many small chunks and leave the file as a kill would."""
    writer = BagWriter(path, flush_interval=3600, chunk_size=600)
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
    data = clock_data()
    for i in range(count):
        writer.write('/clock', 1000 + i, data)
    writer.flush()
    assert writer._file is not None
    writer._file._stream.close()  # no summary, no footer, no metadata.yaml
    return writer.mcap_path


def messages_before_damage(path: Path) -> int:
    """Count the messages an MCAP stream reader gets before it hits the damage."""
    return records_before_damage(path)[0]


def records_before_damage(path: Path) -> tuple[int, int]:
    """Count the messages, and the schemas and channels, a stream reader gets before damage."""
    count = definitions = 0
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                count += isinstance(record, Message)
                definitions += isinstance(record, (Schema, Channel))
        except Exception:
            pass
    return count, definitions


def test_truncated_anywhere_recovers_every_complete_chunk(tmp_path: Path) -> None:
    source = unfinished_bag(tmp_path / 'src', 400)
    size = source.stat().st_size
    rng = random.Random(7)
    for cut in sorted({size, size - 1, 8, 9, 60, *rng.sample(range(8, size), 25)}):
        bag = tmp_path / f'cut{cut}'
        bag.mkdir()
        target = bag / 'cut_0.mcap'
        with source.open('rb') as src, target.open('wb') as dst:
            dst.write(src.read(cut))
        expected, definitions = records_before_damage(target)
        if not definitions:  # nothing but the header survived: refused, and nothing left
            with pytest.raises(EmptyBagError, match='nothing to recover'):
                repair_bag(bag)
            assert sorted(p.name for p in bag.iterdir()) == ['cut_0.mcap'], cut
            shutil.rmtree(bag)
            continue
        report = repair_bag(bag)
        assert report.message_count == expected, cut
        assert report.messages.get('/clock', 0) == expected
        assert read_counts(bag).get('/clock', 0) == expected
        assert (bag / 'cut_0.mcap.broken').stat().st_size == cut
        assert read_metadata(bag)['message_count'] == expected
        shutil.rmtree(bag)


def test_corrupt_chunk_is_skipped_and_the_rest_kept(tmp_path: Path) -> None:
    source = unfinished_bag(tmp_path / 'bag', 300)
    data = bytearray(source.read_bytes())
    chunks, offset = [], 8
    while offset + 9 <= len(data):
        opcode, length = struct.unpack_from('<BQ', data, offset)
        if opcode == Opcode.CHUNK:
            chunks.append((offset, 9 + length))
        offset += 9 + length
    start, size = chunks[len(chunks) // 2]
    chunk = Chunk.read(ReadDataStream(BytesIO(bytes(data[start + 9:start + size]))))
    lost = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
    data[start + size - 5] ^= 0xFF  # a flipped byte in its payload: its CRC fails
    source.write_bytes(bytes(data))
    report = repair_bag(tmp_path / 'bag')
    (file,) = report.files
    assert file.chunks_discarded == 1 and file.bytes_discarded == size
    assert report.message_count == 300 - lost > 0
    assert read_counts(tmp_path / 'bag')['/clock'] == report.message_count


def test_dry_run_changes_nothing(tmp_path: Path) -> None:
    source = unfinished_bag(tmp_path / 'bag', 50)
    before = sorted(p.name for p in (tmp_path / 'bag').iterdir())
    report = repair_bag(tmp_path / 'bag', dry_run=True)
    assert report.message_count == 50 and 'would recover' in report.summary()
    assert sorted(p.name for p in (tmp_path / 'bag').iterdir()) == before
    assert source.stat().st_size > 0


def test_fine_bag_is_left_untouched_and_lost_metadata_is_rebuilt(tmp_path: Path) -> None:
    bag = tmp_path / 'fine'
    with BagWriter(bag) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for i in range(10):
            writer.write('/clock', 10 + i, clock_data())
    stamps = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in bag.iterdir()}
    report = repair_bag(bag)
    assert report.already_ok and report.messages == {'/clock': 10}
    assert report.summary().endswith('nothing changed')
    assert {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in bag.iterdir()} == stamps
    metadata = (bag / 'metadata.yaml').read_text()
    (bag / 'metadata.yaml').unlink()
    report = repair_bag(bag)
    assert not report.already_ok and report.files[0].intact
    assert report.files[0].backup_path is None
    assert (bag / 'metadata.yaml').read_text() == metadata
    assert sorted(p.name for p in bag.iterdir()) == ['fine_0.mcap', 'metadata.yaml']


def test_bad_input_is_refused_with_one_line_messages(tmp_path: Path) -> None:
    cases: list[tuple[Path, type[Exception], str]] = []
    cases.append((tmp_path / 'missing', BagNotFoundError, 'no such bag'))
    (tmp_path / 'empty').mkdir()
    cases.append((tmp_path / 'empty', EmptyBagError, 'the bag directory is empty'))
    (tmp_path / 'other').mkdir()
    (tmp_path / 'other' / 'notes.txt').write_text('hello')
    cases.append((tmp_path / 'other', EmptyBagError, 'no .mcap file'))
    cases.append((tmp_path / 'other' / 'notes.txt', NotAnMcapError, 'not an MCAP file'))
    (tmp_path / 'fake').mkdir()
    (tmp_path / 'fake' / 'fake_0.mcap').write_text('this is not an mcap file\n')
    cases.append((tmp_path / 'fake', NotAnMcapError, 'does not start with the MCAP magic'))
    (tmp_path / 'zero').mkdir()
    (tmp_path / 'zero' / 'zero_0.mcap').write_bytes(b'')
    cases.append((tmp_path / 'zero', EmptyBagError, 'the file is empty'))
    for path, error, text in cases:
        with pytest.raises(error, match=text) as caught:
            repair_bag(path)
        assert '\n' not in str(caught.value) and str(path) in str(caught.value)
    assert (tmp_path / 'fake' / 'fake_0.mcap').read_text() == 'this is not an mcap file\n'
    assert sorted(p.name for p in (tmp_path / 'fake').iterdir()) == ['fake_0.mcap']


def test_message_record_size_is_the_size_mcap_writes() -> None:
    # An unchunked file lays the Message records out flat: their on-disk size (opcode,
    # length and content) is what the salvager counts as discarded for an orphan message.
    from mcap.writer import Writer

    from unicycle_tracking.bag.repair import _message_record_size

    out = BytesIO()
    writer = Writer(out, use_chunking=False)
    writer.start()
    channel = writer.register_channel('/t', 'cdr', 0)
    sizes = [0, 1, 7, 1000]
    for size in sizes:
        writer.add_message(channel, 1, b'x' * size, 1)
    writer.finish()
    data = out.getvalue()
    pos, found = 8, []
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from('<BQ', data, pos)
        if opcode == Opcode.MESSAGE:
            found.append(9 + length)
        if opcode == Opcode.FOOTER:
            break
        pos += 9 + length
    assert found == [_message_record_size(size) for size in sizes]
