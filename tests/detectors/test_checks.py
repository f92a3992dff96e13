"""Keyword parameters of the detectors and the graph: NaN, a float for a count, a wrong length.

NaN passed every check written as ``x <= 0`` and built a detector that never fired, without a
word; a float window or a mismatched time array failed deep inside the first update.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from topolog.detectors import BubblePlaceDetector, KalmanChangeDetector, run_detector
from topolog.errors import DetectorError
from topolog.places.graph import PlaceGraphBuilder

NAN = math.nan

BUILDERS: list[tuple[Callable[..., Any], dict[str, Any], str]] = [
    (KalmanChangeDetector, {"nu": NAN}, "nu must be a finite number > 0"),
    (KalmanChangeDetector, {"nu": math.inf}, "nu must be a finite number > 0"),
    (KalmanChangeDetector, {"agreement": NAN}, "agreement must be a whole number"),
    (KalmanChangeDetector, {"process_std": NAN}, "process_std must be a finite number > 0"),
    (KalmanChangeDetector, {"measurement_std": NAN}, "measurement_std must be a finite"),
    (KalmanChangeDetector, {"measurement_std": {"low": 1.0, "medium": -1.0, "high": 1.0}},
     "measurement_std must be a finite number > 0"),
    (KalmanChangeDetector, {"hold": NAN}, "hold must be a whole number"),
    (KalmanChangeDetector, {"window": 10.0}, "window must be an even number"),
    (KalmanChangeDetector, {"window": "10"}, "window must be an even number"),
    (KalmanChangeDetector, {"min_dimensions": 2.5}, "min_dimensions must be a whole number"),
    (BubblePlaceDetector, {"tau_3": NAN}, "tau_3 must be a finite number > 0"),
    (BubblePlaceDetector, {"distance_scale": NAN}, "distance_scale must be a finite number > 0"),
    (BubblePlaceDetector, {"tau_1": NAN}, "tau_1 must be a finite number >= 0"),
    (PlaceGraphBuilder, {"match_threshold": NAN}, "match_threshold must be a finite number"),
    (PlaceGraphBuilder, {"min_frames": 1.5}, "min_frames must be a whole number"),
]


@pytest.mark.parametrize(("build", "kwargs", "message"), BUILDERS,
                         ids=[f"{b.__name__}-{next(iter(k))}" for b, k, _ in BUILDERS])
def test_a_value_that_would_silently_disable_a_detector_is_refused(
    build: Callable[..., Any], kwargs: dict[str, Any], message: str
) -> None:
    with pytest.raises(DetectorError, match=message):
        build(**kwargs)


def test_the_defaults_and_whole_floats_where_floats_go_still_build() -> None:
    KalmanChangeDetector(nu=1, process_std=1)
    BubblePlaceDetector(tau_3=5, distance_scale=2)
    PlaceGraphBuilder(match_threshold=0)


def test_run_detector_refuses_times_that_do_not_match_the_vectors() -> None:
    vectors = np.zeros((10, 18))
    with pytest.raises(DetectorError, match=r"log_times must hold one time per vector \(10\)"):
        run_detector(KalmanChangeDetector(), vectors, np.arange(5))
    with pytest.raises(DetectorError, match="vectors must be"):
        run_detector(KalmanChangeDetector(), np.zeros(10))


def test_the_bubble_detector_refuses_an_update_after_finish() -> None:
    detector = BubblePlaceDetector()
    detector.update(0, 0, np.ones(8))
    detector.finish()
    assert detector.finish() == []
    with pytest.raises(DetectorError, match="update called after finish"):
        detector.update(1, 1, np.ones(8))
