"""Repairing a bag whose writer was killed: recover every complete message, keep the original."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
import fcntl
from io import BytesIO
import os
from pathlib import Path
import struct
from typing import BinaryIO, Iterator

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Message, MessageIndex, Metadata, Schema
from mcap.stream_reader import breakup_chunk, get_chunk_data_stream
from mcap.summary import Summary
import yaml

from .errors import (
    BagError,
    BagLockedError,
    BagNotFoundError,
    BagRepairError,
    EmptyBagError,
    InvalidQosError,
    NotAnMcapError,
)
from .schemas import normalize_qos_profiles
from .writer import (
    DEFAULT_CHUNK_SIZE,
    FileInfo,
    SERIALIZATION_FORMAT,
    TopicInfo,
    _McapFile,
    _write_text_atomically,
    render_metadata,
)

__all__ = ['FileRepair', 'RepairReport', 'repair_bag']

MAGIC = b'\x89MCAP0\r\n'
BROKEN_SUFFIX = '.broken'
_RECORD_HEADER = struct.Struct('<BQ')


@dataclass
class FileRepair:
    """What happened to one .mcap file of the bag."""

    # The .mcap file (after a repair: the new, valid one).
    path: Path
    # True if the file already had its summary and footer (then it was left untouched).
    intact: bool
    # Messages per topic in the file (recovered ones, if it was repaired).
    messages: dict[str, int] = field(default_factory=dict)
    # Bytes of the original not carried over: a truncated tail, corrupt chunks, orphans.
    bytes_discarded: int = 0
    # Complete chunks dropped because they failed to decompress or their CRC did not match.
    chunks_discarded: int = 0
    # Messages in those chunks (from the message indexes that follow them), lost with them.
    messages_lost: int = 0
    # Where the original was kept (``*.mcap.broken``); None if untouched.
    backup_path: Path | None = None


@dataclass
class RepairReport:
    """The outcome of :func:`repair_bag`."""

    bag: Path
    files: list[FileRepair]
    # True if metadata.yaml was (or, in a dry run, would be) written.
    metadata_written: bool
    # Where a previous metadata.yaml was kept, if one was replaced.
    metadata_backup: Path | None = None
    dry_run: bool = False

    @property
    def already_ok(self) -> bool:
        """True if nothing needed repair (and so nothing was changed)."""
        return not self.metadata_written and all(f.intact for f in self.files)

    @property
    def messages(self) -> dict[str, int]:
        """Messages per topic over all files (recovered ones, for repaired files)."""
        total: dict[str, int] = {}
        for file in self.files:
            for topic, count in file.messages.items():
                total[topic] = total.get(topic, 0) + count
        return total

    @property
    def message_count(self) -> int:
        """Messages over all topics and files."""
        return sum(self.messages.values())

    @property
    def bytes_discarded(self) -> int:
        """Bytes of the originals that could not be recovered."""
        return sum(f.bytes_discarded for f in self.files)

    def summary(self) -> str:
        """Return a one-line account, for the command line."""
        topics = ', '.join(f'{name} {count}' for name, count in sorted(self.messages.items()))
        counts = f'{self.message_count} messages on {len(self.messages)} topics' + (
            f' ({topics})' if topics else '')
        if self.already_ok:
            return f'{self.bag} is fine: {counts}; nothing changed'
        if all(f.intact for f in self.files):
            verb = 'would rewrite' if self.dry_run else 'rewrote'
            return f'{self.bag}: the MCAP data is intact ({counts}); {verb} metadata.yaml'
        verb = 'would recover' if self.dry_run else 'recovered'
        kept = ', '.join(f.backup_path.name for f in self.files if f.backup_path is not None)
        chunks = sum(f.chunks_discarded for f in self.files)
        lost = sum(f.messages_lost for f in self.files)
        return (f'{self.bag}: {verb} {counts}; '
                + (f'{chunks} corrupt chunk(s) dropped, {lost} messages lost; ' if chunks else '')
                + f'{self.bytes_discarded} bytes discarded'
                + (f'; original kept as {kept}' if kept else ''))


def repair_bag(path: str | os.PathLike[str], *, dry_run: bool = False) -> RepairReport:
    """Repair a bag whose writer died: rebuild each unfinished .mcap and metadata.yaml.

    ``path`` is a bag directory (every ``*.mcap`` in it is checked) or one .mcap file. A file
    still being written (its recorder holds a flock on it) is refused. A file without a valid
    summary and footer, or with a chunk whose CRC does not match, is read record by record up
    to its first incomplete record; a corrupt chunk is dropped (its messages counted as lost),
    and every complete message (chunks whose CRC checks) is written to a new, valid MCAP
    file with summary, indexes and statistics, and the original is renamed to
    ``*.mcap.broken``: nothing is deleted. metadata.yaml is then rewritten from what the files
    hold (a previous one is kept as ``metadata.yaml.broken``). A bag that is already fine is
    left untouched (see :attr:`RepairReport.already_ok`); ``dry_run`` reports without writing.

    Raises:
        BagNotFoundError: ``path`` does not exist.
        EmptyBagError: No .mcap file, or an empty one.
        NotAnMcapError: A file does not start with the MCAP magic.
        BagLockedError: A file is still being written.
        BagRepairError: The repaired files could not be written.

    """
    bag, files = _locate(Path(path))
    for file in files:
        _check_magic(file)
    with contextlib.ExitStack() as locks:
        for file in files:
            locks.enter_context(_locked(file))
        return _repair(bag, files, dry_run=dry_run)


def _repair(bag: Path, files: list[Path], *, dry_run: bool) -> RepairReport:
    repairs: list[FileRepair] = []
    infos: list[tuple[list[TopicInfo], FileInfo]] = []
    for file in files:
        summary, crc_ok = _read_summary(file)
        if summary is not None and crc_ok:
            topics, info = _describe(file, summary)
            repairs.append(FileRepair(file, True, {t.name: t.message_count for t in topics}))
        else:
            repair, topics, info = _salvage(file, dry_run=dry_run, summary=summary)
            repairs.append(repair)
        infos.append((topics, info))
    metadata_path = bag / 'metadata.yaml'
    needs_metadata = not all(r.intact for r in repairs) or not _metadata_ok(metadata_path, files)
    report = RepairReport(bag, repairs, needs_metadata, dry_run=dry_run)
    if needs_metadata and not dry_run:
        topics = _merge_topics([t for ts, _ in infos for t in ts])
        text = render_metadata(topics=topics, files=[info for _, info in infos])
        try:
            if metadata_path.exists():
                report.metadata_backup = _unique(metadata_path.with_name(
                    metadata_path.name + BROKEN_SUFFIX))
                metadata_path.rename(report.metadata_backup)
            _write_text_atomically(metadata_path, text)
        except OSError as exc:
            raise BagRepairError(f'{bag}: cannot write metadata.yaml: {exc}') from None
    return report


# --- locating and checking ---

def _locate(path: Path) -> tuple[Path, list[Path]]:
    if not path.exists():
        raise BagNotFoundError(f'no such bag: {path}')
    if path.is_file():
        return path.parent, [path]
    if not path.is_dir():
        raise NotAnMcapError(f'{path}: not a bag directory or an MCAP file')
    files = sorted(p for p in path.glob('*.mcap') if p.is_file())
    if not files:
        if not any(path.iterdir()):
            raise EmptyBagError(f'{path}: the bag directory is empty')
        raise EmptyBagError(f'{path}: no .mcap file in the bag directory')
    return path, files


def _check_magic(file: Path) -> None:
    try:
        with file.open('rb') as stream:
            head = stream.read(len(MAGIC))
    except OSError as exc:
        raise BagRepairError(f'{file}: cannot read: {exc.strerror}') from None
    if not head:
        raise EmptyBagError(f'{file}: the file is empty (0 bytes); nothing to recover')
    if not MAGIC.startswith(head[:len(MAGIC)]):
        raise NotAnMcapError(f'{file}: not an MCAP file (it does not start with the MCAP magic)')


@contextlib.contextmanager
def _locked(file: Path) -> Iterator[None]:
    """Hold an exclusive flock on `file`; BagLockedError if a writer holds one."""
    try:
        handle = file.open('rb')
    except OSError as exc:
        raise BagRepairError(f'{file}: cannot read: {exc.strerror}') from None
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _lock_holder(file)
            raise BagLockedError(
                f'{file}: the bag is still being written ({holder or "locked by its writer"}); '
                'repair it after its recorder has stopped') from None
        yield


def _lock_holder(file: Path) -> str:
    """Name the process that holds a flock on `file`, from /proc/locks ('' if unknown)."""
    try:
        inode = file.stat().st_ino
        lines = Path('/proc/locks').read_text().splitlines()
    except OSError:
        return ''
    for line in lines:
        fields = line.split()
        if len(fields) > 5 and fields[1] == 'FLOCK' and fields[5].endswith(f':{inode}'):
            pid = fields[4]
            with contextlib.suppress(OSError):
                name = Path(f'/proc/{pid}/comm').read_text().strip()
                return f'pid {pid}, {name}'
            return f'pid {pid}'
    return ''


_READ_ERRORS = (McapError, OSError, ValueError, EOFError, struct.error, UnicodeDecodeError)


def _read_summary(file: Path) -> tuple[Summary | None, bool]:
    """Return (summary, chunks ok) of a file; summary None without footer and statistics.

    chunks ok is whether every indexed chunk's CRC matches.
    """
    try:
        with file.open('rb') as stream:
            stream.seek(0, os.SEEK_END)
            if stream.tell() < 2 * len(MAGIC) + 29:
                return None, False
            stream.seek(-len(MAGIC), os.SEEK_END)
            if stream.read(len(MAGIC)) != MAGIC:
                return None, False
            stream.seek(0)
            summary = make_reader(stream).get_summary()
            if summary is None or summary.statistics is None:
                return None, False
            try:
                for index in summary.chunk_indexes:
                    stream.seek(index.chunk_start_offset)
                    opcode, length = _RECORD_HEADER.unpack(stream.read(_RECORD_HEADER.size))
                    chunk = Chunk.read(ReadDataStream(BytesIO(stream.read(length))))
                    if opcode != Opcode.CHUNK:
                        return summary, False
                    get_chunk_data_stream(chunk, validate_crc=True)  # raises on a mismatch
            except _READ_ERRORS:
                return summary, False
    except _READ_ERRORS:
        return None, False
    return summary, True


def _metadata_ok(path: Path, files: list[Path]) -> bool:
    try:
        loaded = yaml.safe_load(path.read_text(encoding='utf-8'))
        info = loaded['rosbag2_bagfile_information']
        listed = {Path(p).name for p in info['relative_file_paths']}
        return isinstance(info['version'], int) and {f.name for f in files} <= listed
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError):
        return False


def _unique(path: Path) -> Path:
    candidate, number = path, 0
    while candidate.exists():
        number += 1
        candidate = path.with_name(f'{path.name}.{number}')
    return candidate


# --- describing topics ---

def _topic(channel: Channel, schema: Schema | None) -> TopicInfo:
    try:
        qos = normalize_qos_profiles(channel.metadata.get('offered_qos_profiles', ''))
    except InvalidQosError:
        qos = []
    return TopicInfo(channel.topic, schema.name if schema is not None else '', qos,
                     channel.metadata.get('topic_type_hash', ''),
                     channel.message_encoding or SERIALIZATION_FORMAT)


def _describe(file: Path, summary: Summary) -> tuple[list[TopicInfo], FileInfo]:
    assert summary.statistics is not None
    stats = summary.statistics
    topics = []
    for channel_id, channel in summary.channels.items():
        topic = _topic(channel, summary.schemas.get(channel.schema_id))
        topic.message_count = stats.channel_message_counts.get(channel_id, 0)
        topics.append(topic)
    if stats.message_count:
        info = FileInfo(file.name, stats.message_start_time,
                        stats.message_end_time - stats.message_start_time, stats.message_count)
    else:
        info = FileInfo(file.name, 2 ** 63 - 1, 0, 0)
    return topics, info


def _merge_topics(topics: list[TopicInfo]) -> list[TopicInfo]:
    merged: dict[tuple[str, str], TopicInfo] = {}
    for topic in topics:
        key = (topic.name, topic.msgtype)
        if key in merged:
            merged[key].message_count += topic.message_count
        else:
            merged[key] = TopicInfo(topic.name, topic.msgtype, topic.offered_qos_profiles,
                                    topic.type_description_hash, topic.serialization_format,
                                    topic.message_count)
    return list(merged.values())


# --- salvaging ---

class _Salvager:
    """Copies the complete records of an unfinished MCAP file into a new one."""

    def __init__(self, target: Path | None) -> None:
        self.target = target
        self.sink: _McapFile | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.channel_map: dict[int, int] = {}
        self.topics: dict[int, TopicInfo] = {}
        self.counts: dict[str, int] = {}
        self.start_ns = 2 ** 63 - 1
        self.end_ns = 0
        self.orphan_bytes = 0
        self.compression = 'none'

    def _sink(self) -> _McapFile | None:
        if self.sink is None and self.target is not None:
            self.sink = _McapFile(self.target, chunk_size=DEFAULT_CHUNK_SIZE,
                                  compression=self.compression)
        return self.sink

    def schema(self, record: Schema) -> None:
        self.schemas[record.id] = record

    def channel(self, record: Channel) -> None:
        self.channels[record.id] = record
        self._channel_id(record.id)  # keep topics that have no message yet

    def _channel_id(self, old_id: int) -> int | None:
        if old_id in self.channel_map:
            return self.channel_map[old_id]
        channel = self.channels.get(old_id)
        if channel is None:
            return None
        schema = self.schemas.get(channel.schema_id)
        if channel.schema_id and schema is None:
            return None
        topic = _topic(channel, schema)
        self.topics[old_id] = topic
        sink = self._sink()
        new_id = old_id
        if sink is not None:
            schema_id = 0 if schema is None else sink.add_schema(
                schema.name, schema.encoding, schema.data)
            new_id = sink.add_channel(topic, schema_id, channel.metadata)
        self.channel_map[old_id] = new_id
        self.counts.setdefault(topic.name, 0)
        return new_id

    def message(self, record: Message, size: int) -> None:
        channel_id = self._channel_id(record.channel_id)
        if channel_id is None:
            self.orphan_bytes += size
            return
        topic = self.topics[record.channel_id]
        sink = self._sink()
        if sink is not None:
            sink.write(channel_id, record.log_time, record.data, record.publish_time,
                       record.sequence)
        else:
            topic.message_count += 1
        self.counts[topic.name] = self.counts.get(topic.name, 0) + 1
        self.start_ns = min(self.start_ns, record.log_time)
        self.end_ns = max(self.end_ns, record.log_time)

    def attachment(self, record: Attachment) -> None:
        sink = self._sink()
        if sink is not None:
            sink.add_attachment(record.create_time, record.log_time, record.name,
                                record.media_type, record.data)

    def metadata(self, record: Metadata) -> None:
        sink = self._sink()
        if record.name != 'rosbag2' and sink is not None:
            sink.add_metadata(record.name, record.metadata)

    def file_info(self, name: str) -> FileInfo:
        count = sum(self.counts.values())
        if not count:
            return FileInfo(name, 2 ** 63 - 1, 0, 0)
        return FileInfo(name, self.start_ns, self.end_ns - self.start_ns, count)


def _read_records(stream: BinaryIO, size: int, salvager: _Salvager
                  ) -> tuple[int, int, int, int]:
    """Feed every complete record to ``salvager``.

    Returns (good end, bad bytes, bad chunks, messages lost). The good end is the offset after
    the last complete data record, or the file size if the data section ended properly (then
    only the summary, which is rebuilt, was unreadable). The messages of a bad chunk are
    counted from the message index records that follow it.
    """
    stream.seek(len(MAGIC))
    good_end = min(len(MAGIC), size)
    bad_bytes = bad_chunks = lost = 0
    after_bad_chunk = False
    while True:
        head = stream.read(_RECORD_HEADER.size)
        if len(head) < _RECORD_HEADER.size:
            break
        opcode, length = _RECORD_HEADER.unpack(head)
        if opcode == 0 or length > size - stream.tell():
            break
        body = stream.read(length)
        if len(body) < length:
            break
        record_size = _RECORD_HEADER.size + length
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):
            good_end = size
            break
        if opcode == Opcode.MESSAGE_INDEX:
            if after_bad_chunk:
                with contextlib.suppress(McapError, ValueError, EOFError, struct.error):
                    lost += len(MessageIndex.read(ReadDataStream(BytesIO(body))).records)
        elif not _handle(opcode, body, salvager, record_size):
            bad_bytes += record_size
            bad_chunks += opcode == Opcode.CHUNK
            after_bad_chunk = opcode == Opcode.CHUNK
        else:
            after_bad_chunk = False
        good_end = stream.tell()
    return good_end, bad_bytes, bad_chunks, lost


def _handle(opcode: int, body: bytes, salvager: _Salvager, record_size: int) -> bool:
    """Pass one record on; return False if it is corrupt."""
    data = ReadDataStream(BytesIO(body))
    try:
        if opcode == Opcode.SCHEMA:
            salvager.schema(Schema.read(data))
        elif opcode == Opcode.CHANNEL:
            salvager.channel(Channel.read(data))
        elif opcode == Opcode.MESSAGE:
            salvager.message(Message.read(data, len(body)), record_size)
        elif opcode == Opcode.CHUNK:
            chunk = Chunk.read(data)
            if salvager.sink is None and chunk.compression in ('lz4', 'zstd'):
                salvager.compression = chunk.compression
            records = breakup_chunk(chunk, validate_crc=True)
            for record in records:
                if isinstance(record, Schema):
                    salvager.schema(record)
                elif isinstance(record, Channel):
                    salvager.channel(record)
                elif isinstance(record, Message):
                    salvager.message(record, 31 + len(record.data))
        elif opcode == Opcode.ATTACHMENT:
            salvager.attachment(Attachment.read(data))
        elif opcode == Opcode.METADATA:
            salvager.metadata(Metadata.read(data))
    except (McapError, ValueError, EOFError, struct.error, UnicodeDecodeError, RuntimeError):
        return False
    return True


def _salvage(file: Path, *, dry_run: bool, summary: Summary | None = None
             ) -> tuple[FileRepair, list[TopicInfo], FileInfo]:
    tmp = file.with_name(file.name + '.repairing')
    if not dry_run and tmp.exists():
        tmp.unlink()  # our own leftover from an interrupted repair, never original data
    salvager = _Salvager(None if dry_run else tmp)
    if summary is not None:
        # A finished file: its summary lists every schema and channel, so the messages of
        # good chunks survive even when the chunk that defined their channel is corrupt.
        for schema in summary.schemas.values():
            salvager.schema(schema)
        for channel in summary.channels.values():
            salvager.channel(channel)
    size = file.stat().st_size
    try:
        with file.open('rb') as stream:
            good_end, bad_bytes, bad_chunks, lost = _read_records(stream, size, salvager)
        info = salvager.file_info(file.name)
        topics = list(salvager.topics.values())
        repair = FileRepair(file, False, dict(salvager.counts),
                            size - good_end + bad_bytes + salvager.orphan_bytes, bad_chunks,
                            lost)
        if dry_run:
            return repair, topics, info
        sink = salvager.sink
        if sink is None:
            sink = salvager._sink()
            assert sink is not None
        sink.finish(render_metadata(topics=topics, files=[info], wrapped=False))
        repair.backup_path = _unique(file.with_name(file.name + BROKEN_SUFFIX))
        file.rename(repair.backup_path)
        tmp.replace(file)
    except OSError as exc:
        if salvager.sink is not None:
            salvager.sink.abort()
        raise BagRepairError(f'{file}: cannot write the repaired file: {exc}') from None
    except BagError:
        if salvager.sink is not None:
            salvager.sink.abort()
        raise
    return repair, topics, info
