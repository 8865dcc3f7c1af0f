"""Read rosbag2 MCAP bags: a bag directory (``metadata.yaml`` + files), a bare ``.mcap``, or a
split bag, with messages merged into receive-time order across files.

Sources of topic information, in order of trust: the MCAP channel and schema records (what was
actually stored), then ``metadata.yaml`` for what a channel lacks (older rosbag2 left channel
QoS empty). A directory without ``metadata.yaml`` (a recorder killed with ``kill -9``) is read
from its ``*.mcap`` files in split order.

Truncated files are expected after a crash: a file whose footer/summary cannot be read is
scanned record by record from the start, and the scan stops at the first record that is
incomplete or corrupt. Everything before that point is yielded; the problem is reported in
:attr:`BagReader.problems` and as a :class:`BagTruncatedWarning`, never silently.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import heapq
import os
from pathlib import Path
import re
from typing import Any, Iterable, Iterator
import warnings

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk, StreamReader

from .errors import BagReadError, BagTruncatedWarning
from .metadata import (BagMetadata, FileInfo, METADATA_FILENAME, TIME_MAX, TopicInfo,
                       TopicMetadata)
from .msgdefs import import_message_type
from .qos import parse_profiles

__all__ = ['BagMessage', 'FileIndex', 'BagReader', 'open_bag_files', 'index_file']

_MAGIC = b'\x89MCAP0\r\n'


@dataclass(frozen=True)
class BagMessage:
    """One stored message: CDR ``data`` as recorded, receive time ``timestamp_ns``."""

    topic: str
    msgtype: str
    timestamp_ns: int
    publish_time_ns: int
    data: bytes
    connection: TopicMetadata


@dataclass
class FileIndex:
    """What one MCAP file holds, from its summary or from a linear scan."""

    path: Path
    complete: bool
    channels: dict[int, Channel] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = TIME_MAX
    end_ns: int = 0
    problem: str | None = None
    rosbag2_metadata: str | None = None

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


def _split_key(path: Path) -> tuple[Any, ...]:
    m = re.search(r'_(\d+)\.mcap$', path.name)
    return (0, int(m.group(1)), path.name) if m else (1, 0, path.name)


def open_bag_files(path: str | os.PathLike[str]) -> tuple[list[Path], BagMetadata | None]:
    """The MCAP files of a bag path (directory or file) in split order, and its metadata."""
    p = Path(path)
    if p.is_file():
        return [p], None
    if not p.is_dir():
        raise BagReadError(f'no bag at {p}: not a directory or .mcap file')
    meta: BagMetadata | None = None
    if (p / METADATA_FILENAME).is_file():
        meta = BagMetadata.load(p)
        if meta.storage_identifier not in ('mcap', ''):
            raise BagReadError(f'{p}: storage {meta.storage_identifier!r} is not supported '
                               '(only mcap)')
        if meta.compression_mode:
            raise BagReadError(f'{p}: rosbag2 {meta.compression_mode} compression '
                               f'({meta.compression_format}) is not supported; decompress '
                               'with `ros2 bag convert` first')
    listed = [p / rel for rel in (meta.relative_file_paths if meta else [])]
    files = [f for f in listed if f.is_file()]
    # files on disk but not in metadata (a crash after a split) are read too
    extra = sorted((f for f in p.glob('*.mcap') if f not in files), key=_split_key)
    files = sorted(files + extra, key=_split_key) if extra else files
    if not files:
        raise BagReadError(f'{p}: no .mcap files in the bag')
    return files, meta


def _index_complete(path: Path) -> FileIndex | None:
    """Index from the summary section; None when the file has no usable footer/summary."""
    try:
        with open(path, 'rb') as fh:
            reader = SeekingReader(fh)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None
            idx = FileIndex(path, True, dict(summary.channels), dict(summary.schemas))
            st = summary.statistics
            idx.counts = {cid: int(n) for cid, n in st.channel_message_counts.items()}
            for cid in idx.channels:
                idx.counts.setdefault(cid, 0)
            if st.message_count:
                idx.start_ns, idx.end_ns = st.message_start_time, st.message_end_time
            for rec in reader.iter_metadata():
                if rec.name == 'rosbag2':
                    idx.rosbag2_metadata = rec.metadata.get('serialized_metadata')
            return idx
    except (McapError, OSError, ValueError, EOFError, KeyError, IndexError):
        return None
    except Exception:  # noqa: BLE001  any other decoding failure also means "not complete"
        return None


def _scan(path: Path, idx: FileIndex | None = None) -> Iterator[tuple[Channel, Message]]:
    """Records of a possibly truncated file in file order; fills ``idx`` as it goes."""
    with open(path, 'rb') as fh:
        head = fh.read(len(_MAGIC))
        if head != _MAGIC:
            raise BagReadError(f'{path}: not an MCAP file (bad magic {head[:8]!r})')
        fh.seek(0)
        records = StreamReader(fh, emit_chunks=True, record_size_limit=1 << 32).records
        channels: dict[int, Channel] = {}
        good = 0
        while True:
            try:
                rec = next(records)
            except StopIteration:
                return
            except Exception as e:  # noqa: BLE001  past a crash point every error means "stop"
                if idx is not None:
                    idx.problem = (f'{path.name} is truncated or corrupt after byte {good} '
                                   f'of {path.stat().st_size} ({type(e).__name__}); '
                                   'reading the valid prefix only')
                return
            good = fh.tell()
            inner: Iterable[Any]
            if isinstance(rec, Chunk):
                try:
                    inner = breakup_chunk(rec)
                except Exception as e:  # noqa: BLE001
                    if idx is not None:
                        idx.problem = (f'{path.name}: a chunk is corrupt ({type(e).__name__}); '
                                       'reading the messages before it only')
                    return
            else:
                inner = (rec,)
            for r in inner:
                if isinstance(r, Schema):
                    if idx is not None:
                        idx.schemas[r.id] = r
                elif isinstance(r, Channel):
                    channels[r.id] = r
                    if idx is not None:
                        idx.channels[r.id] = r
                        idx.counts.setdefault(r.id, 0)
                elif isinstance(r, Message):
                    ch = channels.get(r.channel_id)
                    if ch is None:
                        continue
                    if idx is not None:
                        idx.counts[r.channel_id] = idx.counts.get(r.channel_id, 0) + 1
                        idx.start_ns = min(idx.start_ns, r.log_time)
                        idx.end_ns = max(idx.end_ns, r.log_time)
                    yield ch, r
                elif isinstance(r, Metadata) and r.name == 'rosbag2' and idx is not None:
                    idx.rosbag2_metadata = r.metadata.get('serialized_metadata')
                elif isinstance(r, (DataEnd, Footer)):
                    pass


def index_file(path: str | os.PathLike[str]) -> FileIndex:
    """Index one MCAP file, falling back to a tolerant scan when its summary is missing."""
    p = Path(path)
    idx = _index_complete(p)
    if idx is not None:
        return idx
    idx = FileIndex(p, False)
    for _ in _scan(p, idx):
        pass
    if idx.problem is None:
        idx.problem = f'{p.name} has no summary section (not closed cleanly)'
    return idx


class BagReader:
    """Read a bag directory, a bare ``.mcap`` or a split bag.

    >>> with BagReader('run1') as bag:                                 # doctest: +SKIP
    ...     for m in bag.messages(['/map']):
    ...         grid = bag.deserialize(m)
    """

    def __init__(self, path: str | os.PathLike[str], *, warn: bool = True) -> None:
        self.path = Path(path)
        self.files, self.metadata = open_bag_files(self.path)
        self.indexes = [index_file(f) for f in self.files]
        self.problems = [i.problem for i in self.indexes if i.problem]
        if self.metadata is not None:
            listed = {self.path / r for r in self.metadata.relative_file_paths}
            missing = sorted(str(p.name) for p in listed if not p.is_file())
            if missing:
                self.problems.append(f'files listed in metadata.yaml are missing: '
                                     f'{", ".join(missing)}')
        if warn:
            for problem in self.problems:
                warnings.warn(f'{self.path}: {problem}', BagTruncatedWarning, stacklevel=2)
        self.topics: dict[str, TopicMetadata] = {}
        self.counts: dict[str, int] = {}
        self.definitions: dict[str, str] = {}
        self._build_topics()

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Nothing is held open between calls; present for symmetry with the writer."""

    # -- summary ---------------------------------------------------------------------------
    def _build_topics(self) -> None:
        stored: dict[str, TopicMetadata] = {}
        if self.metadata is not None:
            stored = {t.topic_metadata.name: t.topic_metadata for t in self.metadata.topics}
        for idx in self.indexes:
            for cid, ch in idx.channels.items():
                schema = idx.schemas.get(ch.schema_id)
                msgtype = schema.name if schema is not None else ''
                if schema is not None and schema.data:
                    self.definitions.setdefault(msgtype, schema.data.decode('utf-8', 'replace'))
                prior = stored.get(ch.topic)
                qos = parse_profiles(ch.metadata.get('offered_qos_profiles'))
                if not qos and prior is not None:
                    qos = prior.offered_qos_profiles
                if not msgtype and prior is not None:
                    msgtype = prior.type
                digest = ch.metadata.get('topic_type_hash', '') or (
                    prior.type_description_hash if prior is not None else '')
                if ch.topic not in self.topics:
                    self.topics[ch.topic] = TopicMetadata(
                        ch.topic, msgtype, ch.message_encoding or 'cdr', qos, digest)
                    self.counts[ch.topic] = 0
                self.counts[ch.topic] += idx.counts.get(cid, 0)
        for name, meta in stored.items():  # topics declared but never written to a file
            if name not in self.topics:
                self.topics[name] = meta
                self.counts[name] = 0

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    @property
    def start_time_ns(self) -> int:
        return min((i.start_ns for i in self.indexes if i.message_count), default=0)

    @property
    def end_time_ns(self) -> int:
        return max((i.end_ns for i in self.indexes if i.message_count), default=0)

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_time_ns - self.start_time_ns) if self.message_count else 0

    @property
    def complete(self) -> bool:
        """True when every file was closed cleanly and nothing is missing."""
        return not self.problems

    def info(self) -> BagMetadata:
        """Metadata computed from the files' content (what ``repair`` writes)."""
        files = [FileInfo(i.path.name, i.start_ns if i.message_count else TIME_MAX,
                          max(0, i.end_ns - i.start_ns) if i.message_count else 0,
                          i.message_count) for i in self.indexes]
        base = self.metadata
        return BagMetadata(
            starting_time_ns=self.start_time_ns if self.message_count else TIME_MAX,
            duration_ns=self.duration_ns, message_count=self.message_count,
            topics=[TopicInfo(m, self.counts[n]) for n, m in self.topics.items()],
            relative_file_paths=[f.path for f in files], files=files,
            custom_data=base.custom_data if base else None,
            ros_distro=(base.ros_distro if base and base.ros_distro else 'jazzy'))

    # -- messages --------------------------------------------------------------------------
    def _file_messages(self, idx: FileIndex, topics: set[str] | None, start_ns: int | None,
                       end_ns: int | None) -> Iterator[BagMessage]:
        def keep(topic: str, t: int) -> bool:
            return ((topics is None or topic in topics) and
                    (start_ns is None or t >= start_ns) and (end_ns is None or t < end_ns))

        if idx.complete:
            with open(idx.path, 'rb') as fh:
                reader = SeekingReader(fh)
                for _, ch, msg in reader.iter_messages(log_time_order=True):
                    if keep(ch.topic, msg.log_time):
                        yield self._wrap(ch, msg)
            return
        # truncated: the valid prefix, sorted (chunks may overlap in time)
        items = [(m.log_time, n, ch, m) for n, (ch, m) in enumerate(_scan(idx.path))
                 if keep(ch.topic, m.log_time)]
        items.sort(key=lambda x: (x[0], x[1]))
        for _, _, ch, m in items:
            yield self._wrap(ch, m)

    def _wrap(self, ch: Channel, msg: Message) -> BagMessage:
        meta = self.topics[ch.topic]
        return BagMessage(ch.topic, meta.type, msg.log_time, msg.publish_time, bytes(msg.data),
                          meta)

    def messages(self, topics: Iterable[str] | None = None, *, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages in receive-time order (ties keep file order), optionally filtered."""
        wanted = set(topics) if topics is not None else None
        streams = [self._file_messages(i, wanted, start_ns, end_ns) for i in self.indexes]
        if len(streams) == 1:
            yield from streams[0]
            return
        yield from heapq.merge(*streams, key=lambda m: m.timestamp_ns)

    def deserialize(self, message: BagMessage) -> Any:
        """The rclpy message object of a stored CDR payload (type must be installed)."""
        from rclpy.serialization import deserialize_message
        return deserialize_message(message.data, import_message_type(message.msgtype))
