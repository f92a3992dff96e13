"""The temporal-window rule of bubble-space place detection (issue 5, coherency step)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from topolog.detectors import CoherencyWindows, PlaceStarted, Transition, coherency_places
from topolog.errors import DetectorError


def flags(n: int, incoherent: list[int]) -> list[bool]:
    return [i in incoherent for i in range(n)]


def test_issue_example_one_window_of_three() -> None:
    result = coherency_places(flags(8, [3, 4, 5]), tau_n=2, tau_w=2)
    assert result.places == [[0, 1, 2], [6, 7]]
    assert result.transitions == [(3, 5)]
    assert result.ignored == []


def test_issue_example_gap_within_tau_n_extends_the_window() -> None:
    result = coherency_places(flags(8, [2, 4]), tau_n=2, tau_w=2)
    assert result.places == [[0, 1], [5, 6, 7]]
    assert result.transitions == [(2, 4)]


def test_short_window_is_noise_and_the_place_continues() -> None:
    result = coherency_places(flags(8, [2, 3]), tau_n=2, tau_w=2)
    assert result.transitions == []
    assert result.ignored == [2, 3]
    assert result.places == [[0, 1, 4, 5, 6, 7]]


def test_gap_larger_than_tau_n_closes_the_window_and_opens_the_next() -> None:
    # 2 and 5: 5 - 2 = 3 > tau_n = 2, so two one-frame windows, both noise.
    result = coherency_places(flags(8, [2, 5]), tau_n=2, tau_w=1)
    assert result.transitions == []
    assert result.ignored == [2, 5]
    # With tau_n = 3 they form one window [2, 5]: e - s = 3 >= tau_w.
    result = coherency_places(flags(8, [2, 5]), tau_n=3, tau_w=3)
    assert result.transitions == [(2, 5)]
    assert result.places == [[0, 1], [6, 7]]


def test_window_length_exactly_tau_w_is_a_transition_one_less_is_not() -> None:
    assert coherency_places(flags(10, [3, 4, 5]), tau_n=1, tau_w=2).transitions == [(3, 5)]
    assert coherency_places(flags(10, [3, 4, 5]), tau_n=1, tau_w=3).transitions == []


def test_plenitude_drops_short_places() -> None:
    # Place [4] between two transitions has one frame: dropped with tau_p = 2.
    incoherent = flags(12, [1, 2, 3, 5, 6, 7])
    kept = coherency_places(incoherent, tau_n=1, tau_w=2, tau_p=1)
    assert [4] in kept.places
    dropped = coherency_places(incoherent, tau_n=1, tau_w=2, tau_p=2)
    assert [4] not in dropped.places
    assert 4 in dropped.ignored
    assert dropped.places == [[8, 9, 10, 11]]  # [0] is dropped too


def test_window_open_at_the_end_is_closed_by_finish() -> None:
    result = coherency_places(flags(6, [3, 4, 5]), tau_n=2, tau_w=2)
    assert result.transitions == [(3, 5)]
    assert result.places == [[0, 1, 2]]


def test_online_events_and_declaration_frame() -> None:
    rule = CoherencyWindows(tau_n=2, tau_w=2, tau_p=1)
    events = {}
    for i, flag in enumerate(flags(10, [3, 4, 5])):
        events[i] = rule.update(i, flag, log_time=100 * i)
    # The window [3, 5] closes when frame 8 (8 - 5 > 2) arrives.
    assert not any(isinstance(e, Transition) for i in range(8) for e in events[i])
    transition = next(e for e in events[8] if isinstance(e, Transition))
    assert (transition.start, transition.end, transition.declared_at) == (3, 5, 8)
    assert (transition.start_time, transition.end_time) == (300, 500)
    started = [e for e in events[8] if isinstance(e, PlaceStarted)]
    assert [s.index for s in started] == [6]
    assert events[0] and isinstance(events[0][0], PlaceStarted)


def test_bad_parameters_and_order() -> None:
    with pytest.raises(DetectorError):
        CoherencyWindows(tau_n=-1)
    with pytest.raises(DetectorError):
        CoherencyWindows(tau_p=0)
    rule = CoherencyWindows()
    rule.update(3, False)
    with pytest.raises(DetectorError):
        rule.update(3, False)


def test_a_coherent_run_counted_at_once_is_the_frames_fed_one_by_one() -> None:
    one, run = CoherencyWindows(tau_p=3), CoherencyWindows(tau_p=3)
    assert not run.settled  # no place declared yet
    with pytest.raises(DetectorError, match="declared place"):
        run.count_coherent(4, 5)
    for rule in (one, run):
        for i in range(3):
            rule.update(i, False)
    assert run.settled
    for i in range(3, 10):
        assert one.update(i, False) == []
    run.count_coherent(9, 7)
    with pytest.raises(DetectorError, match="increase"):
        run.count_coherent(9, 1)
    for i, flag in enumerate(flags(12, [2, 3, 4, 5]), start=10):
        assert run.update(i, flag) == one.update(i, flag)
    assert run.finish() == one.finish()


SMALL = st.integers(0, 4)


@given(st.lists(st.booleans(), max_size=60), SMALL, SMALL, st.integers(1, 3))
def test_every_frame_is_in_exactly_one_of_place_transition_ignored(
    incoherent: list[bool], tau_n: int, tau_w: int, tau_p: int
) -> None:
    result = coherency_places(incoherent, tau_n, tau_w, tau_p)
    seen: list[int] = [i for place in result.places for i in place]
    seen += [i for s, e in result.transitions for i in range(s, e + 1)]
    seen += result.ignored
    assert sorted(seen) == list(range(len(incoherent)))
    assert all(len(place) >= tau_p for place in result.places)
    assert all(e - s >= tau_w for s, e in result.transitions)
    # Every transition starts and ends on an incoherent frame; coherent frames are never ignored
    # except by plenitude.
    assert all(incoherent[s] and incoherent[e] for s, e in result.transitions)


@given(st.integers(1, 50))
def test_all_coherent_is_one_place(n: int) -> None:
    assert coherency_places([False] * n, 5, 3).places == [list(range(n))]
