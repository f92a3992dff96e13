"""Turn a :class:`~topolog.pipeline.StreamResult` into messages on an annotation sink.

Channels per camera (``/topolog/<camera>/<suffix>``, see :mod:`topolog.channels.messages`):

* ``gist``, ``bubble``: the raw descriptor of every frame (``values[i]`` is plottable); the
  ``place`` method reads the ``gist`` one (written once when either method ran).
* ``detector``: one message per frame merging the detectors' internals: the Kalman ``k`` curves,
  open ``|k|`` peaks, their decision variable ``abs_k_max`` (max ``|k|``) and ``threshold`` (nu);
  the bubble ``distance`` (scaled chi-square, its decision variable), ``tau_3``, ``informative``,
  ``coherent``, and the per-feature ``eta00`` and ``variance`` the informativeness check reads (so
  a sweep can re-run it from the log); the place detector's ``median_shift`` (its decision
  variable at the boundary before the frame) and ``median_shift_bar``.
* ``change_points`` (``foxglove.Log``) and ``change_point_events`` (every detector event, JSON,
  with the ``method`` that emitted it).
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
from topolog.detectors.events import (
    ChangePoint,
    Event,
    Ignored,
    PlaceStarted,
    Transition,
    event_frame,
)
from topolog.pipeline.options import DESCRIPTOR_OF
from topolog.pipeline.results import MethodResult, StreamResult
from topolog.pipeline.spilled import iter_rows
from topolog.places.graph import PlaceGraph, place_rows, segments_in_order
from topolog.places.positions import GraphLayout, arc_layout, layout_frames, layout_on_path

if TYPE_CHECKING:
    from topolog.output import AnnotationSink
    from topolog.recording.poses import PoseTrack
    from topolog.recording.stats import SkippedFrame

#: descriptor names as written in the ``descriptor`` field
DESCRIPTOR_NAMES = {"gist": "gist18", "bubble": "bubble700"}


def place_frame_id(camera_topic: str) -> str:
    """Name the frame ``place_frame`` moves to the current place (``topolog_place`` + the camera).

    Parameters
    ----------
    camera_topic : str
        The camera's image topic.

    Returns
    -------
    str
        ``topolog_place_<topic>`` with every non-alphanumeric character of the topic (leading and
        trailing slashes dropped) replaced by ``_``; ``topolog_place`` for an empty topic.
    """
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


def _detector_values(stream: StreamResult, position: int) -> dict[str, Any]:
    """Flatten the detectors' internals at one frame into one plottable message.

    Parameters
    ----------
    stream : StreamResult
        The pipeline run.
    position : int
        The frame's stream position.

    Returns
    -------
    dict of str to Any
        The :func:`detector_values` of the frame (methods that did not run, or hold no value at
        ``position``, left out).
    """
    gist = stream.methods.get("gist")
    bubble = stream.methods.get("bubble")
    place = stream.methods.get("place")
    return detector_values(
        gist.traces[position] if gist is not None and position < len(gist.traces) else None,
        bubble.traces[position] if bubble is not None and position < len(bubble.traces) else None,
        {name: rows[position] for name, rows in (bubble.extras if bubble else {}).items()
         if position < rows.shape[0]},
        place.traces[position] if place is not None and position < len(place.traces) else None,
    )


def detector_values(
    gist_trace: dict[str, Any] | None,
    bubble_trace: dict[str, Any] | None,
    extras: dict[str, np.ndarray],
    place_trace: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Gather the fields of one frame's ``detector`` message.

    Parameters
    ----------
    gist_trace, bubble_trace : dict or None
        Each detector's ``trace()`` after the frame (None: the method did not run).
    extras : dict of str to (F,) float32
        The bubble method's per-frame extras at the frame (``eta00``, ``variance``).
    place_trace : dict, optional
        The ``place`` detector's values at the frame (its statistic and bar, once known).

    Returns
    -------
    dict
        For :func:`~topolog.channels.messages.detector_message` (empty: nothing to write).
    """
    values: dict[str, Any] = {}
    if gist_trace:
        k = np.asarray(gist_trace.get("k", []), dtype=np.float64)
        values["k"] = k
        values["abs_k_peak"] = gist_trace.get("abs_k_peak", [])
        values["abs_k_max"] = float(np.max(np.abs(k))) if k.size else math.nan
        values["threshold"] = float(gist_trace.get("threshold", math.nan))
        values["ready"] = bool(gist_trace.get("ready", False))
    if bubble_trace:
        values["distance"] = float(bubble_trace.get("distance", math.nan))
        values["tau_3"] = float(bubble_trace.get("tau_3", math.nan))
        values["informative"] = bool(bubble_trace.get("informative", False))
        values["coherent"] = bool(bubble_trace.get("coherent", False))
    values.update(extras)
    if place_trace:
        values.update(place_trace)
    return values


def graph_layout(
    method: MethodResult, stream: StreamResult, poses: PoseTrack | None
) -> GraphLayout:
    """Positions for the method's graph: on the robot's path when there are poses at its frames."""
    return layout_graph(method.graph, stream.stamps, poses)


def layout_graph(graph: PlaceGraph, stamps: np.ndarray, poses: PoseTrack | None) -> GraphLayout:
    """Lay out ``graph`` on the robot's path at the frames' ``stamps : (N,)``, else as arcs."""
    if poses is not None and len(poses):
        frames = layout_frames(graph, len(stamps))
        layout = layout_on_path(
            graph,
            poses.at(np.asarray(stamps)[frames]),
            poses.frame_id,
            f"robot position from {poses.source}: each node at its medoid frame (the frame "
            "nearest the mean position of the node's frames)",
            frames,
        )
        if layout is not None:
            return layout
    return arc_layout(graph)


def graph_snapshots(
    graph: PlaceGraph, layout: GraphLayout, *, since: int = 0
) -> list[tuple[int, int, list[GraphNode], list[GraphEdge], list[GraphMark]]]:
    """Return the graph as it stood at the start of each segment.

    Parameters
    ----------
    graph : PlaceGraph
    layout : GraphLayout
    since : int, default 0
        Return the snapshots of segments ``since`` on only (a live run draws each new segment
        once: building every earlier snapshot again would cost O(segments x nodes) each time).

    Returns
    -------
    list of (position, current node, nodes, edges, revisit marks)
        One per segment of ``graph`` from ``since`` on, in stream order.
    """
    nodes_seen: list[int] = []
    visits: dict[int, int] = {}
    traversed: list[tuple[int, int]] = []
    seen_pairs: set[tuple[int, int]] = set()  # both directions of every traversed pair
    previous: int | None = None
    snapshots = []
    marks = sorted(layout.marks)
    for k, (start, _end, node_id, _revisit) in enumerate(segments_in_order(graph)):
        if node_id not in visits:
            nodes_seen.append(node_id)
        visits[node_id] = visits.get(node_id, 0) + 1
        if previous is not None and previous != node_id:
            pair = (previous, node_id)
            if pair not in seen_pairs:
                traversed.append(pair)
                seen_pairs.update((pair, pair[::-1]))
        previous = node_id
        if k < since:
            continue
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


def snapshot_messages(
    snapshot: tuple[int, int, list[GraphNode], list[GraphEdge], list[GraphMark]],
    layout: GraphLayout,
    child: str,
    stamp: int,
) -> tuple[bytes, bytes | None]:
    """Encode one :func:`graph_snapshots` entry: its ``place_graph`` and ``place_frame`` messages.

    Parameters
    ----------
    snapshot : tuple
        ``(position, current node, nodes, edges, marks)``.
    layout : GraphLayout
    child : str
        The ``place_frame`` child frame (:func:`place_frame_id`).
    stamp : int
        The stamp of the frame at ``position`` (ns).

    Returns
    -------
    scene, transform : bytes, bytes or None
        The transform is None at position 0 (the first ``place_frame`` is written on its own).
    """
    position, node_id, nodes, edges, marks = snapshot
    # the path as far as the robot has come (at least its first point)
    come = max(1, int(np.searchsorted(layout.path_at, position, side="right")))
    scene = scene_update_message(
        stamp=stamp,
        nodes=nodes,
        edges=edges,
        marks=marks,
        path=layout.path[:come] if layout.path else (),
        frame_id=layout.frame_id,
        sphere_size=layout.size,
    )
    if position == 0:
        return scene, None
    return scene, frame_transform_message(
        stamp=stamp,
        parent_frame_id=layout.frame_id,
        child_frame_id=child,
        translation=layout.nodes[node_id],
    )


def _overlay_label(node: int, revisit: bool) -> tuple[str, str]:
    """(text, style) of a frame's corner label: ``place N`` on the node's colour, or transition."""
    if node < 0:
        return "transition", "transition"
    return f"place {node}", "revisit" if revisit else "place"


def place_messages(
    *, frame: int, stamp: int, node: int, ordinal: int, revisit: bool, height: int
) -> tuple[bytes, bytes]:
    """Encode one frame's ``place`` and ``place_overlay`` messages.

    Parameters
    ----------
    frame, stamp : int
        The frame's index in its stream and its stamp (ns).
    node, ordinal : int
        Its graph node and its segment's ordinal (:func:`~topolog.places.graph.place_rows`),
        -1 in no place.
    revisit : bool
    height : int
        The image's height in pixels (sizes the corner label).

    Returns
    -------
    place, overlay : bytes
    """
    text, style = _overlay_label(node, revisit)
    return (
        place_message(frame=frame, stamp=stamp, place_id=ordinal, node_id=node, revisit=revisit,
                      transition=node < 0),
        overlay_message(stamp=stamp, text=text, image_height=height, style=style),
    )


def event_messages(
    event: Event, frames: np.ndarray, stamps: np.ndarray, times: np.ndarray, label: str,
    method: str,
) -> list[tuple[str, int, bytes]]:
    """Encode one detector event as ``(channel suffix, log time, message)`` rows.

    Parameters
    ----------
    event : Event
        With stream positions.
    frames, stamps, times : (N,) int64
        Frame index, stamp and log time of every position so far.
    label : str
        Names the camera and method in the ``change_points`` log, e.g. ``/cam (gist)``.
    method : str
        The method whose detector gave the event (the message's ``method`` field).

    Returns
    -------
    list of (str, int, bytes)
        Its ``change_point_events`` message, and for a change point its ``change_points`` one.
    """
    position = min(max(event_frame(event), 0), frames.size - 1)
    stamp, at = int(stamps[position]), int(times[position])
    rows = [("change_point_events", at, _frame_event(event, frames, stamp, method))]
    if isinstance(event, ChangePoint):
        rows.append(("change_points", at,
                     change_point_log(_framed(event, frames), stamp=stamp, camera_topic=label)))
    return rows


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
    # one descriptor channel per descriptor, whichever of its methods ran (place reads gist's)
    descriptors: dict[str, MethodResult] = {}
    for method in stream.methods.values():
        descriptors.setdefault(DESCRIPTOR_OF[method.name], method)
    for name in descriptors:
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

    for name, method in descriptors.items():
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
            for suffix, at, data in event_messages(event, frames, stamps, times,
                                                   f"{camera} ({name})", name):
                sink.write(channel[suffix], at, data)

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
    labels, place_of, revisit_of = place_rows(primary.graph, n)
    for i in range(n):
        height = int(heights[i]) if i < heights.size else typical_height
        place, overlay = place_messages(frame=int(frames[i]), stamp=int(stamps[i]),
                                        node=int(labels[i]), ordinal=int(place_of[i]),
                                        revisit=bool(revisit_of[i]), height=height)
        sink.write(channel["place"], int(times[i]), place)
        sink.write(channel["place_overlay"], int(times[i]), overlay)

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
    for snapshot in graph_snapshots(primary.graph, layout):
        at = int(times[snapshot[0]])
        scene, transform = snapshot_messages(snapshot, layout, child, int(stamps[snapshot[0]]))
        sink.write(channel["place_graph"], at, scene)
        if transform is not None:
            sink.write(channel["place_frame"], at, transform)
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
    """Turn a change point's stream positions into the frames' own indices.

    Parameters
    ----------
    event : ChangePoint
        The change point, in stream positions.
    frames : (n,) ndarray of int
        ``Frame.index`` of each stream position; positions past the end map to the last frame.

    Returns
    -------
    ChangePoint
        A copy with ``index`` and ``declared_at`` as frame indices.
    """
    import dataclasses

    last = frames.size - 1
    return dataclasses.replace(
        event,
        index=int(frames[min(event.index, last)]),
        declared_at=int(frames[min(event.declared_at, last)]),
    )


def _frame_event(event: Event, frames: np.ndarray, stamp: int, method: str) -> bytes:
    """Encode an event of ``method`` with the stream's frame indices.

    Stream positions are mapped through ``frames`` (clamped to the stream).

    Parameters
    ----------
    event : Event
        The event, in stream positions.
    frames : (n,) ndarray of int
        ``Frame.index`` of each stream position.
    stamp : int
        Image stamp of the event's frame, ns.
    method : str
        The method that produced the event.

    Returns
    -------
    bytes
        The encoded event message (:func:`~topolog.channels.messages.event_message`).
    """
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
    return event_message(mapped, stamp=stamp, method=method)
