"""Compose recording → descriptors → detectors → places for one camera stream.

One code path serves the CLI, batch jobs and tests. Offline and simulated real-time runs use the
same online detectors: offline feeds every frame as fast as possible (and may normalise the GIST
signal over the whole sequence first, since it has it); real time releases frames at their log-time
pace, uses the causal normaliser, and measures per-frame latency.

Methods
-------
``gist``
    Panoramic GIST-18 + the Kalman / Neyman-Pearson change-point detector (Chapoulie et al. 2012).
``bubble``
    Bubble-space descriptor + informativeness / coherency / plenitude checks (Erkent & Bozma).
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from topolog.detectors.events import ChangePoint, Event, Ignored, Transition
from topolog.errors import ParameterError
from topolog.pipeline.params import Parameters
from topolog.recording.frames import Frame, StreamInfo

log = logging.getLogger(__name__)
_T = TypeVar("_T")

METHODS = ("gist", "bubble")


@dataclass(frozen=True, kw_only=True)
class PipelineOptions:
    """Options of the pipeline itself (stage ``pipeline`` in parameter files).

    Parameters
    ----------
    normalization : {"offline", "causal"}
        How the GIST signal is normalised before the change-point detector: ``offline`` fits a
        robust per-dimension scale on the whole sequence (best accuracy, needs every frame
        first); ``causal`` uses running statistics (what a robot can do live). ``--realtime``
        always uses ``causal``.
    depth_tolerance_ms : float
        Largest stamp difference for pairing a depth frame with a camera frame.
    decode_workers : int
        Decode threads (OpenCV releases the GIL while decoding); 0 decodes in the calling thread.
    reduce : int
        Decode at 1/reduce size (1, 2, 4 or 8); 0 picks the largest factor that keeps the decoded
        image at least the GIST working size (a reduced JPEG decode scales in the DCT domain, as
        good an anti-aliasing filter as the area-average halving it replaces).
    primary : {"gist", "bubble"}
        Which method's places drive the place channel, overlay and graph when both run.
    """

    normalization: str = "offline"
    depth_tolerance_ms: float = 20.0
    decode_workers: int = 1
    reduce: int = 0
    primary: str = "gist"

    def __post_init__(self) -> None:
        if self.normalization not in ("offline", "causal"):
            raise ParameterError(
                f"pipeline.normalization must be 'offline' or 'causal', got {self.normalization!r}"
            )
        if self.reduce not in (0, 1, 2, 4, 8):
            raise ParameterError(f"pipeline.reduce must be 0, 1, 2, 4 or 8, got {self.reduce}")
        if self.primary not in METHODS:
            raise ParameterError(f"pipeline.primary must be one of {METHODS}, got {self.primary!r}")


@dataclass
class MethodResult:
    """What one method produced on one stream.

    Attributes
    ----------
    name : str
        ``gist`` or ``bubble``.
    descriptors : (N, D) float32
        Raw descriptor per decoded frame.
    events : list of Event
        Every event of the detector, in emission order.
    traces : list of dict
        The detector's internal values after each frame (``detector.trace()``), one per frame.
    graph : PlaceGraph
        Places, traversals and revisits.
    labels : (N,) int64
        Graph node per frame, -1 for frames in no place (transitions, ignored, dropped).
    notes : list of str
        What the method had to leave out (e.g. no depth), for the summary.
    extras : dict of str to (N, F) float32
        Per-frame values the detector needs besides the descriptor (bubble: ``eta00`` and
        ``variance`` per feature, for the informativeness check).
    """

    name: str
    descriptors: np.ndarray
    events: list[Event]
    traces: list[dict[str, Any]]
    graph: Any
    labels: np.ndarray
    notes: list[str] = field(default_factory=list)
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def change_points(self) -> list[ChangePoint]:
        return [e for e in self.events if isinstance(e, ChangePoint)]

    @property
    def transitions(self) -> list[Transition]:
        return [e for e in self.events if isinstance(e, Transition)]

    @property
    def ignored(self) -> list[Ignored]:
        return [e for e in self.events if isinstance(e, Ignored)]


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
    """

    latencies_ns: np.ndarray
    busy_arrivals: int
    speed: float

    @property
    def kept_up(self) -> bool:
        return self.busy_arrivals == 0

    def summary(self) -> dict[str, float]:
        lat = self.latencies_ns / 1e6 if self.latencies_ns.size else np.zeros(1)
        return {
            "latency_median_ms": float(np.median(lat)),
            "latency_p99_ms": float(np.percentile(lat, 99)),
            "busy_arrivals": int(self.busy_arrivals),
            "kept_up": bool(self.kept_up),
            "speed": float(self.speed),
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
    primary_method: str = "gist"

    @property
    def n_frames(self) -> int:
        return int(self.log_times.size)

    @property
    def primary(self) -> MethodResult | None:
        """The method whose places drive the place channel, overlay and graph."""
        if self.primary_method in self.methods:
            return self.methods[self.primary_method]
        return next(iter(self.methods.values()), None)


def choose_methods(info: StreamInfo, requested: str) -> tuple[list[str], list[str]]:
    """Methods to run on a stream, and notes on what its data does not allow.

    Parameters
    ----------
    info : StreamInfo
        The camera stream.
    requested : {"gist", "bubble", "all"}

    Returns
    -------
    methods : list of str
    notes : list of str
    """
    if requested not in ("gist", "bubble", "all"):
        raise ParameterError(f"--method must be gist, bubble or all, got {requested!r}")
    methods = list(METHODS) if requested == "all" else [requested]
    notes = []
    if "bubble" in methods and info.depth_topic is None:
        notes.append(
            f"{info.topic}: no depth stream paired; bubble space runs on the visual features only"
        )
    return methods, notes


def _single_threaded_opencv() -> None:
    """Make OpenCV compute in the calling thread.

    OpenCV's own worker pool splits some reductions (DFTs, resizes) differently from run to run,
    which changes the last bits of a descriptor: annotating a log twice would then not give the
    same file. topolog parallelises with its own threads (decode pool), so OpenCV's is not needed.
    """
    import cv2

    if cv2.getNumThreads() != 1:
        cv2.setNumThreads(1)


def _reduce_factor(info: StreamInfo, options: PipelineOptions, gist_size: tuple[int, int]) -> int:
    """The largest decode reduction that keeps the image at least the working size."""
    if options.reduce:
        return options.reduce
    if not info.width or not info.height:
        return 1
    factor = 1
    while factor < 8 and (
        info.height // (factor * 2) >= gist_size[0] and info.width // (factor * 2) >= gist_size[1]
    ):
        factor *= 2
    return factor


def _descriptors_of(
    frame: Frame, *, gist: Any = None, bubble: Any = None
) -> tuple[np.ndarray | None, Any]:
    """``(GIST vector or None, BubbleResult or None)`` of one frame."""
    return (
        gist.compute(frame) if gist is not None else None,
        bubble.compute_result(frame) if bubble is not None else None,
    )


def _with_descriptors(
    source: Iterator[tuple[Frame, float | None]],
    ahead: Iterator[tuple[Frame, _T]] | None,
    compute: Callable[[Frame], _T],
) -> Iterator[tuple[Frame, float | None, _T]]:
    """``(frame, release time, compute(frame))``: from the pool when there is one, else computed
    here (real time: the computation then counts in the frame's latency)."""
    if ahead is None:
        for frame, release in source:
            yield frame, release, compute(frame)
    else:
        for frame, computed in ahead:
            yield frame, None, computed


def _computed_ahead(
    frames: Iterator[Frame], compute: Callable[[Frame], _T], workers: int
) -> Iterator[tuple[Frame, _T]]:
    """``(frame, compute(frame))`` in stream order, computed up to ``4 * workers`` frames ahead in
    a thread pool.

    The descriptors' resizes, DFTs and products release the GIL, so on two cores they overlap
    with the decode thread and with the detectors in the calling thread. An exception of
    ``compute`` is raised here, at its frame.
    """
    from collections import deque
    from concurrent.futures import Future, ThreadPoolExecutor

    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="topolog-descriptor")
    pending: deque[tuple[Frame, Future[_T]]] = deque()
    try:
        for frame in frames:
            pending.append((frame, pool.submit(compute, frame)))
            if len(pending) >= 4 * workers:
                done, future = pending.popleft()
                yield done, future.result()
        while pending:
            done, future = pending.popleft()
            yield done, future.result()
    finally:
        for _, future in pending:
            future.cancel()
        pool.shutdown(wait=True)


def _paced(
    frames: Iterator[Frame], speed: float, report: dict[str, Any]
) -> Iterator[tuple[Frame, float]]:
    """Release frames at their log-time pace; yields (frame, release time on the perf clock)."""
    wall_start: float | None = None
    first_ns = 0
    while True:
        t0 = time.perf_counter()
        try:
            frame = next(frames)
        except StopIteration:
            return
        decode_s = time.perf_counter() - t0
        if wall_start is None:
            wall_start, first_ns = t0, frame.log_time
        release = wall_start + (frame.log_time - first_ns) / 1e9 / speed
        wait = release - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        report["decode_s"] = decode_s
        report["released_at"] = time.perf_counter()
        yield frame, release


def run_stream(
    recording: Any,
    info: StreamInfo,
    *,
    methods: Sequence[str],
    params: Parameters | None = None,
    depth: str | None = "auto",
    realtime: bool = False,
    speed: float = 1.0,
    on_frame: Callable[[int, int], None] | None = None,
) -> StreamResult:
    """Run the chosen methods over one camera stream.

    Parameters
    ----------
    recording : Recording
        An open recording (:func:`topolog.recording.open_recording`).
    info : StreamInfo
        The camera stream to process.
    methods : sequence of {"gist", "bubble"}
    params : Parameters, optional
        Stage parameters; defaults everywhere when None.
    depth : "auto", None or str
        Depth pairing for the reader (``auto`` pairs the camera's depth stream).
    realtime : bool
        Release frames at log-time pace and use the causal normaliser.
    speed : float
        Real-time speed factor (2 = twice as fast as recorded).
    on_frame : callable(log_time_ns, n_frames), optional
        Called after each frame (progress).

    Returns
    -------
    StreamResult
    """
    from topolog.descriptors import BubbleSpace, PanoramicGist

    _single_threaded_opencv()

    params = params or Parameters()
    options = PipelineOptions(**params.kwargs("pipeline"))
    if realtime and speed <= 0:
        raise ParameterError(f"--speed must be positive, got {speed}")
    normalization = "causal" if realtime else options.normalization
    gist = PanoramicGist(**params.kwargs("gist")) if "gist" in methods else None
    bubble = BubbleSpace(**params.kwargs("bubble")) if "bubble" in methods else None
    gist_size = tuple(getattr(gist, "size", (128, 256)))
    gist_reduce = _reduce_factor(info, options, gist_size)  # type: ignore[arg-type]
    reduce = gist_reduce
    if bubble is not None:
        reduce = 1 if options.reduce == 0 else options.reduce  # bubble works on full-res depth

    detectors = Detectors(methods, params, normalization)
    frame_indices: list[int] = []
    log_times: list[int] = []
    stamps: list[int] = []
    sizes: list[tuple[int, int]] = []
    used_depth = False

    started = time.perf_counter()
    before = _counters(recording)
    workers = 0 if realtime else options.decode_workers
    frames = recording.frames(
        info.topic,
        depth=depth if bubble is not None else None,
        depth_tolerance_ns=int(options.depth_tolerance_ms * 1e6),
        workers=workers,
        reduce=reduce,
        # GIST alone needs only luma: a JPEG decodes straight to gray in half the time. With
        # bubble space too, the luma is decoded separately the same way, so that the GIST of a
        # frame does not depend on which other methods run.
        gray=bubble is None,
        luma_reduce=gist_reduce if gist is not None else 0,
    )
    pace: dict[str, Any] = {}
    source: Iterator[tuple[Frame, float | None]] = (
        _paced(frames, speed, pace) if realtime else ((f, None) for f in frames)
    )
    compute = functools.partial(_descriptors_of, gist=gist, bubble=bubble)
    # Offline: descriptors computed in a pool, overlapped with decoding and detection (workers is
    # 0 in real time, where each frame's processing must count in its own latency).
    ahead = _computed_ahead(frames, compute, workers) if workers > 0 else None
    latencies: list[int] = []
    busy = 0
    busy_until = 0.0
    for frame, release, (gist_vector, bubble_result) in _with_descriptors(source, ahead, compute):
        position = len(log_times)
        frame_indices.append(frame.index)
        log_times.append(frame.log_time)
        stamps.append(frame.stamp)
        sizes.append((frame.image.shape[0] * reduce, frame.image.shape[1] * reduce))
        if bubble_result is not None and frame.depth is not None:
            used_depth = True
        detectors.update(
            position,
            frame.log_time,
            gist=gist_vector,
            bubble=None if bubble_result is None else bubble_result.invariants,
            eta00=None if bubble_result is None else bubble_result.eta00,
            variance=None if bubble_result is None else bubble_result.variance,
        )
        if release is not None:
            # Single-worker queue model: a frame starts when it is released or when the previous
            # one is done, whichever is later; its service time is its decode plus its processing.
            service = pace["decode_s"] + (time.perf_counter() - pace["released_at"])
            start = max(release, busy_until)
            if busy_until > release:
                busy += 1
            busy_until = start + service
            latencies.append(int((busy_until - release) * 1e9))
        if on_frame is not None:
            on_frame(frame.log_time, position + 1)
    n = len(log_times)
    results = detectors.finish(n, np.asarray(log_times, dtype=np.int64))
    if "bubble" in results and not used_depth:
        results["bubble"].notes.append(
            "no depth paired: bubble space used the visual features only"
        )
    after = _counters(recording)
    stats = {key: after[key] - before.get(key, 0) for key in after}
    return StreamResult(
        topic=info.topic,
        info=info,
        frame_indices=np.asarray(frame_indices, dtype=np.int64),
        log_times=np.asarray(log_times, dtype=np.int64),
        stamps=np.asarray(stamps, dtype=np.int64),
        image_sizes=np.asarray(sizes, dtype=np.int32).reshape(-1, 2),
        methods=results,
        stats=stats,
        realtime=RealtimeReport(np.asarray(latencies, dtype=np.int64), busy, speed)
        if realtime
        else None,
        wall_seconds=time.perf_counter() - started,
        primary_method=options.primary,
    )


def detect(
    log_times: np.ndarray,
    *,
    gist: np.ndarray | None = None,
    bubble: np.ndarray | None = None,
    eta00: np.ndarray | None = None,
    variance: np.ndarray | None = None,
    params: Parameters | None = None,
    normalization: str = "offline",
    keep_traces: bool = True,
    graph_inputs: dict[str, np.ndarray] | None = None,
    cache: dict[Any, Any] | None = None,
) -> dict[str, MethodResult]:
    """Run the detectors and the place graph on descriptors computed earlier.

    This is the pipeline's own detection stage fed from arrays (e.g. the descriptor channels of an
    annotated log), so a parameter sweep re-runs exactly what ``annotate`` runs without decoding.

    Parameters
    ----------
    log_times : (N,) int64
        Log time of each frame, ns.
    gist : (N, 18) float32, optional
        Raw GIST descriptors (runs the ``gist`` method when given).
    bubble : (N, 700) float32, optional
        Bubble invariants (runs the ``bubble`` method when given) ...
    eta00, variance : (N, 8) float32, optional
        ... with the per-feature mean deformation and surface variance.
    params : Parameters, optional
    normalization : {"offline", "causal"}
    keep_traces : bool
        Keep every frame's detector internals (for writing them); a sweep does not need them.
    graph_inputs : dict of str to (N, D) float64, optional
        :func:`graph_vectors` of each method's descriptors, when already computed (a sweep passes
        them to avoid refitting for every setting).
    cache : dict, optional
        With ``keep_traces=False``: a dict kept between calls on the same descriptors, holding
        what does not depend on the detector parameters (a sweep passes one).

    Returns
    -------
    dict of str to MethodResult
        The same events whatever ``keep_traces`` is: without traces the whole-array forms of the
        detectors run instead of the frame-by-frame ones (:mod:`topolog.detectors.arrays.kalman`,
        :mod:`~topolog.detectors.arrays.bubble`), which are tested to return identical events.
    """
    params = params or Parameters()
    times = np.asarray(log_times, dtype=np.int64)
    if not keep_traces:
        return _detect_arrays(
            times,
            gist=gist,
            bubble=bubble,
            eta00=eta00,
            variance=variance,
            params=params,
            normalization=normalization,
            graph_inputs=dict(graph_inputs or {}),
            cache={} if cache is None else cache,
        )
    methods = [name for name, arr in (("gist", gist), ("bubble", bubble)) if arr is not None]
    detectors = Detectors(
        methods, params, normalization, keep_traces=keep_traces, graph_vectors=graph_inputs
    )
    for i in range(times.size):
        detectors.update(
            i,
            int(times[i]),
            gist=None if gist is None else gist[i],
            bubble=None if bubble is None else bubble[i],
            eta00=None if eta00 is None else eta00[i],
            variance=None if variance is None else variance[i],
        )
    return detectors.finish(times.size, times)


class Detectors:
    """The online detectors of a run, fed one frame at a time.

    Offline normalisation needs the whole GIST sequence, so in that mode the Kalman detector is fed
    at :meth:`finish`; the causal mode feeds it frame by frame through a
    :class:`~topolog.detectors.NormalizedDetector`. Either way it is the same online detector.
    """

    def __init__(
        self,
        methods: Sequence[str],
        params: Parameters,
        normalization: str,
        *,
        keep_traces: bool = True,
        graph_vectors: dict[str, np.ndarray] | None = None,
    ) -> None:
        from topolog.detectors import (
            BubblePlaceDetector,
            CausalNormalizer,
            KalmanChangeDetector,
            NormalizedDetector,
        )

        self.params = params
        self.keep_traces = keep_traces
        self.graph_vectors = dict(graph_vectors or {})
        self.gist_rows: list[np.ndarray] = []
        self.bubble_rows: list[np.ndarray] = []
        self.eta00_rows: list[np.ndarray] = []
        self.variance_rows: list[np.ndarray] = []
        self.events: dict[str, list[Event]] = {m: [] for m in methods}
        self.traces: dict[str, list[dict[str, Any]]] = {m: [] for m in methods}
        self.kalman: Any = None
        self.online_gist = False
        if "gist" in methods:
            self.kalman = KalmanChangeDetector(**params.kwargs("kalman"))
            if normalization == "causal":
                self.kalman = NormalizedDetector(
                    self.kalman, CausalNormalizer(**params.kwargs("normalizer"))
                )
                self.online_gist = True
        self.bubble = (
            BubblePlaceDetector(**params.kwargs("bubble_detector")) if "bubble" in methods else None
        )

    def update(
        self,
        position: int,
        log_time: int,
        *,
        gist: np.ndarray | None = None,
        bubble: np.ndarray | None = None,
        eta00: np.ndarray | None = None,
        variance: np.ndarray | None = None,
    ) -> None:
        """Feed one frame (its position in the stream, log time, and each method's values)."""
        if self.kalman is not None and gist is not None:
            self.gist_rows.append(gist)
            if self.online_gist:
                self.events["gist"] += self.kalman.update(position, log_time, gist)
                if self.keep_traces:
                    self.traces["gist"].append(self.kalman.trace())
        if self.bubble is not None and bubble is not None:
            self.bubble_rows.append(bubble)
            if eta00 is not None and variance is not None:
                self.eta00_rows.append(eta00)
                self.variance_rows.append(variance)
            self.events["bubble"] += self.bubble.update(
                position, log_time, bubble, eta00=eta00, variance=variance
            )
            if self.keep_traces:
                self.traces["bubble"].append(self.bubble.trace())

    def finish(self, n: int, log_times: np.ndarray) -> dict[str, MethodResult]:
        results: dict[str, MethodResult] = {}
        if self.kalman is not None:
            gist = _stack(self.gist_rows, 18)
            if not self.online_gist and n:
                # The offline normalisation is the graph's scale too: compute it once.
                z = self.graph_vectors.get("gist")
                if z is None:
                    z = self.graph_vectors["gist"] = graph_vectors(gist)
                for i in range(n):
                    self.events["gist"] += self.kalman.update(i, int(log_times[i]), z[i])
                    if self.keep_traces:
                        self.traces["gist"].append(self.kalman.trace())
            self.events["gist"] += self.kalman.finish()
            results["gist"] = self._result("gist", gist, n, log_times)
        if self.bubble is not None:
            self.events["bubble"] += self.bubble.finish()
            bubble = _stack(self.bubble_rows, 700)
            results["bubble"] = self._result("bubble", bubble, n, log_times)
            if self.eta00_rows:
                results["bubble"].extras = {
                    "eta00": _stack(self.eta00_rows, 8),
                    "variance": _stack(self.variance_rows, 8),
                }
        return results

    def _result(
        self, name: str, descriptors: np.ndarray, n: int, log_times: np.ndarray
    ) -> MethodResult:
        normalised = self.graph_vectors.get(name)
        return method_result(
            name,
            descriptors,
            self.events[name],
            log_times,
            params=self.params,
            normalised=normalised,
            traces=self.traces[name],
        )


def method_result(
    name: str,
    descriptors: np.ndarray,
    events: list[Event],
    log_times: np.ndarray,
    *,
    params: Parameters,
    normalised: np.ndarray | None = None,
    traces: list[dict[str, Any]] | None = None,
) -> MethodResult:
    """Segments and place graph of one method's events.

    Parameters
    ----------
    name : str
    descriptors : (N, D) float32
        Raw descriptors.
    events : list of Event
        The detector's events.
    log_times : (N,) int64
    params : Parameters
        For the ``graph`` stage.
    normalised : (N, D) float64, optional
        :func:`graph_vectors` of ``descriptors`` when already computed.
    traces : list of dict, optional
        The detector's per-frame internals.
    """
    from topolog.places.graph import PlaceGraphBuilder, segments_from_events

    # Signatures are compared on the normalised scale (a distance of 1 = one robust std per
    # dimension), whatever normalisation the detector used.
    if normalised is None:
        normalised = graph_vectors(descriptors)
    builder = PlaceGraphBuilder(**params.kwargs("graph"))
    for segment in segments_from_events(events, log_times):
        builder.add_segment(segment, normalised[segment.start : segment.end + 1])
    graph = builder.graph
    return MethodResult(
        name=name,
        descriptors=descriptors,
        events=events,
        traces=traces or [],
        graph=graph,
        labels=np.asarray(graph.frame_labels(log_times.size), dtype=np.int64),
    )


def _detect_arrays(
    times: np.ndarray,
    *,
    gist: np.ndarray | None,
    bubble: np.ndarray | None,
    eta00: np.ndarray | None,
    variance: np.ndarray | None,
    params: Parameters,
    normalization: str,
    graph_inputs: dict[str, np.ndarray],
    cache: dict[Any, Any],
) -> dict[str, MethodResult]:
    """:func:`detect` without traces, through the whole-array forms of the detectors.

    They return exactly the online detectors' events (tested), at a fraction of the cost; what
    does not depend on the swept parameters (filter curves, chi-square distances, the causal
    normaliser's output) is kept in ``cache`` between calls.
    """
    import json

    from topolog.detectors import BubblePlaceDetector, CausalNormalizer, KalmanChangeDetector
    from topolog.detectors.arrays.bubble import bubble_distances, bubble_events
    from topolog.detectors.arrays.kalman import kalman_curves, kalman_events
    from topolog.detectors.arrays.normalized import causal_feed, normalized_kalman_events

    def key(*parts: Any) -> str:
        return json.dumps(parts, sort_keys=True, default=repr)

    results: dict[str, MethodResult] = {}
    if gist is not None:
        kalman_kwargs = params.kwargs("kalman")
        detector = KalmanChangeDetector(**kalman_kwargs)
        filter_key = {k: kalman_kwargs.get(k) for k in ("window", "process_std",
                                                        "measurement_std", "bands")}
        z = graph_inputs.get("gist", cache.get("gist:z"))
        if z is None:
            z = cache["gist:z"] = graph_vectors(gist)
        if normalization == "causal":
            normalizer_kwargs = params.kwargs("normalizer")
            feed = cache.get(key("feed", normalizer_kwargs))
            if feed is None:
                feed = causal_feed(CausalNormalizer(**normalizer_kwargs), gist, times)
                cache[key("feed", normalizer_kwargs)] = feed
            events = normalized_kalman_events(detector, feed)
        else:
            curves = cache.get(key("curves", filter_key))
            if curves is None:
                curves = cache[key("curves", filter_key)] = kalman_curves(detector, z)
            events = kalman_events(detector, z, times, curves=curves)
        results["gist"] = method_result("gist", gist, events, times, params=params, normalised=z)
    if bubble is not None:
        distances = cache.get("bubble:distances")
        if distances is None:
            distances = cache["bubble:distances"] = bubble_distances(bubble)
        events = bubble_events(
            BubblePlaceDetector(**params.kwargs("bubble_detector")),
            bubble,
            times,
            eta00=eta00,
            variance=variance,
            distances=distances,
        )
        scaled = graph_inputs.get("bubble", cache.get("bubble:scaled"))
        if scaled is None:
            scaled = cache["bubble:scaled"] = graph_vectors(bubble)
        results["bubble"] = method_result(
            "bubble", bubble, events, times, params=params, normalised=scaled
        )
        if eta00 is not None and variance is not None:
            results["bubble"].extras = {"eta00": eta00, "variance": variance}
    return results


def _counters(recording: Any) -> dict[str, int]:
    """The reader's integer counters (messages read, frames decoded/skipped, depth unmatched)."""
    stats = getattr(recording, "stats", None)
    if stats is None:
        return {}
    out = {k: v for k, v in vars(stats).items() if isinstance(v, int) and not isinstance(v, bool)}
    out["corrupt_chunks"] = len(getattr(stats, "corrupt_chunks", []))
    return out


def graph_vectors(descriptors: np.ndarray) -> np.ndarray:
    """The descriptors on the scale the place graph compares signatures on.

    Parameters
    ----------
    descriptors : (N, D) float32
        Raw descriptors of a stream.

    Returns
    -------
    (N, D) float64
        Log + robust z-score per dimension over the stream (a distance of 1 is one robust standard
        deviation per dimension), whatever normalisation the detector used. Independent of every
        detector parameter, so a sweep computes it once.
    """
    from topolog.detectors import OfflineNormalizer

    if descriptors.shape[0] == 0:
        return descriptors.astype(np.float64)
    return OfflineNormalizer().fit_transform(descriptors)


def _stack(rows: list[np.ndarray], dim: int) -> np.ndarray:
    if not rows:
        return np.zeros((0, dim), dtype=np.float32)
    return np.vstack(rows).astype(np.float32, copy=False)
