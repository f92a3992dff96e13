"""Evaluate a whole log: its per-camera results (read back or computed) against a truth.

The log's annotations (:func:`annotations_of`: its sidecar, else the log itself) are either there
(its topolog channels are read back, :mod:`topolog.channels.read`) or not (the pipeline runs in
memory; the input is never modified). Both give the same
:class:`~topolog.channels.read.CameraResults`, so a log scores the same before and after
``annotate``. Its truth is the one named, else
``<name>.truth.csv`` beside it, else its ``/ground_truth/place`` channel (:func:`find_truth`).
Every method is shown next to what random change points of the same count score.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from topolog.channels.read import CameraResults, is_annotated, read_results, results_from_stream
from topolog.detectors.events import Event
from topolog.errors import EvaluationError, OutputError, RecordingError, TopologError
from topolog.evaluation.baseline import BaselineResult, random_baseline
from topolog.evaluation.metrics import DEFAULT_MARGIN_FRAMES
from topolog.evaluation.outputs import method_output
from topolog.evaluation.scores import Metrics, evaluate_method, format_table
from topolog.evaluation.truth import FrameTruth, Truth, read_truth, truth_from_labels
from topolog.pipeline.options import RunSpec
from topolog.pipeline.params import Parameters
from topolog.recording.wire import INT64_MAX

if TYPE_CHECKING:
    from topolog.pipeline.results import StreamResult
    from topolog.recording import Recording

log = logging.getLogger(__name__)

#: the channel the simulator (and users) record the true place of each frame on
TRUTH_TOPIC = "/ground_truth/place"
#: methods whose detector flags frames as uninformative / incoherent (the others get "-")
FLAGGING_METHODS = ("bubble",)


@dataclass(frozen=True)
class Margins:
    """Margins for matching detections to true changes (see :mod:`topolog.evaluation.metrics`).

    Attributes
    ----------
    frames : int or None
    seconds : float or None
    """

    frames: int | None = DEFAULT_MARGIN_FRAMES
    seconds: float | None = None

    @classmethod
    def from_options(cls, frames: int | None, seconds: float | None) -> Margins:
        """Apply the command line's rule: 5 frames unless only ``--margin-s`` is given.

        Parameters
        ----------
        frames : int or None
            ``--margin-frames``.
        seconds : float or None
            ``--margin-s``.


        Raises
        ------
        EvaluationError
            A negative margin, or one past what int64 frame numbers and ns hold.
        """
        if frames is not None and not 0 <= frames <= MAX_MARGIN_FRAMES:
            raise EvaluationError(
                f"--margin-frames must be between 0 and {MAX_MARGIN_FRAMES}, got {frames}")
        if seconds is not None and not 0 <= seconds <= MAX_MARGIN_S:
            raise EvaluationError(
                f"--margin-s must be between 0 and {MAX_MARGIN_S:g} s, got {seconds}")
        if frames is None and seconds is None:
            frames = DEFAULT_MARGIN_FRAMES
        return cls(frames, seconds)


#: The widest margins (far wider than any log: beyond them the int64 arithmetic overflows).
MAX_MARGIN_FRAMES = 10**12
MAX_MARGIN_S = 1e8

#: 5 frames, no margin in seconds
DEFAULT_MARGINS = Margins()


@dataclass(frozen=True)
class MethodEvaluation:
    """One method on one camera: its metrics and the random floor at the same count.

    Attributes
    ----------
    metrics : Metrics
    baseline : BaselineResult
    """

    metrics: Metrics
    baseline: BaselineResult

    def to_dict(self) -> dict[str, Any]:
        """Return the metrics and the random baseline as a JSON-ready dict."""
        return {**self.metrics.to_dict(), "random_baseline": self.baseline.to_dict()}


@dataclass(frozen=True)
class CameraEvaluation:
    """Every method on one camera stream.

    Attributes
    ----------
    camera : str
    n_frames : int
    methods : dict of str to MethodEvaluation
    """

    camera: str
    n_frames: int
    methods: dict[str, MethodEvaluation]


@dataclass(frozen=True)
class LogEvaluation:
    """A log's evaluation.

    Attributes
    ----------
    log : Path
    truth : str
        Where the truth came from (file or channel).
    source : {'channels', 'computed'}
        Whether the results were read from the log's topolog channels or computed in memory.
    cameras : dict of str to CameraEvaluation
    """

    log: Path
    truth: str
    source: str
    cameras: dict[str, CameraEvaluation]

    def to_dict(self) -> dict[str, Any]:
        """Return the evaluation as a JSON-ready dict (what ``--json`` prints)."""
        return {
            "log": str(self.log),
            "truth": self.truth,
            "results_from": self.source,
            "cameras": {
                camera: {
                    "frames": ev.n_frames,
                    "methods": {m: r.to_dict() for m, r in ev.methods.items()},
                }
                for camera, ev in self.cameras.items()
            },
        }

    def format(self) -> str:
        """Readable tables, one per camera, with the random baseline below each."""
        lines = [f"{self.log}: truth {self.truth}; results {self.source}"]
        for camera, ev in self.cameras.items():
            lines += ["", f"{camera} ({ev.n_frames} frames)"]
            lines.append(format_table({m: r.metrics for m, r in ev.methods.items()}))
            for method, r in ev.methods.items():
                b = r.baseline
                lines.append(
                    f"random {b.n_detections} change points (as {method}): mean F1 "
                    f"{b.mean_f1:.3f}, one draw in five >= {b.p80_f1:.3f} ({b.trials} draws)"
                )
        return "\n".join(lines)


def truth_from_channel(recording: Recording, topic: str = TRUTH_TOPIC) -> Truth:
    """Read per-frame place labels (``std_msgs/String``) from a log's truth channel.

    Parameters
    ----------
    recording : Recording
        An open recording (:func:`topolog.recording.open_recording`).
    topic : str

    Returns
    -------
    Truth

    Raises
    ------
    EvaluationError
        The log has no such topic, or its messages carry no string label.
    """
    if topic not in recording.topics():
        raise EvaluationError(
            f"has no {topic} channel: pass --truth FILE (a start_ns,end_ns,label,kind or "
            "start_frame,end_frame,label,kind CSV)",
            recording.path,
        )
    times: list[int] = []
    labels: list[str] = []
    past = 0
    for log_time, message in recording.messages(topic):
        if log_time > INT64_MAX:  # an MCAP log time past 2262: a corrupt record
            past += 1
            continue
        label = message.get("data") if isinstance(message, dict) else getattr(message, "data", None)
        if not isinstance(label, str):
            raise EvaluationError(
                f"{topic}: messages must be std_msgs/String place labels", recording.path
            )
        times.append(log_time)
        labels.append(label)
    if past:
        log.warning("%s: %s: %d label(s) skipped: log time past the year 2262", recording.path,
                    topic, past)
    return truth_from_labels(
        np.asarray(times, np.int64), labels, source=f"{recording.path}:{topic}"
    )


def annotations_of(log_path: str | Path) -> Path:
    """Return the file that holds a log's topolog annotations: its sidecar, else the log itself.

    A ROS 1 bag or a rosbag2 folder is never annotated itself: its annotations are in
    ``<name>.topolog.mcap`` beside it, returned when that is there. Every command that reads
    annotations back (``evaluate``, ``diff``, ``sweep``, ``report`` through :func:`load_results`,
    ``layout``) asks here. A sidecar ``<file name>.topolog.mcap`` beside the log (``topolog
    annotate --sidecar``) is used once its recorded size and digest are the log's
    (:func:`topolog.output.sidecar.check_sidecar`); otherwise the log itself is returned. The file
    returned may hold no annotations at all: callers check with
    :func:`~topolog.channels.read.is_annotated`.

    Parameters
    ----------
    log_path : str or Path
        A recording, or an annotated MCAP (or a sidecar) named directly.

    Returns
    -------
    Path

    Raises
    ------
    OutputError
        A file at the sidecar's name that is not a sidecar of the log as it is now (the log
        changed since it was annotated): refused, never read as its annotations.
    """
    from topolog.output.sidecar import find_sidecar

    path = Path(log_path)
    converted = _conversion_of(path)
    if converted is not None:
        return converted
    if not path.is_file():
        return path
    found = find_sidecar(path)
    return path if found is None else Path(found)


def annotated_mcap(log_path: str | Path) -> Path:
    """Return :func:`annotations_of` for a command that reads only annotated MCAP files.

    Raises
    ------
    OutputError
        ``log_path`` is a bag that has not been annotated: says where its annotations would be.
    """
    found = annotations_of(log_path)
    fmt = _bag_format(found)
    if fmt is not None:
        from topolog.annotate.target import default_output

        kind = "ROS 1 bag" if fmt == "ros1bag" else "rosbag2 bag"
        out = default_output(found, fmt)
        name = out.name if out is not None else "<name>.topolog.mcap"
        raise OutputError(f"is a {kind}, not annotated: 'topolog annotate' writes its "
                          f"annotations to {name} beside it; annotate it first", found)
    return found


def _bag_format(path: Path) -> str | None:
    """``ros1bag`` or ``rosbag2`` when ``path`` is such a bag, else None (an MCAP, or unknown)."""
    from topolog.recording import detect_format

    try:
        fmt = detect_format(path)
    except TopologError:  # not a recording: the caller's reader says what it is
        return None
    return fmt if fmt in ("ros1bag", "rosbag2") else None


def _conversion_of(path: Path) -> Path | None:
    """Return a bag's ``<name>.topolog.mcap`` (its conversion, annotated) when it is there."""
    from topolog.annotate.target import default_output

    fmt = _bag_format(path)
    out = None if fmt is None else default_output(path, fmt)
    return out if out is not None and out.is_file() else None


def truth_files(log_path: str | Path) -> list[Path]:
    """Return where a log's truth CSV may be: ``<name>.truth.csv`` beside it.

    ``<name>`` is the log's name without its recording suffix (``run.mcap``, ``run.bag``, a rosbag2
    folder ``run/``); for topolog's own outputs (``run.topolog.mcap``: a converted bag, an
    ``--output-dir`` copy, a sidecar) ``run.truth.csv`` is tried after ``run.topolog.truth.csv``.

    Parameters
    ----------
    log_path : str or Path

    Returns
    -------
    list of Path
        Candidates in the order they are tried (they need not exist).
    """
    from topolog.batch.inputs import OUTPUT_SUFFIX, log_stem

    path = Path(log_path)
    stem = log_stem(path)
    names = [stem]
    if path.name.endswith(OUTPUT_SUFFIX) and len(path.name) > len(OUTPUT_SUFFIX):
        names.append(path.name[: -len(OUTPUT_SUFFIX)])
    return [path.parent / f"{name}.truth.csv" for name in names]


def find_truth(log_path: str | Path) -> Truth | None:
    """Find a log's own truth: ``<name>.truth.csv`` beside it, else its truth channel, else None.

    Parameters
    ----------
    log_path : str or Path

    Returns
    -------
    Truth or None
        None when the log has neither (:func:`truth_files` says where the CSV was looked for).

    Raises
    ------
    EvaluationError
        A truth CSV is there but unusable, or the channel carries no place labels.
    RecordingError
        The log cannot be opened.
    """
    from topolog.recording import open_recording

    for candidate in truth_files(log_path):
        if candidate.is_file():
            return read_truth(candidate)
    with open_recording(log_path) as recording:
        if TRUTH_TOPIC not in recording.topics():
            return None
        return truth_from_channel(recording)


def no_truth_message(log_path: str | Path) -> str:
    """Say where a log's truth was looked for, for a log that has none."""
    looked = " or ".join(p.name for p in truth_files(log_path))
    return f"no truth: no {looked} beside it and no {TRUTH_TOPIC} channel"


def load_truth(spec: str | Path | None, log_path: str | Path) -> Truth:
    """Load the truth a command names: a CSV file, ``channel``, or None for the log's own.

    Parameters
    ----------
    spec : str, Path or None
        A truth CSV, the literal ``channel`` (the log's ``/ground_truth/place``), or None: the
        log's own truth, found by :func:`find_truth`.
    log_path : str or Path
        The log (read only for the channel).

    Returns
    -------
    Truth

    Raises
    ------
    EvaluationError
        The truth cannot be read, or (``spec`` None) the log has none.
    """
    if spec is not None and str(spec) != "channel":
        return read_truth(spec)
    from topolog.recording import open_recording

    if spec is None:
        found = find_truth(log_path)
        if found is None:
            raise EvaluationError(
                f"{no_truth_message(log_path)}: pass --truth FILE (a start_ns,end_ns,label,kind "
                "or start_frame,end_frame,label,kind CSV)",
                log_path,
            )
        return found
    with open_recording(log_path) as recording:
        return truth_from_channel(recording)


@dataclass(frozen=True)
class LoadedResults:
    """A log's per-camera results, read back from its channels or computed in memory.

    Attributes
    ----------
    cameras : list of CameraResults
        One per camera stream, in log order (or in the order asked for).
    parameters : Parameters
        Those the results were made with (an annotated log's stored ones).
    source : {"channels", "computed"}
    streams : dict of str to StreamResult
        The in-memory pipeline runs by camera topic, with the detectors' traces and graphs (empty
        when the results were read from the channels).
    """

    cameras: list[CameraResults]
    parameters: Parameters
    source: str
    streams: dict[str, StreamResult] = field(default_factory=dict)


def load_results(log_path: str | Path, spec: RunSpec | None = None) -> LoadedResults:
    """Load a log's per-camera results: read back when annotated, else computed in memory.

    Every command that scores or shows results (``evaluate``, ``sweep``, ``report``) takes them
    from here, so a log gives the same results before and after ``annotate``.

    Parameters
    ----------
    log_path : str or Path
        An annotated MCAP (its channels are read, its stored parameters used) or any log
        ``annotate`` reads (the pipeline runs in memory; nothing is written).
    spec : RunSpec, optional
        Cameras to load (all when empty) and, for a computed run only, what to compute.

    Returns
    -------
    LoadedResults
    """
    from topolog.pipeline import choose_methods, run_stream
    from topolog.recording import open_recording, select_cameras

    spec = spec or RunSpec()
    annotations = annotations_of(log_path)
    if is_annotated(annotations):
        if spec.params.overrides:
            log.warning(
                "%s is annotated: its results are read as stored and the given parameters are "
                "not used (annotate it again to change them)",
                log_path,
            )
        stored = read_results(annotations, spec.cameras)
        return LoadedResults(list(stored.cameras.values()), stored.parameters, "channels")
    path = Path(log_path)
    streams: dict[str, StreamResult] = {}
    with open_recording(path) as recording:
        for info in select_cameras(recording.streams(), spec.cameras, path):
            methods, notes = choose_methods(info, spec.method)
            for note in notes:
                log.info("%s", note)
            log.info("%s: running the pipeline on %s in memory (the log is not modified)",
                     path, info.topic)
            streams[info.topic] = run_stream(recording, info, spec, methods=methods)
    cameras = [results_from_stream(s) for s in streams.values()]
    return LoadedResults(cameras, spec.parameters, "computed", streams)


def score_method(
    truth: FrameTruth,
    method: str,
    events: Sequence[Event],
    *,
    node_ids: npt.NDArray[np.int64] | None = None,
    margins: Margins = DEFAULT_MARGINS,
) -> Metrics:
    """Score one method's events (stream positions) on frames whose truth is ``truth``.

    Parameters
    ----------
    truth : FrameTruth
    method : str
        ``gist`` or ``bubble`` (only flagging methods get uninformative / incoherent figures).
    events : sequence of Event
    node_ids : (N,) int64, optional
        Graph node per frame, for revisit accuracy and ARI.
    margins : Margins

    Returns
    -------
    Metrics
    """
    output = method_output(events, truth.n_frames)
    flags = method in FLAGGING_METHODS
    change_points, windows = output.change_points, output.windows
    if change_points is None and windows is None:
        # The method detected nothing: score it as a detector of its kind with no detection.
        if method in FLAGGING_METHODS:
            windows = np.zeros((0, 2), dtype=np.int64)
        else:
            change_points = np.zeros(0, dtype=np.int64)
    return evaluate_method(
        truth,
        change_points=change_points,
        windows=windows,
        node_ids=node_ids,
        uninformative=output.uninformative if flags else None,
        incoherent=output.incoherent if flags else None,
        margin_frames=margins.frames,
        margin_s=margins.seconds,
    )


def baseline_for(truth: FrameTruth, metrics: Metrics, margins: Margins) -> BaselineResult:
    """Random change points of the method's count, scored with the same margins."""
    count = min(metrics.n_detections, max(truth.n_frames - 1, 0))
    return random_baseline(truth.n_frames, count, truth, margins.frames, margin_s=margins.seconds)


def check_method(camera: str, methods: Sequence[str], method: str,
                 path: str | Path | None = None) -> None:
    """Refuse a method that did not run on the camera (``all`` takes whichever did).

    Raises
    ------
    EvaluationError
        Naming the camera, the methods there are and how to get the one asked for.
    """
    if method != "all" and method not in methods:
        raise EvaluationError(
            f"{camera}: has no {method} results (methods: {', '.join(methods) or 'none'}); "
            f"annotate with --method {method} or all", path)


def evaluate_camera(
    results: CameraResults, truth: Truth, margins: Margins, method: str = "all"
) -> CameraEvaluation:
    """Every method (or the one named) of one camera against the truth.

    Parameters
    ----------
    results : CameraResults
    truth : Truth
    margins : Margins
    method : {"all", "gist", "bubble"}
        The method to score; ``all`` scores every method the results hold.

    Returns
    -------
    CameraEvaluation

    Raises
    ------
    EvaluationError
        No decoded frame, or the named method did not run on this camera.
    """
    if results.n_frames == 0:
        raise EvaluationError(f"{results.camera}: no decoded frames to evaluate")
    chosen = results.methods if method == "all" else (method,)
    check_method(results.camera, results.methods, method)
    frame_truth = truth.at(results.log_times)
    methods: dict[str, MethodEvaluation] = {}
    for method in chosen:
        metrics = score_method(
            frame_truth,
            method,
            results.events.get(method, []),
            node_ids=results.labels.get(method),
            margins=margins,
        )
        methods[method] = MethodEvaluation(metrics, baseline_for(frame_truth, metrics, margins))
    return CameraEvaluation(results.camera, results.n_frames, methods)


def evaluate_log(
    log_path: str | Path,
    truth: str | Path | Truth | None = None,
    *,
    spec: RunSpec | None = None,
    margins: Margins = DEFAULT_MARGINS,
) -> LogEvaluation:
    """Evaluate every (or the chosen) camera of a log against its truth.

    Parameters
    ----------
    log_path : str or Path
        An annotated MCAP (its channels are read) or any log (the pipeline runs in memory).
    truth : str, Path, Truth or None
        Truth CSV, ``channel`` (the log's ``/ground_truth/place``), a truth already loaded, or
        None for the log's own (:func:`find_truth`: ``<name>.truth.csv`` beside it, else the
        channel).
    spec : RunSpec, optional
        The cameras to evaluate (all when empty), the method (``spec.method``; ``all`` scores
        every method the results hold) and, when the log is not annotated, what to compute
        (:func:`load_results`).
    margins : Margins

    Returns
    -------
    LogEvaluation
    """
    path = Path(log_path)
    if not path.exists():
        raise RecordingError("no such file or folder", path)
    # before any work: a bad truth fails fast
    the_truth = truth if isinstance(truth, Truth) else load_truth(truth, path)
    spec = spec or RunSpec()
    loaded = load_results(path, spec)
    for results in loaded.cameras:
        check_method(results.camera, results.methods, spec.method, path)
    return LogEvaluation(
        log=path,
        truth=the_truth.source,
        source=loaded.source,
        cameras={
            r.camera: evaluate_camera(r, the_truth, margins, spec.method) for r in loaded.cameras
        },
    )
