"""The detection stage: detectors and the place graph, fed one frame at a time or from arrays.

Offline and simulated real-time runs use the same online detectors; :func:`detect` runs this stage
on descriptors computed earlier (a sweep, ``evaluate`` of an annotated log).

The detectors take vectors whatever made them; what they must know of the pipeline's descriptors
(the frequency band of each GIST value, the names of the bubble features) is passed here, at
construction (:func:`kalman_kwargs`, :func:`bubble_detector_kwargs`). The constructor keywords
``bands`` and ``feature_names`` keep their default None in the parameters a run records, so a
recorded ``null`` means "the descriptor's own"; a value a user sets is passed unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, overload

import numpy as np

from topolog.detectors.events import Event
from topolog.pipeline.params import Parameters
from topolog.pipeline.results import MethodResult
from topolog.pipeline.spilled import (
    Rows,
    RowWriter,
    SpilledRows,
    TraceList,
    iter_rows,
    normalized_rows,
)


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
            graph_inputs={k: np.asarray(v) for k, v in (graph_inputs or {}).items()},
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
        graph_vectors: dict[str, Rows] | None = None,
    ) -> None:
        from topolog.detectors import (
            BubblePlaceDetector,
            CausalNormalizer,
            KalmanChangeDetector,
            NormalizedDetector,
        )

        self.params = params
        self.keep_traces = keep_traces
        self.graph_vectors: dict[str, Rows] = dict(graph_vectors or {})
        # Per-frame values: in memory while small, then on disk (topolog.pipeline.spilled).
        self.gist_rows = RowWriter(18)
        self.bubble_rows = RowWriter(700)
        self.eta00_rows = RowWriter(8)
        self.variance_rows = RowWriter(8)
        self.events: dict[str, list[Event]] = {m: [] for m in methods}
        self.traces: dict[str, TraceList] = {m: TraceList() for m in methods}
        self.kalman: Any = None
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
        """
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
            By method name (``gist``, ``bubble``).
        """
        results: dict[str, MethodResult] = {}
        if self.kalman is not None:
            gist = self.gist_rows.finish()
            if not self.online_gist and n:
                # The offline normalisation is the graph's scale too: compute it once.
                z = self.graph_vectors.get("gist")
                if z is None:
                    z = self.graph_vectors["gist"] = graph_vectors(gist)
                for i, row in enumerate(iter_rows(z)):
                    if i >= n:
                        break
                    self.events["gist"] += self.kalman.update(i, int(log_times[i]), row)
                    if self.keep_traces:
                        self.traces["gist"].append(self.kalman.trace())
            self.events["gist"] += self.kalman.finish()
            results["gist"] = self._result("gist", gist, n, log_times)
        if self.bubble is not None:
            self.events["bubble"] += self.bubble.finish()
            bubble = self.bubble_rows.finish()
            results["bubble"] = self._result("bubble", bubble, n, log_times)
            if len(self.eta00_rows):
                results["bubble"].extras = {
                    "eta00": self.eta00_rows.finish(),
                    "variance": self.variance_rows.finish(),
                }
        return results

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
        )


def method_result(
    name: str,
    descriptors: Rows,
    events: list[Event],
    log_times: np.ndarray,
    *,
    params: Parameters,
    normalized: Rows | None = None,
    traces: Sequence[dict[str, Any]] | None = None,
) -> MethodResult:
    """Segments and place graph of one method's events.

    Parameters
    ----------
    name : str
    descriptors : (N, D) float32 array or SpilledRows
        Raw descriptors.
    events : list of Event
        The detector's events.
    log_times : (N,) int64
    params : Parameters
        For the ``graph`` stage.
    normalized : (N, D) float64 array or SpilledRows, optional
        :func:`graph_vectors` of ``descriptors`` when already computed.
    traces : sequence of dict, optional
        The detector's per-frame internals.
    """
    from topolog.pipeline.segments import add_segments
    from topolog.places.graph import PlaceGraphBuilder, segments_from_events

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
