"""Streaming MCAP reading that survives damaged files.

The ``mcap`` package parses the summary (schemas, channels, chunk indexes, statistics); chunks are
read here, one at a time, so that a chunk whose CRC or decompression fails can be skipped with a
warning naming its offset instead of ending the read, and so that messages come out as zero-copy
slices of the decompressed chunk. Without a usable summary (a truncated file, a writer killed
mid-run) the file is scanned record by record up to the last complete record, with a warning.

Memory is bounded by the chunks whose time ranges overlap (one chunk for logs written in time
order), never by the file size.
"""

from __future__ import annotations

import heapq
import io
import logging
import os
import struct
import zlib
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Schema
from mcap.summary import Summary

from topolog.chunk_codec import ChunkDecodeError, decompress_chunk
from topolog.errors import RecordingError
from topolog.recording.stats import ReadStats

log = logging.getLogger(__name__)

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_DATA_END = 0x06, 0x07, 0x0F
#: Unchunked messages are grouped into segments of about this size when scanning.
_SEGMENT_BYTES = 4 << 20
_MSG = struct.Struct("<HIQQ")
#: Bytes read at a time when skipping a run of zero bytes (damage: no record has opcode 0).
_ZERO_STEP = 8 << 20
_REC = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQII")
#: opcode, length, summary start, summary offset start, summary CRC
_FOOTER = struct.Struct("<BQQQI")
#: Records of a summary section without CRC walked before it is trusted (a chunk index per chunk)
_MAX_SUMMARY_RECORDS = 1 << 22


class _CorruptChunk(Exception):
    """A chunk that cannot be used; the reader skips it."""


@dataclass
class ChunkRef:
    """Where a run of messages lives in the file.

    ``segment`` is True for a run of records written outside any chunk (found by a scan).
    """

    offset: int
    length: int
    start: int
    end: int
    channels: frozenset[int] | None
    message_index_offsets: dict[int, int] = field(default_factory=dict)
    segment: bool = False


@dataclass
class ChannelTimes:
    """Message count and first/last log time of one channel (ns)."""

    count: int = 0
    first: int = -1
    last: int = -1

    def add(self, log_time: int) -> None:
        """Count one message logged at ``log_time`` (ns), widening the first/last times."""
        self.count += 1
        if self.first < 0 or log_time < self.first:
            self.first = log_time
        if log_time > self.last:
            self.last = log_time


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    try:
        return decompress_chunk(compression, data, size)
    except ChunkDecodeError as error:
        raise _CorruptChunk(str(error)) from None


class McapSource:
    """Low-level access to the messages of one MCAP file.

    Parameters
    ----------
    path : Path
        The file.
    stats : ReadStats
        Updated with damage found (corrupt chunks, truncation).
    verify_crc : bool
        Check each chunk's CRC-32 before using it (about 3% of the cost of a JPEG decode).
    file : binary file, optional
        Read this open, seekable file instead of opening ``path`` (which then only names it in
        messages): a :class:`~topolog.recording.remote.RemoteFile` over a URL. It is closed with
        the source.
    """

    def __init__(self, path: Path | str, stats: ReadStats, *, verify_crc: bool = True,
                 file: Any = None) -> None:
        self.path = path
        self.stats = stats
        self.verify_crc = verify_crc
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunks: list[ChunkRef] = []
        self.times: dict[int, ChannelTimes] | None = None
        self.indexed = False
        self.profile = ""
        self._reported: set[int] = set()
        self._file: Any = open(path, "rb") if file is None else file  # noqa: SIM115 - close()
        try:
            self._open()
        except BaseException:
            self._file.close()
            raise

    # ------------------------------------------------------------------------------ opening
    def _open(self) -> None:
        self._file.seek(0, os.SEEK_END)  # (not fstat: a remote file has no descriptor)
        size = self.size = self._file.tell()
        self._file.seek(0)
        if size == 0:
            raise RecordingError("the file is empty (0 bytes)", self.path)
        head = self._file.read(len(MAGIC))
        if head != MAGIC:
            raise RecordingError("not an MCAP file (bad magic bytes)", self.path)
        self._file.seek(len(MAGIC))
        try:
            op, length = _REC.unpack(self._file.read(9))
            if op == _OP_HEADER and length <= size:
                body = ReadDataStream(io.BytesIO(self._file.read(length)))
                self.profile = body.read_prefixed_string()
        except (struct.error, McapError, UnicodeDecodeError):
            pass
        summary = self._read_summary(size)
        if summary is not None and (summary.chunk_indexes or self._summary_says_empty(summary)):
            self.indexed = True
            self.schemas = dict(summary.schemas)
            self.channels = dict(summary.channels)
            self.summary = summary
            for ci in sorted(summary.chunk_indexes, key=lambda c: (c.message_start_time,
                                                                   c.chunk_start_offset)):
                self.chunks.append(ChunkRef(ci.chunk_start_offset, ci.chunk_length,
                                            ci.message_start_time, ci.message_end_time,
                                            frozenset(ci.message_index_offsets) or None,
                                            dict(ci.message_index_offsets)))
            return
        self._scan(size)

    @staticmethod
    def _summary_says_empty(summary: Summary) -> bool:
        return summary.statistics is not None and summary.statistics.message_count == 0

    def _read_summary(self, size: int) -> Summary | None:
        self._file.seek(max(0, size - len(MAGIC)))
        if self._file.read(len(MAGIC)) != MAGIC:
            return None
        why = self._summary_damage(size)
        if why:
            log.warning("%s: unusable MCAP summary (%s); scanning the file instead", self.path,
                        why)
            return None
        try:
            self._file.seek(0)
            return SeekingReader(self._file, record_size_limit=max(size, 4096)).get_summary()
        except Exception as error:  # noqa: BLE001 - McapError, struct.error, ValueError, ...:
            # any parse failure of a damaged summary
            log.warning("%s: unreadable MCAP summary (%s); scanning the file instead",
                        self.path, error)
            return None

    def _summary_damage(self, size: int) -> str:
        """Why the summary section the footer points to cannot be what it says ("" if it can).

        Checked before the ``mcap`` library parses it: its summary CRC when the writer set one,
        else that its records are records (a footer pointing into a run of zero bytes, e.g. after
        zeros were inserted before it, would have the library walk them 9 bytes at a time).
        """
        f = self._file
        footer_at = size - len(MAGIC) - _FOOTER.size
        if footer_at < len(MAGIC):
            return "no room for a footer"
        f.seek(footer_at)
        op, length, start, _, crc = _FOOTER.unpack(f.read(_FOOTER.size))
        if op != _OP_FOOTER or length != _FOOTER.size - 9:
            return "no footer record before the closing magic"
        if start == 0:
            return ""  # no summary section: the library says so
        if not len(MAGIC) <= start <= footer_at:
            return f"the footer's summary offset {start} is outside the file"
        f.seek(start)
        head = f.read(9)
        if start < footer_at and (len(head) < 9 or head[0] == 0 or
                                  start + 9 + _REC.unpack(head)[1] > footer_at):
            return f"no summary record at offset {start}"
        if crc:
            f.seek(start)
            actual, left = 0, footer_at + 9 + 16 - start  # up to the summary CRC field
            while left > 0:
                block = f.read(min(left, _ZERO_STEP))
                if not block:
                    break
                actual, left = zlib.crc32(block, actual), left - len(block)
            return "" if actual == crc else "summary CRC mismatch"
        pos = start
        for _ in range(_MAX_SUMMARY_RECORDS):
            if pos == footer_at:
                return ""
            f.seek(pos)
            head = f.read(9)
            if len(head) < 9:
                break
            op, length = _REC.unpack(head)
            if op == 0 or pos + 9 + length > footer_at:
                return f"no summary record at offset {pos}"
            pos += 9 + length
        return "summary records do not end at the footer"

    def _scan(self, size: int) -> None:
        """Walk the data section record by record, indexing chunks and unchunked runs."""
        f = self._file
        pos = len(MAGIC)
        times: dict[int, ChannelTimes] = {}
        seg_start = -1
        seg_channels: set[int] = set()
        seg_first = seg_last = -1
        clean_end = False

        def close_segment(end: int) -> None:
            nonlocal seg_start, seg_first, seg_last
            if seg_start >= 0 and seg_channels:
                self.chunks.append(ChunkRef(seg_start, end - seg_start, seg_first, seg_last,
                                            frozenset(seg_channels), segment=True))
            seg_start = -1
            seg_channels.clear()
            seg_first = seg_last = -1

        while True:
            f.seek(pos)
            head = f.read(9)
            if len(head) < 9:
                break
            op, length = _REC.unpack(head)
            if op == 0 and length == 0:
                # No MCAP record has opcode 0: a run of zero bytes is damage (a preallocated or
                # zero-filled file, a hole). Skip it in large steps, not 9 bytes at a time (a GiB
                # of zeros was minutes of CPU), and read on from the first byte that is not zero.
                close_segment(pos)
                nxt = self._skip_zeros(pos, size)
                log.warning("%s: %d zero bytes at offset %d are not MCAP records; skipped them",
                            self.path, nxt - pos, pos)
                pos = nxt
                continue
            if pos + 9 + length > size:
                break
            if op in (_OP_DATA_END, _OP_FOOTER):
                clean_end = True
                break
            if op == _OP_CHUNK:
                close_segment(pos)
                ref = ChunkRef(pos, 9 + length, 0, 0, None)
                chunk_times: dict[int, ChannelTimes] = {}
                try:
                    found = self._iter_records(self._chunk_records(ref), None, 0, 1 << 64,
                                               chunk_times)
                except _CorruptChunk as error:
                    self._report_corrupt(pos, str(error))
                else:
                    for cid, t in chunk_times.items():
                        merged = times.setdefault(cid, ChannelTimes())
                        merged.count += t.count
                        for lt in (t.first, t.last):
                            if lt >= 0:
                                merged.first = lt if merged.first < 0 else min(merged.first, lt)
                                merged.last = max(merged.last, lt)
                    chans: set[int] = set()
                    first = last = -1
                    for cid, lt, _ in found:
                        chans.add(cid)
                        first = lt if first < 0 or lt < first else first
                        last = max(last, lt)
                    if chans:
                        ref.channels = frozenset(chans)
                        ref.start, ref.end = first, last
                        self.chunks.append(ref)
            elif op in (_OP_MESSAGE, _OP_SCHEMA, _OP_CHANNEL):
                if seg_start < 0:
                    seg_start = pos
                body = f.read(length)
                if op == _OP_MESSAGE and len(body) < _MSG.size:
                    log.warning("%s: skipping a message record at offset %d: %d bytes is shorter "
                                "than a message header", self.path, pos, len(body))
                elif op == _OP_MESSAGE:
                    cid, _, lt, _ = _MSG.unpack_from(body)
                    seg_channels.add(cid)
                    seg_first = lt if seg_first < 0 else min(seg_first, lt)
                    seg_last = max(seg_last, lt)
                    times.setdefault(cid, ChannelTimes()).add(lt)
                else:
                    try:
                        self._register(op, memoryview(body))
                    except _CorruptChunk as error:
                        log.warning("%s: skipping the record at offset %d: %s", self.path, pos,
                                    error)
                if pos + 9 + length - seg_start > _SEGMENT_BYTES:
                    close_segment(pos + 9 + length)
            else:
                close_segment(pos)
            pos += 9 + length
        close_segment(pos)
        if not clean_end:
            self.stats.truncated = True
            log.warning("%s: MCAP file is truncated (no summary or footer); read %d of %d bytes "
                        "up to the last complete record", self.path, pos, size)
        else:
            log.warning("%s: MCAP file has no usable index; read it by a linear scan", self.path)
        self.chunks.sort(key=lambda c: (c.start, c.offset))
        self.times = times

    def _skip_zeros(self, pos: int, size: int) -> int:
        """Offset of the first byte that is not zero at or after ``pos`` (``size`` if none)."""
        f = self._file
        f.seek(pos)
        buf = bytearray(_ZERO_STEP)
        view = np.frombuffer(buf, np.uint8)
        while pos < size:
            n = f.readinto(buf)
            if not n:
                return size
            block = view[:n]
            if block.any():  # vectorised: about 1 s per GiB, where bytes.lstrip took 17
                return pos + int(np.argmax(block != 0))
            pos += n
        return size

    # ------------------------------------------------------------------------------ records
    def _register(self, op: int, body: memoryview) -> None:
        """Keep a schema or channel record; raises :class:`_CorruptChunk` when unreadable."""
        stream = ReadDataStream(io.BytesIO(bytes(body)))
        kind = "schema" if op == _OP_SCHEMA else "channel"
        try:
            if op == _OP_SCHEMA:
                schema = Schema.read(stream)
                self.schemas.setdefault(schema.id, schema)
            else:
                channel = Channel.read(stream)
                self.channels.setdefault(channel.id, channel)
        except (McapError, struct.error, UnicodeDecodeError, ValueError, EOFError) as error:
            reason = str(error) or type(error).__name__
            raise _CorruptChunk(f"unreadable {kind} record ({reason})") from None

    def _report_corrupt(self, offset: int, why: str) -> None:
        self.stats.corrupt_chunks.append(offset)
        if offset in self._reported:  # read again (another topic): said once is enough
            return
        self._reported.add(offset)
        log.warning("%s: skipping corrupt chunk at offset %d (%s)", self.path, offset, why)

    def _chunk_records(self, ref: ChunkRef) -> memoryview:
        """Read the uncompressed records of a chunk (or segment).

        Raises
        ------
        _CorruptChunk
            When the chunk's lengths, compression or CRC cannot be trusted.
        """
        f = self._file
        # lengths come from the file: never ask for more bytes than it has (a flipped length
        # would otherwise allocate petabytes)
        if ref.offset < 0 or ref.length > self.size - ref.offset:
            raise _CorruptChunk("chunk runs past the end of the file")
        f.seek(ref.offset)
        raw = f.read(ref.length)
        if len(raw) < ref.length:
            raise _CorruptChunk("chunk runs past the end of the file")
        if not raw:  # a zero length in the summary's chunk index
            if ref.segment:
                return memoryview(raw)
            raise _CorruptChunk("its chunk index gives it a length of 0")
        if raw[0] != _OP_CHUNK:
            if ref.segment:
                return memoryview(raw)  # a segment of unchunked records
            raise _CorruptChunk(f"expected a chunk record, found opcode 0x{raw[0]:02x}")
        try:
            start, end, usize, crc, clen = _CHUNK_HEAD.unpack_from(raw, 9)
            pos = 9 + _CHUNK_HEAD.size
            compression = raw[pos : pos + clen].decode()
            pos += clen
            (dlen,) = struct.unpack_from("<Q", raw, pos)
            pos += 8
        except (struct.error, UnicodeDecodeError) as error:
            raise _CorruptChunk(f"bad chunk header: {error}") from None
        if pos + dlen > len(raw):
            raise _CorruptChunk("chunk data runs past the chunk record")
        data = _decompress(compression, raw[pos : pos + dlen], usize)
        if self.verify_crc and crc != 0 and zlib.crc32(data) != crc:
            raise _CorruptChunk("CRC mismatch")
        return memoryview(data)

    def _iter_records(
        self,
        records: memoryview,
        wanted: Collection[int] | None,
        start: int,
        end: int,
        times: dict[int, ChannelTimes] | None = None,
        segment: bool = False,
    ) -> list[tuple[int, int, memoryview | None]]:
        """Messages ``(channel_id, log_time, data)`` of wanted channels in a run of records.

        In a chunk a malformed record makes the chunk corrupt (:class:`_CorruptChunk`); in a
        ``segment`` of unchunked records the scan already reported it, and it is skipped.
        """
        out: list[tuple[int, int, memoryview | None]] = []
        pos = 0
        n = len(records)
        unpack_rec = _REC.unpack_from
        unpack_msg = _MSG.unpack_from
        while pos + 9 <= n:
            op, length = unpack_rec(records, pos)
            body = pos + 9
            nxt = body + length
            if nxt > n:
                raise _CorruptChunk(f"record at +{pos} runs past the end of the chunk")
            if op == _OP_MESSAGE:
                if length < 22:
                    if segment:
                        pos = nxt
                        continue
                    raise _CorruptChunk(f"message record at +{pos} is shorter than its header")
                cid, _, lt, _ = unpack_msg(records, body)
                if times is not None:
                    times.setdefault(cid, ChannelTimes()).add(lt)
                if (wanted is None or cid in wanted) and start <= lt <= end:
                    out.append((cid, lt, records[body + 22 : nxt]))
            elif op == _OP_SCHEMA or op == _OP_CHANNEL:
                try:
                    self._register(op, records[body:nxt])
                except _CorruptChunk:
                    if not segment:
                        raise
            pos = nxt
        return out

    def _load(self, ref: ChunkRef, wanted: Collection[int] | None, start: int,
              end: int) -> list[tuple[int, int, memoryview | None]]:
        try:
            msgs = self._iter_records(self._chunk_records(ref), wanted, start, end,
                                      segment=ref.segment)
        except _CorruptChunk as error:
            self._report_corrupt(ref.offset, str(error))
            return self._lost(ref, wanted, start, end)
        except (McapError, struct.error, UnicodeDecodeError, EOFError) as error:
            self._report_corrupt(ref.offset, f"bad record: {error}")
            return self._lost(ref, wanted, start, end)
        # Writers usually append in time order; sort only when they did not.
        if any(msgs[i][1] > msgs[i + 1][1] for i in range(len(msgs) - 1)):
            msgs.sort(key=lambda m: m[1])
        return msgs

    def _message_index(self, offset: int) -> list[int]:
        """Log times listed by the message index record at ``offset`` (empty when unreadable)."""
        if not 0 <= offset < self.size:
            return []
        try:
            self._file.seek(offset)
            op, length = _REC.unpack(self._file.read(9))
            if op != _OP_MESSAGE_INDEX or length > self.size - offset:
                return []
            body = self._file.read(length)
            (n,) = struct.unpack_from("<I", body, 2)
            entries = memoryview(body)[6 : 6 + n]
            return [struct.unpack_from("<Q", entries, k)[0]
                    for k in range(0, len(entries) - 15, 16)]
        except (struct.error, OSError, ValueError):
            return []

    def _lost(self, ref: ChunkRef, wanted: Collection[int] | None, start: int,
              end: int) -> list[tuple[int, int, memoryview | None]]:
        # The message indexes after a chunk survive its corruption: they say which messages were
        # lost, so that frame indices keep counting every message of the topic.
        lost: list[tuple[int, int, memoryview | None]] = []
        for cid, offset in ref.message_index_offsets.items():
            if wanted is None or cid in wanted:
                lost += [(cid, lt, None) for lt in self._message_index(offset)
                         if start <= lt <= end]
        lost.sort(key=lambda m: m[1])
        return lost

    # ------------------------------------------------------------------------------ public
    def iter_messages(
        self, channel_ids: Collection[int] | None, start: int | None = None,
        end: int | None = None,
    ) -> Iterator[tuple[int, int, memoryview | None]]:
        """Messages ``(channel_id, log_time, data)`` in log-time order (file order for ties).

        ``data`` is None for a message known (from the message index) to be lost in a corrupt
        chunk.

        Chunks that hold none of ``channel_ids`` are never read.
        """
        lo = 0 if start is None else start
        hi = (1 << 64) - 1 if end is None else end
        wanted = None if channel_ids is None else frozenset(channel_ids)
        refs = [r for r in self.chunks if r.end >= lo and r.start <= hi and
                (wanted is None or r.channels is None or not r.channels.isdisjoint(wanted))]
        heap: list[tuple[int, int, int, list[tuple[int, int, memoryview | None]]]] = []
        i = 0
        counter = 0
        while i < len(refs) or heap:
            # Open every chunk that may hold a message earlier than the earliest pending one.
            while i < len(refs) and (not heap or refs[i].start <= heap[0][0]):
                msgs = self._load(refs[i], wanted, lo, hi)
                i += 1
                if msgs:
                    heapq.heappush(heap, (msgs[0][1], counter, 0, msgs))
                    counter += 1
            if not heap:
                continue
            if len(heap) == 1 and (i >= len(refs) or refs[i].start > heap[0][3][-1][1]):
                # Fast path (logs written in time order): no other chunk can interleave.
                _, _, j, msgs = heapq.heappop(heap)
                yield from msgs[j:] if j else msgs
                continue
            _, c, j, msgs = heapq.heappop(heap)
            yield msgs[j]
            if j + 1 < len(msgs):
                heapq.heappush(heap, (msgs[j + 1][1], c, j + 1, msgs))

    def channel_times(self, channel_id: int) -> ChannelTimes:
        """Count and first/last log time of a channel, from message indexes when indexed."""
        if self.times is not None:
            return self.times.get(channel_id, ChannelTimes())
        out = ChannelTimes()
        for ref in self.chunks:
            offset = ref.message_index_offsets.get(channel_id)
            if offset is not None:
                for lt in self._message_index(offset):
                    out.add(lt)
        return out

    def channel_span(self, channel_id: int) -> ChannelTimes:
        """First and last log time of a channel from the fewest message indexes (count left 0).

        Only the chunks that can hold an earlier first (or a later last) message than those
        already read are opened: two message indexes for chunks that do not overlap in time,
        instead of one per chunk (each one a range request for a log in object storage).
        """
        if self.times is not None:
            found = self.times.get(channel_id, ChannelTimes())
            return ChannelTimes(0, found.first, found.last)
        refs = [r for r in self.chunks if channel_id in r.message_index_offsets]
        out = ChannelTimes()
        for ref in refs:  # by start time
            if out.first >= 0 and ref.start >= out.first:
                break
            for lt in self._message_index(ref.message_index_offsets[channel_id]):
                out.first = lt if out.first < 0 else min(out.first, lt)
                out.last = max(out.last, lt)
        for ref in sorted(refs, key=lambda r: r.end, reverse=True):
            if out.last >= 0 and ref.end <= out.last:
                break
            for lt in self._message_index(ref.message_index_offsets[channel_id]):
                out.first = lt if out.first < 0 else min(out.first, lt)
                out.last = max(out.last, lt)
        return out

    def close(self) -> None:
        """Close the file."""
        self._file.close()


# ------------------------------------------------------------------------------------ as a Source
class McapFileSource:
    """:class:`~topolog.recording.source.Source` over an MCAP file."""

    format = "mcap"

    def __init__(self, path: Path | str, stats: ReadStats, *, verify_crc: bool = True,
                 file: Any = None) -> None:
        from topolog.recording.source import TopicMeta

        self.mcap = McapSource(path, stats, verify_crc=verify_crc, file=file)
        self.path = path
        self._by_topic: dict[str, list[int]] = {}
        self._meta: dict[str, TopicMeta] = {}
        for cid, ch in sorted(self.mcap.channels.items()):
            schema = self.mcap.schemas.get(ch.schema_id)
            name = schema.name if schema is not None else ""
            self._by_topic.setdefault(ch.topic, []).append(cid)
            self._meta.setdefault(ch.topic, TopicMeta(ch.topic, name, ch.message_encoding))
        self._decoders: dict[str, object] = {}

    def topics(self) -> dict[str, object]:
        """Return every topic of the file, with its :class:`TopicMeta`."""
        return dict(self._meta)

    def times(self, topic: str) -> tuple[int, int, int]:
        """Return ``(message count, first log time, last log time)`` of a topic.

        The times are -1 when the topic has no message.
        """
        count, first, last = 0, -1, -1
        stats = getattr(getattr(self.mcap, "summary", None), "statistics", None)
        for cid in self._by_topic.get(topic, []):
            counts = stats.channel_message_counts if stats is not None else {}
            if self.mcap.times is None and cid in counts:
                t = self.mcap.channel_span(cid)  # counted by the statistics: times only
                count += counts[cid]
            else:
                t = self.mcap.channel_times(cid)
                count += t.count
            if t.first >= 0:
                first = t.first if first < 0 else min(first, t.first)
                last = max(last, t.last)
        return count, first, last

    def iter_raw(self, topics: Collection[str], start: int | None,
                 end: int | None) -> Iterator[tuple[str, int, memoryview | None]]:
        """Yield ``(topic, log_time, serialized message)`` in log-time order, ``start <= t <= end``.

        The message is None when it is known to be lost (in a corrupt chunk).
        """
        ids = {cid: topic for topic in topics for cid in self._by_topic.get(topic, [])}
        if not ids:
            return
        for cid, lt, data in self.mcap.iter_messages(ids, start, end):
            yield ids[cid], lt, data

    def decoder(self, topic: str):  # type: ignore[no-untyped-def]
        """Return a function turning one serialized message of ``topic`` into a Python object."""
        from topolog.recording import wire

        meta = self._meta[topic]
        cid = self._by_topic[topic][0]
        schema = self.mcap.schemas.get(self.mcap.channels[cid].schema_id)
        return wire.message_decoder(topic, meta.message_encoding, meta.message_type, schema,
                                    self.path)

    def count_before(self, topic: str, t: int) -> int:
        """Messages of ``topic`` logged before ``t``, from message indexes when indexed."""
        if self.mcap.times is not None:
            return sum(1 for _ in self.iter_raw([topic], None, t - 1))
        n = 0
        for cid in self._by_topic.get(topic, []):
            for ref in self.mcap.chunks:
                offset = ref.message_index_offsets.get(cid)
                if offset is not None and ref.start < t:
                    n += sum(1 for lt in self.mcap._message_index(offset) if lt < t)
        return n

    def close(self) -> None:
        """Close the file."""
        self.mcap.close()
