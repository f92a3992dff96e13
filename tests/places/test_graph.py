"""Segments from detector events, and the place graph with revisits."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.paths import FIXTURES
from topolog.detectors import (
    BubblePlaceDetector,
    ChangePoint,
    Ignored,
    KalmanChangeDetector,
    PlaceStarted,
    Transition,
    run_detector,
)
from topolog.errors import DetectorError
from topolog.places.graph import (
    PlaceGraphBuilder,
    Segment,
    build_place_graph,
    segments_from_events,
)

TIMES = 1_000 * np.arange(20)


def test_change_points_cut_the_stream() -> None:
    events = [ChangePoint(5, 5_000, 1.0, 20), ChangePoint(12, 12_000, 1.0, 30)]
    assert segments_from_events(events, TIMES) == [
        Segment(0, 4, 0, 4_000),
        Segment(5, 11, 5_000, 11_000),
        Segment(12, 19, 12_000, 19_000),
    ]
    assert segments_from_events([], TIMES) == [Segment(0, 19, 0, 19_000)]


def test_places_stop_at_transitions_and_skip_dropped_frames() -> None:
    events = [
        PlaceStarted(0),
        Ignored(3, "incoherent"),
        Transition(6, 9),
        PlaceStarted(10),
        Transition(14, 16),
        Ignored(17, "plenitude"),
    ]
    assert segments_from_events(events, TIMES) == [
        Segment(0, 5, 0, 5_000),
        Segment(10, 13, 10_000, 13_000),
    ]


def loop_descriptors(seed: int = 0, n: int = 10) -> tuple[np.ndarray, list[Segment]]:
    """Places A, B, C, then A and B again: signatures far apart, frames noisy."""
    rng = np.random.default_rng(seed)
    centres = {"A": rng.normal(0, 3, 18), "B": rng.normal(0, 3, 18), "C": rng.normal(0, 3, 18)}
    order = ["A", "B", "C", "A", "B"]
    rows = [centres[p] + rng.normal(0, 0.2, (n, 18)) for p in order]
    segments = [Segment(n * i, n * i + n - 1, n * i, n * i + n - 1) for i in range(5)]
    return np.concatenate(rows), segments


def test_a_loop_gives_a_cycle_not_a_chain() -> None:
    x, segments = loop_descriptors()
    graph = build_place_graph(segments, x, match_threshold=1.0)
    assert len(graph.nodes) == 3
    assert [(r.node, r.segment.start) for r in graph.revisits] == [(0, 30), (1, 40)]
    edges = [(e.source, e.target, e.at) for e in graph.edges]
    assert edges == [(0, 1, 10), (1, 2, 20), (2, 0, 30), (0, 1, 40)]
    labels = graph.frame_labels(52)
    assert labels.tolist() == [0] * 10 + [1] * 10 + [2] * 10 + [0] * 10 + [1] * 10 + [-1] * 2
    assert graph.nodes[0].n_frames == 20 and len(graph.nodes[0].segments) == 2
    assert 0 <= graph.nodes[0].keyframe <= 9
    # A threshold of zero never merges: a chain.
    chain = build_place_graph(segments, x, match_threshold=0.0)
    assert len(chain.nodes) == 5 and chain.revisits == []


def test_the_place_just_left_is_not_a_revisit() -> None:
    # A false change point inside place A: the second half is not merged back into A.
    x, _ = loop_descriptors()
    graph = build_place_graph([Segment(0, 4), Segment(5, 9)], x, match_threshold=10.0)
    assert len(graph.nodes) == 2 and graph.revisits == []


def test_online_builder_and_json() -> None:
    x, segments = loop_descriptors(1)
    builder = PlaceGraphBuilder(match_threshold=1.0, min_frames=3)
    ids = [builder.add_segment(s, x[s.start : s.end + 1]) for s in segments]
    assert ids == [0, 1, 2, 0, 1]
    assert builder.add_segment(Segment(50, 51), x[:2]) is None  # shorter than min_frames
    nan = np.full((10, 18), np.nan)
    assert builder.add_segment(Segment(60, 69), nan) is None
    text = json.dumps(builder.graph.to_dict())
    back = json.loads(text)
    assert len(back["nodes"]) == 3 and len(back["revisits"]) == 2
    assert back["edges"][2] == [2, 0, 30, 30]
    with pytest.raises(DetectorError):
        builder.add_segment(Segment(70, 79), np.zeros(18))
    with pytest.raises(DetectorError):
        PlaceGraphBuilder(match_threshold=-1.0)


def test_detectors_to_graph_end_to_end() -> None:
    x, truth = loop_descriptors(2, n=30)
    events = run_detector(KalmanChangeDetector(measurement_std=3.0, nu=0.6), x)
    segments = segments_from_events(events, np.arange(150))
    assert [s.start for s in segments] == pytest.approx([s.start for s in truth], abs=2)
    graph = build_place_graph(segments, x, match_threshold=1.0)
    assert len(graph.nodes) == 3 and len(graph.revisits) == 2
    # The two revisits are the second visits of A and B, each merged into its own first visit.
    for revisit, later, first in zip(graph.revisits, truth[3:], truth[:2], strict=True):
        assert abs(revisit.segment.start - later.start) <= 2
        assert abs(graph.nodes[revisit.node].segments[0].start - first.start) <= 2
    # The bubble detector on the same signal (positive values for the chi-square distance).
    detector = BubblePlaceDetector(tau_3=4.0, tau_n=1, tau_w=0, distance_scale=1.0)
    bubble = run_detector(detector, np.exp(x / 3))
    segments = segments_from_events(bubble, np.arange(150))
    # Each place change is a one-frame transition region (tau_w = 0): places start one frame late.
    assert [s.start for s in segments] == [0, 31, 61, 91, 121]


FIXTURE = FIXTURES / "office_pano.mcap"


def test_the_sim_office_loop_yields_correct_revisits() -> None:
    from topolog.evaluation.truth import read_truth_csv
    from topolog.pipeline import run_stream
    from topolog.recording import open_recording

    with open_recording(FIXTURE) as rec:
        info = next(s for s in rec.streams() if not s.is_depth)
        stream = run_stream(rec, info, methods=["gist"])  # the pipeline at its defaults
    label = list(read_truth_csv(FIXTURE.with_suffix(".truth.csv")).at(stream.log_times).labels)

    def majority(seg: Segment) -> str:
        part = label[seg.start : seg.end + 1]
        return max(set(part), key=part.count)

    graph = stream.methods["gist"].graph
    assert graph.has_cycle()
    correct, false = [], []
    for r in graph.revisits:
        same = majority(r.segment) == majority(graph.nodes[r.node].segments[0])
        (correct if same else false).append((r.segment.start, majority(r.segment)))
    # The corridor and the lab are revisited on this loop; both revisits are found, and no segment
    # is merged into the node of another place (revisit precision 1).
    assert {place for _, place in correct} == {"corridor", "lab"}
    assert false == []
