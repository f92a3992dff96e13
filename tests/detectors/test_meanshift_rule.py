"""The pieces of the ``place`` rule on their own: the window thinning's mirror symmetry."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.detectors.meanshift_rule import _thin


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 120),
    cap=st.integers(1, 48),
    step=st.sampled_from([1, 2, 3]),
)
def test_thinned_windows_mirror_each_other(seed: int, n: int, cap: int, step: int) -> None:
    # Frames at mirrored times about a midpoint, on a grid where the evenly spaced offsets often
    # fall exactly halfway between two frames: the right window must pick the mirror images of
    # the left window's frames, or a reversed log would judge other frames (the tie rule).
    rng = np.random.default_rng(seed)
    half = np.sort(rng.choice(np.arange(1, 4 * n + 1), size=n, replace=False)) * step
    m2 = 10_000
    t2 = np.concatenate([m2 - half[::-1], m2 + half]).astype(np.int64)
    span2 = int(half[-1]) + int(rng.integers(0, 3)) * step
    left = _thin(0, n, t2, m2, -1, span2, cap)
    right = _thin(n, 2 * n, t2, m2, +1, span2, cap)
    assert left.size == right.size
    assert left.size == n if n <= cap else left.size <= cap
    assert np.all(np.diff(left) > 0) and np.all(np.diff(right) > 0)
    assert np.array_equal((2 * n - 1) - left[::-1], right)
