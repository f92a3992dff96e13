"""Whole-array form of :class:`~topolog.detectors.bubble.BubblePlaceDetector`.

:func:`bubble_events` returns exactly the events the online detector returns when it is fed the
same rows one by one (``update`` for each row, then ``finish``). The costly part of the online
detector, one chi-square distance per frame with numpy's per-call overhead on 700 values, becomes
one vectorised pass over consecutive rows (:func:`bubble_distances`, which does not depend on any
parameter and can be computed once per sweep); the informativeness check is one comparison of the
``(N, F)`` arrays; the temporal windows are the detector's own
:class:`~topolog.detectors.coherency.CoherencyWindows` (:attr:`BubblePlaceDetector.windows`), fed
the informative frames. The online detector is used only through its public pieces: its settings,
:meth:`~BubblePlaceDetector.informativeness_limits`,
:meth:`~BubblePlaceDetector.uninformative_reason`, and
:meth:`~BubblePlaceDetector.resume_from` to hand the final state over.

The distances are :func:`~topolog.detectors.bubble.chi_square_rows`, the row-wise form of the
online detector's :func:`~topolog.detectors.bubble.chi_square_distance` (one definition, the same
floats), so the incoherence flags are the same.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from topolog.detectors.arrays.axes import frame_axes
from topolog.detectors.bubble import (
    REASON_NON_FINITE,
    BubbleDetectorState,
    BubblePlaceDetector,
    chi_square_rows,
)
from topolog.detectors.events import Event, Ignored
from topolog.errors import DetectorError


@dataclass(frozen=True)
class BubbleDistances:
    """Chi-square distances between consecutive finite rows of one descriptor sequence.

    Attributes
    ----------
    finite : (N,) bool
        Rows with only finite values.
    adjacent : (M - 1,) float64
        Unscaled chi-square distance between the ``j``-th and ``j + 1``-th finite rows
        (``M = finite.sum()``).
    """

    finite: np.ndarray
    adjacent: np.ndarray


def _as_rows(vectors: np.ndarray) -> np.ndarray:
    values = np.ascontiguousarray(vectors, dtype=np.float64)
    if values.ndim != 2:
        raise DetectorError(f"vectors must be an (N, D) array, got shape {values.shape}")
    return values


def bubble_distances(vectors: np.ndarray) -> BubbleDistances:
    """Precompute the consecutive-row chi-square distances for :func:`bubble_events`.

    Parameters
    ----------
    vectors : (N, D) float
        Bubble descriptors, one per frame.

    Returns
    -------
    BubbleDistances
    """
    values = _as_rows(vectors)
    finite = np.isfinite(values).all(axis=1)
    rows = values[finite]
    adjacent = chi_square_rows(rows[1:], rows[:-1]) if rows.shape[0] > 1 else np.zeros(0)
    return BubbleDistances(finite=finite, adjacent=adjacent)


def _uninformative(
    detector: BubblePlaceDetector,
    eta00: np.ndarray | None,
    variance: np.ndarray | None,
    n: int,
) -> np.ndarray:
    """``(N, F)`` bool: the features failing the informativeness check (none when unchecked)."""
    if eta00 is None and variance is None:
        return np.zeros((n, 0), dtype=bool)
    checked = [np.asarray(a, dtype=np.float64) for a in (eta00, variance) if a is not None]
    for array in checked:
        if array.ndim != 2 or array.shape[0] != n:
            raise DetectorError(
                f"eta00 and variance need one row per frame ({n}), got {array.shape}"
            )
    # Called only when there is a finite row: the online detector checks (and raises when its
    # limits cannot be applied) from its first finite row on.
    tau_1, tau_2 = detector.informativeness_limits(checked[0].shape[1])
    bad = np.zeros((n, tau_1.size), dtype=bool)
    if eta00 is not None:
        bad |= np.asarray(eta00, dtype=np.float64) < tau_1
    if variance is not None:
        bad |= np.asarray(variance, dtype=np.float64) < tau_2
    return bad


def bubble_events(
    detector: BubblePlaceDetector,
    vectors: np.ndarray,
    log_times: np.ndarray,
    indices: np.ndarray | None = None,
    *,
    eta00: np.ndarray | None = None,
    variance: np.ndarray | None = None,
    distances: BubbleDistances | None = None,
) -> list[Event]:
    """Run a bubble place detector over a whole sequence at once.

    Returns exactly the events the online detector returns for the same input, i.e. what
    ``[*detector.update(indices[i], log_times[i], vectors[i], eta00=eta00[i],
    variance=variance[i]) for i ..., *detector.finish()]`` returns, in order; tested by
    ``tests/detectors/arrays/test_match_online.py`` (hypothesis, and the fixtures' descriptors).

    Parameters
    ----------
    detector : BubblePlaceDetector
        A fresh, configured detector; it is used up by the run.
    vectors : (N, D) float
        Bubble descriptors.
    log_times : (N,) int64
        Log times, ns.
    indices : (N,) int64, optional
        Frame indices, strictly increasing; default ``0 .. N - 1``.
    eta00, variance : (N, F) float, optional
        Mean deformation and surface variance per feature, for the informativeness check.
    distances : BubbleDistances, optional
        :func:`bubble_distances` of the same ``vectors``, to skip the distance pass.

    Returns
    -------
    list of Event
        :class:`Ignored`, :class:`Transition` and :class:`PlaceStarted` events, in online order.
    """
    if not detector.fresh:
        raise DetectorError("bubble_events needs a fresh BubblePlaceDetector (never updated)")
    values = _as_rows(vectors)
    n = values.shape[0]
    times, idx = frame_axes(n, log_times, indices)
    if distances is None:
        distances = bubble_distances(values)
    elif distances.finite.shape != (n,):
        raise DetectorError("distances were computed for other vectors")
    finite = distances.finite
    failing = (
        _uninformative(detector, eta00, variance, n)
        if finite.any()
        else np.zeros((n, 0), dtype=bool)
    )
    informative = finite & ~failing.any(axis=1)
    rows = np.flatnonzero(informative)

    # Distance of each informative row to the previous informative one (0 for the first).
    distance = np.zeros(rows.size)
    chi = np.zeros(0)
    if rows.size > 1:
        rank = np.cumsum(finite) - 1  # position among the finite rows
        gap = rank[rows[1:]] - rank[rows[:-1]]
        near = gap == 1  # no uninformative finite row between: the precomputed pair
        pairs = distances.adjacent[rank[rows[:-1]][near]]
        far = np.flatnonzero(~near)
        chi = np.empty(rows.size - 1)
        chi[near] = pairs
        if far.size:
            chi[far] = chi_square_rows(values[rows[1:][far]], values[rows[:-1][far]])
        distance[1:] = _scaled(detector, chi)
    incoherent = distance > detector.tau_3

    events: list[Event] = []
    windows = detector.windows
    ignored_rows = np.flatnonzero(~informative).tolist()
    j = 0  # ignored rows before the current row have had their events

    def ignored_before(row: int) -> None:
        nonlocal j
        while j < len(ignored_rows) and ignored_rows[j] < row:
            events.append(_ignored(detector, ignored_rows[j], idx, finite, failing))
            j += 1

    # Positions (among informative rows) of the next incoherent frame, for skipping coherent runs.
    next_incoherent = np.r_[np.flatnonzero(incoherent), rows.size]
    flags, row_list = incoherent.tolist(), rows.tolist()
    k = 0
    while k < rows.size:
        if not flags[k] and windows.settled:
            # A coherent frame, no window open, the place already started: CoherencyWindows
            # only counts it into the place and returns nothing. Count the whole coherent run.
            stop = int(next_incoherent[np.searchsorted(next_incoherent, k)])
            windows.count_coherent(int(idx[row_list[stop - 1]]), stop - k)
            k = stop
            continue
        row = row_list[k]
        ignored_before(row)
        events.extend(windows.update(int(idx[row]), flags[k], int(times[row])))
        k += 1
    ignored_before(n)
    events.extend(detector.finish())
    # Leave the detector where the online run leaves it.
    detector.resume_from(
        BubbleDetectorState(
            last_index=int(idx[-1]) if n else None,
            previous=values[rows[-1]].copy() if rows.size else None,
            recent=tuple(chi[-detector.history :].tolist()) if detector.relative else (),
        )
    )
    return events


def _scaled(detector: BubblePlaceDetector, chi: np.ndarray) -> np.ndarray:
    """``detector.scaled`` over a whole sequence of raw distances (the same floats).

    Parameters
    ----------
    chi : (P,) float64
        Raw distance of each informative frame after the first to its predecessor.

    Returns
    -------
    (P,) float64
    """
    if not detector.relative:
        return detector.distance_scale * chi
    history, least = detector.history, detector.min_history
    out = np.zeros(chi.size)
    # medians[k]: median of the raw distances before k, the last `history` of them.
    medians = np.full(chi.size, np.nan)
    for k in range(least, min(history, chi.size)):
        medians[k] = np.median(chi[:k])
    if chi.size > history:
        windows = np.lib.stride_tricks.sliding_window_view(chi[:-1], history)
        medians[history:] = np.median(windows, axis=1)
    known = ~np.isnan(medians)
    positive = known & (medians > 0)
    out[positive] = chi[positive] / medians[positive]
    zero_scale = known & (medians == 0) & (chi > 0)
    out[zero_scale] = np.inf
    return out


def _ignored(
    detector: BubblePlaceDetector,
    row: int,
    idx: np.ndarray,
    finite: np.ndarray,
    failing: np.ndarray,
) -> Ignored:
    """Return the online detector's :class:`Ignored` for a non-finite or uninformative row."""
    if not finite[row]:
        return Ignored(int(idx[row]), REASON_NON_FINITE)
    features = np.flatnonzero(failing[row]).tolist()
    return Ignored(int(idx[row]), detector.uninformative_reason(features))
