"""OnlinePlaces: a segment joins the graph when it closes, and a decided place never changes."""

from __future__ import annotations

import numpy as np

from topolog.detectors.events import ChangePoint
from topolog.places.graph import PlaceGraphBuilder
from topolog.places.online import OnlinePlaces, place_rows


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
