"""Whether the place graph's layout on the robot's path keeps its cost on a day-long log.

A live run lays the graph out again at every new place (:func:`topolog.channels.write.
layout_graph`), and an offline run once at the end. On the robot's path that reads the position
of the frames of every node: O(frames) a layout, 0.7 s at 1M frames (9 h at 30 Hz), a stall of
the live frame loop at every new place. A log of more than
:data:`topolog.places.positions.LAYOUT_FRAMES` frames is laid out on a sample of them (every
k-th frame and each segment's first and last).

This bench builds a graph of one place a minute at 30 Hz (40 nodes, later places revisiting
them) over a random-walk pose track at 10 Hz, and times ``layout_graph`` (warm, best of
``--repeat``) with the sample and with every frame (``layout_frames(..., limit=n)``, the
baseline, measured in the same run), at each ``--frames``.

Run: ``python bench/speed/layout.py [--frames 100000 1000000 3000000] [--repeat 3]``
(about 20 s). Prints JSON.
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from unittest import mock

import numpy as np

import topolog.channels.write as write
from topolog.places.graph import PlaceGraph, PlaceNode, Segment, Traversal
from topolog.places.positions import layout_frames
from topolog.recording.poses import PoseTrack


def day_graph(n: int, place_frames: int = 1800, nodes: int = 40) -> PlaceGraph:
    """One place every ``place_frames`` frames; after ``nodes`` places, revisits at random."""
    rng = np.random.default_rng(0)
    graph = PlaceGraph()
    previous = 0
    for k, start in enumerate(range(0, n, place_frames)):
        seg = Segment(start, min(start + place_frames, n) - 1)
        node = k if k < nodes else int(rng.integers(0, nodes))
        if node == len(graph.nodes):
            graph.nodes.append(PlaceNode(node, [seg], np.zeros(18), start, seg.n_frames))
        else:
            graph.nodes[node].segments.append(seg)
        if k:
            graph.edges.append(Traversal(previous, node, start))
        previous = node
    return graph


def best_ms(run: object, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        run()  # type: ignore[operator]
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[100_000, 1_000_000, 3_000_000])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    rows = []
    for n in args.frames:
        graph = day_graph(n)
        stamps = (np.arange(n) * 1e9 / 30).astype(np.int64)
        rng = np.random.default_rng(1)
        times = stamps[::3].copy()
        poses = PoseTrack(times, np.cumsum(rng.normal(0, 0.01, (times.size, 3)), axis=0),
                          "odom", "base_link", "/odom")
        lay_out = functools.partial(write.layout_graph, graph, stamps, poses)
        sampled = best_ms(lay_out, args.repeat)
        every = lambda g, m, limit=None: layout_frames(g, m, limit=m)  # noqa: E731
        with mock.patch.object(write, "layout_frames", every):
            full = best_ms(lay_out, args.repeat)
        rows.append({
            "frames": n, "segments": sum(len(v.segments) for v in graph.nodes),
            "every_frame_ms": round(full, 1), "sampled_ms": round(sampled, 1),
            "ratio": round(sampled / full, 3),
        })
        print(json.dumps(rows[-1]), flush=True)


if __name__ == "__main__":
    main()
