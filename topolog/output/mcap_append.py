"""Append new channels to an MCAP log without ever putting the original bytes at risk.

The protocol (docs/design.md, "Never lose the user's data"):

1. Take an exclusive lock on the log; undo an interrupted earlier append from its journal.
2. Read the footer, summary and DataEnd (never the data section: the write phase must not depend
   on the log's size). The cut offset is the original data end: the DataEnd record's position, or
   the one a previous topolog run recorded in its ``topolog`` metadata (re-annotation replaces
   that run's data).
3. Buffer every message in memory. Nothing touches the file until commit.
4. Commit: build the whole new tail in memory (own zstd chunks, their message indexes, metadata, a
   new DataEnd, a summary = original records + new ones, merged statistics, summary offsets,
   footer); back up bytes ``[cut, EOF)`` into a checksummed journal (temp name, fsync, rename,
   fsync dir); truncate the log to the cut; write the tail; fsync; delete the journal; fsync the
   directory.

Everything written is a function of the original tail and the buffered messages only (no wall clock,
no library version string, sorted messages), so annotating twice gives the same bytes as annotating
once. A file without a summary section gets its index rebuilt by one scan of its data section
(mcap_scan.py); a truncated file (no footer) is never cut in place, only copied with ``output``.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import struct
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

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

from topolog.errors import OutputError
from topolog.output.faults import checkpoint
from topolog.output.journal import (
    PIECE,
    fsync_dir,
    journal_path,
    journal_temp_path,
    read_journal,
    restore,
    write_journal,
)
from topolog.output.lock import LogLock
from topolog.output.mcap_layout import (
    MAGIC,
    McapLayout,
    Summary,
    UnindexedError,
    read_layout,
    read_metadata_record,
    serialize,
)
from topolog.output.mcap_scan import scan_layout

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
#: uncompressed bytes per new chunk (the reference writers' default)
DEFAULT_CHUNK_SIZE = 1 << 20
#: zstd level of new chunks (zstd's default: fast, and derived JSON compresses ~10x anyway)
DEFAULT_COMPRESSION_LEVEL = 3

_MESSAGE_HEAD = struct.Struct(
    "<BQHIQQ"
)  # opcode, length, channel, sequence, log_time, publish_time
_U64 = (1 << 64) - 1


@dataclass(frozen=True)
class _Base:
    """What the new tail is built on: the original file's data end and summary."""

    cut: int
    data_crc: int
    summary: Summary
    identity: dict[str, str]
    first_schema_id: int
    first_channel_id: int
    size: int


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
    if not text:
        return None
    values = json.loads(text)
    return Statistics(
        message_count=int(values[0]),
        schema_count=int(values[1]),
        channel_count=int(values[2]),
        attachment_count=int(values[3]),
        metadata_count=int(values[4]),
        chunk_count=int(values[5]),
        message_start_time=int(values[6]),
        message_end_time=int(values[7]),
        channel_message_counts={int(k): int(v) for k, v in values[8]},
    )


def _base_of(
    layout: McapLayout, topolog: Mapping[str, str] | None, topolog_offset: int, path: Path
) -> _Base:
    """The original file under ``layout``: itself, or what was there before topolog appended."""
    s = layout.summary
    if topolog is None:
        return _Base(
            cut=layout.data_end,
            data_crc=layout.data_crc,
            summary=s,
            identity={
                "original_data_end": str(layout.data_end),
                "original_data_crc": str(layout.data_crc),
                "original_size": str(layout.size),
                "original_tail_sha256": layout.tail_sha256,
                "original_statistics": _stats_to_json(s.statistics),
            },
            first_schema_id=max((x.id for x in s.schemas), default=0) + 1,
            first_channel_id=max((x.id for x in s.channels), default=0) + 1,
            size=layout.size,
        )
    try:
        cut = int(topolog["original_data_end"])
        data_crc = int(topolog["original_data_crc"])
        first_schema = int(topolog["first_schema_id"])
        first_channel = int(topolog["first_channel_id"])
        stats = _stats_from_json(topolog["original_statistics"])
        identity = {k: topolog[k] for k in _IDENTITY_KEYS}
    except (KeyError, ValueError, TypeError, IndexError) as error:
        raise OutputError(
            f"carries a topolog metadata record without a usable {error} field; annotate a copy "
            "made by the tool that wrote it, or pass --output",
            path,
        ) from None
    # Truncating at a wrong offset would destroy data: check that everything past the recorded cut
    # is ours (our channels' chunks, metadata) and everything before it ends before it.
    ours = [c for c in s.chunk_indexes if c.chunk_start_offset >= cut]
    foreign = (
        not (0 < cut <= layout.data_end and cut < topolog_offset)
        or any(
            c.chunk_start_offset + c.chunk_length > cut
            for c in s.chunk_indexes
            if c.chunk_start_offset < cut
        )
        or any(ch < first_channel for c in ours for ch in c.message_index_offsets)
        or any(a.offset >= cut for a in s.attachment_indexes)
        or any(m.offset < cut and m.offset + m.length > cut for m in s.metadata_indexes)
    )
    if foreign:
        raise OutputError(
            "carries topolog metadata that does not match its layout (was it rewritten by another "
            "tool after topolog annotated it?); refusing to cut it back",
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
    return _Base(cut, data_crc, original, identity, first_schema, first_channel, layout.size)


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


def _inspect(path: Path, *, in_place: bool = True) -> tuple[McapLayout, _Base]:
    with open(path, "rb") as f:
        try:
            layout = read_layout(f, path)
        except UnindexedError as error:
            if error.truncated and in_place:
                raise
            # No summary: rebuild it from the data section (one pass over record headers).
            layout = scan_layout(f, path)
            log.warning("%s: has no summary section; rebuilt its index by scanning it", path)
        if not _defines_everything(layout.summary):
            # Written without repeated schemas/channels: new ids could clash with ids defined only
            # inside chunks, and Foxglove could not name the original channels anyway.
            layout = scan_layout(f, path)
            log.warning("%s: its summary lacks channel or schema records; rebuilt it", path)
        found = [m for m in layout.summary.metadata_indexes if m.name == TOPOLOG_METADATA]
        topolog = read_metadata_record(f, found[-1], path).metadata if found else None
    if topolog is not None and "append_format" not in topolog:
        # A "topolog" record that this sink did not write (no append keys) is original data.
        topolog = None
    return layout, _base_of(layout, topolog, found[-1].offset if found else 0, path)


def read_topolog_metadata(path: str | Path) -> dict[str, str] | None:
    """The ``topolog`` metadata record of an annotated MCAP, or ``None`` when it has none.

    Raises
    ------
    OutputError
        When the file is not a readable indexed MCAP.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            layout = read_layout(f, path)
            found = [m for m in layout.summary.metadata_indexes if m.name == TOPOLOG_METADATA]
            return dict(read_metadata_record(f, found[-1], path).metadata) if found else None
    except OSError as error:
        raise OutputError(f"cannot read ({error.strerror})", path) from None


def _recover_locked(path: Path) -> str:
    final, temp = journal_path(path), journal_temp_path(path)
    if final.exists():
        journal = read_journal(final)
        if journal is None:
            try:
                _inspect(path)
            except OutputError:
                raise OutputError(
                    f"has a damaged journal ({final.name}) and is itself incomplete; keep both "
                    "files and do not annotate it again",
                    path,
                ) from None
            # The journal is renamed into place only once complete, so a damaged one over a complete
            # log is disk damage after a finished append: the log is the good copy.
            final.unlink()
            temp.unlink(missing_ok=True)
            fsync_dir(path.parent)
            return "discarded incomplete journal"
        fd = os.open(path, os.O_RDWR | os.O_CLOEXEC)
        try:
            restore(path, fd, journal)
        finally:
            os.close(fd)
        final.unlink()
        temp.unlink(missing_ok=True)
        fsync_dir(path.parent)
        return "restored original from journal"
    if temp.exists():
        # Never renamed into place, so the log was never touched by that append.
        temp.unlink()
        fsync_dir(path.parent)
        return "discarded incomplete journal"
    return "nothing to recover"


def recover(path: str | Path) -> str:
    """Undo an interrupted append of ``path`` from its journal.

    Returns
    -------
    str
        ``"nothing to recover"``, ``"restored original from journal"`` or
        ``"discarded incomplete journal"``.

    Raises
    ------
    OutputError
        When the log is being annotated right now, or the journal cannot be trusted.
    """
    path = Path(path)
    if not path.exists():
        raise OutputError("does not exist", path)
    lock = LogLock(path)
    try:
        return _recover_locked(path)
    except OSError as error:
        raise OutputError(f"cannot recover ({error.strerror})", path) from None
    finally:
        lock.release()


def _copy_prefix(src: BinaryIO, dst: BinaryIO, length: int, path: Path) -> None:
    """Copy the first ``length`` bytes of ``src`` to ``dst``, in the kernel where it can."""
    copied = 0
    try:
        while copied < length:
            n = os.copy_file_range(src.fileno(), dst.fileno(), length - copied, copied, copied)
            if n == 0:
                raise OutputError("ended early while being copied", path)
            copied += n
        return
    except OSError as error:
        # Some file systems (and cross-device copies on older kernels) refuse copy_file_range.
        if error.errno not in (errno.EXDEV, errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
            raise
    src.seek(copied)
    dst.seek(copied)
    while copied < length:
        block = src.read(min(PIECE, length - copied))
        if not block:
            raise OutputError("ended early while being copied", path)
        dst.write(block)
        copied += len(block)


def _pwrite_all(fd: int, data: bytes, offset: int) -> None:
    view = memoryview(data)
    while view:
        written = os.pwrite(fd, view, offset)
        view, offset = view[written:], offset + written


class AnnotationSink:
    """Buffers new channels and messages for an MCAP log and appends them safely on commit.

    Use :meth:`open`; as a context manager it commits on a normal exit and rolls back (the file
    keeps its original bytes) on any exception, including KeyboardInterrupt.
    """

    def __init__(
        self,
        *,
        source: Path,
        output: Path | None,
        force: bool,
        lock: LogLock,
        base: _Base,
        chunk_size: int,
        compression_level: int,
    ) -> None:
        self.source = source
        self.output = output
        self.force = force
        self._lock: LogLock | None = lock
        self._base = base
        self._chunk_size = chunk_size
        self._level = compression_level
        self._schemas: dict[tuple[str, str, bytes], Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._topics: set[str] = set()
        self._messages: list[tuple[int, int, int, int, bytes]] = []
        self._metadata: dict[str, dict[str, str]] = {}

    # ------------------------------------------------------------------------------------- opening
    @classmethod
    def open(
        cls,
        log_path: str | Path,
        output: str | Path | None = None,
        force: bool = False,
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression_level: int = DEFAULT_COMPRESSION_LEVEL,
    ) -> AnnotationSink:
        """Lock ``log_path``, recover an interrupted append, and read where the new data goes.

        Parameters
        ----------
        log_path : str or Path
            An indexed MCAP file.
        output : str or Path, optional
            ``None``: append to ``log_path`` in place (journaled). A path: write a copy of the
            original there (temporary name, then rename) with the annotations; ``log_path`` is
            never modified.
        force : bool
            Overwrite ``output`` when it exists.
        chunk_size : int
            Uncompressed bytes per new chunk (default 1 MiB, as the reference writers).
        compression_level : int
            zstd level of the new chunks (default 3).

        Raises
        ------
        OutputError
            Locked by another process, not an indexed MCAP, read-only, ``output`` exists, or an
            unfinished append of the input when writing to ``output``.
        """
        source = Path(log_path)
        if not source.is_file():
            raise OutputError("does not exist or is not a file", source)
        target: Path | None = None if output is None else Path(output)
        if target is not None and target.exists() and os.path.samefile(target, source):
            target = None
        lock = LogLock(source)
        try:
            pending = journal_path(source).exists() or journal_temp_path(source).exists()
            if target is None:
                if pending:
                    log.warning("%s: %s", source, _recover_locked(source))
                if not os.access(source, os.W_OK):
                    raise OutputError("is read-only; write a copy with --output", source)
            else:
                if pending:
                    raise OutputError(
                        "has an unfinished topolog append; run `topolog recover` on it first",
                        source,
                    )
                if target.exists() and not force:
                    raise OutputError("exists; pass --force to overwrite it", target)
                if not target.parent.is_dir():
                    raise OutputError("has no such parent directory", target)
            _, base = _inspect(source, in_place=target is None)
        except OSError as error:
            lock.release()
            raise OutputError(f"cannot read ({error.strerror})", source) from None
        except BaseException:
            lock.release()
            raise
        return cls(
            source=source,
            output=target,
            force=force,
            lock=lock,
            base=base,
            chunk_size=chunk_size,
            compression_level=compression_level,
        )

    @property
    def path(self) -> Path:
        """The file that will carry the annotations."""
        return self.source if self.output is None else self.output

    @property
    def original_data_end(self) -> int:
        """Byte offset where the original data ends and the new data starts."""
        return self._base.cut

    # ------------------------------------------------------------------------------------ buffering
    def add_channel(
        self,
        topic: str,
        *,
        message_encoding: str = "json",
        schema_name: str,
        schema_encoding: str = "jsonschema",
        schema_data: bytes,
        metadata: Mapping[str, str] | None = None,
    ) -> int:
        """Declare a new channel (and its schema, shared between channels with the same one).

        Returns
        -------
        int
            The channel id to pass to :meth:`write`; never clashes with an original id.
        """
        self._check_open()
        if topic in self._topics:
            raise ValueError(f"channel {topic!r} was already added")
        key = (schema_name, schema_encoding, bytes(schema_data))
        if not schema_name and not schema_data:
            schema_id = 0
        else:
            if key not in self._schemas:
                sid = self._base.first_schema_id + len(self._schemas)
                if sid > 0xFFFF:
                    raise OutputError("has no free schema id left", self.source)
                self._schemas[key] = Schema(
                    id=sid, data=key[2], encoding=schema_encoding, name=schema_name
                )
            schema_id = self._schemas[key].id
        cid = self._base.first_channel_id + len(self._channels)
        if cid > 0xFFFF:
            raise OutputError("has no free channel id left", self.source)
        self._channels[cid] = Channel(
            id=cid,
            topic=topic,
            message_encoding=message_encoding,
            metadata=dict(metadata or {}),
            schema_id=schema_id,
        )
        self._topics.add(topic)
        return cid

    def write(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None
    ) -> None:
        """Buffer one pre-encoded message; ``publish_time`` defaults to ``log_time`` (ns)."""
        if channel_id not in self._channels:
            raise ValueError(f"unknown channel id {channel_id}: use the id add_channel returned")
        publish = log_time if publish_time is None else publish_time
        if not (0 <= log_time <= _U64 and 0 <= publish <= _U64):
            raise ValueError(f"times must be unsigned 64-bit nanoseconds, got {log_time}")
        self._messages.append((log_time, channel_id, len(self._messages), publish, bytes(data)))

    def set_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Set a metadata record (replacing an earlier one of that name). For ``topolog`` the
        sink adds the original file's identity and data end itself."""
        self._check_open()
        record = {str(k): str(v) for k, v in values.items()}
        if name == TOPOLOG_METADATA and any(k in record for k in RESERVED_KEYS):
            raise ValueError(f"metadata keys {RESERVED_KEYS} are written by the sink itself")
        self._metadata[name] = record

    # ------------------------------------------------------------------------------------ building
    def build_tail(self) -> bytes:
        """Every byte that goes after the cut: new chunks, indexes, metadata, summary and footer."""
        b = self._base
        out = bytearray()
        compressor = zstandard.ZstdCompressor(level=self._level)
        chunk_indexes: list[ChunkIndex] = []
        defs = b"".join(serialize(s) for s in self._schemas.values())
        defs += b"".join(serialize(c) for c in self._channels.values())
        chunk = bytearray(defs)
        index: dict[int, list[tuple[int, int]]] = {}
        times: list[int] = []

        def flush() -> None:
            data = bytes(chunk)
            packed = compressor.compress(data)
            body = struct.pack("<QQQI", times[0], times[1], len(data), zlib.crc32(data))
            body += struct.pack("<I", 4) + b"zstd" + struct.pack("<Q", len(packed))
            start = b.cut + len(out)
            out.extend(struct.pack("<BQ", Opcode.CHUNK, len(body) + len(packed)))
            out.extend(body)
            out.extend(packed)
            length = b.cut + len(out) - start
            offsets: dict[int, int] = {}
            for cid in sorted(index):
                offsets[cid] = b.cut + len(out)
                out.extend(serialize(MessageIndex(channel_id=cid, records=index[cid])))
            chunk_indexes.append(
                ChunkIndex(
                    message_start_time=times[0],
                    message_end_time=times[1],
                    chunk_start_offset=start,
                    chunk_length=length,
                    message_index_offsets=offsets,
                    message_index_length=b.cut + len(out) - start - length,
                    compression="zstd",
                    compressed_size=len(packed),
                    uncompressed_size=len(data),
                )
            )
            chunk.clear()
            index.clear()
            times.clear()

        counts: dict[int, int] = {}
        for log_time, cid, _, publish, data in sorted(self._messages):
            seq = counts.get(cid, 0)
            counts[cid] = seq + 1
            index.setdefault(cid, []).append((log_time, len(chunk)))
            chunk.extend(
                _MESSAGE_HEAD.pack(
                    Opcode.MESSAGE, 22 + len(data), cid, seq & 0xFFFFFFFF, log_time, publish
                )
            )
            chunk.extend(data)
            if not times:
                times[:] = [log_time, log_time]
            times[1] = log_time  # sorted: the last is the latest
            if len(chunk) >= self._chunk_size:
                flush()
        if times:
            flush()
        elif defs:
            out.extend(defs)  # no messages: the definitions go in the data section on their own

        records = dict(self._metadata)
        records[TOPOLOG_METADATA] = (
            dict(records.get(TOPOLOG_METADATA, {}))
            | b.identity
            | {
                "first_schema_id": str(b.first_schema_id),
                "first_channel_id": str(b.first_channel_id),
                "append_format": APPEND_FORMAT,
            }
        )
        metadata_indexes: list[MetadataIndex] = []
        for name, values in records.items():
            raw = serialize(Metadata(name=name, metadata=values))
            metadata_indexes.append(
                MetadataIndex(offset=b.cut + len(out), length=len(raw), name=name)
            )
            out.extend(raw)

        data_crc = zlib.crc32(out, b.data_crc) if b.data_crc else 0
        out.extend(struct.pack("<BQI", Opcode.DATA_END, 4, data_crc))

        o = b.summary
        stats = None
        if o.statistics is not None:
            n = len(self._messages)
            t0 = min(m[0] for m in self._messages) if n else 0
            t1 = max(m[0] for m in self._messages) if n else 0
            if o.statistics.message_count > 0 and n:
                t0, t1 = (
                    min(t0, o.statistics.message_start_time),
                    max(t1, o.statistics.message_end_time),
                )
            elif not n:
                t0, t1 = o.statistics.message_start_time, o.statistics.message_end_time
            stats = replace(
                o.statistics,
                message_count=o.statistics.message_count + n,
                schema_count=o.statistics.schema_count + len(self._schemas),
                channel_count=o.statistics.channel_count + len(self._channels),
                metadata_count=o.statistics.metadata_count + len(records),
                chunk_count=o.statistics.chunk_count + len(chunk_indexes),
                message_start_time=t0,
                message_end_time=t1,
                channel_message_counts=dict(o.statistics.channel_message_counts)
                | {cid: counts[cid] for cid in sorted(counts)},
            )
        groups: list[tuple[int, list[object]]] = [
            (Opcode.SCHEMA, [*o.schemas, *self._schemas.values()]),
            (Opcode.CHANNEL, [*o.channels, *self._channels.values()]),
            (Opcode.STATISTICS, [stats] if stats is not None else []),
            (Opcode.CHUNK_INDEX, [*o.chunk_indexes, *chunk_indexes]),
            (Opcode.ATTACHMENT_INDEX, list(o.attachment_indexes)),
            (Opcode.METADATA_INDEX, [*o.metadata_indexes, *metadata_indexes]),
        ]
        summary_start = b.cut + len(out)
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
        out.extend(summary)
        out.extend(footer_head + struct.pack("<I", crc) + MAGIC)
        return bytes(out)

    # -------------------------------------------------------------------------------
    # commit/rollback
    def commit(self) -> Path:
        """Write everything (journaled in place, or as a renamed copy) and release the lock.

        Returns
        -------
        Path
            The annotated file.
        """
        self._check_open()
        try:
            tail = self.build_tail()
            if self.output is None:
                self._commit_in_place(tail)
            else:
                self._commit_copy(tail, self.output)
            log.debug(
                "%s: appended %d messages on %d channels after offset %d",
                self.path,
                len(self._messages),
                len(self._channels),
                self._base.cut,
            )
            return self.path
        finally:
            self._close()

    def rollback(self) -> None:
        """Drop the buffered data and release the lock; the file was never touched."""
        self._close()

    def _check_open(self) -> None:
        if self._lock is None:
            raise ValueError("this AnnotationSink is already committed or rolled back")

    def _close(self) -> None:
        self._messages = []
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def _commit_in_place(self, tail: bytes) -> None:
        path, cut = self.source, self._base.cut
        fd = os.open(path, os.O_RDWR | os.O_CLOEXEC)
        try:
            size = os.fstat(fd).st_size
            if size != self._base.size:
                raise OutputError(
                    "changed size while it was being annotated; nothing written", path
                )
            try:
                journal = write_journal(path, fd, original_size=size, cut=cut)
            except BaseException as error:
                journal_temp_path(path).unlink(missing_ok=True)
                if isinstance(error, OSError):
                    raise OutputError(
                        f"cannot write the journal ({error.strerror}); log untouched", path
                    ) from None
                raise
            try:
                os.ftruncate(fd, cut)
                checkpoint("truncated")
                for start in range(0, len(tail), PIECE):
                    _pwrite_all(fd, tail[start : start + PIECE], cut + start)
                    checkpoint("tail_piece")
                checkpoint("tail_written")
                os.fsync(fd)
                checkpoint("tail_fsynced")
            except BaseException as error:
                # Put the original bytes back now rather than leave it to the next run.
                backup = read_journal(journal)
                if backup is not None:
                    restore(path, fd, backup)
                    journal.unlink()
                    fsync_dir(path.parent)
                    log.warning("%s: append failed; original bytes restored", path)
                if isinstance(error, OSError):
                    raise OutputError(
                        f"cannot append ({error.strerror}); original restored", path
                    ) from None
                raise
            journal.unlink()
            checkpoint("journal_unlinked")
            fsync_dir(path.parent)
            checkpoint("committed")
        finally:
            os.close(fd)

    def _commit_copy(self, tail: bytes, target: Path) -> None:
        cut = self._base.cut
        temp = target.with_name(f".{target.name}.topolog-tmp")
        try:
            with open(self.source, "rb") as src, open(temp, "wb") as dst:
                if os.fstat(src.fileno()).st_size != self._base.size:
                    raise OutputError("changed size while it was being annotated", self.source)
                _copy_prefix(src, dst, cut, self.source)
                dst.seek(cut)
                dst.write(tail)
                dst.flush()
                os.fsync(dst.fileno())
            os.replace(temp, target)
            fsync_dir(target.parent)
        except BaseException as error:
            temp.unlink(missing_ok=True)
            if isinstance(error, OSError):
                raise OutputError(f"cannot write ({error.strerror})", target) from None
            raise

    def __enter__(self) -> AnnotationSink:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.rollback()
