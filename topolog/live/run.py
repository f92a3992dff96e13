"""The live runs behind ``topolog serve``, ``annotate --realtime --live`` and ``topolog live``.

* :func:`serve_log`: replay a log at its pace through the causal pipeline, publishing its camera
  messages and every topolog channel on a :class:`~topolog.live.LiveServer` as they are computed.
* :func:`live_run`: the same on a robot's live stream (a Foxglove WebSocket server), optionally
  recording what was received and computed into a new MCAP file.
* :func:`attach`: what both do to a recording before the pipeline reads it (also used by
  ``annotate --realtime --live``).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from topolog.live.publish import LiveAnnotations, LiveReport, LiveSink

if TYPE_CHECKING:
    from topolog.live.server import LiveServer
    from topolog.pipeline import RunSpec, StreamResult
    from topolog.recording import Recording
    from topolog.recording.frames import StreamInfo

log = logging.getLogger(__name__)


@dataclass
class LiveResult:
    """What a live run did.

    Attributes
    ----------
    streams : list of StreamResult
    reports : list of LiveReport
        How each stream kept up.
    notes : list of str
    recorded : Path or None
        The ``--record`` file.
    """

    streams: list[StreamResult] = field(default_factory=list)
    reports: list[LiveReport] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    recorded: Path | None = None


def raw_topics(streams: Sequence[StreamInfo], depth: bool) -> list[str]:
    """List the raw topics a live run republishes: cameras, camera infos, (``depth``) depths."""
    out: list[str] = []
    for info in streams:
        for topic in (info.topic, info.camera_info_topic, info.depth_topic if depth else None):
            if topic and topic not in out:
                out.append(topic)
    return out


def mcap_schemas(path: Path, topics: Sequence[str]) -> dict[str, tuple[str, str, str, bytes]]:
    """``topic -> (message encoding, schema name, schema encoding, schema)`` from an MCAP summary.

    Empty for a log without a summary, or that is not an MCAP file.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except (OSError, McapError, ValueError):
        return {}
    out: dict[str, tuple[str, str, str, bytes]] = {}
    for channel in (summary.channels.values() if summary else ()):
        if channel.topic in topics and channel.topic not in out:
            schema = summary.schemas.get(channel.schema_id) if summary else None
            out[channel.topic] = (channel.message_encoding, schema.name if schema else "",
                                  schema.encoding if schema else "", schema.data if schema else b"")
    return out


def attach(live: LiveAnnotations, recording: Recording, streams: Sequence[StreamInfo],
           schemas: dict[str, tuple[str, str, str, bytes]], method: str) -> list[str]:
    """Advertise every channel of the run on ``live`` and tap the recording to republish.

    The streams' raw topics and their topolog channels are all advertised before the first frame,
    so a client subscribed to them misses nothing.

    Parameters
    ----------
    live : LiveAnnotations
    recording : Recording
    streams : sequence of StreamInfo
        The camera streams the run processes.
    schemas : dict
        :func:`mcap_schemas` (or a live source's advertised channels) of those topics.
    method : str
        ``spec.method`` (which descriptor channels each stream gets).

    Returns
    -------
    list of str
        The raw topics that cannot be republished (no schema known), for a note.
    """
    missing = []
    for topic in raw_topics(streams, depth=True):
        if topic not in schemas:
            missing.append(topic)
            continue
        encoding, name, schema_encoding, data = schemas[topic]
        live.advertise_raw(topic, message_encoding=encoding, schema_name=name,
                           schema_encoding=schema_encoding, schema_data=data)
    from topolog.pipeline import choose_methods

    for info in streams:
        live.declare(info.topic, choose_methods(info, method)[0])
    recording.tap(live.raw)
    return missing


def _run_streams(recording: Recording, streams: Sequence[StreamInfo], spec: RunSpec,
                 live: LiveAnnotations, result: LiveResult) -> None:
    from topolog.pipeline import choose_methods, run_stream

    for info in streams:
        methods, notes = choose_methods(info, spec.method)
        result.notes += notes
        for note in notes:
            log.info("%s", note)
        result.streams.append(run_stream(recording, info, spec, methods=methods, observer=live))
    result.reports = list(live.reports)


def serve_log(path: str | Path, spec: RunSpec, server: LiveServer, *,
              drop_when_late: bool = False, wait: bool = False) -> LiveResult:
    """Replay a log at its pace (``spec.speed``) and publish the causal run live on ``server``.

    Parameters
    ----------
    path : str or Path
        An MCAP file, ROS 1 bag or rosbag2 (raw camera messages are republished from MCAP files;
        the others publish the topolog channels only).
    spec : RunSpec
        With ``realtime`` set.
    server : LiveServer
    drop_when_late : bool
        Skip to the newest waiting frame when the pipeline falls behind.
    wait : bool
        Start the replay once a client subscribed to the ``place`` channel of every stream.

    Returns
    -------
    LiveResult

    Raises
    ------
    TopologError
        Unreadable log, no image stream, unknown camera, bad parameters.
    """
    from topolog.channels.messages import topic_for
    from topolog.recording import open_recording, select_cameras
    from topolog.recording.poses import read_poses

    source = Path(path)
    result = LiveResult()
    with open_recording(source) as recording:
        streams = select_cameras(recording.streams(), spec.cameras, source)
        live = LiveAnnotations(LiveSink(server), drop_when_late=drop_when_late,
                               poses=read_poses(recording))
        missing = attach(live, recording, streams, mcap_schemas(source, raw_topics(streams, True)),
                         spec.method)
        if missing:
            result.notes.append(f"not republished (no schema in the log): {', '.join(missing)}")
        if wait:
            log.info("waiting for a client to subscribe")
            server.wait_for_subscribers(1, topics=[topic_for(s.topic, "place") for s in streams])
        _run_streams(recording, streams, spec, live, result)
    return result


def check_record(record: Path, overwrite: bool) -> Path:
    """Refuse a ``--record`` file that cannot be written, before anything connects.

    Returns
    -------
    Path
        Where the recording goes (the file a symbolic link names: the link stays).

    Raises
    ------
    OutputError
        ``record`` is no file name, a folder, a device or a pipe, exists (without
        ``overwrite``), or its folder is missing or not writable.
    """
    from topolog.errors import OutputError
    from topolog.output.targets import renamed_output

    target = renamed_output(record)
    if os.path.exists(record) and not overwrite:
        raise OutputError("exists; pass --force to overwrite it", record)
    if not os.path.isdir(target.parent):
        raise OutputError("has no such parent directory", record)
    if not os.access(target.parent, os.W_OK):
        raise OutputError("cannot be written: its folder is not writable", record)
    return target


def live_run(url: str, spec: RunSpec, server: LiveServer, *, depth: str | None = None,
             record: Path | None = None, overwrite: bool = False, drop_when_late: bool = False,
             connect_timeout: float = 10.0, idle_timeout: float | None = None,
             **source_options: Any) -> LiveResult:
    """Annotate a live robot stream and publish the results on ``server`` (``topolog live``).

    Parameters
    ----------
    url : str
        ``ws://HOST:PORT`` of the robot's Foxglove WebSocket server.
    spec : RunSpec
        One camera in ``spec.cameras``; ``realtime`` set.
    server : LiveServer
        Where the results go (the camera's messages are republished there too).
    depth : str, optional
        Depth topic to subscribe to and pair.
    record : Path, optional
        Write every republished and computed message into this new MCAP file.
    overwrite : bool
        Replace an existing ``record`` file.
    drop_when_late : bool
    connect_timeout : float
        Seconds to wait for the server and the camera's first advertisement.
    idle_timeout : float, optional
        End when no frame came for this many seconds (default: run until Ctrl-C).
    **source_options
        Passed to :class:`~topolog.live.LiveSource` (reconnection backoff, buffer bounds).

    Returns
    -------
    LiveResult

    Raises
    ------
    TopologError
        The server is unreachable, the camera is not advertised, ``record`` exists.
    """
    from topolog.live.source import LiveSource
    from topolog.recording import select_cameras
    from topolog.recording.recording import Recording
    from topolog.recording.stats import ReadStats

    camera = spec.cameras[0]
    if record is not None:
        record = check_record(record, overwrite)
    info_topic = _info_topic(camera)
    topics = [camera, info_topic] + ([depth] if depth else [])
    result = LiveResult()
    with ExitStack() as stack:
        source = LiveSource(url, topics, wait_topics=[camera], connect_timeout=connect_timeout,
                            **source_options)
        recording = stack.enter_context(Recording(url, source, ReadStats()))
        streams = select_cameras(recording.streams(), [camera], url)
        also = stack.enter_context(_RecordFile(record)) if record else None
        live = LiveAnnotations(LiveSink(server, also=also), drop_when_late=drop_when_late,
                               pace=False, source_dropped=lambda: source.dropped,
                               idle_timeout=idle_timeout)
        advertised = {t: (c.encoding, c.schema_name, c.schema_encoding, c.schema)
                      for t, c in source.client.known_topics().items()}
        attach(live, recording, streams, advertised, spec.method)
        _run_streams(recording, streams, spec, live, result)
        if also is not None:
            also.set_metadata("topolog_live", {"source": url, "camera": camera})
    result.recorded = record
    return result


def _info_topic(camera: str) -> str:
    """Guess the camera-info topic of an image topic (``.../image_raw`` -> ``.../camera_info``)."""
    parent = camera.rstrip("/").rsplit("/", 1)[0]
    if parent.endswith("/image"):  # /camera/image/compressed -> /camera/camera_info
        parent = parent[: -len("/image")]
    return f"{parent}/camera_info"


class _RecordFile:
    """An :class:`~topolog.output.AnnotationSink` on a new MCAP file, renamed into place when done.

    The file starts as an empty indexed MCAP under a new temporary name beside ``record``
    (:func:`~topolog.fileio.exclusive_temp`); the sink appends to it with the same checks and
    journal as every topolog output, and only a file whose commit succeeded gets the final name
    (an earlier recording there, replaced with ``--force``, stays until then).
    """

    def __init__(self, record: Path) -> None:
        self.record = record
        self.temporary: Path | None = None
        self._sink: Any = None

    def __enter__(self) -> Any:
        from mcap.writer import Writer

        from topolog.errors import OutputError
        from topolog.fileio import exclusive_temp, remove_dead_temps
        from topolog.output import AnnotationSink

        remove_dead_temps(self.record)
        try:
            fd, self.temporary = exclusive_temp(self.record)
        except OSError as error:
            raise OutputError(f"cannot write ({error.strerror or error})", self.record) from None
        try:
            with os.fdopen(fd, "wb") as f:
                writer = Writer(f)
                writer.start(profile="", library="topolog live")
                writer.finish()
            self._sink = AnnotationSink.open(self.temporary, force=True)
            return self._sink.__enter__()
        except BaseException:
            self.temporary.unlink(missing_ok=True)
            raise

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        from topolog.output.interrupt import Terminated, shielded

        assert self.temporary is not None
        if exc_type is not None and issubclass(exc_type, (KeyboardInterrupt, Terminated)):
            # (a second Ctrl-C while the places were being finished after the first one)
            log.warning("%s: interrupted again while finishing: the recording is not written",
                        self.record)
        try:
            if exc_type is None:
                with shielded():  # a Ctrl-C now is taken once the recording is in place
                    self._sink.__exit__(None, None, None)
                    os.replace(self.temporary, self.record)
                return
            self._sink.__exit__(exc_type, exc, tb)  # the rollback
        except BaseException:
            self.temporary.unlink(missing_ok=True)
            raise
        self.temporary.unlink(missing_ok=True)
