"""Rebuild the summary of an MCAP file by one pass over its data section, verifying every record.

Recorders killed mid-run leave logs without a footer, some writers never write a summary, and a
summary can be damaged or incomplete (no chunk indexes). The appender needs indexes it can trust,
so for such files this module walks the records from the start and checks each one before it
indexes it: a chunk's header must be consistent, the chunk must decompress (bounded) and its
records parse, and the Message Index records after it must list exactly its messages. Cost: one
read and decompression of the data section (the reader does the same for such files).

The result says whether the scan accounted for every record up to a DataEnd that the footer agrees
with (``complete``): only then may the file be cut in place. Otherwise it says what a copy can keep:

* a prefix: everything before the first record that cannot be read (a truncation, a length that
  lies, zero padding), the last complete chunk included with its message indexes rebuilt
  (``bridge``) when they were cut off;
* or nothing as is (``rewrite``): messages outside chunks, chunks without (or with wrong) message
  indexes or corrupt chunks before the end cannot be indexed without rewriting them, which a copy
  does (:mod:`topolog.output.mcap_rewrite`) and an in-place append never does.
"""

from __future__ import annotations

import hashlib
import io
import logging
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    AttachmentIndex,
    Channel,
    ChunkIndex,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)

from topolog.chunk_codec import MAX_CHUNK_BYTES, ChunkDecodeError, decompress_chunk
from topolog.errors import OutputError
from topolog.output.mcap_layout import (
    MAGIC,
    PARSE_ERRORS,
    McapLayout,
    Summary,
    describe,
    serialize,
)

log = logging.getLogger(__name__)

#: a chunk record longer than this is refused before it is read (incompressible data grows a bit;
#: the uncompressed bound is the reader's: topolog.chunk_codec)
MAX_CHUNK_RECORD = MAX_CHUNK_BYTES + (MAX_CHUNK_BYTES >> 6) + 4096
#: a schema, channel or metadata record longer than this is refused before it is read
MAX_DEFINITION = 64 << 20
#: bytes of an attachment record read to index it (its data is never read)
_ATTACHMENT_HEAD = 1 << 20
_HEAD = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_MESSAGE = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time
#: opcodes that belong to the summary section: met in the data section, they end it
_SUMMARY_OPS = frozenset(
    {
        Opcode.CHUNK_INDEX,
        Opcode.ATTACHMENT_INDEX,
        Opcode.METADATA_INDEX,
        Opcode.STATISTICS,
        Opcode.SUMMARY_OFFSET,
    }
)


class CorruptChunk(Exception):
    """A chunk whose header, compression or records cannot be trusted."""


def decompress(compression: str, data: bytes, size: int) -> bytes:
    """Decompress the records of a chunk (:func:`topolog.chunk_codec.decompress_chunk`).

    Raises
    ------
    CorruptChunk
        When the size is too large or wrong, the compression unknown, or the data undecodable.
    """
    try:
        return decompress_chunk(compression, data, size)
    except ChunkDecodeError as error:
        raise CorruptChunk(f"it {error}") from None


@dataclass
class ParsedChunk:
    """A chunk record that passed every check."""

    index: ChunkIndex  # message_index_offsets / message_index_length not filled in yet
    crc: int
    records: bytes
    #: channel id -> [(log_time, offset in records)], in record order
    entries: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    schemas: list[Schema] = field(default_factory=list)
    channels: list[Channel] = field(default_factory=list)


def parse_chunk(raw: bytes, offset: int) -> ParsedChunk:
    """Check and decompress one whole Chunk record (``raw`` starts at its opcode)."""
    try:
        start, end, usize, crc = _CHUNK_HEAD.unpack_from(raw, 9)
        pos = 9 + _CHUNK_HEAD.size
        (clen,) = struct.unpack_from("<I", raw, pos)
        pos += 4
        if pos + clen + 8 > len(raw):
            raise CorruptChunk("its compression name runs past the record")
        compression = raw[pos : pos + clen].decode("utf-8")
        pos += clen
        (packed,) = struct.unpack_from("<Q", raw, pos)
        pos += 8
    except (struct.error, UnicodeDecodeError) as error:
        raise CorruptChunk(f"its header is unreadable ({describe(error)})") from None
    if pos + packed > len(raw):
        raise CorruptChunk(
            f"its data is {packed} bytes but the record leaves {len(raw) - pos} for it"
        )
    records = decompress(compression, raw[pos : pos + packed], usize)
    if crc and zlib.crc32(records) != crc:
        raise CorruptChunk("its CRC does not match its records")
    chunk = ParsedChunk(
        index=ChunkIndex(
            message_start_time=start,
            message_end_time=end,
            chunk_start_offset=offset,
            chunk_length=len(raw),
            message_index_offsets={},
            message_index_length=0,
            compression=compression,
            compressed_size=packed,
            uncompressed_size=usize,
        ),
        crc=crc,
        records=records,
    )
    times: list[int] = []
    at = 0
    try:
        while at < len(records):
            opcode, length = _HEAD.unpack_from(records, at)
            body = at + 9
            if body + length > len(records):
                raise CorruptChunk(f"its record at +{at} runs past the end of the chunk")
            if opcode == Opcode.MESSAGE:
                if length < _MESSAGE.size:
                    raise CorruptChunk(f"its message at +{at} is shorter than a message header")
                cid, _, log_time, _ = _MESSAGE.unpack_from(records, body)
                chunk.entries.setdefault(cid, []).append((log_time, at))
                times.append(log_time)
            elif opcode == Opcode.SCHEMA:
                chunk.schemas.append(_read(Schema, records[body : body + length]))
            elif opcode == Opcode.CHANNEL:
                chunk.channels.append(_read(Channel, records[body : body + length]))
            at = body + length
    except struct.error:
        raise CorruptChunk(f"its records end inside a record header (+{at})") from None
    except PARSE_ERRORS as error:
        raise CorruptChunk(f"a definition in it is unreadable ({describe(error)})") from None
    if times:
        # The index gets the times the messages have, whatever the header says.
        chunk.index.message_start_time, chunk.index.message_end_time = min(times), max(times)
    return chunk


#: the fields of the self-describing records: a fixed width, or "I"/"Q" for a u32/u64 length
#: followed by that many bytes (strings, maps, byte arrays)
_FIELDS: dict[int, tuple[int | str, ...]] = {
    Opcode.HEADER: ("I", "I"),
    Opcode.SCHEMA: (2, "I", "I", "I"),
    Opcode.CHANNEL: (4, "I", "I", "I"),
    Opcode.CHUNK: (28, "I", "Q"),
    Opcode.MESSAGE_INDEX: (2, "I"),
    Opcode.ATTACHMENT: (16, "I", "I", "Q", 4),
    Opcode.METADATA: ("I", "I"),
    Opcode.DATA_END: (4,),
}


def record_end(f: BinaryIO, pos: int, opcode: int, length: int, size: int) -> tuple[int, bool]:
    """Where the record at ``pos`` ends, as a reader that parses its fields finds it.

    A record whose fields run past its length field is read to the end of its fields (as the
    reference StreamReader does: its length lies), unless a record follows at the end its length
    field gives and none at the end of its fields: then a field is what is damaged (an array
    length in a message index), and reading on from its fields' end would lose every record
    after it. Bytes after its fields and before the length field's end are padding (allowed:
    future versions may add fields).

    Returns
    -------
    (end, lies)
        ``end`` is -1 when the record does not fit in the file; ``lies`` is True when its
        fields run past its length field.
    """
    declared = pos + 9 + length
    at = pos + 9
    for item in _FIELDS.get(opcode, ()):
        if isinstance(item, int):
            at += item
        else:
            width = 4 if item == "I" else 8
            if at + width > size:
                at = size + 1
                break
            f.seek(at)
            at += width + int.from_bytes(f.read(width), "little")
        if at > size:
            break
    if at > declared:
        if _record_at(f, declared, size) and (at > size or not _record_at(f, at, size)):
            return declared, True
        return (at, True) if at <= size else (-1, True)
    return (declared, False) if declared <= size else (-1, False)


def _record_at(f: BinaryIO, pos: int, size: int) -> bool:
    """Whether a record of a known opcode that fits in the file starts at ``pos``."""
    if pos + 9 > size:
        return False
    f.seek(pos)
    opcode, length = _HEAD.unpack(f.read(9))
    return opcode in _KNOWN_OPCODES and pos + 9 + length <= size


def _read(kind, body: bytes):  # type: ignore[no-untyped-def]
    stream = ReadDataStream(io.BytesIO(body))
    record = kind.read(stream)
    return record


def message_indexes(chunk: ParsedChunk, at: int) -> tuple[bytes, dict[int, int]]:
    """Message Index records for ``chunk`` as the reference writer lays them out from ``at``."""
    out = bytearray()
    offsets: dict[int, int] = {}
    for cid in sorted(chunk.entries):
        offsets[cid] = at + len(out)
        out.extend(serialize(MessageIndex(channel_id=cid, records=chunk.entries[cid])))
    return bytes(out), offsets


class _Scan:
    """State of one pass over the data section."""

    def __init__(self, f: BinaryIO, path: str | Path, size: int) -> None:
        self.f, self.path, self.size = f, path, size
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunks: list[ChunkIndex] = []
        self.attachments: list[AttachmentIndex] = []
        self.metadata: list[MetadataIndex] = []
        self.counts: dict[int, int] = {}
        self.loose: list[tuple[int, int, int]] = []
        #: the last chunk, until the next record that is not one of its message indexes
        self.pending: ParsedChunk | None = None
        self.pending_found: dict[int, tuple[int, list[tuple[int, int]]]] = {}
        self.pending_end = 0
        #: what keeps the scan from indexing everything in place (first problem only)
        self.problem = ""
        self.rewrite = False

    def read(self, offset: int, length: int) -> bytes:
        self.f.seek(offset)
        return self.f.read(length)

    def flag(self, problem: str, *, rewrite: bool) -> None:
        if not self.problem:
            self.problem = problem
        self.rewrite = self.rewrite or rewrite

    def define(self, schemas: list[Schema], channels: list[Channel]) -> None:
        for x in schemas:
            self.schemas.setdefault(x.id, x)
        for c in channels:
            self.channels.setdefault(c.id, c)

    def close_chunk(self) -> bool:
        """Index the pending chunk; False when its message indexes do not list its messages."""
        chunk = self.pending
        if chunk is None:
            return True
        self.pending = None
        found = self.pending_found
        if set(found) != set(chunk.entries) or any(
            sorted(found[cid][1]) != sorted(chunk.entries[cid]) for cid in chunk.entries
        ):
            return False
        self.keep(chunk, {cid: at for cid, (at, _) in found.items()}, self.pending_end)
        return True

    def keep(self, chunk: ParsedChunk, offsets: dict[int, int], end: int) -> None:
        index = chunk.index
        index.message_index_offsets = offsets
        index.message_index_length = end - (index.chunk_start_offset + index.chunk_length)
        self.chunks.append(index)
        self.define(chunk.schemas, chunk.channels)
        for cid, entries in chunk.entries.items():
            self.counts[cid] = self.counts.get(cid, 0) + len(entries)


def scan_layout(
    f: BinaryIO, path: str | Path, *, footer_data_end: int | None = None, warn: bool = True
) -> McapLayout:
    """Walk an MCAP data section, check every record, and rebuild what its summary would say.

    Parameters
    ----------
    f : binary file
        Open for reading, seekable.
    path : str or Path
        Named in messages.
    footer_data_end : int, optional
        Where the footer (and the DataEnd record before a damaged summary) says the data ends;
        None when there is no trustworthy footer. The scan is complete only if it ends there.
    warn : bool
        Log a warning for each unreadable attachment or metadata record and for the bytes a copy
        would not keep (a corrupt chunk is named by the rewrite it causes).

    Returns
    -------
    McapLayout
        ``data_end`` is the DataEnd record's offset, or the end of the last record kept (a copy
        keeps ``[0, data_end)`` and then ``bridge``); ``complete``, ``problem``, ``rewrite`` and
        ``bridge`` say what may be done with the file (module docstring).

    Raises
    ------
    OutputError
        When nothing of the file can be used (no MCAP magic, or an unreadable file).
    """
    try:
        return _scan_layout(f, path, footer_data_end, warn)
    except OSError as error:
        raise OutputError(f"cannot be read ({describe(error)})", path) from None


#: the opcodes of the MCAP specification (Header 0x01 .. DataEnd 0x0F)
_KNOWN_OPCODES = range(0x01, 0x10)


def _record_follows(scan: _Scan, pos: int, length: int, size: int) -> bool:
    """Whether the record at ``pos`` (opcode 0, ``length``) is followed by a known record.

    Tells a record whose opcode byte was zeroed (its length still lands on the next record) from
    a run of zero bytes or garbage.
    """
    end = pos + 9 + length
    if end + 9 > size:
        return False
    return scan.read(end, 1)[0] in _KNOWN_OPCODES


def _scan_layout(
    f: BinaryIO, path: str | Path, footer_data_end: int | None, warn: bool
) -> McapLayout:
    f.seek(0, io.SEEK_END)
    size = f.tell()
    scan = _Scan(f, path, size)
    if scan.read(0, len(MAGIC)) != MAGIC:
        raise OutputError("is not an MCAP file (bad magic at the start)", path)
    pos = len(MAGIC)
    data_end: int | None = None
    data_crc = 0
    stop = ""  # why the walk ended before a DataEnd record
    while True:
        if pos + 9 > size:
            stop = f"the file ends inside the record header at offset {pos}"
            break
        head = scan.read(pos, 9)
        opcode, length = _HEAD.unpack(head)
        if opcode == 0:
            if length == 0 or not _record_follows(scan, pos, length, size):
                stop = f"zero bytes from offset {pos} (padding, or a file cut short)"
                break
            # One byte lost: a record whose opcode was zeroed. The mcap readers skip it as a
            # record of unknown type and read on; so does the walk (a copy is then a rewrite,
            # which leaves it out), so that the records after it are kept.
            scan.flag(f"the record at offset {pos} has opcode 0, which no MCAP record has",
                      rewrite=True)
        end, lies = record_end(f, pos, opcode, length, size)
        if end < 0:
            stop = f"the record at offset {pos} runs past the end of the file"
            break
        length = end - pos - 9
        if lies:
            scan.flag(
                f"the record at offset {pos} is longer than its length field says", rewrite=True
            )
        if opcode == Opcode.MESSAGE_INDEX and scan.pending is not None:
            entries = _message_index(scan.read(pos + 9, length))
            if entries is None:
                # Only an index: the chunk it lists is read from its own records, and a copy
                # rewritten into new chunks indexes them anew, so the records after it are kept.
                scan.flag(f"the message index at offset {pos} is corrupt", rewrite=True)
                pos = end
                continue
            cid, records = entries
            if cid in scan.pending_found:
                stop = f"the message index at offset {pos} repeats channel {cid}"
                break
            scan.pending_found[cid] = (pos, records)
            scan.pending_end = end
            pos = end
            continue
        if scan.pending is not None:
            offset = scan.pending.index.chunk_start_offset
            if not scan.close_chunk():
                scan.flag(
                    f"the chunk at offset {offset} has no message index listing its messages",
                    rewrite=True,
                )
        if opcode == Opcode.DATA_END:
            data_end = pos
            data_crc = struct.unpack("<I", scan.read(pos + 9, 4))[0]
            break
        if opcode == Opcode.FOOTER or opcode in _SUMMARY_OPS:
            stop = f"the data section has no DataEnd record (a summary record at offset {pos})"
            break
        if opcode == Opcode.CHUNK:
            try:
                if end - pos > MAX_CHUNK_RECORD:
                    raise CorruptChunk(f"its record claims {end - pos} bytes")
                chunk = parse_chunk(scan.read(pos, end - pos), pos)
            except CorruptChunk as error:
                # No warning here: a corrupt chunk makes the copy a rewrite, which names each
                # chunk it skips.
                scan.flag(f"the chunk at offset {pos} is corrupt ({error})", rewrite=True)
            else:
                scan.pending, scan.pending_found, scan.pending_end = chunk, {}, end
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            try:
                if length > MAX_DEFINITION:
                    raise ValueError(f"it claims {length} bytes")
                record = _read(Schema if opcode == Opcode.SCHEMA else Channel,
                               scan.read(pos + 9, length))
            except PARSE_ERRORS as error:
                stop = f"the definition at offset {pos} is corrupt ({describe(error)})"
                break
            if isinstance(record, Schema):
                scan.define([record], [])
            else:
                scan.define([], [record])
            scan.loose.append((pos, opcode, end))
        elif opcode == Opcode.MESSAGE:
            if length < _MESSAGE.size:
                stop = f"the message at offset {pos} is shorter than a message header"
                break
            scan.flag(
                f"has messages outside any chunk (the first at offset {pos})",
                rewrite=True,
            )
        elif opcode == Opcode.ATTACHMENT:
            attachment = _attachment(scan.read(pos + 9, min(length, _ATTACHMENT_HEAD)), pos, end)
            if attachment is not None:
                scan.attachments.append(attachment)
            elif warn:
                log.warning("%s: the attachment at offset %d is unreadable; not indexed", path,
                            pos)
        elif opcode == Opcode.METADATA:
            try:
                if length > MAX_DEFINITION:
                    raise ValueError(f"it claims {length} bytes")
                name = _read(Metadata, scan.read(pos + 9, length)).name
            except PARSE_ERRORS:
                if warn:
                    log.warning("%s: the metadata record at offset %d is unreadable; not indexed",
                                path, pos)
            else:
                scan.metadata.append(MetadataIndex(offset=pos, length=end - pos, name=name))
        elif opcode != Opcode.MESSAGE_INDEX:  # (an orphan message index is dropped silently)
            scan.loose.append((pos, opcode, end))
        pos = end

    bridge = b""
    if data_end is None:
        # The walk stopped at a record that cannot be read: keep everything before it. The last
        # chunk is kept whole; its message indexes are rebuilt when they were cut off.
        last = scan.pending
        if last is not None:
            chunk_end = last.index.chunk_start_offset + last.index.chunk_length
            if scan.close_chunk():
                pos = scan.pending_end
            else:
                bridge, offsets = message_indexes(last, chunk_end)
                scan.keep(last, offsets, chunk_end + len(bridge))
                pos = chunk_end
        data_end = pos
        scan.flag(stop, rewrite=False)
        if size > data_end and warn:
            log.warning(
                "%s: %s; a copy keeps the %d bytes before it (%d bytes after it are not kept)",
                path, stop, data_end, size - data_end,
            )
    elif footer_data_end is None or footer_data_end != data_end:
        scan.flag(
            f"its DataEnd record (offset {data_end}) is not where its footer says the data ends",
            rewrite=False,
        )
    starts = [c.message_start_time for c in scan.chunks if c.message_index_offsets]
    stats = Statistics(
        message_count=sum(scan.counts.values()),
        schema_count=len(scan.schemas),
        channel_count=len(scan.channels),
        attachment_count=len(scan.attachments),
        metadata_count=len(scan.metadata),
        chunk_count=len(scan.chunks),
        message_start_time=min(starts) if starts else 0,
        message_end_time=max(
            (c.message_end_time for c in scan.chunks if c.message_index_offsets), default=0
        ),
        channel_message_counts={k: scan.counts[k] for k in sorted(scan.counts) if scan.counts[k]},
    )
    summary = Summary(
        schemas=tuple(scan.schemas[k] for k in sorted(scan.schemas)),
        channels=tuple(scan.channels[k] for k in sorted(scan.channels)),
        statistics=stats,
        chunk_indexes=tuple(scan.chunks),
        attachment_indexes=tuple(scan.attachments),
        metadata_indexes=tuple(scan.metadata),
        other=(),
    )
    complete = not scan.problem
    digest = hashlib.sha256()
    f.seek(data_end)
    while block := f.read(1 << 20):
        digest.update(block)
    return McapLayout(
        size=size,
        data_end=data_end,
        data_crc=data_crc if complete else 0,
        summary_start=0,
        summary=summary,
        tail_sha256=digest.hexdigest(),
        trailing_bytes=0 if complete else size - data_end,
        scanned=True,
        loose=tuple(scan.loose),
        complete=complete,
        problem=scan.problem,
        bridge=bridge,
        rewrite=scan.rewrite,
    )


def _message_index(body: bytes) -> tuple[int, list[tuple[int, int]]] | None:
    """``(channel, [(log_time, offset)])`` of a Message Index body, or None when it is corrupt."""
    if len(body) < 6:
        return None
    cid, n = struct.unpack_from("<HI", body, 0)
    if n > len(body) - 6 or n % 16:
        return None
    return cid, [struct.unpack_from("<QQ", body, 6 + k) for k in range(0, n, 16)]


def _attachment(head: bytes, offset: int, end: int) -> AttachmentIndex | None:
    """Build the index of an Attachment record from the first bytes of its body.

    Parameters
    ----------
    head : bytes
        The first bytes of the record's body.
    offset : int
        The record's offset in the file.
    end : int
        The offset just past the record.

    Returns
    -------
    AttachmentIndex or None
        None when the fields cannot be read or do not add up to the record's length.
    """
    try:
        stream = ReadDataStream(io.BytesIO(head))
        log_time, create_time = stream.read8(), stream.read8()
        name, media_type = stream.read_prefixed_string(), stream.read_prefixed_string()
        data_size = stream.read8()
    except PARSE_ERRORS:
        return None
    fixed = 8 + 8 + 4 + len(name.encode()) + 4 + len(media_type.encode()) + 8 + 4
    if data_size != end - offset - 9 - fixed:
        return None
    return AttachmentIndex(
        offset=offset,
        length=end - offset,
        log_time=log_time,
        create_time=create_time,
        data_size=data_size,
        name=name,
        media_type=media_type,
    )
