"""Writing ROS 2 Jazzy rosbag2 bags: one chunked MCAP file plus metadata.yaml, flushed often."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import fcntl
from importlib.metadata import PackageNotFoundError, version
import math
import operator
import os
from pathlib import Path
import re
import struct
import time
from types import TracebackType
from typing import Any, BinaryIO

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer as McapWriter
from rosbags.typesys.store import Typestore
import yaml

from .errors import (
    BagError,
    BagExistsError,
    BagNotFoundError,
    BagWriterClosedError,
    DuplicateTopicError,
    EmptyBagError,
    InvalidTopicError,
    NotAnMcapError,
    UnknownTopicError,
)
from .schemas import dump_qos_profiles, dump_yaml, normalize_qos_profiles, schema_for

__all__ = [
    'DEFAULT_CHUNK_SIZE',
    'DEFAULT_FLUSH_INTERVAL',
    'BagWriter',
    'FileInfo',
    'TopicInfo',
    'read_counts',
    'read_metadata',
    'render_metadata',
]

# Seconds between flushes: a killed writer loses at most about this much data.
DEFAULT_FLUSH_INTERVAL = 0.25
# Bytes of messages per MCAP chunk at most (rosbag2's MCAP default).
DEFAULT_CHUNK_SIZE = 768 * 1024
# The rosbag2 metadata version of ROS 2 Jazzy.
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
STORAGE_IDENTIFIER = 'mcap'
SERIALIZATION_FORMAT = 'cdr'

_COMPRESSION = {'none': CompressionType.NONE, 'lz4': CompressionType.LZ4,
                'zstd': CompressionType.ZSTD}
_MAGIC = b'\x89MCAP0\r\n'
_TOPIC_NAME = re.compile(r'(/[A-Za-z_][A-Za-z0-9_]*)+\Z')


def _library() -> str:
    try:
        ours = version('unicycle_tracking')
    except PackageNotFoundError:
        ours = 'dev'
    try:
        theirs = version('mcap')
    except PackageNotFoundError:
        theirs = 'unknown'
    return f'unicycle_tracking {ours}; mcap-python {theirs}'


@dataclass
class TopicInfo:
    """A topic of a bag, with the fields of rosbag2's ``topics_with_message_count`` entries."""

    name: str
    msgtype: str
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ''
    serialization_format: str = SERIALIZATION_FORMAT
    message_count: int = 0


@dataclass
class FileInfo:
    """One storage file of a bag, as listed under ``files`` in metadata.yaml."""

    # File name relative to the bag directory.
    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int


def _time_range(files: Sequence[FileInfo]) -> tuple[int, int]:
    used = [f for f in files if f.message_count]
    if not used:
        # rosbag2 starts from time_point::max() and only lowers it when a message arrives.
        return 2 ** 63 - 1, 0
    start = min(f.starting_time_ns for f in used)
    end = max(f.starting_time_ns + f.duration_ns for f in used)
    return start, end - start


def _metadata_dict(topics: Sequence[TopicInfo], files: Sequence[FileInfo],
                   custom_data: Mapping[str, str] | None) -> dict[str, Any]:
    start, duration = _time_range(files)
    return {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.message_count for f in files),
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.msgtype,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': normalize_qos_profiles(t.offered_qos_profiles),
                    'type_description_hash': t.type_description_hash,
                },
                'message_count': t.message_count,
            }
            for t in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [
            {
                'path': f.path,
                'starting_time': {'nanoseconds_since_epoch': f.starting_time_ns},
                'duration': {'nanoseconds': f.duration_ns},
                'message_count': f.message_count,
            }
            for f in files
        ],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }


def render_metadata(*, topics: Sequence[TopicInfo], files: Sequence[FileInfo],
                    custom_data: Mapping[str, str] | None = None,
                    wrapped: bool = True) -> str:
    """Return the metadata.yaml text ROS 2 Jazzy's rosbag2 writes for these topics and files.

    With ``wrapped`` false the ``rosbag2_bagfile_information`` key is left out: that is the
    ``serialized_metadata`` text rosbag2 stores in the MCAP metadata record named rosbag2.
    """
    info = _metadata_dict(topics, files, custom_data)
    return dump_yaml({'rosbag2_bagfile_information': info} if wrapped else info)


def _write_text_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + '.tmp')
    with tmp.open('w', encoding='utf-8') as stream:
        stream.write(text)
        stream.flush()
        os.fsync(stream.fileno())
    tmp.replace(path)


class _McapFile:
    """One MCAP storage file laid out as rosbag2's MCAP plugin writes it (profile ros2)."""

    def __init__(self, path: Path, *, chunk_size: int, compression: str) -> None:
        self.path = path
        self.topics: dict[int, TopicInfo] = {}
        self.start_ns = 2 ** 63 - 1
        self.end_ns = 0
        self.message_count = 0
        self._schemas: dict[str, int] = {}
        self._stream: BinaryIO = path.open('xb')
        # Held while the file is written (the kernel drops it when the writer dies, however):
        # repair_bag refuses a locked file.
        fcntl.flock(self._stream, fcntl.LOCK_EX | fcntl.LOCK_NB)
        try:
            self._writer = McapWriter(self._stream, chunk_size=chunk_size,
                                      compression=_COMPRESSION[compression])
        except McapError as exc:
            self._stream.close()
            path.unlink()
            raise BagError(f'cannot write {compression} chunks: {exc}') from None
        self._writer.start(profile='ros2', library=_library())

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register the schema of a message type once; return its id."""
        schema_id = self._schemas.get(name)
        if schema_id is None:
            schema_id = self._writer.register_schema(name, encoding, data)
            self._schemas[name] = schema_id
        return schema_id

    def add_channel(self, topic: TopicInfo, schema_id: int,
                    metadata: Mapping[str, str] | None = None) -> int:
        """Register a channel with rosbag2's channel metadata; return its id."""
        if metadata is None:
            metadata = {'offered_qos_profiles': dump_qos_profiles(topic.offered_qos_profiles),
                        'topic_type_hash': topic.type_description_hash}
        channel_id = self._writer.register_channel(
            topic.name, topic.serialization_format, schema_id, dict(metadata))
        self.topics[channel_id] = topic
        return channel_id

    def write(self, channel_id: int, log_time: int, data: bytes | bytearray | memoryview,
              publish_time: int, sequence: int = 0) -> None:
        """Append one message to the open chunk."""
        self._writer.add_message(channel_id, log_time, data, publish_time, sequence)  # type: ignore[arg-type]
        self.topics[channel_id].message_count += 1
        self.message_count += 1
        if log_time < self.start_ns:
            self.start_ns = log_time
        if log_time > self.end_ns:
            self.end_ns = log_time

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        """Append an attachment record (kept when a bag is repaired)."""
        self._writer.add_attachment(create_time, log_time, name, media_type, data)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Append a metadata record."""
        self._writer.add_metadata(name, dict(data))

    def flush(self) -> None:
        """Close the open chunk and hand it to the OS (survives SIGKILL, not power loss)."""
        self._writer.flush()  # type: ignore[no-untyped-call]

    def file_info(self) -> FileInfo:
        """Return this file's entry of the metadata ``files`` list."""
        if self.message_count:
            return FileInfo(self.path.name, self.start_ns, self.end_ns - self.start_ns,
                            self.message_count)
        return FileInfo(self.path.name, 2 ** 63 - 1, 0, 0)

    def finish(self, serialized_metadata: str) -> None:
        """Write rosbag2's metadata record, the summary (statistics, indexes) and the footer."""
        try:
            self._writer.flush()  # type: ignore[no-untyped-call]
            self._writer.add_metadata('rosbag2', {'serialized_metadata': serialized_metadata})
            self._writer.finish()  # type: ignore[no-untyped-call]
            self._stream.flush()
            os.fsync(self._stream.fileno())
        finally:
            self._stream.close()

    def abort(self) -> None:
        """Close the file without a summary (what a crash leaves; repair_bag can fix it)."""
        if not self._stream.closed:
            try:
                self._writer.flush()  # type: ignore[no-untyped-call]
            finally:
                self._stream.close()


class BagWriter:
    """Write a ROS 2 Jazzy bag directory: ``<name>_0.mcap`` and, on close, ``metadata.yaml``.

    Messages are raw CDR bytes. The MCAP file is chunked; the open chunk is flushed to the OS
    once ``flush_interval`` seconds have passed (steady clock, not sim time; checked on each
    write and by :meth:`maybe_flush`), so a writer killed with SIGKILL loses about that much
    data and :func:`~unicycle_tracking.bag.repair.repair_bag` recovers the rest.
    :meth:`close` writes the MCAP summary with statistics and the metadata.yaml rosbag2
    writes, so the bag opens in ``ros2 bag info``/``play``, rosbags, Foxglove and PlotJuggler.

    Use it as a context manager; :meth:`close` is idempotent. Not thread-safe.

    Args:
        path: Bag directory to create; it may exist only if empty.
        flush_interval: Seconds between flushes (0 flushes after every message).
        chunk_size: Bytes after which a chunk is closed even before the flush interval.
        compression: Chunk compression: ``none`` (rosbag2's default), ``lz4`` or ``zstd``.
        typestore: rosbags type store for message definitions (ROS 2 Jazzy's by default).
        custom_data: String pairs for metadata.yaml's ``custom_data``.

    """

    def __init__(self, path: str | os.PathLike[str], *,
                 flush_interval: float = DEFAULT_FLUSH_INTERVAL,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, compression: str = 'none',
                 typestore: Typestore | None = None,
                 custom_data: Mapping[str, str] | None = None) -> None:
        if isinstance(flush_interval, bool) or not isinstance(flush_interval, (int, float)) \
                or not math.isfinite(flush_interval) or flush_interval < 0:
            raise ValueError(f'flush_interval must be a finite number >= 0 s, '
                             f'got {flush_interval!r}')
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size <= 0:
            raise ValueError(f'chunk_size must be a positive integer, got {chunk_size!r}')
        if compression not in _COMPRESSION:
            raise ValueError(f'compression must be one of {", ".join(_COMPRESSION)}, '
                             f'got {compression!r}')
        self.path = Path(path)
        self.flush_interval = float(flush_interval)
        self._typestore = typestore
        self._custom_data: dict[str, str] = {}
        for key, value in (custom_data or {}).items():
            self.set_custom_data(key, value)
        self._create_directory()
        name = self.path.resolve().name
        self.mcap_path = self.path / f'{name}_0.mcap'
        self.metadata_path = self.path / 'metadata.yaml'
        self._file: _McapFile | None = _McapFile(
            self.mcap_path, chunk_size=chunk_size, compression=compression)
        self._channels: dict[str, int] = {}
        self._topics: dict[str, TopicInfo] = {}
        self._flushed_count = 0
        self._next_flush = time.monotonic() + self.flush_interval

    def _create_directory(self) -> None:
        if self.path.exists():
            if not self.path.is_dir():
                raise BagExistsError(f'{self.path} exists and is not a directory')
            if any(self.path.iterdir()):
                raise BagExistsError(
                    f'{self.path} exists and is not empty; bags are never overwritten')
        else:
            self.path.mkdir(parents=True)

    # --- state ---

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._file is None

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {name: topic.message_count for name, topic in self._topics.items()}

    @property
    def message_count(self) -> int:
        """Messages written so far, over all topics."""
        return sum(topic.message_count for topic in self._topics.values())

    @property
    def flushed_count(self) -> int:
        """Messages handed to the OS by the last flush: these survive if the process is killed."""
        return self._flushed_count

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """The topics added so far, by name."""
        return dict(self._topics)

    def _open_file(self) -> _McapFile:
        if self._file is None:
            raise BagWriterClosedError(f'bag {self.path} is closed')
        return self._file

    # --- writing ---

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one string pair of metadata.yaml's ``custom_data`` (written at close)."""
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(f'custom_data needs string keys and values, got {key!r}: {value!r}')
        self._custom_data[key] = value

    def add_topic(self, name: str, msgtype: str, *,
                  offered_qos_profiles: str | Sequence[Mapping[str, Any]] = '',
                  type_description_hash: str | None = None) -> TopicInfo:
        """Add a topic (a channel, with its schema) and return its :class:`TopicInfo`.

        Args:
            name: Fully qualified topic name, for example ``/odom``.
            msgtype: Message type, for example ``nav_msgs/msg/Odometry``; its complete
                definition comes from the type store.
            offered_qos_profiles: The publishers' QoS, as rosbag2 YAML text or a list of
                profiles (see :func:`~unicycle_tracking.bag.schemas.qos_profile`).
            type_description_hash: ``RIHS01_...`` hash; computed from the type store if None.

        Adding a topic again with the same type returns the existing entry.

        """
        file = self._open_file()
        if not isinstance(name, str) or not _TOPIC_NAME.match(name):
            raise InvalidTopicError(
                f'topic name must be fully qualified like "/odom", got {name!r}')
        schema = schema_for(msgtype, typestore=self._typestore)
        existing = self._topics.get(name)
        if existing is not None:
            if existing.msgtype != schema.msgtype:
                raise DuplicateTopicError(
                    f'topic {name} was added as {existing.msgtype}, not {schema.msgtype}')
            return existing
        topic = TopicInfo(name, schema.msgtype, normalize_qos_profiles(offered_qos_profiles),
                          schema.type_hash if type_description_hash is None
                          else type_description_hash)
        schema_id = file.add_schema(schema.msgtype, schema.encoding, schema.text.encode())
        self._channels[name] = file.add_channel(topic, schema_id)
        self._topics[name] = topic
        return topic

    def write(self, topic: str | TopicInfo, timestamp_ns: int,
              data: bytes | bytearray | memoryview, *, publish_time_ns: int | None = None) -> None:
        """Write one serialised (CDR) message.

        Args:
            topic: Topic name (or the :class:`TopicInfo` from :meth:`add_topic`).
            timestamp_ns: Receive time in ns: the MCAP log time, which rosbag2 plays by.
            data: The message's CDR bytes.
            publish_time_ns: Send time in ns (MCAP publish time); ``timestamp_ns`` if None.

        """
        file = self._file
        if file is None:
            raise BagWriterClosedError(f'bag {self.path} is closed')
        name = topic if isinstance(topic, str) else topic.name
        channel_id = self._channels.get(name)
        if channel_id is None:
            raise UnknownTopicError(
                f'topic {name!r} was not added to bag {self.path} (call add_topic first)')
        log_time = _timestamp(timestamp_ns, 'timestamp_ns')
        send_time = log_time if publish_time_ns is None \
            else _timestamp(publish_time_ns, 'publish_time_ns')
        file.write(channel_id, log_time, data, send_time)
        if time.monotonic() >= self._next_flush:
            self.flush()

    def maybe_flush(self) -> bool:
        """Flush if ``flush_interval`` has passed since the last flush; return whether it did.

        Call this periodically when messages may stop arriving, so the last ones are not kept
        in memory indefinitely.
        """
        if self._file is not None and time.monotonic() >= self._next_flush:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Close the open chunk and write it out now."""
        self._open_file().flush()
        self._flushed_count = self.message_count
        self._next_flush = time.monotonic() + self.flush_interval

    def close(self) -> None:
        """Write the MCAP summary and metadata.yaml; later calls do nothing."""
        file, self._file = self._file, None
        if file is None:
            return
        self._flushed_count = self.message_count
        topics = list(self._topics.values())
        info = file.file_info()
        try:
            file.finish(render_metadata(topics=topics, files=[info],
                                        custom_data=self._custom_data, wrapped=False))
        finally:
            _write_text_atomically(self.metadata_path, render_metadata(
                topics=topics, files=[info], custom_data=self._custom_data))

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        state = 'closed' if self.closed else 'open'
        return f'<BagWriter {str(self.path)!r} {state}, {self.message_count} messages>'


def _timestamp(value: int, what: str) -> int:
    if type(value) is not int:
        try:
            value = operator.index(value)
        except TypeError:
            raise TypeError(f'{what} must be an integer number of ns, got {value!r}') from None
    if not 0 <= value < 2 ** 64:
        raise ValueError(f'{what} must be in [0, 2**64) ns, got {value}')
    return value


# --- reading back (for tests, summaries and repair) ---

def _mcap_files(path: str | os.PathLike[str]) -> list[Path]:
    bag = Path(path)
    if not bag.exists():
        raise BagNotFoundError(f'no such bag: {bag}')
    if bag.is_file():
        return [bag]
    files = sorted(bag.glob('*.mcap'))
    if not files:
        raise EmptyBagError(f'{bag}: no .mcap file in the bag directory')
    return files


def read_counts(path: str | os.PathLike[str]) -> dict[str, int]:
    """Return messages per topic from the MCAP summary statistics of a bag (dir or .mcap).

    Raises :class:`~unicycle_tracking.bag.errors.BagError` subclasses for a missing, empty,
    non-MCAP or unfinished file (an unfinished one has no summary: repair it first).
    """
    counts: dict[str, int] = {}
    for file in _mcap_files(path):
        with file.open('rb') as stream:
            head = stream.read(len(_MAGIC))
            if not head:
                raise EmptyBagError(f'{file}: the file is empty')
            if not _MAGIC.startswith(head):
                raise NotAnMcapError(f'{file}: not an MCAP file')
            stream.seek(0)
            try:
                summary = make_reader(stream).get_summary()
            except (McapError, OSError, ValueError, EOFError, struct.error):
                summary = None
        if summary is None or summary.statistics is None:
            raise BagError(f'{file}: unfinished MCAP file without summary; repair the bag first')
        for channel_id, channel in summary.channels.items():
            count = summary.statistics.channel_message_counts.get(channel_id, 0)
            counts[channel.topic] = counts.get(channel.topic, 0) + count
    return counts


def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Return the ``rosbag2_bagfile_information`` mapping of a bag's metadata.yaml."""
    bag = Path(path)
    if not bag.exists():
        raise BagNotFoundError(f'no such bag: {bag}')
    meta = bag / 'metadata.yaml' if bag.is_dir() else bag
    try:
        loaded = yaml.safe_load(meta.read_text(encoding='utf-8'))
    except FileNotFoundError:
        raise BagNotFoundError(f'{bag}: no metadata.yaml') from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise BagError(f'{meta}: unreadable metadata ({exc})') from None
    if not isinstance(loaded, dict) or not isinstance(
            loaded.get('rosbag2_bagfile_information'), dict):
        raise BagError(f'{meta}: no rosbag2_bagfile_information mapping')
    info: dict[str, Any] = loaded['rosbag2_bagfile_information']
    return info
