"""Per-frame containers stay bounded in memory over many frames and give back the same values."""

from __future__ import annotations

import numpy as np
import pytest

import topolog.pipeline.spilled as spilled
from topolog.detectors import OfflineNormalizer
from topolog.pipeline.detection import graph_vectors
from topolog.pipeline.spilled import RowWriter, SpilledRows, TraceList, iter_rows


@pytest.fixture()
def small_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(spilled, "SPILL_BYTES", 4096)
    monkeypatch.setattr(spilled, "BLOCK_BYTES", 8192)
    monkeypatch.setattr(spilled, "COLUMN_BYTES", 20_000)


def test_rows_held_in_memory_stay_bounded_and_come_back_equal(small_budget: None) -> None:
    rng = np.random.default_rng(0)
    rows = rng.gamma(2.0, size=(20_000, 18)).astype(np.float32)
    writer = RowWriter(18)
    held = 0
    for row in rows:
        writer.append(row)
        held = max(held, len(writer._rows))
    assert held * (18 * 4 + 112) <= 8192 + 18 * 4 + 112  # one block, not 20,000 rows
    result = writer.finish()
    assert isinstance(result, SpilledRows) and result.shape == (20_000, 18)
    assert np.array_equal(np.asarray(result), rows)
    assert np.array_equal(result[1234], rows[1234]) and np.array_equal(result[5:9], rows[5:9])
    assert np.array_equal(np.vstack(list(iter_rows(result))), rows)


def test_spilled_graph_vectors_equal_the_whole_array_ones(small_budget: None) -> None:
    rng = np.random.default_rng(1)
    rows = rng.gamma(2.0, size=(3001, 37)).astype(np.float32)
    rows[17, 3] = np.inf  # a non-finite row is left out of the fit, as in memory
    writer = RowWriter(37)
    writer.add_block(rows)
    result = writer.finish()
    assert isinstance(result, SpilledRows)
    assert np.array_equal(np.asarray(graph_vectors(result)),
                          OfflineNormalizer().fit_transform(rows))


def test_traces_past_the_budget_keep_only_offsets(small_budget: None) -> None:
    traces = TraceList()
    items = [{"index": i, "k": [i * 0.1, -i / 3.0], "ready": i % 2 == 0} for i in range(5000)]
    for item in items:
        traces.append(item)
    assert traces.spilled and traces._items == []  # in memory: one 8-byte offset per frame
    assert traces.held_bytes < 1024 * 200  # (at most the write buffer of 1024 pickles)
    assert len(traces) == 5000 and traces[4321] == items[4321] and traces[-1] == items[-1]
    assert list(traces) == items


def test_traces_under_the_budget_are_held_as_pickles(small_budget: None) -> None:
    traces = TraceList()
    items = [{"index": i, "distance": i * 0.37, "window": [i, i + 1]} for i in range(40)]
    for item in items:
        traces.append(item)
    assert not traces.spilled and all(isinstance(raw, bytes) for raw in traces._items)
    assert traces.held_bytes <= 4096  # the budget, counted in what is held
    assert list(traces) == items and traces[7] == items[7] and traces[7] is not traces[7]
