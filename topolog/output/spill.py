"""Messages kept on disk, not in memory, until they are written out in log-time order.

An annotation run produces messages channel by channel, in frame order, for hours of log; the file
that receives them wants them sorted by ``(log_time, channel)`` in chunks. :class:`MessageSpill`
appends each channel's messages to its own run file as they come (a few bytes of bookkeeping per
channel, none per message), and :meth:`MessageSpill.merged` yields them back in exactly the order
``sorted()`` would give the ``(log_time, channel_id, insertion order)`` tuples: a k-way merge of
the runs. A run whose messages did not arrive in time order (detector events are emitted when they
are declared, not at the frame they name) is sorted on its own first, by an external merge sort of
its index (log time, arrival number, file offset: 24 bytes a message): blocks of ``sort_block``
entries are sorted in memory and written to an unlinked file, then merged, so memory stays bounded
however many messages a day-long run leaves out of order.

The run files are unlinked as soon as they are created (``tempfile.TemporaryFile``) and read back
through their one handle with ``os.pread``: a run killed at any moment leaves nothing behind, and
the log being annotated is never touched by a spill.
"""

from __future__ import annotations

import heapq
import os
import struct
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

import numpy as np

from topolog.output.faults import checkpoint

#: log_time (u64), publish_time (u64), data length (u32)
_HEAD = struct.Struct("<QQI")
#: bytes buffered per run before they go to its file
_BUFFER = 1 << 16
#: one entry of an out-of-order run's index: log time, arrival number, file offset
_INDEX = np.dtype([("t", "<u8"), ("seq", "<u8"), ("off", "<u8")])
_ENTRY = struct.Struct("<QQQ")
#: index entries read at a time from each sorted block during the merge (24 KiB)
_INDEX_READ = 1024


@dataclass
class _Run:
    """One channel's messages on disk, in arrival order (an unlinked file)."""

    handle: BinaryIO
    count: int = 0
    last_time: int = -1
    in_order: bool = True
    first_time: int = -1
    bytes_written: int = 0
    pending: list[bytes] = field(default_factory=list)
    pending_bytes: int = 0

    def flush(self) -> None:
        if self.pending:
            self.handle.write(b"".join(self.pending))
            self.pending.clear()
            self.pending_bytes = 0
            checkpoint("spill_flushed")


class MessageSpill:
    """Per-channel message runs in unlinked temporary files.

    Parameters
    ----------
    directory : str or Path, optional
        Where the temporary files go (default: the system's); put them on the file system of the
        output, so a full disk shows up where the data goes.
    sort_block : int, default 131072
        Index entries of an out-of-order run sorted in memory at a time (24 bytes each: 3 MiB);
        a longer run is sorted in blocks on disk and merged.

    Notes
    -----
    Use it as a context manager, or call :meth:`close`: the files are closed (and so freed).
    Memory: a write buffer of up to 64 KiB and a few counters per channel, nothing per message;
    reading an out-of-order run adds one block of its index, then 24 KiB per block while merging.
    """

    def __init__(self, directory: str | Path | None = None, *, sort_block: int = 1 << 17) -> None:
        if sort_block < 1:
            raise ValueError(f"sort_block must be at least 1, not {sort_block}")
        self._dir = None if directory is None else str(directory)
        self._sort_block = sort_block
        self._runs: dict[int, _Run] = {}

    # ------------------------------------------------------------------------------------ writing
    def add(self, channel_id: int, log_time: int, publish_time: int, data: bytes) -> None:
        """Append one message to its channel's run.

        Parameters
        ----------
        channel_id : int
        log_time, publish_time : int
            Nanoseconds (unsigned 64-bit).
        data : bytes
            The serialized message.
        """
        run = self._runs.get(channel_id)
        if run is None:
            handle = tempfile.TemporaryFile(prefix=".topolog-spill-", dir=self._dir)  # noqa: SIM115
            run = self._runs[channel_id] = _Run(handle)
        if log_time < run.last_time:
            run.in_order = False
        if run.count == 0 or log_time < run.first_time:
            run.first_time = log_time
        run.last_time = max(run.last_time, log_time)
        record = _HEAD.pack(log_time, publish_time, len(data)) + bytes(data)
        run.pending.append(record)
        run.pending_bytes += len(record)
        run.bytes_written += len(record)
        run.count += 1
        if run.pending_bytes >= _BUFFER:
            run.flush()

    # ------------------------------------------------------------------------------------ counts
    @property
    def count(self) -> int:
        """Messages added so far."""
        return sum(r.count for r in self._runs.values())

    def channel_counts(self) -> dict[int, int]:
        """Messages per channel id."""
        return {cid: r.count for cid, r in self._runs.items() if r.count}

    def time_range(self) -> tuple[int, int] | None:
        """``(first, last)`` log time over every message, None when there is none."""
        runs = [r for r in self._runs.values() if r.count]
        if not runs:
            return None
        return min(r.first_time for r in runs), max(r.last_time for r in runs)

    # ------------------------------------------------------------------------------------ reading
    def merged(self) -> Iterator[tuple[int, int, int, bytes]]:
        """Yield every message as ``(log_time, channel_id, publish_time, data)``, sorted.

        The order is that of ``sorted()`` over ``(log_time, channel_id, insertion order)``.
        """
        streams = []
        for cid in sorted(self._runs):
            run = self._runs[cid]
            run.flush()
            run.handle.flush()
            streams.append(self._read_run(cid, run))
        for log_time, cid, _seq, publish, data in heapq.merge(*streams):
            yield log_time, cid, publish, data

    def _read_run(self, cid: int, run: _Run) -> Iterator[tuple[int, int, int, int, bytes]]:
        fd = run.handle.fileno()
        if run.in_order:
            reader = _Reader(fd)
            for seq in range(run.count):
                log_time, publish, length = _HEAD.unpack(reader.take(_HEAD.size))
                yield log_time, cid, seq, publish, reader.take(length)
            return
        # Out of order: read the messages by offset in the order of their sorted index
        for log_time, seq, offset in self._sorted_index(fd, run.count):
            _t, publish, length = _HEAD.unpack(os.pread(fd, _HEAD.size, offset))
            yield log_time, cid, seq, publish, os.pread(fd, length, offset + _HEAD.size)

    def _sorted_index(self, fd: int, count: int) -> Iterator[tuple[int, int, int]]:
        """Yield ``(log_time, seq, offset)`` of a run's ``count`` messages, sorted.

        Each block of ``sort_block`` entries is sorted by a stable sort on the time (so equal
        times keep their arrival order); several blocks go to an unlinked file and are merged on
        ``(log_time, seq)``, which is the same order.
        """
        reader = _Reader(fd)
        blocks: list[tuple[int, int]] = []  # (byte offset in the index file, entries)
        index_file: BinaryIO | None = None
        try:
            for start in range(0, count, self._sort_block):
                block = np.empty(min(self._sort_block, count - start), dtype=_INDEX)
                for k in range(block.size):
                    offset = reader.offset
                    log_time, _publish, length = _HEAD.unpack(reader.take(_HEAD.size))
                    block[k] = (log_time, start + k, offset)
                    reader.skip(length)
                block = block[np.argsort(block["t"], kind="stable")]
                if block.size == count:  # one block: no file
                    yield from _entries(block.data)
                    return
                if index_file is None:
                    index_file = tempfile.TemporaryFile(  # noqa: SIM115
                        prefix=".topolog-index-", dir=self._dir)
                blocks.append((index_file.tell(), block.size))
                index_file.write(block.tobytes())
            assert index_file is not None
            index_file.flush()
            yield from heapq.merge(*(_index_block(index_file.fileno(), at, n) for at, n in blocks))
        finally:
            if index_file is not None:
                index_file.close()

    # ------------------------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Close (and so free) the runs."""
        for run in self._runs.values():
            run.handle.close()
        self._runs.clear()

    def __enter__(self) -> MessageSpill:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _entries(index: bytes | memoryview) -> Iterator[tuple[int, int, int]]:
    """``(log_time, seq, offset)`` of each entry of an index (an array or its bytes), lazily.

    Unpacked one entry at a time: a list of Python ints would take six times the bytes.
    """
    return _ENTRY.iter_unpack(index)


def _index_block(fd: int, at: int, entries: int) -> Iterator[tuple[int, int, int]]:
    """Yield the ``(log_time, seq, offset)`` entries of one sorted index block on disk."""
    for first in range(0, entries, _INDEX_READ):
        n = min(_INDEX_READ, entries - first)
        raw = os.pread(fd, n * _INDEX.itemsize, at + first * _INDEX.itemsize)
        yield from _entries(raw)


class _Reader:
    """Sequential reads of an open file by ``os.pread``, through a 64 KiB buffer.

    Each run has one handle; several runs are read at once by the merge, so reads never move a
    shared file position.
    """

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._buffer = b""
        self._at = 0  # position of the buffer's first byte in the file
        self._used = 0  # bytes of the buffer already taken

    @property
    def offset(self) -> int:
        """File position of the next byte :meth:`take` returns."""
        return self._at + self._used

    def take(self, n: int) -> bytes:
        """Return the next ``n`` bytes (fewer only at the end of the file)."""
        if self._used + n > len(self._buffer):
            start = self.offset
            self._buffer = os.pread(self._fd, max(n, _BUFFER), start)
            self._at, self._used = start, 0
        out = self._buffer[self._used : self._used + n]
        self._used += len(out)
        return out

    def skip(self, n: int) -> None:
        """Move past ``n`` bytes without reading them."""
        start = self.offset + n
        self._buffer, self._at, self._used = b"", start, 0
