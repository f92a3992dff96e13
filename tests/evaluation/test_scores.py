"""The Metrics record, the table, and the random baseline."""

from __future__ import annotations

import json

import numpy as np
import pytest

from topolog.detectors.events import ChangePoint, Ignored, PlaceStarted, Transition
from topolog.errors import ParameterError
from topolog.evaluation import (
    FrameTruth,
    Metrics,
    Truth,
    TruthSegment,
    evaluate_method,
    format_table,
    method_output,
    random_baseline,
)


def _truth(rows: list[tuple[int, int, str, str]], n: int) -> FrameTruth:
    segments = tuple(TruthSegment(s, e, label, kind) for s, e, label, kind in rows)  # type: ignore[arg-type]
    return Truth(segments, unit="frame").at(np.arange(n, dtype=np.int64) * 100_000_000)


# a: 0..9, transition 10..12, b: 13..19, a again: 20..29.
ABA = _truth(
    [
        (0, 10, "a", "place"),
        (10, 13, "a->b", "transition"),
        (13, 20, "b", "place"),
        (20, 30, "a", "place"),
    ],
    30,
)


def test_point_detector_with_graph() -> None:
    nodes = np.repeat([0, 1, 0], [11, 9, 10])
    m = evaluate_method(ABA, change_points=[11, 20, 25], node_ids=nodes, margin_frames=5)
    # 11 matches the transition, 20 the boundary, 25 is extra: P = 2/3, R = 1.
    assert (m.true_positives, m.false_positives, m.false_negatives) == (2, 1, 0)
    assert m.f1 == pytest.approx(0.8)
    assert m.transition_detection_rate == 1.0
    # True segments 0..9, 10..12, 13..19, 20..29; detected 0..10, 11..19, 20..24, 25..29.
    # Best Jaccards: 10/11, 2/10, 7/9, 5/10 -> (10*10/11 + 3*0.2 + 7*7/9 + 10*0.5) / 30.
    assert m.covering == pytest.approx((100 / 11 + 0.6 + 49 / 9 + 5) / 30)
    assert m.over_segmentation == pytest.approx(4 / 3) and m.under_segmentation == 1.0
    assert m.revisit_accuracy == 1.0 and m.adjusted_rand_index == 1.0
    assert m.uninformative_pct is None and m.incoherent_pct is None


def test_window_detector() -> None:
    incoherent = np.zeros(30, bool)
    incoherent[[10, 11, 12, 24]] = True
    m = evaluate_method(ABA, windows=[[10, 12]], incoherent=incoherent, uninformative=[0, 1, 2])
    # One window, scored at its middle (11), matches the transition; the boundary at 20 is missed.
    assert (m.true_positives, m.false_positives, m.false_negatives) == (1, 0, 1)
    # The window covers the whole transition; no window reaches within 5 frames of frame 20.
    assert m.transition_detection_rate == 0.5
    assert m.incoherent_pct == pytest.approx(100 * 4 / 30)
    assert m.uninformative_pct == pytest.approx(10.0)
    # Detected segments 0..9, 10..12 (the window), 13..29; the window is not a place, so b and a2
    # both fall in the last segment: under = 3 visits / 2 segments.
    assert m.under_segmentation == pytest.approx(1.5) and m.over_segmentation == 1.0
    assert m.revisit_accuracy is None and m.adjusted_rand_index is None


def test_graph_only_and_nothing_given() -> None:
    m = evaluate_method(ABA, node_ids=np.repeat([0, -1, 1, 0], [10, 3, 7, 10]))
    assert m.n_detections == 3  # node changes at 10, 13, 20
    assert m.covering == pytest.approx(1.0)
    with pytest.raises(ParameterError):
        evaluate_method(ABA)


def test_to_dict_is_json_ready_and_complete() -> None:
    m = evaluate_method(ABA, change_points=[])
    data = m.to_dict()
    assert set(data) == set(Metrics.__dataclass_fields__)
    assert json.loads(json.dumps(data)) == data
    assert data["f1"] == 0.0 and data["revisit_accuracy"] is None


def test_format_table() -> None:
    good = evaluate_method(ABA, change_points=[11, 20])
    bad = evaluate_method(ABA, windows=[[25, 27]], incoherent=[25, 26, 27])
    table = format_table({"gist-kalman": good, "bubble": bad})
    lines = table.splitlines()
    assert lines[0].split()[:6] == ["method", "det", "true", "P", "R", "F1"]
    assert lines[2].startswith("gist-kalman") and lines[3].startswith("bubble")
    # Every row has a cell per column ("-" where the metric does not apply).
    assert len({len(line.split()) for line in lines[:4]}) == 1
    assert "1.000" in lines[2].split() and "-" in lines[2].split()
    assert lines[3].split()[lines[0].split().index("incoh%")] == "10.0"
    assert lines[-1] == "margin: 5 frames; TDR = transition detection rate"


def test_random_baseline_by_hand() -> None:
    # Three frames, one boundary at frame 1, margin 0: a single random change point in {1, 2} hits
    # it half of the time (F1 1), misses otherwise (F1 0). Mean ~0.5; the 80th percentile is 1.
    truth = _truth([(0, 1, "a", "place"), (1, 3, "b", "place")], 3)
    result = random_baseline(3, 1, truth, margin=0, trials=2000, seed=1)
    assert 0.45 < result.mean_f1 < 0.55
    assert result.p80_f1 == 1.0
    assert random_baseline(3, 1, truth, margin=0, trials=50, seed=7) == random_baseline(
        3, 1, truth, margin=0, trials=50, seed=7
    )
    assert random_baseline(3, 0, truth, margin=0, trials=5).mean_f1 == 0.0
    # Every frame but 0 detected: tp 1 of 2 detections: F1 = 2*(1/2)*1/(3/2) = 2/3, every time.
    assert random_baseline(3, 2, truth, margin=0, trials=5).p80_f1 == pytest.approx(2 / 3)
    assert set(random_baseline(3, 1, truth, margin=0, trials=5).to_dict()) == {
        "mean_f1",
        "p80_f1",
        "trials",
        "n_detections",
    }


def test_random_baseline_refuses_bad_parameters() -> None:
    with pytest.raises(ParameterError, match="differs"):
        random_baseline(31, 2, ABA)
    with pytest.raises(ParameterError, match="n_detections"):
        random_baseline(30, 30, ABA)
    with pytest.raises(ParameterError, match="trials"):
        random_baseline(30, 2, ABA, trials=0)


def test_events_to_method_output() -> None:
    events = [
        PlaceStarted(0),
        Ignored(3, "uninformative:depth"),
        Ignored(11, "incoherent"),
        Transition(10, 12),
        Ignored(24, "incoherent"),
        ChangePoint(20, 0, 1.0, 25),
    ]
    out = method_output(events, 30)
    assert out.change_points is not None and out.change_points.tolist() == [20]
    assert out.windows is not None and out.windows.tolist() == [[10, 12]]
    assert np.flatnonzero(out.uninformative).tolist() == [3]
    assert np.flatnonzero(out.incoherent).tolist() == [11, 24]
    m = evaluate_method(ABA, **out.as_kwargs())
    # The change point at 20 (the boundary) is scored; the window counts for the detection rate.
    assert (m.true_positives, m.false_negatives) == (1, 1)
    assert m.transition_detection_rate == 1.0
    windows_only = method_output([Transition(10, 12)], 30)
    assert windows_only.change_points is None
    assert evaluate_method(ABA, **windows_only.as_kwargs()).true_positives == 1
    with pytest.raises(ParameterError, match="outside"):
        method_output([ChangePoint(30, 0, 1.0, 30)], 30)
