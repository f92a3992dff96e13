"""Append new channels to an MCAP log without ever putting the original bytes at risk.

The protocol (docs/design.md, "Never lose the user's data"):

1. Take an exclusive lock on the log; undo an interrupted earlier append from its journal.
2. Read the footer, summary and DataEnd (never the data section: the write phase must not depend
   on the log's size). The cut offset is the original data end: the DataEnd record's position, or
   the one a previous topolog run recorded in its ``topolog`` metadata (re-annotation replaces
   that run's data).
3. Buffer the messages: the first ``spill_bytes`` (4 MiB) in memory, every one after that in
   unlinked temporary files beside the output (:mod:`topolog.output.spill`), so memory does not
   grow with the log. Nothing touches the log until commit.
4. Commit: write the whole new tail into an unlinked temporary file beside the output, one chunk
   in memory at a time (:mod:`topolog.output.mcap_tail`: own zstd chunks, their message indexes,
   metadata, a new DataEnd, a summary = original records + new ones, merged statistics, summary
   offsets, footer); only then back up bytes ``[cut, EOF)`` into a checksummed journal (temp name,
   fsync, rename, fsync dir); truncate the log to the cut; copy the tail in after it
   (``copy_file_range``); fsync; delete the journal; fsync the directory. A kill before the
   journal leaves the log untouched and the temporary files gone (the kernel frees unlinked
   files); after it, the journal restores the original as before. A copy (``output``) needs no
   journal: its original part is copied and flushed by a background thread from step 2 on
   (:mod:`topolog.output.copy_ahead`, into an anonymous file), and the commit adds the tail,
   flushes and links the file into place.

Everything written is a function of the original tail and the buffered messages only (no wall clock,
no library version string, sorted messages), so annotating twice gives the same bytes as annotating
once.

Nothing the cut depends on is taken on trust (docs/design.md); :mod:`topolog.output.append_base`
finds it, reading only. The summary's indexes must cover
every record of the data section (mcap_layout.check_coverage); otherwise, or when the summary is
missing or does not parse, the index is rebuilt by one scan that checks every record
(mcap_scan.py), and a file the scan cannot read and index to its end (truncated, a length that
lies, a corrupt chunk, messages outside chunks) is never cut in place. A copy (``output``) keeps
what it can: the prefix up to the last complete chunk, with that chunk's message indexes rebuilt
when they were cut off, or, when no prefix can be indexed, a rewrite of every readable message
into new chunks (mcap_rewrite.py). A previous run's ``topolog`` record is checked field by field
against the layout (``append_base._previous_base``) before its cut is used.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import stat
import tempfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO

from mcap.records import (
    Channel,
    Schema,
)

from topolog.errors import OutputError
from topolog.fileio import exclusive_temp, pwrite_all, remove_dead_temps
from topolog.output.append_base import (
    APPEND_FORMAT,
    RESERVED_KEYS,
    TOPOLOG_METADATA,
    AppendBase,
    inspect_path,
)
from topolog.output.copy_ahead import PrefixCopy, copy_range
from topolog.output.faults import checkpoint
from topolog.output.interrupt import shielded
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
    describe,
)
from topolog.output.mcap_rewrite import rewrite
from topolog.output.mcap_tail import TailPlan, write_tail
from topolog.output.spill import MessageSpill

log = logging.getLogger(__name__)

#: uncompressed bytes per new chunk (the reference writers' default)
DEFAULT_CHUNK_SIZE = 1 << 20
#: zstd level of new chunks (zstd's default: fast, and derived JSON compresses ~10x anyway)
DEFAULT_COMPRESSION_LEVEL = 3
#: message bytes a sink keeps in memory before it spills them to disk
DEFAULT_SPILL_BYTES = 4 << 20
#: what a buffered message costs besides its data (tuple, ints, bytes header), for the threshold
_PENDING_OVERHEAD = 200

_U64 = (1 << 64) - 1


def real_path(path: Path) -> Path:
    """Resolve the symbolic links of ``path`` to the file it names.

    The journal and the lock belong to that file, so that an append through a link and a recover
    of the real path, or the reverse, meet.
    """
    return Path(os.path.realpath(path))


def _recover_locked(real: Path, shown: Path) -> str:
    final, temp = journal_path(real), journal_temp_path(real)
    if final.exists():
        journal = read_journal(final)
        if journal is None:
            try:
                inspect_path(real)
            except OutputError:
                raise OutputError(
                    f"has a damaged journal ({final.name}) and is itself incomplete; keep both "
                    "files and do not annotate it again",
                    shown,
                ) from None
            # The journal is renamed into place only once complete, so a damaged one over a complete
            # log is disk damage after a finished append: the log is the good copy.
            final.unlink()
            temp.unlink(missing_ok=True)
            fsync_dir(real.parent)
            return "discarded incomplete journal"
        with shielded():
            fd = os.open(real, os.O_RDWR | os.O_CLOEXEC)
            try:
                restore(real, fd, journal)
            finally:
                os.close(fd)
            final.unlink()
            temp.unlink(missing_ok=True)
            fsync_dir(real.parent)
        return "restored original from journal"
    if temp.exists():
        # Never renamed into place, so the log was never touched by that append.
        temp.unlink()
        fsync_dir(real.parent)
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
        When ``path`` is not an MCAP file, the log is being annotated right now, or the journal
        cannot be trusted.
    """
    path = Path(path)
    real = real_path(path)
    if not path.exists():
        raise OutputError("does not exist", path)
    if not real.is_file():
        raise OutputError("is not a file: recover takes an MCAP log", path)
    try:
        with open(real, "rb") as f:
            magic = f.read(len(MAGIC))
    except OSError as error:
        raise OutputError(f"cannot be read ({describe(error)})", path) from None
    if magic != MAGIC:
        kept = " (its journal is kept)" if journal_path(real).exists() else ""
        raise OutputError(f"is not an MCAP log (no MCAP magic at its start){kept}", path)
    if not journal_path(real).exists() and not journal_temp_path(real).exists():
        # Only an appender holding the lock creates a journal: without one there is nothing to
        # do, and no lock to take (it would refuse a log that other runs are copying).
        return "nothing to recover"
    lock = LogLock(real)
    try:
        return _recover_locked(real, path)
    except OSError as error:
        raise OutputError(f"cannot recover ({describe(error)})", path) from None
    finally:
        lock.release()


def _check_writable(real: Path, shown: Path) -> None:
    """Refuse to modify a file that is read-only, even for root (who may write it anyway)."""
    mode = os.stat(real).st_mode
    if not mode & stat.S_IWUSR or not os.access(real, os.W_OK):
        raise OutputError(
            f"is read-only (mode {stat.S_IMODE(mode):04o}); it is never modified: write a copy "
            "with --output",
            shown,
        )


@dataclass(frozen=True)
class TailFile:
    """The new tail, in an open temporary file (``length`` bytes from its start)."""

    fd: int
    length: int

    def copy_to(self, fd: int, offset: int, *, step: str = "") -> None:
        """Write the tail into ``fd`` at ``offset``, a piece at a time.

        The copy is done in the kernel where it can; ``step`` names the checkpoint passed after
        each piece.
        """
        try:
            copy_range(self.fd, fd, self.length, dst_offset=offset, piece=PIECE, step=step)
        except EOFError:
            raise OSError(errno.EIO, "the tail's temporary file ended early") from None

    def pieces(self) -> Iterator[bytes]:
        """Yield the tail's bytes in order, at most ``PIECE`` bytes at a time."""
        done = 0
        while done < self.length:
            piece = os.pread(self.fd, min(PIECE, self.length - done), done)
            if not piece:
                raise OSError(errno.EIO, "the tail's temporary file ended early")
            yield piece
            done += len(piece)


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
        base: AppendBase,
        chunk_size: int,
        compression_level: int,
        spill_bytes: int = DEFAULT_SPILL_BYTES,
        temp_dir: Path | None = None,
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
        #: messages not yet spilled: (log_time, channel, insertion order, publish_time, data)
        self._pending: list[tuple[int, int, int, int, bytes]] = []
        self._pending_bytes = 0
        self._count = 0
        #: where messages go once ``spill_bytes`` of them are buffered (None until then)
        self._spill: MessageSpill | None = None
        self._spill_bytes = spill_bytes
        #: where the spill and the tail's temporary file go: the output's folder
        self._temp_dir = temp_dir
        self._metadata: dict[str, dict[str, str]] = {}
        #: the file written in place (``source`` with symbolic links resolved)
        self._real = source
        #: a rewritten copy of the source (module mcap_rewrite) that becomes ``output`` on commit
        self._rewritten: Path | None = None
        #: the copy of the source's original part that becomes ``output`` on commit
        self._copy: PrefixCopy | None = None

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
        spill_bytes: int = DEFAULT_SPILL_BYTES,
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
        spill_bytes : int
            Message bytes kept in memory; beyond them every message goes to unlinked temporary
            files in the output's folder (:mod:`topolog.output.spill`), so memory does not grow
            with the log (default 4 MiB; the written bytes are the same either way).

        Raises
        ------
        OutputError
            Locked by another process, not an indexed MCAP, read-only, ``output`` exists, or an
            unfinished append of the input when writing to ``output``.
        """
        source = Path(log_path)
        if not source.is_file():
            raise OutputError("does not exist or is not a file", source)
        real = real_path(source)
        target: Path | None = None if output is None else Path(output)
        if target is not None and target.exists() and os.path.samefile(target, source):
            target = None
        lock = LogLock(real, shared=target is not None)
        rewritten: Path | None = None
        try:
            pending = journal_path(real).exists() or journal_temp_path(real).exists()
            if target is None:
                if pending:
                    log.warning("%s: %s", source, _recover_locked(real, source))
                _check_writable(real, source)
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
            layout, base = inspect_path(real, in_place=target is None, shown=source)
            if target is not None and layout.rewrite:
                # a name of its own, created exclusively: never another run's copy, nor a file
                # of the user's (see PrefixCopy for the copy of a log that needs no rewrite)
                remove_dead_temps(target)
                fd, rewritten = exclusive_temp(target)
                log.warning(
                    "%s: %s; the copy rewrites its messages into new indexed chunks",
                    source,
                    layout.problem,
                )
                with open(real, "rb") as f, os.fdopen(fd, "wb") as out:
                    rewrite(f, source, layout, out)
                _, base = inspect_path(rewritten, shown=source)
        except OSError as error:
            lock.release()
            if rewritten is not None:
                rewritten.unlink(missing_ok=True)
            raise OutputError(f"cannot be read ({describe(error)})", source) from None
        except BaseException:
            lock.release()
            if rewritten is not None:
                rewritten.unlink(missing_ok=True)
            raise
        sink = cls(
            source=source,
            output=target,
            force=force,
            lock=lock,
            base=base,
            chunk_size=chunk_size,
            compression_level=compression_level,
            spill_bytes=spill_bytes,
            temp_dir=(real if target is None else target).parent,
        )
        sink._real, sink._rewritten = real, rewritten
        if target is not None and rewritten is None:
            try:
                # The original part of the copy is known now: copy it while the frames decode.
                sink._copy = PrefixCopy.start(real, base.kept, target, shown=source)
            except BaseException as error:
                lock.release()
                if isinstance(error, OSError):
                    raise OutputError(f"cannot write ({describe(error)})", target) from None
                raise
        return sink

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
        payload = bytes(data)
        self._pending.append((log_time, channel_id, self._count, publish, payload))
        self._count += 1
        self._pending_bytes += len(payload) + _PENDING_OVERHEAD
        if self._pending_bytes > self._spill_bytes:
            self._spill_pending()

    def _spill_pending(self) -> None:
        """Move the buffered messages to the spill (created on first use), in arrival order."""
        try:
            if self._spill is None:
                self._spill = MessageSpill(self._temp_dir)
            for log_time, cid, _, publish, data in self._pending:
                self._spill.add(cid, log_time, publish, data)
        except OSError as error:
            raise self._temp_error(error) from None
        self._pending = []
        self._pending_bytes = 0

    @property
    def spilled(self) -> int:
        """Messages on disk (in the spill) rather than in memory, so far."""
        return 0 if self._spill is None else self._spill.count

    def set_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Set a metadata record, replacing an earlier one of that name.

        For ``topolog`` the sink adds the original file's identity and data end itself.
        """
        self._check_open()
        record = {str(k): str(v) for k, v in values.items()}
        if name == TOPOLOG_METADATA and any(k in record for k in RESERVED_KEYS):
            raise ValueError(f"metadata keys {RESERVED_KEYS} are written by the sink itself")
        self._metadata[name] = record

    # ------------------------------------------------------------------------------------ building
    def _sorted_messages(self) -> Iterator[tuple[int, int, int, bytes]]:
        """Yield every message as ``(log_time, channel_id, publish_time, data)``.

        In the order of ``sorted()`` over ``(log_time, channel_id, insertion order)``: from
        memory, or merged back from the spill once anything went there.
        """
        if self._spill is None:
            for log_time, cid, _, publish, data in sorted(self._pending):
                yield log_time, cid, publish, data
            return
        self._spill_pending()
        yield from self._spill.merged()

    def _tail_plan(self) -> TailPlan:
        b = self._base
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
        return TailPlan(
            cut=b.cut,
            data_crc=b.data_crc,
            summary=b.summary,
            schemas=tuple(self._schemas.values()),
            channels=tuple(self._channels.values()),
            metadata=records,
            chunk_size=self._chunk_size,
            level=self._level,
        )

    def _write_tail(self) -> tuple[IO[bytes], int]:
        """Return the new tail in an unlinked temporary file beside the output, and its length."""
        handle = tempfile.TemporaryFile(  # noqa: SIM115 (returned open)
            prefix=".topolog-tail-", dir=self._temp_dir, buffering=PIECE
        )
        try:
            length = write_tail(handle, self._tail_plan(), self._sorted_messages())
            handle.flush()
            checkpoint("tail_built")
        except BaseException as error:
            with contextlib.suppress(OSError):  # closing flushes again: a full disk fails again
                handle.close()
            if isinstance(error, OSError):
                raise self._temp_error(error) from None
            raise
        return handle, length

    def _temp_error(self, error: OSError) -> OutputError:
        """Say that temporary files (spill, tail) cannot be written, so nothing was."""
        return OutputError(
            f"cannot write temporary files in {self._temp_dir or '.'} ({describe(error)}); "
            "nothing written",
            self.path,
        )

    def build_tail(self) -> bytes:
        """Every byte that goes after the cut: new chunks, indexes, metadata, summary and footer.

        (In memory, for tests and small logs: :meth:`commit` streams the same bytes through a
        temporary file.)
        """
        handle, length = self._write_tail()
        with handle:
            return os.pread(handle.fileno(), length, 0)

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
            tail, length = self._write_tail()
            with tail:
                source = TailFile(tail.fileno(), length)
                if self.output is None:
                    self._commit_in_place(source)
                elif self._rewritten is not None:
                    self._commit_rewritten(source, self._rewritten, self.output)
                else:
                    self._commit_copy(source, self.output)
            log.debug(
                "%s: appended %d messages on %d channels after offset %d",
                self.path,
                self._count,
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
        self._pending = []
        if self._copy is not None:
            self._copy.cancel()
            self._copy = None
        if self._spill is not None:
            self._spill.close()
            self._spill = None
        if self._rewritten is not None:
            self._rewritten.unlink(missing_ok=True)  # (gone already once committed)
            self._rewritten = None
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def _commit_in_place(self, tail: TailFile) -> None:
        shown, path, cut = self.source, self._real, self._base.cut
        try:
            fd = os.open(path, os.O_RDWR | os.O_CLOEXEC)
        except OSError as error:  # (nothing written yet)
            raise OutputError(f"cannot be opened to append ({describe(error)})", shown) from None
        try:
            size = os.fstat(fd).st_size
            if size != self._base.size:
                raise OutputError(
                    "changed size while it was being annotated; nothing written", shown
                )
            try:
                journal = write_journal(path, fd, original_size=size, cut=cut)
            except BaseException as error:
                journal_temp_path(path).unlink(missing_ok=True)
                if isinstance(error, OSError):
                    raise OutputError(
                        f"cannot write the journal ({describe(error)}); log untouched", shown
                    ) from None
                raise
            try:
                os.ftruncate(fd, cut)
                checkpoint("truncated")
                tail.copy_to(fd, cut, step="tail_piece")
                checkpoint("tail_written")
                os.fsync(fd)
                checkpoint("tail_fsynced")
            except BaseException as error:
                # Put the original bytes back now rather than leave it to the next run; no signal
                # may interrupt that (a second Ctrl-C, a SIGTERM: they are delivered after it).
                with shielded():
                    backup = read_journal(journal)
                    if backup is not None:
                        restore(path, fd, backup)
                        journal.unlink()
                        fsync_dir(path.parent)
                        why = (
                            "interrupted" if isinstance(error, (KeyboardInterrupt, SystemExit))
                            else "failed"
                        )
                        log.warning("%s: append %s; original bytes restored", shown, why)
                if isinstance(error, OSError):
                    raise OutputError(
                        f"cannot append ({describe(error)}); original restored", shown
                    ) from None
                raise
            with shielded():  # the new tail is durable: finish the commit, then take a signal
                journal.unlink()
                checkpoint("journal_unlinked")
                try:
                    fsync_dir(path.parent)
                except OSError as error:  # the log is whole: only the journal's removal may
                    log.warning("%s: annotations appended, but the folder could not be "  # redo
                                "synced (%s)", shown, describe(error))
                checkpoint("committed")
        finally:
            os.close(fd)

    def _commit_copy(self, tail: TailFile, target: Path) -> None:
        """Add the bridge and the tail to the prefix copied since :meth:`open`; put it in place."""
        assert self._copy is not None
        b = self._base

        def write_rest(fd: int) -> None:
            pwrite_all(fd, b.bridge, b.kept)
            tail.copy_to(fd, b.cut)

        self._copy.finish(write_rest, expected_size=b.size)
        self._copy = None

    def _commit_rewritten(self, tail: TailFile, rewritten: Path, target: Path) -> None:
        """Append ``tail`` to the rewritten copy (ours: no journal needed) and rename it."""
        try:
            with open(rewritten, "r+b") as dst:
                if os.fstat(dst.fileno()).st_size != self._base.size:
                    raise OutputError("changed size while it was being written", rewritten)
                dst.truncate(self._base.cut)
                tail.copy_to(dst.fileno(), self._base.cut)
                os.fsync(dst.fileno())
            os.replace(rewritten, target)
            fsync_dir(target.parent)
        except OSError as error:
            raise OutputError(f"cannot write ({describe(error)})", target) from None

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
