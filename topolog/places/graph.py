"""Places: segments from detector events, and the place graph with revisits.

Both detectors yield *segments* (inclusive frame ranges): the Kalman detector cuts the stream at its
change points; the bubble detector's places start at :class:`PlaceStarted` and stop before the next
place or transition region. :class:`PlaceGraphBuilder` turns segments into a :class:`PlaceGraph`
online, as they close: a node per place with a signature (the per-dimension median of its frames'
descriptors: a robust mean), its frame ranges and a keyframe; an edge per traversal. Revisits, which
neither paper does: when a new segment's signature is within ``match_threshold`` of an earlier
node's (other than the node just left), the segment is merged into that node, so driving a loop
yields a graph with a cycle, not a chain.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from topolog.detectors.checks import at_least_zero, whole
from topolog.detectors.events import (
    ChangePoint,
    Event,
    EventLog,
    Ignored,
    PlaceStarted,
    Transition,
)
from topolog.errors import DetectorError


@dataclass(frozen=True)
class Segment:
    """A run of frames in one place.

    Attributes
    ----------
    start, end : int
        First and last frame index, inclusive.
    start_time, end_time : int
        Log times of those frames, ns.
    """

    start: int
    end: int
    start_time: int = 0
    end_time: int = 0

    @property
    def n_frames(self) -> int:
        """Number of frames in the range."""
        return self.end - self.start + 1


def segments_from_events(
    events: Iterable[Event], log_times: Sequence[int] | np.ndarray, *, first: int = 0
) -> list[Segment]:
    """Turn a detector's events into segments.

    Parameters
    ----------
    events : iterable of Event
        Everything a detector's ``update`` and ``finish`` returned.
    log_times : (N,) int
        Log time of every frame of the stream, ns (N is the number of frames).
    first : int
        ``log_times[0]`` is frame ``first``: only the segments of frames ``first .. first + N - 1``
        are made, from a start at ``first`` or later (a causal run's frames not yet in the graph;
        its events before them change nothing but must keep saying which kind the detector
        gives).

    Returns
    -------
    list of Segment
        In order. With :class:`PlaceStarted` / :class:`Transition` events (the bubble detector), a
        segment runs from a place start to the frame before the next place start or transition
        (frames of transitions and of dropped places are in no segment). With change points only
        (the Kalman detector), the stream is cut before each change point.
    """
    times = np.asarray(log_times)
    n = int(times.shape[0])
    # (ignored frames cut nothing: an EventLog of a dark night holds them as one range)
    events = (events.others() if isinstance(events, EventLog)
              else [e for e in events if not isinstance(e, Ignored)])
    if n == 0:
        return []
    starts: list[int]
    stops: list[int]
    if any(isinstance(e, (PlaceStarted, Transition)) for e in events):
        starts = sorted({e.index - first for e in events if isinstance(e, PlaceStarted)})
        stops = sorted(
            [e.start - first for e in events if isinstance(e, Transition)] + starts + [n]
        )
    else:
        cuts = sorted({e.index - first for e in events
                       if isinstance(e, ChangePoint) and 0 < e.index - first < n})
        starts = [0, *cuts]
        stops = [*cuts, n]
    segments = []
    for start in starts:
        if not 0 <= start < n:
            continue
        stop = next(s for s in stops if s > start)
        end = min(stop, n) - 1
        segments.append(Segment(start + first, end + first, int(times[start]), int(times[end])))
    return segments


@dataclass
class PlaceNode:
    """A place of the graph.

    Attributes
    ----------
    id : int
        Node id (0, 1, ... in order of creation).
    segments : list of Segment
        Every visit, in order.
    signature : (D,) float64
        Robust mean descriptor: the per-dimension median of the first visit's frames, then the
        frame-weighted mean of the visits' medians.
    keyframe : int
        Frame of the first visit whose descriptor is closest to its median.
    n_frames : int
        Frames over all visits.
    """

    id: int
    segments: list[Segment]
    signature: np.ndarray
    keyframe: int
    n_frames: int

    def to_dict(self) -> dict[str, object]:
        """JSON-able form."""
        return {
            "id": self.id,
            "segments": [[s.start, s.end, s.start_time, s.end_time] for s in self.segments],
            "signature": [float(v) for v in self.signature],
            "keyframe": self.keyframe,
            "n_frames": self.n_frames,
        }


@dataclass(frozen=True)
class Traversal:
    """The robot went from node ``source`` to node ``target``, entering it at frame ``at``."""

    source: int
    target: int
    at: int
    at_time: int = 0


@dataclass(frozen=True)
class Revisit:
    """Segment ``segment`` was merged into the earlier node ``node`` at signature ``distance``."""

    node: int
    segment: Segment
    distance: float


@dataclass
class PlaceGraph:
    """Nodes (places), edges (traversals, in order) and revisits."""

    nodes: list[PlaceNode] = field(default_factory=list)
    edges: list[Traversal] = field(default_factory=list)
    revisits: list[Revisit] = field(default_factory=list)

    def frame_labels(self, n_frames: int) -> np.ndarray:
        """Node id of every frame, ``(n_frames,) int64``, -1 for frames in no segment."""
        labels = np.full(n_frames, -1, dtype=np.int64)
        for node in self.nodes:
            for seg in node.segments:
                labels[max(seg.start, 0) : min(seg.end + 1, n_frames)] = node.id
        return labels

    def has_cycle(self) -> bool:
        """Tell whether some traversal entered a node that was visited before.

        Returns
        -------
        bool
            True when the graph holds at least one revisit (a loop was closed).
        """
        return bool(self.revisits)

    def to_dict(self) -> dict[str, object]:
        """JSON-able form."""
        return {
            "nodes": [n.to_dict() for n in self.nodes],
            "edges": [[e.source, e.target, e.at, e.at_time] for e in self.edges],
            "revisits": [
                {
                    "node": r.node,
                    "segment": [r.segment.start, r.segment.end],
                    "distance": r.distance,
                }
                for r in self.revisits
            ],
        }


def signature_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Return the root-mean-square difference of two signatures.

    The distance is on the normalised descriptor scale: a distance of 1 is one robust standard
    deviation per dimension.

    Parameters
    ----------
    a, b : (D,) array_like
        The two signatures, of the same length.

    Returns
    -------
    float
        The RMS of ``a - b``.
    """
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


class PlaceGraphBuilder:
    """Builds a :class:`PlaceGraph` online from segments as they close.

    Parameters
    ----------
    match_threshold : float, default 0.6
        A new segment is merged into the nearest earlier node (other than the node just left) when
        the RMS distance of their signatures is below this, on the normalised descriptor scale
        (measured on the rtabmap corridor loop with ``bench/accuracy/places_real.py``; not from a
        paper).
    min_frames : int, default 1
        Segments with fewer frames are not added (they leave no node and no edge).
    """

    def __init__(self, *, match_threshold: float = 0.6, min_frames: int = 1) -> None:
        at_least_zero("match_threshold", match_threshold)
        whole("min_frames", min_frames, 1)
        self.match_threshold = float(match_threshold)
        self.min_frames = min_frames
        self.graph = PlaceGraph()
        self._current: int | None = None

    def add_segment(
        self, segment: Segment, vectors: np.ndarray, frames: Sequence[int] | None = None
    ) -> int | None:
        """Add a closed segment.

        Parameters
        ----------
        segment : Segment
            The segment (after every earlier one).
        vectors : (n, D) float
            Descriptors of (some of) its frames, normalised; non-finite rows are ignored. A long
            segment may be thinned by the caller.
        frames : sequence of int, optional
            Frame index of each row; default ``segment.start, segment.start + 1, ...``.

        Returns
        -------
        int or None
            The node the segment joined (new or revisited), None when it was too short or had no
            finite descriptor.
        """
        values, rows, _ = finite_rows(segment, vectors, frames)
        if segment.n_frames < self.min_frames:
            return None
        return self.add_summary(segment, summarize_segment(values, rows))

    def add_summary(self, segment: Segment, summary: SegmentSummary | None) -> int | None:
        """Add a closed segment by its :class:`SegmentSummary` (what :meth:`add_segment` uses).

        A caller that cannot hold a long segment's rows at once computes the summary itself
        (e.g. column by column from disk, :mod:`topolog.pipeline.segments`) to the same values.

        Parameters
        ----------
        segment : Segment
            The segment (after every earlier one).
        summary : SegmentSummary or None
            Of its finite rows; None when it has none.

        Returns
        -------
        int or None
            As :meth:`add_segment`.
        """
        if segment.n_frames < self.min_frames or summary is None:
            return None
        signature = summary.signature
        graph = self.graph
        best, best_distance = None, np.inf
        for node in graph.nodes:
            if node.id == self._current:
                continue  # the detector said this is a different place from the one just left
            distance = signature_distance(signature, node.signature)
            if distance < best_distance:
                best, best_distance = node, distance
        if best is not None and best_distance < self.match_threshold:
            weight = summary.n_rows / (best.n_frames + summary.n_rows)
            best.signature = (1 - weight) * best.signature + weight * signature
            best.segments.append(segment)
            best.n_frames += segment.n_frames
            graph.revisits.append(Revisit(best.id, segment, best_distance))
            node_id = best.id
        else:
            node_id = new_node(graph, segment, summary)
        if self._current is not None:
            graph.edges.append(Traversal(self._current, node_id, segment.start, segment.start_time))
        self._current = node_id
        return node_id


@dataclass(frozen=True)
class SegmentSummary:
    """What the place graph keeps of a segment's descriptors.

    Attributes
    ----------
    signature : (D,) float64
        Per-dimension median of the finite rows.
    n_rows : int
        Number of finite rows (the segment's weight when it is merged into a node).
    keyframe : int
        Frame of the first finite row closest to the signature (squared distance).
    """

    signature: np.ndarray
    n_rows: int
    keyframe: int


def summarize_segment(values: np.ndarray, frames: np.ndarray) -> SegmentSummary | None:
    """Return the :class:`SegmentSummary` of a segment's rows, None when none is finite.

    Parameters
    ----------
    values : (n, D) float64
        Normalised descriptors; non-finite rows are ignored.
    frames : (n,) int
        Frame index of each row.
    """
    finite = np.all(np.isfinite(values), axis=1)
    if not np.any(finite):
        return None
    values, frames = values[finite], frames[finite]
    signature = np.median(values, axis=0)
    key = int(frames[np.argmin(np.sum((values - signature) ** 2, axis=1))])
    return SegmentSummary(signature, int(values.shape[0]), key)


def finite_rows(
    segment: Segment, vectors: np.ndarray, frames: Sequence[int] | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return a segment's finite descriptor rows, their frame indices and which rows were kept.

    Parameters
    ----------
    segment : Segment
    vectors : (n, D) float
        Descriptors of (some of) its frames.
    frames : sequence of int, optional
        Frame index of each row; default ``segment.start, segment.start + 1, ...``.

    Returns
    -------
    values : (m, D) float64
        The rows without a non-finite value.
    rows : (m,) int
        Their frame indices.
    finite : (n,) bool
        Which input rows they are.

    Raises
    ------
    DetectorError
        ``vectors`` is not two-dimensional.
    """
    values = np.asarray(vectors, dtype=np.float64)
    if values.ndim != 2:
        raise DetectorError(f"segment descriptors must be (n, D), got shape {values.shape}")
    rows = (
        np.arange(segment.start, segment.start + values.shape[0])
        if frames is None
        else np.asarray(frames)
    )
    finite = np.all(np.isfinite(values), axis=1)
    return values[finite], rows[finite], finite


def new_node(graph: PlaceGraph, segment: Segment, summary: SegmentSummary) -> int:
    """Add a node for a segment seen for the first time; return its id.

    Its signature and key frame are those of ``summary``.
    """
    node_id = len(graph.nodes)
    graph.nodes.append(
        PlaceNode(node_id, [segment], summary.signature, summary.keyframe, segment.n_frames)
    )
    return node_id


def build_place_graph(
    segments: Sequence[Segment],
    descriptors: np.ndarray,
    *,
    match_threshold: float = 0.6,
    min_frames: int = 1,
) -> PlaceGraph:
    """Build the graph of a whole sequence (the online builder fed every segment).

    Parameters
    ----------
    segments : sequence of Segment
        In order.
    descriptors : (N, D) float
        Normalised descriptor of every frame.
    match_threshold, min_frames
        See :class:`PlaceGraphBuilder`.
    """
    builder = PlaceGraphBuilder(match_threshold=match_threshold, min_frames=min_frames)
    values = np.asarray(descriptors)
    for seg in segments:
        builder.add_segment(seg, values[seg.start : seg.end + 1])
    return builder.graph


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
