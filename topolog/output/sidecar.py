"""Sidecar output: topolog's channels in a file of their own beside the log, which is untouched.

``topolog annotate LOG --sidecar`` writes ``<LOG's file name>.topolog.mcap`` beside it
(``run.mcap`` -> ``run.mcap.topolog.mcap``): only topolog's schemas, channels, messages and its
``topolog`` metadata record. The name keeps the log's suffix, so it never meets a converted bag
(``run.bag`` -> ``run.topolog.mcap``) or an ``--output-dir`` copy (``DIR/run.topolog.mcap``).

The messages and channel ids are those an in-place append would write: the sidecar is built by the
in-place appender's own tail builder (:meth:`AnnotationSink.build_tail`) on an empty file, so its
topolog messages are byte for byte the in-place ones, and its channel and schema ids start above
the log's (Foxglove opening both files never sees two channels with one id).

Its ``topolog`` record says what it is and of what (:data:`IDENTITY_KEYS`): ``kind = sidecar``,
``log`` (the log's file name), ``log_size`` (bytes) and ``log_tail_sha256``, the SHA-256 of the
log's tail: with ``log_digest_of = summary``, the bytes from its DataEnd record to its end (DataEnd,
summary, footer; the same digest an in-place append records as ``original_tail_sha256``), which
list every chunk's offset, size and time range and the message counts, so the digest changes when
the log does; for a log without a usable summary, ``log_digest_of = last N bytes``, its last
1 MiB (or all of it when smaller). Either costs a read of the summary (or 1 MiB), never of the
data, also for a huge log in object storage. Whoever reads a sidecar (:func:`check_sidecar`)
recomputes it and refuses a sidecar of another version of the log.

Writing is safe: a local sidecar is written under a temporary name, fsynced and renamed into place
(:func:`topolog.output.atomic.atomic_output`); an object store shows an upload only once it is
complete. A file at the sidecar's name that is not a sidecar is replaced only when asked.
"""

from __future__ import annotations

import hashlib
import io
import itertools
import logging
import os
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from mcap.records import Header, Statistics

from topolog.errors import OutputError, TopologError
from topolog.output.append_base import (
    TOPOLOG_METADATA,
    AppendBase,
    inspect_file,
    topolog_metadata_in,
)
from topolog.output.atomic import atomic_output
from topolog.output.journal import fsync_dir, journal_path, journal_temp_path
from topolog.output.lock import LogLock
from topolog.output.mcap_append import AnnotationSink, TailFile, real_path
from topolog.output.mcap_layout import MAGIC, Summary, read_layout, serialize
from topolog.recording.remote import (
    RemoteFile,
    explain,
    filesystem,
    is_url,
    url_join,
    url_name,
    url_parent,
)

log = logging.getLogger(__name__)

#: what a sidecar's name adds to its log's file name
SIDECAR_SUFFIX = ".topolog.mcap"
#: the ``kind`` of a sidecar's ``topolog`` record
SIDECAR_KIND = "sidecar"
#: bytes at the end of a log without a usable summary that its digest covers
DIGEST_TAIL_BYTES = 1 << 20
#: the keys a sidecar's ``topolog`` record adds: what it is, and of which log
IDENTITY_KEYS = ("kind", "log", "log_size", "log_tail_sha256", "log_digest_of")

Location = Path | str


def sidecar_name(log_name: str) -> str:
    """Return the sidecar's name for a log's name (``run.mcap`` -> ``run.mcap.topolog.mcap``)."""
    return log_name + SIDECAR_SUFFIX


def sidecar_path(log_path: Location, folder: Location | None = None) -> Location:
    """Return where the sidecar of ``log_path`` goes: beside it, or in ``folder``.

    Parameters
    ----------
    log_path : Path or str
        A local log or a URL.
    folder : Path or str, optional
        A local folder or a URL prefix (``--output-dir``).
    """
    text = str(log_path)
    name = sidecar_name(url_name(text) if is_url(log_path) else Path(log_path).name)
    where = folder if folder is not None else (
        url_parent(text) if is_url(log_path) else Path(log_path).parent)
    return url_join(str(where), name) if is_url(where) else Path(where) / name


def _open(location: Location) -> Any:
    """Open a local file or a URL for reading."""
    return RemoteFile(str(location)) if is_url(location) else open(location, "rb")  # noqa: SIM115


def digest_of(f: Any) -> dict[str, str]:
    """Return a log's identity keys (size and tail digest) from its open file.

    Parameters
    ----------
    f : binary file
        Seekable: a local file or a :class:`~topolog.recording.remote.RemoteFile`.
    """
    f.seek(0, io.SEEK_END)
    size = f.tell()
    try:
        digest, what = read_layout(f, "log").tail_sha256, "summary"
    except (OutputError, EOFError):  # no usable summary: its last bytes
        covered = min(size, DIGEST_TAIL_BYTES)
        f.seek(size - covered)
        digest, what = hashlib.sha256(f.read(covered)).hexdigest(), f"last {covered} bytes"
    return {"log_size": str(size), "log_tail_sha256": digest, "log_digest_of": what}


def _exists(location: Location) -> bool:
    if not is_url(location):
        return Path(location).exists()
    fs, path = filesystem(str(location), OutputError)
    try:
        fs.invalidate_cache(path)  # another process (a batch worker) may have written it since
        return bool(fs.exists(path))
    except Exception as error:  # noqa: BLE001 - see explain()
        raise OutputError(f"cannot look it up ({explain(error)})", location) from None


def read_sidecar(location: Location) -> dict[str, str] | None:
    """Return the ``topolog`` record of the file at ``location``; None when there is none.

    Raises
    ------
    OutputError
        The file exists but is not a readable indexed MCAP.
    """
    if not _exists(location):
        return None
    try:
        with _open(location) as f:
            return topolog_metadata_in(f, location)
    except OSError as error:
        raise OutputError(f"cannot read ({error.strerror or error})", location) from None
    except TopologError as error:
        raise OutputError(error.message, location) from None


def is_sidecar(metadata: dict[str, str] | None) -> bool:
    """Return whether a ``topolog`` record is a sidecar's."""
    return metadata is not None and metadata.get("kind") == SIDECAR_KIND


def check_sidecar(
    location: Location, log_path: Location, metadata: dict[str, str] | None = None,
    log_file: Any = None,
) -> dict[str, str]:
    """Return a sidecar's ``topolog`` record once it is known to belong to the log as it is now.

    Parameters
    ----------
    location : Path or str
        The sidecar.
    log_path : Path or str
        The log it should describe.
    metadata : dict, optional
        The sidecar's record, when already read.
    log_file : binary file, optional
        The log, open (else it is opened).

    Raises
    ------
    OutputError
        The file is not a sidecar, or the log's size or digest is not the one it records.
    """
    metadata = metadata if metadata is not None else read_sidecar(location)
    if not is_sidecar(metadata):
        raise OutputError("is not a topolog sidecar (no kind=sidecar in its topolog metadata)",
                          location)
    assert metadata is not None
    if log_file is None:
        with _open(log_path) as f:
            now = digest_of(f)
    else:
        now = digest_of(log_file)
    if any(metadata.get(k) != now[k] for k in ("log_size", "log_tail_sha256", "log_digest_of")):
        recorded = metadata.get("input")
        if recorded and recorded != (url_name(str(log_path)) if is_url(log_path)
                                     else Path(log_path).name):
            raise OutputError(f"is the topolog sidecar of another log ({recorded}), not of "
                              f"{log_path}", location)
        raise OutputError(
            f"is a topolog sidecar of another version of {log_path} (it records "
            f"{metadata.get('log_size', '?')} bytes and tail digest "
            f"{metadata.get('log_tail_sha256', '?')[:12]}, the log has {now['log_size']} bytes "
            f"and {now['log_tail_sha256'][:12]}); annotate the log again with --sidecar",
            location,
        )
    return metadata


def find_sidecar(log_path: Location) -> Location | None:
    """Return the sidecar beside ``log_path`` when there is one that belongs to it.

    Raises
    ------
    OutputError
        There is a file at the sidecar's name that is not a sidecar of the log as it is now.
    """
    location = sidecar_path(log_path)
    if not _exists(location):
        return None
    check_sidecar(location, log_path)
    return location


def write_file(location: Location, data: bytes | Iterable[bytes]) -> None:
    """Write ``data`` as the whole file at ``location``, never leaving a partial file there.

    A local file is written under a temporary name, fsynced, renamed and its folder fsynced; an
    object is uploaded in one request, or, when ``data`` comes in pieces, streamed (a multipart
    upload that the store shows only once complete, discarded on failure).

    Parameters
    ----------
    location : Path or str
        A local path or an fsspec URL.
    data : bytes or iterable of bytes
        The file's content, whole or in order in pieces (so a large file is never in memory).

    Raises
    ------
    OutputError
        The file cannot be written.
    """
    pieces = [data] if isinstance(data, bytes) else data
    if not is_url(location):
        target = Path(location)
        with atomic_output(target) as out:
            for piece in pieces:
                out.write(piece)
        fsync_dir(target.parent)
        return
    fs, path = filesystem(str(location), OutputError)
    try:
        if isinstance(data, bytes):
            fs.pipe_file(path, data)
            return
        out = fs.open(path, "wb")
        try:
            for piece in pieces:
                out.write(piece)
        except BaseException:
            discard = getattr(out, "discard", None)
            if discard is not None:
                discard()  # (an aborted multipart upload leaves no object)
            raise
        out.close()
    except Exception as error:  # noqa: BLE001 - see explain()
        raise OutputError(f"cannot write ({explain(error)})", location) from None


class _NoLock:
    """Stands for a :class:`LogLock` where there is nothing to lock (a log in object storage)."""

    def release(self) -> None:
        """Do nothing."""


class SidecarSink(AnnotationSink):
    """An :class:`AnnotationSink` that writes a sidecar (use :meth:`open_sidecar`).

    Everything the pipeline writes goes through the same calls as an in-place append; only the
    commit differs: the bytes are the log's topolog tail on an empty MCAP, written to the sidecar.
    """

    target: Location = ""
    identity: dict[str, str]
    _prefix: bytes = b""
    _log: Location = ""

    @classmethod
    def open_sidecar(
        cls,
        log_path: Location,
        target: Location,
        *,
        replace_other: bool = False,
        log_file: Any = None,
    ) -> SidecarSink:
        """Read the log's identity and ids, and check the sidecar's name is free or a sidecar.

        Parameters
        ----------
        log_path : Path or str
            An MCAP log (local or a URL); it is only read (a local one holds a shared lock
            meanwhile: no in-place append cuts it, other copies and sidecars may read it).
        target : Path or str
            Where the sidecar goes.
        replace_other : bool
            Replace a file at ``target`` that is not a topolog sidecar (``--force``).
        log_file : binary file, optional
            The log, already open (a remote log's :class:`RemoteFile`: its summary is read
            through it, and its fetched bytes are counted once).

        Raises
        ------
        OutputError
            The log is being annotated or has an unfinished append; ``target`` holds something
            else than a sidecar; its folder does not exist; the log cannot be indexed.
        """
        lock: Any = _NoLock()
        if not is_url(log_path):
            real = real_path(Path(log_path))
            lock = LogLock(real, shared=True)  # only read, as for a copy
        try:
            if not is_url(log_path) and (journal_path(real).exists() or
                                         journal_temp_path(real).exists()):
                raise OutputError(
                    "has an unfinished topolog append; run `topolog recover` on it first",
                    log_path,
                )
            _check_target(target, replace_other, log_path)
            opened = log_file is None
            f = _open(log_path) if opened else log_file
            try:
                _, base = inspect_file(f, log_path, in_place=False)
                identity = digest_of(f)
            finally:
                if opened:
                    f.close()
        except OSError as error:
            lock.release()
            raise OutputError(f"cannot be read ({error.strerror or error})", log_path) from None
        except BaseException:
            lock.release()
            raise
        header = serialize(Header(profile="", library="topolog"))
        prefix = MAGIC + header
        empty = Summary(
            schemas=(), channels=(),
            statistics=Statistics(message_count=0, schema_count=0, channel_count=0,
                                  attachment_count=0, metadata_count=0, chunk_count=0,
                                  message_start_time=0, message_end_time=0,
                                  channel_message_counts={}),
            chunk_indexes=(), attachment_indexes=(), metadata_indexes=(), other=(),
        )
        on_empty = AppendBase(
            cut=len(prefix), data_crc=zlib.crc32(prefix), summary=empty,
            identity=base.identity, first_schema_id=base.first_schema_id,
            first_channel_id=base.first_channel_id, size=len(prefix),
        )
        shown = Path(log_path) if not is_url(log_path) else Path(url_name(str(log_path)))
        sink = cls(source=shown, output=None, force=True, lock=lock, base=on_empty,
                   chunk_size=1 << 20, compression_level=3)
        name = url_name(str(log_path)) if is_url(log_path) else Path(log_path).name
        sink.target, sink._prefix, sink._log = target, prefix, log_path
        sink.identity = {"kind": SIDECAR_KIND, "log": name, **identity}
        return sink

    def set_metadata(self, name: str, values: Any) -> None:
        """As :meth:`AnnotationSink.set_metadata`; the ``topolog`` record gets the identity keys."""
        if name == TOPOLOG_METADATA:
            values = {**dict(values), **self.identity}
        super().set_metadata(name, values)

    def commit(self) -> Path:
        """Write the sidecar (temporary name and rename, or one upload) and release the log.

        Returns
        -------
        Path
            The sidecar (a str for a URL, despite the annotation shared with the in-place sink).
        """
        self._check_open()
        try:
            # (the tail is built in a temporary file and copied a piece at a time: never whole
            # in memory, however long the log)
            tail, length = self._write_tail()
            with tail:
                if not is_url(self._log) and os.stat(self._log).st_size != int(
                        self.identity["log_size"]):
                    raise OutputError(
                        "changed size while it was being annotated; nothing written", self._log
                    )
                pieces = itertools.chain([self._prefix], TailFile(tail.fileno(), length).pieces())
                write_file(self.target, pieces)
            return self.target  # type: ignore[return-value]
        finally:
            self._close()


def _check_target(target: Location, replace_other: bool, log_path: Location) -> None:
    """Refuse a sidecar name held by anything but a sidecar of this log (unless ``replace_other``).

    A sidecar of this log (an earlier run's, or one of an earlier version of the log) is
    replaced: annotating again replaces the annotations.
    """
    if not is_url(target) and not Path(target).parent.is_dir():
        raise OutputError("has no such parent directory", target)
    if replace_other or not _exists(target):
        return
    try:
        metadata = read_sidecar(target)
    except OutputError:
        metadata = None
    if not is_sidecar(metadata):
        raise OutputError(
            "exists and is not a topolog sidecar (a converted bag, an annotated copy or another "
            "file?); pass --force to replace it",
            target,
        )
    assert metadata is not None
    recorded = metadata.get("input")
    name = url_name(str(log_path)) if is_url(log_path) else Path(log_path).name
    if recorded and recorded != name:
        raise OutputError(f"is the topolog sidecar of another log ({recorded}); pass --force to "
                          "replace it", target)
