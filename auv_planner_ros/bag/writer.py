"""rosbag2-layout MCAP writer: ``<dir>/metadata.yaml`` plus ``<dir>/<name>_<i>.mcap``.

Each file uses the MCAP ``ros2`` profile (https://mcap.dev/spec/registry#ros2): one ``ros2msg``
schema per message type holding the full definition text (:mod:`.msgdefs`), one channel per
topic with ``cdr`` encoding and channel metadata ``offered_qos_profiles`` (and
``topic_type_hash``), messages stored as the CDR bytes they were received as, chunked (optional
zstd or lz4 per chunk) with message indexes, a Statistics record, summary offsets, and the
``rosbag2`` metadata record (``serialized_metadata``) that rosbag2's MCAP storage plugin reads.
This is the layout ``ros2 bag record -s mcap`` produces (rosbag2_storage_mcap,
``mcap_storage.cpp``).

Split size: ``max_bag_size`` is the size a file has on disk once closed — compressed chunks,
message indexes, summary and metadata record included — as rosbag2 splits on the storage
file's size. Before each message the writer estimates that size (bytes already written, the
open chunk at the compression ratio seen so far, the summary it would write); when the estimate
reaches the limit it writes the open chunk out to know the exact size, and starts the next file
if the message would not fit. Each closed file is then within a message (plus the estimate's
error on the last chunk) below the limit.

Crash safety: the open chunk is written out and the OS buffer flushed at least every
``flush_interval`` seconds, so after ``kill -9`` everything older than that is on disk as
complete chunks; :mod:`.repair` rebuilds summary and ``metadata.yaml`` from them. A write that
fails (disk full, file size limit, I/O error) raises :class:`BagWriteError` naming the file; the
chunks flushed before stay readable.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import time
from typing import Any, Iterable, Mapping

from mcap.writer import CompressionType, Writer as McapWriter

from .errors import BagWriteError, MessageDefinitionNotFound
from .metadata import BagMetadata, FileInfo, TIME_MAX, TopicInfo, TopicMetadata
from .msgdefs import message_definition, normalize_type, type_hash
from .qos import dump_profiles, normalize_profile

__all__ = ['BagWriter', 'COMPRESSIONS', 'LIBRARY']

COMPRESSIONS = {'none': CompressionType.NONE, '': CompressionType.NONE,
                'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4}
LIBRARY = 'auv_planner_ros bag writer (mcap-python)'
_RECORD_OVERHEAD = 31  # bytes an MCAP Message record adds to its payload
_INDEX_ENTRY = 16      # a message's (log time, offset) entry in its chunk's MessageIndex
_INDEX_RECORD = 15     # a MessageIndex record without entries (one per channel and chunk)
_CHUNK_RECORD = 53     # a Chunk record without its compression name and data
_CHUNK_INDEX = 77      # a ChunkIndex record without compression name and channel offsets
# DataEnd 13, MetadataIndex 36, six SummaryOffsets 156, Footer 29, magic 8, Statistics 55, and
# the rosbag2 Metadata record's framing around its YAML
_FIXED_TAIL = 13 + 36 + 156 + 29 + 8 + 55 + 70


@dataclass
class _Topic:
    meta: TopicMetadata
    definition: str
    count: int = 0
    channel_id: int = 0  # in the current file


@dataclass
class _File:
    path: Path
    stream: Any
    mcap: McapWriter
    info: FileInfo
    end_ns: int = 0
    schema_ids: dict[str, int] = field(default_factory=dict)
    written: int = 0             # stream position after the last completed chunk
    open_bytes: int = 0          # uncompressed bytes of the open chunk's messages
    open_messages: int = 0
    open_channels: set[int] = field(default_factory=set)
    chunks: int = 0
    tail: int = _FIXED_TAIL       # what close() adds: summary, metadata record, footer
    summary_records: int = 0      # schema and channel records, repeated in the summary


class BagWriter:
    """Write a rosbag2 MCAP bag directory.

    >>> with BagWriter('out/run1', compression='zstd') as bag:   # doctest: +SKIP
    ...     bag.add_topic('/map', 'nav_msgs/msg/OccupancyGrid', offered_qos_profiles=[qos])
    ...     bag.write('/map', serialize_message(grid), time.time_ns())

    ``max_bag_size`` (bytes) and ``max_bag_duration`` (seconds) split into ``<name>_1.mcap``,
    ... as ``ros2 bag record -b/-d`` do; 0 disables. The directory must not exist yet (or be
    empty), as with ``ros2 bag record -o``.
    """

    def __init__(self, path: str | os.PathLike[str], *, compression: str = 'none',
                 chunk_size: int = 1 << 20, max_bag_size: int = 0,
                 max_bag_duration: float = 0.0, flush_interval: float = 1.0,
                 fsync: bool = False, custom_data: Mapping[str, str] | None = None,
                 ros_distro: str = 'jazzy') -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f'compression must be one of none, zstd, lz4, not {compression!r}')
        if chunk_size <= 0 or max_bag_size < 0 or max_bag_duration < 0 or flush_interval <= 0:
            raise ValueError('chunk_size and flush_interval must be > 0, split limits >= 0')
        self.path = Path(path)
        self.name = self.path.name or 'bag'
        self._compression = COMPRESSIONS[compression]
        self._chunk_size = int(chunk_size)
        self._max_size = int(max_bag_size)
        self._max_duration_ns = int(max_bag_duration * 1e9)
        self._flush_interval = float(flush_interval)
        self._fsync = bool(fsync)
        self._custom = dict(custom_data) if custom_data else None
        self._ros_distro = ros_distro
        self._topics: dict[str, _Topic] = {}
        self._files: list[FileInfo] = []
        self._file: _File | None = None
        self._last_flush = time.monotonic()
        self._compressed = 0      # of completed chunks: bytes on disk ...
        self._uncompressed = 0    # ... and before compression, for the ratio estimate
        self._failed: BagWriteError | None = None
        self._opened = False
        self._closed = False

    # -- lifecycle -------------------------------------------------------------------------
    def open(self) -> 'BagWriter':
        """Create the bag directory and its first file; errors are :class:`BagWriteError`."""
        if self._opened:
            return self
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagWriteError(f'cannot create bag {self.path}: it already exists '
                                '(choose a new output directory)')
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise BagWriteError(f'cannot create bag directory {self.path}: '
                                f'{e.strerror or e}') from None
        if not os.access(self.path, os.W_OK):
            raise BagWriteError(f'cannot create bag directory {self.path}: not writable')
        self._opened = True
        self._open_file()
        return self

    def __enter__(self) -> 'BagWriter':
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def failed(self) -> BagWriteError | None:
        """The write error that stopped this bag, if any."""
        return self._failed

    # -- topics and messages ---------------------------------------------------------------
    def add_topic(self, name: str, msgtype: str, *,
                  offered_qos_profiles: Iterable[Mapping[str, Any]] = (),
                  serialization_format: str = 'cdr', definition: str | None = None,
                  type_description_hash: str | None = None) -> None:
        """Declare a topic before writing to it (idempotent for the same type).

        ``definition`` defaults to the full text built from the installed ``.msg`` files;
        a type with no installed definition is stored with an empty one (readers that need
        it, like Foxglove, then show raw bytes) rather than refused.
        """
        self._check_open()
        full = normalize_type(msgtype)
        old = self._topics.get(name)
        if old is not None:
            if old.meta.type != full:
                raise ValueError(f'topic {name} already recorded as {old.meta.type}, '
                                 f'not {full}')
            return
        if definition is None:
            try:
                definition = message_definition(full)
            except MessageDefinitionNotFound:
                definition = ''
        meta = TopicMetadata(
            name=name, type=full, serialization_format=serialization_format,
            offered_qos_profiles=[normalize_profile(p) for p in offered_qos_profiles],
            type_description_hash=(type_hash(full) if type_description_hash is None
                                   else type_description_hash))
        topic = _Topic(meta, definition)
        self._topics[name] = topic
        self._guard(self._register, topic)

    @property
    def topics(self) -> dict[str, TopicMetadata]:
        return {k: t.meta for k, t in self._topics.items()}

    def write(self, topic: str, data: bytes | bytearray | memoryview, timestamp_ns: int, *,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized message (``timestamp_ns``: receive time, ns since epoch)."""
        self._check_open()
        t = self._topics.get(topic)
        if t is None:
            raise KeyError(f'topic {topic!r} was not added to the bag')
        ts = int(timestamp_ns)
        f = self._file
        assert f is not None
        payload = bytes(data)
        if f.info.message_count and (
                (self._max_size and self._over_size(f, len(payload), t.channel_id)) or
                (self._max_duration_ns and ts - f.info.starting_time_ns >= self._max_duration_ns)):
            self._guard(self._split)
            f = self._file
            assert f is not None
        self._guard(f.mcap.add_message, t.channel_id, ts, payload,
                    ts if publish_time_ns is None else int(publish_time_ns), t.count)
        t.count += 1
        f.info.message_count += 1
        f.info.starting_time_ns = min(f.info.starting_time_ns, ts)
        f.end_ns = max(f.end_ns, ts)
        f.open_bytes += len(payload) + _RECORD_OVERHEAD
        f.open_messages += 1
        f.open_channels.add(t.channel_id)
        if f.stream.tell() != f.written:
            self._chunk_done(f)  # the mcap writer closed the chunk at chunk_size
        if time.monotonic() - self._last_flush >= self._flush_interval:
            self.flush()

    def flush(self) -> None:
        """Write the open chunk and push it to the OS (and to disk with ``fsync=True``)."""
        if self._file is None or self._failed is not None:
            return
        self._last_flush = time.monotonic()
        f = self._file

        def do() -> None:
            f.mcap.flush()
            if self._fsync:
                os.fsync(f.stream.fileno())
        self._guard(do)
        if f.stream.tell() != f.written:
            self._chunk_done(f)

    def close(self) -> BagMetadata:
        """Finish the last file (summary, statistics, metadata record) and ``metadata.yaml``.

        Safe to call twice and after a write error (it then keeps what was flushed and
        raises nothing new; the error was already raised by the failing write).
        """
        if self._closed:
            return self.metadata
        self._closed = True
        if not self._opened:
            return self.metadata
        if self._failed is None:
            try:
                self._finish_file()
            except BagWriteError:
                pass  # already recorded in self._failed
        else:
            self._abandon_file()
        meta = self.metadata
        if self._failed is None:
            try:
                meta.save(self.path)
            except OSError as e:
                self._failed = BagWriteError(f'cannot write {self.path / "metadata.yaml"}: '
                                             f'{e.strerror or e}')
                raise self._failed from None
        return meta

    @property
    def metadata(self) -> BagMetadata:
        """Metadata of everything written so far (final after :meth:`close`)."""
        files = list(self._files)
        if self._file is not None:
            files.append(self._file_info(self._file))
        counted = [f for f in files if f.message_count]
        start = min((f.starting_time_ns for f in counted), default=TIME_MAX)
        end = max((f.starting_time_ns + f.duration_ns for f in counted), default=start)
        return BagMetadata(
            starting_time_ns=start, duration_ns=max(0, end - start) if counted else 0,
            message_count=sum(f.message_count for f in files),
            topics=[TopicInfo(t.meta, t.count) for t in self._topics.values()],
            relative_file_paths=[f.path for f in files], files=files,
            custom_data=self._custom, ros_distro=self._ros_distro)

    # -- internals -------------------------------------------------------------------------
    def _check_open(self) -> None:
        if not self._opened:
            self.open()
        if self._closed:
            raise BagWriteError(f'bag {self.path} is closed')
        if self._failed is not None:
            raise self._failed

    # -- split size ------------------------------------------------------------------------
    def _ratio(self) -> float:
        return self._compressed / self._uncompressed if self._uncompressed else 1.0

    def _chunk_done(self, f: _File) -> None:
        """A chunk and its message indexes reached the stream: learn the compression ratio."""
        now = f.stream.tell()
        index = _INDEX_RECORD * len(f.open_channels) + _INDEX_ENTRY * f.open_messages
        compressed = now - f.written - index - _CHUNK_RECORD
        if f.open_bytes > 0 and compressed > 0:
            self._compressed += compressed
            self._uncompressed += f.open_bytes
        f.written = now
        f.chunks += 1
        f.open_bytes = f.open_messages = 0
        f.open_channels = set()
        if self._max_size:  # the rosbag2 record grows with counts and files: re-measure it
            f.tail = _FIXED_TAIL + len(self.metadata.to_yaml(wrapped=False)) + f.summary_records

    def _estimate(self, f: _File, payload: int, channel: int) -> float:
        """Size on disk of the current file if it were closed after one more message."""
        channels = len(f.open_channels | {channel})
        open_chunk = ((f.open_bytes + payload + _RECORD_OVERHEAD) * self._ratio() +
                      _CHUNK_RECORD + _INDEX_RECORD * channels +
                      _INDEX_ENTRY * (f.open_messages + 1))
        chunk_index = _CHUNK_INDEX + 4 + 10 * len(self._topics)
        return f.stream.tell() + open_chunk + f.tail + chunk_index * (f.chunks + 1)

    def _over_size(self, f: _File, payload: int, channel: int) -> bool:
        """Whether one more message would take the file past ``max_bag_size``."""
        if self._estimate(f, payload, channel) <= self._max_size:
            return False
        if f.open_messages:  # the open chunk is only estimated: write it to know exactly
            self._guard(f.mcap.flush)
            self._chunk_done(f)
        return self._estimate(f, payload, channel) > self._max_size

    def _guard(self, fn: Any, *args: Any) -> Any:
        try:
            return fn(*args)
        except OSError as e:
            where = self._file.path if self._file is not None else self.path
            reason = e.strerror or str(e)
            self._failed = BagWriteError(
                f'cannot write {where}: {reason}; the data flushed before this error is '
                f'readable, run `auv-planner bag repair {self.path}` to index it')
            raise self._failed from e

    def _open_file(self) -> None:
        index = len(self._files)
        path = self.path / f'{self.name}_{index}.mcap'
        try:
            stream = open(path, 'xb')
        except OSError as e:
            raise BagWriteError(f'cannot create {path}: {e.strerror or e}') from None
        mcap = McapWriter(stream, chunk_size=self._chunk_size, compression=self._compression,
                          enable_data_crcs=True)
        self._file = _File(path, stream, mcap, FileInfo(path.name))
        self._guard(mcap.start, 'ros2', LIBRARY)
        self._file.written = stream.tell()
        for topic in self._topics.values():
            self._guard(self._register, topic)

    def _register(self, topic: _Topic) -> None:
        f = self._file
        assert f is not None
        sid = f.schema_ids.get(topic.meta.type)
        if sid is None:
            definition = topic.definition.encode('utf-8')
            sid = f.mcap.register_schema(topic.meta.type, 'ros2msg', definition)
            f.schema_ids[topic.meta.type] = sid
            f.summary_records += 34 + len(topic.meta.type) + len(definition)
            f.open_bytes += 34 + len(topic.meta.type) + len(definition)  # in the open chunk too
        metadata = {'offered_qos_profiles': dump_profiles(topic.meta.offered_qos_profiles)}
        if topic.meta.type_description_hash:
            metadata['topic_type_hash'] = topic.meta.type_description_hash
        channel_record = 25 + len(topic.meta.name) + len(topic.meta.serialization_format) + sum(
            8 + len(k) + len(v.encode('utf-8')) for k, v in metadata.items())
        f.summary_records += channel_record
        f.open_bytes += channel_record
        f.tail = _FIXED_TAIL + len(self.metadata.to_yaml(wrapped=False)) + f.summary_records
        topic.channel_id = f.mcap.register_channel(
            topic.meta.name, topic.meta.serialization_format, sid, metadata)

    @staticmethod
    def _file_info(f: _File) -> FileInfo:
        info = FileInfo(f.info.path, f.info.starting_time_ns, 0, f.info.message_count)
        if info.message_count:
            info.duration_ns = max(0, f.end_ns - info.starting_time_ns)
        return info

    def _finish_file(self) -> None:
        f = self._file
        if f is None:
            return
        info = self._file_info(f)
        # the rosbag2 record holds the bag's metadata as known when this file closes
        record = self.metadata.to_yaml(wrapped=False)
        self._guard(f.mcap.add_metadata, 'rosbag2', {'serialized_metadata': record})
        self._guard(f.mcap.finish)

        def close() -> None:
            f.stream.flush()
            if self._fsync:
                os.fsync(f.stream.fileno())
            f.stream.close()
        self._guard(close)
        self._files.append(info)
        self._file = None

    def _abandon_file(self) -> None:
        f = self._file
        if f is None:
            return
        self._files.append(self._file_info(f))
        self._file = None
        try:
            f.stream.close()
        except OSError:
            pass  # the write error was reported already

    def _split(self) -> None:
        self._finish_file()
        self._open_file()
