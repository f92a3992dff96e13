"""Logs in object storage: ``s3://``, ``gs://`` and other fsspec URLs, read by range requests.

A URL is opened with fsspec (an optional extra, ``pip install 'topolog[remote]'``, imported only
when a URL is met) in its block-cache mode with small blocks (:data:`BLOCK_SIZE`): the small reads
of a header, a footer, a summary's records or a message index fetch the aligned block around
them once (the last :data:`CACHED_BLOCKS` are kept), and a large read (a chunk,
:data:`DIRECT_BYTES` or more) is one range request of exactly its bytes.
:class:`~topolog.recording.mcap.McapSource` reads a file from its end (footer, summary, chunk
indexes) and then only the chunks that hold the wanted channels, so reading one stream of a log
fetches the summary and the chunks that hold that stream, never more. (A chunk holds whatever
was recorded in its time span: in a log whose topics share chunks, one stream's chunks are most
of the file.) Every large range fetched is kept in a sparse temporary file (:class:`_Fetched`,
deleted on close): annotating reads the data twice (the robot's poses, then the frames), and the
second pass then costs no transfer, so a log is fetched at most once, memory staying flat (the
disk holds what was fetched, at most the log's size). :class:`RemoteFile` counts what was
fetched (:meth:`RemoteFile.transfer`).

Where the object store's endpoint and credentials come from is the storage library's business:
for S3, ``AWS_ENDPOINT_URL``, ``AWS_ACCESS_KEY_ID`` / ``AWS_SECRET_ACCESS_KEY``, ``AWS_PROFILE``
or an instance role, as for every AWS tool; fsspec's own ``FSSPEC_S3_...`` variables work too.
Every failure (no such bucket or object, no credentials, an unknown scheme, a missing storage
package, the service unreachable) is a one-line :class:`~topolog.errors.TopologError` naming the
URL.
"""

from __future__ import annotations

import bisect
import io
import logging
import posixpath
import re
import tempfile
from pathlib import Path
from typing import Any

from topolog.errors import MissingExtraError, RecordingError, TopologError

#: ``scheme://`` at the start of a location: a URL, not a local path
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*://")
#: bytes of one cached block: small, so that a footer or a message index costs one small request
BLOCK_SIZE = 1 << 15
#: blocks kept (a summary of up to 2 MiB is read from the cache once fetched)
CACHED_BLOCKS = 64
#: a read of this many bytes or more (a chunk) is one range request of exactly its bytes
DIRECT_BYTES = 2 * BLOCK_SIZE
#: the extra that installs fsspec and s3fs
EXTRA = "remote"


def is_url(location: object) -> bool:
    """Return whether ``location`` is a URL (``s3://bucket/key``) rather than a local path.

    Parameters
    ----------
    location : object
        A command-line argument, a str or a Path (a Path is never a URL: ``Path`` folds ``//``).
    """
    return isinstance(location, str) and bool(_URL.match(location))


def url_name(url: str) -> str:
    """Return the last part of a URL's path (``s3://b/fleet/run.mcap`` -> ``run.mcap``)."""
    return posixpath.basename(url.rstrip("/"))


def url_join(folder: str, name: str) -> str:
    """Return ``name`` inside the URL ``folder`` (one ``/`` between them)."""
    return folder.rstrip("/") + "/" + name


def url_parent(url: str) -> str:
    """Return the URL of the folder (prefix) holding ``url``."""
    return url.rstrip("/").rsplit("/", 1)[0]


#: storage libraries whose INFO records (botocore: "Found endpoint for s3 via ...") are not
#: topolog's to show: they log at WARNING and above unless configured otherwise
_QUIET = ("botocore", "aiobotocore", "s3fs", "fsspec", "gcsfs", "urllib3")


def _fsspec() -> Any:
    try:
        import fsspec
    except ImportError:
        raise MissingExtraError("fsspec", EXTRA) from None
    for name in _QUIET:
        logger = logging.getLogger(name)
        if logger.level == logging.NOTSET:
            logger.setLevel(logging.WARNING)
    return fsspec


def explain(error: BaseException) -> str:
    """Say in a phrase why a storage call failed (fsspec and its backends raise many kinds).

    Parameters
    ----------
    error : BaseException
        What fsspec, s3fs or botocore raised.

    Returns
    -------
    str
    """
    name = type(error).__name__
    text = " ".join(str(error).split())[:200]
    cause = error.__cause__
    if isinstance(error, FileNotFoundError) and (
        isinstance(cause, ConnectionError) or "Connect" in type(cause).__name__
    ):
        # (fsspec's HTTP filesystem says "not found" for a server that does not answer)
        reason = " ".join(str(cause).split())[:200]
        return f"cannot reach the server ({type(cause).__name__}: {reason})"
    if isinstance(error, FileNotFoundError):
        # (s3fs: "The specified bucket does not exist"; a missing key's message is its path)
        bucket = "specified bucket" in text.lower() or "nosuchbucket" in text.lower()
        return "no such bucket" if bucket else "no such object"
    if "Credentials" in name:
        return (f"no credentials for the object store ({text}): set AWS_ACCESS_KEY_ID and "
                "AWS_SECRET_ACCESS_KEY, or AWS_PROFILE")
    if isinstance(error, PermissionError):
        return f"access denied ({text})"
    if "EndpointConnection" in name or "ConnectTimeout" in name or isinstance(error,
                                                                           ConnectionError):
        return f"cannot reach the object store ({text})"
    return f"{name}: {text}" if text else name


def filesystem(url: str, error: type[TopologError] = RecordingError) -> tuple[Any, str]:
    """Return ``(fsspec filesystem, path inside it)`` for a URL.

    Parameters
    ----------
    url : str
    error : type of TopologError
        What to raise (:class:`RecordingError` for inputs, ``OutputError`` for outputs).

    Raises
    ------
    MissingExtraError
        fsspec is not installed.
    TopologError
        An unknown scheme, or a scheme whose storage package is missing (``s3fs``, ``gcsfs``).
    """
    fsspec = _fsspec()
    scheme = url.split("://", 1)[0]
    try:
        return fsspec.core.url_to_fs(url)  # type: ignore[no-any-return]
    except ImportError as missing:
        hint = f"pip install 'topolog[{EXTRA}]'" if scheme in ("s3", "s3a") else str(missing)
        raise error(f"{scheme}:// URLs need a storage package that is not installed ({hint})",
                    url) from None
    except ValueError as unknown:
        raise error(f"unknown URL scheme {scheme!r} ({unknown})", url) from None
    except Exception as other:  # noqa: BLE001 - a backend's constructor can raise anything
        raise error(f"cannot open the object store ({explain(other)})", url) from None


class _KeepFailed(Exception):
    """The local disk refused the fetched bytes (full, or no temporary folder)."""


class _Fetched:
    """The byte ranges of a remote file fetched so far, kept in a sparse temporary file.

    Raises
    ------
    _KeepFailed
        The temporary file cannot be made, written or read (never a failed transfer: the
        caller tells the two apart).
    """

    def __init__(self) -> None:
        try:
            self.file = tempfile.TemporaryFile(prefix="topolog-fetched-")  # noqa: SIM115 - close()
        except OSError as error:
            raise _KeepFailed from error
        # the fetched ranges [starts[i], ends[i]): sorted, disjoint, touching ones merged (one
        # per chunk read: bisected, a log of 10^5 chunks costs no quadratic walk)
        self.starts: list[int] = []
        self.ends: list[int] = []

    @property
    def ranges(self) -> list[tuple[int, int]]:
        """Return the fetched ranges, in order."""
        return list(zip(self.starts, self.ends, strict=True))

    def missing(self, start: int, end: int) -> list[tuple[int, int]]:
        """Return the parts of ``[start, end)`` not fetched yet."""
        out, pos = [], start
        i = max(bisect.bisect_right(self.starts, start) - 1, 0)
        while i < len(self.starts) and self.starts[i] < end:
            if self.ends[i] > pos:
                if self.starts[i] > pos:
                    out.append((pos, self.starts[i]))
                pos = self.ends[i]
            i += 1
        if pos < end:
            out.append((pos, end))
        return out

    def put(self, start: int, data: bytes) -> None:
        """Keep ``data``, fetched at ``start``."""
        try:
            self.file.seek(start)
            if self.file.write(data) != len(data):
                raise OSError("short write")
        except OSError as error:
            raise _KeepFailed from error
        end = start + len(data)
        first = bisect.bisect_left(self.ends, start)  # the first range that ends at or after it
        last = first
        while last < len(self.starts) and self.starts[last] <= end:
            last += 1
        if last > first:  # overlapping or touching ranges merge into one
            start, end = min(start, self.starts[first]), max(end, self.ends[last - 1])
        self.starts[first:last] = [start]
        self.ends[first:last] = [end]

    def get(self, start: int, end: int) -> bytes:
        """Return ``[start, end)`` (fetched already)."""
        try:
            self.file.seek(start)
            return self.file.read(end - start)
        except OSError as error:
            raise _KeepFailed from error

    def close(self) -> None:
        """Delete the file."""
        self.file.close()


class RemoteFile:
    """A read-only, seekable file over a URL that counts the bytes it fetched.

    Parameters
    ----------
    url : str
    block_size : int
        fsspec's cache block (:data:`BLOCK_SIZE`).

    Raises
    ------
    RecordingError
        The object cannot be opened (see :func:`explain`); a read that fails later raises it too.
    """

    def __init__(self, url: str, block_size: int = BLOCK_SIZE) -> None:
        self.url = url
        self.name = url
        self.fetched = 0
        self.requests = 0
        fs, path = filesystem(url)
        try:
            self._handle = fs.open(path, "rb", block_size=block_size, cache_type="blockcache",
                                   cache_options={"maxblocks": CACHED_BLOCKS})
        except Exception as error:  # noqa: BLE001 - see explain()
            raise RecordingError(f"cannot open ({explain(error)})", url) from None
        try:
            self.size = int(self._handle.size)
        except Exception as error:  # noqa: BLE001 - see explain()
            self._handle.close()  # (the handle would outlive the error otherwise)
            raise RecordingError(f"cannot open ({explain(error)})", url) from None
        cache: Any = getattr(self._handle, "cache", None)
        self._fetch: Any = None
        if cache is not None and hasattr(cache, "fetcher"):
            fetch = cache.fetcher

            def counted(start: int, end: int) -> bytes:
                data = fetch(start, end)
                self.fetched += len(data)
                self.requests += 1
                return data  # type: ignore[no-any-return]

            cache.fetcher = self._fetch = counted
        self._kept: _Fetched | None = None

    def _large(self, start: int, end: int) -> bytes:
        """Return ``[start, end)``, fetching only what no earlier large read fetched."""
        try:
            if self._kept is None:
                self._kept = _Fetched()
            for lo, hi in self._kept.missing(start, end):
                data = self._fetch(lo, hi)
                self._kept.put(lo, data)
                if len(data) < hi - lo:
                    break  # the object ended early
            return self._kept.get(start, end)
        except _KeepFailed:  # no room on the local disk: fetch without keeping it (a failed
            # transfer is not caught here: read() reports it, and it is not tried twice)
            if self._kept is not None:
                self._kept.close()
            self._kept = None
            return self._fetch(start, end)  # type: ignore[no-any-return]

    def read(self, n: int = -1) -> bytes:
        """Read up to ``n`` bytes (all to the end when negative)."""
        try:
            if self._fetch is None:  # a backend without a cache (local files): count the reads
                data = self._handle.read(n)
                self.fetched += len(data)
                self.requests += 1
                return data  # type: ignore[no-any-return]
            start = self._handle.tell()
            end = self.size if n < 0 else min(self.size, start + n)
            if end - start < DIRECT_BYTES:
                return self._handle.read(end - start)  # type: ignore[no-any-return]
            data = self._large(start, end) if end > start else b""
            self._handle.seek(start + len(data))
            return data  # type: ignore[no-any-return]
        except Exception as error:  # noqa: BLE001 - a transfer can fail in many ways
            raise RecordingError(f"cannot read ({explain(error)})", self.url) from None

    def readinto(self, buffer: bytearray | memoryview) -> int:
        """Read into ``buffer``; return the bytes read."""
        data = self.read(len(buffer))
        memoryview(buffer)[: len(data)] = data
        return len(data)

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        """Move to ``offset`` (from the start, the current position or the end)."""
        return int(self._handle.seek(offset, whence))

    def tell(self) -> int:
        """Return the current position."""
        return int(self._handle.tell())

    def seekable(self) -> bool:
        """Return True: range requests make every position reachable."""
        return True

    def close(self) -> None:
        """Close the handle and delete what was kept (the counters stay readable)."""
        self._handle.close()
        if self._kept is not None:
            self._kept.close()
            self._kept = None

    def transfer(self) -> dict[str, Any]:
        """Return what was fetched so far: ``{url, size, bytes_fetched, requests, fraction}``."""
        return {
            "url": self.url,
            "size": self.size,
            "bytes_fetched": self.fetched,
            "requests": self.requests,
            "fraction": round(self.fetched / self.size, 4) if self.size else 0.0,
        }

    def __enter__(self) -> RemoteFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def describe_transfer(transfer: dict[str, Any]) -> str:
    """Return one line saying how much of a remote log was fetched."""
    return (f"fetched {transfer['bytes_fetched']:,} of {transfer['size']:,} bytes "
            f"({100 * transfer['fraction']:.1f} %) in {transfer['requests']} range requests from "
            f"{transfer['url']}")


def open_remote_recording(url: str, **options: Any) -> Any:
    """Open an MCAP log in object storage for reading, as :func:`topolog.recording.open_recording`.

    Parameters
    ----------
    url : str
    **options
        ``verify_crc`` (bool).

    Returns
    -------
    Recording
        Its ``remote`` attribute is the :class:`RemoteFile` it reads through.

    Raises
    ------
    RecordingError
        The object cannot be opened, is empty, or is not an MCAP file (ROS bags are read from
        local files only).
    """
    from topolog.recording.mcap import MAGIC, McapFileSource
    from topolog.recording.recording import Recording
    from topolog.recording.stats import ReadStats

    unknown = set(options) - {"verify_crc"}
    if unknown:
        raise RecordingError(f"unknown open_recording options {sorted(unknown)}", url)
    handle = RemoteFile(url)
    try:
        if handle.size == 0:
            raise RecordingError("the file is empty (0 bytes)", url)
        if handle.read(len(MAGIC)) != MAGIC:
            raise RecordingError("is not an MCAP file: only MCAP logs are read from object "
                                 "storage (copy a ROS bag to a local disk first)", url)
        handle.seek(0)
        stats = ReadStats()
        source: Any = McapFileSource(url, stats, verify_crc=bool(options.get("verify_crc", True)),
                                file=handle)
    except BaseException:
        handle.close()
        raise
    recording = Recording(url, source, stats)
    recording.remote = handle
    return recording


def local_or_url(location: str | Path) -> str | Path:
    """Return a URL as it is and anything else as a :class:`Path`."""
    return location if is_url(location) else Path(location)
