"""Turn a :class:`~topolog.pipeline.StreamResult` into messages on an annotation sink.

Channels per camera (``/topolog/<camera>/<suffix>``, see :mod:`topolog.channels.messages`):

* ``gist``, ``bubble``: the raw descriptor of every frame (``values[i]`` is plottable).
* ``detector``: one message per frame merging both detectors' internals: the Kalman ``k`` curves,
  open ``|k|`` peaks and ``threshold`` (nu); the bubble ``distance`` (scaled chi-square), ``tau_3``,
  ``informative``, ``coherent``, and the per-feature ``eta00`` and ``variance`` the
  informativeness check reads (so a sweep can re-run it from the log).
* ``change_points`` (``foxglove.Log``) and ``change_point_events`` (every detector event, JSON).
* ``place``: the primary method's place of every frame; ``place_overlay``: the same as text on the
  image (stamped with the image's own stamp, so the Image panel pairs them).
* ``place_graph``: the primary method's graph as ``foxglove.SceneUpdate``, republished each time a
  segment starts (a new node appears or a revisit closes a loop).

Every message's log time is its frame's log time, so everything lines up with the raw data.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from topolog.channels.messages import (
    CHANNELS,
    GraphNode,
    change_point_log,
    descriptor_message,
    detector_message,
    event_message,
    overlay_message,
    place_message,
    scene_update_message,
)
from topolog.detectors.events import ChangePoint, Event, Ignored, PlaceStarted, Transition
from topolog.pipeline.results import MethodResult, StreamResult

if TYPE_CHECKING:
    from topolog.output import AnnotationSink

#: descriptor names as written in the ``descriptor`` field
DESCRIPTOR_NAMES = {"gist": "gist18", "bubble": "bubble700"}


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
            values["k"] = trace.get("k", [])
            values["abs_k_peak"] = trace.get("abs_k_peak", [])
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


def _graph_snapshots(
    method: MethodResult,
) -> list[tuple[int, list[GraphNode], list[tuple[int, int]]]]:
    """The graph as it stood at the start of each segment: (position, nodes, edges)."""
    nodes_seen: list[int] = []
    visits: dict[int, int] = {}
    edges: list[tuple[int, int]] = []
    previous: int | None = None
    snapshots = []
    n_nodes = max(len(method.graph.nodes), 1)
    radius = max(2.0, 0.6 * n_nodes)
    for start, _end, node_id, _revisit in _segments_in_order(method):
        if node_id not in visits:
            nodes_seen.append(node_id)
        visits[node_id] = visits.get(node_id, 0) + 1
        if previous is not None and previous != node_id and (previous, node_id) not in edges:
            edges.append((previous, node_id))
        previous = node_id
        drawn = []
        for node in nodes_seen:
            angle = 2 * math.pi * node / n_nodes
            drawn.append(
                GraphNode(
                    node_id=node,
                    position=(radius * math.cos(angle), radius * math.sin(angle), 0.0),
                    label=f"place {node}"
                    + (f" ({visits[node]} visits)" if visits[node] > 1 else ""),
                    revisited=visits[node] > 1,
                )
            )
        snapshots.append((start, drawn, list(edges)))
    return snapshots


def write_annotations(sink: AnnotationSink, stream: StreamResult) -> None:
    """Declare the channels of one camera stream on ``sink`` and write every message.

    Parameters
    ----------
    sink : AnnotationSink
        From :meth:`topolog.output.AnnotationSink.open`.
    stream : StreamResult
        The pipeline's result for one camera.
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
    ):
        channel[suffix] = CHANNELS[suffix].add_to(sink, camera)

    for name, method in stream.methods.items():
        label = DESCRIPTOR_NAMES[name]
        for i in range(min(n, method.descriptors.shape[0])):
            sink.write(
                channel[name],
                int(times[i]),
                descriptor_message(
                    method.descriptors[i],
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
    if primary is None:
        return
    place_of = np.full(n, -1, dtype=np.int64)
    revisit_of = np.zeros(n, dtype=bool)
    for ordinal, (start, end, _node, revisit) in enumerate(_segments_in_order(primary)):
        place_of[start : end + 1] = ordinal
        revisit_of[start : end + 1] = revisit
    labels = primary.labels
    for i in range(n):
        node = int(labels[i])
        in_place = node >= 0
        sink.write(
            channel["place"],
            int(times[i]),
            place_message(
                frame=int(frames[i]),
                stamp=int(stamps[i]),
                place_id=int(place_of[i]),
                node_id=node,
                revisit=bool(revisit_of[i]),
                transition=not in_place,
            ),
        )
        text = (
            f"place {node}" + (" (revisit)" if revisit_of[i] else "") if in_place else "transition"
        )
        sink.write(
            channel["place_overlay"],
            int(times[i]),
            overlay_message(stamp=int(stamps[i]), text=text),
        )
    for position, nodes, edges in _graph_snapshots(primary):
        sink.write(
            channel["place_graph"],
            int(times[position]),
            scene_update_message(stamp=int(stamps[position]), nodes=nodes, edges=edges),
        )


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
