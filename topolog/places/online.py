"""The place graph of a causal run, built while the detector runs.

A segment joins the graph as soon as the detector closes it (a later change point, place start or
transition is declared), compared on the scale of the frames seen *at that moment*: the descriptors
so far are normalised with an :class:`~topolog.detectors.OfflineNormalizer` fitted on them. So a
frame's place (its node, its segment's ordinal, whether it is a revisit) never changes once its
segment has closed, and what a live viewer was shown is exactly what the file of the same run holds.

An offline run fits that normaliser once on the whole stream (``graph_vectors``); this causal graph
converges to it as the run goes on, but its early decisions use early statistics.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from topolog.detectors.events import Event
from topolog.detectors.normalize import OfflineNormalizer
from topolog.errors import DetectorError
from topolog.places.graph import PlaceGraph, PlaceGraphBuilder, Segment, segments_from_events
from topolog.places.keyframes import KeyframeGraphBuilder


class OnlinePlaces:
    """Feed a detector's frames and events; segments join the graph as they close.

    Parameters
    ----------
    builder : PlaceGraphBuilder
        Holds the graph (``graph`` stage parameters).

    Attributes
    ----------
    final : int
        Frames ``0 .. final - 1`` have their final place (:meth:`places`).
    """

    def __init__(self, builder: PlaceGraphBuilder) -> None:
        self.builder = builder
        self._rows: list[np.ndarray] = []
        self._times: list[int] = []
        self._events: list[Event] = []
        self._added_end = -1
        self.final = 0

    @property
    def graph(self) -> PlaceGraph:
        """The graph of the segments closed so far."""
        return self.builder.graph

    def update(self, position: int, log_time: int, row: np.ndarray, events: Sequence[Event]) -> int:
        """Add one frame (its descriptor ``row : (D,)``) and the events the detector gave on it.

        Returns
        -------
        int
            Frames whose place became final with this frame (they follow the previous ``final``).
        """
        if position != len(self._rows):
            raise ValueError(f"frame {position} fed after {len(self._rows)} frames")
        self._rows.append(np.asarray(row))
        self._times.append(int(log_time))
        self._events.extend(events)
        return self._close(final=False) if events else 0

    def finish(self, events: Sequence[Event] = ()) -> int:
        """End the stream (with the detector's last ``events``): every open segment closes.

        Returns
        -------
        int
            Frames whose place became final now (up to every frame fed).
        """
        self._events.extend(events)
        return self._close(final=True)

    def _close(self, *, final: bool) -> int:
        n = len(self._rows)
        segments = segments_from_events(self._events, np.asarray(self._times, dtype=np.int64))
        closed = [s for s in segments if s.start > self._added_end and (final or s.end < n - 1)]
        if closed:
            self._add(closed)
            self._added_end = closed[-1].end
        before = self.final
        if final:
            self.final = n
        elif closed:
            self.final = max(self.final, self._added_end + 1)
        return self.final - before


    def _add(self, closed: Sequence[Segment]) -> None:
        """Add the segments that just closed, on the scale of every frame seen so far."""
        seen = np.vstack(self._rows).astype(np.float64, copy=False)
        normalizer = _fitted(seen)
        for segment in closed:
            rows = seen[segment.start : segment.end + 1]
            self.builder.add_segment(segment, rows if normalizer is None
                                     else normalizer.transform(rows))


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

    def _add(self, closed: Sequence[Segment]) -> None:
        from topolog.detectors.meanshift import reference_units

        times = np.asarray(self._times, dtype=np.int64)
        for segment in closed:
            rows = slice(segment.start, segment.end + 1)
            z = reference_units(np.vstack(self._rows[rows]), self.reference_scale)
            self.keyframes.add_segment(segment, z, times[rows])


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


def place_rows(graph: PlaceGraph, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each frame's place in a graph, as the ``place`` channel writes it.

    Parameters
    ----------
    graph : PlaceGraph
    n : int
        Frames.

    Returns
    -------
    labels : (n,) int64
        Node of each frame, -1 in no place.
    ordinals : (n,) int64
        Position of the frame's segment among the graph's segments in stream order (the channel's
        ``place_id``), -1 in no place.
    revisits : (n,) bool
        The frame's segment revisits its node.
    """
    labels = graph.frame_labels(n)
    ordinals = np.full(n, -1, dtype=np.int64)
    revisits = np.zeros(n, dtype=bool)
    for ordinal, (start, end, _node, revisit) in enumerate(segments_in_order(graph)):
        ordinals[start : end + 1] = ordinal
        revisits[start : end + 1] = revisit
    return labels, ordinals, revisits


def segments_in_order(graph: PlaceGraph) -> list[tuple[int, int, int, bool]]:
    """``(start, end, node id, is revisit)`` of every segment of the graph, in stream order."""
    rows: list[tuple[int, int, int, bool]] = []
    for node in graph.nodes:
        rows.extend((s.start, s.end, node.id, k > 0) for k, s in enumerate(node.segments))
    return sorted(rows)


__all__ = ["OnlineKeyframePlaces", "OnlinePlaces", "Segment", "place_rows", "segments_in_order"]
