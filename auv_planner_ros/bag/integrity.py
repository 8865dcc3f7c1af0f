"""MCAP integrity: every check a file's own bytes allow, so damage is never read silently.

What an MCAP file carries to check itself (https://mcap.dev/spec): each Chunk's
``uncompressed_crc`` (CRC-32 of its decompressed records), the DataEnd record's
``data_section_crc`` (CRC-32 of every byte before it, magic included), the Footer's
``summary_crc`` (CRC-32 of the summary section through the footer's ``summary_offset_start``),
and the ChunkIndex records of the summary, which repeat each chunk's header fields (times,
sizes, compression) and give the byte ranges of the chunk and its MessageIndex records. A zero
CRC means "not computed" (rosbag2's C++ writer leaves the data-section CRC at zero) and is not
checked. Here those checks are made, and a failure is located: the file, the byte offset of the
damaged chunk, the topics it holds and its log-time range (:class:`DamagedChunk`).

Cost: the summary and data-section CRCs are one sequential ``zlib.crc32`` pass over the file
at open (hundreds of MB/s, far faster than decoding the messages); chunk CRCs are computed on
the decompressed bytes each reader decodes anyway.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from io import BytesIO
import struct
from typing import Any, BinaryIO, Iterable
import zlib

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, Message, MessageIndex, MetadataIndex,
                          Schema, Statistics)
from mcap.stream_reader import breakup_chunk, StreamReader

__all__ = ['MAGIC', 'DamagedChunk', 'Damage', 'Layout', 'read_layout', 'data_section_crc',
           'read_chunk', 'decode_chunk', 'read_message_indexes', 'check_message_indexes',
           'describe_times']

MAGIC = b'\x89MCAP0\r\n'
_FOOTER = struct.Struct('<BQQQI')      # opcode, length, summary_start, offset_start, crc
_DATA_END = struct.Struct('<BQI')      # opcode, length, data_section_crc
_RECORD = struct.Struct('<BQ')         # opcode, length
_MESSAGE_HEAD = struct.Struct('<HIQ')  # channel id, sequence, log time
_BLOCK = 1 << 22


class Damage(Exception):
    """A check failed at byte ``offset`` of a file (internal; callers turn it into errors)."""

    def __init__(self, reason: str, offset: int) -> None:
        super().__init__(reason)
        self.reason = reason
        self.offset = offset


@dataclass(frozen=True)
class DamagedChunk:
    """A chunk whose bytes fail a check; its messages are not delivered."""

    file: str
    offset: int
    topics: tuple[str, ...]
    start_ns: int
    end_ns: int
    messages: int | None  # from its message index; None when that is unreadable too
    reason: str

    def describe(self) -> str:
        n = 'unknown number of' if self.messages is None else str(self.messages)
        topics = ', '.join(self.topics) if self.topics else 'topics unknown'
        return (f'{self.file}: chunk at byte {self.offset} ({topics}; '
                f'{describe_times(self.start_ns, self.end_ns)}; {n} messages) is damaged: '
                f'{self.reason}')


def describe_times(start_ns: int, end_ns: int) -> str:
    def sec(ns: int) -> str:
        return f'{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}'
    return f'log time {sec(start_ns)}..{sec(end_ns)} s'


@dataclass
class Layout:
    """Where the parts of a complete file lie, from its footer and summary (both verified)."""

    size: int
    summary_start: int
    data_end: int
    data_crc: int
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    statistics: Statistics | None = None
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    metadata_indexes: list[MetadataIndex] = field(default_factory=list)

    def topics_of(self, ci: ChunkIndex) -> tuple[str, ...]:
        return tuple(sorted({self.channels[c].topic for c in ci.message_index_offsets
                             if c in self.channels}))


def _crc(fh: BinaryIO, start: int, end: int, crc: int = 0) -> int:
    fh.seek(start)
    left = end - start
    while left > 0:
        block = fh.read(min(_BLOCK, left))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


def data_section_crc(fh: BinaryIO, data_end: int) -> int:
    """CRC-32 of every byte before the DataEnd record, as the writer computes it."""
    return _crc(fh, 0, data_end)


def read_layout(fh: BinaryIO, size: int) -> Layout | None:
    """The verified summary of a file; ``None`` when it has no footer or no summary (a file
    whose writer was killed, or one written without a summary). Raises :class:`Damage` when
    the footer is present but the summary or the index ranges fail a check."""
    tail = _FOOTER.size + len(MAGIC)
    if size < len(MAGIC) * 2 + tail:
        return None
    fh.seek(size - tail)
    raw = fh.read(tail)
    if raw[-len(MAGIC):] != MAGIC:
        return None
    opcode, length, summary_start, offset_start, summary_crc = _FOOTER.unpack(raw[:-8])
    footer_at = size - tail
    if opcode != Opcode.FOOTER or length != 20:
        return None
    if summary_start == 0:
        return None
    if not len(MAGIC) < summary_start <= footer_at:
        raise Damage(f'footer points the summary at byte {summary_start}, outside the file',
                     footer_at)
    if summary_crc:
        computed = _crc(fh, summary_start, footer_at)
        computed = zlib.crc32(raw[:_FOOTER.size - 4], computed)
        if computed != summary_crc:
            raise Damage(f'summary CRC mismatch (stored 0x{summary_crc:08x}, computed '
                         f'0x{computed:08x})', summary_start)
    layout = _parse_summary(fh, size, summary_start, footer_at)
    _check_ranges(layout)
    return layout


def _parse_summary(fh: BinaryIO, size: int, summary_start: int, footer_at: int) -> Layout:
    fh.seek(summary_start - _DATA_END.size)
    opcode, length, data_crc = _DATA_END.unpack(fh.read(_DATA_END.size))
    if opcode != Opcode.DATA_END or length != 4:
        raise Damage('no DataEnd record before the summary', summary_start - _DATA_END.size)
    layout = Layout(size, summary_start, summary_start - _DATA_END.size, data_crc)
    fh.seek(summary_start)
    buf = fh.read(size - summary_start)
    try:
        for rec in StreamReader(BytesIO(buf), skip_magic=True,
                                record_size_limit=len(buf)).records:
            if isinstance(rec, Schema):
                layout.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                layout.channels[rec.id] = rec
            elif isinstance(rec, Statistics):
                layout.statistics = rec
            elif isinstance(rec, ChunkIndex):
                layout.chunk_indexes.append(rec)
            elif isinstance(rec, MetadataIndex):
                layout.metadata_indexes.append(rec)
    except Exception as e:  # noqa: BLE001  any parse failure of a CRC-less summary is damage
        raise Damage(f'summary records do not parse ({type(e).__name__}: {e})',
                     summary_start) from None
    return layout


def _check_ranges(layout: Layout) -> None:
    """Every chunk and message index the summary points at lies inside the data section."""
    first = len(MAGIC)
    for ci in layout.chunk_indexes:
        end = ci.chunk_start_offset + ci.chunk_length
        if ci.chunk_start_offset < first or end > layout.data_end:
            raise Damage(f'chunk index points at bytes {ci.chunk_start_offset}..{end}, outside '
                         f'the data section (..{layout.data_end})', ci.chunk_start_offset)
        idx_end = end + ci.message_index_length
        if idx_end > layout.data_end:
            raise Damage(f'message index of the chunk at byte {ci.chunk_start_offset} ends at '
                         f'{idx_end}, past the data section', ci.chunk_start_offset)
        for cid, off in ci.message_index_offsets.items():
            if not end <= off < idx_end:
                raise Damage(f'message index of channel {cid} at byte {off} is outside the '
                             f'range {end}..{idx_end} after its chunk', ci.chunk_start_offset)
            if cid not in layout.channels:
                raise Damage(f'chunk at byte {ci.chunk_start_offset} indexes channel {cid}, '
                             'which the summary does not define', ci.chunk_start_offset)
    st = layout.statistics
    if st is not None and sum(st.channel_message_counts.values()) != st.message_count:
        raise Damage('statistics: per-channel counts do not add up to the message count',
                     layout.summary_start)


def read_chunk(fh: BinaryIO, ci: ChunkIndex) -> Chunk:
    """The chunk record a ChunkIndex points at, its header checked against the index."""
    off = ci.chunk_start_offset
    fh.seek(off)
    head = fh.read(_RECORD.size)
    if len(head) < _RECORD.size:
        raise Damage('file ends inside the chunk', off)
    opcode, length = _RECORD.unpack(head)
    if opcode != Opcode.CHUNK:
        raise Damage(f'expected a chunk record, found opcode 0x{opcode:02x}', off)
    if _RECORD.size + length != ci.chunk_length:
        raise Damage(f'chunk record length {length} disagrees with its index '
                     f'({ci.chunk_length - _RECORD.size})', off)
    body = fh.read(length)
    try:
        chunk = Chunk.read(ReadDataStream(BytesIO(body)))
    except Exception as e:  # noqa: BLE001
        raise Damage(f'chunk header does not parse ({type(e).__name__})', off) from None
    fields = (('message_start_time', chunk.message_start_time, ci.message_start_time),
              ('message_end_time', chunk.message_end_time, ci.message_end_time),
              ('compression', chunk.compression, ci.compression),
              ('compressed size', len(chunk.data), ci.compressed_size),
              ('uncompressed size', chunk.uncompressed_size, ci.uncompressed_size))
    for name, got, want in fields:
        if got != want:
            raise Damage(f'chunk header {name} {got!r} disagrees with the chunk index '
                         f'({want!r})', off)
    return chunk


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == 'zstd':
        import zstandard
        return zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size)
    if chunk.compression == 'lz4':
        import lz4.frame
        return lz4.frame.decompress(chunk.data)
    if chunk.compression:
        raise ValueError(f'unknown compression {chunk.compression!r}')
    return bytes(chunk.data)


def decode_chunk(chunk: Chunk, offset: int) -> tuple[bytes, list[Any]]:
    """Decompressed bytes and records of a chunk; :class:`Damage` when a check fails."""
    try:
        data = _decompress(chunk)
    except Exception as e:  # noqa: BLE001  zstd/lz4 raise their own error types
        raise Damage(f'{chunk.compression} decompression failed ({type(e).__name__})',
                     offset) from None
    if len(data) != chunk.uncompressed_size:
        raise Damage(f'decompressed to {len(data)} bytes, header says '
                     f'{chunk.uncompressed_size}', offset)
    if chunk.uncompressed_crc:
        crc = zlib.crc32(data)
        if crc != chunk.uncompressed_crc:
            raise Damage(f'chunk CRC mismatch (stored 0x{chunk.uncompressed_crc:08x}, '
                         f'computed 0x{crc:08x})', offset)
    plain = Chunk(compression='', data=data, message_end_time=chunk.message_end_time,
                  message_start_time=chunk.message_start_time, uncompressed_crc=0,
                  uncompressed_size=len(data))
    try:
        records = breakup_chunk(plain)
    except Exception as e:  # noqa: BLE001
        raise Damage(f'chunk records do not parse ({type(e).__name__})', offset) from None
    for r in records:
        if isinstance(r, Message) and not (chunk.message_start_time <= r.log_time
                                           <= chunk.message_end_time):
            raise Damage(f'a message at {r.log_time} lies outside the chunk header\'s time '
                         'range', offset)
    return data, records


def read_message_indexes(fh: BinaryIO, ci: ChunkIndex) -> dict[int, MessageIndex]:
    """The MessageIndex records after a chunk, per channel; :class:`Damage` if unreadable."""
    out: dict[int, MessageIndex] = {}
    for cid, off in ci.message_index_offsets.items():
        fh.seek(off)
        head = fh.read(_RECORD.size)
        opcode, length = _RECORD.unpack(head)
        if opcode != Opcode.MESSAGE_INDEX:
            raise Damage(f'no message index record at byte {off}', ci.chunk_start_offset)
        try:
            mi = MessageIndex.read(ReadDataStream(BytesIO(fh.read(length))))
        except Exception as e:  # noqa: BLE001
            raise Damage(f'message index at byte {off} does not parse ({type(e).__name__})',
                         ci.chunk_start_offset) from None
        if mi.channel_id != cid:
            raise Damage(f'message index at byte {off} is for channel {mi.channel_id}, the '
                         f'chunk index says {cid}', ci.chunk_start_offset)
        out[cid] = mi
    return out


def message_offsets(data: bytes) -> set[tuple[int, int, int]]:
    """(channel, log time, offset) of every Message record in decompressed chunk bytes."""
    out = set()
    pos, end = 0, len(data)
    while pos + _RECORD.size <= end:
        opcode, length = _RECORD.unpack_from(data, pos)
        if opcode == Opcode.MESSAGE:
            cid, _, log_time = _MESSAGE_HEAD.unpack_from(data, pos + _RECORD.size)
            out.add((cid, log_time, pos))
        pos += _RECORD.size + length
    return out


def check_message_indexes(indexes: Iterable[MessageIndex], data: bytes, offset: int) -> None:
    """Each message index entry points at a Message of its channel and time, and every
    message of the chunk is indexed."""
    listed = {(mi.channel_id, t, off) for mi in indexes for t, off in mi.records}
    actual = message_offsets(data)
    if listed != actual:
        bad = sorted(listed - actual)[:1] or sorted(actual - listed)[:1]
        raise Damage(f'message index disagrees with the chunk content (entry {bad[0]} of '
                     '(channel, log time, offset))', offset)
