"""What a Foxglove user sees: small overlays, a place graph on the path, the frames 3D needs.

One small overlay per image, a place graph on the robot's path (or a legible arc diagram without
poses), and the frames the 3D panel needs.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.channels.fixture_outputs import FIXTURES, OUTPUTS, fixture_output  # noqa: F401 - the fixture
from topolog.annotate.job import annotate_log
from topolog.channels.messages import overlay_box, overlay_font_size, topic_for
from topolog.output import read_topolog_metadata
from topolog.pipeline import RunSpec
from topolog.places.graph import PlaceGraph, PlaceNode, Revisit, Segment, Traversal
from topolog.places.positions import (
    ARC_SPACING,
    GRAPH_FRAME,
    PATH_POINTS,
    arc_layout,
    layout_frames,
    layout_on_path,
)

CAMERA = "/camera/image/compressed"
S = 1_000_000_000


def _messages(path: Path, topics: set[str] | None = None) -> dict[str, list[tuple[int, Any]]]:
    """Topic -> [(log time, message)] with JSON decoded and other messages' raw bytes."""
    from mcap.reader import make_reader

    out: dict[str, list[tuple[int, Any]]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=topics):
            body: Any = message.data
            if channel.message_encoding == "json":
                body = json.loads(message.data)
            out.setdefault(channel.topic, []).append((message.log_time, body))
    return out


def _ns(stamp: dict[str, int]) -> int:
    return stamp["sec"] * S + stamp["nsec"]


def _image_stamps(path: Path, topic: str) -> list[int]:
    """Header stamps of every message on an image topic (CDR: sec, nanosec after 4 bytes)."""
    import struct

    stamps = []
    for _, data in _messages(path, {topic})[topic]:
        sec, nsec = struct.unpack_from("<iI", data, 4)
        stamps.append(sec * S + nsec)
    return stamps


def _camera(path: Path) -> str:
    meta = read_topolog_metadata(path)
    assert meta is not None
    return str(json.loads(meta["cameras"])[0])


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_one_overlay_per_image_message_at_its_stamp(
    name: str, fixture_output: Callable[[str], Path]  # noqa: F811
) -> None:
    path = fixture_output(name)
    camera = _camera(path)
    overlays = _messages(path, {topic_for(camera, "place_overlay")})[
        topic_for(camera, "place_overlay")
    ]
    images = _image_stamps(path, camera)
    assert sorted(_ns(m["timestamp"]) for _, m in overlays) == sorted(images)
    places = _messages(path, {topic_for(camera, "place")})[topic_for(camera, "place")]
    labelled = [m for _, m in overlays if _label(m) is not None]
    assert len(labelled) == len(places)  # every decoded frame has its label
    empty = [m for _, m in overlays if _label(m) is None]
    assert len(empty) == len(images) - len(places)  # and every frame that failed to decode none
    for m in empty:  # ... but an annotation at its stamp, which a synchronised panel waits for
        assert [p["points"] for p in m["points"]] == [[]]
        assert {_ns(p["timestamp"]) for p in m["points"]} == {_ns(m["timestamp"])}
    if name == "office_rgbd.mcap":
        assert len(empty) == 3  # the fixture's three corrupt JPEGs
    for m in labelled:  # each annotation carries the image's stamp (1.48 groups them by it)
        assert {_ns(p["timestamp"]) for p in m["points"]} == {_ns(m["timestamp"])}


def _label(message: dict[str, Any]) -> str | None:
    """Return the text of an overlay's label (the strokes' metadata), None for an empty overlay."""
    for points in message["points"]:
        for pair in points["metadata"]:
            if pair["key"] == "text":
                return str(pair["value"])
    return None


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_the_overlay_is_a_small_corner_label(
    name: str, fixture_output: Callable[[str], Path]  # noqa: F811
) -> None:
    path = fixture_output(name)
    camera = _camera(path)
    topic = topic_for(camera, "place_overlay")
    from topolog.recording import open_recording

    with open_recording(path) as rec:
        info = next(s for s in rec.streams() if s.topic == camera)
    height, width = info.height, info.width
    seen = set()
    for _, message in _messages(path, {topic})[topic]:
        text = _label(message)
        if text is None:
            continue
        seen.add(text)
        assert text.startswith("place ") or text == "transition"
        box, strokes = message["points"]
        assert box["type"] == 2 and box["fill_color"]["a"] > 0 and strokes["type"] == 4
        xs = [p["x"] for p in box["points"]]
        ys = [p["y"] for p in box["points"]]
        assert (xs, ys) == (list(xs), list(ys))
        x0, y0, x1, y1 = overlay_box(text, height)
        assert (min(xs), min(ys), max(xs), max(ys)) == (x0, y0, x1, y1)
        # a corner, not a third: 11 % of the height (more only on images under 86 rows, where the
        # text keeps its 6 px minimum)
        assert y1 <= max(0.115 * height, 1.6 * 6) and x1 <= 0.3 * width
        # the strokes stay inside the box
        assert all(x0 <= p["x"] <= x1 and y0 <= p["y"] <= y1 for p in strokes["points"])
        assert overlay_font_size(height) <= max(6.0, 0.075 * height)
    assert any(t.startswith("place ") for t in seen)


@pytest.mark.parametrize("name", ["office_pano.mcap", "office_ros1.bag", "office_rosbag2"])
def test_the_graph_sits_on_the_robots_path(
    name: str, fixture_output: Callable[[str], Path]  # noqa: F811
) -> None:
    path = fixture_output(name)
    camera = _camera(path)
    meta = read_topolog_metadata(path)
    assert meta is not None
    graph = json.loads(meta["graph"])[camera]
    assert graph["frame_id"] == "odom" and "/tf (base_link in odom)" in graph["how"]
    from topolog.recording import open_recording
    from topolog.recording.poses import read_poses

    with open_recording(path) as rec:
        track = read_poses(rec)
    assert track is not None
    on_path = {tuple(np.round(p, 6)) for p in track.xyz}
    scenes = _messages(path, {topic_for(camera, "place_graph")})[topic_for(camera, "place_graph")]
    entities = [e for _, m in scenes for e in m["entities"]]
    assert {e["frame_id"] for e in entities} == {"odom"}
    assert {e["id"] for e in entities} == {"place_graph", "robot_path"}
    trails = [len(e["lines"][0]["points"]) if e["lines"] else 0
              for e in entities if e["id"] == "robot_path"]
    assert trails == sorted(trails)  # the path as far as the robot came
    last = [e for e in entities if e["id"] == "place_graph"][-1]
    nodes = [s["pose"]["position"] for s in last["spheres"]]
    if name in ("office_ros1.bag", "office_rosbag2"):
        # one place by its truth (*.truth.csv): the default method draws one node, once
        assert len(trails) == 1 and len(nodes) == 1
    else:
        assert trails[-1] > trails[0]
    assert nodes
    for p in nodes:  # each node is a position the robot had (its medoid frame)
        assert (round(p["x"], 6), round(p["y"], 6), round(p["z"], 6)) in on_path
    x0, y0, x1, y1 = graph["extent"]
    assert all(x0 - 1e-3 <= p["x"] <= x1 + 1e-3 and y0 - 1e-3 <= p["y"] <= y1 + 1e-3
               for p in nodes)
    frames = _messages(path, {topic_for(camera, "place_frame")})[topic_for(camera, "place_frame")]
    assert frames and {m["parent_frame_id"] for _, m in frames} == {"odom"}
    assert frames[0][0] == min(t for t, _ in scenes)  # the frame exists from the first message


def test_revisits_are_marked_where_they_happened(
    fixture_output: Callable[[str], Path],  # noqa: F811
) -> None:
    path = fixture_output("office_pano.mcap")
    scenes = _messages(path, {topic_for(CAMERA, "place_graph")})[topic_for(CAMERA, "place_graph")]
    last = [e for _, m in scenes for e in m["entities"] if e["id"] == "place_graph"][-1]
    marks = [t["text"] for t in last["texts"] if t["text"].startswith("back to ")]
    assert marks  # the office loop revisits the corridor and the lab
    assert any(t["text"].endswith(" x2") for t in last["texts"])  # a node visited twice


def _without_poses(source: Path, target: Path) -> Path:
    """Copy an MCAP fixture without its pose topics (/odom, /tf)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(source, "rb") as f, open(target, "wb") as out:
        reader = make_reader(f)
        writer = Writer(out)
        writer.start(profile=reader.get_header().profile, library="test")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages():
            if channel.topic in ("/odom", "/tf"):
                continue
            if channel.id not in channels:
                if schema is not None and schema.id not in schemas:
                    schemas[schema.id] = writer.register_schema(
                        schema.name, schema.encoding, schema.data
                    )
                channels[channel.id] = writer.register_channel(
                    channel.topic,
                    channel.message_encoding,
                    schemas.get(schema.id, 0) if schema is not None else 0,
                )
            writer.add_message(
                channels[channel.id], message.log_time, message.data, message.publish_time
            )
        writer.finish()
    return target


def test_without_poses_the_graph_is_an_arc_diagram_in_its_own_frame(tmp_path: Path) -> None:
    log = _without_poses(FIXTURES / "office_pano.mcap", tmp_path / "no_poses.mcap")
    out = tmp_path / "annotated.mcap"
    # the gist method's graph of the office loop returns to a node two places back (an arc); the
    # place method's graph of it is a chain whose returns all go to a neighbour: no arc to draw
    annotate_log(log, RunSpec(method="gist"), output=out, progress=False)
    graph = json.loads((read_topolog_metadata(out) or {})["graph"])[CAMERA]
    assert graph["frame_id"] == GRAPH_FRAME and graph["how"].startswith("arc diagram")
    assert graph["extent"][3] > 0  # the arcs of the loop's returns are inside the 3D view
    scenes = _messages(out, {topic_for(CAMERA, "place_graph")})[topic_for(CAMERA, "place_graph")]
    entities = [e for _, m in scenes for e in m["entities"]]
    assert {e["id"] for e in entities} == {"place_graph"}  # no robot path without poses
    assert {e["frame_id"] for e in entities} == {GRAPH_FRAME}
    last = entities[-1]
    xs = sorted(s["pose"]["position"]["x"] for s in last["spheres"])
    assert xs == [ARC_SPACING * k for k in range(len(xs))]
    frames = _messages(out, {topic_for(CAMERA, "place_frame")})[topic_for(CAMERA, "place_frame")]
    assert {m["parent_frame_id"] for _, m in frames} == {GRAPH_FRAME}


def _graph() -> PlaceGraph:
    """0 -> 1 -> 2 -> 1 (revisit) -> 3, over frames 0..39."""
    seg = [Segment(0, 9), Segment(10, 19), Segment(20, 24), Segment(25, 29), Segment(30, 39)]
    nodes = [
        PlaceNode(0, [seg[0]], np.zeros(2), 0, 10),
        PlaceNode(1, [seg[1], seg[3]], np.zeros(2), 10, 15),
        PlaceNode(2, [seg[2]], np.zeros(2), 20, 5),
        PlaceNode(3, [seg[4]], np.zeros(2), 30, 10),
    ]
    edges = [Traversal(0, 1, 10), Traversal(1, 2, 20), Traversal(2, 1, 25), Traversal(1, 3, 30)]
    return PlaceGraph(nodes, edges, [Revisit(1, seg[3], 0.1)])


def test_layout_on_path_uses_medoid_frames_and_follows_the_path() -> None:
    graph = _graph()
    # The robot drives along x, 1 m per frame, and back along y during frames 25..29.
    xyz = np.array([[float(i), 0.0, 0.0] for i in range(40)])
    xyz[25:30] = [[24.0, float(k + 1), 0.0] for k in range(5)]
    xyz[12] = np.nan  # a frame without a pose
    layout = layout_on_path(graph, xyz, "map", "test")
    assert layout is not None and layout.on_path and layout.frame_id == "map"
    assert layout.nodes[0] == (4.0, 0.0, 0.0) or layout.nodes[0] == (5.0, 0.0, 0.0)
    # node 1 is frames 10..19 and 25..29: its medoid is one of those frames' positions
    assert layout.nodes[1] in {tuple(p) for p in xyz[[*range(10, 20), *range(25, 30)]]}
    assert set(layout.edges) == {(0, 1), (1, 2), (1, 3)}  # 2 -> 1 is the edge 1 -> 2 again
    assert layout.edges[(0, 1)] == ((9.0, 0.0, 0.0), (10.0, 0.0, 0.0))
    assert layout.marks == [(25, 1, (24.0, 1.0, 0.0))]
    assert layout.path[0] == (0.0, 0.0, 0.0) and len(layout.path) == 39
    assert layout.path_at == [i for i in range(40) if i != 12]
    assert layout_on_path(graph, np.full((40, 3), np.nan), "map", "test") is None


def test_a_long_log_is_laid_out_on_a_sample_of_its_frames() -> None:
    # 40 places of 500 frames on a random walk, revisits among them: laid out on every 10th frame
    # plus each segment's ends, the nodes stay within a few steps of the full layout's, and the
    # edges and revisit marks start and end at the same frames
    rng = np.random.default_rng(3)
    n, length = 20_000, 500
    xyz = np.cumsum(rng.normal(0.0, 0.05, (n, 3)), axis=0)
    nodes: list[PlaceNode] = []
    edges, revisits = [], []
    previous = 0
    for k, start in enumerate(range(0, n, length)):
        seg = Segment(start, start + length - 1)
        node = k if k < 25 else int(rng.integers(0, 25))
        if node == len(nodes):
            nodes.append(PlaceNode(node, [seg], np.zeros(2), start, length))
        else:
            nodes[node].segments.append(seg)
            revisits.append(Revisit(node, seg, 0.1))
        if k:
            edges.append(Traversal(previous, node, start))
        previous = node
    graph = PlaceGraph(nodes, edges, revisits)
    full = layout_on_path(graph, xyz, "map", "test")
    frames = layout_frames(graph, n, limit=2_000)
    assert frames.size < 2_200 and np.all(np.diff(frames) > 0)
    assert layout_frames(graph, n, limit=n).tolist() == list(range(n))
    sampled = layout_on_path(graph, xyz[frames], "map", "test", frames)
    assert full is not None and sampled is not None
    for node in full.nodes:
        assert np.linalg.norm(np.subtract(full.nodes[node], sampled.nodes[node])) < 1.0
    assert sampled.marks == full.marks
    assert sampled.edges.keys() == full.edges.keys()
    for key, line in full.edges.items():
        assert (sampled.edges[key][0], sampled.edges[key][-1]) == (line[0], line[-1])
    assert set(sampled.path_at) <= set(frames.tolist()) and len(sampled.path) <= PATH_POINTS


def test_arc_layout_is_deterministic_and_keeps_returns_off_the_chain() -> None:
    graph = _graph()
    graph.edges.append(Traversal(3, 0, 40))
    a, b = arc_layout(graph), arc_layout(graph)
    assert a == b and a.frame_id == GRAPH_FRAME and not a.on_path
    assert a.nodes == {k: (ARC_SPACING * k, 0.0, 0.0) for k in range(4)}
    assert a.edges[(0, 1)] == () and a.edges[(1, 2)] == ()
    arc = a.edges[(3, 0)]  # from x = 6 back to x = 0, as high as half its span
    assert arc[0][0] > arc[-1][0] and max(y for _, y, _ in arc) == pytest.approx(3.0, abs=0.1)
    assert all(y > 0 for _, y, _ in arc)
