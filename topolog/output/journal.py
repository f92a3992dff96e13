"""The append journal: a checksummed backup of the bytes an append is about to overwrite.

Layout (little endian)::

    magic           8 B   b"TPLGJNL1"
    original_size   8 B   size of the log before the append
    cut             8 B   offset the append truncates the log to
    payload_size    8 B   == original_size - cut
    prefix_sha256  32 B   SHA-256 of the log's bytes [max(0, cut - 4096), cut)
    checksum       32 B   SHA-256 of everything above and the payload
    payload               the log's original bytes [cut, original_size)

The prefix digest ties a journal to its log; the checksum says the journal is whole.
The journal is written under a temporary name, fsynced, renamed into place and its directory fsynced
before the log is touched, so a journal under its final name is complete; the checksum still guards
against a damaged one being trusted.
"""

from __future__ import annotations

import hashlib
import logging
import os
import struct
from dataclasses import dataclass
from pathlib import Path

from topolog.errors import OutputError
from topolog.fileio import pwrite_all
from topolog.output.faults import checkpoint

log = logging.getLogger(__name__)

JOURNAL_MAGIC = b"TPLGJNL1"
_FIELDS = struct.Struct("<8sQQQ32s")
HEADER_LEN = _FIELDS.size + 32
#: bytes before the cut whose digest identifies the log a journal belongs to
PREFIX_LEN = 4096
#: write and restore in pieces of 256 KiB (a checkpoint between pieces; big enough that the
#: per-call cost is nothing next to the copy)
PIECE = 1 << 18


def journal_path(log_path: Path) -> Path:
    """Name the journal of ``log_path``.

    It lies beside the log, so that a rename is atomic (same file system).

    Parameters
    ----------
    log_path : Path
        The log being appended to.

    Returns
    -------
    Path
        ``<log name>.topolog-journal`` in the log's directory.
    """
    return log_path.with_name(log_path.name + ".topolog-journal")


def journal_temp_path(log_path: Path) -> Path:
    """Name the temporary file a journal is written under before it is renamed into place.

    Parameters
    ----------
    log_path : Path
        The log being appended to.

    Returns
    -------
    Path
        ``<log name>.topolog-journal.tmp`` in the log's directory.
    """
    return log_path.with_name(log_path.name + ".topolog-journal.tmp")


def pending_journal(log_path: str | Path) -> Path | None:
    """Find the journal an interrupted append left for ``log_path`` (links resolved).

    While it exists the log may be cut short: ``topolog recover`` (or the next annotate) restores
    it. A journal still under its temporary name is not reported: the log was never touched.

    Parameters
    ----------
    log_path : str or Path
        The log; a symbolic link is followed to the file it names.

    Returns
    -------
    Path or None
        The journal, or None when there is none (or the path cannot be resolved).
    """
    try:
        final = journal_path(Path(os.path.realpath(log_path)))
        return final if final.is_file() else None
    except (OSError, ValueError):
        return None


def unfinished_append(log_path: str | Path) -> str | None:
    """Say what a journal beside ``log_path`` means for a command that only reads it; else None.

    An append in place is going on (its process holds the log's lock: wait), or one was
    interrupted (the log may be cut short: ``topolog recover``).
    """
    from topolog.output.lock import appending_process

    journal = pending_journal(log_path)
    if journal is None:
        return None
    who = appending_process(Path(os.path.realpath(log_path)))
    if who is not None:
        return (f"is being annotated in place by another process ({who}), so what is read now may "
                "change; wait for it to finish")
    return (f"an interrupted topolog annotate left {journal.name} beside it, so the log may be cut "
            f"short: run `topolog recover {log_path}` to restore it")


def fsync_dir(path: Path) -> None:
    """Flush a directory to disk (``fsync``) so that a rename or unlink in it is durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def prefix_digest(fd: int, cut: int) -> bytes:
    """SHA-256 of the ``PREFIX_LEN`` bytes before ``cut`` in the open file ``fd``."""
    start = max(0, cut - PREFIX_LEN)
    return hashlib.sha256(os.pread(fd, cut - start, start)).digest()


@dataclass(frozen=True)
class Journal:
    """A validated journal: the bytes to put back at ``cut`` (log then ``original_size`` long).

    The payload stays in the journal file (``path``, from byte :data:`HEADER_LEN`), read in
    pieces when restored: a re-annotation's journal holds the earlier annotations too, which
    for a day-long log are far more than a run keeps in memory.
    """

    path: Path
    original_size: int
    cut: int
    prefix_sha256: bytes

    @property
    def payload_size(self) -> int:
        """Bytes of the payload (``original_size - cut``)."""
        return self.original_size - self.cut


def write_journal(log_path: Path, fd: int, *, original_size: int, cut: int) -> Path:
    """Back up bytes ``[cut, original_size)`` of the open log ``fd`` into its journal, durably.

    The bytes are copied a piece at a time (memory does not grow with them); the checksum, which
    the header holds before them, is written last, before the fsync and the rename.

    Returns
    -------
    Path
        The journal's final path.

    Raises
    ------
    OutputError
        The log's bytes cannot all be read (the caller removes the temporary journal).
    OSError
        The journal cannot be written.
    """
    size = original_size - cut
    fields = _FIELDS.pack(JOURNAL_MAGIC, original_size, cut, size, prefix_digest(fd, cut))
    digest = hashlib.sha256(fields)
    temp, final = journal_temp_path(log_path), journal_path(log_path)
    with open(temp, "wb") as out:
        out.write(fields + bytes(32))  # the checksum's place, filled in below
        out.flush()
        checkpoint("journal_header")
        for start in range(0, size, PIECE):
            want = min(PIECE, size - start)
            piece = os.pread(fd, want, cut + start)
            if len(piece) != want:
                raise OutputError(f"could not read its last {size} bytes", log_path)
            digest.update(piece)
            out.write(piece)
            out.flush()
            checkpoint("journal_payload")
        out.seek(_FIELDS.size)
        out.write(digest.digest())
        out.flush()
        os.fsync(out.fileno())
    checkpoint("journal_fsynced")
    os.replace(temp, final)
    checkpoint("journal_renamed")
    fsync_dir(final.parent)
    checkpoint("journal_dir_fsynced")
    return final


def read_journal(path: Path) -> Journal | None:
    """Check a journal, reading it in pieces; ``None`` when it is damaged (size, magic, checksum).

    Raises
    ------
    OutputError
        The journal cannot be read.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(HEADER_LEN)
            if len(head) < HEADER_LEN:
                return None
            magic, original_size, cut, payload_size, prefix = _FIELDS.unpack_from(head, 0)
            if (
                magic != JOURNAL_MAGIC
                or original_size != cut + payload_size
                or os.fstat(f.fileno()).st_size != HEADER_LEN + payload_size
            ):
                return None
            digest = hashlib.sha256(head[: _FIELDS.size])
            while piece := f.read(PIECE):
                digest.update(piece)
    except OSError as error:
        raise OutputError(f"cannot read the journal ({error.strerror})", path) from None
    if digest.digest() != head[_FIELDS.size : HEADER_LEN]:
        return None
    return Journal(path=path, original_size=original_size, cut=cut, prefix_sha256=prefix)


def _unreadable(log_path: Path, journal: Journal, error: OSError | str) -> OutputError:
    why = error if isinstance(error, str) else (error.strerror or str(error))
    return OutputError(f"cannot read the journal {journal.path.name} to restore from it ({why}); "
                       "keep it and run topolog recover again", log_path)


def _read_piece(log_path: Path, journal: Journal, backup: int, start: int) -> bytes:
    """Return the payload's piece at ``start`` (:data:`PIECE` bytes, fewer at the end)."""
    want = min(PIECE, journal.payload_size - start)
    try:
        piece = os.pread(backup, want, HEADER_LEN + start)
    except OSError as error:
        raise _unreadable(log_path, journal, error) from None
    if len(piece) != want:
        raise _unreadable(log_path, journal, f"it is {journal.payload_size - start} bytes short")
    return piece


def restore(log_path: Path, fd: int, journal: Journal) -> None:
    """Put the journal's bytes back into the open log ``fd`` and fsync it (idempotent).

    Raises
    ------
    OutputError
        When the journal does not belong to this log (its bytes before the cut differ), or
        cannot be read again (it is left in place: a later ``recover`` tries again).
    """
    size = os.fstat(fd).st_size
    if size < journal.cut or prefix_digest(fd, journal.cut) != journal.prefix_sha256:
        raise OutputError(
            "has a topolog journal that does not match it (was the log replaced?); move "
            f"{journal_path(log_path).name} away if the log is known to be good",
            log_path,
        )
    try:
        backup = os.open(journal.path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError as error:
        raise _unreadable(log_path, journal, error) from None
    try:
        for start in range(0, journal.payload_size, PIECE):
            piece = _read_piece(log_path, journal, backup, start)
            pwrite_all(fd, piece, journal.cut + start)  # (a failed write: OSError, as it is)
            checkpoint("restore_piece")
    finally:
        os.close(backup)
    os.ftruncate(fd, journal.original_size)
    os.fsync(fd)
    checkpoint("restored")
