"""``topolog annotate``: run the pipeline on a log and append the results to it, safely.

:func:`annotate_log` is the one per-log function behind ``topolog annotate`` and ``topolog batch``.

Where the annotations go: :mod:`topolog.annotate.target`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from topolog import __version__
from topolog.annotate.progress import Progress
from topolog.annotate.target import AnnotationTarget, current_sidecar, sidecar_target
from topolog.errors import OutputError, RecordingError
from topolog.output.sidecar import sidecar_path
from topolog.output.targets import renamed_output
from topolog.pipeline import RunSpec, StreamResult, choose_methods, run_stream
from topolog.recording.remote import describe_transfer

if TYPE_CHECKING:
    from topolog.live.publish import LiveAnnotations

log = logging.getLogger(__name__)


@dataclass
class AnnotateResult:
    """What one ``annotate`` run did.

    Attributes
    ----------
    input : Path or str
        The log (a str for a URL).
    output : Path or str
        The file that carries the annotations (the input itself for an in-place append).
    streams : list of StreamResult
    notes : list of str
        Things the run could not do as asked (e.g. no depth for bubble space).
    wall_seconds : float
    skipped : bool
        True when the log already carried annotations of this run's version, parameters,
        method, cameras and depth pairing (:func:`run_digest`) and the run was skipped (batch
        resume).
    sidecar : bool
        True when ``output`` is a sidecar (:mod:`topolog.output.sidecar`).
    transfer : dict or None
        For a log in object storage, what reading it fetched
        (:meth:`topolog.recording.remote.RemoteFile.transfer`).
    """

    input: Path | str
    output: Path | str
    streams: list[StreamResult] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    wall_seconds: float = 0.0
    skipped: bool = False
    sidecar: bool = False
    transfer: dict[str, Any] | None = None
    #: the counts the run that made a skipped log's annotations recorded (``totals``)
    recorded: dict[str, int] = field(default_factory=dict)

    @property
    def frames(self) -> int:
        """Return the number of frames read over all the run's camera streams."""
        return sum(s.n_frames for s in self.streams)

    def totals(self) -> dict[str, Any]:
        """Count what the run produced, for the summary line and the batch JSONL.

        Returns
        -------
        dict of str to Any
            JSON-able counts: ``frames`` and ``streams``; the ``places``, ``revisits``,
            ``change_points``, ``transitions`` and ``ignored`` summed over every stream and
            method; ``frames_skipped`` summed over the streams; and the wall time as
            ``seconds``, rounded to the millisecond. A log skipped as current gives the counts
            of the run that annotated it (recorded in its ``topolog`` metadata).
        """
        if self.skipped:
            return {**dict.fromkeys(RECORDED_COUNTS, 0), **self.recorded,
                    "seconds": round(self.wall_seconds, 3)}
        out: dict[str, Any] = {"frames": self.frames, "streams": len(self.streams)}
        places = change_points = transitions = ignored = revisits = 0
        skipped = 0
        for stream in self.streams:
            skipped += int(stream.stats.get("frames_skipped", 0))
            for method in stream.methods.values():
                places += len(method.graph.nodes)
                revisits += len(method.graph.revisits)
                change_points += len(method.change_points)
                transitions += len(method.transitions)
                ignored += method.ignored_count
        out.update(
            places=places,
            change_points=change_points,
            transitions=transitions,
            ignored=ignored,
            revisits=revisits,
            frames_skipped=skipped,
            seconds=round(self.wall_seconds, 3),
        )
        return out


#: the counts of :meth:`AnnotateResult.totals` a log's ``topolog`` metadata records
RECORDED_COUNTS = ("frames", "streams", "places", "change_points", "transitions", "ignored",
                   "revisits", "frames_skipped")


def _recorded_counts(text: str | None) -> dict[str, int]:
    """Read the ``totals`` a log's metadata records (none from an older topolog: zeros)."""
    try:
        values = json.loads(text or "{}")
    except ValueError:
        return {}
    if not isinstance(values, dict):
        return {}
    return {k: v for k, v in values.items()
            if k in RECORDED_COUNTS and isinstance(v, int) and not isinstance(v, bool)}


def run_digest(
    parameters: dict[str, Any], method: str, cameras: Sequence[str], depth: str | None
) -> str:
    """Digest what determines a run's output, for batch resume.

    A log whose ``topolog`` metadata carries the same digest is skipped: the digest covers the
    topolog version, the parameters, the method asked for, the cameras and the depth pairing.

    Parameters
    ----------
    parameters : dict of str to Any
        The run's parameters; must be JSON-serialisable.
    method : str
        The method asked for (``place``, ``gist``, ``bubble`` or ``all``).
    cameras : sequence of str
        The camera streams used, in order.
    depth : str or None
        The depth pairing asked for (``"auto"``, a depth topic, or None): bubble space reads it.

    Returns
    -------
    str
        The first 16 hex digits of the SHA-256 of the five as sorted-key JSON.
    """
    payload = json.dumps(
        {
            "version": __version__,
            "parameters": parameters,
            "methods": [method],
            "cameras": list(cameras),
            "depth": depth,
        },
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def annotate_log(
    path: str | Path,
    spec: RunSpec | None = None,
    *,
    output: str | Path | None = None,
    overwrite: bool = False,
    progress: bool | None = None,
    skip_if_current: bool = False,
    on_frame: Callable[[int], None] | None = None,
    live: LiveAnnotations | None = None,
    sidecar: bool = False,
) -> AnnotateResult:
    """Annotate one log: every (or the chosen) camera stream with every method its data allows.

    Parameters
    ----------
    path : str or Path
        MCAP file, ROS1 bag, or rosbag2 folder / file; or the URL of an MCAP file in object
        storage (``s3://bucket/run.mcap``: read by range requests, annotated into a sidecar).
    spec : RunSpec, optional
        What to compute (cameras, depth, method, parameters, real time); the defaults when None.
    output : str or Path, optional
        Write a copy with the annotations there instead of appending in place (with ``sidecar``:
        write the sidecar there, a local path or a URL).
    overwrite : bool
        Replace an existing output file (with ``sidecar``: also a file that is not a sidecar; a
        sidecar is always replaced, as an in-place append replaces its earlier annotations).
    progress : bool or None
        Draw a progress bar (None: when stderr is a terminal).
    skip_if_current : bool
        Do nothing when the log already carries annotations of this version and parameters.
    on_frame : callable(frames), optional
        Called after each frame with the number of frames done so far in this log (all streams),
        e.g. a batch worker reporting progress.
    live : topolog.live.publish.LiveAnnotations, optional
        With ``spec.realtime``: publish the run live as it goes (``annotate --realtime --live``),
        the camera's messages and every channel the file gets.
    sidecar : bool
        Leave an MCAP log untouched and write only topolog's channels into
        ``<name>.topolog.mcap`` beside it (or ``output``); see :mod:`topolog.output.sidecar`. A
        ROS bag is never modified anyway: it gets its converted copy as without ``sidecar``.

    Returns
    -------
    AnnotateResult

    Raises
    ------
    TopologError
        Unreadable input (nothing is written), no image stream, a locked log, bad parameters.
    """
    from topolog.channels.write import write_annotations
    from topolog.output import read_topolog_metadata, recover
    from topolog.recording import open_recording, select_cameras
    from topolog.recording.poses import read_poses
    from topolog.recording.remote import is_url, url_name

    started = time.perf_counter()
    remote = is_url(path)
    source: Path | str = str(path) if remote else Path(path)
    if remote and not sidecar:
        raise OutputError(
            "is in object storage, where nothing is annotated in place (and a copy would fetch "
            "all of it): pass --sidecar, or --output-dir to topolog batch", source,
        )
    if spec is not None and not isinstance(spec, RunSpec):
        from topolog.errors import ParameterError

        raise ParameterError(f"spec must be a RunSpec (e.g. RunSpec(method='gist')), got {spec!r}")
    spec = spec or RunSpec()
    params = spec.parameters
    resolved = params.resolved(execution=False)
    if isinstance(source, Path) and not sidecar and _is_mcap(source):
        # An interrupted append leaves the log cut short until it is restored: restore it before
        # reading (this also refuses, with a clear message, a log another process is annotating).
        # A sidecar run never writes the log: its sink refuses one with a journal instead.
        outcome = recover(source)
        if not outcome.startswith("nothing"):
            log.warning("%s: %s", source, outcome)
    with open_recording(source) as recording:
        sidecar = sidecar and recording.format == "mcap"  # a bag is converted, never modified
        target = sidecar_target(source, output, recording.format, sidecar)
        if isinstance(target, Path):
            # the log itself is a target only of an MCAP append in place (journaled); a sidecar
            # or a bag's conversion written over it would replace the recording
            reads = (source,) if sidecar or recording.format != "mcap" else ()
            if (recording.format == "mcap" and not sidecar
                    and os.path.abspath(target) == os.path.abspath(sidecar_path(source))):
                raise OutputError("is the name of the log's sidecar (what annotate --sidecar "
                                  "writes, and evaluate and merge read): name another file",
                                  target)
            target = renamed_output(target, inputs=reads)
        streams = select_cameras(recording.streams(), spec.cameras, source)
        recording.check_depth(spec.depth)  # (else only the bubble detector, which pairs, says)
        topics = [s.topic for s in streams]
        digest = run_digest(resolved, spec.method, topics, spec.depth)
        result = AnnotateResult(input=source, output=target or source, sidecar=sidecar)
        if skip_if_current:
            existing = (current_sidecar(target, source, recording.remote) if sidecar else
                        _existing_metadata(Path(target or source), read_topolog_metadata))
            if existing is not None and existing.get("run_digest") == digest:
                result.skipped = True
                result.recorded = _recorded_counts(existing.get("totals"))
                result.wall_seconds = time.perf_counter() - started
                return result
        if (not sidecar and isinstance(target, Path) and target.exists() and not overwrite
                and recording.format == "mcap"):
            if isinstance(source, Path) and os.path.samefile(target, source):
                raise OutputError("is the log itself: to annotate it in place, leave --output "
                                  "out", target)
            raise OutputError("exists; pass --force to overwrite it", target)

        with AnnotationTarget(source, recording.format, target, overwrite, sidecar=sidecar,
                              log_file=recording.remote) as open_sink:
            with open_sink() as sink:
                # The robot's positions, to draw each place graph on its path (None: no poses).
                poses = read_poses(recording)
                if live is not None:
                    from topolog.live.run import attach, mcap_schemas, raw_topics

                    live.poses = poses
                    # A log in object storage is not republished raw (a second read of it).
                    schemas = (mcap_schemas(source, raw_topics(streams, depth=True))
                               if isinstance(source, Path) else {})
                    attach(live, recording, streams, schemas, spec.method)
                graphs: dict[str, dict[str, Any]] = {}
                ran: dict[str, list[str]] = {}
                done = 0
                unused: list[str] = []  # why each camera stream gave nothing
                for info in streams:
                    methods, notes = choose_methods(info, spec.method)
                    result.notes += notes
                    for note in notes:
                        log.info("%s", note)
                    if not methods:
                        unused += notes
                        continue
                    with Progress(max(int(info.duration_ns), 1), info.topic,
                                  enabled=progress) as bar:
                        stream = run_stream(
                            recording, info, spec, methods=methods,
                            on_frame=_ticker(bar, on_frame, done), observer=live,
                        )
                    if stream.n_frames == 0:
                        # Empty annotations would say "no places here", which nobody measured.
                        log.warning("%s: %s: %s; nothing written for it", source, info.topic,
                                    _nothing_decoded(stream))
                        unused.append(f"{info.topic}: {_nothing_decoded(stream)}")
                        result.notes.append(unused[-1])
                        continue
                    done += stream.n_frames
                    result.streams.append(stream)
                    ran[info.topic] = list(stream.methods)
                    drawn = write_annotations(
                        sink, stream, poses=poses, skipped=recording.stats.skipped_frames
                    )
                    if drawn is not None:
                        graphs[info.topic] = {"frame_id": drawn.frame_id, "how": drawn.how,
                                              "place_frame": drawn.place_frame,
                                              "extent": list(drawn.extent)}
                if not result.streams:
                    # Raised inside the sink: it rolls back, the log keeps its bytes.
                    raise RecordingError(_nothing_left(unused, len(streams)), source)
                sink.set_metadata(
                    "topolog",
                    {
                        "version": __version__,
                        "run_digest": digest,
                        "parameters": json.dumps(resolved, sort_keys=True),
                        "method": spec.method,
                        "methods": json.dumps(ran, sort_keys=True),
                        "cameras": json.dumps([s.topic for s in result.streams]),
                        "input": url_name(str(source)) if remote else Path(source).name,
                        "input_format": recording.format,
                        "graph": json.dumps(graphs, sort_keys=True),
                        "totals": json.dumps({k: v for k, v in result.totals().items()
                                              if k in RECORDED_COUNTS}, sort_keys=True),
                    },
                )
        if recording.remote is not None:
            result.transfer = recording.remote.transfer()
            log.info("%s", describe_transfer(result.transfer))
    result.wall_seconds = time.perf_counter() - started
    return result


def _nothing_decoded(stream: StreamResult) -> str:
    """Why a stream produced no frame, from its read counters."""
    skipped = int(stream.stats.get("frames_skipped", 0))
    chunks = int(stream.stats.get("corrupt_chunks", 0))
    timeless = int(stream.stats.get("frames_out_of_time", 0))
    if skipped and timeless == skipped and not chunks:  # well-formed frames at impossible times
        return (f"none of its {skipped} frames has a log time topolog can hold (before 1970 or "
                "past the year 2262, as int64 ns)")
    what = f"none of its frames could be decoded ({skipped} skipped as corrupt"
    return what + (f", {chunks} corrupt chunks)" if chunks else ")")


def _nothing_left(notes: Sequence[str], n_streams: int) -> str:
    """Word the one-line error of a run where no camera stream gave a frame.

    Parameters
    ----------
    notes : sequence of str
        The run's notes; the first is quoted, and the rest are counted.
    n_streams : int
        The number of camera streams the run tried.

    Returns
    -------
    str
        The error message, ending with "nothing written".
    """
    first = f" ({notes[0]}" + (f"; {len(notes) - 1} more" if len(notes) > 1 else "") + ")"
    return (f"no frame of its {n_streams} camera stream{'s' if n_streams > 1 else ''} could be "
            f"used{first if notes else ''}; nothing written")


def _ticker(
    bar: Progress, on_frame: Callable[[int], None] | None, before: int
) -> Callable[[int, int], None]:
    """Build a ``run_stream`` frame callback: move ``bar``, and report the log's frames so far.

    ``bar`` moves by log time since the stream's first frame; ``on_frame`` gets ``before`` (the
    frames of the log's earlier streams) plus this stream's count.
    """
    first: list[int] = []

    def tick(log_time: int, n: int) -> None:
        if not first:
            first.append(log_time)
        bar.update(log_time - first[0])
        if on_frame is not None:
            on_frame(before + n)

    return tick


def _is_mcap(path: Path) -> bool:
    from topolog.recording.mcap import MAGIC

    if not path.is_file():  # a FIFO would block open(); open_recording says what it is
        return False
    try:
        with open(path, "rb") as handle:
            return handle.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


def _existing_metadata(
    path: Path, reader: Callable[[Path], dict[str, str] | None]
) -> dict[str, str] | None:
    try:
        return reader(path) if path.is_file() else None
    except Exception:  # an unreadable previous output is simply not current
        return None
