"""The record of fetched ranges behind RemoteFile: a second read of a range costs no transfer."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.recording.remote import _Fetched

SIZE = 200
DATA = bytes(range(SIZE))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.integers(0, SIZE), st.integers(0, SIZE)), max_size=12))
def test_missing_is_exactly_what_no_earlier_put_covered(reads: list[tuple[int, int]]) -> None:
    kept = _Fetched()
    have: set[int] = set()
    try:
        for a, b in reads:
            start, end = min(a, b), max(a, b)
            gaps = kept.missing(start, end)
            assert {i for lo, hi in gaps for i in range(lo, hi)} == set(range(start, end)) - have
            assert all(lo < hi for lo, hi in gaps)
            for lo, hi in gaps:
                kept.put(lo, DATA[lo:hi])
                have |= set(range(lo, hi))
            assert kept.get(start, end) == DATA[start:end]
            pairs = zip(kept.ranges, kept.ranges[1:], strict=False)
            assert all(h1 < l2 for (_, h1), (l2, _) in pairs)
    finally:
        kept.close()
