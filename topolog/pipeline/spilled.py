"""Per-frame values kept on disk once they outgrow a small memory budget.

A run keeps, per frame, each method's descriptor (GIST: 18 floats, bubble space: 700), the bubble
extras (2 x 8), their normalised copies for the place graph, and the detectors' traces (a dict per
frame). Held in memory that is 10-30 KB a frame, gigabytes for an hour of log. These containers
hold the first :data:`SPILL_BYTES` in memory, as before, and move everything to an unlinked
temporary file beyond that, keeping only a fixed-size write buffer (and, for :class:`TraceList`,
an 8-byte offset per item). Reading back gives the same values, bit for bit.

* :class:`RowWriter` -> ``np.ndarray`` (small) or :class:`SpilledRows` (large): ``(N, D)`` rows.
* :class:`TraceList`: a sequence of dicts (pickled in memory, on disk once large).

The files are unlinked as soon as they are made (``tempfile.TemporaryFile`` in the system's
temporary folder, ``TMPDIR``): nothing is left behind, even by a killed run.
"""

from __future__ import annotations

import os
import pickle
import tempfile
from array import array
from collections.abc import Callable, Iterator, Sequence
from typing import IO, TYPE_CHECKING, Any, overload

import numpy as np

from topolog.fileio import pwrite_all

if TYPE_CHECKING:
    from topolog.detectors.normalize import OfflineNormalizer

#: bytes a container keeps in memory before it moves to disk (tests lower it). A run has up to
#: eight of them (rows and traces of each method), all full on a long log: 1 MiB each keeps that
#: plateau within ~10 MB of a short log's memory (4 MiB made it ~30 MB: ``bench/speed/annotate.py
#: --long`` measured ``--method all`` at 1.32x its 3k-frame peak at 100k frames).
SPILL_BYTES = 1 << 20
#: bytes of rows read at once by :meth:`SpilledRows.blocks` and written at once by RowWriter
BLOCK_BYTES = 1 << 20


#: what a small in-memory row costs besides its values (the ndarray object)
_ARRAY_OVERHEAD = 112
#: what a ``bytes`` object costs besides its contents
_BYTES_OVERHEAD = 33
#: bytes of columns :func:`normalized_rows` holds at once to fit its medians (at least one
#: column: 8 bytes a frame, and the median's copies a few times that, at the end of a run; 4 MiB
#: made the end of a 100k-frame run's peak ~15 MB higher than its reading phase)
COLUMN_BYTES = 1 << 20


def _temporary() -> IO[bytes]:
    return tempfile.TemporaryFile(prefix="topolog-frames-")  # noqa: SIM115 (kept open)


class SpilledRows:
    """``(N, D)`` rows of one dtype in a temporary file; reading returns fresh arrays.

    It offers what the pipeline and the writers use of an array (``shape``, ``ndim``, ``dtype``,
    ``len``, an int or a slice of rows, :meth:`blocks`); ``np.asarray`` reads it all (for the
    report and other whole-array consumers, not used on the annotate path).
    """

    def __init__(self, handle: IO[bytes], n: int, dim: int, dtype: np.dtype[Any]) -> None:
        self._handle = handle
        self.shape = (n, dim)
        self.dtype = dtype
        self._row = dim * dtype.itemsize

    ndim = 2

    def __len__(self) -> int:
        return self.shape[0]

    def _read(self, start: int, stop: int) -> np.ndarray:
        count = max(stop - start, 0)
        raw = os.pread(self._handle.fileno(), count * self._row, start * self._row)
        return np.frombuffer(raw, dtype=self.dtype).reshape(count, self.shape[1]).copy()

    @overload
    def __getitem__(self, key: int) -> np.ndarray: ...
    @overload
    def __getitem__(self, key: slice) -> np.ndarray: ...
    def __getitem__(self, key: int | slice) -> np.ndarray:
        """Row ``key`` as ``(D,)``, or rows of a step-1 slice as ``(n, D)``."""
        n = self.shape[0]
        if isinstance(key, slice):
            start, stop, step = key.indices(n)
            if step != 1:
                raise IndexError("SpilledRows takes slices of step 1 only")
            return self._read(start, stop)
        index = int(key) + n if int(key) < 0 else int(key)
        if not 0 <= index < n:
            raise IndexError(f"row {key} out of range for {n} rows")
        return self._read(index, index + 1)[0]

    def blocks(self, start: int = 0, stop: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(first row, rows)`` over rows ``start .. stop - 1`` in order, ~1 MiB at a time.

        Parameters
        ----------
        start, stop : int, optional
            The rows to cover (default: all of them).
        """
        end = self.shape[0] if stop is None else min(stop, self.shape[0])
        step = max(1, BLOCK_BYTES // max(self._row, 1))
        for first in range(max(start, 0), end, step):
            block = self._read(first, min(first + step, end))
            yield first, block

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        whole = self._read(0, self.shape[0])
        return whole if dtype is None else whole.astype(dtype)


#: what a per-frame ``(N, D)`` result is: in memory when small, else on disk
Rows = np.ndarray | SpilledRows


def row_blocks(rows: Rows) -> Iterator[tuple[int, np.ndarray]]:
    """``(first row, rows)`` blocks of an array or a :class:`SpilledRows`, in order."""
    if isinstance(rows, SpilledRows):
        yield from rows.blocks()
    elif rows.shape[0]:
        yield 0, rows


def iter_rows(rows: Rows) -> Iterator[np.ndarray]:
    """Every row of an array or a :class:`SpilledRows`, in order (a block in memory at a time)."""
    for _, block in row_blocks(rows):
        yield from block


class RowWriter:
    """Collect ``(D,)`` rows one at a time; :meth:`finish` gives ``(N, D)`` of ``dtype``.

    Rows are cast to ``dtype`` as they come (as ``np.vstack(rows).astype(dtype)`` would at the
    end). Up to :data:`SPILL_BYTES` they stay in memory and :meth:`finish` returns an array;
    beyond, they go to a temporary file and it returns :class:`SpilledRows`.
    """

    def __init__(self, dim: int, dtype: Any = np.float32) -> None:
        self.dim = dim
        self.dtype = np.dtype(dtype)
        self._rows: list[np.ndarray] = []
        self._n = 0
        self._file: IO[bytes] | None = None
        self._limit = SPILL_BYTES

    def __len__(self) -> int:
        return self._n

    def append(self, row: np.ndarray) -> None:
        """Add one row (anything ``np.asarray`` makes a ``(D,)`` array of)."""
        self._rows.append(np.asarray(row).reshape(self.dim).astype(self.dtype, copy=True))
        self._n += 1
        held = len(self._rows) * (self.dim * self.dtype.itemsize + _ARRAY_OVERHEAD)
        if self._file is None and held > self._limit:
            self._file = _temporary()
        if self._file is not None and held >= BLOCK_BYTES:
            self._flush()

    def _flush(self) -> None:
        if self._file is not None and self._rows:
            self._file.write(np.vstack(self._rows).tobytes())
            self._rows = []

    def spill_now(self) -> None:
        """Go to disk from the first row on (for results known to be large)."""
        if self._file is None:
            self._file = _temporary()

    def add_block(self, block: np.ndarray) -> None:
        """Add ``(n, D)`` rows at once."""
        for row in block:
            self.append(row)

    def finish(self) -> Rows:
        """Return the rows: ``(N, D)`` of ``dtype``, an array when small, else SpilledRows."""
        if self._file is None:
            if not self._rows:
                return np.zeros((0, self.dim), dtype=self.dtype)
            return np.vstack(self._rows).astype(self.dtype, copy=False)
        self._flush()
        self._file.flush()
        out = SpilledRows(self._file, self._n, self.dim, self.dtype)
        self._file = None
        return out


class TraceList(Sequence[dict[str, Any]]):
    """A list of per-frame dicts (detector traces), pickled; on a temporary file once large.

    Items are kept pickled from the start: a bubble trace dict costs ~360 bytes in memory, its
    pickle 124, so a budget counted in pickles but held as dicts came to ~3x :data:`SPILL_BYTES`
    (~11 MiB a method, filling between 3k and 30k frames: part of the growth issue 15 measures).
    Past :data:`SPILL_BYTES` of pickles every item goes to disk and
    only its offset (8 bytes) stays in memory. Items come back equal to what went in (pickle
    keeps floats exactly), a fresh dict at each read.
    """

    def __init__(self) -> None:
        self._limit = SPILL_BYTES
        self._items: list[bytes] = []
        self._held = 0
        self._file: IO[bytes] | None = None
        self._offsets = array("q", [0])
        self._pending: list[bytes] = []

    def append(self, item: dict[str, Any]) -> None:
        """Add one dict."""
        raw = pickle.dumps(item, protocol=5)
        if self._file is None:
            self._items.append(raw)
            self._held += len(raw) + _BYTES_OVERHEAD
            if self._held > self._limit:
                self._file = _temporary()
                for kept in self._items:
                    self._write(kept)
                self._items = []
            return
        self._write(raw)

    def _write(self, raw: bytes) -> None:
        assert self._file is not None
        self._pending.append(raw)
        self._offsets.append(self._offsets[-1] + len(raw))
        if len(self._pending) >= 1024:
            self._flush()

    def _flush(self) -> None:
        if self._file is not None and self._pending:
            self._file.write(b"".join(self._pending))
            self._file.flush()
            self._pending = []

    @property
    def spilled(self) -> bool:
        """Whether the items are on disk."""
        return self._file is not None

    @property
    def held_bytes(self) -> int:
        """Bytes of pickles held in memory (at most about :data:`SPILL_BYTES`)."""
        return self._held if self._file is None else sum(len(r) for r in self._pending)

    def __len__(self) -> int:
        return len(self._items) if self._file is None else len(self._offsets) - 1

    @overload
    def __getitem__(self, index: int) -> dict[str, Any]: ...
    @overload
    def __getitem__(self, index: slice) -> list[dict[str, Any]]: ...
    def __getitem__(self, index: int | slice) -> dict[str, Any] | list[dict[str, Any]]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        item: dict[str, Any]
        if self._file is None:
            item = pickle.loads(self._items[index])
            return item
        n = len(self)
        i = index + n if index < 0 else index
        if not 0 <= i < n:
            raise IndexError(f"trace {index} out of range for {n}")
        self._flush()
        start, stop = self._offsets[i], self._offsets[i + 1]
        item = pickle.loads(os.pread(self._file.fileno(), stop - start, start))
        return item

    def __iter__(self) -> Iterator[dict[str, Any]]:
        for i in range(len(self)):
            yield self[i]


def _write_columns(fd: int, block: np.ndarray, start: int, n: int) -> None:
    """Write ``(b, D)`` rows ``start ..`` of an ``(n, D)`` matrix column-major into file ``fd``.

    Column ``j``'s values are then contiguous at byte ``j * n * itemsize``.
    """
    size = block.dtype.itemsize
    for j in range(block.shape[1]):
        pwrite_all(fd, np.ascontiguousarray(block[:, j]).tobytes(), (j * n + start) * size)


class ColumnCopy:
    """A column-major copy of :class:`SpilledRows` in an unlinked temporary file.

    Any run of rows of a column is then one contiguous read: :meth:`read` gives a few columns of
    a row range without reading the other columns (the place graph's per-dimension medians of a
    long segment, :mod:`topolog.pipeline.segments`). Close it when done (it holds a file).

    Parameters
    ----------
    rows : SpilledRows
        ``(N, D)`` rows; copied here a block at a time.
    """

    def __init__(self, rows: SpilledRows) -> None:
        self.shape = rows.shape
        self.dtype = rows.dtype
        self._file = _temporary()
        fd = self._file.fileno()
        for start, block in rows.blocks():
            _write_columns(fd, block, start, self.shape[0])

    def read(self, first: int, count: int, start: int, stop: int) -> np.ndarray:
        """Columns ``first .. first + count - 1`` of rows ``start .. stop - 1``.

        Returns
        -------
        (stop - start, count) array of the rows' dtype
            A fresh array (a transposed view of what was read: column-wise contiguous).
        """
        n = self.shape[0]
        size = self.dtype.itemsize
        rows = max(stop - start, 0)
        out = np.empty((count, rows), dtype=self.dtype)
        fd = self._file.fileno()
        for k in range(count):
            raw = os.pread(fd, rows * size, ((first + k) * n + start) * size)
            out[k] = np.frombuffer(raw, dtype=self.dtype)
        return out.T

    def close(self) -> None:
        """Delete the copy."""
        self._file.close()


def normalized_rows(rows: SpilledRows, normalizer: OfflineNormalizer) -> SpilledRows:
    """``normalizer.fit_transform(rows)`` without holding ``rows`` in memory; the same values.

    The fit needs each dimension's median over every (finite) frame: the rows are written once
    column by column to a second temporary file, and read back :data:`COLUMN_BYTES` of columns
    at a time. The medians are taken per column as the whole-array fit takes them (the same
    partition of the same values), and the transform is elementwise, so blocks change nothing.

    Parameters
    ----------
    rows : SpilledRows
        ``(N, D)`` raw descriptors.
    normalizer : OfflineNormalizer
        Fitted here (its ``center`` and ``scale`` are set).

    Returns
    -------
    SpilledRows
        ``(N, D)`` float64.
    """
    from topolog.detectors.normalize import robust_center_scale
    from topolog.errors import DetectorError

    n, dim = rows.shape
    finite = np.zeros(n, dtype=bool)
    columns = _temporary()
    try:
        fd = columns.fileno()
        for start, block in rows.blocks():
            prepared = normalizer.prepare(block)
            finite[start : start + len(block)] = np.all(np.isfinite(prepared), axis=1)
            _write_columns(fd, prepared, start, n)
        if not np.any(finite):
            raise DetectorError("no finite descriptor to fit the normaliser on")
        center, scale = np.empty(dim), np.empty(dim)
        width = max(1, min(dim, COLUMN_BYTES // (8 * n)))
        for j in range(0, dim, width):
            k = min(width, dim - j)
            raw = os.pread(fd, k * n * 8, j * n * 8)
            values = np.frombuffer(raw, dtype=np.float64).reshape(k, n).T[finite]
            center[j : j + k], scale[j : j + k] = robust_center_scale(
                values, min_scale=normalizer.min_scale
            )
    finally:
        columns.close()
    normalizer.center, normalizer.scale = center, scale
    result = mapped_rows(rows, normalizer.transform)
    assert isinstance(result, SpilledRows)
    return result


def mapped_rows(rows: Rows, function: Callable[[np.ndarray], np.ndarray]) -> Rows:
    """``function(rows)`` for a row-wise ``function`` that gives float64; on disk, block by block.

    Parameters
    ----------
    rows : (N, D) array or SpilledRows
    function : callable
        ``(n, D)`` rows to ``(n, D)`` float64, each row on its own (a normaliser's transform, the
        reference units): block by block then gives the same values.

    Returns
    -------
    (N, D) float64 array, or SpilledRows when ``rows`` is.
    """
    if not isinstance(rows, SpilledRows):
        return function(rows)
    out = RowWriter(rows.shape[1], np.float64)
    out.spill_now()
    for _, block in rows.blocks():
        out.add_block(function(block))
    return out.finish()
