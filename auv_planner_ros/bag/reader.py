"""Read rosbag2 MCAP bags: a bag directory (``metadata.yaml`` + files), a bare ``.mcap``, or a
split bag, with messages merged into receive-time order across files.

Sources of topic information, in order of trust: the MCAP channel and schema records (what was
actually stored), then ``metadata.yaml`` for what a channel lacks (older rosbag2 left channel
QoS empty). A directory without ``metadata.yaml`` (a recorder killed with ``kill -9``) is read
from its ``*.mcap`` files in split order.

Nothing damaged is read silently (:mod:`.integrity`): at open each file's summary CRC, index
ranges and data-section CRC are checked, and every chunk's CRC and header as it is decoded. A
failure raises :class:`BagCorruptError` naming the file, the chunk's byte offset, its topics and
time range; with ``skip_damaged=True`` the damaged chunks are skipped instead and listed in
:attr:`BagReader.damaged` (and :attr:`BagReader.problems`). :meth:`BagReader.verify` checks every
chunk up front (what ``bag info --check``, ``repair`` and ``replay`` do).

Truncated files are expected after a crash: a file whose footer/summary is missing is scanned
record by record from the start, and the scan stops at the first record that is incomplete.
Everything before that point is yielded; the problem is reported in :attr:`BagReader.problems`
and as a :class:`BagTruncatedWarning`, never silently.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import heapq
import os
from pathlib import Path
import re
import struct
from typing import Any, BinaryIO, Iterable, Iterator
import warnings

from mcap.data_stream import ReadDataStream
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Message, MessageIndex, Metadata,
                          Schema)
from mcap.stream_reader import StreamReader

from .errors import BagCorruptError, BagReadError, BagTruncatedWarning
from .integrity import (check_message_indexes, Damage, DamagedChunk, data_section_crc,
                        decode_chunk, Layout, MAGIC, read_chunk, read_layout,
                        read_message_indexes)
from .metadata import (BagMetadata, FileInfo, METADATA_FILENAME, TIME_MAX, TopicInfo,
                       TopicMetadata)
from .msgdefs import import_message_type
from .qos import parse_profiles

__all__ = ['BagMessage', 'FileIndex', 'BagReader', 'DamagedChunk', 'open_bag_files',
           'index_file', 'scan_file']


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
    """What one MCAP file holds, from its verified summary or from a linear scan."""

    path: Path
    complete: bool
    channels: dict[int, Channel] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = TIME_MAX
    end_ns: int = 0
    problem: str | None = None
    rosbag2_metadata: str | None = None
    layout: Layout | None = None
    damaged: list[DamagedChunk] = field(default_factory=list)
    index_damage: list[str] = field(default_factory=list)  # indexes bad, messages intact
    verified: bool = False  # every chunk decoded and checked (a scan does that as it goes)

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


def _damage_error(damaged: list[DamagedChunk]) -> BagCorruptError:
    more = f' (and {len(damaged) - 1} more damaged chunks)' if len(damaged) > 1 else ''
    return BagCorruptError(f'{damaged[0].describe()}{more}; read it with '
                           'skip_damaged / --skip-damaged-chunks to skip them, or rewrite it '
                           'without them with `auv-planner bag repair`', damaged)


def _record_damage(idx: FileIndex, offset: int, reason: str, tolerant: bool, *,
                   ci: ChunkIndex | None = None, fh: BinaryIO | None = None,
                   indexes: list[MessageIndex] | None = None,
                   times: tuple[int, int] | None = None) -> DamagedChunk:
    """A damaged chunk: its topics and message count from its message index when readable;
    raised in strict mode, listed (and its messages uncounted) in tolerant mode."""
    if any(d.offset == offset for d in idx.damaged):
        return next(d for d in idx.damaged if d.offset == offset)
    per_channel: dict[int, int] | None = None
    if indexes is not None:
        per_channel = {mi.channel_id: len(mi.records) for mi in indexes}
    elif ci is not None and fh is not None and ci.message_index_offsets:
        try:
            per_channel = {c: len(mi.records) for c, mi in read_message_indexes(fh, ci).items()}
        except (Damage, OSError, ValueError, KeyError, struct.error):
            per_channel = None
    ids = per_channel or (ci.message_index_offsets if ci is not None else {})
    topics = tuple(sorted({idx.channels[c].topic for c in ids if c in idx.channels}))
    if times is None:
        times = (ci.message_start_time, ci.message_end_time) if ci is not None else (0, 0)
    d = DamagedChunk(str(idx.path), offset, topics, times[0], times[1],
                     None if per_channel is None else sum(per_channel.values()), reason)
    if not tolerant:
        raise _damage_error([d])
    idx.damaged.append(d)
    if idx.complete and per_channel is not None:  # a scan never counted them
        for c, n in per_channel.items():
            idx.counts[c] = max(0, idx.counts.get(c, 0) - n)
    return d


def _unlocated(idx: FileIndex, reason: str, tolerant: bool) -> None:
    """Damage no chunk check explains (index or metadata records): all messages are intact."""
    text = f'{idx.path.name}: {reason}'
    if not tolerant:
        raise BagCorruptError(f'{idx.path}: {reason}')
    idx.problem = text if idx.problem is None else f'{idx.problem}; {text}'


class _PendingDamage:
    """A damaged chunk met by a scan, completed by the message index records after it."""

    def __init__(self, offset: int, reason: str, chunk: Chunk) -> None:
        self.offset, self.reason = offset, reason
        self.times = (chunk.message_start_time, chunk.message_end_time)
        self.indexes: list[MessageIndex] = []


def scan_file(path: Path, *, idx: FileIndex | None = None, tolerant: bool = True
              ) -> Iterator[tuple[Channel, Message]]:
    """Messages of a file read front to back (no usable summary), in file order.

    With ``idx`` the index is filled as the scan goes, damaged chunks are recorded (or raised
    when not ``tolerant``) and the data-section CRC is checked when the DataEnd is reached.
    The scan stops at the first record that is incomplete (the crash point).
    """
    with open(path, 'rb') as fh:
        head = fh.read(len(MAGIC))
        if head != MAGIC:
            if not MAGIC.startswith(head):
                raise BagReadError(f'{path}: not an MCAP file (bad magic {head[:8]!r})')
            if idx is not None:  # created, then the writer died: nothing to read
                idx.problem = f'{path.name} ends after {len(head)} bytes, before any record'
            return
        fh.seek(0)
        records = StreamReader(fh, emit_chunks=True, record_size_limit=1 << 32).records
        channels: dict[int, Channel] = {}
        pending: _PendingDamage | None = None
        while True:
            start = fh.tell()
            try:
                rec = next(records)
            except StopIteration:
                rec = None
            except Exception as e:  # noqa: BLE001  past a crash point every error means "stop"
                if idx is not None:
                    idx.problem = (f'{path.name} is truncated or corrupt after byte {start} '
                                   f'of {path.stat().st_size} ({type(e).__name__}); '
                                   'reading the valid prefix only')
                rec = None
            if pending is not None and not isinstance(rec, MessageIndex):
                if idx is not None:
                    _record_damage(idx, pending.offset, pending.reason, tolerant,
                                   indexes=pending.indexes, times=pending.times)
                pending = None
            if rec is None:
                return
            inner: Iterable[Any] = (rec,)
            if isinstance(rec, Chunk):
                try:
                    inner = decode_chunk(rec, start)[1]
                except Damage as d:
                    pending = _PendingDamage(start, d.reason, rec)
                    continue
            elif isinstance(rec, MessageIndex) and pending is not None:
                pending.indexes.append(rec)
            elif isinstance(rec, DataEnd) and idx is not None and rec.data_section_crc:
                with open(path, 'rb') as other:
                    crc = data_section_crc(other, start)
                if crc != rec.data_section_crc and not idx.damaged:
                    _unlocated(idx, f'data section CRC mismatch (stored '
                                    f'0x{rec.data_section_crc:08x}, computed 0x{crc:08x}) '
                                    'outside any chunk', tolerant)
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


def _index_by_scan(path: Path, tolerant: bool) -> FileIndex:
    idx = FileIndex(path, False, verified=True)
    for _ in scan_file(path, idx=idx, tolerant=tolerant):
        pass
    return idx


def _rosbag2_record(fh: BinaryIO, layout: Layout) -> str | None:
    for mi in layout.metadata_indexes:
        if mi.name != 'rosbag2':
            continue
        try:
            fh.seek(mi.offset + 9)
            rec = Metadata.read(ReadDataStream(fh))
            return rec.metadata.get('serialized_metadata')
        except Exception:  # noqa: BLE001  an unreadable record is caught by the data CRC
            return None
    return None


def index_file(path: str | os.PathLike[str], *, tolerant: bool = False) -> FileIndex:
    """Index one MCAP file from its verified summary, or by a scan when it has none.

    Raises :class:`BagCorruptError` on damage unless ``tolerant`` (then a damaged summary
    falls back to a scan and damaged chunks are listed in ``damaged``).
    """
    p = Path(path)
    with open(p, 'rb') as fh:
        head = fh.read(len(MAGIC))
        if head != MAGIC and not MAGIC.startswith(head):
            raise BagReadError(f'{p}: not an MCAP file (bad magic {head[:8]!r})')
        size = os.fstat(fh.fileno()).st_size
        try:
            layout = read_layout(fh, size)
        except Damage as d:
            if not tolerant:
                raise BagCorruptError(f'{p}: summary section at byte {d.offset} is damaged: '
                                      f'{d.reason}') from None
            idx = _index_by_scan(p, tolerant)
            text = (f'{p.name}: summary section at byte {d.offset} is damaged ({d.reason}); '
                    'read by scanning the data section')
            idx.problem = text if idx.problem is None else f'{text}; {idx.problem}'
            return idx
        if layout is None or layout.statistics is None or (
                not layout.chunk_indexes and layout.statistics.message_count):
            idx = _index_by_scan(p, tolerant)
            if layout is not None:  # a valid file without the indexes we use: fully scanned
                idx.complete = True
            elif idx.problem is None:
                idx.problem = f'{p.name} has no summary section (not closed cleanly)'
            return idx
        idx = FileIndex(p, True, dict(layout.channels), dict(layout.schemas), layout=layout)
        st = layout.statistics
        idx.counts = {cid: int(n) for cid, n in st.channel_message_counts.items()}
        for cid in idx.channels:
            idx.counts.setdefault(cid, 0)
        if st.message_count:
            idx.start_ns, idx.end_ns = st.message_start_time, st.message_end_time
        idx.rosbag2_metadata = _rosbag2_record(fh, layout)
        if layout.data_crc:
            crc = data_section_crc(fh, layout.data_end)
            if crc != layout.data_crc:
                reason = (f'data section CRC mismatch (stored 0x{layout.data_crc:08x}, '
                          f'computed 0x{crc:08x})')
                _check_chunks(idx, fh)
                if not tolerant and idx.damaged:
                    raise _damage_error(idx.damaged)
                if not tolerant and idx.index_damage:
                    raise BagCorruptError(f'{p}: {reason}: {idx.index_damage[0]}')
                if not idx.damaged and not idx.index_damage:
                    _unlocated(idx, f'{reason} outside any chunk (index or metadata records)',
                               tolerant)
    return idx


def _check_chunks(idx: FileIndex, fh: BinaryIO) -> None:
    """Decode and check every chunk of a summarised file (header, CRC, message index)."""
    assert idx.layout is not None
    for ci in idx.layout.chunk_indexes:
        off = ci.chunk_start_offset
        try:
            data, _ = decode_chunk(read_chunk(fh, ci), off)
        except Damage as e:
            _record_damage(idx, off, e.reason, True, ci=ci, fh=fh)
            continue
        if not ci.message_index_offsets:
            continue
        try:
            check_message_indexes(read_message_indexes(fh, ci).values(), data, off)
        except (Damage, OSError, ValueError, KeyError, struct.error) as e:
            reason = e.reason if isinstance(e, Damage) else f'{type(e).__name__}: {e}'
            text = (f'{idx.path.name}: message index of the chunk at byte {off} is damaged: '
                    f'{reason} (the chunk\'s messages are intact)')
            idx.index_damage.append(text)
            idx.problem = text if idx.problem is None else f'{idx.problem}; {text}'
    idx.verified = True


def verify_file(idx: FileIndex) -> list[DamagedChunk]:
    """Check every chunk of an indexed file once; the damaged chunks of the file."""
    if not idx.verified:
        with open(idx.path, 'rb') as fh:
            _check_chunks(idx, fh)
    return idx.damaged


def _summary_messages(idx: FileIndex, channel_ids: set[int] | None, start_ns: int | None,
                      end_ns: int | None, tolerant: bool) -> Iterator[tuple[Channel, Message]]:
    """Messages of a summarised file in log-time order (ties: file order), chunks checked."""
    layout = idx.layout
    assert layout is not None
    chunks = [ci for ci in layout.chunk_indexes
              if (start_ns is None or ci.message_end_time >= start_ns) and
              (end_ns is None or ci.message_start_time < end_ns) and
              (channel_ids is None or not ci.message_index_offsets or
               not channel_ids.isdisjoint(ci.message_index_offsets))]
    chunks.sort(key=lambda ci: (ci.message_start_time, ci.chunk_start_offset))
    skip = {d.offset for d in idx.damaged}
    pending: list[tuple[int, int, int, Message]] = []
    horizon = -1
    with open(idx.path, 'rb') as fh:
        for ci in chunks:
            off = ci.chunk_start_offset
            if off in skip:
                continue
            if pending and ci.message_start_time > horizon:
                # no later chunk reaches back before this one: what is pending is final
                pending.sort(key=lambda x: x[:3])
                for item in pending:
                    yield layout.channels[item[3].channel_id], item[3]
                pending = []
            try:
                records = decode_chunk(read_chunk(fh, ci), off)[1]
            except Damage as d:
                _record_damage(idx, off, d.reason, tolerant, ci=ci, fh=fh)
                continue
            for n, r in enumerate(records):
                if (isinstance(r, Message) and r.channel_id in layout.channels and
                        (channel_ids is None or r.channel_id in channel_ids) and
                        (start_ns is None or r.log_time >= start_ns) and
                        (end_ns is None or r.log_time < end_ns)):
                    pending.append((r.log_time, off, n, r))
            horizon = max(horizon, ci.message_end_time)
        pending.sort(key=lambda x: x[:3])
        for item in pending:
            yield layout.channels[item[3].channel_id], item[3]


class BagReader:
    """Read a bag directory, a bare ``.mcap`` or a split bag.

    >>> with BagReader('run1') as bag:                                 # doctest: +SKIP
    ...     for m in bag.messages(['/map']):
    ...         grid = bag.deserialize(m)
    """

    def __init__(self, path: str | os.PathLike[str], *, warn: bool = True,
                 skip_damaged: bool = False) -> None:
        self.path = Path(path)
        self.skip_damaged = bool(skip_damaged)
        self.files, self.metadata = open_bag_files(self.path)
        self.indexes = [index_file(f, tolerant=self.skip_damaged) for f in self.files]
        self._missing: list[str] = []
        if self.metadata is not None:
            listed = {self.path / r for r in self.metadata.relative_file_paths}
            self._missing = sorted(str(p.name) for p in listed if not p.is_file())
        if warn:
            for problem in self.problems:
                warnings.warn(f'{self.path}: {problem}', BagTruncatedWarning, stacklevel=2)
        self.topics: dict[str, TopicMetadata] = {}
        self.counts: dict[str, int] = {}
        self.definitions: dict[str, str] = {}
        self._build_topics()

    @property
    def problems(self) -> list[str]:
        """Everything not as it should be: truncation, missing files, damaged chunks."""
        out = [i.problem for i in self.indexes if i.problem]
        if self._missing:
            out.append(f'files listed in metadata.yaml are missing: {", ".join(self._missing)}')
        return out + [d.describe() for d in self.damaged]

    @property
    def damaged(self) -> list[DamagedChunk]:
        """Damaged chunks found so far (all of them after :meth:`verify`)."""
        return [d for i in self.indexes for d in i.damaged]

    @property
    def dropped_messages(self) -> int:
        """Messages in the damaged chunks found so far (those whose count is known)."""
        return sum(d.messages or 0 for d in self.damaged)

    def verify(self) -> list[DamagedChunk]:
        """Decode and check every chunk of every file now; the damaged chunks.

        Raises :class:`BagCorruptError` listing them unless ``skip_damaged``; afterwards
        :attr:`counts` and :attr:`message_count` count only what :meth:`messages` delivers.
        """
        for idx in self.indexes:
            verify_file(idx)
        self._build_topics()
        damaged = self.damaged
        if damaged and not self.skip_damaged:
            raise _damage_error(damaged)
        faults = [f for i in self.indexes for f in i.index_damage]
        if faults and not self.skip_damaged:
            raise BagCorruptError(f'{self.path}: {faults[0]}')
        return damaged

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Nothing is held open between calls; present for symmetry with the writer."""

    # -- summary ---------------------------------------------------------------------------
    def _build_topics(self) -> None:
        self.topics, self.counts = {}, {}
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

    @property
    def recorded_metadata(self) -> BagMetadata | None:
        """The bag metadata a file's ``rosbag2`` record holds (the newest file that has one):
        what a bare ``.mcap`` or a bag without ``metadata.yaml`` says about itself."""
        for idx in reversed(self.indexes):
            if idx.rosbag2_metadata:
                try:
                    return BagMetadata.from_yaml(idx.rosbag2_metadata)
                except (BagReadError, ValueError, TypeError, KeyError):
                    continue
        return None

    def info(self) -> BagMetadata:
        """Metadata computed from the files' content (what ``repair`` writes)."""
        files = [FileInfo(i.path.name, i.start_ns if i.message_count else TIME_MAX,
                          max(0, i.end_ns - i.start_ns) if i.message_count else 0,
                          i.message_count) for i in self.indexes]
        base = self.metadata or self.recorded_metadata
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
        if idx.layout is not None:
            ids = None if topics is None else {c for c, ch in idx.layout.channels.items()
                                               if ch.topic in topics}
            before = len(idx.damaged)
            for ch, msg in _summary_messages(idx, ids, start_ns, end_ns, self.skip_damaged):
                yield self._wrap(ch, msg)
            if len(idx.damaged) != before:
                self._build_topics()
            return

        def keep(topic: str, t: int) -> bool:
            return ((topics is None or topic in topics) and
                    (start_ns is None or t >= start_ns) and (end_ns is None or t < end_ns))

        # scanned: the valid prefix, sorted (chunks may overlap in time)
        items = [(m.log_time, n, ch, m) for n, (ch, m) in enumerate(scan_file(idx.path))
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
