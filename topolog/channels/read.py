"""Read an annotated log's topolog channels back into arrays, one record per camera.

``annotate`` writes, per camera, the raw descriptors, the detectors' internals, every detector
event and the primary method's place of each frame (:mod:`topolog.channels.write`). This module
reads exactly those topics back (only the chunks that hold them, through the MCAP chunk indexes; the
image chunks are never opened) so that ``evaluate`` and ``sweep`` work on what ``annotate``
computed, without decoding a single image.

Events are stored with the frames' own indices (``Frame.index``); here they are turned back into
positions ``0..N-1`` in the stream, the convention of the detectors and of the metrics. Each event
names the method that emitted it (``method``); a log annotated before the ``place`` method has no
such field, and there the kind tells (the Kalman detector, ``gist``, emits only change points, the
bubble-space detector only transitions, ignored frames and place starts). Which methods ran on a
camera is in the ``topolog`` metadata (``methods``); an older log's are its descriptor channels.
The ``place`` method's descriptors are the ``gist`` channel's.

:func:`results_from_stream` builds the same record from an in-memory pipeline run, so a log that
was never annotated is evaluated through the same code.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from topolog.channels.messages import topic_for
from topolog.detectors.events import (
    ChangePoint,
    Event,
    EventLog,
    Ignored,
    PlaceStarted,
    Transition,
)
from topolog.errors import RecordingError
from topolog.pipeline.options import DESCRIPTOR_OF, METHODS
from topolog.pipeline.params import Parameters, stage_defaults

if TYPE_CHECKING:
    from topolog.pipeline.results import StreamResult
    from topolog.recording import Recording

log = logging.getLogger(__name__)

#: descriptor width per method (``gist18``, ``bubble700``)
DESCRIPTOR_DIMS = {"gist": 18, "bubble": 700}
#: which method emits which kind of event, in logs whose events do not name it (module docstring)
EVENT_METHOD = {
    "change_point": "gist",
    "transition": "bubble",
    "ignored": "bubble",
    "place_started": "bubble",
}


@dataclass(frozen=True)
class CameraResults:
    """What topolog computed for one camera stream, as arrays over its ``N`` decoded frames.

    Attributes
    ----------
    camera : str
        The image topic.
    frame_indices : (N,) int64
        ``Frame.index`` of each decoded frame (gaps where frames were skipped).
    log_times, stamps : (N,) int64
        Nanoseconds.
    descriptors : dict of str to (N, D) float32
        Raw descriptor per frame, by method that ran (``gist`` and ``place``: the GIST, D = 18;
        ``bubble``: D = 700).
    eta00, variance : (N, 8) float32 or None
        The bubble features' mean deformation and surface variance (informativeness check).
    events : dict of str to EventLog
        Every detector event by method, frames as positions ``0..N-1``.
    node_ids : (N,) int64 or None
        Graph node of each frame for ``primary``, -1 in no place; None when unknown.
    primary : str or None
        The method whose places drive the place channel and graph.
    labels : dict of str to (N,) int64
        Graph node per frame for every method whose graph is known (the log stores the primary
        one's only; an in-memory run knows them all).
    """

    camera: str
    frame_indices: npt.NDArray[np.int64]
    log_times: npt.NDArray[np.int64]
    stamps: npt.NDArray[np.int64]
    descriptors: dict[str, npt.NDArray[np.float32]]
    eta00: npt.NDArray[np.float32] | None
    variance: npt.NDArray[np.float32] | None
    events: dict[str, EventLog]
    primary: str | None
    labels: dict[str, npt.NDArray[np.int64]] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        """Number of frames ``N``."""
        return int(self.log_times.size)

    @property
    def methods(self) -> tuple[str, ...]:
        """The methods that ran on this stream, in pipeline order."""
        return tuple(m for m in METHODS if m in self.descriptors)

    @property
    def node_ids(self) -> npt.NDArray[np.int64] | None:
        """(N,) int64: the primary method's graph node per frame, or None."""
        return None if self.primary is None else self.labels.get(self.primary)


@dataclass(frozen=True)
class LogResults:
    """The topolog data of one annotated log.

    Attributes
    ----------
    path : Path
    metadata : dict of str to str
        The ``topolog`` metadata record as stored.
    parameters : Parameters
        The parameters the log was annotated with (only the values that differ from today's
        defaults are kept as overrides).
    cameras : dict of str to CameraResults
        By image topic, in the order the log lists them.
    """

    path: Path
    metadata: dict[str, str]
    parameters: Parameters
    cameras: dict[str, CameraResults]


def is_annotated(path: str | Path) -> bool:
    """Tell whether ``path`` is an MCAP file carrying a ``topolog`` metadata record.

    Parameters
    ----------
    path : str or Path
        The file to look at; a file that cannot be opened, or does not start with the MCAP
        magic, is not annotated.

    Returns
    -------
    bool
        True when the file is an MCAP with a ``topolog`` metadata record.

    Raises
    ------
    OutputError
        When it looks like an MCAP file but its summary cannot be read.
    """
    from topolog.output import read_topolog_metadata
    from topolog.recording.mcap import MAGIC

    p = Path(path)
    try:
        with open(p, "rb") as handle:
            if handle.read(len(MAGIC)) != MAGIC:
                return False
    except OSError:
        return False
    return read_topolog_metadata(p) is not None


def stored_parameters(resolved_json: str, source: str | Path = "<metadata>") -> Parameters:
    """Rebuild the parameters from the ``parameters`` JSON that ``annotate`` stores.

    Values equal to today's defaults are left out, so that defaults keep their native types
    (tuples are stored as JSON lists); stages or names that no longer exist are skipped with a
    warning (a log annotated by another version).

    Parameters
    ----------
    resolved_json : str
        ``{stage: {name: value}}`` as JSON (:meth:`Parameters.resolved`).
    source : str or Path
        Named in warnings and errors.

    Returns
    -------
    params : Parameters
        Today's defaults with the stored values that differ from them.

    Raises
    ------
    RecordingError
        The JSON cannot be parsed or is not an object.
    """
    try:
        resolved = json.loads(resolved_json)
    except json.JSONDecodeError as error:
        raise RecordingError(
            f"topolog metadata: unreadable parameters JSON ({error})", source
        ) from None
    if not isinstance(resolved, dict):
        raise RecordingError("topolog metadata: parameters is not a JSON object", source)
    current = Parameters().resolved()
    values: dict[str, dict[str, Any]] = {}
    for stage, items in resolved.items():
        if stage not in current or not isinstance(items, dict):
            log.warning("%s: ignoring unknown parameter stage %r", source, stage)
            continue
        known = stage_defaults(stage)
        for name, value in items.items():
            if name not in known:
                log.warning("%s: ignoring unknown parameter %s.%s", source, stage, name)
            elif current[stage].get(name) != value:
                values.setdefault(stage, {})[name] = value
    return Parameters().with_values(values)


def annotated_topics(path: str | Path) -> list[str] | None:
    """List the camera topics an MCAP was annotated on, in log order.

    Parameters
    ----------
    path : str or Path
        The MCAP file.

    Returns
    -------
    list of str or None
        The topics from the ``topolog`` metadata's camera list; None when the file is not
        annotated (:func:`is_annotated`).

    Raises
    ------
    RecordingError
        The ``topolog`` metadata's camera list is not a JSON list of topics.
    """
    from topolog.output import read_topolog_metadata

    p = Path(path)
    if not is_annotated(p):
        return None
    metadata = read_topolog_metadata(p) or {}
    return _camera_list(metadata, p)


def _camera_list(metadata: dict[str, str], path: Path) -> list[str]:
    try:
        annotated = json.loads(metadata.get("cameras", "[]"))
    except json.JSONDecodeError:
        annotated = None
    if not isinstance(annotated, list) or not all(isinstance(c, str) for c in annotated):
        raise RecordingError("topolog metadata: cameras is not a JSON list of topics", path)
    return annotated


def read_results(path: str | Path, cameras: Sequence[str] = ()) -> LogResults:
    """Read the topolog channels of an annotated MCAP.

    Parameters
    ----------
    path : str or Path
        An MCAP file annotated by ``topolog annotate``.
    cameras : sequence of str
        Image topics to read (a leading ``/`` is optional); every annotated camera when empty.

    Returns
    -------
    LogResults

    Raises
    ------
    RecordingError
        The file is not annotated, a requested camera was not annotated, or the channels are
        inconsistent (e.g. descriptors of different frames).
    """
    from topolog.output import read_topolog_metadata
    from topolog.recording import open_recording, same_topic

    p = Path(path)
    metadata = read_topolog_metadata(p)
    if metadata is None:
        raise RecordingError("has no topolog annotations; run `topolog annotate` first", p)
    annotated = _camera_list(metadata, p)
    chosen = []
    for name in cameras:
        match = next((c for c in annotated if same_topic(c, name)), None)
        if match is None:
            raise RecordingError(
                f"camera {name!r} was not annotated; annotated cameras: "
                f"{', '.join(annotated) or 'none'}",
                p,
            )
        chosen.append(match)
    params = stored_parameters(metadata.get("parameters", "{}"), p)
    primary = str(params.resolved(["pipeline"])["pipeline"]["primary"])
    ran = methods_run(metadata, p)
    out: dict[str, CameraResults] = {}
    with open_recording(p) as recording:
        topics = recording.topics()
        for camera in chosen or annotated:
            out[camera] = _read_camera(recording, topics, camera, primary, p, ran.get(camera))
    return LogResults(path=p, metadata=metadata, parameters=params, cameras=out)


def methods_run(metadata: dict[str, str], path: str | Path) -> dict[str, tuple[str, ...]]:
    """Read the methods that ran on each camera from the ``topolog`` metadata's ``methods`` record.

    Parameters
    ----------
    metadata : dict of str to str
        The ``topolog`` metadata record.
    path : str or Path
        Named in errors.

    Returns
    -------
    dict of str to tuple of str
        By camera topic, in pipeline order; empty for a log annotated before the record existed
        (its descriptor channels tell).

    Raises
    ------
    RecordingError
        The record is not a JSON object of method lists.
    """
    text = metadata.get("methods")
    if text is None:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        value = None
    if not isinstance(value, dict) or not all(
        isinstance(v, list) and all(isinstance(m, str) for m in v) for v in value.values()
    ):
        raise RecordingError("topolog metadata: methods is not a JSON object of lists", path)
    return {str(k): tuple(m for m in METHODS if m in v) for k, v in value.items()}


def _messages(recording: Recording, topics: dict[str, str], topic: str) -> list[tuple[int, Any]]:
    if topic not in topics:
        return []
    return [(t, m) for t, m in recording.messages(topic) if isinstance(m, dict)]


def _read_camera(
    recording: Recording,
    topics: dict[str, str],
    camera: str,
    primary: str,
    path: Path,
    ran: tuple[str, ...] | None = None,
) -> CameraResults:
    """One camera's arrays, from its descriptor, detector, event and place channels.

    ``ran`` is the methods that ran (metadata); None: those with a descriptor channel.
    """
    frames: npt.NDArray[np.int64] | None = None
    times = stamps = np.zeros(0, np.int64)
    stored: dict[str, npt.NDArray[np.float32]] = {}
    for name, dim in DESCRIPTOR_DIMS.items():
        rows = _messages(recording, topics, topic_for(camera, name))
        if not rows:
            continue
        these = np.array([int(m["frame"]) for _, m in rows], np.int64)
        if frames is None:
            frames = these
            times = np.array([t for t, _ in rows], np.int64)
            stamps = np.array([_ns(m.get("timestamp")) for _, m in rows], np.int64)
        elif not np.array_equal(frames, these):
            raise RecordingError(
                f"{camera}: the {name} descriptors are for other frames than the first "
                "method's; annotate the log again",
                path,
            )
        stored[name] = _matrix([m for _, m in rows], dim, name, path)
    methods = ran if ran is not None else tuple(m for m in METHODS if m in stored)
    descriptors = {m: stored[DESCRIPTOR_OF[m]] for m in methods if DESCRIPTOR_OF[m] in stored}
    if frames is None:
        raise RecordingError(
            f"{camera}: no descriptor channel ({topic_for(camera, 'gist')} or "
            f"{topic_for(camera, 'bubble')}); annotate the log again",
            path,
        )
    position = _positions(frames)
    eta00 = variance = None
    if "bubble" in descriptors:
        eta00, variance = _bubble_extras(recording, topics, camera, position, len(frames), path)
    events: dict[str, EventLog] = {m: EventLog() for m in descriptors}
    for _, message in _messages(recording, topics, topic_for(camera, "change_point_events")):
        named = message.get("method")
        emitter = named if isinstance(named, str) else EVENT_METHOD.get(str(message.get("kind")))
        event = _event(message, position, times)
        if emitter in events and event is not None:
            events[emitter].append(event)
    labels: dict[str, npt.NDArray[np.int64]] = {}
    place = _messages(recording, topics, topic_for(camera, "place"))
    if place:
        nodes = np.full(len(frames), -1, np.int64)
        for _, message in place:
            i = position.get(int(message.get("frame", -1)))
            if i is not None:
                nodes[i] = int(message.get("node_id", -1))
        owner = primary if primary in descriptors else next(iter(descriptors))
        labels[owner] = nodes
    return CameraResults(
        camera=camera,
        frame_indices=frames,
        log_times=times,
        stamps=stamps,
        descriptors=descriptors,
        eta00=eta00,
        variance=variance,
        events=events,
        primary=next(iter(labels), None),
        labels=labels,
    )


def _ns(stamp: Any) -> int:
    """``{"sec": s, "nsec": n}`` → integer ns (0 when absent)."""
    if not isinstance(stamp, dict):
        return 0
    return int(stamp.get("sec", 0)) * 1_000_000_000 + int(stamp.get("nsec", 0))


def _positions(frames: npt.NDArray[np.int64]) -> dict[int, int]:
    """Frame index → position in the stream."""
    return {int(f): i for i, f in enumerate(frames.tolist())}


def _matrix(rows: list[Any], dim: int, what: str, path: Path) -> npt.NDArray[np.float32]:
    """Descriptor messages -> (N, dim) float32, exactly the values written.

    A value listed in a message's ``nonfinite`` (written as 0) becomes NaN, and so does a
    ``null`` (how logs annotated before the Foxglove-compatible schema stored one).
    """
    values = [r.get("values") for r in rows]
    if any(not isinstance(v, list) or len(v) != dim for v in values):
        raise RecordingError(f"{what} descriptors must be lists of {dim} values", path)
    # float() of None fails; earlier logs wrote non-finite values as null.
    if any(v is None for r in values for v in r):
        values = [[np.nan if v is None else v for v in r] for r in values]
    out = np.asarray(values, dtype=np.float32).reshape(-1, dim)
    for i, row in enumerate(rows):
        bad = row.get("nonfinite")
        if bad:
            out[i, [int(j) for j in bad if 0 <= int(j) < dim]] = np.nan
    return out


def _bubble_extras(
    recording: Recording,
    topics: dict[str, str],
    camera: str,
    position: dict[int, int],
    n: int,
    path: Path,
) -> tuple[npt.NDArray[np.float32] | None, npt.NDArray[np.float32] | None]:
    """Read the per-frame ``eta00`` and ``variance`` the detector channel carries.

    Parameters
    ----------
    recording : Recording
        The annotated log.
    topics : dict of str to str
        The log's topics (``Recording.topics()``); a missing detector channel gives None.
    camera : str
        The camera's image topic.
    position : dict of int to int
        Stream position of each ``Frame.index``.
    n : int
        Frames in the stream.
    path : Path
        Named in the warning about frames without the values.

    Returns
    -------
    eta00, variance : (n, D) float32 ndarray or None
        NaN where a frame has no message or a value was not finite; both None when the channel
        carries neither.
    """
    found: dict[str, npt.NDArray[np.float32]] = {}
    seen = np.zeros(n, bool)
    for _, message in _messages(recording, topics, topic_for(camera, "detector")):
        i = position.get(int(message.get("frame", -1)))
        if i is None or "eta00" not in message or "variance" not in message:
            continue
        nonfinite = set(message.get("nonfinite") or ())
        for name in ("eta00", "variance"):
            values = message[name]
            if name not in found:
                found[name] = np.full((n, len(values)), np.nan, np.float32)
            found[name][i] = [
                np.nan if v is None or f"{name}[{j}]" in nonfinite else v
                for j, v in enumerate(values)
            ]
        seen[i] = True
    if not found:
        return None, None
    if not seen.all():
        log.warning("%s: %s: %d frames have no eta00/variance", path, camera, int((~seen).sum()))
    return found["eta00"], found["variance"]


def _event(
    message: dict[str, Any], position: dict[int, int], times: npt.NDArray[np.int64]
) -> Event | None:
    """Turn a stored event (frames as ``Frame.index``) into the Event with stream positions.

    Parameters
    ----------
    message : dict of str to Any
        The decoded event message.
    position : dict of int to int
        Stream position of each ``Frame.index``.
    times : (n,) int64 ndarray
        Log time of each stream position, nanoseconds.

    Returns
    -------
    Event or None
        None for an unknown kind or a frame not in the stream.
    """

    def at(key: str) -> int | None:
        value = message.get(key)
        return None if value is None else position.get(int(value))

    kind = message.get("kind")
    index = at("frame")
    if index is None:
        return None
    if kind == "change_point":
        score = message.get("score")
        declared = at("declared_at")
        return ChangePoint(
            index=index,
            log_time=int(times[index]),
            score=float("nan") if score is None else float(score),
            declared_at=index if declared is None else declared,
            dimensions=tuple(int(d) for d in message.get("dimensions", [])),
        )
    if kind == "transition":
        end = at("end_frame")
        declared = at("declared_at")
        if end is None:
            return None
        return Transition(
            start=index,
            end=end,
            start_time=int(times[index]),
            end_time=int(times[end]),
            declared_at=end if declared is None else declared,
        )
    if kind == "ignored":
        return Ignored(index=index, reason=str(message.get("reason", "")))
    if kind == "place_started":
        info = message.get("info")
        return PlaceStarted(
            index=index, log_time=int(times[index]), info=info if isinstance(info, dict) else {}
        )
    return None


def _clamped(events: Iterable[Event], n: int) -> EventLog:
    """Events with ``declared_at`` capped at the last frame, as the log stores them.

    An event declared by ``finish()`` names the frame after the last one; a log can only stamp it
    on a frame that exists, so it records the last frame (:mod:`topolog.channels.write`).
    """
    last = max(n - 1, 0)
    out = EventLog()
    for event in events:
        if isinstance(event, ChangePoint | Transition) and event.declared_at > last:
            event = dataclasses.replace(event, declared_at=last)
        out.append(event)
    return out


def results_from_stream(stream: StreamResult) -> CameraResults:
    """Build the same record from an in-memory run (:class:`~topolog.pipeline.StreamResult`).

    Parameters
    ----------
    stream : StreamResult

    Returns
    -------
    CameraResults
        With only the primary method's graph labels, like a log holds, so that a log evaluated on
        the fly scores exactly what its annotated copy would.
    """
    methods = stream.methods
    bubble = methods.get("bubble")
    extras = bubble.extras if bubble is not None else {}
    primary = stream.primary
    return CameraResults(
        camera=stream.topic,
        frame_indices=np.asarray(stream.frame_indices, np.int64),
        log_times=np.asarray(stream.log_times, np.int64),
        stamps=np.asarray(stream.stamps, np.int64),
        # (whole arrays: results read back are for sweeps and reports, not the annotate path)
        descriptors={name: np.asarray(m.descriptors) for name, m in methods.items()},
        eta00=None if "eta00" not in extras else np.asarray(extras["eta00"]),
        variance=None if "variance" not in extras else np.asarray(extras["variance"]),
        events={name: _clamped(m.events, stream.n_frames) for name, m in methods.items()},
        primary=None if primary is None else primary.name,
        labels={} if primary is None else {primary.name: np.asarray(primary.labels, np.int64)},
    )
