"""Repairing a bag whose writer was killed: recover every complete message, keep the original."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
import fcntl
from io import BytesIO
import mmap
import os
from pathlib import Path
import re
import struct
from typing import Iterator

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk, get_chunk_data_stream
from mcap.summary import Summary
import yaml

from .errors import (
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
    MCAP_MAGIC,
    SERIALIZATION_FORMAT,
    FileInfo,
    McapFile,
    TopicInfo,
    render_metadata,
    write_text_atomically,
)

__all__ = ['FileRepair', 'RepairReport', 'repair_bag']

BROKEN_SUFFIX = '.broken'
# MCAP records (spec: "Records"): opcode (uint8) and content length (uint64), then content.
_RECORD_HEADER = struct.Struct('<BQ')
# A Message record's content before its data: channel_id (uint16), sequence (uint32),
# log_time and publish_time (uint64 each).
_MESSAGE_FIELDS = struct.Struct('<HIQQ')
# A Footer record: header, summary_start and summary_offset_start (uint64), summary_crc
# (uint32).
_FOOTER_SIZE = _RECORD_HEADER.size + struct.calcsize('<QQI')


def _message_record_size(data_size: int) -> int:
    """Return the bytes a Message record with data_size bytes of data takes in a file."""
    return _RECORD_HEADER.size + _MESSAGE_FIELDS.size + data_size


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
    # Messages lost with them: the summary's count less those recovered, or (an unfinished
    # file) the entries of the message indexes that follow the dropped records.
    messages_lost: int = 0
    # Records dropped as corrupt (chunks and others), each followed by a resynchronisation.
    bad_records: int = 0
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
        bad = sum(f.bad_records for f in self.files)
        chunks = sum(f.chunks_discarded for f in self.files)
        lost = sum(f.messages_lost for f in self.files)
        dropped = f'{bad} corrupt record(s) dropped ({chunks} chunk(s)), ' if bad else ''
        return (f'{self.bag}: {verb} {counts}; '
                + (f'{dropped}{lost} messages lost; ' if bad or lost else '')
                + f'{self.bytes_discarded} bytes discarded'
                + (f'; original kept as {kept}' if kept else ''))


def repair_bag(path: str | os.PathLike[str], *, dry_run: bool = False) -> RepairReport:
    """Repair a bag whose writer died: rebuild each unfinished .mcap and metadata.yaml.

    ``path`` is a bag directory (every ``*.mcap`` in it is checked) or one .mcap file. A file
    still being written (its recorder holds a flock on it) is refused. A file without a valid
    summary and footer, or with a chunk whose CRC does not match, is read record by record;
    a corrupt record (an opcode that has no place there, a length past the end, content that
    does not parse, a CRC that does not match) is dropped, its messages counted as lost, and
    reading resumes at the next sound record. Every complete message is written to a new,
    valid MCAP file with summary, indexes and statistics, and the original is renamed to
    ``*.mcap.broken``: nothing is deleted. metadata.yaml is then rewritten from what the files
    hold (a previous one is kept as ``metadata.yaml.broken``). A bag that is already fine is
    left untouched (see :attr:`RepairReport.already_ok`); ``dry_run`` reports without writing.

    Raises:
        BagNotFoundError: ``path`` does not exist.
        EmptyBagError: No .mcap file, an empty one, or one with nothing after its header.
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
            write_text_atomically(metadata_path, text)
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
            head = stream.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise BagRepairError(f'{file}: cannot read: {exc.strerror}') from None
    if not head:
        raise EmptyBagError(f'{file}: the file is empty (0 bytes); nothing to recover')
    if not MCAP_MAGIC.startswith(head[:len(MCAP_MAGIC)]):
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


# What the mcap library raises on a damaged file; OverflowError and MemoryError come from a
# length field it believes (a flipped or huge one), so they are damage too.
_READ_ERRORS = (McapError, OSError, ValueError, EOFError, struct.error, UnicodeDecodeError,
                OverflowError, MemoryError)


def _read_summary(file: Path) -> tuple[Summary | None, bool]:
    """Return (summary, chunks ok) of a file; summary None without footer and statistics.

    chunks ok is whether every indexed chunk's CRC matches.
    """
    try:
        with file.open('rb') as stream:
            size = stream.seek(0, os.SEEK_END)
            if size < 2 * len(MCAP_MAGIC) + _FOOTER_SIZE:
                return None, False
            stream.seek(-len(MCAP_MAGIC), os.SEEK_END)
            if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                return None, False
            stream.seek(0)
            summary = make_reader(stream).get_summary()
            if summary is None or summary.statistics is None:
                return None, False
            try:
                for index in summary.chunk_indexes:
                    stream.seek(index.chunk_start_offset)
                    opcode, length = _RECORD_HEADER.unpack(stream.read(_RECORD_HEADER.size))
                    if length > size - stream.tell():
                        return summary, False  # a damaged length: never read it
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
        self.sink: McapFile | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.channel_map: dict[int, int] = {}
        self.topics: dict[int, TopicInfo] = {}
        self.counts: dict[str, int] = {}
        self.start_ns = 2 ** 63 - 1
        self.end_ns = 0
        self.orphan_bytes = 0
        self.compression = 'none'

    def _sink(self) -> McapFile | None:
        if self.sink is None and self.target is not None:
            self.sink = McapFile(self.target, chunk_size=DEFAULT_CHUNK_SIZE,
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


# Records that may stand in a data section, and those that end it (spec: "Data Section").
_DATA_OPCODES = frozenset((Opcode.HEADER, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE,
                           Opcode.CHUNK, Opcode.MESSAGE_INDEX, Opcode.ATTACHMENT,
                           Opcode.METADATA))
# Where scanning resumes after damage: records that stand only at the top level. Schema,
# Channel and Message records also stand inside an uncompressed chunk, so they are not used.
_RESYNC_OPCODES = frozenset((Opcode.CHUNK, Opcode.MESSAGE_INDEX, Opcode.ATTACHMENT,
                             Opcode.METADATA))
_DATA_END_SIZE = _RECORD_HEADER.size + 4  # DataEnd: data_section_crc (uint32)
# The bytes a resynchronisation tries: only offsets that hold one of those opcodes.
_RESYNC_CANDIDATE = re.compile(b'[' + b''.join(
    re.escape(bytes([o])) for o in sorted((*_RESYNC_OPCODES, Opcode.DATA_END))) + b']')


@dataclass
class _Scan:
    """What reading the data section found (see :func:`_read_records`)."""

    good_end: int = 0
    bad_bytes: int = 0
    bad_records: int = 0
    bad_chunks: int = 0
    lost: int = 0


def _read_records(view: bytes | mmap.mmap, size: int, salvager: _Salvager, *,
                  data_end: int | None = None, chunk_starts: frozenset[int] = frozenset()
                  ) -> _Scan:
    """Feed every sound record of the data section to ``salvager``.

    A record is sound when its opcode belongs in a data section, its length stays inside the
    file and its content parses (a chunk's CRC included). Past an unsound record, reading
    resumes at the next offset where a sound top-level record starts: the next chunk the
    summary indexes if the file has one, else the next one found by scanning. The bytes
    between are dropped and counted; so are the messages of a dropped chunk, counted from
    the message index records that follow it. The data section ends at a DataEnd record
    (where the footer says it is, if the file has one), or at the first incomplete record.
    good_end is then the file size, or the offset after the last sound record.
    """
    scan = _Scan(good_end=min(len(MCAP_MAGIC), size))
    offset = len(MCAP_MAGIC)
    after_bad = False
    while offset + _RECORD_HEADER.size <= size:
        opcode, length = _RECORD_HEADER.unpack_from(view, offset)
        if opcode == Opcode.DATA_END and _is_data_end(offset, length, size, data_end):
            scan.good_end = size
            return scan
        record_end = offset + _RECORD_HEADER.size + length
        if opcode in _DATA_OPCODES and record_end <= size:
            body = bytes(view[offset + _RECORD_HEADER.size:record_end])
            if opcode == Opcode.MESSAGE_INDEX:
                index = _message_index(body)
                if index is not None:
                    scan.lost += index if after_bad else 0
                    offset = scan.good_end = record_end
                    continue
            elif _handle(opcode, body, salvager, record_end - offset):
                after_bad = False
                offset = scan.good_end = record_end
                continue
        resume = _resync(view, offset + 1, size, chunk_starts, data_end)
        if resume is None:
            break  # damage, or an unfinished file's incomplete last record, up to the end
        scan.bad_bytes += resume - offset
        scan.bad_records += 1
        scan.bad_chunks += opcode == Opcode.CHUNK
        after_bad = True
        offset = scan.good_end = resume
    return scan


def _is_data_end(offset: int, length: int, size: int, data_end: int | None) -> bool:
    """Whether a DataEnd opcode at `offset` is the real end of the data section."""
    if data_end is not None:
        return offset == data_end
    return length == _DATA_END_SIZE - _RECORD_HEADER.size and offset + _DATA_END_SIZE <= size


def _message_index(body: bytes) -> int | None:
    """Return the entries of a MessageIndex record's content, or None if it is not one."""
    if len(body) < 6:
        return None
    (records_length,) = struct.unpack_from('<I', body, 2)
    if records_length % 16 or len(body) != 6 + records_length:
        return None
    return records_length // 16


def _resync(view: bytes | mmap.mmap, start: int, size: int, chunk_starts: frozenset[int],
            data_end: int | None) -> int | None:
    """Return the first offset at or after `start` where a sound top-level record starts."""
    if chunk_starts or data_end is not None:
        # The summary says where every chunk (and the data end) is: no guessing.
        later = sorted(o for o in (*chunk_starts, data_end) if o is not None and o >= start)
        return later[0] if later else None
    for found in _RESYNC_CANDIDATE.finditer(view, start, size - _RECORD_HEADER.size + 1):
        offset = found.start()
        opcode, length = _RECORD_HEADER.unpack_from(view, offset)
        if opcode == Opcode.DATA_END:
            if _is_data_end(offset, length, size, None):
                return offset
            continue
        end = offset + _RECORD_HEADER.size + length
        if end > size:
            continue
        body = bytes(view[offset + _RECORD_HEADER.size:end])
        if opcode == Opcode.MESSAGE_INDEX:
            if _message_index(body) is not None:
                return offset
        elif _sound(opcode, body):
            return offset
    return None


def _sound(opcode: int, body: bytes) -> bool:
    """Whether a record's content parses (a chunk's CRC included), without using it."""
    return _handle(opcode, body, None, 0)


def _handle(opcode: int, body: bytes, salvager: _Salvager | None, record_size: int) -> bool:
    """Pass one record on (or, without a salvager, only parse it); False if it is corrupt."""
    data = ReadDataStream(BytesIO(body))
    if salvager is None:
        salvager = _Salvager(None)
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
                    salvager.message(record, _message_record_size(len(record.data)))
        elif opcode == Opcode.ATTACHMENT:
            salvager.attachment(Attachment.read(data))
        elif opcode == Opcode.METADATA:
            salvager.metadata(Metadata.read(data))
    except (McapError, ValueError, EOFError, struct.error, UnicodeDecodeError, RuntimeError,
            OverflowError, MemoryError):  # a length field of the record's own content
        return False
    return True


def _salvage(file: Path, *, dry_run: bool, summary: Summary | None = None
             ) -> tuple[FileRepair, list[TopicInfo], FileInfo]:
    tmp = file.with_name(file.name + '.repairing')
    if not dry_run and tmp.exists():
        tmp.unlink()  # our own leftover from an interrupted repair, never original data
    salvager = _Salvager(None if dry_run else tmp)
    data_end, chunk_starts, expected = None, frozenset[int](), None
    if summary is not None:
        # A finished file: its summary lists every schema and channel, so the messages of
        # good chunks survive even when the chunk that defined their channel is corrupt; it
        # says where each chunk starts and how many messages the file holds.
        for schema in summary.schemas.values():
            salvager.schema(schema)
        for channel in summary.channels.values():
            salvager.channel(channel)
        chunk_starts = frozenset(i.chunk_start_offset for i in summary.chunk_indexes)
        expected = summary.statistics.message_count if summary.statistics else None
    try:
        with file.open('rb') as stream, mmap.mmap(stream.fileno(), 0,
                                                   access=mmap.ACCESS_READ) as view:
            size = len(view)
            if summary is not None:
                data_end = _data_end_offset(view, size)
            scan = _read_records(view, size, salvager, data_end=data_end,
                                 chunk_starts=chunk_starts)
        recovered = sum(salvager.counts.values())
        if not salvager.schemas and not salvager.channels and not recovered:
            raise EmptyBagError(
                f'{file}: no schema, channel or message after the MCAP header '
                f'({size - scan.good_end + scan.bad_bytes} bytes unreadable); nothing to '
                'recover')
        lost = scan.lost if expected is None else max(expected - recovered, scan.lost)
        info = salvager.file_info(file.name)
        topics = list(salvager.topics.values())
        repair = FileRepair(file, False, dict(salvager.counts),
                            size - scan.good_end + scan.bad_bytes + salvager.orphan_bytes,
                            scan.bad_chunks, lost, bad_records=scan.bad_records)
        if dry_run:
            return repair, topics, info
        sink = salvager._sink()
        assert sink is not None
        sink.finish(render_metadata(topics=topics, files=[info], wrapped=False))
        repair.backup_path = _unique(file.with_name(file.name + BROKEN_SUFFIX))
        file.rename(repair.backup_path)
        tmp.replace(file)
    except BaseException as exc:
        # Whatever failed, the half-written copy goes: the original is still in place.
        if salvager.sink is not None:
            with contextlib.suppress(OSError):
                salvager.sink.abort()
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise BagRepairError(f'{file}: cannot write the repaired file: {exc}') from None
        raise
    return repair, topics, info


def _data_end_offset(view: mmap.mmap, size: int) -> int | None:
    """Return where the DataEnd record of a finished file starts, from its footer."""
    footer = size - len(MCAP_MAGIC) - _FOOTER_SIZE
    if footer < len(MCAP_MAGIC):
        return None
    opcode, length, summary_start = struct.unpack_from('<BQQ', view, footer)
    if opcode != Opcode.FOOTER or length != _FOOTER_SIZE - _RECORD_HEADER.size:
        return None
    end = (summary_start or footer) - _DATA_END_SIZE
    return end if len(MCAP_MAGIC) <= end < size else None
