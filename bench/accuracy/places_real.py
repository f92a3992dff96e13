"""Revisits found by the place graph: rtabmap corridor loop (real) and the sim office loop fixture.

Usage (both sequences are bundled with the repository: no data argument)::

    python bench/accuracy/places_real.py

Kalman change points (offline normalisation, fixed defaults) -> segments -> PlaceGraphBuilder.
Prints JSON: segments, revisits (segment start -> node, distance) and, for rtabmap, pair precision
and recall of "same node" against samples_GT.bmp (a pair counts as right when the truth has a loop
closure within 3 frames), for a range of match_threshold; for the fixture, each segment's majority
truth label and each revisit's correctness.
"""

from __future__ import annotations

import argparse
import csv
import json

import cv2
import numpy as np
from peer_data import FIXTURES, RTABMAP, read_rgb, rtabmap_images

from topolog.descriptors import GIST_DIMENSION_BANDS, PanoramicGist
from topolog.detectors import NORMALIZED_NU, KalmanChangeDetector, OfflineNormalizer, run_detector
from topolog.places.graph import build_place_graph, segments_from_events
from topolog.recording import open_recording

THRESHOLDS = (0.3, 0.45, 0.6, 0.8, 1.0)


def rtabmap() -> dict[str, object]:
    paths = rtabmap_images()
    gist = PanoramicGist()
    rows = [gist.compute(cv2.cvtColor(read_rgb(p), cv2.COLOR_RGB2GRAY)) for p in paths]
    z = OfflineNormalizer().fit_transform(np.asarray(rows, dtype=np.float64))
    n = z.shape[0]
    events = run_detector(KalmanChangeDetector(nu=NORMALIZED_NU, bands=GIST_DIMENSION_BANDS), z)
    segments = segments_from_events(events, np.arange(n))
    out: dict[str, object] = {"segments": [[s.start, s.end] for s in segments]}
    for threshold in THRESHOLDS:
        graph = build_place_graph(segments, z, match_threshold=threshold)
        precision, recall = revisit_pairs(graph.frame_labels(n))
        out[f"match_threshold={threshold}"] = {
            "nodes": len(graph.nodes),
            "revisits": [[r.segment.start, r.node, round(r.distance, 3)] for r in graph.revisits],
            "pair_precision": precision,
            "pair_recall": recall,
        }
    return out


def revisit_pairs(labels: np.ndarray) -> tuple[float, float]:
    """Pair precision and recall of "same node" on the rtabmap loop against samples_GT.bmp.

    ``labels`` is the (84,) node of each frame. Frames 41-84 revisit 1-44 (1-based): a claimed
    pair (second-lap frame, first-lap frame in one node) is right when the truth has a loop
    closure within 3 frames; recall counts the truth's pairs claimed exactly.
    """
    gt = cv2.imread(str(RTABMAP / "samples_GT.bmp"), cv2.IMREAD_GRAYSCALE)
    assert gt is not None, "fixtures/real/rtabmap/samples_GT.bmp is part of the repository"
    truth: np.ndarray = gt > 0
    near = truth.copy()
    for s in range(1, 4):
        near |= np.roll(truth, s, axis=1) | np.roll(truth, -s, axis=1)
    same = (labels[:, None] == labels[None, :]) & (labels[:, None] >= 0)
    claimed = np.zeros_like(truth)
    claimed[40:, :40] = same[40:, :40]
    return (
        round(float((claimed & near).sum() / max(claimed.sum(), 1)), 3),
        round(float((claimed & truth).sum() / truth.sum()), 3),
    )


def fixture() -> dict[str, object]:
    path = FIXTURES / "office_pano.mcap"
    gist = PanoramicGist()
    rows, times = [], []
    with open_recording(path) as rec:
        topic = next(s.topic for s in rec.streams() if not s.is_depth)
        for frame in rec.frames(topic):
            rows.append(gist.compute(frame.gray, camera=frame.camera))
            times.append(frame.log_time)
    t = np.asarray(times)
    z = OfflineNormalizer().fit_transform(np.asarray(rows, dtype=np.float64))
    with open(path.with_suffix(".truth.csv")) as f:
        spans = [r for r in csv.DictReader(f) if r["kind"] == "place"]
    label = np.array(
        [
            next((s["label"] for s in spans if int(s["start_ns"]) <= v < int(s["end_ns"])), "-")
            for v in t
        ]
    )
    events = run_detector(KalmanChangeDetector(nu=NORMALIZED_NU, bands=GIST_DIMENSION_BANDS), z, t)
    segments = segments_from_events(events, t)

    def majority(start: int, end: int) -> str:
        values, counts = np.unique(label[start : end + 1], return_counts=True)
        return str(values[np.argmax(counts)])

    out: dict[str, object] = {
        "segments": [[s.start, s.end, majority(s.start, s.end)] for s in segments]
    }
    for threshold in THRESHOLDS:
        graph = build_place_graph(segments, z, match_threshold=threshold)
        first = {
            node.id: majority(node.segments[0].start, node.segments[0].end) for node in graph.nodes
        }
        out[f"match_threshold={threshold}"] = {
            "nodes": len(graph.nodes),
            "revisits": [
                {
                    "segment_start": r.segment.start,
                    "node": r.node,
                    "distance": round(r.distance, 3),
                    "correct": majority(r.segment.start, r.segment.end) == first[r.node],
                }
                for r in graph.revisits
            ],
        }
    return out


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    report: dict[str, object] = {"office_pano_fixture": fixture(), "rtabmap_samples": rtabmap()}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
