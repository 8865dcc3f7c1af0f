"""Recover a bag whose recorder died (``kill -9``, power loss, disk full) or whose files were
damaged on disk.

What such a bag holds: MCAP files with every chunk flushed before the crash, but no summary
section, statistics or footer in the last file, and no ``metadata.yaml``; or files in which
some bytes changed (a chunk, a chunk header, the summary). Repair checks every chunk of every
file (:meth:`.reader.BagReader.verify`), then rewrites each file that was not closed cleanly or
holds damage from what is intact: the valid prefix of a truncated file, every undamaged chunk of
a damaged one (a damaged summary is rebuilt from the data section). The rewrite keeps schemas,
channels, message order and chunk compression, and adds a Statistics record, CRCs and the
``rosbag2`` metadata record (the bag's metadata, as rosbag2's MCAP plugin writes it into each
file). ``metadata.yaml`` is written from the content. The original of each rewritten file is
kept beside it as ``<file>.bak`` unless ``backup=False``. Running it on a healthy bag only
refreshes ``metadata.yaml``.

This is the recovery ``ros2 bag reindex`` offers for sqlite3 bags, done for MCAP.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path

from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer as McapWriter

from .errors import BagReadError, BagWriteError
from .integrity import DamagedChunk
from .metadata import BagMetadata, FileInfo, TIME_MAX
from .reader import _summary_messages, BagReader, FileIndex, scan_file
from .writer import LIBRARY

__all__ = ['RepairReport', 'repair_bag']


@dataclass
class RepairReport:
    """What :func:`repair_bag` did."""

    path: Path
    rewritten: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    damaged: list[DamagedChunk] = field(default_factory=list)
    message_count: int = 0
    metadata: BagMetadata | None = None

    @property
    def dropped_messages(self) -> int:
        """Messages that were in damaged chunks (those whose count was readable)."""
        return sum(d.messages or 0 for d in self.damaged)


def _chunk_compression(path: Path) -> CompressionType:
    try:
        with open(path, 'rb') as fh:
            for rec in StreamReader(fh, emit_chunks=True).records:
                if isinstance(rec, Chunk):
                    return {'zstd': CompressionType.ZSTD,
                            'lz4': CompressionType.LZ4}.get(rec.compression,
                                                            CompressionType.NONE)
    except Exception:  # noqa: BLE001  a truncated file ends the search, nothing more
        pass
    return CompressionType.NONE


def _intact_messages(idx: FileIndex) -> list[tuple[Channel, Message]]:
    """Every undamaged message of a file in log-time order (ties keep file order)."""
    if idx.layout is not None:
        return list(_summary_messages(idx, None, None, None, True))
    items = list(enumerate(scan_file(idx.path)))
    items.sort(key=lambda x: (x[1][1].log_time, x[0]))
    return [item for _, item in items]


def _rewrite(idx: FileIndex, messages: list[tuple[Channel, Message]], record: str,
             backup: bool) -> None:
    src = idx.path
    tmp = src.with_name(src.name + '.repair')
    try:
        with open(tmp, 'wb') as fh:
            w = McapWriter(fh, compression=_chunk_compression(src), enable_data_crcs=True)
            w.start('ros2', LIBRARY)
            schema_ids: dict[int, int] = {}
            channel_ids: dict[int, int] = {}
            for cid, ch in sorted(idx.channels.items()):
                sid = 0
                if ch.schema_id and ch.schema_id in idx.schemas:
                    if ch.schema_id not in schema_ids:
                        s = idx.schemas[ch.schema_id]
                        schema_ids[ch.schema_id] = w.register_schema(s.name, s.encoding, s.data)
                    sid = schema_ids[ch.schema_id]
                channel_ids[cid] = w.register_channel(ch.topic, ch.message_encoding, sid,
                                                      dict(ch.metadata))
            for ch, m in messages:
                w.add_message(channel_ids[ch.id], m.log_time, m.data, m.publish_time,
                              m.sequence)
            w.add_metadata('rosbag2', {'serialized_metadata': record})
            w.finish()
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise BagWriteError(f'cannot rewrite {src}: {e.strerror or e}') from None
    if backup:
        os.replace(src, src.with_name(src.name + '.bak'))
    os.replace(tmp, src)


def _needs_rewrite(idx: FileIndex) -> bool:
    return not idx.complete or bool(idx.damaged) or idx.problem is not None


def _exact_metadata(reader: BagReader, rebuilt: dict[str, list[tuple[Channel, Message]]]
                    ) -> BagMetadata:
    """The bag's metadata after the rewrite: rebuilt files described by what they will hold."""
    meta = reader.info()
    for f in meta.files:
        msgs = rebuilt.get(f.path)
        if msgs is None:
            continue
        times = [m.log_time for _, m in msgs]
        f.message_count = len(msgs)
        f.starting_time_ns = min(times) if times else TIME_MAX
        f.duration_ns = max(times) - min(times) if times else 0
    counted = [f for f in meta.files if f.message_count]
    meta.message_count = sum(f.message_count for f in meta.files)
    meta.starting_time_ns = min((f.starting_time_ns for f in counted), default=TIME_MAX)
    end = max((f.starting_time_ns + f.duration_ns for f in counted), default=0)
    meta.duration_ns = max(0, end - meta.starting_time_ns) if counted else 0
    meta.files = [FileInfo(f.path, f.starting_time_ns, f.duration_ns, f.message_count)
                  for f in meta.files]
    return meta


def repair_bag(path: str | os.PathLike[str], *, backup: bool = True) -> RepairReport:
    """Make the bag at ``path`` (a directory) complete and undamaged again; see the module
    docstring."""
    p = Path(path)
    if not p.is_dir():
        raise BagReadError(f'{p}: repair needs a bag directory')
    reader = BagReader(p, warn=False, skip_damaged=True)
    report = RepairReport(p, damaged=reader.verify())
    report.problems = list(reader.problems)
    rebuilt = {idx.path.name: _intact_messages(idx) for idx in reader.indexes
               if _needs_rewrite(idx)}
    meta = _exact_metadata(reader, rebuilt)
    record = meta.to_yaml(wrapped=False)
    for idx in reader.indexes:
        if idx.path.name in rebuilt:
            _rewrite(idx, rebuilt[idx.path.name], record, backup)
            report.rewritten.append(idx.path.name)
    meta.save(p)
    report.metadata = meta
    report.message_count = meta.message_count
    return report
