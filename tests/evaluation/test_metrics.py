"""Metric functions on hand-made truths and detections (answers worked out by hand in each test)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.errors import ParameterError
from topolog.evaluation import (
    FrameTruth,
    Truth,
    TruthSegment,
    adjusted_rand_index,
    admissible_ranges,
    change_point_scores,
    frame_percent,
    match_change_points,
    node_rand_index,
    revisit_accuracy,
    segment_ids,
    segmentation_balance,
    segmentation_covering,
    transition_detection_rate,
)

MS = 1_000_000


def frame_truth(
    rows: list[tuple[int, int, str, str]], n: int, period_ns: int = 100 * MS
) -> FrameTruth:
    """Build a frame-index truth on ``n`` frames at a regular period."""
    segments = tuple(TruthSegment(s, e, label, kind) for s, e, label, kind in rows)  # type: ignore[arg-type]
    return Truth(segments, unit="frame").at(np.arange(n, dtype=np.int64) * period_ns)


# a: 0..9, transition 10..12, b: 13..19, a again: 20..29 (zero-width change at 20).
ABA = [
    (0, 10, "a", "place"),
    (10, 13, "a->b", "transition"),
    (13, 20, "b", "place"),
    (20, 30, "a", "place"),
]


def test_precision_recall_f1_by_hand() -> None:
    truth = frame_truth(ABA, 30)
    assert truth.regions.tolist() == [[10, 12], [20, 20]]
    # margin 2: region 1 takes 8..14 (8 and 13 both qualify, only one may match), region 2 takes
    # 18..22 (23 is out). tp = 1, fp = 3, fn = 1: P = 1/4, R = 1/2, F1 = 2PR/(P+R) = 1/3.
    scores = change_point_scores([8, 13, 23, 29], truth, margin_frames=2)
    assert (scores.true_positives, scores.false_positives, scores.false_negatives) == (1, 3, 1)
    assert scores.precision == pytest.approx(0.25)
    assert scores.recall == pytest.approx(0.5)
    assert scores.f1 == pytest.approx(1 / 3)
    assert scores.matches == ((8, 0),)


def test_matching_is_one_to_one_and_maximum() -> None:
    # Boundaries at 10 and 16, margin 3: 12 and 13 are both nearer to 10, but a maximum matching
    # gives 12 to the first and 13 to the second (13 is within 3 of 16).
    truth = frame_truth([(0, 10, "a", "place"), (10, 16, "b", "place"), (16, 30, "c", "place")], 30)
    scores = change_point_scores([12, 13], truth, margin_frames=3)
    assert scores.true_positives == 2 and scores.f1 == 1.0
    # Two detections of the same change: one of them is a false positive.
    scores = change_point_scores([10, 10], truth, margin_frames=3)
    assert (scores.true_positives, scores.false_positives, scores.false_negatives) == (1, 1, 1)


def test_margin_in_seconds_and_both_margins() -> None:
    truth = frame_truth([(0, 10, "a", "place"), (10, 30, "b", "place")], 30)  # 100 ms per frame
    # 0.25 s reaches 2 frames either side of frame 10 (times 800..1200 ms).
    assert admissible_ranges(truth, margin_frames=None, margin_s=0.25).tolist() == [[8, 12]]
    assert change_point_scores([13], truth, margin_frames=None, margin_s=0.25).true_positives == 0
    assert change_point_scores([12], truth, margin_frames=None, margin_s=0.25).true_positives == 1
    # With both, the stricter wins: 1 frame and 0.25 s -> 9..11.
    assert admissible_ranges(truth, margin_frames=1, margin_s=0.25).tolist() == [[9, 11]]
    with pytest.raises(ParameterError):
        admissible_ranges(truth, margin_frames=None, margin_s=None)
    with pytest.raises(ParameterError):
        admissible_ranges(truth, margin_frames=-1)


def test_no_detections_and_no_true_changes() -> None:
    truth = frame_truth(ABA, 30)
    none = change_point_scores([], truth)
    assert (none.precision, none.recall, none.f1) == (1.0, 0.0, 0.0)
    one_place = frame_truth([(0, 30, "a", "place")], 30)
    assert len(one_place.regions) == 0
    assert change_point_scores([], one_place).f1 == 1.0
    alarms = change_point_scores([5, 17], one_place)
    assert (alarms.precision, alarms.recall, alarms.f1) == (0.0, 1.0, 0.0)
    assert transition_detection_rate(one_place, change_points=[5]) is None


def test_detections_at_the_very_ends() -> None:
    # A transition over the last three frames: a detection on the last frame matches it; one on
    # frame 0 is a false alarm (the margin is clipped to the stream, not wrapped).
    truth = frame_truth([(0, 27, "a", "place"), (27, 30, "a->b", "transition")], 30)
    assert admissible_ranges(truth, margin_frames=5).tolist() == [[22, 29]]
    scores = change_point_scores([0, 29], truth, margin_frames=5)
    assert (scores.true_positives, scores.false_positives) == (1, 1)
    with pytest.raises(ParameterError):
        segment_ids(30, change_points=[30])


def test_transition_detection_rate_windows_by_hand() -> None:
    truth = frame_truth(
        [(0, 10, "a", "place"), (10, 20, "t", "transition"), (20, 40, "b", "place")], 40
    )
    # The region has 10 frames (10..19); 20% is 2 frames.
    assert transition_detection_rate(truth, windows=[[17, 25]]) == 1.0  # 3 frames covered
    assert transition_detection_rate(truth, windows=[[18, 25]]) == 1.0  # 2 frames: exactly 20%
    assert transition_detection_rate(truth, windows=[[19, 25]]) == 0.0  # 1 frame: 10%
    # Coverage is by the union of windows: two 1-frame windows make 2 frames.
    assert transition_detection_rate(truth, windows=[[11, 11], [15, 15]]) == 1.0
    # Points: inside the region widened by the margin (2 frames: 8..21).
    assert transition_detection_rate(truth, change_points=[21], margin_frames=2) == 1.0
    assert transition_detection_rate(truth, change_points=[22], margin_frames=2) == 0.0
    assert transition_detection_rate(truth, change_points=[7], margin_frames=2) == 0.0


def test_transition_detection_rate_counts_regions() -> None:
    truth = frame_truth(ABA, 30)  # transition 10..12 and a boundary at 20
    # A window over 11..12 covers 2/3 of the first region; the boundary at 20 needs a window
    # within margin (2) of it: 23..25 is 3 away.
    assert transition_detection_rate(truth, windows=[[11, 12], [23, 25]], margin_frames=2) == 0.5
    assert transition_detection_rate(truth, windows=[[11, 12], [22, 25]], margin_frames=2) == 1.0


def test_covering_by_hand() -> None:
    # True segments {0..3}, {4..7}; detected {0..2}, {3..7}.
    # {0..3}: best Jaccard 3/4 (with {0..2}); {4..7}: 4/5 (with {3..7}). (4*3/4 + 4*4/5)/8 = 0.775.
    assert segmentation_covering(
        [0, 0, 0, 0, 1, 1, 1, 1], [5, 5, 5, 2, 2, 2, 2, 2]
    ) == pytest.approx(0.775)
    # One detected segment for everything: each true half has Jaccard 4/8: covering 0.5.
    assert segmentation_covering([0, 0, 0, 0, 1, 1, 1, 1], [0] * 8) == pytest.approx(0.5)
    # A label that recurs later is a second segment: runs, not label identity.
    assert segmentation_covering([0, 0, 1, 1, 0, 0], [7, 7, 8, 8, 7, 7]) == pytest.approx(1.0)
    assert segmentation_covering([0, 0, 1, 1, 0, 0], [7, 7, 8, 8, 9, 9]) == pytest.approx(1.0)
    with pytest.raises(ParameterError):
        segmentation_covering([0, 1], [0])


def test_ari_by_hand() -> None:
    # Contingency of [0,0,1,1] vs [0,0,1,2]: sum C(n_ij,2) = 1; rows sum C = 2; columns sum C = 1;
    # C(4,2) = 6; E = 2*1/6 = 1/3; ARI = (1 - 1/3) / (1.5 - 1/3) = 4/7.
    assert adjusted_rand_index([0, 0, 1, 1], [0, 0, 1, 2]) == pytest.approx(4 / 7)
    # Pairs agree no better than expected: [0,0,1,1] vs [0,1,0,1]. index 0, E = 2*2/6 = 2/3,
    # ARI = (0 - 2/3) / (2 - 2/3) = -1/2.
    assert adjusted_rand_index([0, 0, 1, 1], [0, 1, 0, 1]) == pytest.approx(-0.5)
    assert adjusted_rand_index(["x"] * 5, [3] * 5) == 1.0
    assert math.isnan(adjusted_rand_index([], []))


def test_revisits_and_node_ari() -> None:
    # Visits a, b, a, b (each 5 frames, touching). Nodes: 0, 1, 0, 2: the second a returns to
    # node 0 (right), the second b gets a new node (wrong): 1 of 2 revisits.
    rows = [
        (0, 5, "a", "place"),
        (5, 10, "b", "place"),
        (10, 15, "a", "place"),
        (15, 20, "b", "place"),
    ]
    truth = frame_truth(rows, 20)
    nodes = np.repeat([0, 1, 0, 2], 5)
    assert revisit_accuracy(truth, nodes) == 0.5
    # Majority per visit: two stray frames of the wrong node do not change the mapping.
    noisy = nodes.copy()
    noisy[[10, 11]] = 1
    assert revisit_accuracy(truth, noisy) == 0.5
    # Unplaced frames (-1) are left out; a revisit with no placed frame is wrong.
    unplaced = np.repeat([0, 1, -1, 1], 5)
    assert revisit_accuracy(truth, unplaced) == 0.5
    assert revisit_accuracy(truth, np.repeat([0, 1, 0, 1], 5)) == 1.0
    assert node_rand_index(truth, np.repeat([4, 9, 4, 9], 5)) == 1.0
    assert revisit_accuracy(frame_truth(ABA[:3], 20), np.zeros(20, np.int64)) is None
    with pytest.raises(ParameterError):
        revisit_accuracy(truth, np.zeros(19, np.int64))


def test_over_and_under_segmentation_by_hand() -> None:
    truth = frame_truth(ABA, 30)  # visits a 0..9, b 13..19, a 20..29
    # Cuts at 5 and 11, 20: detected 0..4, 5..10, 11..19, 20..29. Visit a1 gets two segments, b and
    # a2 one each: over = 4 segments / 3 visits. Each visit's best segment is distinct: under = 1.
    detected = segment_ids(30, change_points=[5, 11, 20])
    over, under = segmentation_balance(truth, detected)
    assert over == pytest.approx(4 / 3) and under == 1.0
    # One cut at 20: b and a1 fall in one detected segment: under = 3 visits / 2 segments.
    over, under = segmentation_balance(truth, segment_ids(30, change_points=[20]))
    assert over == 1.0 and under == pytest.approx(1.5)
    # One cut at 27: 0..26 holds a1 (10 frames), b (7) and most of a2 (7 of 10), so all three
    # visits are given to it: under = 3. Segment 27..29 goes to a2: over = 2 segments / 2 visits.
    over, under = segmentation_balance(truth, segment_ids(30, change_points=[27]))
    assert over == 1.0 and under == 3.0


def test_segment_ids_with_windows_and_frame_percent() -> None:
    assert segment_ids(8, windows=[[3, 4]]).tolist() == [0, 0, 0, 1, 1, 2, 2, 2]
    assert segment_ids(8, change_points=[2], windows=[[5, 7]]).tolist() == [0, 0, 1, 1, 1, 2, 2, 2]
    assert segment_ids(4, change_points=[0]).tolist() == [0, 0, 0, 0]
    assert frame_percent(np.array([True, False, False, True]), 4) == 50.0
    assert frame_percent([1, 1, 3], 4) == 50.0  # indices, duplicates counted once
    assert frame_percent(None, 4) is None


# ---------------------------------------------------------------------------------------------
# Properties


@st.composite
def truths(draw: st.DrawFn) -> FrameTruth:
    """Random frame truths: place and transition rows with small labels, some gaps."""
    rows: list[tuple[int, int, str, str]] = []
    start = 0
    for _ in range(draw(st.integers(1, 8))):
        start += draw(st.integers(0, 2))  # an occasional gap
        length = draw(st.integers(1, 12))
        kind = draw(st.sampled_from(["place", "place", "transition"]))
        rows.append((start, start + length, draw(st.sampled_from("abcd")), kind))
        start += length
    if all(kind != "place" for *_, kind in rows):
        rows[0] = (rows[0][0], rows[0][1], "a", "place")
    return frame_truth(rows, start)


@settings(max_examples=150, deadline=None)
@given(truth=truths(), data=st.data())
def test_scores_are_bounded_and_consistent(truth: FrameTruth, data: st.DataObject) -> None:
    n = truth.n_frames
    detected = data.draw(st.lists(st.integers(0, n - 1), max_size=10))
    margin = data.draw(st.integers(0, 4))
    scores = change_point_scores(detected, truth, margin_frames=margin)
    for value in (scores.precision, scores.recall, scores.f1):
        assert 0.0 <= value <= 1.0
    assert scores.true_positives + scores.false_positives == len(detected)
    assert scores.true_positives + scores.false_negatives == len(truth.regions)
    rate = transition_detection_rate(truth, change_points=detected, margin_frames=margin)
    if len(truth.regions) == 0:
        assert rate is None  # nothing to detect: the rate does not apply
    else:
        assert rate is not None and 0.0 <= rate <= 1.0
        # a true region with a change point inside it is detected: the rate is at least the recall
        assert rate >= scores.recall - 1e-12


def _max_matching(points: list[int], ranges: np.ndarray) -> int:
    """Maximum bipartite matching by augmenting paths (Kuhn), for checking the greedy."""
    owner: dict[int, int] = {}

    def augment(region: int, seen: set[int]) -> bool:
        for k, p in enumerate(points):
            if ranges[region, 0] <= p <= ranges[region, 1] and k not in seen:
                seen.add(k)
                if k not in owner or augment(owner[k], seen):
                    owner[k] = region
                    return True
        return False

    return sum(augment(r, set()) for r in range(len(ranges)))


@settings(max_examples=150, deadline=None)
@given(truth=truths(), data=st.data())
def test_greedy_matching_is_maximum(truth: FrameTruth, data: st.DataObject) -> None:
    n = truth.n_frames
    detected = data.draw(st.lists(st.integers(0, n - 1), max_size=8))
    ranges = admissible_ranges(truth, margin_frames=data.draw(st.integers(0, 6)))
    pairs = match_change_points(detected, ranges)
    assert len(pairs) == _max_matching(detected, ranges)
    assert len({r for _, r in pairs}) == len(pairs)  # one detection per region
    for point, region in pairs:
        assert ranges[region, 0] <= point <= ranges[region, 1]


@settings(max_examples=100, deadline=None)
@given(truth=truths())
def test_perfect_detections_score_one(truth: FrameTruth) -> None:
    starts = truth.regions[:, 0]
    assert change_point_scores(starts, truth, margin_frames=0).f1 == 1.0
    if len(truth.regions):
        assert transition_detection_rate(truth, change_points=starts, margin_frames=0) == 1.0
        # Windows exactly on the transition regions (and on the boundaries) detect all of them.
        assert transition_detection_rate(truth, windows=truth.regions, margin_frames=0) == 1.0


@settings(max_examples=100, deadline=None)
@given(truth=truths())
def test_covering_of_the_truth_with_itself_is_one(truth: FrameTruth) -> None:
    known = truth.has_truth
    assert segmentation_covering(truth.segment[known], truth.segment[known]) == pytest.approx(1.0)
    # Any other segmentation covers at most 1.
    other = segment_ids(truth.n_frames, change_points=[truth.n_frames // 2])
    assert 0.0 < segmentation_covering(truth.segment[known], other[known]) <= 1.0 + 1e-12


@settings(max_examples=150, deadline=None)
@given(
    labels=st.lists(st.integers(0, 5), min_size=1, max_size=40),
    permutation=st.permutations(range(6)),
    offset=st.integers(-100, 100),
)
def test_ari_of_a_relabelled_partition_is_one(
    labels: list[int], permutation: list[int], offset: int
) -> None:
    renamed = [permutation[x] * 7 + offset for x in labels]
    assert adjusted_rand_index(labels, renamed) == pytest.approx(1.0)
    assert adjusted_rand_index(renamed, labels) == pytest.approx(1.0)


@settings(max_examples=100, deadline=None)
@given(
    a=st.lists(st.integers(0, 3), min_size=2, max_size=30),
    seed=st.integers(0, 2**16),
)
def test_ari_is_symmetric_and_at_most_one(a: list[int], seed: int) -> None:
    b = np.random.default_rng(seed).integers(0, 4, size=len(a))
    value = adjusted_rand_index(a, b)
    assert value <= 1.0 + 1e-12
    assert value == pytest.approx(adjusted_rand_index(b, a))
