"""Events emitted by the online detectors.

A detector's ``update(index, log_time, vector)`` and ``finish()`` return lists of these. Frame
indices are 0-based positions in the stream; times are integer nanoseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field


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
