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
    """A validated journal: the bytes to put back at ``cut`` (log then ``original_size`` long)."""

    original_size: int
    cut: int
    prefix_sha256: bytes
    payload: bytes


def write_journal(log_path: Path, fd: int, *, original_size: int, cut: int) -> Path:
    """Back up bytes ``[cut, original_size)`` of the open log ``fd`` into its journal, durably.

    Returns
    -------
    Path
        The journal's final path.
    """
    payload = os.pread(fd, original_size - cut, cut)
    if len(payload) != original_size - cut:
        raise OutputError(f"could not read its last {original_size - cut} bytes", log_path)
    fields = _FIELDS.pack(JOURNAL_MAGIC, original_size, cut, len(payload), prefix_digest(fd, cut))
    checksum = hashlib.sha256(fields + payload).digest()
    temp, final = journal_temp_path(log_path), journal_path(log_path)
    with open(temp, "wb") as out:
        out.write(fields + checksum)
        out.flush()
        checkpoint("journal_header")
        for start in range(0, len(payload), PIECE):
            out.write(payload[start : start + PIECE])
            out.flush()
            checkpoint("journal_payload")
        os.fsync(out.fileno())
    checkpoint("journal_fsynced")
    os.replace(temp, final)
    checkpoint("journal_renamed")
    fsync_dir(final.parent)
    checkpoint("journal_dir_fsynced")
    return final


def read_journal(path: Path) -> Journal | None:
    """Read and check a journal; ``None`` when it is damaged (wrong size, magic or checksum)."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise OutputError(f"cannot read the journal ({error.strerror})", path) from None
    if len(data) < HEADER_LEN:
        return None
    magic, original_size, cut, payload_size, prefix = _FIELDS.unpack_from(data, 0)
    checksum = data[_FIELDS.size : HEADER_LEN]
    payload = data[HEADER_LEN:]
    if (
        magic != JOURNAL_MAGIC
        or payload_size != len(payload)
        or original_size != cut + payload_size
        or hashlib.sha256(data[: _FIELDS.size] + payload).digest() != checksum
    ):
        return None
    return Journal(original_size=original_size, cut=cut, prefix_sha256=prefix, payload=payload)


def restore(log_path: Path, fd: int, journal: Journal) -> None:
    """Put the journal's bytes back into the open log ``fd`` and fsync it (idempotent).

    Raises
    ------
    OutputError
        When the journal does not belong to this log (its bytes before the cut differ).
    """
    size = os.fstat(fd).st_size
    if size < journal.cut or prefix_digest(fd, journal.cut) != journal.prefix_sha256:
        raise OutputError(
            "has a topolog journal that does not match it (was the log replaced?); move "
            f"{journal_path(log_path).name} away if the log is known to be good",
            log_path,
        )
    for start in range(0, len(journal.payload), PIECE):
        pwrite_all(fd, journal.payload[start : start + PIECE], journal.cut + start)
        checkpoint("restore_piece")
    os.ftruncate(fd, journal.original_size)
    os.fsync(fd)
    checkpoint("restored")
