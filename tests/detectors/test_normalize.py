"""Offline and causal normalisation of descriptors before change detection."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from topolog.detectors import CausalNormalizer, OfflineNormalizer
from topolog.errors import DetectorError


def positive(n: int, d: int, seed: int = 0) -> np.ndarray:
    return np.exp(np.random.default_rng(seed).normal(0.0, 1.0, (n, d)))


def test_offline_output_has_zero_median_and_unit_robust_scale() -> None:
    z = OfflineNormalizer().fit_transform(positive(501, 6) * np.arange(1, 7))
    assert np.allclose(np.median(z, axis=0), 0.0, atol=1e-12)
    assert np.allclose(1.4826 * np.median(np.abs(z), axis=0), 1.0)


@settings(max_examples=30, deadline=None)
@given(hnp.arrays(np.float64, 5, elements=st.floats(1e-3, 1e3)), st.integers(0, 100))
def test_offline_is_invariant_to_the_descriptor_scale(gains: np.ndarray, seed: int) -> None:
    x = positive(80, 5, seed)
    assert np.allclose(
        OfflineNormalizer().fit_transform(x * gains), OfflineNormalizer().fit_transform(x)
    )


def test_offline_refuses_bad_input() -> None:
    with pytest.raises(DetectorError, match="log=False"):
        OfflineNormalizer().fit(-positive(10, 3))
    with pytest.raises(DetectorError, match="before fit"):
        OfflineNormalizer().transform(positive(10, 3))
    with pytest.raises(DetectorError, match="shape"):
        OfflineNormalizer().fit(np.zeros((0, 3)))
    with pytest.raises(DetectorError, match="values"):
        OfflineNormalizer().fit(positive(10, 3)).transform(positive(10, 4))
    # Without the log, signed values are fine.
    z = OfflineNormalizer(log=False).fit_transform(-positive(11, 3))
    assert np.allclose(np.median(z, axis=0), 0.0)


def test_constant_dimension_does_not_divide_by_zero() -> None:
    x = positive(50, 3)
    x[:, 1] = 2.0
    z = OfflineNormalizer().fit_transform(x)
    assert np.all(np.isfinite(z)) and np.all(z[:, 1] == 0.0)


def test_causal_warm_up_then_vectors_and_warm_up_frames_once() -> None:
    x = positive(100, 4)
    norm = CausalNormalizer(warmup=10, history=32)
    out = [norm.update(row) for row in x]
    assert all(o is None for o in out[:10]) and all(o is not None for o in out[10:])
    warm = norm.drain_warmup()
    assert warm is not None and warm.shape == (10, 4)
    assert norm.drain_warmup() is None
    expected = OfflineNormalizer().fit_transform(x[:10])
    assert np.allclose(warm, expected)


def test_causal_statistics_converge_to_offline_with_bounded_memory() -> None:
    x = positive(5000, 3, seed=4)
    norm = CausalNormalizer(warmup=20, history=256)
    for row in x:
        norm.update(row)
    offline = OfflineNormalizer().fit(x)
    stats = norm.statistics
    assert stats is not None
    assert np.allclose(stats[0], offline.center, atol=0.3)  # 256 samples: s.e. ~0.08
    assert np.allclose(stats[1], offline.scale, rtol=0.3)
    assert len(norm._kept) <= 256  # the history is thinned, not grown


def test_causal_uses_only_the_past() -> None:
    x = positive(60, 3)
    y = x.copy()
    y[40:] *= 50.0  # a different future
    a = CausalNormalizer(warmup=10)
    b = CausalNormalizer(warmup=10)
    for i in range(40):
        ra, rb = a.update(x[i]), b.update(y[i])
        if i < 10:
            assert ra is None and rb is None  # still warming up
        else:
            assert ra is not None and np.array_equal(ra, rb)


def test_causal_short_stream_and_non_finite() -> None:
    norm = CausalNormalizer(warmup=10)
    assert norm.drain_warmup() is None
    norm.update(np.array([1.0, np.nan]))
    for row in positive(3, 2):
        norm.update(row)
    warm = norm.drain_warmup(force=True)
    assert warm is not None and warm.shape == (3, 2)  # the NaN frame is not in the statistics
    with pytest.raises(DetectorError):
        CausalNormalizer(warmup=1)
    with pytest.raises(DetectorError):
        CausalNormalizer(warmup=50, history=10)
