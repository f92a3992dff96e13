"""Events emitted by the online detectors.

A detector's ``update(index, log_time, vector)`` and ``finish()`` return lists of these. Frame
indices are 0-based positions in the stream; times are integer nanoseconds.
"""

from __future__ import annotations

import bisect
import itertools
from array import array
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import overload


@dataclass(frozen=True)
class ChangePoint:
    """A change of place at one instant (from point detectors such as the Kalman detector).

    Attributes
    ----------
    index : int
        Frame at which the change happened (the estimated change instant).
    log_time : int
        Log time of that frame, ns.
    score : float
        Detector-specific strength (e.g. mean |k| over the voting dimensions).
    declared_at : int
        Frame at which the online detector could declare the change (``declared_at - index`` is the
        detection delay in frames).
    dimensions : tuple of int
        Descriptor dimensions that voted for it.
    """

    index: int
    log_time: int
    score: float
    declared_at: int
    dimensions: tuple[int, ...] = ()

    @property
    def delay(self) -> int:
        """Detection delay in frames."""
        return self.declared_at - self.index


@dataclass(frozen=True)
class Transition:
    """A transition region: frames ``start..end`` (inclusive) belong to no place."""

    start: int
    end: int
    start_time: int = 0
    end_time: int = 0
    declared_at: int = 0


@dataclass(frozen=True)
class Ignored:
    """A frame the detector ignored, with the reason (``uninformative:depth``, ``incoherent``)."""

    index: int
    reason: str


@dataclass(frozen=True)
class PlaceStarted:
    """A new place begins at frame ``index``."""

    index: int
    log_time: int = 0
    info: dict[str, object] = field(default_factory=dict)


Event = ChangePoint | Transition | Ignored | PlaceStarted


def event_frame(event: Event) -> int:
    """Return the frame an event is about: a transition's first frame, else its ``index``."""
    if isinstance(event, Transition):
        return event.start
    return event.index


class _IgnoredRun:
    """Frames ``start .. stop - 1``, ignored one after another for one ``reason``."""

    __slots__ = ("reason", "start", "stop")

    def __init__(self, start: int, stop: int, reason: str) -> None:
        self.start, self.stop, self.reason = start, stop, reason

    def __getstate__(self) -> tuple[int, int, str]:
        return self.start, self.stop, self.reason

    def __setstate__(self, state: tuple[int, int, str]) -> None:
        self.start, self.stop, self.reason = state


class EventLog(Sequence[Event]):
    """A detector's events in emission order, holding a run of ignored frames as one range.

    A dark camera or a smeared lens can make a detector ignore every frame for hours: as a list
    that is one :class:`Ignored` object per frame (about 130 bytes each). Here consecutive frames
    ignored for one reason, emitted one after the other, are one entry, so the memory grows with
    the runs and the other events, not with the frames. Reading gives back the events exactly as
    they were appended (an :class:`Ignored` is made when it is read).

    Parameters
    ----------
    events : iterable of Event, optional
        Events to start with, in emission order.
    """

    def __init__(self, events: Iterable[Event] = ()) -> None:
        self._items: list[Event | _IgnoredRun] = []
        #: position (in events) of each item's first event
        self._starts = array("q")
        self._len = 0
        self._ignored = 0
        self.extend(events)

    # ------------------------------------------------------------------------------ writing
    def append(self, event: Event) -> None:
        """Add one event after the others."""
        if isinstance(event, Ignored):
            self._ignored += 1
            last = self._items[-1] if self._items else None
            if isinstance(last, _IgnoredRun) and (last.stop, last.reason) == (
                    event.index, event.reason):
                last.stop += 1
                self._len += 1
                return
            if isinstance(last, Ignored) and (last.index + 1, last.reason) == (
                    event.index, event.reason):
                self._items[-1] = _IgnoredRun(last.index, event.index + 1, event.reason)
                self._len += 1
                return
        self._starts.append(self._len)
        self._items.append(event)
        self._len += 1

    def extend(self, events: Iterable[Event]) -> None:
        """Add events after the others, in their order."""
        for event in events:
            self.append(event)

    def __iadd__(self, events: Iterable[Event]) -> EventLog:
        self.extend(events)
        return self

    # ------------------------------------------------------------------------------ reading
    @property
    def entries(self) -> int:
        """How many entries are held: a run of ignored frames is one (memory grows with these)."""
        return len(self._items)

    @property
    def ignored_count(self) -> int:
        """How many :class:`Ignored` events there are (without making them)."""
        return self._ignored

    def __len__(self) -> int:
        return self._len

    def others(self) -> list[Event]:
        """Return the events that are not :class:`Ignored`, in order (none is made for a run)."""
        return [e for e in self._items if not isinstance(e, (Ignored, _IgnoredRun))]

    def __iter__(self) -> Iterator[Event]:
        return self._iter_from(0)

    def _iter_from(self, position: int) -> Iterator[Event]:
        k = max(bisect.bisect_right(self._starts, position) - 1, 0)
        skip = position - self._starts[k] if self._items else 0
        items = self._items
        for j in range(k, len(items)):  # (islice would step through the first k items)
            item = items[j]
            if isinstance(item, _IgnoredRun):
                reason = item.reason
                for index in range(item.start + skip, item.stop):
                    yield Ignored(index, reason)
            elif not skip:
                yield item
            skip = 0

    @overload
    def __getitem__(self, key: int) -> Event: ...

    @overload
    def __getitem__(self, key: slice) -> list[Event]: ...

    def __getitem__(self, key: int | slice) -> Event | list[Event]:
        if isinstance(key, slice):
            start, stop, step = key.indices(self._len)
            if step == 1:
                return list(itertools.islice(self._iter_from(start), max(stop - start, 0)))
            return [self[i] for i in range(start, stop, step)]
        position = key + self._len if key < 0 else key
        if not 0 <= position < self._len:
            raise IndexError("event index out of range")
        k = bisect.bisect_right(self._starts, position) - 1
        item = self._items[k]
        if isinstance(item, _IgnoredRun):
            return Ignored(item.start + position - self._starts[k], item.reason)
        return item

    def __eq__(self, other: object) -> bool:
        if isinstance(other, (EventLog, list, tuple)):
            return len(self) == len(other) and all(
                a == b for a, b in zip(self, other, strict=True))
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]  # mutable, like a list

    def __repr__(self) -> str:
        return f"EventLog({len(self)} events, {self._ignored} ignored, {len(self._items)} held)"
