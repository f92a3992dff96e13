"""Online detectors: ``update(index, log_time, vector) -> list[Event]`` and ``finish()``.

* :class:`KalmanChangeDetector`: change points on GIST (Chapoulie, Rives, Filliat, IROS 2012).
* :class:`BubblePlaceDetector`: bubble-space places with reliability checks.
* :class:`MeanShiftPlaceDetector`: topolog's own place changes, a median shift on a reference
  scale with every duration in seconds (the ``place`` method).
* :class:`EventLog`: a detector's events, a run of ignored frames held as one range.
* :func:`coherency_places`: the pure temporal-window step of the bubble detector.
* :class:`OfflineNormalizer`, :class:`CausalNormalizer`: descriptor normalisation before detection;
  :class:`NormalizedDetector` couples a causal normaliser with a detector.
"""

from topolog.detectors.bubble import BubblePlaceDetector, chi_square_distance, chi_square_rows
from topolog.detectors.coherency import CoherencyResult, CoherencyWindows, coherency_places
from topolog.detectors.events import (
    ChangePoint,
    Event,
    EventLog,
    Ignored,
    PlaceStarted,
    Transition,
)
from topolog.detectors.kalman import NORMALIZED_NU, PAPER_NU, KalmanChangeDetector
from topolog.detectors.meanshift import MeanShiftPlaceDetector, reference_units
from topolog.detectors.normalize import CausalNormalizer, OfflineNormalizer
from topolog.detectors.stream import NormalizedDetector, OnlineDetector, run_detector

__all__ = [
    "NORMALIZED_NU",
    "PAPER_NU",
    "BubblePlaceDetector",
    "CausalNormalizer",
    "ChangePoint",
    "CoherencyResult",
    "CoherencyWindows",
    "Event",
    "EventLog",
    "Ignored",
    "KalmanChangeDetector",
    "MeanShiftPlaceDetector",
    "NormalizedDetector",
    "OfflineNormalizer",
    "OnlineDetector",
    "PlaceStarted",
    "Transition",
    "chi_square_distance",
    "chi_square_rows",
    "coherency_places",
    "reference_units",
    "run_detector",
]
