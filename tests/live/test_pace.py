"""The live pacer: a replayed log's long gaps are cut as in a file run, nothing is dropped."""

from __future__ import annotations

import numpy as np
import pytest

from topolog.live.pace import FrameQueue
from topolog.pipeline.run import PaceClock
from topolog.recording.frames import Frame


def _frame(i: int, log_time: int) -> Frame:
    return Frame(index=i, topic="/cam", log_time=log_time, stamp=log_time,
                 image=np.zeros((2, 2, 3), np.uint8))


def test_the_clock_cuts_a_gap_longer_than_max_gap_s() -> None:
    clock = PaceClock(speed=1000.0, max_gap_s=5.0)
    ten_years = 10 * 365 * 24 * 3600 * 10**9
    assert clock.due(0, 100.0) == 100.0
    assert clock.due(10**9, 0.0) == pytest.approx(100.001)  # a second of log at 1000x
    due = clock.due(10**9 + ten_years, 0.0)
    assert due == pytest.approx(100.001 + 5.0)  # not 3.65 days later
    assert clock.gaps_cut == 1 and clock.skipped_ns == ten_years - 5000 * 10**9


def test_a_replay_through_the_live_queue_cuts_gaps_and_keeps_every_frame() -> None:
    # serve and annotate --realtime --live replay through FrameQueue: a ten-year gap at 1000x
    # slept 3.65 days there too.
    ten_years = 10 * 365 * 24 * 3600 * 10**9
    times = [0, 10**6, 2 * 10**6, ten_years, ten_years + 10**6]
    report: dict[str, float] = {}
    released = list(FrameQueue().paced(iter(_frame(i, t) for i, t in enumerate(times)),
                                       1000.0, report, max_gap_s=0.01))
    assert [f.index for f, _ in released] == list(range(5))
    steps = np.diff([at for _, at in released])
    assert steps[2] == pytest.approx(0.01, abs=1e-9)  # the gap, cut to max_gap_s
    assert report["gaps_cut"] == 1
