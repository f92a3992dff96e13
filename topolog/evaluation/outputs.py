"""A detector's event stream turned into the per-frame arrays the metrics take."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from topolog.detectors.events import ChangePoint, Event, Ignored, Transition
from topolog.errors import ParameterError


@dataclass(frozen=True)
class MethodOutput:
    """One method's detections on ``N`` frames, ready for scoring.

    :func:`~topolog.evaluation.scores.evaluate_method` takes them (see :meth:`as_kwargs`).

    Attributes
    ----------
    change_points : (K,) int64 or None
        Frames of the :class:`ChangePoint` events, sorted; None when the method emitted none of that
        type (a window detector), so that its windows are scored instead.
    windows : (W, 2) int64 or None
        Inclusive ``[start, end]`` of the :class:`Transition` events; None when there were none.
    uninformative, incoherent : (N,) bool
        Frames of :class:`Ignored` events whose reason starts with ``uninformative`` /
        ``incoherent``.
    """

    change_points: npt.NDArray[np.int64] | None
    windows: npt.NDArray[np.int64] | None
    uninformative: npt.NDArray[np.bool_]
    incoherent: npt.NDArray[np.bool_]

    def as_kwargs(self) -> dict[str, npt.NDArray[np.int64] | npt.NDArray[np.bool_] | None]:
        """Return the keyword arguments for :func:`~topolog.evaluation.evaluate_method`."""
        return {
            "change_points": self.change_points,
            "windows": self.windows,
            "uninformative": self.uninformative,
            "incoherent": self.incoherent,
        }


def method_output(events: Iterable[Event], n_frames: int) -> MethodOutput:
    """Collect a detector's events (``update`` and ``finish`` results, in any order).

    Parameters
    ----------
    events : iterable of Event
    n_frames : int
        Frames the detector was fed.

    Returns
    -------
    MethodOutput

    Raises
    ------
    ParameterError
        If an event names a frame outside ``0..n_frames-1``.
    """
    points: list[int] = []
    windows: list[tuple[int, int]] = []
    uninformative = np.zeros(n_frames, bool)
    incoherent = np.zeros(n_frames, bool)
    for event in events:
        frames: tuple[int, ...]
        if isinstance(event, Transition):
            frames = (event.start, event.end)
        elif isinstance(event, (ChangePoint, Ignored)):
            frames = (event.index,)
        else:  # PlaceStarted carries no detection of its own
            continue
        if any(not 0 <= f < n_frames for f in frames):
            raise ParameterError(f"event {event!r} names a frame outside 0..{n_frames - 1}")
        if isinstance(event, ChangePoint):
            points.append(event.index)
        elif isinstance(event, Transition):
            windows.append((event.start, event.end))
        elif event.reason.startswith("uninformative"):
            uninformative[event.index] = True
        elif event.reason.startswith("incoherent"):
            incoherent[event.index] = True
    return MethodOutput(
        change_points=np.array(sorted(points), np.int64) if points else None,
        windows=np.array(sorted(windows), np.int64).reshape(-1, 2) if windows else None,
        uninformative=uninformative,
        incoherent=incoherent,
    )
