"""Kalman / Neyman-Pearson change points (Chapoulie, Rives, Filliat, IROS 2012)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.detectors import (
    CausalNormalizer,
    ChangePoint,
    Ignored,
    KalmanChangeDetector,
    NormalizedDetector,
    OfflineNormalizer,
    run_detector,
)
from topolog.detectors.kalman import step_peak_delay
from topolog.errors import DetectorError

BANDS = ("high",) * 6 + ("medium",) * 6 + ("low",) * 6


def detector(**options: object) -> KalmanChangeDetector:
    settings_: dict[str, object] = {"bands": BANDS, "nu": 1.4}
    settings_.update(options)
    return KalmanChangeDetector(**settings_)  # type: ignore[arg-type]


def steps(n: int, at: list[int], dims: list[range], amplitude: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 0.3, (n, 18))
    for position, d in zip(at, dims, strict=True):
        x[position:, d] += amplitude
    return x


def change_points(events: list) -> list[ChangePoint]:
    return [e for e in events if isinstance(e, ChangePoint)]


def test_one_clean_step_gives_one_change_at_the_step() -> None:
    events = run_detector(detector(), steps(200, [100], [range(8)], 3.0))
    (cp,) = change_points(events)
    assert abs(cp.index - 100) <= 2
    assert set(cp.dimensions) <= set(range(8)) and len(cp.dimensions) >= 6
    # Declared after the change (the alarm comes late, the estimate is of the instant itself).
    assert cp.declared_at > cp.index and cp.delay == cp.declared_at - cp.index
    assert cp.score > 1.4
    assert cp.log_time == cp.index  # default log times are the frame indices


def test_too_few_dimensions_is_no_change() -> None:
    assert change_points(run_detector(detector(), steps(200, [100], [range(5)], 3.0))) == []
    five = detector(min_dimensions=5)
    assert len(change_points(run_detector(five, steps(200, [100], [range(5)], 3.0)))) == 1


def test_dimensions_must_agree_in_time() -> None:
    x = steps(240, [100, 140], [range(0, 4), range(4, 8)], 3.0)
    assert change_points(run_detector(detector(), x)) == []
    found = change_points(run_detector(detector(min_dimensions=4), x))
    assert [abs(c.index - t) <= 2 for c, t in zip(found, [100, 140], strict=True)] == [True, True]


def test_change_points_are_at_least_half_a_window_apart() -> None:
    # Two groups of dimensions changing 6 frames apart (closer than half a window) are one change.
    x = steps(240, [100, 106], [range(0, 8), range(8, 16)], 3.0)
    found = change_points(run_detector(detector(), x))
    assert len(found) == 1
    assert 98 <= found[0].index <= 108


def test_two_separate_steps_are_two_changes_with_log_times() -> None:
    x = steps(300, [100, 200], [range(0, 9), range(9, 18)], 3.0)
    times = 1_000_000_000 + 100_000_000 * np.arange(300)
    found = change_points(run_detector(detector(), x, times))
    assert [c.index for c in found] == pytest.approx([100, 200], abs=2)
    assert [c.log_time for c in found] == [int(times[c.index]) for c in found]


def test_frame_indices_with_gaps_are_reported_as_given() -> None:
    x = steps(200, [100], [range(8)], 3.0)
    d = detector()
    events = []
    for i in range(200):
        events += d.update(3 * i, i, x[i])
    events += d.finish()
    (cp,) = change_points(events)
    assert cp.index % 3 == 0 and abs(cp.index // 3 - 100) <= 2


def test_overlapping_steps_are_found_at_their_frames_in_their_dimensions() -> None:
    # Three steps in overlapping groups of dimensions: each change is found at its frame, in the
    # dimensions that changed, stamped with that frame's log time and declared within a window.
    at, dims = [90, 180, 300], [range(0, 8), range(6, 14), range(10, 18)]
    x = steps(400, at, dims, 2.5, seed=3)
    events = run_detector(detector(), x, 10 * np.arange(400))
    found = change_points(events)
    assert len(found) == len(events) == 3  # nothing but the three changes
    for cp, frame, changed in zip(found, at, dims, strict=True):
        assert abs(cp.index - frame) <= 2
        assert cp.log_time == 10 * cp.index
        assert set(cp.dimensions) <= set(changed) and len(cp.dimensions) >= 6
        assert 0 < cp.declared_at - cp.index <= 20


def test_causal_pipeline_finds_a_change_inside_the_warm_up_and_declares_it_after() -> None:
    rng = np.random.default_rng(5)
    raw = np.exp(steps(300, [30, 150], [range(0, 9), range(9, 18)], 2.0) + rng.normal(0, 0.01))
    events = run_detector(NormalizedDetector(detector(), CausalNormalizer(warmup=40)), raw)
    first, second = change_points(events)
    # The change at 30 lies inside the 40-frame warm-up: the replayed warm-up finds it, but it
    # cannot be declared before the warm-up ended (frame 39).
    assert abs(first.index - 30) <= 2 and first.declared_at >= 39
    assert set(first.dimensions) <= set(range(9))
    # After the warm-up the normaliser runs causally and the detector as without it.
    assert abs(second.index - 150) <= 2 and 0 < second.declared_at - second.index <= 20
    assert set(second.dimensions) <= set(range(9, 18))


def test_offline_normalized_run_finds_changes_in_raw_gist_like_values() -> None:
    raw = np.exp(steps(300, [100, 200], [range(0, 9), range(9, 18)], 2.0))
    x = OfflineNormalizer().fit_transform(raw * 1e-3)
    found = change_points(run_detector(detector(), x))
    assert [c.index for c in found] == pytest.approx([100, 200], abs=2)


def test_non_finite_vector_is_skipped_not_fatal() -> None:
    x = steps(200, [100], [range(8)], 3.0)
    x[50, 3] = np.nan
    events = run_detector(detector(), x)
    assert Ignored(50, "non-finite descriptor") in events
    assert len(change_points(events)) == 1


def test_trace_refers_to_the_frame_just_updated() -> None:
    d = detector()
    x = steps(60, [30], [range(8)], 3.0)
    lowest = 0.0
    for i in range(60):
        d.update(i, i, x[i])
        trace = d.trace()
        assert trace["index"] == i
        assert trace["ready"] == (i >= 19)
        assert len(trace["k"]) == 18 and len(trace["abs_k_peak"]) == 18  # type: ignore[arg-type]
        assert trace["threshold"] == 1.4
        assert trace["instant_index"] <= i  # type: ignore[operator]
        lowest = min(lowest, *trace["k"][:8])  # type: ignore[index]
    # k = mu_0 - mu_1 is negative for an upward step and peaks near the amplitude.
    assert -3.0 < lowest < -1.5


def test_step_peak_delay_is_half_a_window_plus_the_filter_lag() -> None:
    q = np.full(3, 0.04)
    r = np.array([0.001, 5.76 / 10, 100.0])
    delay = step_peak_delay(20, q, r)
    assert delay[0] == 9  # a filter that trusts its measurement peaks with the raw half-means
    assert delay[0] < delay[1] < delay[2]


def test_bad_parameters_and_inputs() -> None:
    with pytest.raises(DetectorError):
        KalmanChangeDetector(window=7)
    with pytest.raises(DetectorError):
        KalmanChangeDetector(nu=0)
    with pytest.raises(DetectorError, match="bands"):
        KalmanChangeDetector(bands=BANDS).update(0, 0, np.zeros(5))
    with pytest.raises(DetectorError, match="no bands"):  # the default std is per band
        KalmanChangeDetector().update(0, 0, np.zeros(18))
    with pytest.raises(DetectorError, match="band"):
        KalmanChangeDetector(bands=("odd",) * 3, min_dimensions=2).update(0, 0, np.zeros(3))
    # more agreeing dimensions than the descriptor has: no change point could ever be declared
    with pytest.raises(DetectorError, match=r"min_dimensions \(19\) must be at most the 18"):
        KalmanChangeDetector(bands=BANDS, min_dimensions=19)
    # a window whose set-up cost (a step simulated over 14 windows) dwarfs any log
    with pytest.raises(DetectorError, match="from 4 to 1000"):
        KalmanChangeDetector(window=1_000_000)
    with pytest.raises(DetectorError, match="hold"):
        KalmanChangeDetector(hold=10**9)
    d = KalmanChangeDetector(measurement_std=3.0)
    d.update(0, 0, np.zeros(4))
    with pytest.raises(DetectorError):
        d.update(1, 0, np.zeros(5))
    with pytest.raises(DetectorError):
        d.update(1, 0, np.zeros(4)) and d.update(1, 0, np.zeros(4))


def test_high_dimensional_vectors() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(0, 0.3, (120, 700))
    x[60:, :50] += 3.0
    found = change_points(run_detector(KalmanChangeDetector(measurement_std=3.2, nu=1.4), x))
    assert len(found) == 1 and abs(found[0].index - 60) <= 2


@settings(max_examples=25, deadline=None)
@given(st.floats(-1e3, 1e3), st.integers(1, 30), st.integers(0, 150))
def test_constant_signal_never_changes(value: float, dim: int, n: int) -> None:
    x = np.full((n, dim), value)
    d = KalmanChangeDetector(measurement_std=3.0, nu=0.35, min_dimensions=1)
    assert change_points(run_detector(d, x)) == []


@settings(max_examples=25, deadline=None)
@given(
    st.integers(40, 160),
    st.integers(6, 18),
    st.floats(3.0, 20.0),
    st.sampled_from([-1.0, 1.0]),
    st.integers(0, 2**16),
)
def test_one_clean_step_in_enough_dimensions_is_exactly_one_change(
    at: int, n_dims: int, amplitude: float, sign: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 0.1, (220, 18))
    dims = rng.choice(18, n_dims, replace=False)
    x[at:, dims] += sign * amplitude
    (cp,) = change_points(run_detector(detector(), x))
    assert abs(cp.index - at) <= 2
    assert set(cp.dimensions) <= set(dims.tolist())
