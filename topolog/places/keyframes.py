"""The ``place`` method's place model: each place remembers a few keyframes; revisits by keyframes.

A place seen from one spot looks different from another spot of the same room, so one mean
descriptor per place (:class:`~topolog.places.graph.PlaceGraphBuilder`) merges badly: it neither
recognises the room from a new side nor keeps two rooms with similar averages apart. Here a place
keeps up to ``max_keyframes`` keyframes on the detector's reference scale
(:func:`topolog.detectors.meanshift.reference_units`: ``log(GIST) / GIST_REFERENCE_SCALE``): its
first frame, then every frame farther than ``keyframe_distance`` (RMS) from all the keyframes kept
so far, at most one per ``keyframe_interval_s`` seconds (beyond the cap the oldest but the first is
dropped). When a place closes it joins the earlier node (never the node just left: the detector
said it is a different place) that holds the largest share of its keyframes within
``revisit_distance`` of one of the node's keyframes, when that share is at least
``revisit_fraction``; otherwise it is a new node. The joined node keeps the latest
``max_keyframes`` keyframes of all its visits.

The constants are from issue 14's research (README, "Accuracy"): on the rtabmap corridor, whose
second lap revisits the first (``samples_GT.bmp``), this rule finds the revisited frames with
precision 0.92 and recall 0.82; a share of 60 % is fully precise on every labelled sequence but
finds half the corridor's revisits (0.50).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from topolog.errors import DetectorError
from topolog.places.graph import (
    PlaceGraph,
    Revisit,
    Segment,
    SegmentSummary,
    Traversal,
    finite_rows,
    new_node,
    summarize_segment,
)


def _rms_to(points: np.ndarray, references: np.ndarray) -> np.ndarray:
    """RMS distance of each row of ``points`` (n, D) to its nearest row of ``references`` (m, D)."""
    diff = points[:, None, :] - references[None, :, :]
    return np.sqrt(np.mean(diff * diff, axis=2)).min(axis=1)  # type: ignore[no-any-return]


class KeyframeSelector:
    """The keyframe rule of a place, fed its frames in time order a block at a time.

    Parameters
    ----------
    distance : float
        A frame is kept when it is farther than this (RMS) from every keyframe kept so far ...
    interval_ns : int
        ... and at least this long after the previous keyframe.
    max_keyframes : int
        Beyond this many, the oldest keyframe but the first is dropped.
    """

    def __init__(self, distance: float, interval_ns: int, max_keyframes: int) -> None:
        self.distance = distance
        self.interval = interval_ns
        self.max_keyframes = max_keyframes
        self._kept: list[np.ndarray] = []
        self._last = 0

    def feed(self, vectors: np.ndarray, log_times: np.ndarray) -> None:
        """Take the next frames of the place.

        Parameters
        ----------
        vectors : (n, D) float
            In reference units, finite rows only, after every row fed before.
        log_times : (n,) int64
            Their log times, ns.
        """
        kept = self._kept
        for i in range(vectors.shape[0]):
            if not kept:
                kept.append(vectors[i])
                self._last = int(log_times[i])
                continue
            if int(log_times[i]) - self._last < self.interval:
                continue
            if _rms_to(vectors[i : i + 1], np.asarray(kept))[0] > self.distance:
                kept.append(vectors[i])
                self._last = int(log_times[i])
                if len(kept) > self.max_keyframes:
                    del kept[1]

    def keyframes(self) -> np.ndarray:
        """Return the keyframes so far, ``(k, D) float64``."""
        return np.asarray(self._kept, dtype=np.float64)


class KeyframeGraphBuilder:
    """Builds a :class:`PlaceGraph` online from segments as they close, one keyframe set per node.

    Parameters
    ----------
    keyframe_distance : float, default 0.5
        A frame becomes a keyframe of its place when it is farther than this (RMS, reference
        units) from every keyframe kept so far ...
    keyframe_interval_s : float, default 0.5
        ... and at least this many seconds after the previous keyframe.
    max_keyframes : int, default 24
        Keyframes a place (and a node over all its visits) keeps.
    revisit_distance : float, default 0.5
        A keyframe of a closed place is "seen before" in a node when it is within this RMS
        distance of one of the node's keyframes ...
    revisit_fraction : float, default 0.5
        ... and the place joins the node where that holds for at least this share of its
        keyframes (the node with the largest share).

    Notes
    -----
    Not from a paper: topolog's own rule (module docstring).
    """

    def __init__(
        self,
        *,
        keyframe_distance: float = 0.5,
        keyframe_interval_s: float = 0.5,
        max_keyframes: int = 24,
        revisit_distance: float = 0.5,
        revisit_fraction: float = 0.5,
    ) -> None:
        if keyframe_distance < 0:
            raise DetectorError(f"keyframe_distance must be >= 0, got {keyframe_distance}")
        if keyframe_interval_s < 0:
            raise DetectorError(f"keyframe_interval_s must be >= 0, got {keyframe_interval_s}")
        if max_keyframes < 2:
            raise DetectorError(f"max_keyframes must be >= 2, got {max_keyframes}")
        if revisit_distance < 0:
            raise DetectorError(f"revisit_distance must be >= 0, got {revisit_distance}")
        if not 0 < revisit_fraction <= 1:
            raise DetectorError(f"revisit_fraction must be in (0, 1], got {revisit_fraction}")
        self.keyframe_distance = float(keyframe_distance)
        self.keyframe_interval = int(round(float(keyframe_interval_s) * 1e9))
        self.max_keyframes = int(max_keyframes)
        self.revisit_distance = float(revisit_distance)
        self.revisit_fraction = float(revisit_fraction)
        self.graph = PlaceGraph()
        self.keyframes: dict[int, np.ndarray] = {}
        self._current: int | None = None

    def place_keyframes(self, vectors: np.ndarray, log_times: np.ndarray) -> np.ndarray:
        """Return the keyframes of one place, ``(k, D) float64`` (module docstring).

        Parameters
        ----------
        vectors : (n, D) float
            The place's frames in reference units, in time order (finite rows only).
        log_times : (n,) int64
            Their log times, ns.
        """
        selector = self.keyframe_selector()
        selector.feed(vectors, log_times)
        return selector.keyframes()

    def keyframe_selector(self) -> KeyframeSelector:
        """Return a :class:`KeyframeSelector` with this builder's keyframe rule."""
        return KeyframeSelector(self.keyframe_distance, self.keyframe_interval, self.max_keyframes)

    def add_segment(
        self,
        segment: Segment,
        vectors: np.ndarray,
        log_times: np.ndarray,
        frames: Sequence[int] | None = None,
    ) -> int | None:
        """Add a closed segment.

        Parameters
        ----------
        segment : Segment
            The segment (after every earlier one).
        vectors : (n, D) float
            Its frames in reference units; rows that are not finite are left out.
        log_times : (n,) int64
            Log time of each row, ns.
        frames : sequence of int, optional
            Frame index of each row; default ``segment.start, segment.start + 1, ...``.

        Returns
        -------
        int or None
            The node the segment joined (new or revisited); None when it had no finite row.
        """
        values, rows, finite = finite_rows(segment, vectors, frames)
        if not values.shape[0]:
            return None
        times = np.asarray(log_times, dtype=np.int64)[finite]
        summary = summarize_segment(values, rows)
        assert summary is not None  # (every row is finite)
        return self.add_place(segment, summary, self.place_keyframes(values, times))

    def add_place(self, segment: Segment, summary: SegmentSummary, mine: np.ndarray) -> int:
        """Add a closed segment by its summary and keyframes (what :meth:`add_segment` uses).

        A caller that cannot hold a long segment's rows at once computes both from disk to the
        same values (:func:`topolog.pipeline.segments.add_keyframe_segments`).

        Parameters
        ----------
        segment : Segment
            The segment (after every earlier one).
        summary : SegmentSummary
            Of its finite rows in reference units.
        mine : (k, D) float64
            Its keyframes (:meth:`place_keyframes`).

        Returns
        -------
        int
            The node the segment joined (new or revisited).
        """
        best, best_share, best_distance = None, 0.0, np.inf
        for node in self.graph.nodes:
            if node.id == self._current:
                continue
            nearest = _rms_to(mine, self.keyframes[node.id])
            share = float(np.mean(nearest < self.revisit_distance))
            if share > best_share:
                best, best_share, best_distance = node, share, float(np.median(nearest))
        graph = self.graph
        if best is not None and best_share >= self.revisit_fraction:
            best.segments.append(segment)
            best.n_frames += segment.n_frames
            joined = np.vstack([self.keyframes[best.id], mine])
            self.keyframes[best.id] = joined[-self.max_keyframes :]
            graph.revisits.append(Revisit(best.id, segment, best_distance))
            node_id = best.id
        else:
            node_id = new_node(graph, segment, summary)
            self.keyframes[node_id] = mine
        if self._current is not None:
            graph.edges.append(Traversal(self._current, node_id, segment.start, segment.start_time))
        self._current = node_id
        return node_id
