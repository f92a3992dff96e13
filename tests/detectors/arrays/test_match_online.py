"""Whole-array detectors: exactly the online detectors' events, on random and real descriptors."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.paths import FIXTURES
from topolog.detectors import (
    BubblePlaceDetector,
    CausalNormalizer,
    ChangePoint,
    Ignored,
    KalmanChangeDetector,
    NormalizedDetector,
    OfflineNormalizer,
    PlaceStarted,
    Transition,
    chi_square_distance,
)
from topolog.detectors.arrays.bubble import bubble_distances, bubble_events
from topolog.detectors.arrays.kalman import (
    RESUM_PERIOD,
    kalman_curves,
    kalman_events,
    kalman_events_with_traces,
)
from topolog.detectors.arrays.normalized import causal_feed, normalized_kalman_events
from topolog.errors import DetectorError

FIXTURE = FIXTURES / "office_pano.mcap"
BANDS = ("high",) * 6 + ("medium",) * 6 + ("low",) * 6
FEATURES = ("depth", "hue", "cart0", "cart1", "hyp0", "hyp1", "hyp2", "intensity")


def online_kalman(
    options: dict[str, Any], x: np.ndarray, times: np.ndarray, idx: np.ndarray
) -> tuple[list[Any], np.ndarray]:
    """Events of the online detector, and its k after every finite row (zeros before ready)."""
    detector = KalmanChangeDetector(**options)
    events: list[Any] = []
    ks = []
    for i in range(x.shape[0]):
        events += detector.update(int(idx[i]), int(times[i]), x[i])
        if np.isfinite(x[i]).all() and detector.trace()["ready"]:
            ks.append(detector.trace()["k"])
    events += detector.finish()
    return events, np.array(ks, dtype=np.float64).reshape(-1, x.shape[1])


def online_kalman_traces(
    options: dict[str, Any], x: np.ndarray, times: np.ndarray, idx: np.ndarray
) -> tuple[list[Any], list[dict[str, Any]]]:
    """Events of the online detector, and its trace after every row."""
    detector = KalmanChangeDetector(**options)
    events: list[Any] = []
    traces = []
    for i in range(x.shape[0]):
        events += detector.update(int(idx[i]), int(times[i]), x[i])
        traces.append(detector.trace())
    return events + detector.finish(), traces


def online_bubble(
    options: dict[str, Any],
    x: np.ndarray,
    times: np.ndarray,
    idx: np.ndarray,
    eta00: np.ndarray | None,
    variance: np.ndarray | None,
) -> list[Any]:
    detector = BubblePlaceDetector(**options)
    events: list[Any] = []
    for i in range(x.shape[0]):
        events += detector.update(
            int(idx[i]),
            int(times[i]),
            x[i],
            eta00=None if eta00 is None else eta00[i],
            variance=None if variance is None else variance[i],
        )
    return events + detector.finish()


def stepped_signal(
    rng: np.random.Generator, n: int, dim: int, steps: int, nan_rate: float, quantise: bool
) -> np.ndarray:
    """Noise with random steps in random dimensions, a ramp, and random non-finite rows."""
    x = rng.normal(0.0, 0.4, (n, dim))
    for _ in range(steps):
        at = int(rng.integers(0, max(n, 1)))
        dims = rng.choice(dim, int(rng.integers(1, dim + 1)), replace=False)
        x[at:, dims] += rng.normal(0.0, 2.5)
    if n > 40 and rng.random() < 0.5:
        # A clean ramp: |k| is then (nearly) flat, so exact ties decide where the peak is.
        a = int(rng.integers(0, n - 30))
        x[a : a + 30] = np.arange(30)[:, None] * 0.25
    if quantise:
        x = np.round(x * 4.0) / 4.0  # many exactly equal sums and |k| values
    bad = rng.random(n) < nan_rate
    x[bad] = np.where(rng.random((int(bad.sum()), 1)) < 0.5, np.nan, np.inf)
    return x


def frame_indices(rng: np.random.Generator, n: int, gaps: bool) -> np.ndarray:
    step = rng.integers(1, 4, n) if gaps else np.ones(n, dtype=np.int64)
    return np.cumsum(step).astype(np.int64) - 1


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 320),
    dim=st.integers(1, 18),
    banded=st.booleans(),
    window=st.integers(2, 16).map(lambda h: 2 * h),
    nu=st.floats(0.05, 2.5),
    process_std=st.floats(0.05, 1.0),
    min_dimensions=st.integers(1, 8),
    agreement=st.integers(0, 15),
    hold=st.integers(1, 25),
    steps=st.integers(0, 6),
    nan_rate=st.sampled_from([0.0, 0.02, 0.15]),
    quantise=st.booleans(),
    gaps=st.booleans(),
)
def test_kalman_batch_equals_online(
    seed: int,
    n: int,
    dim: int,
    banded: bool,
    window: int,
    nu: float,
    process_std: float,
    min_dimensions: int,
    agreement: int,
    hold: int,
    steps: int,
    nan_rate: float,
    quantise: bool,
    gaps: bool,
) -> None:
    rng = np.random.default_rng(seed)
    if banded:
        dim = 18
    x = stepped_signal(rng, n, dim, steps, nan_rate, quantise)
    idx = frame_indices(rng, n, gaps)
    times = 1_000 + idx * 100_000_000
    options: dict[str, Any] = {
        "window": window,
        "nu": nu,
        "process_std": process_std,
        "min_dimensions": min_dimensions,
        "agreement": agreement,
        "hold": hold,
    }
    if banded:
        options["bands"] = BANDS
    else:
        options["measurement_std"] = float(rng.uniform(0.5, 4.0))
    expected, k = online_kalman(options, x, times, idx)
    assert kalman_events(KalmanChangeDetector(**options), x, times, idx) == expected
    curves = kalman_curves(KalmanChangeDetector(**options), x)
    assert np.array_equal(curves.k, k)  # the filter itself, bit for bit
    events, traces = kalman_events_with_traces(KalmanChangeDetector(**options), x, times, idx)
    assert (events, list(traces)) == online_kalman_traces(options, x, times, idx)


def test_kalman_long_sequence_across_resums_and_reused_curves() -> None:
    rng = np.random.default_rng(7)
    n = 2 * RESUM_PERIOD + 300
    x = stepped_signal(rng, n, 18, steps=25, nan_rate=0.01, quantise=False)
    x[1500:1700] = np.round(x[1500:1700] * 2) / 2
    idx = np.arange(n, dtype=np.int64)
    curves = kalman_curves(KalmanChangeDetector(bands=BANDS), x)
    seen = set()
    for nu, hold, min_dimensions in [(0.35, 10, 6), (0.8, 3, 4), (1.5, 20, 2)]:
        options: dict[str, Any] = {
            "bands": BANDS,
            "nu": nu,
            "hold": hold,
            "min_dimensions": min_dimensions,
        }
        expected, k = online_kalman(options, x, idx, idx)
        assert np.array_equal(curves.k, k)
        got = kalman_events(KalmanChangeDetector(**options), x, idx, idx, curves=curves)
        assert got == expected
        changes = [e for e in got if isinstance(e, ChangePoint)]
        assert changes, "the steps give change points"
        seen.add(tuple(c.index for c in changes))
        assert sum(isinstance(e, Ignored) for e in got) == int((~np.isfinite(x).all(1)).sum())
    assert len(seen) == 3  # the settings really differ


def test_kalman_long_excursion_dated_beyond_the_remembered_frames() -> None:
    # A step, then a ramp that keeps |k| above nu for 400 frames with an early peak and a hold
    # longer than the excursion: the vote is declared long after the frames the online detector
    # still remembers, and the batch form must date it the same way.
    n = 600
    x = np.zeros((n, 8))
    x[100:] = 5.0
    x[100:500] += (0.05 * np.arange(400))[:, None]
    x[500:] += 20.0
    x += np.random.default_rng(0).normal(0.0, 0.001, (n, 8))
    options: dict[str, Any] = {"window": 4, "measurement_std": 1.0, "nu": 0.05, "hold": 1000}
    idx = np.arange(n)
    expected, _ = online_kalman(options, x, idx, idx)
    got = kalman_events(KalmanChangeDetector(**options), x, idx)
    assert got == expected
    (change,) = [e for e in got if isinstance(e, ChangePoint)]
    assert change.declared_at - change.index > 4 * 4


def test_kalman_edge_cases() -> None:
    options: dict[str, Any] = {"measurement_std": 1.0, "nu": 0.3}
    for x in (np.zeros((0, 4)), np.full((30, 4), np.nan), np.ones((7, 4))):
        idx = np.arange(x.shape[0])
        expected, _ = online_kalman(options, x, idx, idx)
        assert kalman_events(KalmanChangeDetector(**options), x, idx) == expected
    x = np.r_[np.zeros((60, 8)), np.full((60, 8), 5.0)]
    used = KalmanChangeDetector(**options)
    events = kalman_events(used, x, np.arange(120))
    assert [e.index for e in events if isinstance(e, ChangePoint)]
    with pytest.raises(DetectorError, match="fresh"):
        kalman_events(used, x, np.arange(120))
    online = KalmanChangeDetector(**options)
    online.update(5, 0, x[0])
    with pytest.raises(DetectorError) as raised_online:
        online.update(5, 0, x[1])
    with pytest.raises(DetectorError) as raised:
        kalman_events(KalmanChangeDetector(**options), x[:3], np.zeros(3), np.array([4, 5, 5]))
    assert str(raised.value) == str(raised_online.value)
    other = kalman_curves(KalmanChangeDetector(measurement_std=1.0, window=10), x)
    with pytest.raises(DetectorError, match="curves"):
        kalman_events(KalmanChangeDetector(**options), x, np.arange(120), curves=other)
    with pytest.raises(DetectorError, match="one value per row"):
        kalman_events(KalmanChangeDetector(**options), x, np.arange(3))


def bubble_signal(
    rng: np.random.Generator, n: int, dim: int, nan_rate: float, signed: bool
) -> np.ndarray:
    """Descriptors that jump between random levels, with zeros (0/0 terms) and bad rows."""
    levels = rng.random((n + 1, dim))
    place = np.cumsum(rng.random(n) < 0.08)
    x = levels[place] + 0.02 * rng.random((n, dim))
    x[:, rng.random(dim) < 0.2] = 0.0
    if signed:
        x -= 0.5
    bad = rng.random(n) < nan_rate
    x[bad] = np.nan
    return x


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 300),
    dim=st.integers(1, 40),
    tau_3=st.floats(0.5, 5000.0),
    tau_n=st.integers(0, 6),
    tau_w=st.integers(0, 6),
    tau_p=st.integers(1, 6),
    checks=st.sampled_from(["none", "default", "float", "mapping", "sequence"]),
    nan_rate=st.sampled_from([0.0, 0.03, 0.2]),
    signed=st.booleans(),
    gaps=st.booleans(),
    scale=st.sampled_from(["relative", "fixed"]),
    history=st.integers(1, 60),
    least=st.integers(1, 60),
)
def test_bubble_batch_equals_online(
    seed: int,
    n: int,
    dim: int,
    tau_3: float,
    tau_n: int,
    tau_w: int,
    tau_p: int,
    checks: str,
    nan_rate: float,
    signed: bool,
    gaps: bool,
    scale: str,
    history: int,
    least: int,
) -> None:
    rng = np.random.default_rng(seed)
    x = bubble_signal(rng, n, dim, nan_rate, signed)
    idx = frame_indices(rng, n, gaps)
    times = idx * 33_000_000
    options: dict[str, Any] = {"tau_3": tau_3, "tau_n": tau_n, "tau_w": tau_w, "tau_p": tau_p}
    options["feature_names"] = FEATURES
    if scale == "fixed":
        options["distance_scale"] = 1e4
    else:  # relative distances are around 1: thresholds of a few
        options.update(tau_3=tau_3 / 500.0, history=history, min_history=min(least, history))
    eta00: np.ndarray | None = rng.random((n, 8)) * 0.02
    variance: np.ndarray | None = rng.random((n, 8)) * 0.002
    if checks == "none":
        eta00 = variance = None
    elif checks == "float":
        options.update(tau_1=0.002, tau_2=None)
    elif checks == "mapping":
        options.update(tau_1={"intensity": 0.003, "depth": 0.001}, tau_2={"hue": 0.0002})
    elif checks == "sequence":
        options.update(tau_1=list(rng.random(8) * 0.004), tau_2=list(rng.random(8) * 0.0004))
    expected = online_bubble(options, x, times, idx, eta00, variance)
    got = bubble_events(
        BubblePlaceDetector(**options), x, times, idx, eta00=eta00, variance=variance
    )
    assert got == expected
    again = bubble_events(
        BubblePlaceDetector(**options),
        x,
        times,
        idx,
        eta00=eta00,
        variance=variance,
        distances=bubble_distances(x),
    )
    assert again == expected


def test_bubble_distances_are_the_online_distances_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    x = rng.random((400, 700))
    x[::7, ::3] = 0.0
    x[5] = np.nan
    pairs = bubble_distances(x)
    finite = x[np.isfinite(x).all(1)]
    online = np.array(
        [chi_square_distance(finite[i + 1], finite[i]) for i in range(len(finite) - 1)]
    )
    assert np.array_equal(pairs.adjacent, online)
    assert pairs.finite.sum() == 399


@pytest.mark.parametrize("scale", [{}, {"distance_scale": 1e4}])
def test_bubble_batch_leaves_the_detector_where_the_online_run_does(scale: dict[str, Any]) -> None:
    rng = np.random.default_rng(11)
    x = bubble_signal(rng, 150, 12, 0.05, signed=False)
    x[-1] = np.nan  # the last informative row is not the last row
    options: dict[str, Any] = {"tau_3": 3.0, "history": 20, **scale}
    online, batch = BubblePlaceDetector(**options), BubblePlaceDetector(**options)
    for i in range(x.shape[0]):
        online.update(i, i, x[i])
    online.finish()
    assert batch.fresh
    bubble_events(batch, x, np.arange(x.shape[0]))
    a, b = online.state(), batch.state()
    assert not batch.fresh and a.last_index == b.last_index == 149
    assert a.recent == b.recent and len(a.recent) == (20 if not scale else 0)
    assert a.previous is not None and b.previous is not None
    assert np.array_equal(a.previous, b.previous)


def test_bubble_edge_cases() -> None:
    x = np.r_[np.ones((20, 5)), np.full((20, 5), 3.0)]
    used = BubblePlaceDetector(tau_3=10.0)
    events = bubble_events(used, x, np.arange(40))
    assert any(isinstance(e, PlaceStarted) for e in events)
    with pytest.raises(DetectorError, match="fresh"):
        bubble_events(used, x, np.arange(40))
    with pytest.raises(DetectorError, match="must increase"):
        bubble_events(BubblePlaceDetector(), x[:2], np.zeros(2), np.array([3, 1]))
    with pytest.raises(DetectorError, match="other vectors"):
        bubble_events(BubblePlaceDetector(), x, np.arange(40), distances=bubble_distances(x[:5]))
    with pytest.raises(DetectorError, match="one row per frame"):
        bubble_events(BubblePlaceDetector(), x, np.arange(40), eta00=np.ones((3, 8)))
    for rows in (np.zeros((0, 5)), np.full((4, 5), np.nan)):
        t = np.arange(rows.shape[0])
        assert bubble_events(BubblePlaceDetector(), rows, t) == online_bubble(
            {}, rows, t, t, None, None
        )


# -- the sim fixture's real descriptors
# -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def office() -> dict[str, np.ndarray]:
    """GIST and bubble descriptors of every frame of the office loop fixture."""
    from topolog.descriptors import BubbleSpace, PanoramicGist
    from topolog.recording import open_recording

    gist, bubble = PanoramicGist(), BubbleSpace()
    rows: dict[str, list[np.ndarray]] = {"gist": [], "bubble": [], "eta00": [], "variance": []}
    times = []
    with open_recording(FIXTURE) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        for frame in recording.frames(info.topic, depth="auto"):
            result = bubble.compute_result(frame.image, frame.depth, frame.camera)
            rows["gist"].append(gist.compute(frame.gray, camera=frame.camera))
            rows["bubble"].append(result.invariants)
            rows["eta00"].append(result.eta00)
            rows["variance"].append(result.variance)
            times.append(frame.log_time)
    arrays = {name: np.array(values) for name, values in rows.items()}
    arrays["log_times"] = np.array(times, dtype=np.int64)
    return arrays


@pytest.mark.parametrize(
    "options",
    [{}, {"window": 10, "nu": 0.45}, {"window": 8, "nu": 0.3, "min_dimensions": 4, "hold": 2}],
)
def test_kalman_batch_on_the_office_fixture(
    office: dict[str, np.ndarray], options: dict[str, Any]
) -> None:
    options = {"bands": BANDS, **options}  # the GIST bands, as the pipeline passes them
    z = OfflineNormalizer().fit_transform(office["gist"])  # the pipeline's offline scale
    z[17] = np.nan  # a corrupt frame in the middle
    times = office["log_times"]
    expected, _ = online_kalman(options, z, times, np.arange(len(times)))
    got = kalman_events(KalmanChangeDetector(**options), z, times)
    assert got == expected
    assert any(isinstance(e, ChangePoint) for e in got), "the office loop changes place"


@pytest.mark.parametrize(
    "options",
    [
        {"tau_3": 5.0, "tau_w": 1},  # the pipeline's defaults
        {"tau_3": 3.0, "tau_n": 2, "tau_w": 1, "tau_p": 3},
        {"tau_3": 0.3, "tau_w": 1, "distance_scale": 1e4},  # a fixed scale
    ],
)
def test_bubble_batch_on_the_office_fixture(
    office: dict[str, np.ndarray], options: dict[str, Any]
) -> None:
    options = {"feature_names": FEATURES, **options}  # as the pipeline passes them
    x, times = office["bubble"], office["log_times"]
    eta00, variance = office["eta00"].copy(), office["variance"].copy()
    eta00[40:43, -1] = 0.0  # a few frames with a flat intensity surface: uninformative
    idx = np.arange(len(times))
    expected = online_bubble(options, x, times, idx, eta00, variance)
    got = bubble_events(BubblePlaceDetector(**options), x, times, eta00=eta00, variance=variance)
    assert got == expected
    assert any(isinstance(e, Transition) for e in got), "the office loop has transitions"
    assert [e.index for e in got if isinstance(e, Ignored)][:3] == [40, 41, 42]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 260),
    warmup=st.integers(2, 60),
    history=st.integers(0, 80),
    window=st.integers(2, 8).map(lambda h: 2 * h),
    nu=st.floats(0.1, 2.0),
    hold=st.integers(1, 12),
    nan_rate=st.sampled_from([0.0, 0.05]),
)
def test_causal_normalized_kalman_batch_equals_online(
    seed: int,
    n: int,
    warmup: int,
    history: int,
    window: int,
    nu: float,
    hold: int,
    nan_rate: float,
) -> None:
    rng = np.random.default_rng(seed)
    x = np.exp(stepped_signal(rng, n, 18, 4, 0.0, False))  # positive, as GIST energies
    x[rng.random(n) < nan_rate] = np.nan
    idx = frame_indices(rng, n, True)
    times = idx * 50_000_000
    norm: dict[str, Any] = {"warmup": warmup, "history": warmup + history}
    options: dict[str, Any] = {"bands": BANDS, "window": window, "nu": nu, "hold": hold}
    pair = NormalizedDetector(KalmanChangeDetector(**options), CausalNormalizer(**norm))
    expected: list[Any] = []
    for i in range(n):
        expected += pair.update(int(idx[i]), int(times[i]), x[i])
    expected += pair.finish()
    feed = causal_feed(CausalNormalizer(**norm), x, times, idx)
    assert normalized_kalman_events(KalmanChangeDetector(**options), feed) == expected
