"""Long segments on disk give the place graph of the whole-array rows, in bounded memory."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import topolog.pipeline.segments as segments
import topolog.pipeline.spilled as spilled
from topolog.pipeline.segments import add_keyframe_segments, add_segments
from topolog.pipeline.spilled import RowWriter, SpilledRows
from topolog.places.graph import PlaceGraphBuilder, Segment, build_place_graph
from topolog.places.keyframes import KeyframeGraphBuilder


@pytest.fixture()
def small_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(spilled, "SPILL_BYTES", 4096)
    monkeypatch.setattr(spilled, "BLOCK_BYTES", 8192)
    monkeypatch.setattr(spilled, "COLUMN_BYTES", 20_000)
    monkeypatch.setattr(segments, "SEGMENT_BYTES", 4096)


def _spilled(rows: np.ndarray) -> SpilledRows:
    writer = RowWriter(rows.shape[1], np.float64)
    writer.spill_now()
    writer.add_block(rows)
    result = writer.finish()
    assert isinstance(result, SpilledRows)
    return result


def test_long_segments_from_disk_give_the_same_graph(small_budget: None) -> None:
    rng = np.random.default_rng(3)
    places = rng.normal(size=(3, 23)) * 3
    order = [0, 1, 0, 2, 1, 2]
    lengths = [900, 40, 601, 1, 750, 2]  # long ones summarised from disk, short ones read whole
    pairs = zip(order, lengths, strict=True)
    x = np.vstack([places[p] + rng.normal(size=(k, 23)) for p, k in pairs])
    x[5, 4] = np.nan  # non-finite rows are left out of the medians and keyframes ...
    x[1000:1010] = np.inf
    x[941:1542][::2] = np.nan  # ... an even number of finite rows left: median of two middles
    ends = np.cumsum(lengths)
    segs = [Segment(int(e - k), int(e - 1)) for e, k in zip(ends, lengths, strict=True)]
    expected = build_place_graph(segs, x, match_threshold=1.5, min_frames=2)
    builder = PlaceGraphBuilder(match_threshold=1.5, min_frames=2)
    add_segments(builder, segs, _spilled(x))
    got = builder.graph
    assert got.edges == expected.edges and got.revisits == expected.revisits
    assert len(got.nodes) == len(expected.nodes) == 3
    for a, b in zip(got.nodes, expected.nodes, strict=True):
        assert (a.segments, a.keyframe, a.n_frames) == (b.segments, b.keyframe, b.n_frames)
        assert np.array_equal(a.signature, b.signature)  # bit for bit


def test_a_long_segment_is_summarised_in_bounded_memory(small_budget: None) -> None:
    rng = np.random.default_rng(4)
    rows = _spilled(rng.normal(size=(40_000, 40)))  # 12.8 MB of float64 rows, one place
    builder = PlaceGraphBuilder()
    tracemalloc.start()
    try:
        add_segments(builder, [Segment(0, 39_999)], rows)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(builder.graph.nodes) == 1
    # the finite mask (1 byte a row), a column of the segment and a block of rows; reading the
    # segment whole would take 12.8 MB, the median's copies twice that again
    assert peak < 1_500_000


def test_long_keyframe_segments_from_disk_give_the_same_graph(small_budget: None) -> None:
    rng = np.random.default_rng(5)
    places = rng.normal(size=(3, 18)) * 2
    order = [0, 1, 0, 2, 1]
    lengths = [700, 30, 650, 3, 800]  # the long ones are read from disk a block at a time
    pairs = zip(order, lengths, strict=True)
    z = np.vstack([places[p] + 0.4 * rng.normal(size=(k, 18)) for p, k in pairs])
    z[10, 2] = np.nan  # non-finite rows are no keyframe and left out of the summary
    z[900:905] = np.nan
    times = np.cumsum(rng.integers(20_000_000, 90_000_000, size=z.shape[0])).astype(np.int64)
    ends = np.cumsum(lengths)
    segs = [Segment(int(e - k), int(e - 1)) for e, k in zip(ends, lengths, strict=True)]
    expected = KeyframeGraphBuilder()
    for s in segs:
        expected.add_segment(s, z[s.start : s.end + 1], times[s.start : s.end + 1])
    got = KeyframeGraphBuilder()
    add_keyframe_segments(got, segs, _spilled(z), times)
    assert got.graph.edges == expected.graph.edges
    assert got.graph.revisits == expected.graph.revisits
    assert len(got.graph.revisits) >= 1  # (the rule is exercised: place 0 and 1 come back)
    for a, b in zip(got.graph.nodes, expected.graph.nodes, strict=True):
        assert (a.segments, a.keyframe, a.n_frames) == (b.segments, b.keyframe, b.n_frames)
        assert np.array_equal(a.signature, b.signature)
        assert np.array_equal(got.keyframes[a.id], expected.keyframes[b.id])
