"""Write the new tail of an annotated MCAP into a file, one chunk in memory at a time.

The tail is every byte that goes after the cut (the original data end): topolog's own zstd chunks
and their message indexes, the metadata records, a new DataEnd, the summary (original records plus
the new ones, merged statistics, summary offsets) and the footer. :func:`write_tail` writes it to
a temporary file from messages that arrive already sorted, so its memory is one chunk (1 MiB by
default) plus the summary (a chunk index per chunk: about 100 bytes per MiB of annotations),
whatever the number of messages. The bytes are those the sink always wrote: a function of the
original tail and the messages only.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from typing import IO

import zstandard
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from topolog.output.faults import checkpoint
from topolog.output.mcap_layout import MAGIC, Summary, serialize

_MESSAGE_HEAD = struct.Struct(
    "<BQHIQQ"
)  # opcode, length, channel, sequence, log_time, publish_time
_U64 = (1 << 64) - 1
_U32 = (1 << 32) - 1
_U16 = (1 << 16) - 1


@dataclass(frozen=True)
class TailPlan:
    """What the tail is built on and of, besides its messages.

    Attributes
    ----------
    cut : int
        File offset of the tail's first byte (its records' offsets are absolute).
    data_crc : int
        CRC of the original data section (0: the original had none, so neither has the result).
    summary : Summary
        The original summary, whose records are kept.
    schemas, channels : tuple
        The new schemas and channels (written at the start of the first chunk).
    metadata : dict of str to dict of str to str
        Every metadata record to write, by name, in order.
    chunk_size : int
        Uncompressed bytes per chunk.
    level : int
        zstd level.
    """

    cut: int
    data_crc: int
    summary: Summary
    schemas: tuple[Schema, ...]
    channels: tuple[Channel, ...]
    metadata: Mapping[str, Mapping[str, str]]
    chunk_size: int
    level: int


class _Out:
    """A file written from its start, with its position and the running CRC of what went in."""

    def __init__(self, handle: IO[bytes], cut: int) -> None:
        self.handle = handle
        self.cut = cut
        self.length = 0
        self.crc = 0

    @property
    def offset(self) -> int:
        """Absolute file offset (in the annotated log) of the next byte."""
        return self.cut + self.length

    def write(self, data: bytes | bytearray | memoryview) -> None:
        self.handle.write(data)
        self.length += len(data)
        self.crc = zlib.crc32(data, self.crc)


def write_tail(
    handle: IO[bytes], plan: TailPlan, messages: Iterable[tuple[int, int, int, bytes]]
) -> int:
    """Write the whole tail to ``handle`` (positioned at its start); return its length.

    Parameters
    ----------
    handle : binary file
        Written sequentially; the caller flushes and syncs it.
    plan : TailPlan
    messages : iterable of (log_time, channel_id, publish_time, data)
        Sorted by ``(log_time, channel_id, insertion order)``.

    Returns
    -------
    int
        Bytes written.
    """
    out = _Out(handle, plan.cut)
    out.crc = plan.data_crc
    compressor = zstandard.ZstdCompressor(level=plan.level)
    chunk_indexes: list[ChunkIndex] = []
    defs = b"".join(serialize(s) for s in plan.schemas)
    defs += b"".join(serialize(c) for c in plan.channels)
    chunk = bytearray(defs)
    index: dict[int, list[tuple[int, int]]] = {}
    times: list[int] = []

    def flush() -> None:
        data = bytes(chunk)
        packed = compressor.compress(data)
        body = struct.pack("<QQQI", times[0], times[1], len(data), zlib.crc32(data))
        body += struct.pack("<I", 4) + b"zstd" + struct.pack("<Q", len(packed))
        start = out.offset
        out.write(struct.pack("<BQ", Opcode.CHUNK, len(body) + len(packed)))
        out.write(body)
        out.write(packed)
        length = out.offset - start
        offsets: dict[int, int] = {}
        for cid in sorted(index):
            offsets[cid] = out.offset
            out.write(serialize(MessageIndex(channel_id=cid, records=index[cid])))
        chunk_indexes.append(
            ChunkIndex(
                message_start_time=times[0],
                message_end_time=times[1],
                chunk_start_offset=start,
                chunk_length=length,
                message_index_offsets=offsets,
                message_index_length=out.offset - start - length,
                compression="zstd",
                compressed_size=len(packed),
                uncompressed_size=len(data),
            )
        )
        chunk.clear()
        index.clear()
        times.clear()
        checkpoint("tail_piece_built")

    counts: dict[int, int] = {}
    n = 0
    first = last = 0
    for log_time, cid, publish, data in messages:
        seq = counts.get(cid, 0)
        counts[cid] = seq + 1
        if not n:
            first = log_time
        n += 1
        last = log_time  # sorted: the last is the latest
        index.setdefault(cid, []).append((log_time, len(chunk)))
        chunk.extend(
            _MESSAGE_HEAD.pack(
                Opcode.MESSAGE, 22 + len(data), cid, seq & 0xFFFFFFFF, log_time, publish
            )
        )
        chunk.extend(data)
        if not times:
            times[:] = [log_time, log_time]
        times[1] = log_time
        if len(chunk) >= plan.chunk_size:
            flush()
    if times:
        flush()
    elif defs:
        out.write(defs)  # no messages: the definitions go in the data section on their own

    metadata_indexes: list[MetadataIndex] = []
    for name, values in plan.metadata.items():
        raw = serialize(Metadata(name=name, metadata=dict(values)))
        metadata_indexes.append(MetadataIndex(offset=out.offset, length=len(raw), name=name))
        out.write(raw)

    data_crc = out.crc if plan.data_crc else 0
    out.write(struct.pack("<BQI", Opcode.DATA_END, 4, data_crc))

    stats = _statistics(plan, n, first, last, counts, len(chunk_indexes))
    o = plan.summary
    groups: list[tuple[int, list[object]]] = [
        (Opcode.SCHEMA, [*o.schemas, *plan.schemas]),
        (Opcode.CHANNEL, [*o.channels, *plan.channels]),
        (Opcode.STATISTICS, [stats] if stats is not None else []),
        (Opcode.CHUNK_INDEX, [*o.chunk_indexes, *chunk_indexes]),
        (Opcode.ATTACHMENT_INDEX, list(o.attachment_indexes)),
        (Opcode.METADATA_INDEX, [*o.metadata_indexes, *metadata_indexes]),
    ]
    summary_start = out.offset
    summary = bytearray()
    offsets: list[SummaryOffset] = []
    for opcode, group in groups:
        if not group:
            continue
        group_start = summary_start + len(summary)
        for record in group:
            summary.extend(serialize(record))  # type: ignore[arg-type]
        offsets.append(
            SummaryOffset(
                group_opcode=opcode,
                group_start=group_start,
                group_length=summary_start + len(summary) - group_start,
            )
        )
    for raw in o.other:
        summary.extend(raw)
    summary_offset_start = summary_start + len(summary)
    for offset in offsets:
        summary.extend(serialize(offset))
    footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start)
    crc = zlib.crc32(footer_head, zlib.crc32(summary))
    out.write(summary)
    out.write(footer_head + struct.pack("<I", crc) + MAGIC)
    return out.length


def _statistics(
    plan: TailPlan, n: int, first: int, last: int, counts: dict[int, int], chunks: int
) -> Statistics | None:
    """Return the original statistics plus the new records; None when the original had none."""
    o = plan.summary.statistics
    if o is None:
        return None
    t0, t1 = (first, last) if n else (0, 0)
    if o.message_count > 0 and n:
        t0, t1 = min(t0, o.message_start_time), max(t1, o.message_end_time)
    elif not n:
        t0, t1 = o.message_start_time, o.message_end_time
    return replace(
        o,
        # (saturated: a count that would overflow its field is a lie of the original summary,
        # kept as large as the field allows rather than wrapped)
        message_count=min(o.message_count + n, _U64),
        schema_count=min(o.schema_count + len(plan.schemas), _U16),
        channel_count=min(o.channel_count + len(plan.channels), _U32),
        metadata_count=min(o.metadata_count + len(plan.metadata), _U32),
        chunk_count=min(o.chunk_count + chunks, _U32),
        message_start_time=t0,
        message_end_time=t1,
        channel_message_counts=dict(o.channel_message_counts)
        | {cid: counts[cid] for cid in sorted(counts)},
    )
