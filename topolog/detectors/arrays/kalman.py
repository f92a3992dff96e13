"""Whole-array form of :class:`~topolog.detectors.kalman.KalmanChangeDetector`.

:func:`kalman_events` returns exactly the events the online detector returns when it is fed the
same rows one by one (``update`` for each row, then ``finish``): the same change points with the
same ``declared_at``, scores and dimensions, and one :class:`Ignored` per non-finite row;
:func:`kalman_events_with_traces` also gives the online detector's trace after every row. They
serve parameter sweeps and the offline run of ``annotate`` (after the last frame, when nothing
else runs beside it), where the online detector's many tiny numpy operations per frame
dominate. It uses the online detector only through its public interface (its settings,
:meth:`~topolog.detectors.kalman.KalmanChangeDetector.filter_setting` and
:meth:`~topolog.detectors.kalman.KalmanChangeDetector.vote_fusion`), and the rules both forms
share are in :mod:`topolog.detectors.kalman_rules`.

How it stays identical rather than merely close:

* The half-window sums are the online running sums, replayed with ``np.cumsum`` (a strictly
  sequential accumulation) in the same operation order, restarted from the exact re-sums the online
  detector makes every 1024 frames. Float round-off is therefore the same bit for bit.
* The Kalman gains do not depend on the data (identity transition): they are one recursion over
  time on ``(D,)`` arrays that stops as soon as the covariance reaches its fixed point. The state
  recursion ``x += g (z - x)`` is a short loop over time with every dimension at once, in the
  online operation order.
* The per-dimension excursion / peak / hold rule is vectorised over all dimensions and frames
  (running maxima on integer ranks, so ties break exactly as the online strict ``>`` does).
* The fusion of per-dimension votes is the online detector's own rule
  (:class:`~topolog.detectors.kalman_rules.VoteFusion`), called once per frame that has votes,
  dating change instants by the same memory rule (the frames the online detector still remembers
  at that frame).
* The traces read those same arrays: a dimension's open peak is its excursion's running maximum
  until the peak is held, then that peak; the votes pending after a frame are those the fusion
  kept at its last call, less those cast more than a window before the frame (which the online
  fusion forgets at every frame); a non-finite row repeats the row before it.

The filter's curves (``k`` per frame) depend only on ``window``, ``process_std`` and
``measurement_std``; :func:`kalman_curves` computes them once so that a sweep over ``nu``,
``min_dimensions``, ``agreement`` or ``hold`` pays only for the peak rule and the fusion.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from topolog.detectors.arrays.axes import frame_axes
from topolog.detectors.events import Event
from topolog.detectors.kalman import FilterSetting, KalmanChangeDetector
from topolog.detectors.kalman_rules import Vote, non_finite, remembered
from topolog.errors import DetectorError

#: The online detector re-adds its half-window sums exactly every this many frames.
RESUM_PERIOD = 1024


@dataclass(frozen=True)
class KalmanCurves:
    """The filter's output for one descriptor sequence and one filter setting.

    Attributes
    ----------
    key : tuple
        ``(window, process variance, measurement variance)`` the curves were computed with.
    finite : (N,) bool
        Rows with only finite values (the others are ignored by the detector).
    k : (M - window + 1, D) float64
        ``mu_0 - mu_1`` at every internal position from the first full window on, where ``M`` is
        the number of finite rows (empty when ``M < window``).
    """

    key: tuple[int, bytes, bytes]
    finite: np.ndarray
    k: np.ndarray


def _check_fresh(detector: KalmanChangeDetector) -> None:
    if not detector.fresh:
        raise DetectorError("kalman_events needs a fresh KalmanChangeDetector (never updated)")


def _as_rows(vectors: np.ndarray) -> np.ndarray:
    values = np.asarray(vectors, dtype=np.float64)
    if values.ndim != 2:
        raise DetectorError(f"vectors must be an (N, D) array, got shape {values.shape}")
    if values.shape[0] and values.shape[1] == 0:
        raise DetectorError("empty descriptor vector")
    return values


def _half_sum_blocks(
    values: np.ndarray, window: int
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """Yield the online running half-window sums after each row, a block of rows at a time.

    Parameters
    ----------
    values : (M, D) float64
        Finite rows, in order.
    window : int

    Yields
    ------
    start : int
        The block's first row (blocks of :data:`RESUM_PERIOD` rows, the online re-sum period).
    sum0, sum1 : (B, D) float64
        The first- and second-half sums held by the online detector after each row of the block.
    """
    m, dim = values.shape
    half = window // 2
    # Rows before the first one are zeros, as the online buffer starts zeroed.
    padded = np.concatenate([np.zeros((window, dim)), values])
    start0 = np.zeros(dim)
    start1 = np.zeros(dim)
    for block in range(0, m, RESUM_PERIOD):
        stop = min(block + RESUM_PERIOD, m)
        mid = padded[window - half + block : window - half + stop]  # rows t - half
        old = padded[block:stop]  # rows t - window
        inc1 = values[block:stop] - mid  # online: sum1 += value - mid (value while t < half)
        # online: sum0 += mid, then sum0 -= old; interleaved so one cumsum replays both in order
        inc0 = np.empty((2 * (stop - block), dim))
        inc0[0::2] = mid
        inc0[1::2] = -old
        sum0 = np.cumsum(np.concatenate([start0[None], inc0]), axis=0)[2::2]
        sum1 = np.cumsum(np.concatenate([start1[None], inc1]), axis=0)[1:]
        if stop - block == RESUM_PERIOD:
            # online _resum(t): exact sums over the buffered window, same shapes and order
            t = stop - 1
            sum0[-1] = padded[t - window + 1 + window : t - half + 1 + window].sum(axis=0)
            sum1[-1] = padded[t - half + 1 + window : t + 1 + window].sum(axis=0)
        start0, start1 = sum0[-1], sum1[-1]
        yield block, sum0, sum1


def _gains(q: np.ndarray, r: np.ndarray, steps: int) -> np.ndarray:
    """Kalman gains of the online filter for its first ``steps`` updates.

    Parameters
    ----------
    q, r : (D,) float64
        Process and measurement variances.
    steps : int

    Returns
    -------
    (steps, D) float64
        Row ``j`` is the gain of the ``j``-th update after the filter's initialisation.
    """
    gains = np.empty((steps, q.size))
    p = r.copy()
    seen: dict[bytes, int] = {}
    for j in range(steps):
        state = p.tobytes()
        if state in seen:
            # The covariance came back to an earlier value (a fixed point, or a cycle in the last
            # bit): the gains repeat from there, bit for bit, with that period.
            first = seen[state]
            gains[j:] = np.resize(gains[first:j], (steps - j, q.size))  # repeats cyclically
            break
        seen[state] = j
        predicted = p + q
        gain = predicted / (predicted + r)
        gains[j] = gain
        p = (1.0 - gain) * predicted
    return gains


def _curves(values: np.ndarray, window: int, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``k`` at every ready position, as the online filter computes it.

    A block of rows at a time, so that the temporary arrays hold :data:`RESUM_PERIOD` rows.
    """
    m, dim = values.shape
    if m < window:
        return np.zeros((0, dim))
    half = window // 2
    first_ready = window - 1
    gains = _gains(q, r, m - first_ready - 1)
    k = np.empty((m - first_ready, dim))
    tmp = np.empty(2 * dim)
    subtract, multiply, add = np.subtract, np.multiply, np.add
    previous: np.ndarray | None = None
    for block, sum0, sum1 in _half_sum_blocks(values, window):
        skip = max(first_ready - block, 0)  # rows of the block before the first ready one
        if skip >= sum0.shape[0]:
            continue
        start = block + skip - first_ready  # ready position of the block's first ready row
        # State and measurement as one (2D,) row per position: [mu_0 (D), mu_1 (D)].
        z = np.concatenate([sum0[skip:] / half, sum1[skip:] / half], axis=1)
        x = np.empty_like(z)
        x_rows, z_rows = list(x), list(z)  # views made once: the loop below is all ufunc calls
        if previous is None:  # the filter starts at its first measurement
            x[0] = z[0]
            previous, x_rows, z_rows = x_rows[0], x_rows[1:], z_rows[1:]
        first = start + x.shape[0] - len(x_rows)  # the first position updated here ...
        block_gains = gains[first - 1 : first - 1 + len(x_rows)]  # ... takes gain first - 1
        both = np.concatenate([block_gains, block_gains], axis=1)
        for z_j, x_j, gain in zip(z_rows, x_rows, list(both), strict=True):
            # online: x + gain * (z - x), for both halves at once
            subtract(z_j, previous, out=tmp)
            multiply(gain, tmp, out=tmp)
            add(previous, tmp, out=x_j)
            previous = x_j
        k[start : start + x.shape[0]] = x[:, :dim] - x[:, dim:]
    return k


def kalman_curves(detector: KalmanChangeDetector, vectors: np.ndarray) -> KalmanCurves:
    """Precompute the filter's ``k`` curves of a sequence for :func:`kalman_events`.

    Parameters
    ----------
    detector : KalmanChangeDetector
        Any detector with the wanted ``window``, ``process_std`` and ``measurement_std`` / ``bands``
        (it is not modified).
    vectors : (N, D) float
        One descriptor per frame (normalised as for the online detector).

    Returns
    -------
    KalmanCurves
    """
    values = _as_rows(vectors)
    finite = np.isfinite(values).all(axis=1)
    dim = values.shape[1]
    if not values.shape[0]:
        return KalmanCurves(key=(detector.window, b"", b""), finite=finite, k=np.zeros((0, dim)))
    setting = detector.filter_setting(dim)  # the online filter's q and r, the same floats
    k = _curves(values[finite], detector.window, setting.process_var, setting.measurement_var)
    return KalmanCurves(key=setting.key, finite=finite, k=k)


@dataclass(frozen=True)
class _Excursions:
    """One dimension's excursions of ``|k|`` above ``nu``, over its ready positions.

    Attributes
    ----------
    a : (R,) float64
        ``|k|``.
    above : (R,) bool
        ``|k| > nu``: in an excursion (the online ``_in_exc`` after the frame).
    start : (R,) bool
        An excursion starts: ``|k|`` rises above ``nu``, or ``k`` changes sign while above.
    seg : (R,) int64
        Excursion id, counting from 1 (meaningful where ``above``).
    peak_at : (R,) int64
        Position of the excursion's running peak (the online peak while it is not spent).
    held_pos : (H,) int64
        First position at which each held excursion's peak became final (``hold`` frames old).
    held_seg : (H,) int64
        Their excursion ids, ascending.
    """

    a: np.ndarray
    above: np.ndarray
    start: np.ndarray
    seg: np.ndarray
    peak_at: np.ndarray
    held_pos: np.ndarray
    held_seg: np.ndarray


def _excursions(k: np.ndarray, *, nu: float, hold: int) -> _Excursions:
    """Find the excursions and peaks of the online peak rule in one dimension's ``k : (R,)``.

    One dimension at a time, so that the temporary arrays hold ``R`` values, not ``R * D``.
    """
    a = np.abs(k)
    sign = np.sign(k)
    above = a > nu
    prev_above = np.r_[False, above[:-1]]
    prev_sign = np.r_[0.0, sign[:-1]]
    start = above & (~prev_above | (sign != prev_sign))
    seg = np.cumsum(start)
    # Integer keys ordered by (excursion, |k|): exact ties, so the running maximum's first
    # position is the online peak (which moves only on a strictly larger |k|).
    levels, rank = np.unique(a[above], return_inverse=True)
    key = np.zeros(a.size, dtype=np.int64)
    key[above] = seg[above] * (levels.size + 1) + rank + 1
    runmax = np.maximum.accumulate(key)
    prev_max = np.r_[0, runmax[:-1]]
    new_peak = above & (start | (key > prev_max))
    position = np.arange(a.size)
    peak_at = np.maximum.accumulate(np.where(new_peak, position, 0))
    held = above & (position - peak_at >= hold)
    held_pos = np.flatnonzero(held)
    held_seg, first = np.unique(seg[held_pos], return_index=True)
    return _Excursions(a, above, start, seg, peak_at, held_pos[first], held_seg)


def _segment_votes(
    ex: _Excursions, *, window: int, delay: int, dim: int
) -> tuple[list[tuple[int, int, int, Vote]], list[Vote]]:
    """Find one dimension's votes of the online peak rule.

    Parameters
    ----------
    ex : _Excursions
        Of the dimension's ``k`` at ready positions ``window - 1 ...``.
    window : see :class:`KalmanChangeDetector`.
    delay : int
        The dimension's filter delay.
    dim : int
        The dimension.

    Returns
    -------
    stepped : list of (declared position, kind, dim, vote)
        Votes declared during ``update``; kind 0 for an excursion that ended, 1 for a held peak
        (the online detector emits them in that order, dimensions ascending, within a frame).
    at_finish : list of Vote
        The vote of an excursion still open at the end, if any.
    """
    a, peak_at = ex.a, ex.peak_at
    n_ready = a.size
    if n_ready == 0 or not ex.above.any():
        return [], []
    # Last member of every excursion: the position before the next start, or the end.
    starts = np.flatnonzero(ex.start)
    member = np.flatnonzero(ex.above)
    last_pos = member[np.searchsorted(member, np.r_[starts[1:], n_ready]) - 1]
    is_held = np.zeros(starts.size, dtype=bool)
    is_held[ex.held_seg - 1] = True

    offset = window - 1
    stepped: list[tuple[int, int, int, Vote]] = []
    at_finish: list[Vote] = []
    for p in ex.held_pos.tolist():
        pk = int(peak_at[p])
        t = p + offset
        stepped.append((t, 1, dim, Vote(pk + offset - delay, dim, float(a[pk]), t)))
    for p in last_pos[~is_held].tolist():
        pk = int(peak_at[p])
        instant, peak = pk + offset - delay, float(a[pk])
        if p == n_ready - 1:
            at_finish.append(Vote(instant, dim, peak, n_ready - 1 + offset))
        else:
            t = p + 1 + offset  # the first frame outside the excursion ends it
            stepped.append((t, 0, dim, Vote(instant, dim, peak, t)))
    return stepped, at_finish


def _open_peaks(ex: _Excursions) -> np.ndarray:
    """Return the online ``abs_k_peak`` trace of one dimension: its open peak (0 outside one).

    Returns
    -------
    (R,) float64
        The excursion's running peak up to the frame its peak became final, that peak after it.
    """
    peaks = np.zeros(ex.a.size)
    inside = np.flatnonzero(ex.above)
    if inside.size:
        source = ex.peak_at[inside]
        first_held = np.full(int(ex.seg[-1]) + 1, ex.a.size, dtype=np.int64)
        first_held[ex.held_seg] = ex.held_pos
        held_at = first_held[ex.seg[inside]]
        frozen = inside >= held_at
        source[frozen] = ex.peak_at[held_at[frozen]]
        peaks[inside] = ex.a[source]
    return peaks


def _peak_rule(
    k: np.ndarray, detector: KalmanChangeDetector, delay: np.ndarray, traces: bool
) -> tuple[list[tuple[int, int, int, Vote]], list[Vote], np.ndarray | None]:
    """Every dimension's votes, in the online order, and (with ``traces``) its open peaks.

    Parameters
    ----------
    k : (R, D) float64
        ``k`` at the ready positions.
    detector : KalmanChangeDetector
    delay : (D,) int64
        Filter delay per dimension.
    traces : bool

    Returns
    -------
    stepped, at_finish : see :func:`_segment_votes`, all dimensions
    open_peaks : (R, D) float64 or None
    """
    stepped: list[tuple[int, int, int, Vote]] = []
    at_finish: list[Vote] = []
    open_peaks = np.zeros(k.shape) if traces else None
    for d in range(k.shape[1]):
        ex = _excursions(k[:, d], nu=detector.nu, hold=detector.hold)
        found, last = _segment_votes(ex, window=detector.window, delay=int(delay[d]), dim=d)
        stepped += found
        at_finish += last  # dimensions ascending, as the online finish emits them
        if open_peaks is not None:
            open_peaks[:, d] = _open_peaks(ex)
    stepped.sort(key=lambda item: item[:3])
    return stepped, at_finish, open_peaks


def kalman_events_by_row(
    detector: KalmanChangeDetector,
    vectors: np.ndarray,
    log_times: np.ndarray,
    indices: np.ndarray | None = None,
    curves: KalmanCurves | None = None,
) -> tuple[list[tuple[int, list[Event]]], list[Event]]:
    """Run :func:`kalman_events`, its events split by when the online detector returns them.

    For a wrapper that must put them back in its own order, as
    :mod:`~topolog.detectors.arrays.normalized` does.

    Parameters
    ----------
    detector : KalmanChangeDetector
        A fresh, configured detector; it is used up (finished) by the run.
    vectors : (N, D) float
        One descriptor per frame.
    log_times : (N,) int64
        Log times, ns.
    indices : (N,) int64 or None
        Frame indices, strictly increasing; None for ``0 .. N - 1``.
    curves : KalmanCurves or None
        :func:`kalman_curves` of the same ``vectors`` with the same filter setting (checked).

    Returns
    -------
    by_row : list of (row, events)
        Events returned by ``update`` of each row that returned any, rows ascending.
    at_finish : list of Event
        Events returned by ``finish``.

    Raises
    ------
    DetectorError
        The detector is not fresh or its noise setting does not fit ``D``, ``vectors`` is not
        2-D, the log times or indices are wrong, or ``curves`` do not match.
    """
    by_row, at_end, _ = _run(detector, vectors, log_times, indices, curves, traces=False)
    return by_row, at_end


def kalman_events_with_traces(
    detector: KalmanChangeDetector,
    vectors: np.ndarray,
    log_times: np.ndarray,
    indices: np.ndarray | None = None,
) -> tuple[list[Event], Iterator[dict[str, object]]]:
    """Run :func:`kalman_events` and return the detector's trace after every row as well.

    What a run that writes the detector's internals needs (``annotate``), without the online
    detector's per-frame cost. The parameters are those of :func:`kalman_events`.

    Returns
    -------
    events : list of Event
        Exactly :func:`kalman_events`.
    traces : iterator of dict
        ``N`` dicts, made as they are read: row ``i``'s is what
        :meth:`KalmanChangeDetector.trace` returns after the online ``update`` of row ``i``
        (tested equal).
    """
    by_row, at_end, traces = _run(detector, vectors, log_times, indices, None, traces=True)
    events = [event for _, found in by_row for event in found]
    return events + at_end, traces


def _run(
    detector: KalmanChangeDetector,
    vectors: np.ndarray,
    log_times: np.ndarray,
    indices: np.ndarray | None,
    curves: KalmanCurves | None,
    *,
    traces: bool,
) -> tuple[list[tuple[int, list[Event]]], list[Event], Iterator[dict[str, object]]]:
    """Events by row, events at finish, and (with ``traces``) the trace after every row."""
    _check_fresh(detector)
    values = _as_rows(vectors)
    n, dim = values.shape
    times, idx = frame_axes(n, log_times, indices)
    if n == 0:
        detector.finish()
        return [], [], iter(())
    setting = detector.filter_setting(dim)
    if curves is None:
        curves = kalman_curves(detector, values)
    elif curves.key != setting.key or curves.finite.shape != (n,):
        raise DetectorError(
            "curves were computed for other vectors or another window / noise setting"
        )
    finite = curves.finite
    pos_idx, pos_times = idx[finite], times[finite]
    stepped, at_finish, open_peaks = _peak_rule(curves.k, detector, setting.delay, traces)

    keep = setting.keep
    fusion = detector.vote_fusion()

    def fuse(votes: list[Vote], t: int, index: int) -> list[Event]:
        # At position t the online detector remembers the frames of the last `keep` positions.
        def frame_at(position: int) -> tuple[int, int]:
            p = remembered(position, t + 1, keep)
            return int(pos_idx[p]), int(pos_times[p])

        return fusion.add(votes, t, index, frame_at)

    by_row: dict[int, list[Event]] = defaultdict(list)
    rows_of_position = np.flatnonzero(finite)
    step_votes: dict[int, list[Vote]] = defaultdict(list)
    for t, _, _, vote in stepped:
        step_votes[t].append(vote)
    # (position, the positions the pending votes were cast at) after every fusion
    pending: list[tuple[int, tuple[int, ...]]] = []
    for t in sorted(step_votes):
        found = fuse(step_votes[t], t, int(pos_idx[t]))
        if found:
            by_row[int(rows_of_position[t])].extend(found)
        pending.append((t, fusion.pending_declared))
    for row in np.flatnonzero(~finite).tolist():
        by_row[row].append(non_finite(int(idx[row])))
    m = int(finite.sum())
    at_end = fuse(at_finish, m - 1, int(idx[-1])) if m else []
    detector.finish()  # used up, as after the online run (it was never fed: it returns nothing)
    rows: Iterator[dict[str, object]] = iter(())
    if traces:
        assert open_peaks is not None
        rows = _traces(detector, setting, curves, open_peaks, pending, pos_idx)
    return sorted(by_row.items()), at_end, rows


#: rows whose traces are built at once (their lists of floats are made a block at a time)
TRACE_BLOCK = 1024


def _traces(
    detector: KalmanChangeDetector,
    setting: FilterSetting,
    curves: KalmanCurves,
    open_peaks: np.ndarray,
    pending: list[tuple[int, tuple[int, ...]]],
    pos_idx: np.ndarray,
) -> Iterator[dict[str, object]]:
    """Yield the online trace after every row (see :meth:`KalmanChangeDetector.trace`).

    Parameters
    ----------
    detector, setting, curves
        The run's.
    open_peaks : (R, D) float64
        :func:`_open_peaks` at the ready positions.
    pending : list of (int, tuple of int)
        After each fusion at a position, the positions its pending votes were cast at.
    pos_idx : (M,) int64
        Frame index of every internal position.
    """
    m = pos_idx.size
    w = detector.window
    # Every per-position value with a first row for the fresh detector: a non-finite row leaves
    # the detector as it was, so its trace is that of the last finite row before it, or that one.
    # Row p of these stands for position p - 1, whose k is ``curves.k[p - w]`` once ready.
    ready = np.r_[False, np.arange(m) >= w - 1]
    # Votes pending after each position: those cast within a window of it (the online fusion
    # forgets older ones at every ready frame), counted from the last fusion before it.
    count = np.zeros(m + 1, dtype=np.int64)
    for j, (t, declared) in enumerate(pending):
        stop = pending[j + 1][0] if j + 1 < len(pending) else m
        cast = np.asarray(declared, dtype=np.int64)
        after = cast.size - np.searchsorted(cast, np.arange(t, stop) - w, side="left")
        count[t + 1 : stop + 1] = after
    # The frame a peak now would be dated to, by the memory rule (remembered() at every position).
    position = np.arange(m)
    wanted = np.maximum(position - int(np.median(setting.delay)), position + 1 - setting.keep)
    instant = np.r_[0, pos_idx[np.minimum(wanted.clip(0), position)]]
    index = np.r_[0, pos_idx]
    state = np.cumsum(curves.finite)  # row -> its row of the arrays above
    nu = detector.nu
    for start in range(0, state.size, TRACE_BLOCK):
        rows = state[start : start + TRACE_BLOCK]
        at_ready = rows - w
        not_ready = at_ready < 0
        np.maximum(at_ready, 0, out=at_ready)
        if curves.k.shape[0]:
            k, peaks = curves.k[at_ready], open_peaks[at_ready]  # a block's copies, not the log's
            k[not_ready] = 0.0
            peaks[not_ready] = 0.0
        else:  # never ready
            k = peaks = np.zeros((rows.size, curves.k.shape[1]))
        yield from (
            {
                "index": i,
                "ready": r,
                "k": k_row,
                "abs_k_peak": peak_row,
                "threshold": nu,
                "instant_index": at,
                "pending_votes": votes,
            }
            for i, r, k_row, peak_row, at, votes in zip(
                index[rows].tolist(),
                ready[rows].tolist(),
                k.tolist(),
                peaks.tolist(),
                instant[rows].tolist(),
                count[rows].tolist(),
                strict=True,
            )
        )


def kalman_events(
    detector: KalmanChangeDetector,
    vectors: np.ndarray,
    log_times: np.ndarray,
    indices: np.ndarray | None = None,
    *,
    curves: KalmanCurves | None = None,
) -> list[Event]:
    """Run a Kalman change-point detector over a whole sequence at once.

    Returns exactly the events the online detector returns for the same input, i.e. what
    ``[*detector.update(indices[i], log_times[i], vectors[i]) for i ..., *detector.finish()]``
    returns, in the same order; tested by ``tests/detectors/arrays/test_match_online.py``
    (hypothesis, and the fixtures' descriptors).

    Parameters
    ----------
    detector : KalmanChangeDetector
        A fresh, configured detector; it is used up (finished) by the run.
    vectors : (N, D) float
        One descriptor per frame (normalised as for the online detector).
    log_times : (N,) int64
        Log times, ns.
    indices : (N,) int64, optional
        Frame indices, strictly increasing; default ``0 .. N - 1``.
    curves : KalmanCurves, optional
        :func:`kalman_curves` of the same ``vectors`` with the same filter setting (checked), to
        skip the filter.

    Returns
    -------
    list of Event
        :class:`Ignored` per non-finite row and :class:`ChangePoint` events, in online order.
    """
    by_row, at_finish = kalman_events_by_row(detector, vectors, log_times, indices, curves)
    events = [event for _, found in by_row for event in found]
    return events + at_finish
