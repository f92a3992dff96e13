"""Messages spilled to disk come back in exactly the order sorting them in memory gives."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.output.spill import MessageSpill

messages = st.lists(
    st.tuples(
        st.integers(0, 5),  # channel
        st.integers(0, 20),  # log time: few values, so equal times are common
        st.binary(max_size=40),
    ),
    max_size=200,
)


@settings(max_examples=80, deadline=None)
@given(messages, st.sampled_from([1, 2, 7, 1 << 17]))
def test_merged_order_equals_sorting_in_memory(
    tmp_path_factory: object, items: list, sort_block: int
) -> None:
    folder = tmp_path_factory.mktemp("spill")  # type: ignore[attr-defined]
    expected = sorted(
        (t, cid, seq, t + 1, data) for seq, (cid, t, data) in enumerate(items)
    )
    with MessageSpill(folder, sort_block=sort_block) as spill:
        for cid, t, data in items:
            spill.add(cid, t, t + 1, data)
        got = list(spill.merged())
        assert spill.count == len(items)
        counts: dict[int, int] = {}
        for cid, _, _ in items:
            counts[cid] = counts.get(cid, 0) + 1
        assert spill.channel_counts() == counts
        if items:
            times = [t for _, t, _ in items]
            assert spill.time_range() == (min(times), max(times))
    assert got == [(t, cid, pub, data) for t, cid, _, pub, data in expected]
    assert list(Path(folder).iterdir()) == []  # the runs and their folder are gone


def test_large_messages_cross_the_write_buffer(tmp_path: Path) -> None:
    blob = bytes(range(256)) * 600  # 150 KB: more than one buffer per message
    with MessageSpill(tmp_path) as spill:
        for i in range(5):
            spill.add(1, 10 - i, 0, blob[i:])  # descending: the run is sorted on read
        got = [(t, len(d)) for t, _, _, d in spill.merged()]
    assert got == [(6, len(blob) - 4), (7, len(blob) - 3), (8, len(blob) - 2),
                   (9, len(blob) - 1), (10, len(blob))]


def test_a_long_out_of_order_run_is_sorted_in_bounded_memory(tmp_path: Path) -> None:
    # 60,000 events declared late (each a few frames after the time it names): the whole index
    # would take 1.4 MB; in blocks of 6,000 the merge holds one block, then 24 KiB per block
    n, block = 60_000, 6_000
    times = [14 + i - 7 * (i % 3) for i in range(n)]
    with MessageSpill(tmp_path, sort_block=block) as spill:
        for t in times:
            spill.add(3, t, 0, b"e")
        expected = iter(sorted(times))
        tracemalloc.start()
        try:
            matched = sum(t == next(expected) for t, _, _, _ in spill.merged())
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
    assert matched == n
    index_bytes = 24 * n
    assert peak < index_bytes / 2, f"merge peak {peak} B against a {index_bytes} B index"
    assert list(tmp_path.iterdir()) == []  # the run and its index file are gone


def test_a_sort_block_below_one_is_refused() -> None:
    with pytest.raises(ValueError, match="sort_block"):
        MessageSpill(sort_block=0)
