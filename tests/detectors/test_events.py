"""EventLog: a detector's events with runs of ignored frames held as ranges."""

from __future__ import annotations

import pickle
import tracemalloc
from collections import Counter

from hypothesis import given
from hypothesis import strategies as st

from topolog.detectors.events import ChangePoint, Event, EventLog, Ignored, PlaceStarted

_events = st.lists(
    st.one_of(
        st.builds(Ignored, st.integers(0, 12), st.sampled_from(["blurred", "non-finite"])),
        st.builds(ChangePoint, st.integers(0, 12), st.just(0), st.just(1.0), st.just(0)),
        st.builds(PlaceStarted, st.integers(0, 12)),
    ),
    max_size=40,
)


@given(_events)
def test_an_event_log_reads_back_what_was_appended(events: list[Event]) -> None:
    log = EventLog()
    for event in events:
        log.append(event)
    assert list(log) == events
    assert log == events and log == EventLog(events)
    assert len(log) == len(events)
    assert [log[i] for i in range(-len(events), len(events))] == events + events
    for start in range(len(events) + 1):
        assert log[start:] == events[start:]
        assert log[start : start + 3] == events[start : start + 3]
    assert log[::2] == events[::2]
    assert log.ignored_count == sum(isinstance(e, Ignored) for e in events)
    assert log.ignored_reasons == dict(Counter(e.reason for e in events if isinstance(e, Ignored)))
    assert log.others() == [e for e in events if not isinstance(e, Ignored)]
    assert pickle.loads(pickle.dumps(log)) == events


def test_a_run_of_ignored_frames_is_held_as_one_range() -> None:
    """A night of dark frames (100k ignored one after another) costs what one event costs."""
    tracemalloc.start()
    try:
        log = EventLog()
        log.append(ChangePoint(0, 0, 1.0, 0))
        for i in range(1, 100_001):
            log.append(Ignored(i, "non-finite descriptor"))
        log.append(ChangePoint(100_001, 0, 1.0, 100_001))
        held, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert held < 2_000  # a list of them: about 13 MB
    assert len(log) == 100_002 and log.ignored_count == 100_000
    assert log[50_000] == Ignored(49_999 + 1, "non-finite descriptor")
    assert log[-1].index == 100_001 and len(log.others()) == 2
    # another reason starts a new entry; a frame out of sequence only a new range in it
    held = log.entries
    log.append(Ignored(100_002, "blurred"))
    log.append(Ignored(7, "blurred"))
    assert log[-2:] == [Ignored(100_002, "blurred"), Ignored(7, "blurred")]
    assert log.entries == held + 1


def test_ignored_frames_here_and_there_cost_16_bytes_each() -> None:
    """Every other frame blurred for 200k frames: one entry, 16 bytes a frame (a list: 130)."""
    tracemalloc.start()
    try:
        log = EventLog()
        for i in range(0, 200_000, 2):
            log.append(Ignored(i, "blurred"))
        held, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert held < 100_000 * 16 * 1.25  # the arrays grow by an eighth at a time
    assert log.entries == 1 and len(log) == 100_000
    assert log[12_345] == Ignored(24_690, "blurred")
    assert [e.index for e in log[99_998:]] == [199_996, 199_998]
    assert sum(1 for _ in log) == 100_000
