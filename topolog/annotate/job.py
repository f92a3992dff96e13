"""``topolog annotate``: run the pipeline on a log and append the results to it, safely.

:func:`annotate_log` is the one per-log function behind ``topolog annotate`` and ``topolog batch``.

Where the annotations go
------------------------
* An MCAP input is appended to in place (journaled; see :mod:`topolog.output.mcap_append`), or
  copied to ``output`` with the annotations when given.
* A ROS1 bag or a rosbag2 input is never modified: its messages are converted into
  ``<name>.topolog.mcap`` beside it (or ``output``), and the annotations are appended to that file.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from topolog import __version__
from topolog.annotate.progress import Progress
from topolog.errors import OutputError, RecordingError
from topolog.pipeline import StreamResult, choose_methods, run_stream
from topolog.pipeline.params import Parameters

log = logging.getLogger(__name__)


@dataclass
class AnnotateResult:
    """What one ``annotate`` run did.

    Attributes
    ----------
    input : Path
    output : Path
        The file that carries the annotations (the input itself for an in-place append).
    streams : list of StreamResult
    notes : list of str
        Things the run could not do as asked (e.g. no depth for bubble space).
    wall_seconds : float
    skipped : bool
        True when the log already carried annotations of this version and parameters and the run
        was skipped (batch resume).
    """

    input: Path
    output: Path
    streams: list[StreamResult] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    wall_seconds: float = 0.0
    skipped: bool = False

    @property
    def frames(self) -> int:
        return sum(s.n_frames for s in self.streams)

    def totals(self) -> dict[str, Any]:
        """Counts for the summary line and the batch JSONL (JSON-able)."""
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
                ignored += len(method.ignored)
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


def default_output(path: Path, fmt: str) -> Path | None:
    """Where annotations of ``path`` go when no ``--output`` is given (None = in place)."""
    if fmt == "mcap":
        return None
    name = path.name[: -len(path.suffix)] if path.is_file() and path.suffix else path.name
    return path.parent / f"{name}.topolog.mcap"


def run_digest(parameters: dict[str, Any], methods: Sequence[str], cameras: Sequence[str]) -> str:
    """A short digest of what determines a run's output (version, parameters, methods, cameras)."""
    payload = json.dumps(
        {
            "version": __version__,
            "parameters": parameters,
            "methods": list(methods),
            "cameras": list(cameras),
        },
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def annotate_log(
    path: str | Path,
    *,
    cameras: Sequence[str] = (),
    depth: str | None = "auto",
    method: str = "all",
    params: Parameters | None = None,
    output: str | Path | None = None,
    realtime: bool = False,
    speed: float = 1.0,
    progress: bool | None = None,
    force: bool = False,
    skip_if_current: bool = False,
) -> AnnotateResult:
    """Annotate one log: every (or the chosen) camera stream with every method its data allows.

    Parameters
    ----------
    path : str or Path
        MCAP file, ROS1 bag, or rosbag2 folder / file.
    cameras : sequence of str
        Image topics to process; all supported image streams when empty.
    depth : "auto", None or str
        Depth topic pairing (``auto``: the camera's own depth stream).
    method : {"all", "gist", "bubble"}
    params : Parameters, optional
    output : str or Path, optional
        Write a copy with the annotations there instead of appending in place.
    realtime, speed : bool, float
        Simulated real time (frames released at log-time pace, ``speed`` times faster).
    progress : bool or None
        Draw a progress bar (None: when stderr is a terminal).
    force : bool
        Overwrite an existing output file.
    skip_if_current : bool
        Do nothing when the log already carries annotations of this version and parameters.

    Returns
    -------
    AnnotateResult

    Raises
    ------
    TopologError
        Unreadable input (nothing is written), no image stream, a locked log, bad parameters.
    """
    from topolog.channels.write import write_annotations
    from topolog.output import AnnotationSink, read_topolog_metadata
    from topolog.recording import open_recording

    started = time.perf_counter()
    source = Path(path)
    params = params or Parameters()
    if realtime:
        # Real time can only normalise causally; record it so the stored parameters say what ran.
        params = params.with_values({"pipeline": {"normalization": "causal"}})
    resolved = params.resolved(execution=False)
    if _is_mcap(source):
        # An interrupted append leaves the log cut short until it is restored: restore it before
        # reading (this also refuses, with a clear message, a log another process is annotating).
        from topolog.output import recover

        outcome = recover(source)
        if not outcome.startswith("nothing"):
            log.warning("%s: %s", source, outcome)
    with open_recording(source) as recording:
        streams = [s for s in recording.streams() if not s.is_depth]
        if not streams:
            raise RecordingError("has no image stream to annotate (see `topolog info`)", source)
        if cameras:
            known = {s.topic: s for s in streams}
            missing = [c for c in cameras if c not in known]
            if missing:
                raise RecordingError(
                    f"has no image stream {missing[0]!r}; image streams: {', '.join(known)}", source
                )
            streams = [known[c] for c in cameras]
        unsupported = [s for s in streams if not s.supported]
        if cameras and unsupported:
            s = unsupported[0]
            raise RecordingError(
                f"{s.topic}: {s.reason or 'unsupported encoding ' + s.encoding}", source
            )
        for s in unsupported:
            log.warning("%s: skipping %s: %s", source, s.topic, s.reason or s.encoding)
        streams = [s for s in streams if s.supported]
        if not streams:
            raise RecordingError("has no image stream topolog can decode", source)

        topics = [s.topic for s in streams]
        digest = run_digest(resolved, [method], topics)
        target = Path(output) if output is not None else default_output(source, recording.format)
        result = AnnotateResult(input=source, output=target or source)
        if skip_if_current:
            existing = _existing_metadata(target or source, read_topolog_metadata)
            if existing is not None and existing.get("run_digest") == digest:
                result.skipped = True
                result.wall_seconds = time.perf_counter() - started
                return result
        if target is not None and target.exists() and not force and recording.format == "mcap":
            raise OutputError("exists; pass --force to overwrite it", target)

        with _annotation_target(source, recording, target, force) as sink_path:
            with AnnotationSink.open(sink_path[0], output=sink_path[1], force=True) as sink:
                for info in streams:
                    methods, notes = choose_methods(info, method)
                    result.notes += notes
                    for note in notes:
                        log.info("%s", note)
                    span = max(int(info.duration_ns), 1)
                    with Progress(span, info.topic, enabled=progress) as bar:
                        first: list[int] = []

                        def tick(
                            log_time: int, n: int, bar: Progress = bar, first: list[int] = first
                        ) -> None:
                            if not first:
                                first.append(log_time)
                            bar.update(log_time - first[0])

                        stream = run_stream(
                            recording,
                            info,
                            methods=methods,
                            params=params,
                            depth=depth,
                            realtime=realtime,
                            speed=speed,
                            on_frame=tick,
                        )
                    result.streams.append(stream)
                    write_annotations(sink, stream)
                sink.set_metadata(
                    "topolog",
                    {
                        "version": __version__,
                        "run_digest": digest,
                        "parameters": json.dumps(resolved, sort_keys=True),
                        "method": method,
                        "cameras": json.dumps(topics),
                        "input": source.name,
                        "input_format": recording.format,
                    },
                )
    result.wall_seconds = time.perf_counter() - started
    return result


def _is_mcap(path: Path) -> bool:
    try:
        with open(path, "rb") as handle:
            return handle.read(8) == b"\x89MCAP0\r\n"
    except OSError:
        return False


def _existing_metadata(path: Path, reader: Any) -> dict[str, str] | None:
    try:
        return reader(path) if path.is_file() else None  # type: ignore[no-any-return]
    except Exception:  # an unreadable previous output is simply not current
        return None


class _annotation_target:
    """Context giving ``(sink_input, sink_output)`` for the sink.

    For an MCAP input that is ``(input, output)``. For a bag or rosbag2 input the recording is first
    converted into a temporary MCAP beside the final output; the sink appends to it in place,
    and it is
    renamed to the final name only once complete, so the final name never holds a half-written file.
    """

    def __init__(self, source: Path, recording: Any, target: Path | None, force: bool) -> None:
        self.source, self.recording, self.target, self.force = source, recording, target, force
        self.temporary: Path | None = None

    def __enter__(self) -> tuple[Path, Path | None]:
        if self.recording.format == "mcap":
            return self.source, self.target
        from topolog.recording.convert import to_mcap

        assert self.target is not None
        if self.target.exists() and not self.force:
            raise OutputError("exists; pass --force to overwrite it", self.target)
        self.temporary = self.target.with_name(self.target.name + ".tmp")
        # A run killed earlier may have left its temporary conversion and that file's journal:
        # both are ours (the user's bag is never written to), so start afresh.
        from topolog.output.journal import journal_path, journal_temp_path

        for leftover in (journal_path(self.temporary), journal_temp_path(self.temporary)):
            leftover.unlink(missing_ok=True)
        to_mcap(self.source, self.temporary)
        return self.temporary, None

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if self.temporary is None:
            return
        if exc_type is None:
            os.replace(self.temporary, self.target)  # type: ignore[arg-type]
        else:
            self.temporary.unlink(missing_ok=True)
