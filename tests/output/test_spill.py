"""Messages spilled to disk come back in exactly the order sorting them in memory gives."""

from __future__ import annotations

from pathlib import Path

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


@settings(max_examples=60, deadline=None)
@given(messages)
def test_merged_order_equals_sorting_in_memory(tmp_path_factory: object, items: list) -> None:
    folder = tmp_path_factory.mktemp("spill")  # type: ignore[attr-defined]
    expected = sorted(
        (t, cid, seq, t + 1, data) for seq, (cid, t, data) in enumerate(items)
    )
    with MessageSpill(folder) as spill:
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
