"""What the pipeline computed for one camera stream: per method, and for the stream."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from topolog.detectors.events import ChangePoint, EventLog, Transition
from topolog.pipeline.spilled import Rows
from topolog.places.graph import PlaceGraph
from topolog.recording.frames import StreamInfo


@dataclass
class MethodResult:
    """What one method produced on one stream.

    Attributes
    ----------
    name : str
        ``gist``, ``bubble`` or ``place``.
    descriptors : (N, D) float32 array or SpilledRows
        Raw descriptor per decoded frame (on disk once large: :mod:`topolog.pipeline.spilled`).
    events : EventLog
        Every event of the detector, in emission order (a run of ignored frames held as a range;
        a list given here is wrapped).
    traces : sequence of dict
        The detector's internal values, one per frame (a
        :class:`~topolog.pipeline.spilled.TraceList`, on disk once large, in a run): after each
        frame (``detector.trace()``) for ``gist`` and ``bubble``; for ``place``, the statistic
        and bar of the boundary before the frame (``median_shift``, ``median_shift_bar``; empty
        where none), which the detector computes about ``window_s`` later.
    graph : PlaceGraph
        Places, traversals and revisits.
    labels : (N,) int64
        Graph node per frame, -1 for frames in no place (transitions, ignored, dropped).
    notes : list of str
        What the method had to leave out (e.g. no depth), for the summary.
    extras : dict of str to (N, F) float32 array or SpilledRows
        Per-frame values the detector needs besides the descriptor (bubble: ``eta00`` and
        ``variance`` per feature, for the informativeness check).
    """

    name: str
    descriptors: Rows
    events: EventLog
    traces: Sequence[dict[str, Any]]
    graph: PlaceGraph
    labels: np.ndarray
    notes: list[str] = field(default_factory=list)
    extras: dict[str, Rows] = field(default_factory=dict)

    @property
    def change_points(self) -> list[ChangePoint]:
        """The :class:`ChangePoint` events, in emission order."""
        return [e for e in self.events.others() if isinstance(e, ChangePoint)]

    @property
    def transitions(self) -> list[Transition]:
        """The :class:`Transition` events, in emission order."""
        return [e for e in self.events.others() if isinstance(e, Transition)]

    def __post_init__(self) -> None:
        if not isinstance(self.events, EventLog):
            self.events = EventLog(self.events)

    @property
    def ignored_count(self) -> int:
        """How many frames the detector left out (:class:`~topolog.detectors.events.Ignored`)."""
        return self.events.ignored_count

    @property
    def ignored_reasons(self) -> dict[str, int]:
        """How many frames the detector left out for each reason (``blurred``, ...)."""
        return self.events.ignored_reasons


@dataclass
class RealtimeReport:
    """Latency of a simulated real-time run.

    Attributes
    ----------
    latencies_ns : (N,) int64
        From each frame's release (its log time, paced by ``speed``) to the end of its processing,
        in a single-worker queue model: a frame waits while the previous one is processed.
    busy_arrivals : int
        Frames that arrived while the pipeline was still busy with an earlier frame (they queued;
        none is dropped).
    speed : float
    gaps_cut : int
        Gaps between frames longer than ``pipeline.max_gap_s`` of waiting, cut to it.
    gap_time_skipped_s : float
        Log time not waited for in those gaps, seconds.
    """

    latencies_ns: np.ndarray
    busy_arrivals: int
    speed: float
    gaps_cut: int = 0
    gap_time_skipped_s: float = 0.0

    @property
    def kept_up(self) -> bool:
        """Whether no frame arrived while the pipeline was busy with an earlier one."""
        return self.busy_arrivals == 0

    def summary(self) -> dict[str, float | int | bool]:
        """Return the report as a JSON-able dict.

        Returns
        -------
        dict
            ``latency_median_ms`` and ``latency_p99_ms`` (0 without frames), ``busy_arrivals``,
            ``kept_up``, ``speed``, ``gaps_cut`` (gaps longer than ``pipeline.max_gap_s`` cut
            short) and ``gap_time_skipped_s`` (the log time they skipped).
        """
        lat = self.latencies_ns / 1e6 if self.latencies_ns.size else np.zeros(1)
        return {
            "latency_median_ms": float(np.median(lat)),
            "latency_p99_ms": float(np.percentile(lat, 99)),
            "busy_arrivals": int(self.busy_arrivals),
            "kept_up": bool(self.kept_up),
            "speed": float(self.speed),
            "gaps_cut": int(self.gaps_cut),
            "gap_time_skipped_s": float(self.gap_time_skipped_s),
        }


@dataclass
class StreamResult:
    """Everything the pipeline computed for one camera stream.

    Attributes
    ----------
    topic : str
    info : StreamInfo
    frame_indices : (N,) int64
        ``Frame.index`` of each decoded frame (gaps where frames were skipped).
    log_times, stamps : (N,) int64
        Nanoseconds.
    image_sizes : (N, 2) int32
        (height, width) of each decoded frame, at full resolution (for overlays).
    methods : dict of str to MethodResult
    keyframes : dict of int to (H, W) or (H, W, 3) uint8
        Small thumbnails of graph keyframes (for the report), by position in the stream.
    stats : dict of str to int
        Frames read / decoded / skipped, depth unmatched.
    realtime : RealtimeReport or None
    wall_seconds : float
    """

    topic: str
    info: StreamInfo
    frame_indices: np.ndarray
    log_times: np.ndarray
    stamps: np.ndarray
    image_sizes: np.ndarray
    methods: dict[str, MethodResult]
    stats: dict[str, int]
    realtime: RealtimeReport | None = None
    wall_seconds: float = 0.0
    primary_method: str = "place"

    @property
    def n_frames(self) -> int:
        """Number of decoded frames."""
        return int(self.log_times.size)

    @property
    def primary(self) -> MethodResult | None:
        """The method whose places drive the place channel, overlay and graph."""
        if self.primary_method in self.methods:
            return self.methods[self.primary_method]
        return next(iter(self.methods.values()), None)
