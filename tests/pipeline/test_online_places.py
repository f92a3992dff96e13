"""OnlinePlaces: a segment joins the graph when it closes, and a decided place never changes.

Only the frames not yet in a closed segment are held, so a live session can run for hours.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.detectors.events import ChangePoint, Event, PlaceStarted, Transition
from topolog.pipeline import Parameters, online_places, segments, spilled
from topolog.pipeline.detection import keyframe_graph
from topolog.pipeline.online_places import OnlineKeyframePlaces, OnlinePlaces, ScaleSample
from topolog.places.graph import (
    PlaceGraphBuilder,
    place_rows,
    segments_from_events,
    segments_in_order,
)
from topolog.places.keyframes import KeyframeGraphBuilder


def _stream() -> tuple[np.ndarray, dict[int, list[ChangePoint]]]:
    """Three places A B A of 20 frames (A revisited), change points declared 5 frames late."""
    rng = np.random.default_rng(0)
    a, b = np.full(18, 1.0), np.full(18, 3.0)
    rows = np.vstack([np.vstack([p * np.exp(rng.normal(0, 0.02, 18)) for _ in range(20)])
                      for p in (a, b, a)])
    declared = {25: [ChangePoint(20, 20, 1.0, 25)], 45: [ChangePoint(40, 40, 1.0, 45)]}
    return rows, declared


def test_places_become_final_when_their_segment_closes_and_never_change() -> None:
    rows, declared = _stream()
    online = OnlinePlaces(PlaceGraphBuilder())
    seen: list[tuple[int, np.ndarray, np.ndarray]] = []
    finals = []
    for i, row in enumerate(rows):
        online.update(i, i, row, declared.get(i, []))
        finals.append(online.final)
        labels, ordinals, _ = place_rows(online.graph, online.final)
        for final, old_labels, old_ordinals in seen:
            assert np.array_equal(labels[:final], old_labels)
            assert np.array_equal(ordinals[:final], old_ordinals)
        seen.append((online.final, labels, ordinals))
    assert finals[24] == 0 and finals[25] == 20 and finals[45] == 40  # decided when declared
    online.finish()
    assert online.final == 60
    labels, ordinals, revisits = place_rows(online.graph, 60)
    assert list(labels[[0, 30, 50]]) == [0, 1, 0]  # A, B, A again
    assert list(ordinals[[0, 30, 50]]) == [0, 1, 2] and revisits[50] and not revisits[0]


# ------------------------------------------------------------------ bounded memory (issue 15)
def _events_of_places(n: int, seed: int) -> list[list[Event]]:
    """Per frame, the bubble-kind events of random places and transitions, 3 frames late."""
    rng = np.random.default_rng(seed)
    declared: list[list[Event]] = [[] for _ in range(n + 3)]
    i = 0
    while i < n - 1:
        length = int(rng.integers(2, 40))
        declared[i + 3].append(PlaceStarted(i, i))
        i += length
        if i < n - 1 and rng.random() < 0.5:
            width = int(rng.integers(1, 6))
            declared[min(i + width, n - 1) + 3].append(Transition(i, min(i + width, n - 1)))
            i += width + 1
    return declared


@given(st.integers(2, 400), st.integers(0, 2**16), st.booleans())
@settings(max_examples=40, deadline=None)
def test_causal_segments_are_the_whole_streams_whatever_was_let_go(
    n: int, seed: int, places_kind: bool
) -> None:
    """Frames are let go once their segment closes; the segments are still the offline ones."""
    rng = np.random.default_rng(seed)
    rows = np.exp(rng.normal(0, 1, (n, 4))).astype(np.float32)
    if places_kind:
        declared = _events_of_places(n, seed)
    else:
        cuts = sorted(set(rng.integers(1, n, size=n // 20 + 1).tolist()))
        declared = [[] for _ in range(n + 3)]
        for c in cuts:
            declared[min(c + 3, n - 1)].append(ChangePoint(c, c, 1.0, c + 3))
    online = OnlinePlaces(PlaceGraphBuilder())
    everything: list[Event] = []
    for i in range(n):
        online.update(i, 10 * i, rows[i], declared[i])
        everything += declared[i]
        assert online.held_frames == n_not_in_a_closed_segment(online, i + 1)
    last = [e for k in range(n, n + 3) for e in declared[k]]
    online.finish(last)
    everything += last
    expected = [(s.start, s.end) for s in segments_from_events(everything, 10 * np.arange(n))]
    assert [(s, e) for s, e, _, _ in segments_in_order(online.graph)] == expected


def n_not_in_a_closed_segment(online: OnlinePlaces, n: int) -> int:
    """Frames after the last frame of the graph's segments (what a causal graph must still hold)."""
    ends = [end for _, end, _, _ in segments_in_order(online.graph)]
    return n - (max(ends) + 1 if ends else 0)


def test_a_long_run_holds_only_the_open_segment_and_a_bounded_scale_sample(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Thousands of frames: held frames stay those since the last cut, the sample stays small."""
    monkeypatch.setattr(online_places, "SAMPLE_BYTES", 64 * 18 * 4)
    monkeypatch.setattr(online_places, "MIN_SAMPLE_ROWS", 64)
    rng = np.random.default_rng(1)
    centres = [np.full(18, 1.0), np.full(18, 3.0), np.full(18, 9.0)]
    online = OnlinePlaces(PlaceGraphBuilder())
    n, length, late = 3000, 100, 5
    for i in range(n):
        place = centres[(i // length) % 3]
        row = (place * np.exp(rng.normal(0, 0.02, 18))).astype(np.float32)
        c = (i - late) // length * length
        events = [ChangePoint(c, c, 1.0, i)] if c > 0 and i - late == c else []
        online.update(i, i, row, events)
        assert online.held_frames <= length + late
    online.finish()
    sample = online._sample
    assert sample is not None and len(sample) <= 64 and sample.stride == 64
    labels, _, revisits = place_rows(online.graph, n)
    # Three places visited ten times each. The first segment closed on the scale of its own
    # frames only (early statistics), so it may stand alone; every later visit is a revisit of
    # the node of its place, on the scale of the thinned sample.
    visits = labels[::length]
    assert len(set(visits[3:].tolist())) == 3
    assert all(visits[k] == visits[k - 3] for k in range(6, len(visits)))
    assert revisits[6 * length :].all()


def test_a_segment_longer_than_the_memory_budget_is_summarised_from_disk(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A place held on disk (rows spilled, the segment summarised a block at a time): same graph."""
    rows, declared = _stream()

    def graph_json() -> str:
        online = OnlinePlaces(PlaceGraphBuilder())
        for i, row in enumerate(rows):
            online.update(i, i, row, declared.get(i, []))
        online.finish()
        return json.dumps(online.graph.to_dict(), sort_keys=True)

    in_memory = graph_json()
    monkeypatch.setattr(spilled, "SPILL_BYTES", 100)
    monkeypatch.setattr(segments, "SEGMENT_BYTES", 100)
    assert graph_json() == in_memory


@given(st.integers(1, 300), st.integers(2, 40))
@settings(max_examples=60, deadline=None)
def test_the_scale_sample_is_every_stride_th_frame(n: int, capacity: int) -> None:
    sample = ScaleSample(capacity)
    for i in range(n):
        sample.add(i, np.array([float(i)]))
    held = sample.rows()[:, 0]
    assert np.array_equal(held, np.arange(0, n, sample.stride))
    assert len(held) <= capacity
    # and the stride is the smallest power of two that fits the frames
    assert sample.stride == 1 or -(-n // (sample.stride // 2)) > capacity


@pytest.mark.parametrize("budget", [None, 100])
def test_the_causal_keyframe_graph_is_the_offline_one(
    budget: int | None, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The ``place`` method's causal graph equals the whole-stream one, in memory or on disk."""
    if budget is not None:
        monkeypatch.setattr(spilled, "SPILL_BYTES", budget)
        monkeypatch.setattr(segments, "SEGMENT_BYTES", budget)
    rows, declared = _stream()
    times = np.arange(len(rows), dtype=np.int64) * 250_000_000
    params = Parameters()
    online = OnlineKeyframePlaces(
        KeyframeGraphBuilder(**params.kwargs("keyframe_graph")),
        params.kwargs("place")["reference_scale"],
    )
    events: list[Event] = []
    for i, row in enumerate(rows):
        online.update(i, int(times[i]), row.astype(np.float32), declared.get(i, []))
        events += declared.get(i, [])
    online.finish()
    offline = keyframe_graph(rows.astype(np.float32), events, times, params)
    assert json.dumps(online.graph.to_dict(), sort_keys=True) == json.dumps(
        offline.to_dict(), sort_keys=True
    )
    assert len(offline.nodes) == 2 and len(offline.revisits) == 1
