"""The ``place`` method's place model: keyframes per place, revisits by keyframe overlap."""

from __future__ import annotations

import numpy as np
import pytest

from topolog.errors import DetectorError
from topolog.places import KeyframeGraphBuilder, Segment

NS = 1_000_000_000


def place(centre: float, n: int, seed: int, spread: float = 0.05) -> np.ndarray:
    """Frames of one place in reference units: around ``centre`` in every dimension."""
    return centre + np.random.default_rng(seed).normal(0.0, spread, (n, 18))


def feed(builder: KeyframeGraphBuilder, places: list[np.ndarray], rate_hz: float = 2.0) -> list:
    nodes, start = [], 0
    for values in places:
        n = values.shape[0]
        times = np.round((start + np.arange(n)) / rate_hz * NS).astype(np.int64)
        segment = Segment(start, start + n - 1, int(times[0]), int(times[-1]))
        nodes.append(builder.add_segment(segment, values, times))
        start += n
    return nodes


def test_keyframes_are_the_first_frame_and_the_frames_far_from_all_kept() -> None:
    builder = KeyframeGraphBuilder()
    views = np.repeat(np.array([0.0, 2.0, 0.1, 4.0, 2.05])[:, None], 18, axis=1)
    times = np.arange(5) * NS
    kept = builder.place_keyframes(views, times)
    assert kept[:, 0].tolist() == [0.0, 2.0, 4.0]  # 0.1 and 2.05 are within 0.5 of a kept one
    # at most one keyframe per keyframe_interval_s
    dense = builder.place_keyframes(views, np.arange(5) * 3 * NS // 10)  # every 0.3 s
    assert dense[:, 0].tolist() == [0.0, 4.0]


def test_a_long_place_keeps_at_most_max_keyframes_and_its_first_frame() -> None:
    builder = KeyframeGraphBuilder(max_keyframes=4)
    views = np.repeat(np.arange(10.0)[:, None], 18, axis=1)
    kept = builder.place_keyframes(views, np.arange(10) * NS)
    assert kept[:, 0].tolist() == [0.0, 7.0, 8.0, 9.0]


def test_a_return_to_an_earlier_place_joins_its_node() -> None:
    builder = KeyframeGraphBuilder()
    nodes = feed(builder, [place(0.0, 20, 1), place(3.0, 20, 2), place(0.0, 20, 3)])
    assert nodes == [0, 1, 0]
    graph = builder.graph
    assert len(graph.nodes) == 2 and len(graph.revisits) == 1
    assert graph.revisits[0].node == 0 and graph.revisits[0].segment.start == 40
    assert [(e.source, e.target) for e in graph.edges] == [(0, 1), (1, 0)]
    assert graph.nodes[0].n_frames == 40


def test_the_node_just_left_is_never_joined() -> None:
    # the detector said the two are different places: a second node, not a self-revisit
    builder = KeyframeGraphBuilder()
    assert feed(builder, [place(0.0, 20, 1), place(0.0, 20, 2)]) == [0, 1]
    assert builder.graph.revisits == []


def test_a_place_joins_only_when_enough_of_its_keyframes_were_seen() -> None:
    # the return visit sees the first place for half of its views and something new for the rest
    first = np.repeat(np.array([0.0, 1.0])[:, None], 18, axis=1)
    half = np.repeat(np.array([0.0, 1.0, 5.0, 6.0])[:, None], 18, axis=1)
    other = place(9.0, 4, 3)
    assert feed(KeyframeGraphBuilder(revisit_fraction=0.5), [first, other, half]) == [0, 1, 0]
    assert feed(KeyframeGraphBuilder(revisit_fraction=0.6), [first, other, half]) == [0, 1, 2]


def test_rows_that_are_not_finite_are_left_out() -> None:
    builder = KeyframeGraphBuilder()
    values = place(0.0, 6, 1)
    values[0] = np.nan
    (node,) = feed(builder, [values])
    assert node == 0 and builder.graph.nodes[0].keyframe != 0
    assert np.isfinite(builder.keyframes[0]).all()
    assert np.isfinite(builder.graph.nodes[0].signature).all()
    empty = np.full((3, 18), np.nan)
    assert builder.add_segment(Segment(6, 8), empty, np.arange(3) * NS) is None


@pytest.mark.parametrize(
    "options",
    [
        {"keyframe_distance": -1.0},
        {"keyframe_interval_s": -1.0},
        {"max_keyframes": 1},
        {"revisit_distance": -0.5},
        {"revisit_fraction": 0.0},
        {"revisit_fraction": 1.5},
    ],
)
def test_bad_parameters_are_refused(options: dict[str, float]) -> None:
    with pytest.raises(DetectorError):
        KeyframeGraphBuilder(**options)  # type: ignore[arg-type]


def test_vectors_must_be_a_matrix() -> None:
    with pytest.raises(DetectorError, match=r"\(n, D\)"):
        KeyframeGraphBuilder().add_segment(Segment(0, 2), np.zeros(3), np.arange(3))
