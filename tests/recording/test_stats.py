"""ReadStats keeps its skipped frames as numbers: a fixed few bytes per frame, the same records."""

from __future__ import annotations

import sys

from topolog.recording.stats import ReadStats, SkippedFrame, SkippedFrames


def test_skipped_frames_cost_28_bytes_each_and_come_back_equal() -> None:
    stats = ReadStats()
    records = [
        SkippedFrame(f"/cam{i % 3}/image", i, 1_000_000 * i, 1_000_000 * i - 7 * (i % 2))
        for i in range(100_000)
    ]
    for record in records:
        stats.skipped_frames.append(record)
    skipped = stats.skipped_frames
    assert isinstance(skipped, SkippedFrames) and len(skipped) == 100_000
    assert skipped.nbytes == 28 * 100_000  # a list of the dataclasses: ~20 MB
    assert sys.getsizeof(skipped._topics) < 200  # each topic name once
    assert skipped[54_321] == records[54_321] and skipped[-1] == records[-1]
    assert skipped[10:13] == records[10:13]
    assert skipped == records and list(skipped) == records
    assert SkippedFrames(records[:5]) == records[:5] != skipped
