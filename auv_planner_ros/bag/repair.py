"""Recover a bag whose recorder died (``kill -9``, power loss, disk full).

What such a bag holds: MCAP files with every chunk flushed before the crash, but no summary
section, statistics or footer in the last file, and no ``metadata.yaml``. Repair scans each file
that was not closed cleanly up to its first incomplete record, rewrites the valid prefix as a
complete MCAP file (same schemas, channels, message order and chunk compression, a Statistics
record and the ``rosbag2`` metadata record), and writes ``metadata.yaml`` from the content.
The original of each rewritten file is kept beside it as ``<file>.bak`` unless
``backup=False``. Running it on a healthy bag only refreshes ``metadata.yaml``.

This is the recovery ``ros2 bag reindex`` offers for sqlite3 bags, done for MCAP.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path

from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer as McapWriter

from .errors import BagReadError, BagWriteError
from .metadata import BagMetadata
from .reader import _scan, BagReader, FileIndex, index_file, open_bag_files
from .writer import LIBRARY

__all__ = ['RepairReport', 'repair_bag']


@dataclass
class RepairReport:
    """What :func:`repair_bag` did."""

    path: Path
    rewritten: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    message_count: int = 0
    metadata: BagMetadata | None = None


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


def _rewrite(idx: FileIndex, backup: bool) -> None:
    src = idx.path
    tmp = src.with_name(src.name + '.repair')
    messages = sorted(enumerate(_scan(src)), key=lambda x: (x[1][1].log_time, x[0]))
    try:
        with open(tmp, 'wb') as fh:
            w = McapWriter(fh, compression=_chunk_compression(src))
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
            for _, (ch, m) in messages:
                w.add_message(channel_ids[ch.id], m.log_time, m.data, m.publish_time,
                              m.sequence)
            if idx.rosbag2_metadata:
                w.add_metadata('rosbag2', {'serialized_metadata': idx.rosbag2_metadata})
            w.finish()
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise BagWriteError(f'cannot rewrite {src}: {e.strerror or e}') from None
    if backup:
        os.replace(src, src.with_name(src.name + '.bak'))
    os.replace(tmp, src)


def repair_bag(path: str | os.PathLike[str], *, backup: bool = True) -> RepairReport:
    """Make the bag at ``path`` (a directory) complete again; see the module docstring."""
    p = Path(path)
    if not p.is_dir():
        raise BagReadError(f'{p}: repair needs a bag directory')
    files, _ = open_bag_files(p)
    report = RepairReport(p)
    for f in files:
        idx = index_file(f)
        if idx.complete:
            continue
        report.problems.append(idx.problem or f'{f.name} was not closed cleanly')
        _rewrite(idx, backup)
        report.rewritten.append(f.name)
    reader = BagReader(p, warn=False)
    meta = reader.info()
    if reader.metadata is not None and reader.metadata.custom_data:
        meta.custom_data = reader.metadata.custom_data
    meta.save(p)
    report.metadata = meta
    report.message_count = meta.message_count
    return report
