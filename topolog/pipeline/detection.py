"""The detection stage: detectors and the place graph, fed one frame at a time or from arrays.

Offline and simulated real-time runs use the same online detectors; :func:`detect` runs this stage
on descriptors computed earlier (a sweep, ``evaluate`` of an annotated log).

The detectors take vectors whatever made them; what they must know of the pipeline's descriptors
(the frequency band of each GIST value, the names of the bubble features) is passed here, at
construction (:func:`kalman_kwargs`, :func:`bubble_detector_kwargs`, :func:`meanshift_kwargs`).
The constructor keywords ``bands`` and ``feature_names`` keep their default None in the parameters
a run records, so a recorded ``null`` means "the descriptor's own"; a value a user sets is passed
unchanged. The GIST reference scale of the ``place`` method's detector is a pipeline default
(:data:`topolog.pipeline.params.PIPELINE_DEFAULTS`), so a run records its value.

The ``place`` method gets the same raw GIST vector as ``gist`` (computed once per frame). Its
detector needs no normalisation fitted to the log, so it runs frame by frame in both modes, and the
offline and the real-time (causal) runs are the same computation.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence
from typing import Any, overload

import numpy as np

from topolog.detectors.events import Event, EventLog
from topolog.pipeline.online_places import OnlineKeyframePlaces, OnlinePlaces
from topolog.pipeline.params import Parameters
from topolog.pipeline.results import MethodResult
from topolog.pipeline.spilled import (
    Rows,
    RowWriter,
    SpilledRows,
    TraceList,
    iter_rows,
    mapped_rows,
    normalized_rows,
)
from topolog.places.graph import PlaceGraph


def kalman_kwargs(params: Parameters) -> dict[str, Any]:
    """Return the keyword arguments of the GIST method's Kalman change-point detector.

    They are the ``kalman`` stage parameters of ``params``, with ``bands`` the GIST bands unless set
    (:data:`topolog.descriptors.GIST_DIMENSION_BANDS`), for a
    :class:`~topolog.detectors.KalmanChangeDetector`.
    """
    from topolog.descriptors import GIST_DIMENSION_BANDS

    kwargs = params.kwargs("kalman")
    if kwargs.get("bands") is None:
        kwargs["bands"] = GIST_DIMENSION_BANDS
    return kwargs


def bubble_detector_kwargs(params: Parameters) -> dict[str, Any]:
    """Return the keyword arguments of the bubble method's place detector.

    They are the ``bubble_detector`` stage parameters of ``params``, with ``feature_names`` the
    bubble descriptor's features unless set (:data:`topolog.descriptors.bubble.FEATURE_NAMES`), for
    a :class:`~topolog.detectors.BubblePlaceDetector`.
    """
    from topolog.descriptors.bubble import FEATURE_NAMES

    kwargs = params.kwargs("bubble_detector")
    if kwargs.get("feature_names") is None:
        kwargs["feature_names"] = FEATURE_NAMES
    return kwargs


def meanshift_kwargs(params: Parameters) -> dict[str, Any]:
    """Return the keyword arguments of the ``place`` method's mean-shift detector.

    They are the ``place`` stage parameters of ``params`` (``reference_scale``: the GIST
    reference scale, a pipeline default), with ``bands`` the GIST bands unless set, for a
    :class:`~topolog.detectors.MeanShiftPlaceDetector`.
    """
    from topolog.descriptors import GIST_DIMENSION_BANDS

    kwargs = params.kwargs("place")
    if kwargs.get("bands") is None:
        kwargs["bands"] = GIST_DIMENSION_BANDS
    return kwargs


def detect(
    log_times: np.ndarray,
    *,
    gist: np.ndarray | None = None,
    bubble: np.ndarray | None = None,
    place: np.ndarray | None = None,
    eta00: np.ndarray | None = None,
    variance: np.ndarray | None = None,
    params: Parameters | None = None,
    normalization: str = "offline",
    keep_traces: bool = True,
    graph_inputs: dict[str, Rows] | None = None,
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
    place : (N, 18) float32, optional
        Raw GIST descriptors for the ``place`` method (runs it when given; usually the same
        array as ``gist``).
    eta00, variance : (N, 8) float32, optional
        ... with the per-feature mean deformation and surface variance.
    params : Parameters, optional
    normalization : {"offline", "causal"}
    keep_traces : bool
        Keep every frame's detector internals (for writing them); a sweep does not need them.
    graph_inputs : dict of str to (N, D) float64 rows, optional
        :func:`graph_vectors` of each method's descriptors, when already computed (a sweep passes
        them to avoid refitting for every setting). Read whole into memory.
    cache : dict, optional
        With ``keep_traces=False``: a dict kept between calls on the same descriptors, holding
        what does not depend on the detector parameters (a sweep passes one).

    Returns
    -------
    dict of str to MethodResult
        The same events whatever ``keep_traces`` is: without traces the whole-array forms of the
        detectors run instead of the frame-by-frame ones (:mod:`topolog.detectors.arrays.kalman`,
        :mod:`~topolog.detectors.arrays.bubble`), which are tested to return identical events.
        The ``place`` method's detector has no separate whole-array form: it keeps no state that
        grows and fits nothing to the log, so it is fed frame by frame either way.
    """
    params = params or Parameters()
    times = np.asarray(log_times, dtype=np.int64)
    if not keep_traces:
        return _detect_arrays(
            times,
            gist=gist,
            bubble=bubble,
            place=place,
            eta00=eta00,
            variance=variance,
            params=params,
            normalization=normalization,
            graph_inputs={k: np.asarray(v) for k, v in (graph_inputs or {}).items()},
            cache={} if cache is None else cache,
        )
    methods = [
        name
        for name, arr in (("gist", gist), ("bubble", bubble), ("place", place))
        if arr is not None
    ]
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
            place=None if place is None else place[i],
        )
    return detectors.finish(times.size, times)


#: Rows up to which the offline Kalman detector runs in its whole-array form. Its temporary
#: arrays (k, the open peaks and the gains of every row) reach 7.5 MB at 8192 rows and 10.7 MB
#: at 14k, against 1.6 MB frame by frame (tracemalloc, traces included), so beyond this the
#: frame-by-frame form keeps a long log's memory flat: about what the spill budgets of the
#: per-frame containers allow together.
ARRAY_FORM_ROWS = 8192


class Detectors:
    """The online detectors of a run, fed one frame at a time.

    Offline normalisation needs the whole GIST sequence, so in that mode the Kalman detector is fed
    at :meth:`finish` (in its whole-array form, which returns the same events and traces); the
    causal mode feeds it frame by frame through a
    :class:`~topolog.detectors.NormalizedDetector`. Either way it is the same online detector. The
    ``place`` method's detector is fed frame by frame in both modes.

    With ``online_places`` (a real-time run) each method's place graph is built as its segments
    close (:class:`~topolog.pipeline.online_places.OnlinePlaces`, in :attr:`places`; for gist and
    bubble only with causal normalisation), so a frame's place is known, for good, while the run
    goes on; otherwise the graph is built at :meth:`finish` on the whole stream's scale. The
    ``place`` method's graph is on a fixed scale, so its causal graph equals the offline one.
    """

    def __init__(
        self,
        methods: Sequence[str],
        params: Parameters,
        normalization: str,
        *,
        keep_traces: bool = True,
        graph_vectors: dict[str, Rows] | None = None,
        online_places: bool = False,
    ) -> None:
        from topolog.descriptors.bubble import FEATURE_NAMES
        from topolog.descriptors.gist import GIST_DIMENSION
        from topolog.detectors import (
            BubblePlaceDetector,
            CausalNormalizer,
            KalmanChangeDetector,
            MeanShiftPlaceDetector,
            NormalizedDetector,
        )
        from topolog.pipeline.options import BUBBLE_DIM

        self.params = params
        self.keep_traces = keep_traces
        self.graph_vectors: dict[str, Rows] = dict(graph_vectors or {})
        # Per-frame values: in memory while small, then on disk (topolog.pipeline.spilled).
        self.gist_rows = RowWriter(GIST_DIMENSION)
        self.bubble_rows = RowWriter(BUBBLE_DIM)
        self.eta00_rows = RowWriter(len(FEATURE_NAMES))
        self.variance_rows = RowWriter(len(FEATURE_NAMES))
        self.events: dict[str, EventLog] = {m: EventLog() for m in methods}
        self.traces: dict[str, TraceList] = {m: TraceList() for m in methods}
        self.kalman: KalmanChangeDetector | NormalizedDetector | None = None
        self.online_gist = False
        if "gist" in methods:
            self.kalman = KalmanChangeDetector(**kalman_kwargs(params))
            if normalization == "causal":
                self.kalman = NormalizedDetector(
                    self.kalman, CausalNormalizer(**params.kwargs("normalizer"))
                )
                self.online_gist = True
        self.bubble = (
            BubblePlaceDetector(**bubble_detector_kwargs(params)) if "bubble" in methods else None
        )
        self.meanshift = (
            MeanShiftPlaceDetector(**meanshift_kwargs(params)) if "place" in methods else None
        )
        self.place_rows = RowWriter(GIST_DIMENSION)
        #: Each method's causal place graph (``online_places``; needs causal normalisation).
        self.places: dict[str, OnlinePlaces] = {}
        if online_places and (self.kalman is None or self.online_gist):
            from topolog.places.graph import PlaceGraphBuilder

            self.places = {m: OnlinePlaces(PlaceGraphBuilder(**params.kwargs("graph")))
                           for m in methods if m != "place"}
        if online_places and self.meanshift is not None:
            from topolog.places.keyframes import KeyframeGraphBuilder

            self.places["place"] = OnlineKeyframePlaces(
                KeyframeGraphBuilder(**params.kwargs("keyframe_graph")),
                params.kwargs("place")["reference_scale"],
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
        place: np.ndarray | None = None,
    ) -> None:
        """Feed one frame (its position in the stream, log time, and each method's values).

        Parameters
        ----------
        position : int
            Position of the frame in the stream.
        log_time : int
            Log time, ns.
        gist : (18,) float32, optional
            The frame's GIST (kept; fed now only with causal normalisation).
        bubble : (D,) float32, optional
            The frame's bubble invariants.
        eta00, variance : (8,) float32, optional
            The bubble features' mean deformations and variances, for the informativeness check.
        place : (18,) float32, optional
            The frame's GIST, for the ``place`` method (the same vector as ``gist``).
        """
        if self.kalman is not None and gist is not None:
            self.gist_rows.append(gist)
            if self.online_gist:
                new = self.kalman.update(position, log_time, gist)
                self.events["gist"] += new
                if self.keep_traces:
                    self.traces["gist"].append(self.kalman.trace())
                if "gist" in self.places:
                    self.places["gist"].update(position, log_time, gist, new)
        if self.bubble is not None and bubble is not None:
            self.bubble_rows.append(bubble)
            if eta00 is not None and variance is not None:
                self.eta00_rows.append(eta00)
                self.variance_rows.append(variance)
            new = self.bubble.update(position, log_time, bubble, eta00=eta00, variance=variance)
            self.events["bubble"] += new
            if self.keep_traces:
                self.traces["bubble"].append(self.bubble.trace())
            if "bubble" in self.places:
                self.places["bubble"].update(position, log_time, bubble, new)
        if self.meanshift is not None and place is not None:
            self.place_rows.append(place)
            new = self.meanshift.update(position, log_time, place)
            self.events["place"] += new
            if "place" in self.places:
                self.places["place"].update(position, log_time, place, new)
            if self.keep_traces:
                self._keep_place_values()

    def _keep_place_values(self) -> None:
        """Append the statistics the mean-shift detector computed at its last call to its traces.

        The detector computes each boundary's statistic once, about ``window_s`` after it, in
        stream order, so the traces are written in order: ``{}`` for the positions before it
        that have none, then its statistic and bar.
        """
        assert self.meanshift is not None
        traces = self.traces["place"]
        for position, statistic, bar in self.meanshift.last_statistics:
            if position < len(traces):
                continue  # (never happens: each boundary is decided once, in order)
            _pad_traces(traces, position)
            traces.append({"median_shift": statistic, "median_shift_bar": bar})

    def finish(self, n: int, log_times: np.ndarray) -> dict[str, MethodResult]:
        """End the stream: finish every detector and build each method's result.

        With offline normalisation the Kalman detector is fed the whole GIST sequence here.

        Parameters
        ----------
        n : int
            Frames fed (positions ``0 .. n - 1``).
        log_times : (n,) int64
            Log time of each position, ns.

        Returns
        -------
        dict of str to MethodResult
            By method name (``gist``, ``bubble``, ``place``).
        """
        results: dict[str, MethodResult] = {}
        if self.kalman is not None:
            gist = self.gist_rows.finish()
            if not self.online_gist and n:
                # The offline normalisation is the graph's scale too: compute it once.
                z = self.graph_vectors.get("gist")
                if z is None:
                    z = self.graph_vectors["gist"] = graph_vectors(gist)
                self._feed_kalman(z, n, log_times)
            last = self.kalman.finish()
            self.events["gist"] += last
            if "gist" in self.places:
                self.places["gist"].finish(last)
            results["gist"] = self._result("gist", gist, n, log_times)
        if self.bubble is not None:
            last = self.bubble.finish()
            self.events["bubble"] += last
            if "bubble" in self.places:
                self.places["bubble"].finish(last)
            bubble = self.bubble_rows.finish()
            results["bubble"] = self._result("bubble", bubble, n, log_times)
            if len(self.eta00_rows):
                results["bubble"].extras = {
                    "eta00": self.eta00_rows.finish(),
                    "variance": self.variance_rows.finish(),
                }
        if self.meanshift is not None:
            last = self.meanshift.finish()
            self.events["place"] += last
            if "place" in self.places:
                self.places["place"].finish(last)
            if self.keep_traces:
                self._keep_place_values()
                _pad_traces(self.traces["place"], n)
            results["place"] = self._result("place", self.place_rows.finish(), n, log_times)
            span = (int(log_times[n - 1]) - int(log_times[0])) / 1e9 if n else 0.0
            if n >= 2 and not self.meanshift.boundaries_judged and (
                    span < 2 * self.meanshift.window_s):
                results["place"].notes.append(
                    f"no boundary judged: the frames span {span:.1f} s and both windows of "
                    f"{self.meanshift.window_s:g} s must lie within the log (lower "
                    "place.window_s for logs this short)"
                )
        return results

    def _feed_kalman(self, z: Rows, n: int, log_times: np.ndarray) -> None:
        """Run the offline Kalman detector over the normalised GIST ``z : (n, 18)``.

        Up to :data:`ARRAY_FORM_ROWS` rows in memory, through its whole-array form (the same
        events and traces, tested, at a seventh of the per-frame cost: this runs after the last
        frame, while nothing else does); longer or spilled descriptors frame by frame, a block
        in memory at a time.
        """
        from topolog.detectors import KalmanChangeDetector
        from topolog.detectors.arrays.kalman import kalman_events, kalman_events_with_traces

        kalman = self.kalman
        assert isinstance(kalman, KalmanChangeDetector)  # offline: not normalised as it goes
        if isinstance(z, np.ndarray) and n <= ARRAY_FORM_ROWS:
            if not self.keep_traces:
                self.events["gist"] += kalman_events(kalman, z[:n], log_times[:n])
                return
            events, traces = kalman_events_with_traces(kalman, z[:n], log_times[:n])
            self.events["gist"] += events
            for trace in traces:
                self.traces["gist"].append(trace)
            return
        for i, row in enumerate(iter_rows(z)):
            if i >= n:
                break
            self.events["gist"] += kalman.update(i, int(log_times[i]), row)
            if self.keep_traces:
                self.traces["gist"].append(kalman.trace())

    def _result(self, name: str, descriptors: Rows, n: int, log_times: np.ndarray) -> MethodResult:
        normalized = self.graph_vectors.get(name)
        return method_result(
            name,
            descriptors,
            self.events[name],
            log_times,
            params=self.params,
            normalized=normalized,
            traces=self.traces[name],
            graph=self.places[name].graph if name in self.places else None,
        )


def method_result(
    name: str,
    descriptors: Rows,
    events: Iterable[Event],
    log_times: np.ndarray,
    *,
    params: Parameters,
    normalized: Rows | None = None,
    traces: Sequence[dict[str, Any]] | None = None,
    graph: PlaceGraph | None = None,
) -> MethodResult:
    """Segments and place graph of one method's events.

    Parameters
    ----------
    name : str
    descriptors : (N, D) float32 array or SpilledRows
        Raw descriptors.
    events : iterable of Event
        The detector's events (kept as an :class:`~topolog.detectors.events.EventLog`).
    log_times : (N,) int64
    params : Parameters
        For the ``graph`` stage.
    normalized : (N, D) float64 array or SpilledRows, optional
        :func:`graph_vectors` of ``descriptors`` when already computed.
    traces : sequence of dict, optional
        The detector's per-frame internals.
    graph : PlaceGraph, optional
        The graph when already built (a causal run's
        :class:`~topolog.pipeline.online_places.OnlinePlaces`).
    """
    from topolog.pipeline.segments import add_segments
    from topolog.places.graph import PlaceGraphBuilder, segments_from_events

    if not isinstance(events, EventLog):
        events = EventLog(events)  # read twice below (segments, then the result)
    if graph is None and name == "place":
        graph = keyframe_graph(descriptors, events, log_times, params)
    elif graph is None:
        # Signatures are compared on the normalised scale (a distance of 1 = one robust std per
        # dimension), whatever normalisation the detector used.
        if normalized is None:
            normalized = graph_vectors(descriptors)
        builder = PlaceGraphBuilder(**params.kwargs("graph"))
        # (a long segment on disk is summarised from disk, not read whole: the same graph)
        add_segments(builder, segments_from_events(events, log_times), normalized)
        graph = builder.graph
    return MethodResult(
        name=name,
        descriptors=descriptors,
        events=events,
        traces=traces or [],
        graph=graph,
        labels=np.asarray(graph.frame_labels(log_times.size), dtype=np.int64),
    )


def keyframe_graph(
    gist: Rows, events: Iterable[Event], log_times: np.ndarray, params: Parameters
) -> PlaceGraph:
    """Build the ``place`` method's graph: keyframe places on the detector's reference scale.

    Parameters
    ----------
    gist : (N, 18) float32 array or SpilledRows
        Raw GIST of every frame.
    events : iterable of Event
        The mean-shift detector's events (its change points cut the stream).
    log_times : (N,) int64
    params : Parameters
        ``place.reference_scale`` and the ``keyframe_graph`` stage.

    Returns
    -------
    PlaceGraph
        The same whether ``gist`` is in memory or on disk (a long segment on disk is read a
        block at a time: :func:`~topolog.pipeline.segments.add_keyframe_segments`).
    """
    from topolog.detectors.meanshift import reference_units
    from topolog.pipeline.segments import add_keyframe_segments
    from topolog.places.graph import segments_from_events
    from topolog.places.keyframes import KeyframeGraphBuilder

    scale = params.kwargs("place").get("reference_scale")
    builder = KeyframeGraphBuilder(**params.kwargs("keyframe_graph"))
    if gist.shape[0] == 0 or scale is None:
        return builder.graph
    z = mapped_rows(gist, functools.partial(reference_units, reference_scale=scale))
    add_keyframe_segments(builder, segments_from_events(events, log_times), z, log_times)
    return builder.graph


def _detect_arrays(
    times: np.ndarray,
    *,
    gist: np.ndarray | None,
    bubble: np.ndarray | None,
    place: np.ndarray | None,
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
        kalman = kalman_kwargs(params)
        detector = KalmanChangeDetector(**kalman)
        filter_key = {
            k: kalman.get(k) for k in ("window", "process_std", "measurement_std", "bands")
        }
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
        results["gist"] = method_result("gist", gist, events, times, params=params, normalized=z)
    if bubble is not None:
        distances = cache.get("bubble:distances")
        if distances is None:
            distances = cache["bubble:distances"] = bubble_distances(bubble)
        events = bubble_events(
            BubblePlaceDetector(**bubble_detector_kwargs(params)),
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
            "bubble", bubble, events, times, params=params, normalized=scaled
        )
        if eta00 is not None and variance is not None:
            results["bubble"].extras = {"eta00": eta00, "variance": variance}
    if place is not None:
        from topolog.detectors import MeanShiftPlaceDetector, run_detector

        shifts = run_detector(MeanShiftPlaceDetector(**meanshift_kwargs(params)), place, times)
        results["place"] = method_result("place", place, shifts, times, params=params)
    return results


@overload
def graph_vectors(descriptors: np.ndarray) -> np.ndarray: ...
@overload
def graph_vectors(descriptors: SpilledRows) -> SpilledRows: ...
@overload
def graph_vectors(descriptors: Rows) -> Rows: ...
def graph_vectors(descriptors: Rows) -> Rows:
    """Put the descriptors on the scale the place graph compares signatures on.

    Parameters
    ----------
    descriptors : (N, D) float32 array or SpilledRows
        Raw descriptors of a stream.

    Returns
    -------
    (N, D) float64 array, or SpilledRows for spilled descriptors
        Log + robust z-score per dimension over the stream (a distance of 1 is one robust standard
        deviation per dimension), whatever normalisation the detector used. Independent of every
        detector parameter, so a sweep computes it once. Spilled descriptors are normalised a
        block at a time (:func:`~topolog.pipeline.spilled.normalized_rows`), to the same values.
    """
    from topolog.detectors import OfflineNormalizer

    if isinstance(descriptors, SpilledRows):
        return normalized_rows(descriptors, OfflineNormalizer())
    if descriptors.shape[0] == 0:
        return descriptors.astype(np.float64)
    return OfflineNormalizer().fit_transform(descriptors)


def _pad_traces(traces: TraceList, n: int) -> None:
    """Append empty traces until ``traces`` holds ``n`` (positions without a value)."""
    while len(traces) < n:
        traces.append({})
