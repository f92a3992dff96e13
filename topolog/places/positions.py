"""Where to draw the place graph: on the robot's path when the log has poses, else an arc diagram.

With poses (:func:`layout_on_path`, positions from :mod:`topolog.recording.poses`, in the poses'
own fixed frame, e.g. ``odom`` or ``map``):

* a node sits at the robot's position at the node's *medoid frame*: of all the frames of all its
  visits, the one whose position is nearest the mean of their positions. Unlike the mean itself,
  that is a point the robot actually occupied (the mean of an L-shaped room or of a corridor
  driven both ways can lie in a wall);
* an edge follows the robot's path from the last frame of the place it left to the first frame of
  the place it entered (through the doorway, and the transition frames between two places);
* a revisit is marked where it happened: at the robot's position at the first frame of the
  segment that was merged into an earlier node;
* the robot's path is drawn too (thinned to at most :data:`PATH_POINTS` points), as far as the
  robot has come at each moment the graph is published.

Without poses (:func:`arc_layout`, frame :data:`GRAPH_FRAME`): an arc diagram. Nodes lie on the x
axis in order of first visit, :data:`ARC_SPACING` metres apart (node ``k`` at ``x = 2 k``); an
edge between neighbours in that order is a straight line, any other edge (a return to an earlier
place) an arc on the +y side as high as half its span, so that loops stay apart from the chain.
The layout depends only on the graph, so the same graph is always drawn the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from topolog.places.graph import PlaceGraph

Point = tuple[float, float, float]

#: frame of the graph when the log has no poses (published by topolog as a FrameTransform root)
GRAPH_FRAME = "topolog_graph"
#: distance between consecutive nodes of the arc diagram, metres
ARC_SPACING = 2.0
#: at most this many points of the robot's path are drawn
PATH_POINTS = 500
#: at most this many points per edge polyline
EDGE_POINTS = 24
#: a log of more frames is laid out on a sample of about this many (:func:`layout_frames`): on
#: every frame, 9 h at 30 Hz took 0.63 s a layout, and a live run lays the graph out again at
#: every new place
LAYOUT_FRAMES = 100_000


@dataclass(frozen=True)
class GraphLayout:
    """Positions for drawing a :class:`PlaceGraph`.

    Attributes
    ----------
    frame_id : str
        The frame every position is in.
    how : str
        How the positions were chosen, for the user (``"robot position from /odom ... in odom"``
        or ``"arc diagram (no poses in the log)"``).
    on_path : bool
        True when the positions are the robot's (from poses).
    nodes : dict of int to Point
        Position of each node.
    edges : dict of (int, int) to tuple of Point
        Each traversed pair of nodes (in the order first traversed) with the points its line
        passes through between the two nodes.
    marks : list of (int, int, Point)
        ``(stream position, node, where)`` of each revisit.
    path : list of Point
        The robot's path (empty without poses).
    path_at : list of int
        The stream position of each point of ``path``.
    size : float
        A sphere size that suits the layout's extent, metres.
    """

    frame_id: str
    how: str
    on_path: bool
    nodes: dict[int, Point]
    edges: dict[tuple[int, int], tuple[Point, ...]] = field(default_factory=dict)
    marks: list[tuple[int, int, Point]] = field(default_factory=list)
    path: list[Point] = field(default_factory=list)
    path_at: list[int] = field(default_factory=list)
    size: float = 0.6


def _pt(row: npt.NDArray[np.float64]) -> Point:
    return (float(row[0]), float(row[1]), float(row[2]))


def _thin(points: npt.NDArray[Any], limit: int) -> npt.NDArray[Any]:
    """At most ``limit`` points, evenly spaced in index, keeping the first and the last."""
    if len(points) <= limit:
        return points
    keep = np.unique(np.linspace(0, len(points) - 1, limit).round().astype(np.int64))
    return points[keep]


def _node_rows(
    graph: PlaceGraph, node: int, frames: npt.NDArray[np.int64]
) -> npt.NDArray[np.int64]:
    """Rows of ``frames`` (sorted frame indices) that lie in one of the node's segments."""
    ranges = [
        np.arange(frames.searchsorted(s.start, "left"), frames.searchsorted(s.end, "right"))
        for s in graph.nodes[node].segments
    ]
    return np.concatenate(ranges) if ranges else np.zeros(0, np.int64)


def layout_frames(graph: PlaceGraph, n: int, limit: int | None = None) -> npt.NDArray[np.int64]:
    """Return the frames whose positions :func:`layout_on_path` needs: all, or a sample.

    Parameters
    ----------
    graph : PlaceGraph
    n : int
        Frames in the stream.
    limit : int, optional
        Sample every ``ceil(n / limit)``-th frame, plus each segment's first and last frame
        (where edges and revisit marks start and end). Default :data:`LAYOUT_FRAMES`.

    Returns
    -------
    (M,) int64
        Sorted frame indices; ``arange(n)`` when ``n <= limit``.
    """
    limit = LAYOUT_FRAMES if limit is None else limit
    if n <= limit:
        return np.arange(n, dtype=np.int64)
    ends = [e for node in graph.nodes for s in node.segments for e in (s.start, s.end)]
    every = np.arange(0, n, -(-n // limit), dtype=np.int64)
    out = np.concatenate([every, np.clip(np.asarray(ends, np.int64), 0, n - 1)])
    out.sort()
    return out[np.r_[True, out[1:] != out[:-1]]]  # np.unique, without its hashing


def medoid_position(frames_xyz: npt.NDArray[np.float64]) -> Point | None:
    """Find the position nearest the mean of a set of positions.

    Rows with a NaN (or any non-finite value) are ignored, both for the mean and as candidates.

    Parameters
    ----------
    frames_xyz : (n, 3) float64
        Positions, one row a frame.

    Returns
    -------
    Point or None
        The finite row nearest (in Euclidean distance) the mean of the finite rows, or None when
        there is no finite row.
    """
    xyz = frames_xyz[np.isfinite(frames_xyz).all(axis=1)]
    if not len(xyz):
        return None
    mean = xyz.mean(axis=0)
    return _pt(xyz[int(np.argmin(((xyz - mean) ** 2).sum(axis=1)))])


def layout_on_path(
    graph: PlaceGraph,
    positions: npt.NDArray[np.float64],
    frame_id: str,
    how: str,
    frames: npt.NDArray[np.int64] | None = None,
) -> GraphLayout | None:
    """Lay the graph out on the robot's path.

    Parameters
    ----------
    graph : PlaceGraph
        Segments and traversals in stream positions ``0..N-1``.
    positions : (M, 3) float64
        The robot's position at each of ``frames`` (NaN where unknown).
    frame_id : str
        The fixed frame of ``positions``.
    how : str
        Where the positions came from (kept in :attr:`GraphLayout.how`).
    frames : (M,) int64, optional
        The sorted stream positions ``positions`` are at (:func:`layout_frames`: a day-long log
        is laid out on a sample of its frames, so that the cost does not grow with it); default
        every frame, ``0..M-1``.

    Returns
    -------
    GraphLayout or None
        None when no frame has a position (use :func:`arc_layout`).
    """
    if frames is None:
        frames = np.arange(len(positions), dtype=np.int64)
    finite = np.asarray(np.isfinite(positions).all(axis=1), dtype=bool)
    if not finite.any():
        return None
    known = np.flatnonzero(finite)  # rows
    nodes: dict[int, Point] = {}
    for node in graph.nodes:
        rows = _node_rows(graph, node.id, frames)
        where = medoid_position(positions[rows]) if rows.size else None
        if where is None:
            # No pose during this place: the robot's position at the nearest frame that has one.
            middle = frames[rows[len(rows) // 2]] if rows.size else 0
            where = _pt(positions[known[np.argmin(np.abs(frames[known] - middle))]])
        nodes[node.id] = where
    ends: dict[int, list[int]] = {}
    for node in graph.nodes:
        ends[node.id] = sorted(s.end for s in node.segments)
    last = int(frames[-1])
    edges: dict[tuple[int, int], tuple[Point, ...]] = {}
    for step in graph.edges:
        key = (step.source, step.target)
        if key in edges or (step.target, step.source) in edges:
            continue
        before = [e for e in ends.get(step.source, []) if e < step.at]
        left = before[-1] if before else max(step.at - 1, 0)
        lo = int(frames.searchsorted(max(left, 0), "left"))
        hi = int(frames.searchsorted(min(step.at, last), "right"))
        span = positions[lo:hi]
        span = span[np.isfinite(span).all(axis=1)]
        edges[key] = tuple(_pt(p) for p in _thin(span, EDGE_POINTS))
    marks = []
    for revisit in graph.revisits:
        at = min(max(revisit.segment.start, 0), last)
        row = int(frames.searchsorted(at, "left"))
        if row < len(frames) and frames[row] == at and finite[row]:
            marks.append((at, revisit.node, _pt(positions[row])))
    path = positions[finite]
    steps = np.r_[True, np.linalg.norm(np.diff(path, axis=0), axis=1) > 0.02]
    kept = _thin(known[steps], PATH_POINTS)
    path = positions[kept]
    extent = float(np.ptp(path[:, :2], axis=0).max()) if len(path) > 1 else 0.0
    size = float(min(1.0, max(0.2, 0.05 * extent)))
    return GraphLayout(
        frame_id=frame_id,
        how=how,
        on_path=True,
        nodes=nodes,
        edges=edges,
        marks=marks,
        path=[_pt(p) for p in path],
        path_at=[int(frames[i]) for i in kept],
        size=size,
    )


def arc_layout(graph: PlaceGraph, frame_id: str = GRAPH_FRAME) -> GraphLayout:
    """Lay the graph out as an arc diagram (see the module docstring).

    Parameters
    ----------
    graph : PlaceGraph
        The graph to draw.
    frame_id : str, default GRAPH_FRAME
        The frame the layout is in.

    Returns
    -------
    GraphLayout
        Nodes on the x axis in order of first visit, :data:`ARC_SPACING` apart; edges between
        non-neighbours as arcs on the +y side.
    """
    order = {node.id: k for k, node in enumerate(sorted(graph.nodes, key=lambda v: (
        min((s.start for s in v.segments), default=0), v.id)))}
    nodes = {nid: (ARC_SPACING * k, 0.0, 0.0) for nid, k in order.items()}
    edges: dict[tuple[int, int], tuple[Point, ...]] = {}
    for step in graph.edges:
        key = (step.source, step.target)
        if key in edges or (step.target, step.source) in edges:
            continue
        a, b = order[step.source], order[step.target]
        if abs(a - b) <= 1:
            edges[key] = ()
            continue
        x0, x1 = ARC_SPACING * a, ARC_SPACING * b
        middle, radius = (x0 + x1) / 2, abs(x1 - x0) / 2
        angles = np.linspace(0.0, np.pi, 17)[1:-1]
        # From the source's end of the arc to the target's.
        sign = 1.0 if x1 > x0 else -1.0
        edges[key] = tuple(
            (middle - sign * radius * float(np.cos(t)), radius * float(np.sin(t)), 0.0)
            for t in angles
        )
    return GraphLayout(
        frame_id=frame_id,
        how=f"arc diagram in frame {frame_id} (no poses in the log): nodes along x in order of "
        f"first visit, {ARC_SPACING:g} m apart",
        on_path=False,
        nodes=nodes,
        edges=edges,
    )
