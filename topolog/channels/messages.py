"""The channels topolog writes: topic names, JSON Schemas, and fast encoders to message bytes.

Every message is JSON. For Foxglove's well-known messages (``foxglove.Log``,
``foxglove.ImageAnnotations``, ``foxglove.SceneUpdate``) the schema is the ``@foxglove/schemas``
JSON Schema verbatim, with its exact name, so Foxglove picks its Log, Image and 3D panels. JSON
rather than protobuf because it needs no extra dependency, Foxglove reads it natively, the
validator checks every message against its schema, and a few hand-packed bytes per message cost
microseconds (the mcap-ros2-support serializer costs ~1.2 ms per message, as much as a JPEG
decode). Our own channels (descriptor, detector, change-point events, place) get JSON Schemas with
a ``title``.

Times follow Foxglove's JSON convention ``{"sec": int, "nsec": int}``; all inputs are integer ns.

Topics are ``/topolog/<camera topic>/<suffix>`` (docs/design.md); build them with
:func:`topic_for`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from topolog.channels import schemas
from topolog.detectors.events import ChangePoint, Event, Ignored, PlaceStarted, Transition

#: topic suffixes, one per kind of derived data (docs/design.md, "Outputs in the log")
SUFFIXES = (
    "gist",
    "bubble",
    "detector",
    "change_points",
    "change_point_events",
    "place",
    "place_overlay",
    "place_graph",
)


def topic_for(camera_topic: str, suffix: str) -> str:
    """The topic of one kind of derived data for a camera stream.

    Parameters
    ----------
    camera_topic : str
        The image topic, e.g. ``/cam/image_raw`` (a ROS 1 name without leading slash works too).
    suffix : str
        One of :data:`SUFFIXES`.

    Returns
    -------
    str
        ``/topolog/<camera topic>/<suffix>``, e.g. ``/topolog/cam/image_raw/gist``.
    """
    if suffix not in SUFFIXES:
        raise ValueError(f"unknown topolog topic suffix {suffix!r}; expected one of {SUFFIXES}")
    camera = camera_topic.strip("/")
    if not camera:
        raise ValueError("the camera topic is empty")
    return f"/topolog/{camera}/{suffix}"


# --------------------------------------------------------------------------------------- schemas
_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
    "required": ["sec", "nsec"],
}
_NUMBER_OR_NULL = {"type": ["number", "null"]}
_FRAME = {"type": "integer", "minimum": 0, "description": "0-based frame index in the stream"}


def _schema(
    title: str,
    description: str,
    properties: dict[str, object],
    required: Sequence[str],
    additional: object = False,
) -> bytes:
    return json.dumps(
        {
            "title": title,
            "description": description,
            "type": "object",
            "properties": properties,
            "required": list(required),
            "additionalProperties": additional,
        },
        separators=(",", ":"),
        sort_keys=False,
    ).encode()


DESCRIPTOR_SCHEMA = _schema(
    "topolog.Descriptor",
    "Global descriptor of one camera frame (plot values[i]); null marks a non-finite value",
    {
        "timestamp": {**_TIME, "description": "Image stamp (header stamp, else log time)"},
        "frame": _FRAME,
        "descriptor": {"type": "string", "description": "Descriptor name, e.g. gist18"},
        "values": {"type": "array", "items": _NUMBER_OR_NULL},
    },
    ["timestamp", "frame", "descriptor", "values"],
)
DETECTOR_SCHEMA = _schema(
    "topolog.DetectorState",
    "A detector's internals at one frame: named scalars (scores, thresholds) and curves (k)",
    {"timestamp": _TIME, "frame": _FRAME, "detector": {"type": "string"}},
    ["timestamp", "frame", "detector"],
    additional={
        "oneOf": [_NUMBER_OR_NULL, {"type": "array", "items": _NUMBER_OR_NULL}, {"type": "boolean"}]
    },
)
EVENT_SCHEMA = _schema(
    "topolog.Event",
    "A detector event: change point, transition, ignored frame or place start",
    {
        "timestamp": _TIME,
        "kind": {"enum": ["change_point", "transition", "ignored", "place_started"]},
        "frame": _FRAME,
        "end_frame": _FRAME,
        "declared_at": _FRAME,
        "delay_frames": {"type": "integer"},
        "score": _NUMBER_OR_NULL,
        "dimensions": {"type": "array", "items": {"type": "integer", "minimum": 0}},
        "reason": {"type": "string"},
        "info": {"type": "object"},
    },
    ["timestamp", "kind", "frame"],
)
PLACE_SCHEMA = _schema(
    "topolog.Place",
    "The place of one frame (plot place_id in State Transitions); -1 = in a transition",
    {
        "timestamp": _TIME,
        "frame": _FRAME,
        "place_id": {"type": "integer", "minimum": -1, "description": "segment number"},
        "node_id": {"type": "integer", "minimum": -1, "description": "graph node (revisits merge)"},
        "revisit": {"type": "boolean"},
        "transition": {"type": "boolean"},
    },
    ["timestamp", "frame", "place_id", "node_id", "revisit", "transition"],
)


@dataclass(frozen=True)
class ChannelSpec:
    """How one kind of derived data is declared in the MCAP file."""

    suffix: str
    schema_name: str
    schema_data: bytes
    message_encoding: str = "json"
    schema_encoding: str = "jsonschema"

    def add_to(self, sink: _Sink, camera_topic: str) -> int:
        """Declare this channel for ``camera_topic`` on an AnnotationSink; returns its id."""
        return sink.add_channel(
            topic_for(camera_topic, self.suffix),
            message_encoding=self.message_encoding,
            schema_name=self.schema_name,
            schema_encoding=self.schema_encoding,
            schema_data=self.schema_data,
        )


class _Sink(Protocol):
    def add_channel(
        self,
        topic: str,
        *,
        message_encoding: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
    ) -> int: ...


#: every channel topolog writes, by topic suffix
CHANNELS: Mapping[str, ChannelSpec] = {
    "gist": ChannelSpec("gist", "topolog.Descriptor", DESCRIPTOR_SCHEMA),
    "bubble": ChannelSpec("bubble", "topolog.Descriptor", DESCRIPTOR_SCHEMA),
    "detector": ChannelSpec("detector", "topolog.DetectorState", DETECTOR_SCHEMA),
    "change_points": ChannelSpec("change_points", "foxglove.Log", schemas.LOG),
    "change_point_events": ChannelSpec("change_point_events", "topolog.Event", EVENT_SCHEMA),
    "place": ChannelSpec("place", "topolog.Place", PLACE_SCHEMA),
    "place_overlay": ChannelSpec(
        "place_overlay", "foxglove.ImageAnnotations", schemas.IMAGE_ANNOTATIONS
    ),
    "place_graph": ChannelSpec("place_graph", "foxglove.SceneUpdate", schemas.SCENE_UPDATE),
}


# -------------------------------------------------------------------------------------- encoders
def _time(ns: int) -> str:
    if ns < 0:
        raise ValueError(f"times are unsigned nanoseconds, got {ns}")
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return f'{{"sec":{sec},"nsec":{nsec}}}'


def _num(value: float) -> str:
    # repr is the shortest text that round-trips a float64; JSON has no NaN/inf, so null.
    v = float(value)
    return repr(v) if math.isfinite(v) else "null"


def _nums(values: Iterable[float]) -> str:
    return "[" + ",".join(_num(v) for v in values) + "]"


def _str(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)


def _color(rgba: Sequence[float]) -> str:
    r, g, b, a = (_num(c) for c in rgba)
    return f'{{"r":{r},"g":{g},"b":{b},"a":{a}}}'


def descriptor_message(values: np.ndarray, *, frame: int, stamp: int, descriptor: str) -> bytes:
    """Encode one descriptor vector (``topolog.Descriptor``).

    Parameters
    ----------
    values : (dim,) float32 or float64
        The descriptor. float32 values are written with the shortest decimal that round-trips
        float32 (9 significant digits: the file holds exactly the computed vector).
    frame : int
        Frame index in the stream.
    stamp : int
        Image stamp, ns.
    descriptor : str
        Descriptor name, e.g. ``gist18``.
    """
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise ValueError(f"a descriptor is a (dim,) vector, got shape {arr.shape}")
    if arr.dtype == np.float32:
        # 9 significant digits round-trip any float32; "g" is ~2x faster than repr per value.
        text = [format(v, ".9g") for v in arr.tolist()]
        if not np.isfinite(arr).all():
            text = [
                t if math.isfinite(v) else "null" for t, v in zip(text, arr.tolist(), strict=True)
            ]
        body = "[" + ",".join(text) + "]"
    else:
        body = _nums(arr.tolist())
    return (
        f'{{"timestamp":{_time(stamp)},"frame":{int(frame)},"descriptor":{_str(descriptor)},'
        f'"values":{body}}}'
    ).encode()


def detector_message(
    *,
    frame: int,
    stamp: int,
    detector: str,
    values: Mapping[str, float | bool | Sequence[float] | np.ndarray],
) -> bytes:
    """Encode a detector's internals at one frame (``topolog.DetectorState``).

    Parameters
    ----------
    values : mapping
        Name -> scalar, bool, or curve (``(n,)`` array), e.g. ``{"k": k, "score": s,
        "threshold": nu}``; plotted as ``…/detector.k[3]``, ``…/detector.score``.
    """
    parts = [f'"timestamp":{_time(stamp)}', f'"frame":{int(frame)}', f'"detector":{_str(detector)}']
    for name, value in values.items():
        if name in ("timestamp", "frame", "detector"):
            raise ValueError(f"detector value name {name!r} is reserved")
        if isinstance(value, bool | np.bool_):
            text = "true" if value else "false"
        elif isinstance(value, str):
            raise ValueError(f"detector value {name!r} is a string; values are numbers or curves")
        elif isinstance(value, np.ndarray | Sequence):
            text = _nums(np.asarray(value, dtype=np.float64).ravel().tolist())
        else:
            text = _num(value)
        parts.append(f"{_str(name)}:{text}")
    return ("{" + ",".join(parts) + "}").encode()


def event_message(event: Event, *, stamp: int) -> bytes:
    """Encode a detector event (``topolog.Event``) stamped at ``stamp`` ns."""
    d: dict[str, object]
    if isinstance(event, ChangePoint):
        d = {
            "kind": "change_point",
            "frame": event.index,
            "declared_at": event.declared_at,
            "delay_frames": event.delay,
            "score": event.score if math.isfinite(event.score) else None,
            "dimensions": list(event.dimensions),
        }
    elif isinstance(event, Transition):
        d = {
            "kind": "transition",
            "frame": event.start,
            "end_frame": event.end,
            "declared_at": event.declared_at,
        }
    elif isinstance(event, Ignored):
        d = {"kind": "ignored", "frame": event.index, "reason": event.reason}
    elif isinstance(event, PlaceStarted):
        d = {
            "kind": "place_started",
            "frame": event.index,
            "info": json.loads(json.dumps(event.info, default=str)),
        }
    else:
        raise TypeError(f"not a detector event: {event!r}")
    body = json.dumps(d, separators=(",", ":"), allow_nan=False)
    return ('{"timestamp":' + _time(stamp) + "," + body[1:]).encode()


#: foxglove.LogLevel values
LOG_DEBUG, LOG_INFO, LOG_WARNING, LOG_ERROR = 1, 2, 3, 4


def log_message(
    *,
    stamp: int,
    message: str,
    name: str = "topolog",
    level: int = LOG_INFO,
    file: str = "",
    line: int = 0,
) -> bytes:
    """Encode a ``foxglove.Log`` line (shown in Foxglove's Log panel)."""
    if level not in range(6):
        raise ValueError(f"foxglove.Log level is 0..5, got {level}")
    return (
        f'{{"timestamp":{_time(stamp)},"level":{int(level)},"message":{_str(message)},'
        f'"name":{_str(name)},"file":{_str(file)},"line":{int(line)}}}'
    ).encode()


def change_point_log(event: ChangePoint, *, stamp: int, camera_topic: str) -> bytes:
    """A ``foxglove.Log`` line announcing a change point (frame, score, detection delay)."""
    return log_message(
        stamp=stamp,
        message=(
            f"change point at frame {event.index} (score {event.score:.3g}, declared at "
            f"frame {event.declared_at}, delay {event.delay})"
        ),
        name=f"topolog {camera_topic}",
    )


def place_message(
    *, frame: int, stamp: int, place_id: int, node_id: int, revisit: bool, transition: bool
) -> bytes:
    """Encode the place of one frame (``topolog.Place``)."""
    return (
        f'{{"timestamp":{_time(stamp)},"frame":{int(frame)},"place_id":{int(place_id)},'
        f'"node_id":{int(node_id)},"revisit":{"true" if revisit else "false"},'
        f'"transition":{"true" if transition else "false"}}}'
    ).encode()


def overlay_message(
    *,
    stamp: int,
    text: str,
    x: float = 12.0,
    y: float = 36.0,
    font_size: float = 28.0,
    text_color: Sequence[float] = (1.0, 1.0, 1.0, 1.0),
    background_color: Sequence[float] = (0.0, 0.0, 0.0, 0.6),
) -> bytes:
    """Encode a text label on the camera image (``foxglove.ImageAnnotations``).

    ``stamp`` must be the image's own stamp: the Image panel matches annotations to images by it.
    """
    t = _time(stamp)
    label = (
        f'{{"timestamp":{t},"position":{{"x":{_num(x)},"y":{_num(y)}}},"text":{_str(text)},'
        f'"font_size":{_num(font_size)},"text_color":{_color(text_color)},'
        f'"background_color":{_color(background_color)}}}'
    )
    return f'{{"timestamp":{t},"circles":[],"points":[],"texts":[{label}]}}'.encode()


@dataclass(frozen=True)
class GraphNode:
    """A place-graph node as drawn in the 3D panel (position in metres, in ``frame_id``)."""

    node_id: int
    position: tuple[float, float, float]
    label: str
    revisited: bool = False


_IDENTITY_POSE = '{"position":{"x":0,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}}'


def _pose(p: Sequence[float]) -> str:
    return (
        f'{{"position":{{"x":{_num(p[0])},"y":{_num(p[1])},"z":{_num(p[2])}}},'
        '"orientation":{"x":0,"y":0,"z":0,"w":1}}'
    )


def scene_update_message(
    *,
    stamp: int,
    nodes: Sequence[GraphNode],
    edges: Sequence[tuple[int, int]],
    frame_id: str = "topolog_graph",
    entity_id: str = "place_graph",
    sphere_size: float = 0.6,
) -> bytes:
    """Encode the place graph as one ``foxglove.SceneUpdate`` entity.

    A sphere and a label per node (revisited nodes in orange), and one line list for the edges.
    Republishing with the same ``entity_id`` replaces the previous graph in the 3D panel.

    Parameters
    ----------
    nodes : sequence of GraphNode
    edges : sequence of (int, int)
        Node ids joined by a traversal; unknown ids raise ``ValueError``.
    """
    where = {n.node_id: n.position for n in nodes}
    t = _time(stamp)
    spheres, texts = [], []
    for n in nodes:
        color = (1.0, 0.55, 0.1, 1.0) if n.revisited else (0.2, 0.6, 1.0, 1.0)
        s = _num(sphere_size)
        spheres.append(
            f'{{"pose":{_pose(n.position)},"size":{{"x":{s},"y":{s},"z":{s}}},'
            f'"color":{_color(color)}}}'
        )
        above = (n.position[0], n.position[1], n.position[2] + sphere_size)
        texts.append(
            f'{{"pose":{_pose(above)},"billboard":true,"font_size":14,'
            f'"scale_invariant":true,"color":{_color((1, 1, 1, 1))},'
            f'"text":{_str(n.label)}}}'
        )
    points = []
    for a, b in edges:
        if a not in where or b not in where:
            raise ValueError(f"edge ({a}, {b}) joins a node that is not in the graph")
        for p in (where[a], where[b]):
            points.append(f'{{"x":{_num(p[0])},"y":{_num(p[1])},"z":{_num(p[2])}}}')
    lines = []
    if points:
        lines.append(
            f'{{"type":2,"pose":{_IDENTITY_POSE},"thickness":2,"scale_invariant":true,'
            f'"points":[{",".join(points)}],"color":{_color((0.8, 0.8, 0.8, 1))},'
            '"colors":[],"indices":[]}'
        )
    entity = (
        f'{{"timestamp":{t},"frame_id":{_str(frame_id)},"id":{_str(entity_id)},'
        '"lifetime":{"sec":0,"nsec":0},"frame_locked":false,"metadata":[],"arrows":[],'
        f'"cubes":[],"spheres":[{",".join(spheres)}],"cylinders":[],"lines":[{",".join(lines)}],'
        f'"triangles":[],"texts":[{",".join(texts)}],"models":[]}}'
    )
    return f'{{"deletions":[],"entities":[{entity}]}}'.encode()
