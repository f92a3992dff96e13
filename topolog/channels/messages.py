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

import functools
import json
import math
from collections.abc import Mapping, Sequence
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
    "place_frame",
)
#: suffixes of the channels only a live run publishes (``topolog serve`` / ``live``), never a file
LIVE_SUFFIXES = ("status",)


def topic_for(camera_topic: str, suffix: str) -> str:
    """Name the topic of one kind of derived data for a camera stream.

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
    if suffix not in SUFFIXES + LIVE_SUFFIXES:
        raise ValueError(f"unknown topolog topic suffix {suffix!r}; expected one of "
                         f"{SUFFIXES + LIVE_SUFFIXES}")
    camera = camera_topic.strip("/")
    if not camera:
        raise ValueError("the camera topic is empty")
    return f"/topolog/{camera}/{suffix}"


# --------------------------------------------------------------------------------------- schemas
# Foxglove parses a channel's JSON Schema into its own message definition (for message paths,
# Plot autocompletion, Raw Messages) and drops the whole channel when a schema uses anything it
# does not know. Our schemas therefore stay inside the subset Foxglove supports: one string
# ``type`` per field (no type arrays, no "null"), ``enum`` only with its ``type``, arrays with one
# typed ``items`` schema, every object with its ``properties`` declared (never only through
# ``additionalProperties``), no ``$ref``, ``anyOf``, ``allOf`` or ``oneOf``. JSON has no NaN:
# a non-finite value is written as described in each field (tests/channels checks the subset).
_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
    "required": ["sec", "nsec"],
}
_FRAME = {"type": "integer", "minimum": 0, "description": "0-based frame index in the stream"}


def _numbers(description: str) -> dict[str, object]:
    return {"type": "array", "items": {"type": "number"}, "description": description}


def _schema(
    title: str,
    description: str,
    properties: dict[str, object],
    required: Sequence[str],
) -> bytes:
    return json.dumps(
        {
            "title": title,
            "description": description,
            "type": "object",
            "properties": properties,
            "required": list(required),
            "additionalProperties": False,
        },
        separators=(",", ":"),
        sort_keys=False,
    ).encode()


DESCRIPTOR_SCHEMA = _schema(
    "topolog.Descriptor",
    "Global descriptor of one camera frame (plot values[i])",
    {
        "timestamp": {**_TIME, "description": "Image stamp (header stamp, else log time)"},
        "frame": _FRAME,
        "descriptor": {"type": "string", "description": "Descriptor name, e.g. gist18"},
        "values": _numbers(
            "The descriptor, every value; a non-finite value (NaN, inf) is written as 0 and its "
            "index listed in nonfinite"
        ),
        "finite": {
            "type": "boolean",
            "description": "False when some value is not finite (plot with {finite==true})",
        },
        "nonfinite": {
            "type": "array",
            "items": {"type": "integer", "minimum": 0},
            "description": "Indices of the values that are not finite (absent when there is none)",
        },
    },
    ["timestamp", "frame", "descriptor", "values", "finite"],
)

#: every field a detector state may carry: name -> (JSON Schema, kind of value). Kinds: "curve"
#: (array of numbers), "number", "flag" (boolean).
DETECTOR_FIELDS: dict[str, tuple[dict[str, object], str]] = {
    "k": (
        _numbers(
            "GIST Kalman detector: mean shift mu_0 - mu_1 per GIST dimension, on the normalised "
            "scale (all 0 until ready)"
        ),
        "curve",
    ),
    "abs_k_peak": (
        _numbers("GIST Kalman detector: the open peak of |k| per dimension (0 when none)"),
        "curve",
    ),
    "abs_k_max": (
        {
            "type": "number",
            "description": "GIST Kalman detector's decision variable: max |k| over the "
            "dimensions; a dimension votes for a change point where its |k| peaks above "
            "threshold",
        },
        "number",
    ),
    "threshold": (
        {"type": "number", "description": "GIST Kalman detector: nu, the threshold on |k|"},
        "number",
    ),
    "ready": (
        {"type": "boolean", "description": "GIST Kalman detector: its window is full"},
        "flag",
    ),
    "distance": (
        {
            "type": "number",
            "description": "Bubble detector's decision variable: scaled chi-square distance to "
            "the previous informative frame; the frame is incoherent above tau_3",
        },
        "number",
    ),
    "tau_3": (
        {"type": "number", "description": "Bubble detector: the coherency threshold on distance"},
        "number",
    ),
    "informative": (
        {"type": "boolean", "description": "Bubble detector: the frame passed the "
         "informativeness check"},
        "flag",
    ),
    "coherent": (
        {"type": "boolean", "description": "Bubble detector: distance <= tau_3"},
        "flag",
    ),
    "eta00": (
        _numbers("Bubble features' mean deformation (FEATURE_NAMES order)"),
        "curve",
    ),
    "variance": (
        _numbers("Bubble features' surface variance (FEATURE_NAMES order)"),
        "curve",
    ),
    "median_shift": (
        {
            "type": "number",
            "description": "Place (mean-shift) detector's decision variable: RMS shift of the "
            "per-dimension median GIST between the window_s before and after the boundary "
            "before this frame, over the dimensions but the trim_dimensions that moved most, "
            "in reference units; a change point where it peaks above "
            "median_shift_bar (absent where the windows hold too few frames, and on frames "
            "the detector skipped: blurred, repeated)",
        },
        "number",
    ),
    "median_shift_bar": (
        {
            "type": "number",
            "description": "Place (mean-shift) detector: the bar median_shift must exceed, "
            "max(threshold, spread_ratio x the windows' own spread); threshold where "
            "median_shift does not reach it (the spread is not computed there)",
        },
        "number",
    ),
}
DETECTOR_SCHEMA = _schema(
    "topolog.DetectorState",
    "The detectors' internals at one frame: decision variables beside their thresholds, and "
    "curves (plot median_shift with median_shift_bar, abs_k_max with threshold, distance with "
    "tau_3, k[i])",
    {
        "timestamp": _TIME,
        "frame": _FRAME,
        "detector": {
            "type": "string",
            "description": "The methods whose detectors ran, e.g. gist+bubble+place",
        },
        **{name: schema for name, (schema, _) in DETECTOR_FIELDS.items()},
        "nonfinite": {
            "type": "array",
            "items": {"type": "string"},
            "description": "Values that are not finite at this frame: a number is left out, a "
            "curve entry is written as 0; each is named as name or name[i]",
        },
    },
    ["timestamp", "frame", "detector"],
)
EVENT_KINDS = ("change_point", "transition", "ignored", "place_started")
#: what a PlaceStarted event's ``info`` may hold (name -> JSON Schema of an integer field)
PLACE_STARTED_INFO: dict[str, dict[str, object]] = {
    "declared_at": {
        "type": "integer",
        "minimum": 0,
        "description": "Stream position at which the place was declared",
    },
}
EVENT_SCHEMA = _schema(
    "topolog.Event",
    "A detector event: change point, transition, ignored frame or place start",
    {
        "timestamp": _TIME,
        "kind": {"type": "string", "enum": list(EVENT_KINDS)},
        "method": {
            "type": "string",
            "description": "The method whose detector emitted the event (gist, bubble, place); "
            "absent in logs annotated before the place method, where the kind tells",
        },
        "frame": _FRAME,
        "end_frame": _FRAME,
        "declared_at": _FRAME,
        "delay_frames": {"type": "integer"},
        "score": {"type": "number", "description": "Change point score (absent when not finite)"},
        "dimensions": {"type": "array", "items": {"type": "integer", "minimum": 0}},
        "reason": {"type": "string"},
        "info": {
            "type": "object",
            "properties": PLACE_STARTED_INFO,
            "additionalProperties": False,
        },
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


STATUS_SCHEMA = _schema(
    "topolog.LiveStatus",
    "How a live run keeps up, after each frame: queue, frames skipped by policy, latency",
    {
        "timestamp": _TIME,
        "frame": _FRAME,
        "queue": {"type": "integer", "minimum": 0,
                  "description": "frames released and waiting for the pipeline"},
        "max_queue": {"type": "integer", "minimum": 0, "description": "largest queue so far"},
        "skipped": {"type": "integer", "minimum": 0,
                    "description": "frames skipped so far by --drop-when-late"},
        "source_dropped": {"type": "integer", "minimum": 0,
                           "description": "messages the live source lost before topolog read them"},
        "latency_ms": {"type": "number",
                       "description": "this frame: release to the end of its detection"},
        "latency_median_ms": {"type": "number", "description": "median so far"},
        "latency_p99_ms": {"type": "number", "description": "99th percentile so far"},
        "frames": {"type": "integer", "minimum": 0, "description": "frames detected so far"},
        "final": {"type": "boolean",
                  "description": "the stream ended: its last status, after its last places"},
    },
    ["timestamp", "frame", "queue", "max_queue", "skipped", "source_dropped", "latency_ms",
     "latency_median_ms", "latency_p99_ms", "frames", "final"],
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
    "place_frame": ChannelSpec("place_frame", "foxglove.FrameTransform", schemas.FRAME_TRANSFORM),
}
#: the channel only a live run publishes (``/topolog/<camera>/status``)
STATUS_CHANNEL = ChannelSpec("status", "topolog.LiveStatus", STATUS_SCHEMA)


# -------------------------------------------------------------------------------------- encoders
def _time(ns: int) -> str:
    if ns < 0:
        raise ValueError(f"times are unsigned nanoseconds, got {ns}")
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return f'{{"sec":{sec},"nsec":{nsec}}}'


def _num(value: float) -> str:
    # repr is the shortest text that round-trips a float64. JSON has no NaN or inf: callers say
    # what a non-finite value becomes (left out, 0 and listed); geometry is always finite.
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{v} has no JSON number; the caller must handle non-finite values")
    return repr(v)


def _finite_nums(values: np.ndarray) -> tuple[str, list[int]]:
    """Encode ``(n,) float64`` values as ``[v0,...]`` (9 digits), non-finite ones as 0 (listed)."""
    finite = np.isfinite(values)
    if finite.all():
        return "[" + ",".join(map(_NINE_DIGITS, values.tolist())) + "]", []
    bad = np.flatnonzero(~finite).tolist()
    return "[" + ",".join(map(_NINE_DIGITS, np.where(finite, values, 0.0).tolist())) + "]", bad


def _str(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)


@functools.lru_cache(maxsize=256)
def _key(name: str) -> str:
    """Return a field name as JSON text (the same few names every frame: json.dumps once each)."""
    return _str(name)


def _color(rgba: Sequence[float]) -> str:
    return _color_text(*(float(c) + 0.0 for c in rgba))  # -0.0 as 0.0: see _point


@functools.lru_cache(maxsize=256)
def _color_text(r: float, g: float, b: float, a: float) -> str:
    """Encode a colour (a few constants: each is encoded once)."""
    return f'{{"r":{_num(r)},"g":{_num(g)},"b":{_num(b)},"a":{_num(a)}}}'


#: a number as text with 9 significant digits: exact for a float32 (a descriptor value), and
#: for the detectors' float64 curves, plotted values, twice as fast to write as ``repr``
_NINE_DIGITS = "{:.9g}".format


def descriptor_message(values: np.ndarray, *, frame: int, stamp: int, descriptor: str) -> bytes:
    """Encode one descriptor vector (``topolog.Descriptor``).

    Parameters
    ----------
    values : (dim,) float32 or float64
        The descriptor. float32 values are written with the shortest decimal that round-trips
        float32 (9 significant digits: the file holds exactly the computed vector). A non-finite
        value is written as 0 and its index listed in ``nonfinite`` (``finite`` is then false).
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
    finite = np.isfinite(arr)
    bad = [] if finite.all() else np.flatnonzero(~finite).tolist()
    if bad:
        arr = np.where(finite, arr, 0).astype(arr.dtype)
    if arr.dtype == np.float32:
        # 9 significant digits round-trip any float32; "g" is ~2x faster than repr per value,
        # and map over a bound format 1.6x faster than a generator of format() calls.
        body = "[" + ",".join(map(_NINE_DIGITS, arr.tolist())) + "]"
    else:
        body = "[" + ",".join(map(repr, arr.astype(np.float64).tolist())) + "]"
    tail = f',"finite":false,"nonfinite":{json.dumps(bad)}' if bad else ',"finite":true'
    return (
        f'{{"timestamp":{_time(stamp)},"frame":{int(frame)},"descriptor":{_key(descriptor)},'
        f'"values":{body}{tail}}}'
    ).encode()


def detector_message(
    *,
    frame: int,
    stamp: int,
    detector: str,
    values: Mapping[str, float | bool | Sequence[float] | np.ndarray],
) -> bytes:
    """Encode the detectors' internals at one frame (``topolog.DetectorState``).

    Parameters
    ----------
    values : mapping
        Field name (one of :data:`DETECTOR_FIELDS`) -> number, flag or curve (``(n,)`` array),
        e.g. ``{"k": k, "abs_k_max": m, "threshold": nu}``; plotted as ``…/detector.k[3]``,
        ``…/detector.abs_k_max``. Numbers are written with 9 significant digits (values to plot:
        twice as fast as ``repr``'s 17, which took most of the message's time). A non-finite
        number is left out, a non-finite curve entry written as 0, and both are named in
        ``nonfinite`` (``"distance"``, ``"k[3]"``).
    """
    parts = [f'"timestamp":{_time(stamp)}', f'"frame":{int(frame)}', f'"detector":{_key(detector)}']
    nonfinite: list[str] = []
    for name, value in values.items():
        field = DETECTOR_FIELDS.get(name)
        if field is None:
            raise ValueError(
                f"detector value {name!r} is not a field of topolog.DetectorState; declare it in "
                f"channels.messages.DETECTOR_FIELDS (fields: {', '.join(DETECTOR_FIELDS)})"
            )
        kind = field[1]
        if kind == "flag":
            if not isinstance(value, bool | np.bool_):
                raise ValueError(f"detector value {name!r} is a flag, got {value!r}")
            text = "true" if value else "false"
        elif kind == "curve":
            if isinstance(value, str) or not isinstance(value, np.ndarray | Sequence):
                raise ValueError(f"detector value {name!r} is a curve, got {value!r}")
            text, bad = _finite_nums(np.asarray(value, dtype=np.float64).ravel())
            nonfinite += [f"{name}[{i}]" for i in bad]
        else:
            if isinstance(value, str | bool | np.bool_) or isinstance(value, np.ndarray | Sequence):
                raise ValueError(f"detector value {name!r} is a number, got {value!r}")
            v = float(value)
            if not math.isfinite(v):
                nonfinite.append(name)
                continue
            text = _NINE_DIGITS(v)
        parts.append(f"{_key(name)}:{text}")
    if nonfinite:
        parts.append(f'"nonfinite":{json.dumps(nonfinite)}')
    return ("{" + ",".join(parts) + "}").encode()


def _integer(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"PlaceStarted info {name!r} must be an integer, got {value!r}")
    return int(value)


def event_message(event: Event, *, stamp: int, method: str | None = None) -> bytes:
    """Encode a detector event (``topolog.Event``) stamped at ``stamp`` ns.

    ``method`` names the method whose detector emitted it (several emit change points). A change
    point's non-finite score is left out. A place start's ``info`` may only hold the integer
    fields of :data:`PLACE_STARTED_INFO` (Foxglove needs every field declared).
    """
    d: dict[str, object]
    if isinstance(event, ChangePoint):
        d = {
            "kind": "change_point",
            "frame": event.index,
            "declared_at": event.declared_at,
            "delay_frames": event.delay,
            **({"score": float(event.score)} if math.isfinite(event.score) else {}),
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
        unknown = sorted(set(event.info) - set(PLACE_STARTED_INFO))
        if unknown:
            raise ValueError(
                f"PlaceStarted info {unknown} is not declared in topolog.Event; add it to "
                "channels.messages.PLACE_STARTED_INFO"
            )
        d = {
            "kind": "place_started",
            "frame": event.index,
            "info": {k: _integer(k, v) for k, v in event.info.items()},
        }
    else:
        raise TypeError(f"not a detector event: {event!r}")
    if method is not None:
        d = {"kind": d.pop("kind"), "method": method, **d}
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
    """Encode a ``foxglove.Log`` line announcing a change point (frame, score, detection delay).

    Parameters
    ----------
    event : ChangePoint
        The change point, with frame indices.
    stamp : int
        Image stamp of the event's frame, ns.
    camera_topic : str
        The camera's image topic, named in the log line's ``name``.

    Returns
    -------
    bytes
        The encoded ``foxglove.Log`` message.
    """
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


def status_message(
    *, frame: int, stamp: int, queue: int, max_queue: int, skipped: int, source_dropped: int,
    latency_ms: float, latency_median_ms: float, latency_p99_ms: float, frames: int,
    final: bool = False,
) -> bytes:
    """Encode how a live run keeps up after one frame (``topolog.LiveStatus``)."""
    return (
        f'{{"timestamp":{_time(stamp)},"frame":{int(frame)},"queue":{int(queue)},'
        f'"max_queue":{int(max_queue)},"skipped":{int(skipped)},'
        f'"source_dropped":{int(source_dropped)},"latency_ms":{_num(latency_ms)},'
        f'"latency_median_ms":{_num(latency_median_ms)},"latency_p99_ms":{_num(latency_p99_ms)},'
        f'"frames":{int(frames)},"final":{"true" if final else "false"}}}'
    ).encode()


#: the overlay's text height (ascender to descender) as a fraction of the image height, and its
#: bounds in pixels
OVERLAY_TEXT_FRACTION = 0.07
OVERLAY_TEXT_PX = (6.0, 40.0)
#: the label's background: a first visit, a revisit (the 3D panel's revisit orange), a transition
OVERLAY_BACKGROUND = {
    "place": (0.0, 0.0, 0.0, 0.55),
    "revisit": (0.85, 0.42, 0.0, 0.8),
    "transition": (0.25, 0.25, 0.25, 0.55),
}

# A stroke font for the overlay label, drawn as line segments: Foxglove Studio 1.48's image panel
# draws the circles and points of foxglove.ImageAnnotations but not its texts, so a label made of
# lines reads the same in every Foxglove image panel. Each glyph is polylines on a grid 3 units
# wide: y = 0 is the top of a digit or of an l, 3 the x-height, 6 the baseline, 8 the bottom of a p.
_GLYPHS: dict[str, tuple[tuple[tuple[float, float], ...], ...]] = {
    "0": (((0, 0), (3, 0), (3, 6), (0, 6), (0, 0)),),
    "1": (((0.5, 1), (1.5, 0), (1.5, 6)), ((0.5, 6), (2.5, 6))),
    "2": (((0, 0), (3, 0), (3, 3), (0, 3), (0, 6), (3, 6)),),
    "3": (((0, 0), (3, 0), (3, 6), (0, 6)), ((0, 3), (3, 3))),
    "4": (((0, 0), (0, 3), (3, 3)), ((3, 0), (3, 6))),
    "5": (((3, 0), (0, 0), (0, 3), (3, 3), (3, 6), (0, 6)),),
    "6": (((3, 0), (0, 0), (0, 6), (3, 6), (3, 3), (0, 3)),),
    "7": (((0, 0), (3, 0), (3, 6)),),
    "8": (((0, 0), (3, 0), (3, 6), (0, 6), (0, 0)), ((0, 3), (3, 3))),
    "9": (((0, 6), (3, 6), (3, 0), (0, 0), (0, 3), (3, 3)),),
    "a": (((0, 3), (3, 3), (3, 6), (0, 6), (0, 4.5), (3, 4.5)),),
    "c": (((3, 3), (0, 3), (0, 6), (3, 6)),),
    "e": (((0, 4.5), (3, 4.5), (3, 3), (0, 3), (0, 6), (3, 6)),),
    "i": (((1.5, 3), (1.5, 6)), ((1.5, 1.4), (1.5, 2.1))),
    "l": (((1.5, 0), (1.5, 6)),),
    "n": (((0, 6), (0, 3), (3, 3), (3, 6)),),
    "o": (((0, 3), (3, 3), (3, 6), (0, 6), (0, 3)),),
    "p": (((0, 8), (0, 3), (3, 3), (3, 6), (0, 6)),),
    "r": (((0, 6), (0, 3), (3, 3)),),
    "s": (((3, 3), (0, 3), (0, 4.5), (3, 4.5), (3, 6), (0, 6)),),
    "t": (((1.5, 1), (1.5, 6), (3, 6)), ((0, 3), (3, 3))),
    " ": (),
}
#: characters the overlay label can hold
OVERLAY_CHARACTERS = frozenset(_GLYPHS)
#: where the stamp goes in a cached overlay (no JSON text that topolog writes holds a NUL)
_STAMP = "\x00"


def overlay_font_size(image_height: int) -> float:
    """Height (pixels of the image) of the overlay label's text on an image ``image_height`` tall.

    7 % of the height, at least 6 px and at most 40 px: 9 px on a 128-row panorama, 34 px on a
    480-row camera image.
    """
    low, high = OVERLAY_TEXT_PX
    return float(min(high, max(low, round(OVERLAY_TEXT_FRACTION * max(int(image_height), 1)))))


def overlay_box(text: str, image_height: int) -> tuple[float, float, float, float]:
    """``(x0, y0, x1, y1)`` of the label's background in image pixels (top-left corner)."""
    size = overlay_font_size(image_height)
    unit = size / 8
    pad = round(1.5 * unit, 2)
    width = (4 * len(text) - 1) * unit
    x0 = y0 = pad
    return x0, y0, round(x0 + 2 * pad + width, 2), round(y0 + 2 * pad + size, 2)


def _point2(x: float, y: float) -> str:
    return f'{{"x":{_num(round(x, 2))},"y":{_num(round(y, 2))}}}'


def _points_annotation(
    stamp: str,
    kind: int,
    points: Sequence[tuple[float, float]],
    *,
    outline: Sequence[float],
    fill: Sequence[float],
    thickness: float,
    text: str | None = None,
) -> str:
    metadata = f'[{{"key":"text","value":{_str(text)}}}]' if text is not None else "[]"
    return (
        f'{{"timestamp":{stamp},"type":{kind},"points":[{",".join(_point2(*p) for p in points)}],'
        f'"outline_color":{_color(outline)},"outline_colors":[],"fill_color":{_color(fill)},'
        f'"thickness":{_num(thickness)},"metadata":{metadata}}}'
    )


def overlay_message(
    *,
    stamp: int,
    text: str | None,
    image_height: int = 480,
    style: str = "place",
) -> bytes:
    """Encode a corner label on the camera image (``foxglove.ImageAnnotations``).

    The label sits in the upper-left corner, its text :func:`overlay_font_size` tall (7 % of the
    image height), on a translucent box (:data:`OVERLAY_BACKGROUND` by ``style``: ``place``,
    ``revisit``, ``transition``). It is drawn with points annotations: a filled ``LINE_LOOP`` box
    and a white ``LINE_LIST`` of the text's strokes (a stroke font of
    :data:`OVERLAY_CHARACTERS`), whose ``metadata`` holds the text. ``text=None`` gives an
    annotation without a label (a frame that has no place, e.g. one that failed to decode): one
    empty ``LINE_LIST`` at the image's stamp, so that an Image panel synchronising annotations
    with images still finds one for every image.

    ``stamp`` must be the image's own stamp: the Image panel matches annotations to images by it.
    """
    # Only the stamp differs between the frames of one place: the rest is drawn once per label.
    return _time(stamp).join(_overlay_template(text, int(image_height), style)).encode()


@functools.lru_cache(maxsize=1024)
def _overlay_template(text: str | None, image_height: int, style: str) -> tuple[str, ...]:
    """:func:`overlay_message`'s JSON split where the stamp goes (``_STAMP``)."""
    t = _STAMP
    white = (1.0, 1.0, 1.0, 1.0)
    clear = (0.0, 0.0, 0.0, 0.0)
    if text is None:
        empty = _points_annotation(t, 4, [], outline=white, fill=clear, thickness=1)
        return tuple(f'{{"timestamp":{t},"circles":[],"points":[{empty}],"texts":[]}}'.split(t))
    unknown = sorted(set(text) - OVERLAY_CHARACTERS)
    if unknown:
        raise ValueError(f"the overlay label cannot draw {unknown}; it draws {sorted(_GLYPHS)}")
    if style not in OVERLAY_BACKGROUND:
        raise ValueError(f"overlay style is one of {sorted(OVERLAY_BACKGROUND)}, got {style!r}")
    size = overlay_font_size(image_height)
    unit = size / 8
    x0, y0, x1, y1 = overlay_box(text, image_height)
    pad = x0
    box = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    strokes: list[tuple[float, float]] = []
    for k, char in enumerate(text):
        left = x0 + pad + 4 * k * unit
        for line in _GLYPHS[char]:
            for (ax, ay), (bx, by) in zip(line[:-1], line[1:], strict=True):
                strokes += [(left + ax * unit, y0 + pad + ay * unit),
                            (left + bx * unit, y0 + pad + by * unit)]
    background = _points_annotation(
        t, 2, box, outline=clear, fill=OVERLAY_BACKGROUND[style], thickness=0
    )
    letters = _points_annotation(
        t, 4, strokes, outline=white, fill=clear, thickness=round(max(1.0, size / 9), 2),
        text=text,
    )
    message = f'{{"timestamp":{t},"circles":[],"points":[{background},{letters}],"texts":[]}}'
    return tuple(message.split(t))


Point = tuple[float, float, float]


@dataclass(frozen=True)
class GraphNode:
    """A place-graph node as drawn in the 3D panel (position in metres, in ``frame_id``)."""

    node_id: int
    position: Point
    label: str
    revisited: bool = False


@dataclass(frozen=True)
class GraphEdge:
    """An edge drawn as a polyline from ``source`` to ``target`` through ``via`` (metres)."""

    source: int
    target: int
    via: tuple[Point, ...] = ()


@dataclass(frozen=True)
class GraphMark:
    """A labelled marker at a position: where a revisit happened."""

    position: Point
    label: str


_IDENTITY_POSE = '{"position":{"x":0,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}}'
#: node colours: first visit, revisited; revisit markers; edges; the robot's path (all readable on
#: Foxglove's light and dark backgrounds)
NODE_COLOR = (0.2, 0.6, 1.0, 1.0)
REVISITED_COLOR = (1.0, 0.55, 0.1, 1.0)
EDGE_COLOR = (0.1, 0.45, 0.85, 1.0)
PATH_COLOR = (0.5, 0.5, 0.55, 0.7)


def _point(p: Sequence[float]) -> str:
    # + 0.0 makes -0.0 0.0: the cache holds one text for the two (equal) keys
    return _point_text(float(p[0]) + 0.0, float(p[1]) + 0.0, float(p[2]) + 0.0)


@functools.lru_cache(maxsize=1 << 16)
def _point_text(x: float, y: float, z: float) -> str:
    """Encode a point, once: every graph snapshot holds each node, edge and path point so far.

    Cached, the 3 ``repr`` calls of a point drawn in every later snapshot become one lookup. The
    cache holds at most 65536 points (about 20 MB), several times a snapshot's: at most
    ``topolog.places.positions.PATH_POINTS`` of the path, and the nodes and their edges' points.
    """
    return f'{{"x":{_num(x)},"y":{_num(y)},"z":{_num(z)}}}'


def _pose(p: Sequence[float]) -> str:
    return f'{{"position":{_point(p)},"orientation":{{"x":0,"y":0,"z":0,"w":1}}}}'


def _entity(stamp: str, frame_id: str, entity_id: str, **shapes: list[str]) -> str:
    kinds = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")
    body = ",".join(f'"{k}":[{",".join(shapes.get(k, []))}]' for k in kinds)
    return (
        f'{{"timestamp":{stamp},"frame_id":{_str(frame_id)},"id":{_str(entity_id)},'
        f'"lifetime":{{"sec":0,"nsec":0}},"frame_locked":false,"metadata":[],{body}}}'
    )


def _line_list(points: Sequence[Point], color: Sequence[float], thickness: float) -> str:
    return (
        f'{{"type":2,"pose":{_IDENTITY_POSE},"thickness":{_num(thickness)},"scale_invariant":true,'
        f'"points":[{",".join(_point(p) for p in points)}],"color":{_color(color)},'
        '"colors":[],"indices":[]}'
    )


def _label(p: Point, text: str, color: Sequence[float] = (1, 1, 1, 1)) -> str:
    return (
        f'{{"pose":{_pose(p)},"billboard":true,"font_size":12,"scale_invariant":true,'
        f'"color":{_color(color)},"text":{_str(text)}}}'
    )


def scene_update_message(
    *,
    stamp: int,
    nodes: Sequence[GraphNode],
    edges: Sequence[GraphEdge | tuple[int, int]],
    marks: Sequence[GraphMark] = (),
    path: Sequence[Point] = (),
    frame_id: str = "topolog_graph",
    entity_id: str = "place_graph",
    sphere_size: float = 0.6,
) -> bytes:
    """Encode the place graph as a ``foxglove.SceneUpdate``.

    The graph is entity ``entity_id``, and the robot's path a second entity ``robot_path`` when
    ``path`` is given.

    A sphere and a label per node (revisited nodes in orange), one line list for the edges (each
    edge a polyline through its ``via`` points), and a small orange sphere and label per mark; the
    path is a thin grey line. Every message holds the whole picture: after a seek Foxglove's 3D
    panel shows only the latest message of the topic. Republishing with the same ids replaces the
    previous graph.

    Parameters
    ----------
    nodes : sequence of GraphNode
    edges : sequence of GraphEdge or (int, int)
        Node ids joined by a traversal; unknown ids raise ``ValueError``.
    marks : sequence of GraphMark
    path : sequence of Point
    """
    where = {n.node_id: n.position for n in nodes}
    t = _time(stamp)
    spheres, texts = [], []
    s = _num(sphere_size)
    for n in nodes:
        color = REVISITED_COLOR if n.revisited else NODE_COLOR
        spheres.append(
            f'{{"pose":{_pose(n.position)},"size":{{"x":{s},"y":{s},"z":{s}}},'
            f'"color":{_color(color)}}}'
        )
        # beside the sphere (a label right above it would hide it in a top-down view)
        beside = (n.position[0] + sphere_size, n.position[1] + sphere_size, n.position[2])
        texts.append(_label(beside, n.label))
    m = _num(sphere_size * 0.45)
    for mark in marks:
        spheres.append(
            f'{{"pose":{_pose(mark.position)},"size":{{"x":{m},"y":{m},"z":{m}}},'
            f'"color":{_color(REVISITED_COLOR)}}}'
        )
        beside = (mark.position[0] + sphere_size * 0.6, mark.position[1] - sphere_size * 0.6,
                  mark.position[2])
        texts.append(_label(beside, mark.label, REVISITED_COLOR))
    points: list[Point] = []
    for edge in edges:
        e = edge if isinstance(edge, GraphEdge) else GraphEdge(*edge)
        if e.source not in where or e.target not in where:
            raise ValueError(f"edge ({e.source}, {e.target}) joins a node that is not in the graph")
        line = [where[e.source], *e.via, where[e.target]]
        for a, b in zip(line[:-1], line[1:], strict=True):
            points += [a, b]
    lines = [_line_list(points, EDGE_COLOR, 3)] if points else []
    entities = [_entity(t, frame_id, entity_id, spheres=spheres, lines=lines, texts=texts)]
    if path:
        pairs: list[Point] = []
        for a, b in zip(path[:-1], path[1:], strict=True):
            pairs += [a, b]
        trail = [_line_list(pairs, PATH_COLOR, 1.5)] if pairs else []
        entities.append(_entity(t, frame_id, "robot_path", lines=trail))
    return f'{{"deletions":[],"entities":[{",".join(entities)}]}}'.encode()


def frame_transform_message(
    *, stamp: int, parent_frame_id: str, child_frame_id: str, translation: Point
) -> bytes:
    """Encode a ``foxglove.FrameTransform`` (no rotation) of ``child_frame_id`` in its parent."""
    return (
        f'{{"timestamp":{_time(stamp)},"parent_frame_id":{_str(parent_frame_id)},'
        f'"child_frame_id":{_str(child_frame_id)},"translation":{_point(translation)},'
        '"rotation":{"x":0,"y":0,"z":0,"w":1}}'
    ).encode()
