"""The pieces of the ``place`` method's rule: reference units, the statistic, the peak rule.

The rule itself is described in :mod:`topolog.detectors.meanshift`, whose
:class:`~topolog.detectors.meanshift.MeanShiftPlaceDetector` applies it online.
:class:`MeanShiftRule` holds its parameters in the units the computations use (times in integer
ns) and computes each step on arrays, so that the online detector and the whole-array reference
of the tests share one implementation of every decision.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from topolog.errors import DetectorError

#: Relative difference under which two boundaries' statistics are equal (the peak rule's ties):
#: the same medians reached through different windows may differ in the last bits.
TIE_TOLERANCE = 1e-9


def reference_units(vectors: np.ndarray, reference_scale: Sequence[float]) -> np.ndarray:
    """Put positive descriptors on the detector's reference scale: ``log(v) / reference_scale``.

    Parameters
    ----------
    vectors : (D,) or (N, D) float
        Positive descriptor values (raw GIST energies).
    reference_scale : sequence of D floats
        The typical spread of ``log(v)`` per dimension.

    Returns
    -------
    (D,) or (N, D) float64
        NaN where a value is not finite or not positive.
    """
    values = np.asarray(vectors, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.log(values) / np.asarray(reference_scale, dtype=np.float64)
    out[~np.isfinite(out)] = np.nan
    return out


@dataclass(frozen=True)
class MeanShiftRule:
    """The detector's parameters in the units its computations use (times in integer ns).

    Built by :class:`MeanShiftPlaceDetector`; shared with the whole-array reference in the tests.
    """

    window: int
    min_window_frames: int
    threshold: float
    trim_dimensions: int
    spread_ratio: float
    min_place: int
    min_place_frames: int
    blur_drop: float | None
    blur_ref: int
    blur_ref_frames: int
    max_window_frames: int
    static_distance: float | None
    static_hold: int
    gap: int | None
    gap_ratio: float
    gap_factor: float

    def balanced(self, before: int, after: int) -> bool:
        """Whether windows of ``before`` and ``after`` frames can be judged against each other.

        Each needs ``min_window_frames`` and half the frames of the other: a window that reaches
        into a dropout holds fewer. Counted, not derived from a rate, so that a camera throttled
        mid-log, or one whose frames come in bursts, keeps its detector.
        """
        return min(before, after) >= max(self.min_window_frames, 0.5 * max(before, after))

    def gap_cut(self, dt: int, recent: Sequence[int]) -> int:
        """Nanoseconds of an interval ``dt`` that the gap rule cuts from the clock (0: no gap).

        ``recent`` holds the stream's intervals just before it (positive, ns): their median is
        the stream interval the gap is judged against and cut down to (none known: no gap).
        """
        if self.gap is None or dt <= self.gap or not recent:
            return 0
        interval = int(round(float(np.median(np.asarray(recent, np.float64)))))
        if dt <= self.gap_ratio * interval:
            return 0
        return dt - interval

    def hold(self, views: Sequence[int], stream: Sequence[int] = ()) -> int:
        """How long a run of repeats may last before it is a pause, ns.

        ``static_hold``, or the median interval between the latest views that were not repeats
        (``views``, ns) when longer: a view repeated for less than the stream takes to show a
        new one is no robot standing still, but a slow camera's frames delivered several times,
        or republished. Before any such interval is known (a log that starts standing still),
        the median of the stream's latest intervals (``stream``, ns) stands for it: a sparse
        stream that starts with a pause keeps as much of it as one that ends with one (the
        reversed log).
        """
        known = views or stream
        if not known:
            return self.static_hold
        return max(self.static_hold, int(round(float(np.median(np.asarray(known, np.float64))))))

    def sharp_enough(self, h: np.ndarray, t: np.ndarray, i: int) -> bool:
        """Whether frame ``i`` passes the blur gate, given its neighbours' sharpness ``h``."""
        if self.blur_drop is None:
            return True
        n = t.size
        half = self.blur_ref_frames // 2
        lo = int(t.searchsorted(t[i] - self.blur_ref, side="left"))
        hi = int(t.searchsorted(t[i] + self.blur_ref, side="right"))
        lo, hi = min(lo, max(0, i - half)), max(hi, min(n, i + half + 1))
        return bool(h[i] >= _median0(h[lo:hi]) - self.blur_drop)

    def inside(self, m2: int, start: int, end: int, interval: int) -> bool:
        """Whether both windows around the midpoint lie within the log, to half an interval.

        ``m2`` is twice the midpoint; ``start`` and ``end`` are the times of the log's first and
        last frames (a frame stands for the half interval on either side of it), all on the
        ends' clock: the one in which pauses are not cut (see :meth:`statistic`).
        """
        reach2 = 2 * self.window - interval
        return 2 * start <= m2 - reach2 and 2 * end >= m2 + reach2

    def statistic(
        self, z: np.ndarray, t: np.ndarray, c: int, gap: bool, ends: tuple[int, int],
        held: np.ndarray, held_until: np.ndarray,
    ) -> tuple[float, float, np.ndarray] | None:
        """Return the statistic at the boundary before kept frame ``c``, its bar and the shift.

        Parameters
        ----------
        z : (K, D) float64
            Kept frames in reference units.
        t : (K,) int64
            Their clock times, ns.
        c : int
            The first frame after the boundary (``c >= 1``).
        gap : bool
            A gap precedes frame ``c`` (the bar is then ``threshold x gap_factor``).
        ends : (int, int)
            Times of the log's first kept frame and of its last frame so far (kept or a repeat),
            ns, on the clock of ``held`` (``z`` and ``t`` may hold only the recent frames).
        held : (K,) int64
            The kept frames' times with pauses not cut (gaps are), ns: the clock the ends are
            judged on. A pause is the camera seeing the place, so a log that starts or ends
            standing still has its first or last seconds of motion judged; on ``t``, where a
            pause lasts a second, a robot that stood, drove through a door and stood again had
            no boundary inside the log.
        held_until : (K,) int64
            On the same clock, the time of the last frame each kept frame stands for: its own, or
            that of the last repeat skipped after it. A boundary after a pause lies at the pause's
            end; taken at the kept frame's time it lay at the pause's start in a log and at its
            end in the reversed log, and a change just after a pause near a log's end was judged
            in one direction of time only.

        Returns
        -------
        (statistic, bar, shift) or None
            ``shift`` is the (D,) difference of the medians (after minus before); None when a
            window has too few frames or reaches beyond an end of the log. Where the statistic
            does not exceed ``threshold`` the bar is given as ``threshold`` (the windows' spread
            could only raise it).
        """
        k = self.min_window_frames
        m2 = int(t[c - 1]) + int(t[c])  # twice the midpoint: integer arithmetic, exact symmetry
        t2 = 2 * t
        lo = int(t2.searchsorted(m2 - 2 * self.window, side="left"))
        hi = int(t2.searchsorted(m2 + 2 * self.window, side="right"))
        lo, hi = min(lo, max(0, c - k)), max(hi, min(t.size, c + k))
        interval = (int(t[hi - 1]) - int(t[lo])) // max(hi - lo - 1, 1)  # the rate here
        held2 = int(held_until[c - 1]) + int(held[c])
        if not self.inside(held2, ends[0], ends[1], interval) or not self.balanced(c - lo, hi - c):
            return None
        left = _thin(lo, c, t2, m2, -1, max(2 * self.window, m2 - int(t2[lo])),
                     self.max_window_frames)
        right = _thin(c, hi, t2, m2, +1, max(2 * self.window, int(t2[hi - 1]) - m2),
                      self.max_window_frames)
        zl, zr = z[left], z[right]
        ml, mr = _median0(zl), _median0(zr)
        shift = mr - ml
        stat = trimmed_rms(shift, self.trim_dimensions)
        floor = self.threshold * (self.gap_factor if gap else 1.0)
        if stat <= floor or not self.spread_ratio:
            # below the absolute bar nothing the spread adds can make it a change: the spread
            # (half the cost of a statistic) is computed only where it can decide
            return stat, floor, shift
        spread = 0.5 * 1.4826 * (
            float(_median0(_median0(np.abs(zl - ml)))) + float(_median0(_median0(np.abs(zr - mr))))
        )
        return stat, max(floor, self.spread_ratio * spread), shift

    def peak_span(self, mid2: np.ndarray, c: int) -> tuple[int, int]:
        """Boundaries compared with boundary ``c``: within ``min_place`` or ``min_place_frames``.

        ``mid2`` holds twice each boundary's midpoint time (``mid2[0]`` is not a boundary).
        """
        n = mid2.size
        j0 = int(mid2.searchsorted(mid2[c] - 2 * self.min_place, side="right"))
        j1 = int(mid2.searchsorted(mid2[c] + 2 * self.min_place, side="left")) - 1
        lo = max(1, min(j0, c - self.min_place_frames + 1))
        hi = min(n - 1, max(j1, c + self.min_place_frames - 1))
        return min(lo, c), max(hi, c)

    @staticmethod
    def is_change(
        stat: np.ndarray, bar: np.ndarray, lo: int, hi: int, c: int, repeat: np.ndarray
    ) -> bool:
        """Whether boundary ``c`` is a change: above its bar and the largest in ``[lo, hi]``.

        ``repeat[j]`` marks a kept frame that repeats the one before it (a run of repeats within
        the hold): the boundary before it is no change, since the view did not change there, and
        is not compared either. The frames kept of a run are its first ones in the order the
        log is read, so its inner boundaries lie at a pause's start in a log and at its end in
        the reversed log: compared, they moved a change between the two ends of a pause.

        Equal statistics (to :data:`TIE_TOLERANCE`) above their bars are one change, at the
        middle one: a median moves to the new place's once more than half of a window is in it,
        so a clean step gives a run of equal statistics about a window long, centred on the
        step. Frames that repeat a few views exactly (a simulator, a camera cycling between
        presets) make such runs; taking each as a change drew a change point at every frame of
        the run. Of an even number, the earlier of the two middle ones. Only ties within the
        span are seen, so a run is one change while it is no longer than the span (a run
        longer than it has several middles, each with as many equal ones on either side): a
        step's run lasts at most a window, which the default span (``min_place_s``, half a
        window, on either side) holds.
        """
        v = stat[c]
        if repeat[c] or not np.isfinite(v) or v <= bar[c]:
            return False
        near = stat[lo : hi + 1]
        known = np.isfinite(near) & ~repeat[lo : hi + 1]
        if np.any(known & (near > v * (1.0 + TIE_TOLERANCE))):
            return False
        tied = known & (near >= v * (1.0 - TIE_TOLERANCE)) & (near > bar[lo : hi + 1])
        before, after = int(tied[: c - lo].sum()), int(tied[c - lo + 1 :].sum())
        return before in (after, after - 1)


def trimmed_rms(shift: np.ndarray, trim: int) -> float:
    """Root mean square of ``shift`` without its ``trim`` largest values in magnitude.

    Parameters
    ----------
    shift : (D,) float
        The difference of the windows' medians.
    trim : int
        Values left out, ``0 <= trim < D``: a change of place moves most of the descriptor,
        while a camera rolled and held, or one dimension's noise, moves a few of its values.

    Returns
    -------
    float
        The statistic; the same for ``shift`` and ``-shift`` (a reversed log).
    """
    squares = shift * shift
    keep = squares.size - trim
    if trim:
        squares = np.partition(squares, keep - 1)[:keep]
    return float(np.sqrt(squares.sum() / keep))


def _median0(a: np.ndarray) -> np.ndarray:
    """``np.median(a, axis=0)`` without its per-call overhead (the same values)."""
    n = a.shape[0]
    k = n // 2
    if n % 2:
        return np.partition(a, k, axis=0)[k]
    p = np.partition(a, (k - 1, k), axis=0)
    return 0.5 * (p[k - 1] + p[k])


@functools.lru_cache(maxsize=8)
def _half_steps(side: int, cap: int) -> np.ndarray:
    """``side * (k + 0.5)`` for ``k < cap`` (read-only: shared by every call)."""
    steps = side * (np.arange(cap) + 0.5)
    steps.flags.writeable = False
    return steps


def _thin(start: int, stop: int, t2: np.ndarray, m2: int, side: int, span2: int,
          cap: int) -> np.ndarray:
    """Frames ``start..stop-1`` of a window, at most ``cap`` of them.

    When there are more, the ones nearest ``cap`` evenly spaced offsets from the midpoint, mirrored
    on the two sides (with a mirrored tie rule), so that a reversed log picks the mirrored frames.
    ``t2`` and ``m2`` are twice the times; ``span2`` twice the window's span.
    """
    if stop - start <= cap:
        return np.arange(start, stop)
    rel = (t2[start:stop] - m2).astype(np.float64)
    offsets = _half_steps(side, cap) * (span2 / cap)
    j = rel.searchsorted(offsets)
    # clamp to [1, size - 1] with ufuncs (np.clip's wrapper costs more than the rest here)
    np.maximum(j, 1, out=j)
    np.minimum(j, rel.size - 1, out=j)
    before, after = np.abs(offsets - rel[j - 1]), np.abs(rel[j] - offsets)
    take_before = before < after if side < 0 else before <= after
    pick = j - take_before
    if side < 0:
        pick = pick[::-1]  # the offsets run away from the midpoint: make the frames ascend
    # monotone picks: dropping repeats is np.unique without its sort
    new = np.empty(pick.size, dtype=bool)
    new[0] = True
    np.not_equal(pick[1:], pick[:-1], out=new[1:])
    return start + pick[new]


def sharpness_weights(bands: Sequence[str]) -> np.ndarray:
    """Weights ``w`` with ``log_values @ w`` = the mean log value of the ``high`` band.

    Raises
    ------
    DetectorError
        When no dimension is in the ``high`` band.
    """
    high = np.asarray(bands) == "high"
    if not high.any():
        raise DetectorError("the blur gate needs dimensions of band 'high'")
    return high / high.sum()  # type: ignore[no-any-return]
