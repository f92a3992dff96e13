"""The place graph of a causal run, built while the detector runs.

A segment joins the graph as soon as the detector closes it (a later change point, place start or
transition is declared), compared on the scale of the frames seen *at that moment*: the descriptors
so far are normalised with an :class:`~topolog.detectors.OfflineNormalizer` fitted on them. So a
frame's place (its node, its segment's ordinal, whether it is a revisit) never changes once its
segment has closed, and what a live viewer was shown is exactly what the file of the same run holds.

An offline run fits that normaliser once on the whole stream (``graph_vectors``); this causal graph
converges to it as the run goes on, but its early decisions use early statistics.

Memory and time per frame are bounded, so a live session or a day-long real-time run can go on for
hours: only the frames not yet in a closed segment are held (on disk beyond
:data:`~topolog.pipeline.spilled.SPILL_BYTES`, as the offline rows are), and the scale is fitted on
:class:`ScaleSample`, every frame seen up to a fixed number of rows and an evenly spaced subset of
them beyond.
"""

from __future__ import annotations

from array import array
from collections.abc import Sequence

import numpy as np

from topolog.detectors.events import ChangePoint, Event, PlaceStarted, Transition, event_frame
from topolog.detectors.normalize import OfflineNormalizer
from topolog.errors import DetectorError
from topolog.pipeline.spilled import Rows, RowWriter, mapped_rows
from topolog.places.graph import PlaceGraph, PlaceGraphBuilder, Segment, segments_from_events
from topolog.places.keyframes import KeyframeGraphBuilder

#: bytes of descriptor rows :class:`ScaleSample` holds (at least :data:`MIN_SAMPLE_ROWS` rows):
#: GIST's 18 floats fill it after 14,563 frames (8 min at 30 Hz), bubble space's 700 after 1,024
SAMPLE_BYTES = 1 << 20
#: the fewest rows :class:`ScaleSample` holds before it thins
MIN_SAMPLE_ROWS = 1024
#: the events that cut a stream into segments (an ignored frame cuts nothing)
_CUTS = (ChangePoint, PlaceStarted, Transition)


class ScaleSample:
    """The rows a causal graph fits its scale on: every frame's, then an evenly spaced subset.

    Rows of positions ``0, s, 2s, ...`` are kept, ``s = 1`` at first; when the sample is full,
    every other row is dropped and ``s`` doubles. Up to ``capacity`` frames the sample is every
    frame (the fit is the whole-stream one); beyond, it is half to all of ``capacity`` frames
    evenly spread over the whole run: fixed memory and a fixed time per fit.

    Parameters
    ----------
    capacity : int
        Rows held at most (at least 2).
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 2:
            raise ValueError(f"a scale sample holds at least 2 rows, got {capacity}")
        self.capacity = capacity
        self.stride = 1
        self._rows: np.ndarray | None = None
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def add(self, position: int, row: np.ndarray) -> None:
        """Offer frame ``position``'s row ``(D,)``; kept when ``position`` is on the stride."""
        if position % self.stride:
            return
        if self._rows is None:
            self._rows = np.empty((self.capacity, row.shape[0]), dtype=row.dtype)
        if self._n == self.capacity:
            kept = self._rows[: self._n : 2].copy()
            self._n = len(kept)
            self._rows[: self._n] = kept
            self.stride *= 2
            if position % self.stride:
                return
        self._rows[self._n] = row
        self._n += 1

    def rows(self) -> np.ndarray:
        """``(n, D)`` float64: the rows held, in stream order."""
        if self._rows is None:
            return np.zeros((0, 0))
        return self._rows[: self._n].astype(np.float64)


def sample_capacity(dim: int, itemsize: int) -> int:
    """Rows of ``dim`` values of ``itemsize`` bytes that :class:`ScaleSample` holds."""
    return max(MIN_SAMPLE_ROWS, SAMPLE_BYTES // max(dim * itemsize, 1))


class OnlinePlaces:
    """Feed a detector's frames and events; segments join the graph as they close.

    Parameters
    ----------
    builder : PlaceGraphBuilder
        Holds the graph (``graph`` stage parameters).

    Attributes
    ----------
    final : int
        Frames ``0 .. final - 1`` have their final place
        (:func:`~topolog.places.graph.place_rows` of :attr:`graph`).
    """

    def __init__(self, builder: PlaceGraphBuilder) -> None:
        self.builder = builder
        self._n = 0
        #: the frames not yet in a closed segment: from ``_first`` on (rows, log times, events)
        self._first = 0
        self._rows: RowWriter | None = None
        self._times = array("q")
        self._events: list[Event] = []
        self._sample: ScaleSample | None = None
        self._added_end = -1
        self.final = 0

    @property
    def graph(self) -> PlaceGraph:
        """The graph of the segments closed so far."""
        return self.builder.graph

    @property
    def held_frames(self) -> int:
        """Frames held: those after the last closed segment (all of them before the first)."""
        return self._n - self._first

    def update(self, position: int, log_time: int, row: np.ndarray, events: Sequence[Event]) -> int:
        """Add one frame (its descriptor ``row : (D,)``) and the events the detector gave on it.

        Returns
        -------
        int
            Frames whose place became final with this frame (they follow the previous ``final``).
        """
        if position != self._n:
            raise ValueError(f"frame {position} fed after {self._n} frames")
        row = np.asarray(row)
        if self._rows is None:
            self._rows = RowWriter(row.shape[0], row.dtype)
        self._rows.append(row)
        self._times.append(int(log_time))
        self._n += 1
        self._sampled(position, row)
        # Only change points, place starts and transitions cut the stream; ignored frames are
        # not kept (a long place of blurred frames would otherwise pile them up).
        cuts = [e for e in events if isinstance(e, _CUTS)]
        self._events.extend(cuts)
        return self._close(final=False) if cuts else 0

    def _sampled(self, position: int, row: np.ndarray) -> None:
        """Keep what the scale is fitted on (the causal graph of :class:`OnlinePlaces` only)."""
        if self._sample is None:
            self._sample = ScaleSample(sample_capacity(row.shape[0], row.dtype.itemsize))
        self._sample.add(position, row)

    def finish(self, events: Sequence[Event] = ()) -> int:
        """End the stream (with the detector's last ``events``): every open segment closes.

        Returns
        -------
        int
            Frames whose place became final now (up to every frame fed).
        """
        self._events.extend(e for e in events if isinstance(e, _CUTS))
        return self._close(final=True)

    def _close(self, *, final: bool) -> int:
        n = self._n
        times = np.frombuffer(self._times, dtype=np.int64) if self._times else np.zeros(0, np.int64)
        segments = segments_from_events(self._events, times, first=self._first)
        closed = [s for s in segments if s.start > self._added_end and (final or s.end < n - 1)]
        if closed:
            assert self._rows is not None  # (a segment has frames)
            rows = self._rows.finish()
            self._add(closed, rows, times)
            self._added_end = closed[-1].end
            self._keep_from(self._added_end + 1, rows, times)
        before = self.final
        if final:
            self.final = n
        elif closed:
            self.final = max(self.final, self._added_end + 1)
        return self.final - before

    def _keep_from(self, first: int, rows: Rows, times: np.ndarray) -> None:
        """Hold only frames ``first ..`` (``rows`` and ``times`` start at frame ``_first``)."""
        skip = first - self._first
        tail = rows[skip:]
        self._rows = RowWriter(tail.shape[1], tail.dtype)
        self._rows.add_block(tail)
        self._times = array("q", times[skip:].tolist())
        self._first = first
        # The events of frames before ``first`` cut nothing any more. (A place-start detector's
        # segment ends where its next place start or transition begins, at ``first``: that event
        # stays, and tells segments_from_events which kind of detector this is.)
        self._events = [e for e in self._events if event_frame(e) >= first]

    def _add(self, closed: Sequence[Segment], rows: Rows, times: np.ndarray) -> None:
        """Add the segments that just closed, on the scale of the frames seen so far.

        ``rows`` and ``times`` are those of frames ``_first`` on.
        """
        from topolog.pipeline.segments import add_segments

        assert self._sample is not None
        normalizer = _fitted(self._sample.rows())
        transform = _as_float64 if normalizer is None else normalizer.transform
        add_segments(self.builder, closed, mapped_rows(rows, transform), first=self._first)


def _as_float64(rows: np.ndarray) -> np.ndarray:
    return np.asarray(rows, dtype=np.float64)


class OnlineKeyframePlaces(OnlinePlaces):
    """:class:`OnlinePlaces` for the ``place`` method: keyframe places on a fixed scale.

    The ``place`` method's graph compares GIST on the reference scale calibrated once (never on
    the log's own spread), so a segment is added exactly as the whole-stream graph adds it: the
    causal graph *is* the offline one.

    Parameters
    ----------
    builder : KeyframeGraphBuilder
        Holds the graph (``keyframe_graph`` stage parameters).
    reference_scale : (18,) float
        ``place.reference_scale``, the GIST reference scale.
    """

    def __init__(self, builder: KeyframeGraphBuilder, reference_scale: Sequence[float]) -> None:
        super().__init__(builder)  # type: ignore[arg-type]
        self.keyframes = builder
        self.reference_scale = [float(v) for v in reference_scale]

    @property
    def graph(self) -> PlaceGraph:
        """The graph of the segments closed so far."""
        return self.keyframes.graph

    def _sampled(self, position: int, row: np.ndarray) -> None:
        """Nothing: the scale is the reference one."""

    def _add(self, closed: Sequence[Segment], rows: Rows, times: np.ndarray) -> None:
        from topolog.detectors.meanshift import reference_units
        from topolog.pipeline.segments import add_keyframe_segments

        z = mapped_rows(rows, lambda block: reference_units(block, self.reference_scale))
        add_keyframe_segments(self.keyframes, closed, z, times, first=self._first)


def _fitted(values: np.ndarray) -> OfflineNormalizer | None:
    """Fit an :class:`OfflineNormalizer` on some descriptor rows.

    Parameters
    ----------
    values : (n, D) ndarray
        The rows to fit on.

    Returns
    -------
    OfflineNormalizer or None
        The fitted normaliser, or None when fitting fails (no finite row).
    """
    try:
        return OfflineNormalizer().fit(values)
    except DetectorError:
        return None


__all__ = ["OnlineKeyframePlaces", "OnlinePlaces", "ScaleSample", "sample_capacity"]
