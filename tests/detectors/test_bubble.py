"""Bubble-space place detection: informativeness, chi-square coherency, windows, plenitude."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from topolog.descriptors.bubble import FEATURE_NAMES
from topolog.detectors import (
    BubblePlaceDetector,
    Ignored,
    PlaceStarted,
    Transition,
    chi_square_distance,
    coherency_places,
    run_detector,
)
from topolog.errors import DetectorError

VECTORS = hnp.arrays(np.float64, 12, elements=st.floats(0.0, 100.0))


@given(VECTORS, VECTORS)
def test_chi_square_is_a_symmetric_non_negative_distance(a: np.ndarray, b: np.ndarray) -> None:
    d = chi_square_distance(a, b)
    assert d >= 0.0 and d == pytest.approx(chi_square_distance(b, a))
    assert chi_square_distance(a, a) == 0.0
    assert d <= a.sum() + b.sum() + 1e-9


def test_chi_square_known_value() -> None:
    assert chi_square_distance(np.array([1.0, 0.0]), np.array([0.0, 1.0])) == pytest.approx(2.0)
    assert chi_square_distance(np.array([3.0, 1.0]), np.array([1.0, 1.0])) == pytest.approx(1.0)


def places_signal(seed: int = 0) -> np.ndarray:
    """Two places of 20 frames with a 4-frame gradual transition between them."""
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(5, 10, 30), rng.uniform(5, 10, 30)
    mix = np.r_[np.zeros(20), np.linspace(0.2, 0.8, 4), np.ones(20)]
    return (1 - mix)[:, None] * a + mix[:, None] * b + rng.normal(0, 0.01, (44, 30))


def test_gradual_change_is_a_transition_between_two_places() -> None:
    detector = BubblePlaceDetector(tau_3=0.2, tau_n=2, tau_w=2, distance_scale=1.0)
    events = run_detector(detector, places_signal())
    (transition,) = [e for e in events if isinstance(e, Transition)]
    assert (transition.start, transition.end) == (20, 24)
    assert [e.index for e in events if isinstance(e, PlaceStarted)] == [0, 25]


def test_matches_the_pure_coherency_step() -> None:
    x = places_signal(1)
    x[8] *= 3.0  # one outlier: incoherent with 7 and 9 -> a short noise window
    detector = BubblePlaceDetector(tau_3=0.2, tau_n=2, tau_w=2, distance_scale=1.0)
    flags, events = [], []
    for i, row in enumerate(x):
        events += detector.update(i, i, row)
        flags.append(not detector.trace()["coherent"])
    events += detector.finish()
    pure = coherency_places(flags, 2, 2)
    assert [(e.start, e.end) for e in events if isinstance(e, Transition)] == pure.transitions
    assert sorted(e.index for e in events if isinstance(e, Ignored)) == pure.ignored == [8, 9]


def test_uninformative_frames_are_ignored_and_skipped_by_coherency() -> None:
    x = places_signal()
    detector = BubblePlaceDetector(
        tau_1={"depth": 0.5},
        tau_2={"intensity": 0.1},
        distance_scale=1.0,
        feature_names=["depth", "intensity"],
    )
    events = []
    for i, row in enumerate(x):
        eta00 = np.array([0.1 if i == 5 else 1.0, 1.0])
        variance = np.array([1.0, 0.0 if i == 6 else 1.0])
        row = row * (50 if i in (5, 6) else 1)  # garbage that must not reach the coherency test
        events += detector.update(i, i, row, eta00=eta00, variance=variance)
        if i == 7:
            # Frame 7 is compared with frame 4, the last informative one: coherent.
            assert detector.trace()["coherent"] and detector.trace()["distance"] < 0.2
    events += detector.finish()
    assert Ignored(5, "uninformative:depth") in events
    assert Ignored(6, "uninformative:intensity") in events


def test_default_check_ignores_a_black_frame_of_the_bubble_descriptor() -> None:
    detector = BubblePlaceDetector(feature_names=FEATURE_NAMES)  # as the pipeline passes them
    eta = np.full(8, 0.01)
    var = np.full(8, 0.005)
    assert detector.update(0, 0, np.ones(3), eta00=eta, variance=var) != []  # a place starts
    black_eta = eta.copy()
    black_eta[-1] = 0.0  # intensity is the last of FEATURE_NAMES
    assert detector.update(1, 0, np.ones(3), eta00=black_eta, variance=var) == [
        Ignored(1, "uninformative:intensity")
    ]
    # The default thresholds name features: without names the detector cannot apply them.
    with pytest.raises(DetectorError, match="feature_names"):
        BubblePlaceDetector().update(0, 0, np.ones(3), eta00=eta, variance=var)


def test_per_feature_thresholds_as_sequences_and_errors() -> None:
    detector = BubblePlaceDetector(tau_1=[0.5, 0.5], tau_2=0.0)
    assert detector.update(0, 0, np.ones(4), eta00=np.array([1.0, 0.2]))[0] == Ignored(
        0, "uninformative:1"
    )
    with pytest.raises(DetectorError):
        BubblePlaceDetector(tau_1={"depth": 1.0}).update(0, 0, np.ones(3), eta00=np.ones(2))
    with pytest.raises(DetectorError):
        BubblePlaceDetector(tau_1=[1.0]).update(0, 0, np.ones(3), eta00=np.ones(2))
    with pytest.raises(DetectorError):
        BubblePlaceDetector(tau_3=0.0)
    d = BubblePlaceDetector()
    d.update(0, 0, np.ones(3))
    with pytest.raises(DetectorError):
        d.update(1, 0, np.ones(4))
    assert d.update(2, 0, np.full(3, np.nan)) == [Ignored(2, "non-finite descriptor")]


def test_distance_scale_maps_the_threshold() -> None:
    x = places_signal()
    plain = BubblePlaceDetector(tau_3=0.2, tau_n=2, tau_w=2, distance_scale=1.0)
    scaled = BubblePlaceDetector(tau_3=2.0, tau_n=2, tau_w=2, distance_scale=10.0)
    assert run_detector(plain, x) == run_detector(scaled, x)


@given(st.floats(0.1, 100.0), st.integers(1, 40))
def test_constant_descriptor_is_one_place(value: float, n: int) -> None:
    events = run_detector(BubblePlaceDetector(), np.full((n, 7), value))
    assert events == [PlaceStarted(0, 0, {"declared_at": 0})]


def _events(detector: BubblePlaceDetector, x: np.ndarray) -> list[object]:
    out: list[object] = []
    for i, row in enumerate(x):
        out += detector.update(i, i * 100, row)
    return out + detector.finish()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), factor=st.floats(1e-3, 1e3))
def test_relative_scale_does_not_depend_on_the_descriptor_scale(seed: int, factor: float) -> None:
    # A camera that sees more of the sphere has proportionally larger chi-square distances for the
    # same change of scene: the relative scale reads them the same way.
    rng = np.random.default_rng(seed)
    x = rng.random((120, 30)) * 0.01 + 1.0
    x[60:] += rng.random(30) * 0.5  # a change of place at frame 60
    a = _events(BubblePlaceDetector(tau_3=5.0, tau_w=0), x)
    b = _events(BubblePlaceDetector(tau_3=5.0, tau_w=0), x * factor)
    assert a == b


def test_relative_scale_flags_a_jump_and_waits_for_its_history() -> None:
    rng = np.random.default_rng(1)
    x = 1.0 + rng.random((80, 20)) * 0.01
    x[50:] += 0.3
    detector = BubblePlaceDetector(tau_3=5.0, tau_w=0, tau_n=1, min_history=10)
    flags = []
    for i, row in enumerate(x):
        detector.update(i, i, row)
        flags.append(not detector.trace()["coherent"])
    assert flags.index(True) == 50 and sum(flags) == 1
    early = BubblePlaceDetector(tau_3=5.0, min_history=10)
    early.update(0, 0, x[0])
    early.update(1, 1, x[0] + 5.0)  # a huge change before any history: not judged
    assert early.trace()["coherent"] and early.trace()["distance"] == 0.0
