"""Turn a :class:`~topolog.pipeline.StreamResult` into messages on an annotation sink.

Channels per camera (``/topolog/<camera>/<suffix>``, see :mod:`topolog.channels.messages`):

* ``gist``, ``bubble``: the raw descriptor of every frame (``values[i]`` is plottable).
* ``detector``: one message per frame merging both detectors' internals: the Kalman ``k`` curves,
  open ``|k|`` peaks, their decision variable ``abs_k_max`` (max ``|k|``) and ``threshold`` (nu);
  the bubble ``distance`` (scaled chi-square, its decision variable), ``tau_3``, ``informative``,
  ``coherent``, and the per-feature ``eta00`` and ``variance`` the informativeness check reads (so
  a sweep can re-run it from the log).
* ``change_points`` (``foxglove.Log``) and ``change_point_events`` (every detector event, JSON).
* ``place``: the primary method's place of every frame; ``place_overlay``: one
  ``foxglove.ImageAnnotations`` per image message, stamped with the image's own stamp (so the
  Image panel pairs them): a small corner label ``place N`` (orange on a revisit) or
  ``transition`` on every decoded frame, an empty annotation on a frame that failed to decode.
* ``place_graph``: the primary method's graph as ``foxglove.SceneUpdate``, republished each time a
  segment starts (a new node appears or a revisit closes a loop), laid out by
  :mod:`topolog.places.positions`: on the robot's path in the poses' frame when the log has poses,
  else as an arc diagram in the frame ``topolog_graph``; with poses, each message also holds the
  robot's path so far (entity ``robot_path``).
* ``place_frame``: a ``foxglove.FrameTransform`` putting the frame ``topolog_place_<camera>``
  (:func:`place_frame_id`) at the current node, in the graph's frame, at the first frame and at
  each segment start. It makes the graph's frame known to the 3D panel from the first message, and
  shows where the robot is in the graph.

Every message's log time is its frame's log time, so everything lines up with the raw data.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from topolog.channels.messages import (
    CHANNELS,
    GraphEdge,
    GraphMark,
    GraphNode,
    change_point_log,
    descriptor_message,
    detector_message,
    event_message,
    frame_transform_message,
    overlay_message,
    place_message,
    scene_update_message,
)
from topolog.detectors.events import ChangePoint, Event, Ignored, PlaceStarted, Transition
from topolog.pipeline.results import MethodResult, StreamResult
from topolog.pipeline.spilled import iter_rows
from topolog.places.positions import GraphLayout, arc_layout, layout_on_path

if TYPE_CHECKING:
    from topolog.output import AnnotationSink
    from topolog.recording.poses import PoseTrack
    from topolog.recording.stats import SkippedFrame

#: descriptor names as written in the ``descriptor`` field
DESCRIPTOR_NAMES = {"gist": "gist18", "bubble": "bubble700"}


def place_frame_id(camera_topic: str) -> str:
    """The frame ``place_frame`` moves to the current place (``topolog_place`` + the camera)."""
    slug = "".join(c if c.isalnum() else "_" for c in camera_topic.strip("/"))
    return f"topolog_place_{slug}" if slug else "topolog_place"


@dataclass(frozen=True)
class WrittenGraph:
    """How one camera's place graph was drawn (recorded in the ``topolog`` metadata).

    Attributes
    ----------
    frame_id : str
        The frame of the graph (the poses' frame, or ``topolog_graph``).
    how : str
        How node positions were chosen.
    place_frame : str
        The child frame of ``place_frame``.
    extent : (x0, y0, x1, y1)
        Bounding box of the nodes and the path in ``frame_id``, metres.
    """

    frame_id: str
    how: str
    place_frame: str
    extent: tuple[float, float, float, float]


def _event_frame(event: Event) -> int:
    if isinstance(event, Transition):
        return event.start
    return event.index


def _detector_values(stream: StreamResult, position: int) -> dict[str, Any]:
    """Both detectors' internals at one frame, flattened into one plottable message."""
    values: dict[str, Any] = {}
    gist = stream.methods.get("gist")
    if gist is not None and position < len(gist.traces):
        trace = gist.traces[position]
        if trace:
            k = np.asarray(trace.get("k", []), dtype=np.float64)
            values["k"] = k
            values["abs_k_peak"] = trace.get("abs_k_peak", [])
            values["abs_k_max"] = float(np.max(np.abs(k))) if k.size else math.nan
            values["threshold"] = float(trace.get("threshold", math.nan))
            values["ready"] = bool(trace.get("ready", False))
    bubble = stream.methods.get("bubble")
    if bubble is not None and position < len(bubble.traces):
        trace = bubble.traces[position]
        if trace:
            values["distance"] = float(trace.get("distance", math.nan))
            values["tau_3"] = float(trace.get("tau_3", math.nan))
            values["informative"] = bool(trace.get("informative", False))
            values["coherent"] = bool(trace.get("coherent", False))
        for name, rows in bubble.extras.items():
            if position < rows.shape[0]:
                values[name] = rows[position]
    return values


def _segments_in_order(method: MethodResult) -> list[tuple[int, int, int, bool]]:
    """(start, end, node id, is revisit) of every segment of the graph, in stream order."""
    rows = []
    for node in method.graph.nodes:
        for k, seg in enumerate(node.segments):
            rows.append((seg.start, seg.end, node.id, k > 0))
    return sorted(rows)


def graph_layout(
    method: MethodResult, stream: StreamResult, poses: PoseTrack | None
) -> GraphLayout:
    """Positions for the method's graph: on the robot's path when there are poses at its frames."""
    if poses is not None and len(poses):
        positions = poses.at(stream.stamps)
        layout = layout_on_path(
            method.graph,
            positions,
            poses.frame_id,
            f"robot position from {poses.source}: each node at its medoid frame (the frame "
            "nearest the mean position of the node's frames)",
        )
        if layout is not None:
            return layout
    return arc_layout(method.graph)


def _graph_snapshots(
    method: MethodResult, layout: GraphLayout
) -> list[tuple[int, int, list[GraphNode], list[GraphEdge], list[GraphMark]]]:
    """The graph as it stood at the start of each segment: (position, current node, nodes,
    edges, revisit marks)."""
    nodes_seen: list[int] = []
    visits: dict[int, int] = {}
    traversed: list[tuple[int, int]] = []
    previous: int | None = None
    snapshots = []
    marks = sorted(layout.marks)
    for start, _end, node_id, _revisit in _segments_in_order(method):
        if node_id not in visits:
            nodes_seen.append(node_id)
        visits[node_id] = visits.get(node_id, 0) + 1
        if previous is not None and previous != node_id:
            pair = (previous, node_id)
            if pair not in traversed and pair[::-1] not in traversed:
                traversed.append(pair)
        previous = node_id
        drawn = [
            GraphNode(
                node_id=node,
                position=layout.nodes[node],
                label=f"place {node}" + (f" x{visits[node]}" if visits[node] > 1 else ""),
                revisited=visits[node] > 1,
            )
            for node in nodes_seen
        ]
        edges = []
        for a, b in traversed:
            via = layout.edges.get((a, b))
            if via is None:
                rev = layout.edges.get((b, a))
                a, b, via = (b, a, rev) if rev is not None else (a, b, ())
            edges.append(GraphEdge(a, b, via))
        shown = [
            GraphMark(where, f"back to {node}") for at, node, where in marks if at <= start
        ]
        snapshots.append((start, node_id, drawn, edges, shown))
    return snapshots


def _overlay_label(node: int, revisit: bool) -> tuple[str, str]:
    """(text, style) of a frame's corner label: ``place N`` on the node's colour, or transition."""
    if node < 0:
        return "transition", "transition"
    return f"place {node}", "revisit" if revisit else "place"


def write_annotations(
    sink: AnnotationSink,
    stream: StreamResult,
    *,
    poses: PoseTrack | None = None,
    skipped: Sequence[SkippedFrame] = (),
) -> WrittenGraph | None:
    """Declare the channels of one camera stream on ``sink`` and write every message.

    Parameters
    ----------
    sink : AnnotationSink
        From :meth:`topolog.output.AnnotationSink.open`.
    stream : StreamResult
        The pipeline's result for one camera.
    poses : PoseTrack, optional
        The robot's positions (:func:`topolog.recording.poses.read_poses`): the graph is then
        drawn on the robot's path.
    skipped : sequence of SkippedFrame
        The stream's frames that failed to decode (:attr:`ReadStats.skipped_frames`): each gets
        an empty overlay at its own stamp, so every image message has one.

    Returns
    -------
    WrittenGraph or None
        How the graph was drawn; None when no method ran (no graph).
    """
    camera = stream.topic
    n = stream.n_frames
    times, stamps, frames = stream.log_times, stream.stamps, stream.frame_indices
    channel = {}
    for name in stream.methods:
        channel[name] = CHANNELS[name].add_to(sink, camera)
    for suffix in (
        "detector",
        "change_points",
        "change_point_events",
        "place",
        "place_overlay",
        "place_graph",
        "place_frame",
    ):
        channel[suffix] = CHANNELS[suffix].add_to(sink, camera)

    for name, method in stream.methods.items():
        label = DESCRIPTOR_NAMES[name]
        for i, row in enumerate(iter_rows(method.descriptors)):
            if i >= n:
                break
            sink.write(
                channel[name],
                int(times[i]),
                descriptor_message(
                    row,
                    frame=int(frames[i]),
                    stamp=int(stamps[i]),
                    descriptor=label,
                ),
            )
    for i in range(n):
        values = _detector_values(stream, i)
        if values:
            sink.write(
                channel["detector"],
                int(times[i]),
                detector_message(
                    frame=int(frames[i]),
                    stamp=int(stamps[i]),
                    detector="+".join(stream.methods),
                    values=values,
                ),
            )

    for name, method in stream.methods.items():
        for event in method.events:
            position = min(max(_event_frame(event), 0), n - 1)
            stamp = int(stamps[position])
            sink.write(
                channel["change_point_events"],
                int(times[position]),
                _frame_event(event, frames, stamp),
            )
            if isinstance(event, ChangePoint):
                sink.write(
                    channel["change_points"],
                    int(times[position]),
                    change_point_log(
                        _framed(event, frames), stamp=stamp, camera_topic=f"{camera} ({name})"
                    ),
                )

    primary = stream.primary
    heights = stream.image_sizes[:, 0] if stream.image_sizes.size else np.zeros(0, np.int32)
    typical_height = int(np.median(heights)) if heights.size else 480
    for frame in skipped:
        if frame.topic == camera:
            sink.write(
                channel["place_overlay"],
                int(frame.log_time),
                overlay_message(stamp=int(frame.stamp), text=None, image_height=typical_height),
            )
    if primary is None:
        for i in range(n):
            sink.write(
                channel["place_overlay"],
                int(times[i]),
                overlay_message(stamp=int(stamps[i]), text=None, image_height=typical_height),
            )
        return None
    place_of = np.full(n, -1, dtype=np.int64)
    revisit_of = np.zeros(n, dtype=bool)
    for ordinal, (start, end, _node, revisit) in enumerate(_segments_in_order(primary)):
        place_of[start : end + 1] = ordinal
        revisit_of[start : end + 1] = revisit
    labels = primary.labels
    for i in range(n):
        node = int(labels[i])
        sink.write(
            channel["place"],
            int(times[i]),
            place_message(
                frame=int(frames[i]),
                stamp=int(stamps[i]),
                place_id=int(place_of[i]),
                node_id=node,
                revisit=bool(revisit_of[i]),
                transition=node < 0,
            ),
        )
        height = int(heights[i]) if i < heights.size else typical_height
        text, style = _overlay_label(node, bool(revisit_of[i]))
        sink.write(
            channel["place_overlay"],
            int(times[i]),
            overlay_message(stamp=int(stamps[i]), text=text, image_height=height, style=style),
        )

    layout = graph_layout(primary, stream, poses)
    child = place_frame_id(camera)
    if n:
        first = layout.nodes.get(int(labels[0])) if int(labels[0]) >= 0 else None
        sink.write(
            channel["place_frame"],
            int(times[0]),
            frame_transform_message(
                stamp=int(stamps[0]),
                parent_frame_id=layout.frame_id,
                child_frame_id=child,
                translation=first or (0.0, 0.0, 0.0),
            ),
        )
    for position, node_id, nodes, edges, marks in _graph_snapshots(primary, layout):
        # the path as far as the robot has come (at least its first point)
        come = max(1, int(np.searchsorted(layout.path_at, position, side="right")))
        sink.write(
            channel["place_graph"],
            int(times[position]),
            scene_update_message(
                stamp=int(stamps[position]),
                nodes=nodes,
                edges=edges,
                marks=marks,
                path=layout.path[:come] if layout.path else (),
                frame_id=layout.frame_id,
                sphere_size=layout.size,
            ),
        )
        if position > 0:
            sink.write(
                channel["place_frame"],
                int(times[position]),
                frame_transform_message(
                    stamp=int(stamps[position]),
                    parent_frame_id=layout.frame_id,
                    child_frame_id=child,
                    translation=layout.nodes[node_id],
                ),
            )
    arcs = [p for via in layout.edges.values() for p in via]
    drawn = np.array(
        [*layout.nodes.values(), *layout.path, *arcs] or [(0.0, 0.0, 0.0)], dtype=float
    )
    low, high = drawn[:, :2].min(axis=0), drawn[:, :2].max(axis=0)
    extent = (
        round(float(low[0]), 3),
        round(float(low[1]), 3),
        round(float(high[0]), 3),
        round(float(high[1]), 3),
    )
    return WrittenGraph(layout.frame_id, layout.how, child, extent)


def _framed(event: ChangePoint, frames: np.ndarray) -> ChangePoint:
    """The change point with stream positions turned into the frames' own indices."""
    import dataclasses

    last = frames.size - 1
    return dataclasses.replace(
        event,
        index=int(frames[min(event.index, last)]),
        declared_at=int(frames[min(event.declared_at, last)]),
    )


def _frame_event(event: Event, frames: np.ndarray, stamp: int) -> bytes:
    """Encode an event with frame indices of the stream (positions mapped through ``frames``)."""
    import dataclasses

    last = frames.size - 1

    def at(position: int) -> int:
        return int(frames[min(max(position, 0), last)])

    if isinstance(event, ChangePoint):
        mapped: Event = _framed(event, frames)
    elif isinstance(event, Transition):
        mapped = dataclasses.replace(
            event, start=at(event.start), end=at(event.end), declared_at=at(event.declared_at)
        )
    elif isinstance(event, Ignored):
        mapped = dataclasses.replace(event, index=at(event.index))
    elif isinstance(event, PlaceStarted):
        mapped = dataclasses.replace(event, index=at(event.index))
    else:  # pragma: no cover - every event type is handled above
        mapped = event
    return event_message(mapped, stamp=stamp)
