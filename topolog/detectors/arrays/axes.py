"""Checks shared by the whole-array detectors: one log time and one frame index per row."""

from __future__ import annotations

import numpy as np

from topolog.errors import DetectorError


def frame_axes(
    n: int, log_times: np.ndarray, indices: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Log times and frame indices of ``n`` rows, checked as the online detectors check them.

    Parameters
    ----------
    n : int
        Rows.
    log_times : (N,) int
        Log times, ns.
    indices : (N,) int or None
        Frame indices, strictly increasing; None means ``0 .. N - 1``.

    Returns
    -------
    times, idx : (N,) int64

    Raises
    ------
    DetectorError
        A length differs from ``n``, or an index does not increase (the online message).
    """
    times = np.asarray(log_times, dtype=np.int64).ravel()
    idx = np.arange(n, dtype=np.int64) if indices is None else np.asarray(indices, np.int64)
    if times.shape != (n,) or idx.shape != (n,):
        raise DetectorError(
            f"log_times and indices need one value per row ({n}), "
            f"got {times.shape[0]} and {idx.ravel().shape[0]}"
        )
    bad = np.flatnonzero(np.diff(idx) <= 0)
    if bad.size:
        i = int(bad[0])
        raise DetectorError(f"frame indices must increase: got {idx[i + 1]} after {idx[i]}")
    return times, idx
