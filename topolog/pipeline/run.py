"""Run one camera stream through recording -> descriptors -> detectors -> places.

One code path serves the CLI, batch jobs and tests. Offline and simulated real-time runs use the
same online detectors: offline feeds every frame as fast as possible (and may normalise the GIST
signal over the whole sequence first, since it has it); real time releases frames at their log-time
pace, uses the causal normaliser, and measures per-frame latency. The ``place`` method's detector
normalises nothing, so it computes the same thing in both.
"""

from __future__ import annotations

import functools
import logging
import time
from array import array
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np

from topolog.errors import DescriptorError
from topolog.pipeline.detection import Detectors
from topolog.pipeline.options import DESCRIPTOR_OF, PipelineOptions, RunSpec, choose_methods
from topolog.pipeline.results import RealtimeReport, StreamResult
from topolog.recording.frames import Frame, StreamInfo
from topolog.recording.stats import SkippedFrame

if TYPE_CHECKING:
    from topolog.descriptors.bubble import BubbleResult, BubbleSpace
    from topolog.descriptors.gist import PanoramicGist
    from topolog.recording import Recording

log = logging.getLogger(__name__)
_T = TypeVar("_T")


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
    """Return the decode reduction factor: ``options.reduce`` when set, else the largest that fits.

    That is the largest of 1, 2, 4 and 8 that keeps the image at least the working size (1 when the
    stream's size is unknown).
    """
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
    frame: Frame, *, gist: PanoramicGist | None = None, bubble: BubbleSpace | None = None
) -> tuple[np.ndarray | None, BubbleResult | None]:
    """``(GIST vector or None, BubbleResult or None)`` of one frame.

    The descriptors take arrays, not frames; this is where a frame becomes them. GIST gets the
    frame's gray image (:attr:`Frame.gray`: the luma decode when there is one, so at a reduced size,
    else the gray image or the luma of the colour one), with the full image's shape for the 2:1
    panorama test; bubble space gets the image and its paired depth. Both get the camera model. A
    descriptor's error describes the image; it is raised again here naming the topic and frame, and
    a paired depth that bubble space could not use is reported here (it says so in
    ``depth_used``).
    """
    try:
        vector = (
            gist.compute(frame.gray, camera=frame.camera, image_shape=frame.image.shape)
            if gist is not None
            else None
        )
        result = (
            bubble.compute_result(frame.image, frame.depth, frame.camera)
            if bubble is not None
            else None
        )
    except DescriptorError as error:
        raise DescriptorError(
            f"{frame.topic} frame {frame.index}: {error.message}", error.path
        ) from error
    if result is not None and frame.depth is not None and not result.depth_used:
        log.warning(
            "%s frame %d: depth of shape %s ignored", frame.topic, frame.index, frame.depth.shape
        )
    return vector, result


def _with_descriptors(
    source: Iterator[tuple[Frame, float | None]],
    ahead: Iterator[tuple[Frame, _T]] | None,
    compute: Callable[[Frame], _T],
) -> Iterator[tuple[Frame, float | None, _T]]:
    """Yield ``(frame, release time, compute(frame))``, from the pool when there is one.

    Without a pool the value is computed here (real time: the computation then counts in the
    frame's latency); with one the release time is None.
    """
    if ahead is None:
        for frame, release in source:
            yield frame, release, compute(frame)
    else:
        for frame, computed in ahead:
            yield frame, None, computed


def _computed_ahead(
    frames: Iterator[Frame], compute: Callable[[Frame], _T], workers: int
) -> Iterator[tuple[Frame, _T]]:
    """Yield ``(frame, compute(frame))`` in stream order, computed ahead in a thread pool.

    Up to ``4 * workers`` frames are computed ahead.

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


class StreamObserver(Protocol):
    """Watches a real-time run frame by frame (``run_stream(observer=)``; e.g. a live publisher).

    The run calls :meth:`start` once, then takes its frames from :meth:`paced`, calls :meth:`frame`
    after each frame's detection, and :meth:`finish` with the result.
    """

    def start(
        self, info: StreamInfo, methods: Sequence[str], detectors: Detectors, reduce: int,
        skipped: Sequence[SkippedFrame] = (),
    ) -> None:
        """Begin a stream.

        ``detectors`` are those the run feeds (read them after each frame); a frame's full height
        is its image's times ``reduce``; ``skipped`` is the reader's list of the frames that failed
        to decode, which grows as the run reads.
        """

    def paced(
        self, frames: Iterator[Frame], speed: float, report: dict[str, Any], max_gap_s: float
    ) -> Iterator[tuple[Frame, float]]:
        """Release the frames at their pace, as :func:`_paced` does (same ``report`` keys)."""
        ...

    def frame(
        self, position: int, frame: Frame, gist: np.ndarray | None, bubble: BubbleResult | None
    ) -> None:
        """One frame went through the detectors (``gist``: its vector; ``bubble``: its result)."""

    def finish(self, result: StreamResult) -> None:
        """End the stream; ``result`` is what the run returns."""


class PaceClock:
    """When each frame of a real-time run is due, on the perf clock, with long gaps cut.

    A gap between two frames that would take more than ``max_gap_s`` wall seconds is cut to it
    (a 10-year gap at ``--speed 1000`` would otherwise wait 3.65 days); :attr:`gaps_cut` counts
    them and :attr:`skipped_ns` is the log time skipped.

    Parameters
    ----------
    speed : float
        Log seconds per wall second.
    max_gap_s : float
        Longest wall-time wait between two frames.
    """

    def __init__(self, speed: float, max_gap_s: float = 5.0) -> None:
        self.speed = speed
        self.longest_ns = max_gap_s * speed * 1e9  # log time of the longest wait
        self.gaps_cut = 0
        self.skipped_ns = 0
        self._start: float | None = None
        self._first_ns = self._previous_ns = 0

    def due(self, log_time: int, now: float) -> float:
        """Return when the frame at ``log_time`` is due; the first frame is due at ``now``."""
        if self._start is None:
            self._start, self._first_ns = now, log_time
            self._previous_ns = log_time
        gap_ns = log_time - self._previous_ns
        if gap_ns > self.longest_ns:
            self.skipped_ns += gap_ns - int(self.longest_ns)
            self.gaps_cut += 1
        self._previous_ns = log_time
        return self._start + (log_time - self._first_ns - self.skipped_ns) / 1e9 / self.speed


def _paced(
    frames: Iterator[Frame], speed: float, report: dict[str, Any], max_gap_s: float = 5.0
) -> Iterator[tuple[Frame, float]]:
    """Release frames at their log-time pace; yields (frame, release time on the perf clock).

    Long gaps are cut as :class:`PaceClock` says (``report["gaps_cut"]``, and the log time skipped
    in ``report["gap_skipped_ns"]``).
    """
    clock = PaceClock(speed, max_gap_s)
    report.setdefault("gaps_cut", 0)
    while True:
        t0 = time.perf_counter()
        try:
            frame = next(frames)
        except StopIteration:
            report["gap_skipped_ns"] = clock.skipped_ns
            return
        decode_s = time.perf_counter() - t0
        release = clock.due(frame.log_time, t0)
        report["gaps_cut"] = clock.gaps_cut
        wait = release - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        report["decode_s"] = decode_s
        report["released_at"] = time.perf_counter()
        yield frame, release


def run_stream(
    recording: Recording,
    info: StreamInfo,
    spec: RunSpec | None = None,
    *,
    methods: Sequence[str] | None = None,
    on_frame: Callable[[int, int], None] | None = None,
    observer: StreamObserver | None = None,
) -> StreamResult:
    """Run the spec's methods over one camera stream.

    Parameters
    ----------
    recording : Recording
        An open recording (:func:`topolog.recording.open_recording`).
    info : StreamInfo
        The camera stream to process.
    spec : RunSpec, optional
        What to compute (methods, parameters, depth pairing, real time); the defaults when None.
    methods : sequence of {"gist", "bubble", "place"}, optional
        The methods to run on this stream, when already chosen (:func:`choose_methods`);
        default: those ``spec.method`` names.
    on_frame : callable(log_time_ns, n_frames), optional
        Called after each frame (progress).
    observer : StreamObserver, optional
        With ``spec.realtime``: paces the frames and sees each one as it is detected (the live
        publisher); the places are then built causally, while the run goes on.

    Returns
    -------
    StreamResult
    """
    from topolog.descriptors import BubbleSpace, PanoramicGist

    _single_threaded_opencv()

    spec = spec or RunSpec()
    if methods is None:
        methods, _ = choose_methods(info, spec.method)
    params, realtime, speed, depth = spec.parameters, spec.realtime, spec.speed, spec.depth
    options = PipelineOptions(**params.kwargs("pipeline"))
    normalization = options.normalization
    # one GIST per frame, for both of the methods that read it
    uses_gist = any(DESCRIPTOR_OF[m] == "gist" for m in methods)
    gist = PanoramicGist(**params.kwargs("gist")) if uses_gist else None
    bubble = BubbleSpace(**params.kwargs("bubble")) if "bubble" in methods else None
    # GIST reads a reduced decode; bubble space, when it runs too, the full-resolution one
    gist_reduce = _reduce_factor(info, options, gist.size) if gist is not None else 0
    reduce = gist_reduce or 1
    if bubble is not None:
        reduce = 1 if options.reduce == 0 else options.reduce  # bubble works on full-res depth

    # A real-time run builds its places as they close: what a live viewer sees is what is written.
    detectors = Detectors(methods, params, normalization, online_places=realtime)
    # 8 bytes per value (a list of ints would cost ~36): these stay in memory, ~40 B per frame
    frame_indices = array("q")
    log_times = array("q")
    stamps = array("q")
    sizes = array("i")  # (height, width) pairs, flattened
    used_depth = False

    started = time.perf_counter()
    before = _counters(recording)
    workers = 0 if realtime else options.decode_workers
    frames = recording.frames(
        info.topic,
        # a depth-only camera carries its own depth; bubble space reads it without pairing
        depth=depth if bubble is not None and not info.is_depth else None,
        depth_tolerance_ns=int(options.depth_tolerance_ms * 1e6),
        workers=workers,
        reduce=reduce,
        # GIST alone needs only luma: a JPEG decodes straight to gray in half the time. With
        # bubble space too, the luma is decoded separately the same way, so that the GIST of a
        # frame does not depend on which other methods run.
        gray=bubble is None,
        luma_reduce=gist_reduce,
    )
    pace: dict[str, Any] = {}
    if observer is not None and not realtime:
        raise ValueError("an observer watches a real-time run (spec.realtime)")
    if observer is not None:
        observer.start(info, methods, detectors, reduce, recording.stats.skipped_frames)
    pacer = _paced if observer is None else observer.paced
    source: Iterator[tuple[Frame, float | None]] = (
        pacer(frames, speed, pace, options.max_gap_s) if realtime else ((f, None) for f in frames)
    )
    compute = functools.partial(_descriptors_of, gist=gist, bubble=bubble)
    # Offline: descriptors computed in a pool, overlapped with decoding and detection (workers is
    # 0 in real time, where each frame's processing must count in its own latency).
    ahead = _computed_ahead(frames, compute, workers) if workers > 0 else None
    latencies = array("q")  # ns, 8 bytes a frame
    busy = 0
    busy_until = 0.0
    for frame, release, (gist_vector, bubble_result) in _with_descriptors(source, ahead, compute):
        position = len(log_times)
        frame_indices.append(frame.index)
        log_times.append(frame.log_time)
        stamps.append(frame.stamp)
        sizes.extend((frame.image.shape[0] * reduce, frame.image.shape[1] * reduce))
        if bubble_result is not None and frame.depth is not None:
            used_depth = True
        detectors.update(
            position,
            frame.log_time,
            gist=gist_vector,
            bubble=None if bubble_result is None else bubble_result.invariants,
            eta00=None if bubble_result is None else bubble_result.eta00,
            variance=None if bubble_result is None else bubble_result.variance,
            place=gist_vector,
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
        if observer is not None:
            observer.frame(position, frame, gist_vector, bubble_result)
        if on_frame is not None:
            on_frame(frame.log_time, position + 1)
    n = len(log_times)
    times = np.array(log_times, dtype=np.int64)
    results = detectors.finish(n, times)
    if "bubble" in results and not used_depth:
        results["bubble"].notes.append(
            "no depth paired: bubble space used the visual features only"
        )
    after = _counters(recording)
    stats = {key: after[key] - before.get(key, 0) for key in after}
    result = StreamResult(
        topic=info.topic,
        info=info,
        frame_indices=np.array(frame_indices, dtype=np.int64),
        log_times=times,
        stamps=np.array(stamps, dtype=np.int64),
        image_sizes=np.array(sizes, dtype=np.int32).reshape(-1, 2),
        methods=results,
        stats=stats,
        realtime=RealtimeReport(
            np.asarray(latencies, dtype=np.int64),
            busy,
            speed,
            gaps_cut=int(pace.get("gaps_cut", 0)),
            gap_time_skipped_s=pace.get("gap_skipped_ns", 0) / 1e9,
        )
        if realtime
        else None,
        wall_seconds=time.perf_counter() - started,
        primary_method=options.primary,
    )
    if observer is not None:
        observer.finish(result)
    return result


def _counters(recording: Recording) -> dict[str, int]:
    """Return the reader's integer counters, with ``corrupt_chunks`` as a count of chunks."""
    stats = recording.stats
    out = {k: v for k, v in vars(stats).items() if isinstance(v, int) and not isinstance(v, bool)}
    out["corrupt_chunks"] = len(stats.corrupt_chunks)
    return out
