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
    """Ignored events emitted one after another for one ``reason``, as ranges of frames.

    Consecutive frames extend the last range (no memory); a frame that does not follow it (a
    blurred frame here and there between kept ones) starts a new range: 16 bytes, not the
    hundred-odd of an :class:`Ignored` object.
    """

    __slots__ = ("firsts", "length", "offsets", "reason")

    def __init__(self, reason: str, first: int) -> None:
        self.reason = reason
        self.firsts = array("q", [first])  # first frame of each range
        self.offsets = array("q", [0])  # position in the run of each range's first event
        self.length = 1

    def add(self, index: int) -> None:
        """Append frame ``index`` to the run."""
        if index != self.firsts[-1] + self.length - self.offsets[-1]:
            self.firsts.append(index)
            self.offsets.append(self.length)
        self.length += 1

    def frame(self, position: int) -> int:
        """Frame of the run's event at ``position`` (``0 <= position < length``)."""
        k = bisect.bisect_right(self.offsets, position) - 1
        return self.firsts[k] + position - self.offsets[k]

    def frames(self, skip: int) -> Iterator[int]:
        """Frames of the run's events from position ``skip`` on."""
        k = max(bisect.bisect_right(self.offsets, skip) - 1, 0)
        ends = itertools.chain(self.offsets[k + 1 :], (self.length,))
        for first, offset, end in zip(self.firsts[k:], self.offsets[k:], ends, strict=False):
            yield from range(first + max(skip - offset, 0), first + end - offset)

    def __getstate__(self) -> tuple[str, array, array, int]:
        return self.reason, self.firsts, self.offsets, self.length

    def __setstate__(self, state: tuple[str, array, array, int]) -> None:
        self.reason, self.firsts, self.offsets, self.length = state


class EventLog(Sequence[Event]):
    """A detector's events in emission order, holding runs of ignored frames as ranges.

    A dark camera or a smeared lens can make a detector ignore every frame for hours: as a list
    that is one :class:`Ignored` object per frame (about 130 bytes each). Here the ignored events
    emitted one after the other for one reason are one entry, holding their frames as ranges:
    consecutive frames cost nothing more, a frame that breaks the range 16 bytes (blur here and
    there between kept frames). Reading gives back the events exactly as they were appended (an
    :class:`Ignored` is made when it is read).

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
        self._reasons: dict[str, int] = {}
        self.extend(events)

    # ------------------------------------------------------------------------------ writing
    def append(self, event: Event) -> None:
        """Add one event after the others."""
        if isinstance(event, Ignored):
            self._ignored += 1
            self._reasons[event.reason] = self._reasons.get(event.reason, 0) + 1
            last = self._items[-1] if self._items else None
            if isinstance(last, _IgnoredRun) and last.reason == event.reason:
                last.add(event.index)
                self._len += 1
                return
            if isinstance(last, Ignored) and last.reason == event.reason:
                run = _IgnoredRun(event.reason, last.index)
                run.add(event.index)
                self._items[-1] = run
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
        """How many entries are held: a run of ignored events is one, whatever its frames."""
        return len(self._items)

    @property
    def ignored_count(self) -> int:
        """How many :class:`Ignored` events there are (without making them)."""
        return self._ignored

    @property
    def ignored_reasons(self) -> dict[str, int]:
        """How many :class:`Ignored` events there are for each reason, in order of first use."""
        return dict(self._reasons)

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
                for index in item.frames(skip):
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
            return Ignored(item.frame(position - self._starts[k]), item.reason)
        return item

    def __eq__(self, other: object) -> bool:
        if isinstance(other, (EventLog, list, tuple)):
            return len(self) == len(other) and all(
                a == b for a, b in zip(self, other, strict=True))
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]  # mutable, like a list

    def __repr__(self) -> str:
        return f"EventLog({len(self)} events, {self._ignored} ignored, {len(self._items)} held)"
