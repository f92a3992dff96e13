"""Publish a real-time run's channels live, as they are computed (issue 16).

:class:`LiveAnnotations` watches :func:`topolog.pipeline.run_stream` (it is its
:class:`~topolog.pipeline.run.StreamObserver`) and publishes, on a :class:`LiveSink`, the same
topics with the same schemas and message encoders as the file outputs
(:mod:`topolog.channels.write`), each message at its frame's log time:

* at each frame's release: the camera's raw messages up to it (image, depth, camera info), as read
  from the log or the live source (:meth:`LiveAnnotations.raw`);
* after its detection: its ``gist`` / ``bubble`` descriptor and its ``detector`` state, the events
  the detectors declared on it (``change_point_events``, ``change_points``), and its ``status``;
* when a segment closes (:class:`~topolog.pipeline.online_places.OnlinePlaces`): ``place`` and
  ``place_overlay`` of every frame whose place became final (exactly what the file of the run
  holds: also the empty overlay of each image message that did not decode, in its time order),
  and a ``place_graph`` / ``place_frame`` snapshot per new segment. The graph is laid out
  as it stands then; the file lays out the final graph, so node positions may differ.

A frame's place is final only when its segment closes: it arrives after the frame, by the
detector's delay plus the rest of the segment. ``status`` tells how the run keeps up.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from topolog.channels.messages import (
    CHANNELS,
    STATUS_CHANNEL,
    descriptor_message,
    detector_message,
    frame_transform_message,
    overlay_message,
    status_message,
)
from topolog.channels.write import (
    DESCRIPTOR_NAMES,
    detector_values,
    event_messages,
    graph_snapshots,
    layout_graph,
    place_frame_id,
    place_messages,
    snapshot_messages,
)
from topolog.growable import GrowableRows
from topolog.live.pace import FrameQueue
from topolog.pipeline.options import DESCRIPTOR_OF, METHODS
from topolog.places.graph import place_rows
from topolog.recording.frames import Frame, StreamInfo
from topolog.recording.stats import SkippedFrame

if TYPE_CHECKING:
    from topolog.live.server import LiveChannel, LiveServer
    from topolog.pipeline.detection import Detectors
    from topolog.pipeline.results import StreamResult
    from topolog.recording.poses import PoseTrack

log = logging.getLogger(__name__)

#: The topolog channels of a camera a live run publishes, in order (``status`` last).
LIVE_SUFFIXES = ("detector", "change_points", "change_point_events", "place", "place_overlay",
                 "place_graph", "place_frame")


class LiveSink:
    """The ``add_channel`` / ``write`` interface of an annotation sink, over a :class:`LiveServer`.

    Parameters
    ----------
    server : LiveServer
    also : object, optional
        Another sink (an :class:`~topolog.output.AnnotationSink`) that gets every channel and
        message too (``topolog live --record``).
    """

    def __init__(self, server: LiveServer, also: Any = None) -> None:
        self.server = server
        self.also = also
        self._channels: list[LiveChannel] = []
        self._also_ids: list[int] = []
        self._topics: dict[str, int] = {}
        self._lock = threading.Lock()

    def add_channel(self, topic: str, *, message_encoding: str, schema_name: str,
                    schema_encoding: str, schema_data: bytes) -> int:
        """Advertise a channel (once per topic) and return its id for :meth:`write`."""
        with self._lock:
            if topic in self._topics:
                return self._topics[topic]
            channel = self.server.add_channel(topic, message_encoding=message_encoding,
                                              schema_name=schema_name,
                                              schema_encoding=schema_encoding,
                                              schema=schema_data)
            if self.also is not None:
                self._also_ids.append(self.also.add_channel(
                    topic, message_encoding=message_encoding, schema_name=schema_name,
                    schema_encoding=schema_encoding, schema_data=schema_data))
            self._channels.append(channel)
            self._topics[topic] = len(self._channels) - 1
            return self._topics[topic]

    def write(self, channel_id: int, log_time: int, data: bytes) -> None:
        """Publish one message (and write it to the other sink)."""
        self._channels[channel_id].publish(log_time, data)
        if self.also is not None:
            with self._lock:
                self.also.write(self._also_ids[channel_id], log_time, data)

    @property
    def published(self) -> int:
        """Messages published so far."""
        return sum(c.published for c in self._channels)


@dataclass
class LiveReport:
    """How one stream of a live run kept up (printed at the end; ``status`` carries it live).

    Attributes
    ----------
    topic : str
    frames : int
        Frames detected.
    skipped : int
        Frames skipped by ``--drop-when-late``.
    max_queue : int
        Most frames waiting at once.
    source_dropped : int
        Messages a live source lost before topolog read them.
    latency_median_ms, latency_p99_ms : float
        From each frame's release to the end of its detection.
    place_delay_median_ms : float
        From each frame's release to the publication of its place.
    ended : str
        Why the stream ended early (``idle``, ``interrupted``), else ``""``.
    """

    topic: str
    frames: int = 0
    skipped: int = 0
    max_queue: int = 0
    source_dropped: int = 0
    latency_median_ms: float = 0.0
    latency_p99_ms: float = 0.0
    place_delay_median_ms: float = 0.0
    ended: str = ""

    def line(self) -> str:
        """One line for the terminal."""
        end = f", ended: {self.ended}" if self.ended else ""
        return (f"{self.topic}: live: {self.frames} frames, {self.skipped} skipped by policy, "
                f"queue max {self.max_queue}, source lost {self.source_dropped}, latency median "
                f"{self.latency_median_ms:.1f} ms p99 {self.latency_p99_ms:.1f} ms, place after "
                f"{self.place_delay_median_ms:.0f} ms (median){end}")


class LiveAnnotations:
    """Publish a real-time run as it goes (see the module docstring).

    Parameters
    ----------
    sink : LiveSink
    drop_when_late : bool
        Skip to the newest waiting frame when the pipeline is behind (counted, published).
    pace : bool
        Release frames at their log-time pace (a replayed log); False for a live source.
    poses : PoseTrack, optional
        Lay the graph out on the robot's path.
    source_dropped : callable, optional
        Returns how many messages the source lost so far (:attr:`LiveSource.dropped`).
    idle_timeout : float, optional
        End a stream after this many seconds without a frame.
    """

    def __init__(self, sink: LiveSink, *, drop_when_late: bool = False, pace: bool = True,
                 poses: PoseTrack | None = None,
                 source_dropped: Callable[[], int] | None = None,
                 idle_timeout: float | None = None) -> None:
        self.sink = sink
        self.drop_when_late = drop_when_late
        self.pace = pace
        self.poses = poses
        self.source_dropped = source_dropped or (lambda: 0)
        self.idle_timeout = idle_timeout
        self.reports: list[LiveReport] = []
        self._raw: list[tuple[str, int, bytes]] = []
        self._raw_lock = threading.Lock()
        self._raw_channels: dict[str, int] = {}
        self._raw_meta: dict[str, tuple[str, str, str, bytes]] = {}

    # ------------------------------------------------------------------------------ raw messages
    def advertise_raw(self, topic: str, *, message_encoding: str, schema_name: str,
                      schema_encoding: str, schema_data: bytes) -> None:
        """Declare a raw topic (a camera, its depth or camera info) to republish."""
        self._raw_channels[topic] = self.sink.add_channel(
            topic, message_encoding=message_encoding, schema_name=schema_name,
            schema_encoding=schema_encoding, schema_data=schema_data)

    def raw(self, topic: str, log_time: int, data: memoryview | None) -> None:
        """Take one raw message as it is read, to publish it with the frames' releases.

        It goes out when a frame at least as late is released, so images go out at their pace and
        in log-time order.
        """
        if data is None or topic not in self._raw_channels:
            return
        with self._raw_lock:
            self._raw.append((topic, int(log_time), bytes(data)))

    def _flush_raw(self, upto: int | None) -> None:
        with self._raw_lock:
            if upto is None:
                due, self._raw = self._raw, []
            else:
                due = [m for m in self._raw if m[1] <= upto]
                self._raw = [m for m in self._raw if m[1] > upto]
        for topic, log_time, data in sorted(due, key=lambda m: m[1]):
            self.sink.write(self._raw_channels[topic], log_time, data)

    def declare(self, camera: str, methods: Sequence[str]) -> dict[str, int]:
        """Advertise a camera's topolog channels (before the run: clients subscribe first).

        Returns
        -------
        dict of str to int
            Channel id by suffix (``status`` included).
        """
        channel = {d: CHANNELS[d].add_to(self.sink, camera)
                   for d in dict.fromkeys(DESCRIPTOR_OF[m] for m in methods)}
        for suffix in LIVE_SUFFIXES:
            channel[suffix] = CHANNELS[suffix].add_to(self.sink, camera)
        channel["status"] = STATUS_CHANNEL.add_to(self.sink, camera)
        return channel

    # ------------------------------------------------------------------------------ observer
    def start(self, info: StreamInfo, methods: Sequence[str], detectors: Detectors,
              reduce: int, skipped: Sequence[SkippedFrame] = ()) -> None:
        """Declare the camera's channels and reset the per-stream state.

        ``skipped`` is the reader's list of the frames that failed to decode, as it grows
        (:attr:`~topolog.recording.stats.ReadStats.skipped_frames`): each gets its empty overlay.
        """
        from topolog.pipeline.options import PipelineOptions

        camera = info.topic
        self.camera = camera
        self.detectors = detectors
        self.reduce = reduce
        self.methods = [m for m in METHODS if m in methods]
        primary = PipelineOptions(**detectors.params.kwargs("pipeline")).primary
        self.primary: str | None = primary if primary in self.methods else next(
            iter(self.methods), None)
        self.channel = self.declare(camera, self.methods)
        # One value a frame for the whole run (a live run can last a day): NumPy columns, whose
        # whole-array views cost nothing to take at every frame (a list's np.asarray is O(N)).
        self.frames = GrowableRows((), np.int64)
        self.times = GrowableRows((), np.int64)
        self.stamps = GrowableRows((), np.int64)
        self.heights = GrowableRows((), np.int64)
        self.releases = GrowableRows((), np.float64)
        self.latencies = GrowableRows((), np.float64)
        self.place_delays = GrowableRows((), np.float64)
        self._latency_figures = (0.0, 0.0)  # median, p99 (ms) at the last refresh
        self._latency_figures_at = 0  # frames at that refresh
        self.events_done = dict.fromkeys(self.methods, 0)
        self.skipped = skipped
        self.skipped_seen = 0  # entries of ``skipped`` taken into ``skipped_due``
        self.skipped_due: list[SkippedFrame] = []  # this camera's, not yet published
        self.placed = 0
        self.segments_drawn = 0
        self.child = place_frame_id(camera)
        self.queue = FrameQueue(pace=self.pace, drop_when_late=self.drop_when_late,
                                on_release=self._released, idle_timeout=self.idle_timeout,
                                end_on_interrupt=not self.pace)
        self.report = LiveReport(camera)
        self.reports.append(self.report)

    def paced(self, frames: Any, speed: float, report: dict[str, Any], max_gap_s: float) -> Any:
        """Release the frames through a :class:`~topolog.live.pace.FrameQueue`."""
        return self.queue.paced(frames, speed, report, max_gap_s)

    def _released(self, frame: Frame) -> None:
        self._flush_raw(frame.log_time)

    def frame(self, position: int, frame: Frame, gist: np.ndarray | None, bubble: Any) -> None:
        """Publish what one frame's detection gave (see the module docstring)."""
        sink, channel = self.sink, self.channel
        at, stamp = int(frame.log_time), int(frame.stamp)
        self.frames.append(int(frame.index))
        self.times.append(at)
        self.stamps.append(stamp)
        self.heights.append(int(frame.image.shape[0]) * self.reduce)
        self.releases.append(self.queue.release)
        vectors = {"gist": gist, "bubble": None if bubble is None else bubble.invariants}
        # place works on the GIST of gist: one descriptor message per descriptor, not per method
        for name in dict.fromkeys(DESCRIPTOR_OF[m] for m in self.methods):
            if vectors[name] is not None:
                row = np.asarray(vectors[name], dtype=np.float32)
                sink.write(channel[name], at, descriptor_message(
                    row, frame=int(frame.index), stamp=stamp, descriptor=DESCRIPTOR_NAMES[name]))
        traces = self.detectors.traces
        extras = {} if bubble is None else {
            "eta00": np.asarray(bubble.eta00, dtype=np.float32),
            "variance": np.asarray(bubble.variance, dtype=np.float32)}
        values = detector_values(
            traces["gist"][position] if len(traces.get("gist", ())) > position else None,
            traces["bubble"][position] if len(traces.get("bubble", ())) > position else None,
            extras,
            traces["place"][position] if len(traces.get("place", ())) > position else None)
        if values:
            sink.write(channel["detector"], at, detector_message(
                frame=int(frame.index), stamp=stamp, detector="+".join(self.methods),
                values=values))
        self._publish_decided()
        latency = (time.perf_counter() - self.queue.release) * 1e3
        self.latencies.append(latency)
        self._status(int(frame.index), stamp, at, latency)

    def finish(self, result: StreamResult) -> None:
        """Publish what the end of the stream decided, and the stream's report."""
        self._publish_decided()
        self._publish_skipped(None)
        self._flush_raw(None)
        report = self.report
        report.ended = self.queue.ended
        if len(self.times):
            self._status(int(self.frames[-1]), int(self.stamps[-1]), int(self.times[-1]),
                         float(self.latencies[-1]) if len(self.latencies) else 0.0, final=True)
        if len(self.place_delays):
            report.place_delay_median_ms = float(np.median(self.place_delays.view))
        if self.placed != result.n_frames:  # pragma: no cover - OnlinePlaces finishes every frame
            log.warning("%s: %d of %d places published", self.camera, self.placed,
                        result.n_frames)

    # ------------------------------------------------------------------------------ publishing
    def _publish_decided(self) -> None:
        """Publish the new events, the places that became final and the new graph snapshots."""
        n = len(self.times)
        frames, stamps, times = self.frames.view, self.stamps.view, self.times.view
        for name in self.methods:
            events = self.detectors.events[name]
            for event in events[self.events_done[name]:]:
                for suffix, at, data in event_messages(event, frames, stamps, times,
                                                       f"{self.camera} ({name})", name):
                    self.sink.write(self.channel[suffix], at, data)
            self.events_done[name] = len(events)
        places = self.detectors.places.get(self.primary) if self.primary else None
        if places is None:
            return
        final = min(places.final, n)
        if final <= self.placed:
            return
        labels, ordinals, revisits = place_rows(places.graph, final)
        now = time.perf_counter()
        for i in range(self.placed, final):
            self._publish_skipped(int(times[i]))
            place, overlay = place_messages(frame=int(frames[i]), stamp=int(stamps[i]),
                                            node=int(labels[i]), ordinal=int(ordinals[i]),
                                            revisit=bool(revisits[i]),
                                            height=int(self.heights[i]))
            self.sink.write(self.channel["place"], int(times[i]), place)
            self.sink.write(self.channel["place_overlay"], int(times[i]), overlay)
            self.place_delays.append((now - float(self.releases[i])) * 1e3)
        self.placed = final
        self._publish_graph(places.graph, stamps, labels)

    def _publish_skipped(self, before: int | None) -> None:
        """Publish the empty overlay of each undecodable frame logged before ``before`` (None: all).

        Interleaved with the decided frames' overlays in log-time order, as the file holds them.
        """
        new = self.skipped[self.skipped_seen:]
        self.skipped_seen += len(new)
        self.skipped_due += [f for f in new if f.topic == self.camera]
        if not self.skipped_due:
            return
        self.skipped_due.sort(key=lambda f: f.log_time)
        heights = self.heights.view
        height = int(np.median(heights)) if len(heights) else 480
        n = 0
        for frame in self.skipped_due:
            if before is not None and frame.log_time >= before:
                break
            self.sink.write(self.channel["place_overlay"], int(frame.log_time),
                            overlay_message(stamp=int(frame.stamp), text=None,
                                            image_height=height))
            n += 1
        del self.skipped_due[:n]

    def _publish_graph(self, graph: Any, stamps: np.ndarray, labels: np.ndarray) -> None:
        layout = layout_graph(graph, stamps, self.poses)
        snapshots = graph_snapshots(graph, layout, since=self.segments_drawn)
        if self.segments_drawn == 0 and snapshots:
            first = layout.nodes.get(int(labels[0])) if int(labels[0]) >= 0 else None
            start = frame_transform_message(
                stamp=int(self.stamps[0]), parent_frame_id=layout.frame_id,
                child_frame_id=self.child, translation=first or (0.0, 0.0, 0.0))
            self.sink.write(self.channel["place_frame"], int(self.times[0]), start)
        for snapshot in snapshots:
            at = int(self.times[snapshot[0]])
            scene, transform = snapshot_messages(snapshot, layout, self.child,
                                                 int(self.stamps[snapshot[0]]))
            self.sink.write(self.channel["place_graph"], at, scene)
            if transform is not None:
                self.sink.write(self.channel["place_frame"], at, transform)
        self.segments_drawn += len(snapshots)

    def _status(self, frame: int, stamp: int, at: int, latency: float,
                final: bool = False) -> None:
        report, queue = self.report, self.queue
        report.frames = len(self.times)
        report.skipped = queue.skipped
        report.max_queue = queue.max_queued
        report.source_dropped = int(self.source_dropped())
        report.latency_median_ms, report.latency_p99_ms = self._latency_percentiles(final)
        self.sink.write(self.channel["status"], at, status_message(
            frame=frame, stamp=stamp, queue=queue.queued, max_queue=queue.max_queued,
            skipped=queue.skipped, source_dropped=report.source_dropped, latency_ms=latency,
            latency_median_ms=report.latency_median_ms, latency_p99_ms=report.latency_p99_ms,
            frames=report.frames, final=final))

    def _latency_percentiles(self, final: bool) -> tuple[float, float]:
        """Median and 99th percentile of the frames' latencies so far, ms.

        Exact over every frame, but recomputed only once the frames have grown by 0.1 % since
        the last time (and at the end): O(1) a frame on average, where a median at every frame
        is O(N) and would make a day-long run fall behind its camera.
        """
        n = len(self.latencies)
        if n and (final or n - self._latency_figures_at >= max(1, n // 1000)):
            lat = self.latencies.view
            self._latency_figures = (float(np.median(lat)), float(np.percentile(lat, 99)))
            self._latency_figures_at = n
        return self._latency_figures
