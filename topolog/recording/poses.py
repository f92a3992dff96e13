"""The robot's position over time, from whatever pose topics a log has.

One pass over the log's pose topics (:meth:`Recording.decoded`) gives a time-sorted track of the
robot's position ``(t_ns, x, y, z)`` in one fixed frame, used to put each place-graph node where the
robot was while in that place (:mod:`topolog.places.positions`).

Sources, best first (the first one that gives a track wins):

1. **Transforms**: ``tf2_msgs/TFMessage`` (``/tf``, ``/tf_static``) and ``foxglove.FrameTransform``
   / ``FrameTransforms``. Following REP 105, the robot is the first of :data:`BASE_FRAMES` that is
   a child frame; its position is composed up through the fixed frames :data:`FIXED_FRAMES` it
   hangs from (``map -> odom -> base_link`` gives ``base_link`` in ``map``). Only those transforms
   are kept: a robot's joint transforms are never stored.
2. ``nav_msgs/Odometry``: ``pose.pose.position`` in ``header.frame_id``.
3. ``geometry_msgs/PoseWithCovarianceStamped``, ``geometry_msgs/PoseStamped``,
   ``foxglove.PoseInFrame``: the pose in its frame.

Times are header stamps (log time when a stamp is 0), the same clock as
:attr:`topolog.recording.Frame.stamp`. Memory is bounded: each track keeps at most one sample per
``min_interval_ns`` (20 ms by default), and at most ``max_samples`` samples (when full, every other
sample is dropped and the interval doubles). Messages are decoded with the format's generic decoder
(CDR, ROS 1, JSON); a protobuf pose topic is skipped with a warning.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from topolog.recording.wire import INT64_MAX

if TYPE_CHECKING:
    from topolog.recording import Recording

log = logging.getLogger(__name__)

#: the robot's own frame, in order of preference (REP 105)
BASE_FRAMES = ("base_link", "base_footprint", "base")
#: fixed frames a robot's base hangs from (REP 105), composed up to the last one present
FIXED_FRAMES = ("odom", "map", "world", "earth", "odom_combined")

#: message type (without ``/msg/``) -> kind of pose source
POSE_TYPES = {
    "tf2_msgs/TFMessage": "tf",
    "foxglove.FrameTransform": "tf",
    "foxglove.FrameTransforms": "tf",
    "nav_msgs/Odometry": "odometry",
    "geometry_msgs/PoseWithCovarianceStamped": "pose",
    "geometry_msgs/PoseStamped": "pose",
    "foxglove.PoseInFrame": "pose",
}
_PREFERENCE = ("tf", "odometry", "pose")


@dataclass(frozen=True)
class PoseTrack:
    """The robot's position over time in one frame.

    Attributes
    ----------
    times : (N,) int64
        Nanoseconds (header stamps), increasing.
    xyz : (N, 3) float64
        Position in ``frame_id``, metres.
    frame_id : str
        The fixed frame the positions are in (e.g. ``odom`` or ``map``).
    child_frame_id : str
        The robot frame whose position this is (``base_link``), or ``""`` when the source does
        not name it.
    source : str
        What it was read from, e.g. ``/odom (nav_msgs/Odometry)`` or ``/tf: base_link in map``.
    """

    times: npt.NDArray[np.int64]
    xyz: npt.NDArray[np.float64]
    frame_id: str
    child_frame_id: str
    source: str

    def __len__(self) -> int:
        return int(self.times.size)

    def at(self, times: npt.ArrayLike, max_gap_ns: int = 1_000_000_000) -> npt.NDArray[np.float64]:
        """Positions at ``times`` (ns), linearly interpolated between samples.

        Parameters
        ----------
        times : (M,) int
        max_gap_ns : int
            A time further than this from every sample (before the first, after the last, or in
            a gap of the track longer than twice this) gets NaN.

        Returns
        -------
        (M, 3) float64
        """
        t = np.asarray(times, dtype=np.int64)
        out = np.full((t.size, 3), np.nan)
        if not len(self) or not t.size:
            return out
        base = self.times[0]
        ts = (self.times - base).astype(np.float64)
        q = (t - base).astype(np.float64)
        for axis in range(3):
            out[:, axis] = np.interp(q, ts, self.xyz[:, axis])
        right = np.searchsorted(self.times, t, side="left").clip(0, len(self) - 1)
        left = (right - 1).clip(0, len(self) - 1)
        near = np.minimum(np.abs(self.times[right] - t), np.abs(self.times[left] - t))
        out[near > max_gap_ns] = np.nan
        return out


class _Track:
    """A bounded, decimated time series of (t, x, y, z[, qx, qy, qz, qw])."""

    def __init__(self, width: int, min_interval_ns: int, max_samples: int) -> None:
        self.rows: list[tuple[float, ...]] = []
        self.times: list[int] = []
        self.width = width
        self.interval = max(0, int(min_interval_ns))
        self.max_samples = max(2, int(max_samples))
        self.last = -(2**62)

    def add(self, t: int, row: tuple[float, ...]) -> None:
        if abs(t) > INT64_MAX:  # an MCAP log time past 2262 (uint64): no pose can stand there
            return
        if abs(t - self.last) < self.interval:
            return
        if not all(math.isfinite(v) for v in row):
            return
        self.last = t
        self.times.append(t)
        self.rows.append(row)
        if len(self.rows) > self.max_samples:
            self.times = self.times[::2]
            self.rows = self.rows[::2]
            self.interval = max(2 * self.interval, 1)

    def arrays(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        times = np.asarray(self.times, dtype=np.int64)
        rows = np.asarray(self.rows, dtype=np.float64).reshape(-1, self.width)
        order = np.argsort(times, kind="stable")
        return times[order], rows[order]


def _get(obj: Any, *names: str) -> Any:
    """Get the first of ``names`` that ``obj`` has (dict key or attribute), else None."""
    for name in names:
        if isinstance(obj, dict):
            if name in obj:
                return obj[name]
        elif hasattr(obj, name):
            return getattr(obj, name)
    return None


def _ns(stamp: Any) -> int:
    if stamp is None:
        return 0
    sec = _get(stamp, "sec", "secs")
    nsec = _get(stamp, "nanosec", "nsec", "nsecs")
    try:
        ns = int(sec or 0) * 1_000_000_000 + int(nsec or 0)
    except (TypeError, ValueError, OverflowError):
        return 0
    return ns if abs(ns) <= INT64_MAX else 0  # a corrupt stamp: the log time stands for it


def _xyz(point: Any) -> tuple[float, float, float]:
    return (float(_get(point, "x") or 0.0), float(_get(point, "y") or 0.0),
            float(_get(point, "z") or 0.0))


def _quat(q: Any) -> tuple[float, float, float, float]:
    if q is None:
        return (0.0, 0.0, 0.0, 1.0)
    w = _get(q, "w")
    return (float(_get(q, "x") or 0.0), float(_get(q, "y") or 0.0), float(_get(q, "z") or 0.0),
            1.0 if w is None else float(w))


def _stamp_or(header_stamp: int, log_time: int) -> int:
    return header_stamp if header_stamp > 0 else log_time


def _transforms(kind: str, msg: Any, log_time: int) -> Iterator[tuple[str, str, int, Any, Any]]:
    """(parent, child, t, translation, rotation) of each transform in a tf-like message."""
    items = _get(msg, "transforms")
    for item in items if items is not None else [msg]:
        if _get(item, "parent_frame_id") is not None:  # foxglove.FrameTransform
            yield (str(_get(item, "parent_frame_id")), str(_get(item, "child_frame_id")),
                   _stamp_or(_ns(_get(item, "timestamp")), log_time),
                   _get(item, "translation"), _get(item, "rotation"))
        else:  # geometry_msgs/TransformStamped
            header = _get(item, "header")
            transform = _get(item, "transform")
            yield (str(_get(header, "frame_id") or ""), str(_get(item, "child_frame_id") or ""),
                   _stamp_or(_ns(_get(header, "stamp")), log_time),
                   _get(transform, "translation"), _get(transform, "rotation"))


def _pose_of(kind: str, type_name: str, msg: Any) -> tuple[str, str, int, Any]:
    """(frame, child, header stamp, position) of an odometry or pose message."""
    if type_name == "foxglove.PoseInFrame":
        return (str(_get(msg, "frame_id") or ""), "", _ns(_get(msg, "timestamp")),
                _get(_get(msg, "pose"), "position"))
    header = _get(msg, "header")
    pose = _get(msg, "pose")
    if kind == "odometry" or type_name.endswith("PoseWithCovarianceStamped"):
        pose = _get(pose, "pose")  # PoseWithCovariance -> Pose
    child = str(_get(msg, "child_frame_id") or "") if kind == "odometry" else ""
    return (str(_get(header, "frame_id") or ""), child, _ns(_get(header, "stamp")),
            _get(pose, "position"))


def _normal_type(name: str) -> str:
    return name.replace("/msg/", "/")


def pose_topics(topics: dict[str, str]) -> dict[str, str]:
    """Select the topics of a log that :func:`read_poses` reads.

    topolog's own channels (``/topolog/...``, e.g. its ``place_frame`` transforms) are not poses.

    Parameters
    ----------
    topics : dict of str to str
        Every topic of the log, with its message type.

    Returns
    -------
    dict of str to str
        Topic to normalised type name (one of :data:`POSE_TYPES`), sorted by topic.
    """
    return {t: _normal_type(m) for t, m in sorted(topics.items())
            if _normal_type(m) in POSE_TYPES and not t.startswith("/topolog/")}


def _rotate(q: npt.NDArray[np.float64], v: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Rotate vectors ``v`` (N, 3) by unit quaternions ``q`` (N, 4) as (x, y, z, w)."""
    u, w = q[:, :3], q[:, 3:4]
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    norm[norm == 0] = 1.0
    u, w = u / norm, w / norm
    t = 2.0 * np.cross(u, v)
    return np.asarray(v + w * t + np.cross(u, t), dtype=np.float64)


def _sample(times: npt.NDArray[np.int64], rows: npt.NDArray[np.float64],
            at: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """Sample ``rows`` at the latest time at or before each of ``at``.

    Before the first sample, the first row is used.

    Parameters
    ----------
    times : (N,) int64
        Sorted sample times, ns.
    rows : (N, K) float64
        The samples.
    at : (M,) int64
        The times to sample at, ns.

    Returns
    -------
    (M, K) float64
        One row of ``rows`` for each of ``at``.
    """
    i = (np.searchsorted(times, at, side="right") - 1).clip(0, len(times) - 1)
    return rows[i]


@dataclass(frozen=True)
class _Composed:
    times: npt.NDArray[np.int64]
    xyz: npt.NDArray[np.float64]
    frame_id: str
    child_frame_id: str
    links: tuple[tuple[str, str], ...]

    def __len__(self) -> int:
        return int(self.times.size)


def _compose_tf(edges: dict[tuple[str, str], _Track]) -> _Composed | None:
    """Compose the base frame's position in the top fixed frame it hangs from.

    The base is the first of :data:`BASE_FRAMES` that is a child in ``edges``; its chain of
    parents is followed up (at most 8 links, stopping at a cycle or a link without samples).

    Parameters
    ----------
    edges : dict of (str, str) to _Track
        The transform samples of each ``(parent, child)`` edge.

    Returns
    -------
    _Composed or None
        The composed track; None without a base frame or samples of its first link.
    """
    parent_of = {child: parent for parent, child in edges}
    base = next((b for b in BASE_FRAMES if b in parent_of), None)
    if base is None:
        return None
    chain = [(parent_of[base], base)]
    while chain[-1][0] in parent_of and len(chain) < 8:
        frame = chain[-1][0]
        if parent_of[frame] in (c for _, c in chain):
            break  # a cycle in the tree: stop where we are
        chain.append((parent_of[frame], frame))
    times, rows = edges[chain[0]].arrays()
    if not times.size:
        return None
    xyz = rows[:, :3].copy()
    used = [chain[0]]
    for link in chain[1:]:
        ptimes, prows = edges[link].arrays()
        if not ptimes.size:
            break
        parent = _sample(ptimes, prows, times)
        xyz = _rotate(parent[:, 3:7], xyz) + parent[:, :3]
        used.append(link)
    return _Composed(times, xyz, used[-1][0], base, tuple(used))


def read_poses(
    recording: Recording,
    *,
    topics: Iterable[str] | None = None,
    min_interval_ns: int = 20_000_000,
    max_samples: int = 200_000,
) -> PoseTrack | None:
    """Read the robot's position over time from the log's pose topics.

    Parameters
    ----------
    recording : Recording
    topics : iterable of str, optional
        Pose topics to consider (default: every topic of a type in :data:`POSE_TYPES`).
    min_interval_ns : int
        Keep at most one sample per this interval per track (20 ms).
    max_samples : int
        Upper bound on the samples kept per track.

    Returns
    -------
    PoseTrack or None
        From the best source (see the module docstring); None when no pose topic gives a
        single finite position.
    """
    available = pose_topics(recording.topics())
    chosen = available if topics is None else {t: available[t] for t in topics if t in available}
    if not chosen:
        return None
    edges: dict[tuple[str, str], _Track] = {}
    edge_topics: dict[tuple[str, str], str] = {}
    tracks: dict[str, _Track] = {}
    frames: dict[str, tuple[str, str]] = {}
    keep = set(BASE_FRAMES) | set(FIXED_FRAMES)
    for topic, log_time, msg in recording.decoded(list(chosen)):
        type_name = chosen[topic]
        kind = POSE_TYPES[type_name]
        try:
            if kind == "tf":
                for parent, child, t, translation, rotation in _transforms(kind, msg, log_time):
                    # Only the robot's base and the fixed frames above it: never every joint.
                    if child.lstrip("/") not in keep or not parent:
                        continue
                    key = (parent.lstrip("/"), child.lstrip("/"))
                    track = edges.get(key)
                    if track is None:
                        track = edges[key] = _Track(7, min_interval_ns, max_samples)
                        edge_topics[key] = topic
                    track.add(t, (*_xyz(translation), *_quat(rotation)))
                continue
            frame, child, stamp, position = _pose_of(kind, type_name, msg)
        except (TypeError, ValueError, AttributeError) as error:
            log.debug("%s: %s: unreadable pose message (%s)", recording.path, topic, error)
            continue
        if position is None:
            continue
        track = tracks.get(topic)
        if track is None:
            track = tracks[topic] = _Track(3, min_interval_ns, max_samples)
            frames[topic] = (frame.lstrip("/"), child.lstrip("/"))
        track.add(_stamp_or(stamp, log_time), _xyz(position))
    if edges:
        composed = _compose_tf(edges)
        if composed is not None and len(composed):
            used = ", ".join(sorted({edge_topics[key] for key in composed.links}))
            base, root = composed.child_frame_id, composed.frame_id
            return PoseTrack(composed.times, composed.xyz, root, base, f"{used} ({base} in {root})")
    for kind in _PREFERENCE[1:]:
        for topic, type_name in chosen.items():
            if POSE_TYPES[type_name] != kind or topic not in tracks:
                continue
            times, xyz = tracks[topic].arrays()
            if times.size:
                frame, child = frames[topic]
                return PoseTrack(times, xyz, frame or "odom", child, f"{topic} ({type_name})")
    return None
