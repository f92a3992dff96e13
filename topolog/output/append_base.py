"""What an append builds on: a log's data end, its summary, and a previous topolog run's record.

The read-only half of appending to an MCAP (:mod:`topolog.output.mcap_append` writes): find where
the new tail starts and what it must carry over, without taking anything in the file on trust.

* :func:`inspect_path` / :func:`inspect_file` read the layout with an index that accounts for
  every record of the data section (``_index``: the summary when it covers everything, else one
  scan that checks every record, :mod:`topolog.output.mcap_scan`) and return the
  :class:`AppendBase`: the cut offset, the original summary, the first free schema and channel
  ids, and the ``topolog`` record's identity fields.
* A log topolog annotated before carries a ``topolog`` metadata record naming the original data
  end; re-annotation cuts back to it. Every field of that record is checked against the file
  (``_previous_base``, ``_check_previous``): a wrong cut would destroy original data and a wrong
  first id would make new channels clash with original ones, so any mismatch refuses the append.
* :func:`read_topolog_metadata` reads that record for the readers (``topolog layout``, the channel
  readers, ``annotate``'s notes).
"""

from __future__ import annotations

import io
import json
import logging
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Schema, Statistics

from topolog.errors import OutputError
from topolog.output.mcap_layout import (
    DATA_END_RECORD_LEN,
    FOOTER_RECORD_LEN,
    MAGIC,
    PARSE_ERRORS,
    CorruptSummaryError,
    McapLayout,
    Summary,
    UnindexedError,
    check_coverage,
    describe,
    read_layout,
    read_metadata_record,
)
from topolog.output.mcap_scan import CorruptChunk, parse_chunk, scan_layout

__all__ = [
    "APPEND_FORMAT",
    "RESERVED_KEYS",
    "TOPOLOG_METADATA",
    "AppendBase",
    "inspect_file",
    "inspect_path",
    "read_topolog_metadata",
    "topolog_metadata_in",
]

log = logging.getLogger(__name__)

#: name of the metadata record topolog writes (and finds again on re-annotation)
TOPOLOG_METADATA = "topolog"
#: keys of the ``topolog`` metadata record that the sink fills in itself
RESERVED_KEYS = (
    "original_data_end",
    "original_data_crc",
    "original_size",
    "original_tail_sha256",
    "original_statistics",
    "first_schema_id",
    "first_channel_id",
    "append_format",
)
APPEND_FORMAT = "1"
#: the reserved keys that describe the original file (copied unchanged on re-annotation)
_IDENTITY_KEYS = RESERVED_KEYS[:5]


@dataclass(frozen=True)
class AppendBase:
    """What the new tail is built on: the original file's data end and summary.

    ``cut`` is where the new tail starts in the written file. A copy of a damaged log keeps the
    source's first ``prefix`` bytes and then ``bridge`` (message indexes rebuilt for its last
    chunk), so that ``cut == prefix + len(bridge)``; otherwise ``prefix`` is -1 (= ``cut``).
    """

    cut: int
    data_crc: int
    summary: Summary
    identity: dict[str, str]
    first_schema_id: int
    first_channel_id: int
    size: int
    prefix: int = -1
    bridge: bytes = b""

    @property
    def kept(self) -> int:
        """Bytes of the source kept as they are."""
        return self.cut if self.prefix < 0 else self.prefix


def _stats_to_json(stats: Statistics | None) -> str:
    if stats is None:
        return ""
    return json.dumps(
        [
            stats.message_count,
            stats.schema_count,
            stats.channel_count,
            stats.attachment_count,
            stats.metadata_count,
            stats.chunk_count,
            stats.message_start_time,
            stats.message_end_time,
            [[k, v] for k, v in stats.channel_message_counts.items()],
        ],
        separators=(",", ":"),
    )


def _stats_from_json(text: str) -> Statistics | None:
    """Parse the original statistics a previous run recorded.

    Parameters
    ----------
    text : str
        The JSON list of the nine Statistics fields (:func:`_stats_to_json`); empty for none.

    Returns
    -------
    Statistics or None
        None when ``text`` is empty.

    Raises
    ------
    ValueError
        When the fields are not sane (wrong shape, or a count out of its integer range).
    """
    if not text:
        return None
    values = json.loads(text)
    if not isinstance(values, list) or len(values) != 9 or not isinstance(values[8], list):
        raise ValueError("not a list of the nine statistics fields")

    def number(v: object, bits: int) -> int:
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 1 << bits:
            raise ValueError(f"{v!r} is not an unsigned {bits}-bit integer")
        return v

    counts: dict[int, int] = {}
    for pair in values[8]:
        if not isinstance(pair, list) or len(pair) != 2:
            raise ValueError("a channel count is not a [channel, count] pair")
        counts[number(pair[0], 16)] = number(pair[1], 64)
    return Statistics(
        message_count=number(values[0], 64),
        schema_count=number(values[1], 16),
        channel_count=number(values[2], 32),
        attachment_count=number(values[3], 32),
        metadata_count=number(values[4], 32),
        chunk_count=number(values[5], 32),
        message_start_time=number(values[6], 64),
        message_end_time=number(values[7], 64),
        channel_message_counts=counts,
    )


def _first_free_ids(s: Summary) -> tuple[int, int]:
    """Find the first schema and channel ids above every id the summary defines or uses.

    Parameters
    ----------
    s : Summary
        The file's summary.

    Returns
    -------
    first_schema, first_channel : int
        One more than the largest schema id and channel id (1 when there is none).
    """
    channels = {c.id for c in s.channels}
    channels |= {cid for c in s.chunk_indexes for cid in c.message_index_offsets}
    if s.statistics is not None:
        channels |= set(s.statistics.channel_message_counts)
    schemas = {x.id for x in s.schemas} | {c.schema_id for c in s.channels}
    return max(schemas, default=0) + 1, max(channels, default=0) + 1


def _base_of(
    f: BinaryIO,
    layout: McapLayout,
    topolog: Mapping[str, str] | None,
    topolog_offset: int,
    path: str | Path,
) -> AppendBase:
    """Describe the original file under ``layout``.

    That is the file itself when it holds no ``topolog`` record, else what was there before
    topolog appended (:func:`_previous_base`).
    """
    s = layout.summary
    if topolog is None:
        first_schema, first_channel = _first_free_ids(s)
        cut = layout.data_end + len(layout.bridge)
        return AppendBase(
            cut=cut,
            data_crc=layout.data_crc,
            summary=s,
            identity={
                "original_data_end": str(cut),
                "original_data_crc": str(layout.data_crc),
                "original_size": str(layout.size),
                "original_tail_sha256": layout.tail_sha256,
                "original_statistics": _stats_to_json(s.statistics),
            },
            first_schema_id=first_schema,
            first_channel_id=first_channel,
            size=layout.size,
            prefix=layout.data_end,
            bridge=layout.bridge,
        )
    if layout.bridge:
        raise OutputError(
            "is an annotated log whose end is damaged; recover it with `topolog recover`, or "
            "annotate the log it was made from",
            path,
        )
    return _previous_base(f, layout, topolog, topolog_offset, path)


def _decimal(values: Mapping[str, str], key: str, low: int, high: int) -> int:
    text = values[key]
    if not (text.isascii() and text.isdigit()) or not low <= int(text) <= high:
        raise ValueError(f"{key} is {text[:40]!r}, not a whole number in [{low}, {high}]")
    return int(text)


def _previous_base(
    f: BinaryIO, layout: McapLayout, topolog: Mapping[str, str], topolog_offset: int,
    path: str | Path,
) -> AppendBase:
    """Rebuild what a previous topolog run appended to, after checking every field it recorded.

    A wrong cut would destroy original data and a wrong first id would make new channels clash
    with original ones, so nothing in the record is taken on trust: each field is checked against
    the file, and any mismatch refuses the append (nothing is written).
    """
    s = layout.summary
    try:
        if topolog.get("append_format") != APPEND_FORMAT:
            raise ValueError(
                f"append format {topolog.get('append_format', '')[:20]!r} is not {APPEND_FORMAT!r}"
                " (written by another topolog version?)"
            )
        cut = _decimal(topolog, "original_data_end", len(MAGIC) + 1, layout.data_end)
        data_crc = _decimal(topolog, "original_data_crc", 0, 0xFFFFFFFF)
        _decimal(topolog, "original_size", cut + 1, 1 << 63)
        first_schema = _decimal(topolog, "first_schema_id", 1, 0x10000)
        first_channel = _decimal(topolog, "first_channel_id", 1, 0x10000)
        sha = topolog["original_tail_sha256"]
        if len(sha) != 64 or any(c not in "0123456789abcdef" for c in sha):
            raise ValueError("original_tail_sha256 is not a SHA-256 digest")
        try:
            stats = _stats_from_json(topolog["original_statistics"])
        except (ValueError, RecursionError) as error:
            raise ValueError(f"original_statistics is unusable ({describe(error)})") from None
        identity = {k: topolog[k] for k in _IDENTITY_KEYS}
    except KeyError as error:
        raise OutputError(
            f"carries a topolog metadata record without its {error} field; refusing to cut it "
            "back (nothing written)",
            path,
        ) from None
    except (ValueError, RecursionError) as error:
        raise OutputError(
            f"carries a topolog metadata record whose {describe(error)}; refusing to cut it back "
            "(nothing written)",
            path,
        ) from None
    problem = _check_previous(f, layout, cut, first_schema, first_channel, data_crc, stats)
    if not problem and not cut <= topolog_offset:
        problem = "its own record lies before the original data end"
    if problem:
        raise OutputError(
            f"carries topolog metadata that does not match its layout ({problem}: was it "
            "rewritten by another tool after topolog annotated it?); refusing to cut it back "
            "(nothing written)",
            path,
        )
    original = Summary(
        schemas=tuple(x for x in s.schemas if x.id < first_schema),
        channels=tuple(x for x in s.channels if x.id < first_channel),
        statistics=stats,
        chunk_indexes=tuple(c for c in s.chunk_indexes if c.chunk_start_offset < cut),
        attachment_indexes=s.attachment_indexes,
        metadata_indexes=tuple(m for m in s.metadata_indexes if m.offset < cut),
        other=s.other,
    )
    return AppendBase(cut, data_crc, original, identity, first_schema, first_channel, layout.size)


def _check_previous(
    f: BinaryIO,
    layout: McapLayout,
    cut: int,
    first_schema: int,
    first_channel: int,
    data_crc: int,
    stats: Statistics | None,
) -> str:
    """Check that the file is an original data section plus one topolog append.

    Returns
    -------
    str
        Empty when the file is an original data section ending at ``cut`` plus one topolog
        append made with these first ids; else what does not match.
    """
    s = layout.summary
    before = [c for c in s.chunk_indexes if c.chunk_start_offset < cut]
    after = [c for c in s.chunk_indexes if c.chunk_start_offset >= cut]
    # The cut is a record boundary, with nothing original after it and nothing of ours before.
    starts = {c.chunk_start_offset for c in s.chunk_indexes}
    starts |= {m.offset for m in s.metadata_indexes} | {offset for offset, _, _ in layout.loose}
    if cut not in starts:
        return f"no record starts at the recorded original data end {cut}"
    if any(c.chunk_start_offset + c.chunk_length + c.message_index_length > cut for c in before):
        return "an original chunk runs past the recorded original data end"
    if any(m.offset < cut < m.offset + m.length for m in s.metadata_indexes):
        return "a metadata record runs across the recorded original data end"
    if any(a.offset + a.length > cut for a in s.attachment_indexes):
        return "an attachment lies after the recorded original data end"
    loose_after = [(o, op, e) for o, op, e in layout.loose if o >= cut]
    if any(op not in (Opcode.SCHEMA, Opcode.CHANNEL) for _, op, _ in loose_after):
        return "a record after the recorded original data end is not one topolog writes"
    # Channel and schema ids: the original ones below the first ids, ours at or above them.
    used_before = {cid for c in before for cid in c.message_index_offsets}
    if stats is not None:
        used_before |= set(stats.channel_message_counts)
    if any(cid >= first_channel for cid in used_before):
        return f"an original channel has an id at or above first_channel_id {first_channel}"
    if any(cid < first_channel for c in after for cid in c.message_index_offsets):
        return f"a chunk of topolog's has a channel below first_channel_id {first_channel}"
    original_channels = [c for c in s.channels if c.id < first_channel]
    ours_channels = [c for c in s.channels if c.id >= first_channel]
    expected_schema, expected_channel = _first_free_ids(
        Summary(
            schemas=tuple(x for x in s.schemas if x.id < first_schema),
            channels=tuple(original_channels),
            statistics=stats,
            chunk_indexes=tuple(before),
            attachment_indexes=(),
            metadata_indexes=(),
            other=(),
        )
    )
    if expected_channel != first_channel:
        return f"first_channel_id {first_channel} does not follow the original channel ids"
    if expected_schema != first_schema:
        return f"first_schema_id {first_schema} does not follow the original schema ids"
    if any(c.schema_id >= first_schema for c in original_channels):
        return f"an original channel uses a schema at or above first_schema_id {first_schema}"
    if any(0 < c.schema_id < first_schema for c in ours_channels):
        return f"a channel of topolog's uses a schema below first_schema_id {first_schema}"
    # Every id at or above the first ids must be defined after the cut, by topolog's own records.
    tail = _pread_exact(f, cut, layout.data_end - cut)
    schemas, channels = _definitions_after(tail, cut, after, loose_after)
    if schemas is None or channels is None:
        return "a chunk of topolog's after the recorded original data end is unreadable"
    if any(c.id not in channels for c in ours_channels) or any(
        x.id not in schemas for x in s.schemas if x.id >= first_schema
    ):
        return "a channel or schema at or above the first ids is not defined by topolog's data"
    if any(cid < first_channel for cid in channels) or any(sid < first_schema for sid in schemas):
        return "topolog's data defines a channel or schema below the first ids"
    expected = zlib.crc32(tail, data_crc) if data_crc else 0
    if layout.data_crc != expected:
        return "the data CRC does not continue original_data_crc"
    return ""


def _pread_exact(f: BinaryIO, offset: int, length: int) -> bytes:
    f.seek(offset)
    data = f.read(length)
    if len(data) != length:
        raise OutputError(f"ended early while being read (offset {offset})", getattr(f, "name", ""))
    return data


def _definitions_after(
    tail: bytes,
    cut: int,
    chunks: list[ChunkIndex],
    loose: list[tuple[int, int, int]],
) -> tuple[set[int] | None, set[int] | None]:
    """Collect the schema and channel ids defined in ``tail`` (the bytes from ``cut``).

    The ids come from topolog's chunks and its loose definitions.

    Returns
    -------
    schemas, channels : set of int or None
        ``(None, None)`` when a chunk there cannot be read.
    """
    schemas: set[int] = set()
    channels: set[int] = set()
    try:
        for c in chunks:
            start = c.chunk_start_offset - cut
            chunk = parse_chunk(tail[start : start + c.chunk_length], c.chunk_start_offset)
            schemas |= {x.id for x in chunk.schemas}
            channels |= {x.id for x in chunk.channels}
        for offset, opcode, end in loose:
            body = tail[offset - cut + 9 : end - cut]
            stream = ReadDataStream(io.BytesIO(body))
            if opcode == Opcode.SCHEMA:
                schemas.add(Schema.read(stream).id)
            else:
                channels.add(Channel.read(stream).id)
    except (CorruptChunk, *PARSE_ERRORS):
        return None, None
    return schemas, channels


def _defines_everything(summary: Summary) -> bool:
    """Whether the summary defines every channel its chunks index and every schema they use."""
    channels = {c.id for c in summary.channels}
    schemas = {x.id for x in summary.schemas}
    used = {cid for c in summary.chunk_indexes for cid in c.message_index_offsets}
    if summary.statistics is not None:
        used |= set(summary.statistics.channel_message_counts)
    return used <= channels and all(
        c.schema_id == 0 or c.schema_id in schemas for c in summary.channels
    )


def _index(f: BinaryIO, path: str | Path, *, in_place: bool) -> McapLayout:
    """Read the layout of an MCAP, with an index that accounts for every record.

    The index is rebuilt by a scan if need be.

    Raises
    ------
    OutputError
        In place, when the file cannot be indexed completely (it is then never cut).
    """
    footer_data_end: int | None = None
    layout: McapLayout | None = None
    why = ""
    try:
        layout = read_layout(f, path)
    except CorruptSummaryError as error:
        why, footer_data_end = error.message, error.data_end
    except UnindexedError as error:
        if error.truncated and in_place:
            raise
        if not error.truncated:
            # No summary: the footer comes right after the DataEnd record.
            f.seek(0, io.SEEK_END)
            footer_data_end = f.tell() - FOOTER_RECORD_LEN - len(MAGIC) - DATA_END_RECORD_LEN
            why = "has no summary section"
    if layout is not None:
        layout = check_coverage(f, layout)
        if layout.complete and _defines_everything(layout.summary):
            return layout
        # Written without chunk indexes, or without repeated schemas/channels, or with records
        # its index does not list: appending on that summary would hide original data (or let
        # new ids clash with ids defined only inside chunks), so rebuild it from the data.
        why = layout.problem or "its summary lacks channel or schema records"
        footer_data_end = layout.data_end
    # (in place, a scan that finds a problem refuses: its error says it all, nothing to warn)
    scanned = scan_layout(f, path, footer_data_end=footer_data_end, warn=not in_place)
    if in_place and not scanned.complete:
        raise OutputError(
            f"{scanned.problem}; topolog never cuts such a log in place (nothing written): "
            "write a copy with --output",
            path,
        )
    if why:
        log.warning("%s: %s; rebuilt its index by scanning it", path, why)
    return scanned


def inspect_path(
    path: Path, *, in_place: bool = True, shown: Path | None = None
) -> tuple[McapLayout, AppendBase]:
    """Read ``path``'s layout and what an append builds on; messages name ``shown``."""
    real, path = path, path if shown is None else shown
    with open(real, "rb") as f:
        return inspect_file(f, path, in_place=in_place)


def inspect_file(f: BinaryIO, path: str | Path, *, in_place: bool) -> tuple[McapLayout, AppendBase]:
    """:func:`inspect_path` of an open file (a local one, or a remote one: output.sidecar)."""
    layout = _index(f, path, in_place=in_place)
    found = [m for m in layout.summary.metadata_indexes if m.name == TOPOLOG_METADATA]
    topolog = read_metadata_record(f, found[-1], path).metadata if found else None
    if topolog is not None and "append_format" not in topolog:
        # A "topolog" record that this sink did not write (no append keys) is original data.
        topolog = None
    if topolog is not None and layout.rewrite:
        raise OutputError(
            f"is an annotated log that cannot be copied as it is ({layout.problem}); nothing "
            "written",
            path,
        )
    return layout, _base_of(f, layout, topolog, found[-1].offset if found else 0, path)


def read_topolog_metadata(path: str | Path) -> dict[str, str] | None:
    """Read the ``topolog`` metadata record of an annotated MCAP.

    Parameters
    ----------
    path : str or Path
        The MCAP file.

    Returns
    -------
    dict of str to str or None
        The record's key-value pairs; None when the file has no such record.

    Raises
    ------
    OutputError
        When the file is not a readable indexed MCAP.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return topolog_metadata_in(f, path)
    except OSError as error:
        raise OutputError(f"cannot read ({error.strerror})", path) from None


def topolog_metadata_in(f: BinaryIO, path: str | Path) -> dict[str, str] | None:
    """:func:`read_topolog_metadata` of an open file (``path`` names it in errors)."""
    layout = read_layout(f, path)
    found = [m for m in layout.summary.metadata_indexes if m.name == TOPOLOG_METADATA]
    return dict(read_metadata_record(f, found[-1], path).metadata) if found else None
