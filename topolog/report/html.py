"""``topolog report``: one self-contained HTML file that shows what topolog found in a log.

Sections (their ``id`` in the page is the name in :data:`SECTIONS`):

``overview``
    The log, camera, frames, what each method found, and where the results come from.
``signals``
    Descriptor signals over time: the normalised GIST as a heatmap, the dimensions that voted most
    as lines, the bubble invariants as a heatmap; detected change points and true transitions
    marked (as in Chapoulie et al.'s figures).
``place``
    The place detector's median shift at each boundary beside its bar.
``kalman``
    The change-point detector's ``k`` curves with the threshold ``±nu``.
``bubble``
    The bubble detector's chi-square distance with ``tau_3``, its transition windows and the frames
    it found uninformative or incoherent.
``places``
    A timeline of places (truth and each method's graph node) and a contact sheet: the keyframe of
    every detected place, and a frame from each later visit (revisits).
``graph``
    The place graph of each method.
``metrics``
    The evaluation table against ``--truth`` (as ``topolog evaluate`` prints it) and what random
    change points of the same count score.
``parameters``
    Every parameter in force, defaults included.

Images are PNG embedded as ``data:`` URIs and the style sheet is inline: the file has no external
reference and opens offline. The input log is only read: an unannotated log is run through the
pipeline in memory (:func:`topolog.pipeline.run_stream`); only the few keyframes shown are decoded
again, by log time.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import json
import logging
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from topolog import __version__
from topolog.errors import OutputError, ParameterError, RecordingError
from topolog.evaluation.logs import DEFAULT_MARGINS, Margins
from topolog.pipeline.options import RunSpec
from topolog.pipeline.params import Parameters
from topolog.pipeline.results import MethodResult, StreamResult

if TYPE_CHECKING:
    from topolog.channels.read import CameraResults
    from topolog.detectors.events import Event
    from topolog.evaluation.logs import CameraEvaluation
    from topolog.evaluation.truth import FrameTruth, Truth
    from topolog.recording import Recording
    from topolog.report.plots import TruthMarks

log = logging.getLogger(__name__)

SECTIONS: tuple[str, ...] = (
    "overview", "signals", "place", "kalman", "bubble", "places", "graph", "metrics",
    "parameters",
)

#: Places per method shown on the contact sheet (each costs a decode); the rest are listed.
MAX_PLACES_SHOWN = 40
#: Thumbnails per place: the keyframe and frames of up to this many - 1 later visits.
MAX_THUMBS_PER_PLACE = 4
#: GIST dimensions drawn as lines under the heatmap.
N_LINE_DIMS = 4

#: ``ReportResult.source`` values, explained in the overview.
FROM_CHANNELS = "channels"
COMPUTED = "computed"
SOURCES = {
    FROM_CHANNELS: "read from the log's topolog channels (detector internals and graphs "
                   "recomputed from the stored descriptors with the stored parameters)",
    COMPUTED: "computed in memory (the log is not annotated and was not modified)",
}


@dataclass(frozen=True)
class ReportResult:
    """What :func:`write_report` wrote.

    Attributes
    ----------
    path : Path
        The HTML file.
    camera : str
        The camera topic reported on.
    n_frames : int
        Decoded frames of that camera.
    methods : tuple of str
    images : int
        PNG images embedded.
    source : {"channels", "computed"}
        Read from the log's topolog channels, or computed in memory (the log untouched).
    seconds : float
        Wall time of the whole report.
    """

    path: Path
    camera: str
    n_frames: int
    methods: tuple[str, ...]
    images: int
    source: str
    seconds: float


# ------------------------------------------------------------------------------------ entry point
def write_report(
    log_path: str | Path,
    output: str | Path,
    *,
    truth: str | Path | None = None,
    spec: RunSpec | None = None,
    margins: Margins = DEFAULT_MARGINS,
) -> ReportResult:
    """Write the HTML report of one camera stream of a log.

    Parameters
    ----------
    log_path : str or Path
        An annotated MCAP (its stored descriptors, events and parameters are used; no frame is
        decoded except the keyframes shown) or any log ``annotate`` reads (the pipeline runs in
        memory). The log is only read.
    output : str or Path
        The HTML file to write (replaced atomically if it exists).
    truth : str or Path, optional
        Ground-truth CSV, or ``channel`` for the log's ``/ground_truth/place``
        (:func:`topolog.evaluation.logs.load_truth`). When None, that channel is used if the log
        has one, else the report has no metrics.
    spec : RunSpec, optional
        The camera to report on (``spec.cameras``: at most one; default the first annotated, or
        supported, image stream) and, for a log that is not annotated, what to compute (an
        annotated log's own parameters are used as stored).
    margins : Margins
        Margins of the change-point metrics.

    Returns
    -------
    ReportResult

    Raises
    ------
    MissingExtraError
        matplotlib is not installed (checked before any work).
    RecordingError, EvaluationError, ParameterError, OutputError
        Unreadable log, truth or parameters; unwritable output.
    """
    from topolog.evaluation.logs import evaluate_camera
    from topolog.recording import open_recording
    from topolog.report.plots import require_matplotlib

    started = time.perf_counter()
    require_matplotlib()
    log_path, output = Path(log_path), Path(output)
    if not log_path.exists():
        raise RecordingError("no such file or folder", log_path)
    if output.exists() and output.resolve() == log_path.resolve():
        raise OutputError("the report would overwrite the log; give another -o", output)
    the_truth, truth_source = report_truth(truth, log_path)  # a bad truth fails before any work
    loaded = load_stream(log_path, spec or RunSpec())
    stream = loaded.stream
    if stream.n_frames == 0:
        raise RecordingError(f"{stream.topic}: no frame could be decoded; nothing to report",
                             log_path)
    positions = sorted({p for m in stream.methods.values() for p in shown_frames(m)})
    with open_recording(log_path) as recording:
        thumbnails = decode_frames(recording, stream.topic, stream.log_times, positions)
    frame_truth = evaluation = None
    if the_truth is not None:
        frame_truth = the_truth.at(stream.log_times)
        evaluation = evaluate_camera(loaded.results, the_truth, margins)
    page, images = render_report(
        stream,
        log_path=log_path,
        params=loaded.parameters,
        truth=frame_truth,
        truth_source=truth_source,
        evaluation=evaluation,
        thumbnails=thumbnails,
        source=SOURCES[loaded.source],
    )
    write_text(output, page)
    seconds = time.perf_counter() - started
    return ReportResult(output, stream.topic, stream.n_frames, tuple(stream.methods), images,
                        loaded.source, seconds)


def report_truth(spec: str | Path | None, log_path: Path) -> tuple[Truth | None, str | None]:
    """Load the truth to report against, and say where it came from.

    The truth is ``spec`` if given (a CSV or ``channel``), else the log's own as ``topolog
    evaluate`` finds it (:func:`~topolog.evaluation.logs.truth_files`: ``<name>.truth.csv``
    beside the log, else its ``/ground_truth/place`` channel), else none: a report and a gate
    of the same log score against the same truth.

    Parameters
    ----------
    spec : str, Path or None
        ``--truth``: a truth CSV, the literal ``channel``, or None.
    log_path : Path
        The log (opened for its channel).

    Returns
    -------
    truth : Truth or None
    source : str or None
        The CSV, or ``<log>:/ground_truth/place``; None without a truth.
    """
    from topolog.evaluation.logs import TRUTH_TOPIC, load_truth, truth_files, truth_from_channel
    from topolog.recording import open_recording

    if spec is None:
        spec = next((c for c in truth_files(log_path) if c.is_file()), None)
    if spec is not None:
        source = f"{log_path}:{TRUTH_TOPIC}" if str(spec) == "channel" else str(spec)
        return load_truth(spec, log_path), source
    with open_recording(log_path) as recording:
        if TRUTH_TOPIC not in recording.topics():
            return None, None
        log.info("%s: scoring against its %s channel (--truth to use a file)", log_path,
                 TRUTH_TOPIC)
        return truth_from_channel(recording), f"{log_path}:{TRUTH_TOPIC}"


@dataclass(frozen=True)
class LoadedStream:
    """One camera's results, whichever way they were obtained.

    Attributes
    ----------
    stream : StreamResult
        With the detectors' traces and graphs (for the plots).
    results : CameraResults
        What ``topolog evaluate`` scores for this camera (read from the log, or from the run).
    parameters : Parameters
        Those the results were made with.
    source : {"channels", "computed"}
    """

    stream: StreamResult
    results: CameraResults
    parameters: Parameters
    source: str


def load_stream(log_path: Path, spec: RunSpec) -> LoadedStream:
    """One camera's results: from an annotated log's channels, else from an in-memory run.

    Both come from :func:`topolog.evaluation.logs.load_results`, the route ``evaluate`` takes. An
    annotated log stores descriptors and events but not the detectors' internals or graphs; they
    are recomputed from the stored descriptors with the stored parameters by the pipeline's own
    detection stage (:func:`topolog.pipeline.detect`, what ``sweep`` runs): no frame is decoded,
    and the result is what ``annotate`` computed (checked against the stored events).

    Raises
    ------
    ParameterError
        More than one camera asked for.
    """
    from topolog.channels.read import annotated_topics
    from topolog.evaluation.logs import annotations_of, check_method, load_results
    from topolog.pipeline import detect
    from topolog.recording import open_recording, select_cameras

    if len(spec.cameras) > 1:
        raise ParameterError("a report shows one camera: give --camera once")
    with open_recording(log_path) as recording:
        streams = recording.streams()
    candidates = list(spec.cameras) or annotated_topics(annotations_of(log_path)) or [
        s.topic for s in select_cameras(streams, (), log_path)
    ]
    if len(candidates) > 1:
        log.warning("%s: %d cameras; reporting on %s (use --camera for another)",
                    log_path, len(candidates), candidates[0])
    info = select_cameras(streams, candidates[:1], log_path)[0]
    loaded = load_results(log_path, dataclasses.replace(spec, cameras=(info.topic,)))
    results = loaded.cameras[0]
    if loaded.source == COMPUTED:
        return LoadedStream(loaded.streams[info.topic], results, loaded.parameters, COMPUTED)
    normalization = str(loaded.parameters.kwargs("pipeline").get("normalization", "offline"))
    gist, bubble = results.descriptors.get("gist"), results.descriptors.get("bubble")
    methods = detect(results.log_times, gist=gist, bubble=bubble, eta00=results.eta00,
                     variance=results.variance, place=results.descriptors.get("place"),
                     params=loaded.parameters, normalization=normalization)
    _check_same_events(methods, results, log_path)
    check_method(results.camera, list(methods), spec.method, log_path)
    if spec.method != "all":  # (the log stores every method it ran: show the one asked for)
        methods = {spec.method: methods[spec.method]}
    stream = StreamResult(
        topic=results.camera, info=info, frame_indices=results.frame_indices,
        log_times=results.log_times, stamps=results.stamps,
        image_sizes=np.zeros((results.n_frames, 2), np.int32), methods=methods, stats={},
        primary_method=results.primary or "gist",
    )
    return LoadedStream(stream, results, loaded.parameters, FROM_CHANNELS)


def _check_same_events(
    methods: dict[str, MethodResult], results: CameraResults, path: Path
) -> None:
    """Warn when re-running the detectors does not give the events the log stores.

    That happens for a log annotated by another version or in real time: the plots then show the
    re-run.
    """
    for name, method in methods.items():
        rerun = sorted(_event_frames(method.events))
        stored = sorted(_event_frames(results.events.get(name, [])))
        if rerun != stored:
            log.warning("%s: %s: re-running the detector on the stored descriptors gives other "
                        "events than the log stores; the plots show the re-run", path, name)


def _event_frames(events: Sequence[Event]) -> list[tuple[str, int]]:
    from topolog.detectors.events import event_frame

    return [(type(e).__name__, event_frame(e)) for e in events]


def shown_frames(method: MethodResult) -> list[int]:
    """Return the stream positions shown on the contact sheet for one method.

    Per place (at most :data:`MAX_PLACES_SHOWN`), its keyframe and the middle frame of up to
    ``MAX_THUMBS_PER_PLACE - 1`` later visits.
    """
    positions = []
    for node in method.graph.nodes[:MAX_PLACES_SHOWN]:
        positions.append(node.keyframe)
        for seg in node.segments[1:MAX_THUMBS_PER_PLACE]:
            positions.append((seg.start + seg.end) // 2)
    return positions


def decode_frames(
    recording: Recording, topic: str, log_times: np.ndarray, positions: Sequence[int]
) -> dict[int, np.ndarray]:
    """Decode only the frames at ``positions`` of the stream, by their log time.

    Parameters
    ----------
    recording : Recording
    topic : str
    log_times : (N,) int64
        Log time of each stream position, ns.
    positions : sequence of int

    Returns
    -------
    dict of int to (H, W) or (H, W, 3) uint8
        Position → image; a frame that no longer decodes is left out (logged).
    """
    out: dict[int, np.ndarray] = {}
    for position in positions:
        t = int(log_times[position])
        frame = recording.frame_at(topic, t)
        if frame is None:
            log.warning("%s: frame at %d ns did not decode again; left off the sheet", topic, t)
            continue
        out[position] = frame.image
    return out


def write_text(path: Path, text: str) -> None:
    """Write ``text`` as UTF-8 under a temporary name and rename it into place."""
    from topolog.output.atomic import write_text_file

    write_text_file(path, text.encode("utf-8"))


# --------------------------------------------------------------------------------------- assembly
def render_report(
    stream: StreamResult,
    *,
    log_path: Path,
    params: Parameters,
    truth: FrameTruth | None = None,
    truth_source: str | None = None,
    evaluation: CameraEvaluation | None = None,
    thumbnails: dict[int, np.ndarray] | None = None,
    source: str = "",
) -> tuple[str, int]:
    """Render the HTML page for one stream's results.

    Parameters
    ----------
    stream : StreamResult
    log_path : Path
        Shown in the overview.
    params : Parameters
        Listed in full (:meth:`Parameters.resolved`).
    truth : FrameTruth, optional
        The truth on this stream's frames.
    truth_source : str, optional
    evaluation : CameraEvaluation, optional
        The metrics (:func:`topolog.evaluation.logs.evaluate_camera`), shown as ``evaluate``
        prints them.
    thumbnails : dict of int to (H, W[, 3]) uint8
        Decoded frames by stream position (:func:`decode_frames`).
    source : str
        Where the results come from, for the overview.

    Returns
    -------
    html : str
    images : int
        PNG images embedded.
    """
    from topolog.report import plots

    page = _Page()
    times_s = (stream.log_times - stream.log_times[0]) / 1e9 if stream.n_frames else np.zeros(0)
    marks = truth_marks(truth, times_s) if truth is not None else None
    gist = stream.methods.get("gist")
    bubble = stream.methods.get("bubble")
    place = stream.methods.get("place")

    page.section("overview", "Overview", _overview(stream, log_path, source, truth_source))

    body = []
    # the GIST signal with the change points of the method reading it that drives the places
    marked = place if place is not None and (gist is None or stream.primary is place) else gist
    gist_z = _normalized(np.asarray(marked.descriptors)) if marked is not None else None
    marked_times = [float(times_s[c.index]) for c in marked.change_points] if marked else []
    body.append(page.image(plots.signals_png(
        times_s, gist_z, bubble=np.asarray(bubble.descriptors) if bubble is not None else None,
        change_times=marked_times, line_dims=voting_dims(marked) if marked else (), truth=marks,
    ), "descriptor signals over time"))
    if marked is not None:
        body.append(f"<p class=note>Change points marked: the {marked.name} method's.</p>")
    page.section("signals", "Descriptor signals", "".join(body))

    if place is not None:
        shift, bar = meanshift_curves(place, stream.n_frames)
        place_times, declared = _detection_times(place, times_s)
        content = page.image(plots.meanshift_png(
            times_s, shift, bar, change_times=place_times, declared_times=declared,
            truth=marks), "place detector median shift")
        content += _change_point_list(place, times_s)
    else:
        content = "<p>The place method was not run (<code>--method</code>).</p>"
    page.section("place", "Change points: place detector's median shift", content)

    change_times, declared = _detection_times(gist, times_s) if gist else ([], [])

    if gist is not None:
        k, threshold = kalman_curves(gist, stream.n_frames)
        content = page.image(plots.kalman_png(
            times_s, k, threshold, change_times=change_times, declared_times=declared,
            truth=marks), "Kalman k curves")
        content += _change_point_list(gist, times_s)
    else:
        content = "<p>The GIST / Kalman method was not run (<code>--method</code>).</p>"
    page.section("kalman", "Change points: Kalman k curves", content)

    if bubble is not None:
        from topolog.evaluation.outputs import method_output

        distance, tau_3 = bubble_curves(bubble, stream.n_frames)
        flags = method_output(bubble.events, stream.n_frames)
        windows = [(float(times_s[w.start]), float(times_s[w.end])) for w in bubble.transitions]
        content = page.image(plots.bubble_png(
            times_s, distance, tau_3, windows=windows, uninformative=flags.uninformative,
            incoherent=flags.incoherent, truth=marks), "bubble chi-square distance")
        content += (f"<p>{len(windows)} transition windows; "
                    f"{int(flags.uninformative.sum())} uninformative and "
                    f"{int(flags.incoherent.sum())} incoherent frames of {stream.n_frames}.</p>")
        content += "".join(f"<p class=note>{html.escape(n)}</p>" for n in bubble.notes)
    else:
        content = "<p>The bubble-space method was not run (<code>--method</code>).</p>"
    page.section("bubble", "Transitions: bubble chi-square distance", content)

    rows: dict[str, np.ndarray] = {}
    if truth is not None:
        rows["truth"] = np.asarray(truth.place_ids)
    for name, method in stream.methods.items():
        rows[f"{name} node"] = method.labels
    content = page.image(plots.timeline_png(times_s, rows), "places over time")
    for name, method in stream.methods.items():
        content += _contact_sheet(page, name, method, times_s, stream, thumbnails or {})
    page.section("places", "Places and keyframes", content)

    content = "<div class=row>"
    for name, method in stream.methods.items():
        edges = Counter((e.source, e.target) for e in method.graph.edges)
        nodes = [(n.id, n.n_frames, len(n.segments)) for n in method.graph.nodes]
        png = plots.graph_png(nodes, [(s, t, c) for (s, t), c in edges.items()],
                              title=f"{name}: {_count(len(nodes), 'place')}, "
                                    f"{_count(sum(edges.values()), 'traversal')}, "
                                    f"{_count(len(method.graph.revisits), 'revisit')}")
        content += f"<figure>{page.image(png, f'{name} place graph')}</figure>"
    content += "</div><p class=note>Green: a place visited more than once (a revisit merged into "
    content += "it). Arrow width: traversals.</p>"
    page.section("graph", "Place graph", content)

    page.section("metrics", "Metrics", _metrics(evaluation))
    page.section("parameters", "Parameters", _parameters(params))
    return page.html(f"topolog report: {log_path.name} {stream.topic}"), page.images


# ------------------------------------------------------------------------------------ data views
def truth_marks(truth: FrameTruth, times_s: np.ndarray) -> TruthMarks:
    """Return the true change regions of a FrameTruth as :class:`~topolog.report.plots.TruthMarks`.

    Parameters
    ----------
    truth : FrameTruth
    times_s : (N,) float64
        Time of each frame, s.

    Returns
    -------
    TruthMarks
        A point for a one-frame region that is not a transition, else a span running to the
        next frame's time.
    """
    from topolog.report.plots import TruthMarks

    spans, points = [], []
    n = times_s.size
    for start, end in np.asarray(truth.regions).reshape(-1, 2).tolist():
        if start == end and truth.kinds[start] != "transition":
            points.append(float(times_s[start]))
        else:
            # A region's last frame is inclusive: the band runs to the next frame's time.
            spans.append((float(times_s[start]), float(times_s[min(end + 1, n - 1)])))
    return TruthMarks(spans, points)


def _normalized(descriptors: np.ndarray) -> np.ndarray | None:
    from topolog.detectors import OfflineNormalizer

    if descriptors.shape[0] == 0:
        return None
    return np.asarray(OfflineNormalizer().fit_transform(descriptors), dtype=np.float64)


def voting_dims(method: MethodResult, count: int = N_LINE_DIMS) -> list[int]:
    """Return the GIST dimensions named most often by the change points (first ones if none).

    Fewer votes than ``count`` are topped up with the first dimensions not yet chosen.
    """
    votes = Counter(d for c in method.change_points for d in c.dimensions)
    dims = [d for d, _ in sorted(votes.items(), key=lambda kv: (-kv[1], kv[0]))][:count]
    width = method.descriptors.shape[1] if method.descriptors.ndim == 2 else 0
    for d in range(width):
        if len(dims) >= count:
            break
        if d not in dims:
            dims.append(d)
    return dims


def kalman_curves(method: MethodResult, n: int) -> tuple[np.ndarray, float]:
    """Return ``k`` per frame from the detector's traces, and the threshold ``nu``.

    Returns
    -------
    k : (n, D) float64
        NaN until the window is full.
    nu : float
        NaN if no trace has it.
    """
    dim = method.descriptors.shape[1] if method.descriptors.ndim == 2 else 0
    k = np.full((n, dim), np.nan)
    threshold = float("nan")
    for position, trace in enumerate(method.traces):
        index = int(trace.get("index", position)) if trace else position
        if trace and trace.get("ready") and 0 <= index < n and len(trace.get("k", [])) == dim:
            k[index] = trace["k"]
        if trace and "threshold" in trace:
            threshold = float(trace["threshold"])
    return k, threshold


def _detection_times(method: MethodResult, times_s: np.ndarray) -> tuple[list[float], list[float]]:
    """When each change point of ``method`` is dated and when it was declared (s)."""
    last = times_s.size - 1
    dated = [float(times_s[c.index]) for c in method.change_points]
    declared = [float(times_s[min(c.declared_at, last)]) for c in method.change_points]
    return dated, declared


def meanshift_curves(method: MethodResult, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Return the place detector's ``median_shift`` and its bar per frame, from its traces.

    Returns
    -------
    shift, bar : (n,) float64
        NaN where a frame has no statistic (the ends of the log, skipped frames).
    """
    shift = np.full(n, np.nan)
    bar = np.full(n, np.nan)
    for position, trace in enumerate(method.traces[:n]):
        if trace:
            shift[position] = float(trace.get("median_shift", np.nan))
            bar[position] = float(trace.get("median_shift_bar", np.nan))
    return shift, bar


def bubble_curves(method: MethodResult, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Return the chi-square ``distance`` and ``tau_3`` per frame from the bubble detector's traces.

    Returns
    -------
    distance, tau_3 : (n,) float64
        NaN where a frame has no trace.
    """
    distance = np.full(n, np.nan)
    tau_3 = np.full(n, np.nan)
    for position, trace in enumerate(method.traces):
        index = int(trace.get("index", position)) if trace else position
        if trace and 0 <= index < n:
            distance[index] = float(trace.get("distance", np.nan))
            tau_3[index] = float(trace.get("tau_3", np.nan))
    return distance, tau_3


# ------------------------------------------------------------------------------------ HTML pieces
_STYLE = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0;color:#222;
background:#fafafa}
header{background:#263238;color:#fff;padding:14px 28px}
header h1{margin:0;font-size:22px} header p{margin:4px 0 0;color:#cfd8dc;font-size:13px}
nav{position:sticky;top:0;background:#eceff1;padding:8px 28px;border-bottom:1px solid #cfd8dc;
z-index:1}
nav a{margin-right:16px;color:#37474f;text-decoration:none;font-size:14px}
main{padding:0 28px 40px;max-width:1260px}
section{background:#fff;border:1px solid #e0e0e0;border-radius:6px;padding:8px 20px 16px;
margin:18px 0}
h2{font-size:18px;border-bottom:1px solid #eee;padding-bottom:6px}
h3{font-size:15px;margin:18px 0 6px}
img.plot{max-width:100%;height:auto;display:block}
table{border-collapse:collapse;font-size:13px;margin:6px 0}
td,th{border:1px solid #e0e0e0;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#f5f5f5}
pre{background:#f5f5f5;padding:10px;overflow-x:auto;font-size:12.5px}
.sheet td.thumbs{white-space:nowrap}
.sheet figure{display:inline-block;margin:2px 6px 2px 0;text-align:center}
.sheet figcaption,.note{font-size:12px;color:#666}
.sheet img{height:112px;width:auto;image-rendering:auto;border:1px solid #ccc}
.row{display:flex;flex-wrap:wrap;gap:12px} .row figure{margin:0}
.row img.plot{max-width:600px}
"""


class _Page:
    """Sections and embedded images of one report page."""

    def __init__(self) -> None:
        self.parts: list[tuple[str, str, str]] = []
        self.images = 0

    def image(self, png: bytes, alt: str, cls: str = "plot") -> str:
        self.images += 1
        data = base64.b64encode(png).decode("ascii")
        return f'<img class={cls} alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'

    def section(self, key: str, title: str, content: str) -> None:
        self.parts.append((key, title, content))

    def html(self, title: str) -> str:
        nav = "".join(f'<a href="#{key}">{html.escape(t)}</a>' for key, t, _ in self.parts)
        body = "".join(
            f'<section id="{key}"><h2>{html.escape(t)}</h2>{content}</section>'
            for key, t, content in self.parts
        )
        return (
            "<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8>"
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>"
            f"<header><h1>{html.escape(title)}</h1><p>topolog {html.escape(__version__)}</p>"
            f"</header><nav>{nav}</nav><main>{body}</main></body></html>\n"
        )


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def _overview(stream: StreamResult, log_path: Path, source: str, truth: str | None) -> str:
    duration = (int(stream.log_times[-1]) - int(stream.log_times[0])) / 1e9
    facts = [
        ("log", str(log_path)),
        ("camera", stream.topic),
        ("frames", f"{stream.n_frames} decoded over {duration:.1f} s "
                   f"({stream.stats.get('frames_skipped', 0)} skipped as corrupt)"),
        ("depth", stream.info.depth_topic or "none paired"),
        ("results", source),
        ("ground truth", truth or "none given (no metrics; pass --truth)"),
    ]
    rows = []
    for name, method in stream.methods.items():
        graph = method.graph
        rows.append((name, len(method.change_points), len(method.transitions),
                     method.ignored_count, len(graph.nodes), len(graph.revisits),
                     "; ".join(method.notes) or "-"))
    return (
        _table(("", ""), facts)
        + "<h3>What each method found</h3>"
        + _table(("method", "change points", "transition windows", "ignored frames", "places",
                  "revisits", "notes"), rows)
    )


def _change_point_list(method: MethodResult, times_s: np.ndarray) -> str:
    n = times_s.size
    rows = [
        (c.index, f"{times_s[c.index]:.2f}", c.declared_at,
         f"{times_s[min(c.declared_at, n - 1)] - times_s[c.index]:.2f}", f"{c.score:.3f}",
         ", ".join(str(d) for d in c.dimensions))
        for c in method.change_points
    ]
    if not rows:
        return "<p>No change point was detected.</p>"
    return "<h3>Change points</h3>" + _table(
        ("frame", "time (s)", "declared at frame", "delay (s)", "score", "dimensions"), rows)


def _contact_sheet(
    page: _Page,
    name: str,
    method: MethodResult,
    times_s: np.ndarray,
    stream: StreamResult,
    thumbnails: dict[int, np.ndarray],
) -> str:
    from topolog.report.plots import thumbnail_png

    rows = []
    for rank, node in enumerate(method.graph.nodes):
        visits = "<br>".join(
            f"frames {s.start}&ndash;{s.end} ({times_s[s.start]:.1f}&ndash;{times_s[s.end]:.1f} s)"
            for s in node.segments)
        thumbs = ""
        if rank < MAX_PLACES_SHOWN:
            wanted = [(node.keyframe, "keyframe")] + [
                ((s.start + s.end) // 2, f"visit {k + 2}")
                for k, s in enumerate(node.segments[1:MAX_THUMBS_PER_PLACE])
            ]
            for position, caption in wanted:
                if position in thumbnails:
                    img = page.image(thumbnail_png(thumbnails[position]),
                                     f"{name} place {node.id} {caption}", cls="thumb")
                    frame = int(stream.frame_indices[position])
                    thumbs += (f"<figure>{img}<figcaption>{caption}: frame {frame}, "
                               f"{times_s[position]:.1f} s</figcaption></figure>")
        rows.append(f"<tr><td><b>P{node.id}</b></td><td>{node.n_frames}</td><td>{visits}</td>"
                    f"<td class=thumbs>{thumbs or '-'}</td></tr>")
    if not rows:
        return f"<h3>{html.escape(name)}</h3><p>No place was detected.</p>"
    more = len(method.graph.nodes) - MAX_PLACES_SHOWN
    extra = f"<p class=note>Thumbnails for the first {MAX_PLACES_SHOWN} places only " \
            f"({more} more listed).</p>" if more > 0 else ""
    return (
        f"<h3>{html.escape(name)}: {_count(len(rows), 'place')}</h3>{extra}<table class=sheet>"
        "<tr><th>place</th><th>frames</th><th>visits</th><th>keyframes</th></tr>"
        + "".join(rows) + "</table>"
    )


def _metrics(evaluation: CameraEvaluation | None) -> str:
    if evaluation is None:
        return ("<p>No ground truth: pass <code>--truth TRUTH.csv</code> (or record a "
                "<code>/ground_truth/place</code> channel) for metrics.</p>")
    from topolog.evaluation import format_table

    table = format_table({m: r.metrics for m, r in evaluation.methods.items()})
    floors = [
        (name, r.metrics.n_detections, f"{r.metrics.f1:.3f}", f"{r.baseline.mean_f1:.3f}",
         f"{r.baseline.p80_f1:.3f}", r.baseline.trials)
        for name, r in evaluation.methods.items()
    ]
    return (
        f"<pre>{html.escape(table)}</pre>"
        "<h3>Against random change points of the same count</h3>"
        + _table(("method", "detections", "F1", "random mean F1", "random 80th pct F1",
                  "draws"), floors)
        + "<p class=note>The same figures as <code>topolog evaluate</code>. Revisit accuracy and "
          "ARI are scored on the primary method's graph, the one the log stores.</p>"
    )


def _parameters(params: Parameters) -> str:
    rows = [
        (stage, name, json.dumps(value))
        for stage, values in params.resolved().items()
        for name, value in values.items()
    ]
    explicit = sorted(f"{s}.{n}" for s, v in params.overrides.items() for n in v)
    note = ("<p>Set explicitly: " + html.escape(", ".join(explicit)) + "; the rest are defaults."
            "</p>" if explicit else "<p>All defaults.</p>")
    return note + _table(("stage", "parameter", "value"), rows)
