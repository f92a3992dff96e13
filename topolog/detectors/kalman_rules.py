"""The rules of the Kalman change-point detector that its online and whole-array forms share.

:class:`~topolog.detectors.kalman.KalmanChangeDetector` (one frame at a time) and
:func:`~topolog.detectors.arrays.kalman.kalman_events` (a whole sequence at once) must return
exactly the same events. They compute the filter and the per-dimension peaks each in their own way
(tested equal bit for bit), and apply the rules below through this one module:

* **non-finite rule**: a vector with a NaN or infinite value is skipped: it gets one
  ``Ignored(index, REASON_NON_FINITE)`` and takes no internal position (the filter never sees it);
* **memory rule** (:func:`remembered`): the detector keeps the frame index and log time of its last
  ``keep`` internal positions only; a change instant is dated by the nearest position still kept;
* **fusion rule** (:class:`VoteFusion`): per-dimension votes (:class:`Vote`) become a change point
  where ``min_dimensions`` dimensions agree within ``agreement`` frames, at least ``separation``
  frames from the change points already declared.
"""

from __future__ import annotations

import statistics
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from topolog.detectors.events import ChangePoint, Event, Ignored

#: Reason given in :class:`Ignored` for a vector with NaN or infinite values.
REASON_NON_FINITE = "non-finite descriptor"

#: ``frame_at(position) -> (frame index, log time)`` of an internal position (see
#: :func:`remembered`).
FrameAt = Callable[[int], tuple[int, int]]


def non_finite(index: int) -> Ignored:
    """Return the event of a skipped non-finite vector (the non-finite rule).

    Parameters
    ----------
    index : int
        Frame index of the vector.

    Returns
    -------
    Ignored
    """
    return Ignored(index, REASON_NON_FINITE)


@dataclass(frozen=True)
class Vote:
    """A per-dimension change point.

    Attributes
    ----------
    instant : int
        Internal position (count of finite vectors before it) of the change instant: the peak of
        ``|k|`` minus the filter's delay in that dimension.
    dim : int
        The dimension.
    peak : float
        The peak ``|k|``.
    declared : int
        Internal position at which the vote was cast.
    """

    instant: int
    dim: int
    peak: float
    declared: int


def remembered(position: int, count: int, keep: int) -> int:
    """Return the internal position that stands for ``position`` (the memory rule).

    Parameters
    ----------
    position : int
        Wanted internal position (a change instant may lie before the first position or beyond
        what is kept).
    count : int
        Internal positions fed so far (``>= 1``).
    keep : int
        How many of the last positions are kept.

    Returns
    -------
    int
        ``position`` clamped into ``[max(0, count - keep), count - 1]``.
    """
    return min(max(position, 0, count - keep), count - 1)


class VoteFusion:
    """The fusion rule: per-dimension votes in, change points out (constant memory).

    Parameters
    ----------
    window : int
        Votes declared more than a window ago cannot join a cluster any more and are forgotten.
    min_dimensions : int
        Distinct dimensions a cluster needs.
    agreement : int
        Largest spread, in internal positions, of a cluster's change instants.
    separation : int
        Least distance between two declared change instants (a closer cluster is the same change
        seen late, and is dropped).
    """

    def __init__(
        self, *, window: int, min_dimensions: int, agreement: int, separation: int
    ) -> None:
        self.window = window
        self.min_dimensions = min_dimensions
        self.agreement = agreement
        self.separation = separation
        self._votes: list[Vote] = []
        self._declared: deque[int] = deque(maxlen=8)

    @property
    def pending(self) -> int:
        """Votes waiting for agreement."""
        return len(self._votes)

    @property
    def pending_declared(self) -> tuple[int, ...]:
        """Internal positions at which the pending votes were cast, oldest first."""
        return tuple(v.declared for v in self._votes)

    def add(self, new_votes: Sequence[Vote], t: int, index: int, frame_at: FrameAt) -> list[Event]:
        """Add the votes cast at internal position ``t``; declare a change where enough agree.

        Enough means votes of ``min_dimensions`` distinct dimensions within ``agreement`` of one
        another; a change closer than ``separation`` to one already declared is dropped.

        Parameters
        ----------
        new_votes : sequence of Vote
            In the order they were cast.
        t : int
            The current internal position.
        index : int
            Frame index of the current frame (``declared_at`` of the change points).
        frame_at : callable
            Frame index and log time of an internal position, by the memory rule.

        Returns
        -------
        list of ChangePoint
        """
        # Votes too old to join a cluster any more are forgotten (bounds memory).
        if self._votes and t - self._votes[0].declared > self.window:
            self._votes = [v for v in self._votes if t - v.declared <= self.window]
        events: list[Event] = []
        for vote in new_votes:
            self._votes.append(vote)
            cluster = self._cluster_with(vote)
            if cluster is None:
                continue
            self._votes = [v for v in self._votes if v not in cluster]
            # round half to even, as np.round(np.median(...)) did (a tenth of its cost)
            instant = round(statistics.median(v.instant for v in cluster))
            if any(abs(instant - d) < self.separation for d in self._declared):
                continue  # too close to a change already declared: the same change seen late
            self._declared.append(instant)
            peaks: dict[int, float] = {}
            for v in cluster:
                peaks[v.dim] = max(peaks.get(v.dim, 0.0), v.peak)
            frame_index, log_time = frame_at(instant)
            events.append(
                ChangePoint(
                    index=frame_index,
                    log_time=log_time,
                    score=float(np.mean(list(peaks.values()))),
                    declared_at=index,
                    dimensions=tuple(sorted(peaks)),
                )
            )
        return events

    def _cluster_with(self, vote: Vote) -> list[Vote] | None:
        """Return the votes within ``agreement`` frames that agree with ``vote``, or None.

        The group contains ``vote`` and spans at least ``min_dimensions`` dimensions.
        """
        near = sorted(
            (v for v in self._votes if abs(v.instant - vote.instant) <= self.agreement),
            key=lambda v: v.instant,
        )
        for anchor in near:
            if not anchor.instant <= vote.instant <= anchor.instant + self.agreement:
                continue
            group = [
                v for v in near if anchor.instant <= v.instant <= anchor.instant + self.agreement
            ]
            if len({v.dim for v in group}) >= self.min_dimensions:
                return group
        return None
