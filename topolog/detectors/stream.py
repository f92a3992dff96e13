"""Compose a causal normaliser with an online detector, and run detectors over whole arrays.

What the detector sees during the normaliser's warm-up: nothing at first. When the warm-up ends, the
warm-up frames are replayed into the detector, normalised with the statistics fitted on them, so
that a change inside the first frames can still be found. Events decided during the replay are
declared at the frame that ended the warm-up (``declared_at`` is raised to it), so reported
detection delays stay honest.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from topolog.detectors.events import ChangePoint, Event, EventLog, Ignored, Transition
from topolog.detectors.normalize import CausalNormalizer
from topolog.errors import DetectorError

#: Reason given in :class:`Ignored` for a frame the normaliser could not use.
REASON_NORMALIZER = "non-finite descriptor"


class OnlineDetector(Protocol):
    """What every topolog detector provides."""

    def update(self, index: int, log_time: int, vector: np.ndarray) -> list[Event]:
        """Feed one frame's vector; return the events decided at this frame."""
        ...

    def finish(self) -> list[Event]:
        """End the stream; return the events this decides."""
        ...

    def trace(self) -> dict[str, object]:
        """Return internal values for the frame just updated (JSON-able)."""
        ...


def _declared_no_earlier(event: Event, index: int) -> Event:
    if isinstance(event, (ChangePoint, Transition)) and event.declared_at < index:
        return dataclasses.replace(event, declared_at=index)
    return event


class NormalizedDetector:
    """A detector fed through a :class:`CausalNormalizer` (the online / real-time configuration).

    With a :class:`~topolog.detectors.kalman.KalmanChangeDetector`, it returns exactly the events
    that the whole-array :func:`topolog.detectors.arrays.normalized.normalized_kalman_events`
    returns for the same input (tested by ``tests/detectors/arrays/test_match_online.py``, with
    hypothesis).

    Parameters
    ----------
    detector : OnlineDetector
        A fresh detector.
    normalizer : CausalNormalizer, optional
        Default ``CausalNormalizer()``.
    """

    def __init__(
        self, detector: OnlineDetector, normalizer: CausalNormalizer | None = None
    ) -> None:
        self.detector = detector
        self.normalizer = CausalNormalizer() if normalizer is None else normalizer
        self._warm: list[tuple[int, int]] = []

    @property
    def warmup_frames(self) -> tuple[tuple[int, int], ...]:
        """``(frame index, log time)`` of the frames held while the normaliser warms up.

        They were seen but not yet fed to the detector: they are replayed when the warm-up ends, or
        at :meth:`finish`.
        """
        return tuple(self._warm)

    def update(self, index: int, log_time: int, vector: np.ndarray) -> list[Event]:
        """Normalise one descriptor and feed it to the detector (see the module docs for warm-up).

        Parameters
        ----------
        index : int
            Frame index.
        log_time : int
            Log time, ns.
        vector : (D,) float
            The descriptor; a non-finite one is ignored (the normaliser does not see it).

        Returns
        -------
        list of Event
            The detector's events; during the warm-up none, then those of the replayed frames,
            declared no earlier than this frame.
        """
        raw = np.asarray(vector, dtype=np.float64)
        if not np.all(np.isfinite(raw)):
            return [Ignored(index, REASON_NORMALIZER)]
        was_ready = self.normalizer.ready
        value = self.normalizer.update(raw)
        if not was_ready:
            self._warm.append((index, log_time))
            warm = self.normalizer.drain_warmup()
            if warm is None:
                return []
            events: list[Event] = []
            for (i, t), row in zip(self._warm, warm, strict=True):
                events.extend(self.detector.update(i, t, row))
            self._warm = []
            return [_declared_no_earlier(ev, index) for ev in events]
        assert value is not None
        return self.detector.update(index, log_time, value)

    def finish(self) -> list[Event]:
        """Flush the detector. A stream shorter than the warm-up is normalised on what was seen."""
        events: list[Event] = []
        warm = self.normalizer.drain_warmup(force=True) if self._warm else None
        if warm is not None:
            last = self._warm[-1][0]
            for (i, t), row in zip(self._warm, warm, strict=True):
                events.extend(self.detector.update(i, t, row))
            events = [_declared_no_earlier(ev, last) for ev in events]
        self._warm = []
        return events + self.detector.finish()

    def trace(self) -> dict[str, object]:
        """Return the detector's trace for the last frame it was fed."""
        return self.detector.trace()


def run_detector(
    detector: OnlineDetector,
    vectors: np.ndarray,
    log_times: Sequence[int] | np.ndarray | None = None,
) -> EventLog:
    """Run an online detector over a whole sequence (offline use is exactly this).

    Parameters
    ----------
    detector : OnlineDetector
        A fresh detector (or a :class:`NormalizedDetector`).
    vectors : (N, D) float
        One descriptor per frame.
    log_times : (N,) int, optional
        Log times, ns; default the frame index.

    Returns
    -------
    EventLog
        Everything ``update`` and ``finish`` returned, in order (a run of ignored frames held
        as one range).

    Raises
    ------
    DetectorError
        ``vectors`` is not ``(N, D)``, or ``log_times`` does not hold one time per vector.
    """
    array = np.asarray(vectors)
    if array.ndim != 2:
        raise DetectorError(f"vectors must be (N, D): one descriptor per frame, got shape "
                            f"{array.shape}")
    times = np.arange(array.shape[0]) if log_times is None else np.asarray(log_times)
    if times.shape != (array.shape[0],):
        raise DetectorError(f"log_times must hold one time per vector ({array.shape[0]}), got "
                            f"shape {times.shape}")
    events = EventLog()
    for i in range(array.shape[0]):
        events.extend(detector.update(i, int(times[i]), array[i]))
    events.extend(detector.finish())
    return events
