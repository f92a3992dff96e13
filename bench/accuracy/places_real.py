"""Revisits found by the place graph: rtabmap corridor loop (real) and the sim office loop fixture.

Usage::

    python bench/accuracy/places_real.py [--data /work/shared/data]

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
from pathlib import Path

import cv2
import numpy as np

from topolog.descriptors import PanoramicGist
from topolog.detectors import NORMALISED_NU, KalmanChangeDetector, OfflineNormalizer, run_detector
from topolog.places.graph import build_place_graph, segments_from_events
from topolog.recording import open_recording
from topolog.recording.frames import Frame

ROOT = Path(__file__).resolve().parents[2]
THRESHOLDS = (0.3, 0.45, 0.6, 0.8, 1.0)


def rtabmap(data: Path) -> dict[str, object]:
    folder = data / "rtabmap-samples"
    paths = sorted((folder / "samples").glob("*.jpg"), key=lambda p: int(p.stem))
    gist = PanoramicGist()
    rows = [
        gist.compute(Frame(i, "/s", i, i, cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB)))
        for i, p in enumerate(paths)
    ]
    z = OfflineNormalizer().fit_transform(np.asarray(rows, dtype=np.float64))
    n = z.shape[0]
    truth = cv2.imread(str(folder / "samples_GT.bmp"), cv2.IMREAD_GRAYSCALE) > 0
    near = truth.copy()
    for s in range(1, 4):
        near |= np.roll(truth, s, axis=1) | np.roll(truth, -s, axis=1)
    events = run_detector(KalmanChangeDetector(nu=NORMALISED_NU), z)
    segments = segments_from_events(events, np.arange(n))
    out: dict[str, object] = {"segments": [[s.start, s.end] for s in segments]}
    for threshold in THRESHOLDS:
        graph = build_place_graph(segments, z, match_threshold=threshold)
        labels = graph.frame_labels(n)
        same = (labels[:, None] == labels[None, :]) & (labels[:, None] >= 0)
        claimed = np.zeros_like(truth)
        claimed[40:, :40] = same[40:, :40]  # frames 41-84 revisit 1-44 (1-based)
        out[f"match_threshold={threshold}"] = {
            "nodes": len(graph.nodes),
            "revisits": [[r.segment.start, r.node, round(r.distance, 3)] for r in graph.revisits],
            "pair_precision": round(float((claimed & near).sum() / max(claimed.sum(), 1)), 3),
            "pair_recall": round(float((claimed & truth).sum() / truth.sum()), 3),
        }
    return out


def fixture() -> dict[str, object]:
    path = ROOT / "fixtures" / "office_pano.mcap"
    gist = PanoramicGist()
    rows, times = [], []
    with open_recording(path) as rec:
        topic = next(s.topic for s in rec.streams() if not s.is_depth)
        for frame in rec.frames(topic):
            rows.append(gist.compute(frame))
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
    events = run_detector(KalmanChangeDetector(nu=NORMALISED_NU), z, t)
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
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("/work/shared/data"))
    args = parser.parse_args()
    report: dict[str, object] = {"office_pano_fixture": fixture()}
    if (args.data / "rtabmap-samples").exists():
        report["rtabmap_samples"] = rtabmap(args.data)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
