"""Whole-array form of a Kalman detector behind a causal normaliser (:class:`NormalizedDetector`).

The causal normaliser's output does not depend on any detector parameter, so :func:`causal_feed`
runs the real :class:`~topolog.detectors.stream.NormalizedDetector` once with a recorder in place
of the detector: it notes which rows reach the detector, normalised how, and at which input row
(warm-up frames are replayed at the row that ends the warm-up). :func:`normalized_kalman_events`
then runs :func:`~topolog.detectors.arrays.kalman.kalman_events` on those rows and puts the events
back where the online pair returns them, with ``declared_at`` raised as it raises them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from topolog.detectors.arrays.axes import frame_axes
from topolog.detectors.arrays.kalman import KalmanCurves, kalman_events_by_row
from topolog.detectors.events import ChangePoint, Event, Transition
from topolog.detectors.kalman import KalmanChangeDetector
from topolog.detectors.normalize import CausalNormalizer
from topolog.detectors.stream import NormalizedDetector
from topolog.errors import DetectorError


@dataclass(frozen=True)
class CausalFeed:
    """What a :class:`NormalizedDetector` feeds its detector, and when.

    Attributes
    ----------
    rows : (M, D) float64
        Normalised rows, in the order the detector receives them.
    indices, log_times : (M,) int64
        Frame index and log time given with each of them.
    emitted_at : (M,) int64
        Input row during which each is fed (``N`` for the forced replay at ``finish``).
    floor : (M,) int64
        ``declared_at`` of the events decided while feeding it is raised to this (-1: not raised).
    ignored : list of Ignored
        The normaliser's own :class:`Ignored` events (non-finite input rows), with their rows.
    n : int
        Input rows.
    """

    rows: np.ndarray
    indices: np.ndarray
    log_times: np.ndarray
    emitted_at: np.ndarray
    floor: np.ndarray
    ignored: list[tuple[int, Event]]
    n: int


class _Recorder:
    """Stands in for the detector: remembers what it is fed."""

    def __init__(self) -> None:
        self.fed: list[tuple[int, int, np.ndarray, int, int]] = []
        self.row = 0
        self.floor = -1

    def update(self, index: int, log_time: int, vector: np.ndarray) -> list[Event]:
        self.fed.append((index, log_time, np.asarray(vector, np.float64), self.row, self.floor))
        return []

    def finish(self) -> list[Event]:
        return []

    def trace(self) -> dict[str, object]:
        return {}


def causal_feed(
    normalizer: CausalNormalizer,
    vectors: np.ndarray,
    log_times: np.ndarray,
    indices: np.ndarray | None = None,
) -> CausalFeed:
    """Run a fresh causal normaliser over a sequence, for :func:`normalized_kalman_events`.

    Parameters
    ----------
    normalizer : CausalNormalizer
        A fresh normaliser (it is used up).
    vectors : (N, D) float
        Raw descriptors.
    log_times : (N,) int64
    indices : (N,) int64, optional
        Default ``0 .. N - 1``.

    Returns
    -------
    CausalFeed
    """
    values = np.asarray(vectors, dtype=np.float64)
    if values.ndim != 2:
        raise DetectorError(f"vectors must be an (N, D) array, got shape {values.shape}")
    n = values.shape[0]
    times, idx = frame_axes(n, log_times, indices)
    recorder = _Recorder()
    pair = NormalizedDetector(recorder, normalizer)  # type: ignore[arg-type]
    ignored: list[tuple[int, Event]] = []
    for row in range(n):
        recorder.row = row
        # Rows fed before the warm-up ends are replayed now: their events are raised to this row.
        recorder.floor = -1 if normalizer.ready else int(idx[row])
        found = pair.update(int(idx[row]), int(times[row]), values[row])
        ignored.extend((row, event) for event in found)
    recorder.row = n
    # A stream shorter than the warm-up is replayed at finish, raised to its last warm-up frame.
    held = pair.warmup_frames
    recorder.floor = held[-1][0] if held else -1
    pair.finish()
    dim = values.shape[1]
    fed = recorder.fed
    return CausalFeed(
        rows=np.array([f[2] for f in fed]).reshape(-1, dim),
        indices=np.array([f[0] for f in fed], dtype=np.int64),
        log_times=np.array([f[1] for f in fed], dtype=np.int64),
        emitted_at=np.array([f[3] for f in fed], dtype=np.int64),
        floor=np.array([f[4] for f in fed], dtype=np.int64),
        ignored=ignored,
        n=n,
    )


def _raised(event: Event, floor: int) -> Event:
    if isinstance(event, (ChangePoint, Transition)) and event.declared_at < floor:
        return dataclasses.replace(event, declared_at=floor)
    return event


def normalized_kalman_events(
    detector: KalmanChangeDetector,
    feed: CausalFeed,
    *,
    curves: KalmanCurves | None = None,
) -> list[Event]:
    """Events of ``NormalizedDetector(detector, normalizer)`` fed the rows of :func:`causal_feed`.

    Parameters
    ----------
    detector : KalmanChangeDetector
        A fresh, configured detector (used up).
    feed : CausalFeed
        :func:`causal_feed` of the sequence with the wanted normaliser.
    curves : KalmanCurves, optional
        :func:`~topolog.detectors.arrays.kalman.kalman_curves` of ``feed.rows``.

    Returns
    -------
    list of Event
        Exactly the events the online pair returns for the same input (``update`` for each row,
        then ``finish``); tested by ``tests/detectors/arrays/test_match_online.py`` (hypothesis).
    """
    by_position, at_finish = kalman_events_by_row(
        detector, feed.rows, feed.log_times, feed.indices, curves
    )
    timeline: list[tuple[int, int, Event]] = [(row, 0, ev) for row, ev in feed.ignored]
    for position, found in by_position:
        row, floor = int(feed.emitted_at[position]), int(feed.floor[position])
        timeline.extend((row, 1, _raised(ev, floor)) for ev in found)
    timeline.sort(key=lambda item: (item[0], item[1]))  # stable: online order within a row
    return [ev for _, _, ev in timeline] + at_finish
