"""Messages kept on disk, not in memory, until they are written out in log-time order.

An annotation run produces messages channel by channel, in frame order, for hours of log; the file
that receives them wants them sorted by ``(log_time, channel)`` in chunks. :class:`MessageSpill`
appends each channel's messages to its own run file as they come (a few bytes of bookkeeping per
channel, none per message), and :meth:`MessageSpill.merged` yields them back in exactly the order
``sorted()`` would give the ``(log_time, channel_id, insertion order)`` tuples: a k-way merge of
the runs. A run whose messages did not arrive in time order (detector events are emitted when they
are declared, not at the frame they name) is sorted on its own first, through an index of 20 bytes
per message of that channel only.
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

#: log_time (u64), publish_time (u64), data length (u32)
_HEAD = struct.Struct("<QQI")
#: bytes buffered per run before they go to its file
_BUFFER = 1 << 16


@dataclass
class _Run:
    """One channel's messages on disk, in arrival order."""

    path: Path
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


class MessageSpill:
    """Per-channel message runs in a private temporary folder.

    Parameters
    ----------
    directory : str or Path, optional
        Where the temporary folder goes (default: the system's); put it on the file system of the
        output, so a full disk shows up where the data goes.
    prefix : str
        Name prefix of the temporary folder (lets a later run find and remove a killed run's
        leftovers).

    Notes
    -----
    Use it as a context manager, or call :meth:`close`: the folder and its files are removed.
    """

    def __init__(self, directory: str | Path | None = None, *, prefix: str = ".topolog-spill-"):
        self._dir = Path(tempfile.mkdtemp(prefix=prefix, dir=directory))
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
            path = self._dir / f"{channel_id}.run"
            run = self._runs[channel_id] = _Run(path, open(path, "wb"))  # noqa: SIM115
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

    @property
    def disk_bytes(self) -> int:
        """Bytes the runs take on disk (headers included)."""
        return sum(r.bytes_written for r in self._runs.values())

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
        with open(run.path, "rb") as handle:
            if run.in_order:
                for seq in range(run.count):
                    log_time, publish, length = _HEAD.unpack(handle.read(_HEAD.size))
                    yield log_time, cid, seq, publish, handle.read(length)
                return
            # Out of order: index (log_time, offset, length) of this channel only, then read by
            # offset in sorted order (a stable sort keeps insertion order among equal times).
            index = np.zeros(run.count, dtype=[("t", "<u8"), ("off", "<u8"), ("len", "<u4")])
            offset = 0
            for seq in range(run.count):
                log_time, _publish, length = _HEAD.unpack(handle.read(_HEAD.size))
                index[seq] = (log_time, offset, length)
                offset += _HEAD.size + length
                handle.seek(length, os.SEEK_CUR)
            order = np.argsort(index["t"], kind="stable")
            for seq in order.tolist():
                handle.seek(int(index["off"][seq]))
                log_time, publish, length = _HEAD.unpack(handle.read(_HEAD.size))
                yield log_time, cid, seq, publish, handle.read(length)

    # ------------------------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Remove the runs and their folder."""
        for run in self._runs.values():
            run.handle.close()
            run.path.unlink(missing_ok=True)
        self._runs.clear()
        try:
            self._dir.rmdir()
        except OSError:
            pass

    def __enter__(self) -> MessageSpill:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
