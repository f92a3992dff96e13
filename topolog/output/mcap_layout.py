"""Read the structure of an indexed MCAP file from its end: footer, summary and data end.

Appending never reads the data section (that would make the write phase depend on the log's size):
the footer points at the summary, the summary lists every schema, channel, chunk, attachment and
metadata record, and the DataEnd record sits right before the summary. That is all the appender
needs.
"""

from __future__ import annotations

import hashlib
import io
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    AttachmentIndex,
    Channel,
    ChunkIndex,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)

from topolog.errors import OutputError
from topolog.recording.mcap import MAGIC  # (re-exported: the scan and the sinks read it here)

#: opcode (1) + length (8) + summary_start (8) + summary_offset_start (8) + summary_crc (4)
FOOTER_RECORD_LEN = 29
#: opcode (1) + length (8) + data_section_crc (4)
DATA_END_RECORD_LEN = 13
#: a summary larger than this is not a summary but a corrupt footer (1 GiB covers ~10^7 chunks)
MAX_SUMMARY_LEN = 1 << 30
#: a metadata record larger than this is refused before it is read
MAX_METADATA_LEN = 64 << 20


@dataclass(frozen=True)
class Summary:
    """The records of an MCAP summary section, grouped by kind, in file order.

    ``other`` holds records of kinds the appender does not interpret (summary offsets excluded: they
    are regenerated), as raw bytes, so that they survive an append.
    """

    schemas: tuple[Schema, ...]
    channels: tuple[Channel, ...]
    statistics: Statistics | None
    chunk_indexes: tuple[ChunkIndex, ...]
    attachment_indexes: tuple[AttachmentIndex, ...]
    metadata_indexes: tuple[MetadataIndex, ...]
    other: tuple[bytes, ...]


@dataclass(frozen=True)
class McapLayout:
    """Where things are in an indexed MCAP file.

    Attributes
    ----------
    size : int
        File size in bytes.
    data_end : int
        Offset of the DataEnd record: everything before it is the data section.
    data_crc : int
        The DataEnd record's CRC-32 of the data section (0 when the writer did not compute it).
    summary_start : int
        Offset of the summary section.
    summary : Summary
        The parsed summary.
    tail_sha256 : str
        Hex SHA-256 of bytes ``[data_end, size)`` (DataEnd, summary, footer, magic): a cheap
        identity of the file that never reads the data section.
    trailing_bytes : int
        Bytes after ``data_end`` that are not kept (a truncated or damaged file), else 0.
    scanned : bool
        True when the summary was rebuilt by scanning the data section (mcap_scan).
    loose : tuple of (offset, opcode, end)
        The records of the data section that no index span covers (the header, schemas and
        channels written outside chunks, records of unknown kinds), in file order. Filled in by
        :func:`check_coverage` and by the scan.
    complete : bool
        True when every record of the data section was accounted for up to a DataEnd that the
        footer agrees with: only then may the file be cut in place.
    problem : str
        Why ``complete`` is False (one phrase naming an offset), else "".
    bridge : bytes
        Message Index records rebuilt for the last chunk of a damaged file: a copy writes them
        right after ``data_end`` (their offsets in the summary assume so). Empty otherwise.
    rewrite : bool
        True when no prefix of the file can be indexed completely (messages outside chunks,
        chunks without message indexes or corrupt chunks before the end): a copy must rewrite
        the messages into new chunks (:mod:`topolog.output.mcap_rewrite`).
    """

    size: int
    data_end: int
    data_crc: int
    summary_start: int
    summary: Summary
    tail_sha256: str
    trailing_bytes: int = 0
    scanned: bool = False
    loose: tuple[tuple[int, int, int], ...] = ()
    complete: bool = True
    problem: str = ""
    bridge: bytes = b""
    rewrite: bool = False


class UnindexedError(OutputError):
    """The file has no usable summary section (``truncated``: not even a footer)."""

    def __init__(self, message: str, path: str | Path, *, truncated: bool) -> None:
        super().__init__(message, path)
        self.truncated = truncated


class CorruptSummaryError(UnindexedError):
    """The footer and DataEnd are sound but the summary section does not parse.

    ``data_end`` is where the DataEnd record sits: a scan that reaches exactly that record has
    read the data section intact, and the summary can be rebuilt from it.
    """

    def __init__(self, message: str, path: str | Path, *, data_end: int) -> None:
        super().__init__(message, path, truncated=False)
        self.data_end = data_end


#: exceptions that the mcap record parsers raise on bytes that lie about their lengths
PARSE_ERRORS = (McapError, EOFError, struct.error, UnicodeDecodeError, ValueError, OverflowError)


def describe(error: BaseException) -> str:
    """Say what a parse error means, in words (many of them carry no message at all).

    Parameters
    ----------
    error : BaseException
        An error from :data:`PARSE_ERRORS`, or an ``OSError``.

    Returns
    -------
    str
        A short description for an error message.
    """
    text = str(error).strip()
    if type(error).__name__ == "EndOfFile" or (isinstance(error, EOFError) and not text):
        return "a length field runs past the end of its record"
    if isinstance(error, UnicodeDecodeError):
        return "a string field is not valid UTF-8"
    if isinstance(error, struct.error):
        return "a record is shorter than its fixed fields"
    if isinstance(error, OSError):
        return error.strerror or type(error).__name__
    return text or type(error).__name__


def _pread(f: BinaryIO, offset: int, length: int) -> bytes:
    f.seek(offset)
    data = f.read(length)
    if len(data) != length:
        raise EOFError(f"wanted {length} bytes at offset {offset}, got {len(data)}")
    return data


def read_layout(f: BinaryIO, path: str | Path) -> McapLayout:
    """Parse the footer, summary and DataEnd of an open MCAP file.

    Parameters
    ----------
    f : binary file
        Open for reading, seekable.
    path : str or Path
        Named in error messages.

    Raises
    ------
    OutputError
        When the file is not an MCAP or its footer is corrupt; :class:`UnindexedError` when it is
        truncated or has no summary section (:func:`topolog.output.mcap_scan.scan_layout` can
        rebuild one).
    """
    f.seek(0, io.SEEK_END)
    size = f.tell()
    tail_len = FOOTER_RECORD_LEN + len(MAGIC)
    if size < len(MAGIC) * 2 + FOOTER_RECORD_LEN:
        raise OutputError("is too small to be an MCAP file", path)
    if _pread(f, 0, len(MAGIC)) != MAGIC:
        raise OutputError("is not an MCAP file (bad magic at the start)", path)
    tail = _pread(f, size - tail_len, tail_len)
    if tail[-len(MAGIC) :] != MAGIC or tail[0] != Opcode.FOOTER:
        raise UnindexedError(
            "has no MCAP footer (truncated, or still being recorded); annotate a copy with "
            "--output, which rebuilds the index and keeps every complete record",
            path,
            truncated=True,
        )
    _, length, summary_start, _summary_offset_start, _crc = struct.unpack("<BQQQI", tail[:29])
    footer_start = size - tail_len
    if length != 20 or summary_start == 0:
        raise UnindexedError(
            "has no summary section (written without an index)", path, truncated=False
        )
    if not (len(MAGIC) + DATA_END_RECORD_LEN <= summary_start <= footer_start):
        raise OutputError(f"has a corrupt footer (summary offset {summary_start})", path)
    if footer_start - summary_start > MAX_SUMMARY_LEN:
        raise OutputError(
            f"has an implausibly large summary ({footer_start - summary_start} B)", path
        )
    data_end = summary_start - DATA_END_RECORD_LEN
    rec = _pread(f, data_end, DATA_END_RECORD_LEN)
    opcode, length, data_crc = struct.unpack("<BQI", rec)
    if opcode != Opcode.DATA_END or length != 4:
        raise OutputError(
            f"has no DataEnd record right before its summary (offset {data_end}); cannot tell "
            "where the data ends",
            path,
        )
    summary_bytes = _pread(f, summary_start, footer_start - summary_start)
    try:
        summary = parse_summary(summary_bytes, path)
    except OutputError as error:
        raise CorruptSummaryError(error.message, path, data_end=data_end) from None
    digest = hashlib.sha256()
    digest.update(rec)
    digest.update(summary_bytes)
    digest.update(tail)
    return McapLayout(
        size=size,
        data_end=data_end,
        data_crc=data_crc,
        summary_start=summary_start,
        summary=summary,
        tail_sha256=digest.hexdigest(),
    )


def parse_summary(data: bytes, path: str | Path) -> Summary:
    """Parse the records of a summary section.

    Parameters
    ----------
    data : bytes
        The bytes from ``summary_start`` up to the footer.
    path : str or Path
        Named in error messages.
    """
    schemas: list[Schema] = []
    channels: list[Channel] = []
    statistics: Statistics | None = None
    chunks: list[ChunkIndex] = []
    attachments: list[AttachmentIndex] = []
    metadata: list[MetadataIndex] = []
    other: list[bytes] = []
    pos = 0
    try:
        while pos < len(data):
            opcode, length = struct.unpack_from("<BQ", data, pos)
            body_start = pos + 9
            end = body_start + length
            if end > len(data):
                raise EOFError("the record's length runs past the end of the summary")
            stream = ReadDataStream(io.BytesIO(data[body_start:end]))
            if opcode == Opcode.SCHEMA:
                schemas.append(Schema.read(stream))
            elif opcode == Opcode.CHANNEL:
                channels.append(Channel.read(stream))
            elif opcode == Opcode.STATISTICS:
                statistics = Statistics.read(stream)
            elif opcode == Opcode.CHUNK_INDEX:
                chunks.append(ChunkIndex.read(stream))
            elif opcode == Opcode.ATTACHMENT_INDEX:
                attachments.append(AttachmentIndex.read(stream))
            elif opcode == Opcode.METADATA_INDEX:
                metadata.append(MetadataIndex.read(stream))
            elif opcode != Opcode.SUMMARY_OFFSET:
                other.append(data[pos:end])
            pos = end
    except PARSE_ERRORS as error:
        raise OutputError(
            f"has a corrupt summary section (record at summary offset +{pos}: {describe(error)})",
            path,
        ) from None
    return Summary(
        schemas=tuple(schemas),
        channels=tuple(channels),
        statistics=statistics,
        chunk_indexes=tuple(chunks),
        attachment_indexes=tuple(attachments),
        metadata_indexes=tuple(metadata),
        other=tuple(other),
    )


def read_metadata_record(f: BinaryIO, index: MetadataIndex, path: str | Path) -> Metadata:
    """Read the Metadata record an index points at.

    Raises
    ------
    OutputError
        When the index does not point at a readable Metadata record.
    """
    if index.length > MAX_METADATA_LEN or index.length < 9:
        raise OutputError(f"metadata index {index.name!r} has an implausible length", path)
    try:
        rec = _pread(f, index.offset, index.length)
        opcode, length = struct.unpack_from("<BQ", rec, 0)
        if opcode != Opcode.METADATA:
            raise ValueError("the index does not point at a metadata record")
        if 9 + length > len(rec):
            raise ValueError("the record is longer than its index says")
        return parse_metadata(rec[9 : 9 + length])
    except PARSE_ERRORS as error:
        raise OutputError(
            f"metadata {index.name!r} at offset {index.offset} is unreadable ({describe(error)})",
            path,
        ) from None


#: opcodes a data section may hold outside chunks without hiding anything from an index
_LOOSE_OK = frozenset({Opcode.HEADER, Opcode.SCHEMA, Opcode.CHANNEL})
#: a gap between indexed records longer than this is not walked: it cannot be definitions only
MAX_LOOSE_RECORDS = 1 << 16


def check_coverage(f: BinaryIO, layout: McapLayout) -> McapLayout:
    """Check that the summary's indexes account for every record of the data section.

    The chunk, attachment and metadata indexes must tile the data section, in file order, without
    overlapping; what lies between them is walked record by record (9-byte headers: a normal log
    has only its header and a few definitions there) and may hold only the header, schemas,
    channels and records of unknown kinds. A message or a chunk between them is data that an
    append would hide behind the new summary, so the layout is then marked incomplete (the caller
    rebuilds the index by a scan, or refuses).

    Returns
    -------
    McapLayout
        ``layout`` with ``loose`` filled in, or with ``complete=False`` and ``problem`` saying why.
    """
    s = layout.summary
    spans: list[tuple[int, int, str]] = []
    for c in s.chunk_indexes:
        end = c.chunk_start_offset + c.chunk_length
        if c.chunk_length < 9 or any(
            not end <= offset < end + c.message_index_length
            for offset in c.message_index_offsets.values()
        ):
            return _incomplete(
                layout, f"its summary's index of the chunk at offset {c.chunk_start_offset} "
                "does not match the chunk's message indexes"
            )
        spans.append((c.chunk_start_offset, end + c.message_index_length, "chunk"))
    spans += [(a.offset, a.offset + a.length, "attachment") for a in s.attachment_indexes]
    spans += [(m.offset, m.offset + m.length, "metadata") for m in s.metadata_indexes]
    spans.sort()
    loose: list[tuple[int, int, int]] = []
    pos = len(MAGIC)
    for start, end, kind in [*spans, (layout.data_end, layout.data_end, "DataEnd")]:
        if start < pos or end > layout.data_end:
            return _incomplete(
                layout, f"its summary's {kind} index at offset {start} overlaps another record "
                "or the end of the data"
            )
        problem = _walk_loose(f, pos, start, loose)
        if problem:
            return _incomplete(layout, problem)
        pos = end
    return McapLayout(**{**layout.__dict__, "loose": tuple(loose)})


def _incomplete(layout: McapLayout, problem: str) -> McapLayout:
    return McapLayout(**{**layout.__dict__, "complete": False, "problem": problem})


def _walk_loose(f: BinaryIO, pos: int, stop: int, out: list[tuple[int, int, int]]) -> str:
    """Walk the records in ``[pos, stop)``, appending them to ``out``; "" or what is wrong."""
    while pos < stop:
        if len(out) >= MAX_LOOSE_RECORDS:
            return f"has more than {MAX_LOOSE_RECORDS} records outside its indexes"
        head = _pread(f, pos, 9) if pos + 9 <= stop else b""
        if not head:
            return f"the record at offset {pos} runs into the next indexed record"
        opcode, length = struct.unpack("<BQ", head)
        end = pos + 9 + length
        if end > stop:
            return (
                f"the record at offset {pos} runs into the next indexed record (the summary does "
                "not match the data section)"
            )
        if opcode == Opcode.MESSAGE:
            return f"has messages outside any chunk (the first at offset {pos})"
        if opcode == Opcode.CHUNK:
            return f"has a chunk at offset {pos} that its summary does not index"
        if opcode in (Opcode.ATTACHMENT, Opcode.METADATA):
            return f"has a record at offset {pos} that its summary does not index"
        if opcode not in _LOOSE_OK and opcode < 0x80:
            return f"has an unexpected record (opcode 0x{opcode:02x}) at offset {pos}"
        out.append((pos, opcode, end))
        pos = end
    return ""


def parse_metadata(body: bytes) -> Metadata:
    """Parse a Metadata record body strictly: every length must fit exactly.

    (The mcap parser reads a string past the end of its map as whatever bytes are there, so a
    damaged record can come out as a record of other keys.)

    Parameters
    ----------
    body : bytes
        The record's body, without opcode and length.

    Returns
    -------
    Metadata
        The record's name and key-value pairs.

    Raises
    ------
    ValueError
        When a length does not fit (one of :data:`PARSE_ERRORS` for other damage).
    """

    def string(at: int, stop: int) -> tuple[str, int]:
        (n,) = struct.unpack_from("<I", body, at)
        if at + 4 + n > stop:
            raise ValueError("a string runs past the end of its map")
        return body[at + 4 : at + 4 + n].decode("utf-8"), at + 4 + n

    name, at = string(0, len(body))
    (size,) = struct.unpack_from("<I", body, at)
    at += 4
    stop = at + size
    if stop > len(body):
        raise ValueError("its map runs past the end of the record")
    values: dict[str, str] = {}
    while at < stop:
        key, at = string(at, stop)
        values[key], at = string(at, stop)
    return Metadata(name=name, metadata=values)


def serialize(record: McapRecord) -> bytes:
    """Serialise one MCAP record (opcode, length, body), laid out as the reference writer does.

    Parameters
    ----------
    record : McapRecord
        The record.

    Returns
    -------
    bytes
        The whole record.
    """
    builder = RecordBuilder()
    record.write(builder)
    return bytes(builder.end())
