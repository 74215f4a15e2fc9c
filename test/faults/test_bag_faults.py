"""Fault suite: bags. A live bag is not repaired, a corrupt chunk is found, names never collide.

Also: --bag-dir that cannot hold a bag is one line, --no-record leaves no logs behind, and a
`run` killed with SIGKILL still leaves a finished bag that holds the controller's zero command.
"""

from __future__ import annotations

import datetime as dt
import os
from pathlib import Path
import signal
import struct
import subprocess

from mcap.opcode import Opcode
from mcap.reader import make_reader
import pytest

from helpers.runs import ROOT, RunProcess, alive, command, wait_for

from unicycle_tracking.bag import BagLockedError, BagWriter, read_counts, repair_bag
from unicycle_tracking.bag.schemas import jazzy_typestore
from unicycle_tracking.core.params.scenario import load_scenario
from unicycle_tracking.run.domain import LEASE_ENV
from unicycle_tracking.run.execute import reserve_bag
from unicycle_tracking.run.plan import RunOptions

TS = jazzy_typestore()


def clock_data(sec: int) -> bytes:
    msg = TS.types['rosgraph_msgs/msg/Clock'](
        clock=TS.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=0))
    return bytes(TS.serialize_cdr(msg, 'rosgraph_msgs/msg/Clock'))


def chunk_records(data: bytes) -> list[tuple[int, int]]:
    """Return (offset, size) of every chunk record of an MCAP file, walking its records."""
    chunks, offset = [], 8
    while offset + 9 <= len(data):
        opcode, length = struct.unpack_from('<BQ', data, offset)
        if opcode == Opcode.CHUNK:
            chunks.append((offset, 9 + length))
        if opcode == Opcode.FOOTER:
            break
        offset += 9 + length
    return chunks


def cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*command(), *args], capture_output=True, text=True, timeout=120,
                          cwd=ROOT, env=env, check=False)


def one_error_line(done: subprocess.CompletedProcess[str]) -> str:
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert 'Traceback' not in done.stdout + done.stderr
    lines = (done.stdout + done.stderr).strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: '), lines
    return lines[0]


# -- a bag still being written ---------------------------------------------------------------

def test_a_bag_being_written_is_locked_and_repair_refuses_it(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / 'live', flush_interval=0.0)
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    writer.write('/clock', 1, clock_data(1))
    before = writer.mcap_path.read_bytes()
    with pytest.raises(BagLockedError, match=f'still being written \\(pid {os.getpid()}'):
        repair_bag(tmp_path / 'live')
    assert sorted(p.name for p in (tmp_path / 'live').iterdir()) == ['live_0.mcap']
    assert writer.mcap_path.read_bytes() == before  # untouched
    writer.write('/clock', 2, clock_data(2))  # and the writer goes on
    writer.close()
    report = repair_bag(tmp_path / 'live')
    assert report.already_ok and report.messages == {'/clock': 2}


@pytest.mark.ros
def test_repair_while_recording_is_refused_and_the_run_completes(tmp_path: Path) -> None:
    run = RunProcess(tmp_path / 'run.out', ['curvilinear', '--duration', '30',
                                            '--bag-dir', str(tmp_path / 'bags')])
    try:
        def recording() -> Path | None:
            files = list((tmp_path / 'bags').glob('*/*_0.mcap'))
            return files[0] if files and files[0].stat().st_size > 0 else None

        assert wait_for(lambda: recording() or run.proc.poll() is not None, 120.0)
        mcap = recording()
        assert mcap is not None and run.proc.poll() is None, run.output()
        inode = mcap.stat().st_ino
        line = one_error_line(cli('bag', 'repair', str(mcap.parent)))
        assert 'the bag is still being written (pid ' in line and 'recorder' in line, line
        assert mcap.stat().st_ino == inode and not list(mcap.parent.glob('*.broken'))
        assert run.proc.poll() is None, 'the run did not outlive the refused repair'
        assert run.proc.wait(timeout=300) == 0, run.output()
        assert 'lockstep: 3001 of 3001 steps recorded' in run.output(), run.output()
        assert mcap.stat().st_ino == inode
        done = cli('bag', 'repair', str(mcap.parent))
        assert done.returncode == 0 and done.stdout.rstrip().endswith('nothing changed')
    finally:
        run.close()


# -- a corrupt chunk in a finished bag -------------------------------------------------------

def test_repair_drops_a_crc_corrupt_chunk_of_a_finished_bag_and_counts_the_loss(
        tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    with BagWriter(bag, flush_interval=3600) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for i in range(50):
            writer.write('/clock', 1000 + i, clock_data(i))
            if i % 10 == 9:
                writer.flush()  # chunks of exactly 10 messages: 1000-1009, 1010-1019, ...
    mcap = writer.mcap_path
    data = bytearray(mcap.read_bytes())
    chunks = chunk_records(bytes(data))
    assert len(chunks) == 5
    start, size = chunks[2]
    data[start + size - 1] ^= 0xFF  # the last byte of its last message: its CRC fails
    mcap.write_bytes(bytes(data))
    report = repair_bag(bag)
    assert not report.already_ok
    (file,) = report.files
    assert not file.intact and file.chunks_discarded == 1 and file.messages_lost == 10
    assert report.message_count == 40
    assert '1 corrupt record(s) dropped (1 chunk(s)), 10 messages lost' in report.summary()
    with mcap.open('rb') as stream:
        times = [m.log_time for _, _, m in make_reader(stream, validate_crcs=True)
                 .iter_messages()]
    assert times == [t for t in range(1000, 1050) if not 1020 <= t < 1030]
    assert read_counts(bag) == {'/clock': 40}
    assert (bag / f'{mcap.name}.broken').read_bytes() == bytes(data)  # the original kept
    assert repair_bag(bag).already_ok  # and now it is fine


@pytest.mark.ros
def test_inspect_of_a_run_bag_with_a_corrupt_chunk_salvages_or_names_repair(tmp_path: Path
                                                                              ) -> None:
    bags = tmp_path / 'bags'
    done = cli('run', 'straight_test1', '--duration', '20', '--bag-dir', str(bags))
    assert done.returncode == 0, done.stdout + done.stderr
    (bag,) = [p for p in bags.iterdir() if not p.name.endswith('.logs')]
    (mcap,) = bag.glob('*.mcap')
    data = bytearray(mcap.read_bytes())
    chunks = chunk_records(bytes(data))
    assert len(chunks) >= 2, 'the run fits in one chunk: make it longer'
    start, size = chunks[0]
    data[start + size - 1] ^= 0xFF
    mcap.write_bytes(bytes(data))
    line = one_error_line(cli('inspect', str(bag)))
    assert 'bag repair' in line
    salvaged = cli('inspect', str(bag), '--salvage')
    assert salvaged.returncode == 0, salvaged.stdout + salvaged.stderr
    assert 'lost in corrupt chunks' in salvaged.stdout + salvaged.stderr
    repaired = cli('bag', 'repair', str(bag))
    assert repaired.returncode == 0
    assert '1 corrupt record(s) dropped (1 chunk(s))' in repaired.stdout
    assert cli('inspect', str(bag)).returncode == 0  # not a dead end


# -- unique names ------------------------------------------------------------------------------

def test_a_taken_bag_name_gets_a_suffix(tmp_path: Path) -> None:
    scenario = load_scenario('curvilinear')
    options = RunOptions(Path('unused.yaml'), 'curvilinear', bag_dir=tmp_path,
                         bag_name='same')
    names = [reserve_bag(options, scenario).bag_name for _ in range(3)]
    assert names == ['same', 'same-2', 'same-3']
    (tmp_path / 'same-4.logs').mkdir()  # a stale logs folder is never shared either
    assert reserve_bag(options, scenario).bag_name == 'same-5'
    assert not (tmp_path / 'same-4').exists()
    assert sorted(p.name for p in (tmp_path / 'same-5.logs').iterdir()) == []


@pytest.mark.ros
def test_two_runs_in_the_same_second_and_bag_dir_do_not_collide(tmp_path: Path) -> None:
    bags = tmp_path / 'bags'
    bags.mkdir()
    # Every name the runs can pick in the next two minutes is taken (empty folders, as a
    # run of the same second leaves them): both must take suffixes, and different ones.
    now = dt.datetime.now()
    taken = {f'{(now + dt.timedelta(seconds=s)).strftime("%Y%m%d-%H%M%S")}-curvilinear'
             for s in range(-1, 120)}
    for name in taken:
        (bags / name).mkdir()
    # Each leases a domain of its own (this test's, handed down, would be shared by both).
    env = {k: v for k, v in os.environ.items() if k not in ('ROS_DOMAIN_ID', LEASE_ENV)}
    runs = [RunProcess(tmp_path / f'run{i}.out', ['curvilinear', '--duration', '2',
                                                  '--bag-dir', str(bags)], env)
            for i in (1, 2)]
    try:
        for run in runs:
            assert run.proc.wait(timeout=240) == 0, run.output()
    finally:
        for run in runs:
            run.close()
    new = sorted(p.name for p in bags.iterdir() if p.name not in taken)
    made = [n for n in new if not n.endswith('.logs')]
    assert len(made) == 2 and all(n.rsplit('-', 1)[0] in taken for n in made), new
    assert sorted(new) == sorted([*made, *(f'{n}.logs' for n in made)])
    # Each run has a bag of its own, complete, with its own logs and run.json.
    mine = [[n for n in made if f'bag: {bags / n} ' in run.output()] for run in runs]
    assert sorted(sum(mine, [])) == sorted(made), [run.output() for run in runs]
    for run in runs:
        assert 'lockstep: 201 of 201 steps recorded' in run.output(), run.output()
    for name in made:
        assert read_counts(bags / name)['/odom'] >= 201
        logs = sorted(p.name for p in (bags / f'{name}.logs').iterdir())
        assert 'run.json' in logs and 'tracking_controller.log' in logs
    assert all(not any((bags / n).iterdir()) for n in taken)  # the others untouched


# -- --bag-dir that cannot hold a bag ----------------------------------------------------------

@pytest.mark.parametrize('kind', ['file', 'under_a_file', 'proc', 'sys', 'unwritable'])
def test_a_bag_dir_that_cannot_hold_a_bag_is_one_line_exit_2(tmp_path: Path, kind: str
                                                             ) -> None:
    target = {'file': tmp_path / 'afile', 'under_a_file': tmp_path / 'afile' / 'bags',
              'proc': Path('/proc/unicycle_bags'), 'sys': Path('/sys/unicycle_bags'),
              'unwritable': tmp_path / 'ro'}[kind]
    (tmp_path / 'afile').write_text('not a folder\n')
    immutable = False
    if kind == 'unwritable':
        target.mkdir()
        target.chmod(0o555)
        if os.geteuid() == 0:  # root ignores the mode: make the folder immutable instead
            immutable = subprocess.run(['chattr', '+i', str(target)], capture_output=True,
                                       check=False).returncode == 0
            if not immutable:
                pytest.skip('running as root and chattr +i is not available')
    try:
        line = one_error_line(cli('run', 'curvilinear', '--duration', '0.1',
                                  '--bag-dir', str(target)))
    finally:
        if immutable:
            subprocess.run(['chattr', '-i', str(target)], check=True)
    assert line.startswith(f'error: --bag-dir {target}: '), line
    if kind == 'unwritable':
        assert list(target.iterdir()) == []


# -- --no-record -------------------------------------------------------------------------------

@pytest.mark.ros
def test_no_record_keeps_its_logs_in_a_temporary_folder_that_is_removed(tmp_path: Path
                                                                         ) -> None:
    tmp = tmp_path / 'tmp'
    tmp.mkdir()
    env = {**os.environ, 'TMPDIR': str(tmp)}
    run = RunProcess(tmp_path / 'run.out', ['curvilinear', '--duration', '5', '--no-record',
                                            '--bag-dir', str(tmp_path / 'bags')], env)
    try:
        logs: list[Path] = []

        def logging() -> bool:
            logs[:] = list(tmp.glob('unicycle_tracking-*.logs/tracking_controller.log'))
            return bool(logs) or run.proc.poll() is not None

        assert wait_for(logging, 120.0) and logs, run.output()
        assert run.proc.wait(timeout=240) == 0, run.output()
    finally:
        run.close()
    assert list(tmp.iterdir()) == []  # removed
    assert not (tmp_path / 'bags').exists()  # nothing recorded, nothing written there


# -- SIGKILL of run ----------------------------------------------------------------------------

@pytest.mark.ros
def test_sigkill_of_run_still_records_the_controllers_zero_command(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bags = tmp_path / 'bags'
    run = RunProcess(tmp_path / 'run.out', ['straight_test1', '--duration', '600',
                                            '--bag-dir', str(bags)])
    try:
        def stepping() -> bool:  # some hundreds of steps recorded (flushed every 0.25 s)
            run.note_children()
            files = list(bags.glob('*/*_0.mcap')) if bags.exists() else []
            return bool(files) and files[0].stat().st_size > 300_000

        assert wait_for(stepping, 120.0), run.output()
        kids = run.note_children()
        assert len(kids) == 4, kids
        run.proc.send_signal(signal.SIGKILL)
        run.proc.wait(timeout=10)
        assert wait_for(lambda: not any(alive(pid) for pid in kids), 30.0), 'orphans left'
    finally:
        run.close()
    (bag,) = [p for p in bags.iterdir() if not p.name.endswith('.logs')]
    assert (bag / 'metadata.yaml').exists()  # the recorder closed the bag itself
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == '/cmd_vel']
        cmds = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    assert len(cmds) > 10
    last = cmds[-1].twist
    assert last.linear.x == 0.0 and last.angular.z == 0.0, (last, cmds[-2].twist)
    assert any(c.twist.linear.x != 0.0 for c in cmds[:-1])  # it moved before
    logs = bag.parent / f'{bag.name}.logs'
    assert 'parent process gone' in (logs / 'recorder.log').read_text()
    assert 'exit: zero command sent' in (logs / 'tracking_controller.log').read_text()
