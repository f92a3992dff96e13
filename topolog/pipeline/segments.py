"""Feed a method's segments to the place graph without holding a long segment in memory.

The graph keeps, per segment, the per-dimension median of its normalised rows and the row closest
to it (:class:`~topolog.places.graph.SegmentSummary`). A short segment's rows are read at once and
summarised as before; a long one of rows on disk (:class:`~topolog.pipeline.spilled.SpilledRows`)
would need ``8 * D`` bytes a frame (bubble space: 5.6 KB, and the median's copies twice more), and
a place can last the whole log. Its summary is computed here instead, to the same values:

* finite rows: a pass over the segment a block at a time (one byte a row);
* the median: from a column-major copy of the rows (:class:`~topolog.pipeline.spilled.ColumnCopy`,
  made once per stream, the first time a long segment comes), :data:`COLUMN_BYTES` of columns at
  a time. ``np.median`` over axis 0 takes each column on its own, so a column's median is the
  same float whatever other columns are beside it;
* the keyframe: a second pass a block at a time; each row's squared distance is summed along the
  row as the whole-array form sums it, and the first smallest wins, as ``np.argmin``'s does.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator
from typing import TYPE_CHECKING

import numpy as np

from topolog.pipeline import spilled
from topolog.pipeline.spilled import ColumnCopy, Rows, SpilledRows
from topolog.places.graph import PlaceGraphBuilder, Segment, SegmentSummary

if TYPE_CHECKING:
    from topolog.places.keyframes import KeyframeGraphBuilder

#: a segment's rows up to this many bytes are read at once; beyond, it is summarised on disk
SEGMENT_BYTES = 8 << 20


def add_segments(
    builder: PlaceGraphBuilder, segments: Iterable[Segment], normalized: Rows, *, first: int = 0
) -> None:
    """``builder.add_segment(s, normalized[s.start : s.end + 1])`` for each segment, bounded.

    Parameters
    ----------
    builder : PlaceGraphBuilder
    segments : iterable of Segment
        In order.
    normalized : (N, D) float64 array or SpilledRows
        Normalised descriptor of every frame (:func:`~topolog.pipeline.detection.graph_vectors`).
        A segment of SpilledRows larger than :data:`SEGMENT_BYTES` is summarised from disk
        (:func:`spilled_summary`); the graph is the same.
    first : int
        Frame of ``normalized[0]`` (a causal run holds only the frames not yet in the graph).
    """
    for segment, (start, stop), columns in _with_columns(segments, normalized, first):
        if columns is None:
            builder.add_segment(segment, normalized[start:stop])
        elif segment.n_frames >= builder.min_frames:  # (add_segment leaves it out too)
            assert isinstance(normalized, SpilledRows)  # (only spilled rows get a column copy)
            summary = spilled_summary(normalized, columns, start, stop)
            builder.add_summary(segment, _shifted(summary, first))


def _shifted(summary: SegmentSummary | None, first: int) -> SegmentSummary | None:
    """Return the summary with its keyframe as a frame of the stream (rows from frame ``first``)."""
    if summary is None or first == 0:
        return summary
    return dataclasses.replace(summary, keyframe=summary.keyframe + first)


def _with_columns(
    segments: Iterable[Segment], rows: Rows, first: int = 0
) -> Iterator[tuple[Segment, tuple[int, int], ColumnCopy | None]]:
    """Yield ``(segment, (start, stop), columns)``: ``columns`` is None for a segment to read whole.

    ``rows[start:stop]`` are the segment's rows that ``rows`` holds (``rows[0]`` is frame
    ``first``). A segment of SpilledRows larger than :data:`SEGMENT_BYTES` comes with the
    column-major copy of ``rows`` (made once, at the first such segment, and closed at the end).
    """
    columns: ColumnCopy | None = None
    try:
        for segment in segments:
            start = segment.start - first
            stop = min(segment.end + 1 - first, len(rows))
            size = max(stop - start, 0) * rows.shape[1] * rows.dtype.itemsize
            if not isinstance(rows, SpilledRows) or size <= SEGMENT_BYTES:
                yield segment, (start, stop), None
                continue
            if columns is None:
                columns = ColumnCopy(rows)
            yield segment, (start, stop), columns
    finally:
        if columns is not None:
            columns.close()


def spilled_summary(
    rows: SpilledRows, columns: ColumnCopy, start: int, stop: int
) -> SegmentSummary | None:
    """Summary of rows ``start .. stop - 1``, as :func:`~topolog.places.graph.summarize_segment`.

    Parameters
    ----------
    rows : SpilledRows
        ``(N, D)`` float64 normalised descriptors.
    columns : ColumnCopy
        The column-major copy of ``rows``.
    start, stop : int
        The segment's rows, indices into ``rows`` (frame indices less the first row's frame,
        when ``rows`` starts after frame 0); the summary's keyframe is such an index too.

    Returns
    -------
    SegmentSummary or None
        None when no row is finite. Holds ``stop - start`` bytes (the finite mask) plus
        :data:`~topolog.pipeline.spilled.COLUMN_BYTES` and a block of rows at a time.
    """
    n, dim = stop - start, rows.shape[1]
    finite = np.zeros(max(n, 0), dtype=bool)
    for first, block in rows.blocks(start=start, stop=stop):
        finite[first - start : first - start + len(block)] = np.all(np.isfinite(block), axis=1)
    count = int(np.count_nonzero(finite))
    if count == 0:
        return None
    signature = np.empty(dim, dtype=np.float64)
    width = max(1, min(dim, spilled.COLUMN_BYTES // (8 * n)))
    for j in range(0, dim, width):
        k = min(width, dim - j)
        signature[j : j + k] = np.median(columns.read(j, k, start, stop)[finite], axis=0)
    best, key = np.inf, -1
    for first, block in rows.blocks(start=start, stop=stop):
        keep = finite[first - start : first - start + len(block)]
        if not np.any(keep):
            continue
        distances = np.sum((block[keep] - signature) ** 2, axis=1)
        at = int(np.argmin(distances))
        if key < 0 or distances[at] < best:
            best, key = float(distances[at]), int((first + np.flatnonzero(keep))[at])
    return SegmentSummary(signature, count, key)


def add_keyframe_segments(
    builder: KeyframeGraphBuilder,
    segments: Iterable[Segment],
    z: Rows,
    log_times: np.ndarray,
    *,
    first: int = 0,
) -> None:
    """``builder.add_segment(s, z[rows], log_times[rows])`` for each segment, bounded.

    The ``place`` method's graph (:class:`~topolog.places.keyframes.KeyframeGraphBuilder`) keeps
    a segment's summary and its keyframes. A long segment of rows on disk gets its summary from
    :func:`spilled_summary` and its keyframes from a
    :class:`~topolog.places.keyframes.KeyframeSelector` fed a block at a time (the rule is
    sequential, so blocks change nothing): the same graph.

    Parameters
    ----------
    builder : KeyframeGraphBuilder
    segments : iterable of Segment
        In order.
    z : (N, D) float64 array or SpilledRows
        Every frame's GIST in reference units
        (:func:`~topolog.detectors.meanshift.reference_units`).
    log_times : (N,) int64
        Log time of each frame of ``z``, ns.
    first : int
        Frame of ``z[0]`` and ``log_times[0]`` (a causal run holds only the frames not yet in
        the graph).
    """
    for segment, (start, stop), columns in _with_columns(segments, z, first):
        if columns is None:
            builder.add_segment(segment, z[start:stop], log_times[start:stop])
            continue
        assert isinstance(z, SpilledRows)  # (only spilled rows get a column copy)
        summary = _shifted(spilled_summary(z, columns, start, stop), first)
        if summary is None:
            continue  # (add_segment leaves a segment without a finite row out too)
        selector = builder.keyframe_selector()
        for row, block in z.blocks(start=start, stop=stop):
            keep = np.all(np.isfinite(block), axis=1)
            selector.feed(block[keep], log_times[row : row + len(block)][keep])
        builder.add_place(segment, summary, selector.keyframes())
