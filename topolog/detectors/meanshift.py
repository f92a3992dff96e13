"""Place changes as a shift of the median descriptor, judged on a reference scale (topolog's own).

The ``place`` method's detector (issue 14: "places a person would agree with"). It takes positive
descriptor vectors (the pipeline feeds GIST-18) and, per frame:

Reference units
    ``z = log(v) / reference_scale``: one constant per dimension, calibrated once across many
    recordings (:data:`topolog.descriptors.gist.GIST_REFERENCE_SCALE` for GIST), never fitted to
    the log at hand. A log in which nothing changes keeps small statistics and stays silent; a
    per-log z-score would stretch its own noise to unit size and find changes in it. A vector
    with a value that is not finite or not positive (GIST of a uniform image is all zeros) is
    skipped (:class:`~topolog.detectors.events.Ignored`, ``non-finite descriptor``).
Blur gate
    A frame whose sharpness (the mean log value of the ``high`` band: ``bands`` names each
    dimension's band) falls more than ``blur_drop`` below the median of the frames within
    ``blur_ref_s`` seconds (and ``blur_ref_frames`` frames) is skipped (``Ignored``,
    ``blurred``): motion blur, a lens out of focus or smeared, and a view too close to a blank
    wall to tell anything of the place. GIST standardises the image, so blur moves its contrast
    to frequencies below all of GIST's bands and lowers every value, the high band most: on a
    real corridor view, a 15-pixel smear lowers the high band's mean log by about 0.7 and a
    Gaussian defocus of 8 pixels by 1.0, while no frame of the real sequences falls more than
    0.35 below its 10 s median (the Pepper drive, the map keyframes, the 7-Scenes kitchen; on the
    rtabmap corridor, views of a blank wall up to 1.1). The high band minus the low band fell
    by only 0.16 under that defocus, within the real frames' own variation.
Clock
    A frame within RMS ``static_distance`` of the last frame that was not one repeats it. A
    run of repeats that lasts longer than ``static_hold_s``, and than the median interval
    between the latest 16 views that were not repeats, is a pause (the robot stands still; a
    slow camera's frames each delivered several times are not): what of it lasts longer is
    skipped and cut from the detector's clock, so a pause leaves the decisions nearly as they
    were, its view counting for the hold. The repeats within the hold are frames like any
    other: a camera at 30 Hz panning slowly makes a few near-identical frames in a row, which
    the same pan at 7.5 Hz does not, and dropping them would leave the 30 Hz windows with
    fewer frames than the rate gives. An interval longer than ``gap_s`` (a window) and than
    ``gap_ratio`` stream intervals (the median of the latest 16: the rate where the gap is, not
    at the log's start) is a gap: the camera off, a night, also between two frames of a pause
    (not time of the pause, which would use up its hold). It is cut down to one stream
    interval, so that windows in seconds span it and the views on either side are judged
    against each other (the robot may have moved to another room while the camera was off).
Statistic
    At each boundary between kept frames, around its midpoint ``m``: the difference between the
    per-dimension medians of the frames in ``(m - window_s, m)`` and in ``(m, m + window_s)``,
    and its root mean square over the dimensions but the ``trim_dimensions`` that moved most. A
    change of place moves most of the descriptor; a camera rolled and held moves energy between
    neighbouring orientations, and a few views can move one dimension alone: measured on the
    bench's one-place sequences, the two largest of GIST's 18 shifts carried a held roll to
    1.02-1.04 of the bar, and left out, it stays at 0.83 (docs/accuracy.md).

    A window holds at least ``min_window_frames`` frames (the floor takes over on sparse
    streams: keyframes, photos) and at least half the frames of the other window: one that
    reaches into a dropout holds fewer.
    Counted, not derived from a rate measured once, so a camera throttled mid-log, or one whose
    frames come in bursts, keeps its detector. Both windows must lie within the log (to half a
    frame interval): a boundary less than ``window_s`` from the first or the last frame has no
    statistic, so the ends of a log wait instead of judging a full window against its first or
    last few seconds (a robot starting up, a camera's exposure settling). That distance is
    measured with the pauses left in (the camera saw the place all along), so a robot that
    stands 30 s, drives 6 s through a door and stands 30 s has its change judged (on the clock
    with pauses cut that log lasts 8 s); a boundary after a pause lies at the pause's end. Dense
    windows are thinned to ``max_window_frames`` frames evenly spread in time.
Decision
    A change point at the first frame after the boundary when the statistic exceeds its bar,
    ``max(threshold, spread_ratio x spread)`` (``threshold x gap_factor`` across a gap), and is the
    largest statistic within ``min_place_s`` seconds and ``min_place_frames - 1`` boundaries on
    either side; of equal largest ones, the middle one (views that repeat exactly make a run of
    equal statistics about a window long around a step). A boundary between a frame and its
    repeat is never a change, nor compared: the view did not change there, and the repeats kept
    of a run are its first ones as the log is read, so that such boundaries lie at a pause's
    start in a log and at its end in the reversed log. ``threshold`` is absolute (reference
    units); ``spread`` is the windows' own robust spread (the median over dimensions of
    ``1.4826 x`` the median absolute deviation, averaged over the two windows): a camera
    sweeping one room widens it and raises its bar, a clean change between two steady views
    does not, and it can never lower the bar below ``threshold``.

Causal and offline are one computation. The rule uses the frames within a fixed span of log time
around a boundary, and nothing fitted to the whole log, so :class:`MeanShiftPlaceDetector` decides
each boundary once those frames have arrived (:attr:`~MeanShiftPlaceDetector.latency_s` of log time
later: ``blur_ref_s + window_s + min_place_s`` = 22 s at the defaults, more where the frame floors
hold) and keeps only them: constant memory per frame. Fed a whole log it is the offline detector;
fed live it gives the same change points (tests check it against a whole-array implementation of
the rule). The rule is symmetric in time (midpoint windows, a symmetric statistic and maximum
rule, mirrored thinning), so a reversed log gives the same change points.

The defaults are topolog's own, chosen in issue 14's research on real recordings at their assumed
frame rates (docs/accuracy.md): one set for every sequence, picked so that no setting fires on
any of 16 one-place sequences (a kitchen at several rates, hard negatives: a hand-held camera
rolling and panning at 31 Hz, blur bursts, a person walking past, lights, standing still), then by
mean F1 over labelled sequences at three rates each and subsampled. ``blur_drop`` (0.5, on the
high band) and ``static_hold_s`` came later, when the bench's hard negatives were given a moving
camera at 10 and 30 Hz: the smallest drop that skips every frame of a 15-pixel smear, and a hold
that leaves a slow sway's clock alone. The real sequences' F1 did not move (two of the
corridor's change points moved, by one and two frames). ``trim_dimensions`` (2) came with the
bar scaled to it (``threshold`` 1.3 to 1.15, ``spread_ratio`` 1.5 to 1.3: the same proportion):
the held roll went quiet, sparse streams kept more of their change points (the corridor at
every 2nd and 4th frame agrees 0.89 and 0.75 with its full rate, against 0.57 and 0.57), and
the real sequences' F1 did not move; 1.1 to 1.15 is its plateau.
"""

from __future__ import annotations

import collections
import logging
import math
from collections.abc import Sequence

import numpy as np

from topolog.detectors.events import ChangePoint, Event, Ignored
from topolog.detectors.meanshift_rule import MeanShiftRule, reference_units, sharpness_weights
from topolog.errors import DetectorError
from topolog.growable import GrowableRows

__all__ = [
    "MAX_DURATION_S",
    "REASON_BLURRED",
    "REASON_NONFINITE",
    "RECENT_INTERVALS",
    "MeanShiftPlaceDetector",
    "MeanShiftRule",
    "reference_units",
    "sharpness_weights",
]

logger = logging.getLogger(__name__)

#: Reason of the :class:`Ignored` event of a frame whose vector has a value that is not finite or
#: not positive (no log).
REASON_NONFINITE = "non-finite descriptor"
#: Reason of the :class:`Ignored` event of a frame the blur gate skipped.
REASON_BLURRED = "blurred"
_NS = 1_000_000_000
#: Intervals of the stream the gap rule judges a long one against (their median).
RECENT_INTERVALS = 16
#: The longest duration parameter, seconds (3 years: clock times and twice a window stay in int64
#: ns however long the log).
MAX_DURATION_S = 1e8


# ------------------------------------------------------------------------------------ the detector
class MeanShiftPlaceDetector:
    """Online place-change detector: a shift of the median descriptor on a reference scale.

    The rule is in the module docstring. Every duration is in seconds of log time and every floor
    in frames, so the decisions do not depend on the frame rate (down to photo streams of one
    frame every few seconds, where the frame floors take over).

    Parameters
    ----------
    reference_scale : sequence of float, optional
        Typical spread of ``log(v)`` of each dimension; required (the pipeline passes
        :data:`topolog.descriptors.gist.GIST_REFERENCE_SCALE` as ``place.reference_scale``,
        and records it). The first :meth:`update` raises :class:`~topolog.errors.DetectorError`
        without one value per dimension.
    bands : sequence of str, optional
        Band of each dimension (``high``, ``medium``, ``low``), for the blur gate's sharpness
        (``topolog.descriptors.GIST_DIMENSION_BANDS`` for GIST: what the pipeline passes; recorded
        as ``null``). Required unless ``blur_drop`` is None.
    window_s : float, default 8.0
        Each window's span, seconds.
    min_window_frames : int, default 4
        Frames a window holds at least (sparse streams).
    threshold : float, default 1.15
        Absolute bar on the statistic, reference units.
    trim_dimensions : int, default 2
        The statistic leaves out this many dimensions: those whose medians moved most (0: the
        root mean square over all of them).
    spread_ratio : float, default 1.3
        The bar is raised to this times the windows' own spread (0: off).
    min_place_s : float, default 4.0
        A change is the largest statistic within this many seconds on either side (the shortest
        place) ...
    min_place_frames : int, default 3
        ... and over the ``min_place_frames - 1`` boundaries on either side (the shortest place
        in frames). 3: two boundaries, half the window's frame floor, as ``min_place_s`` is half
        of ``window_s``; where the floor holds (photo streams, sparse keyframes) the statistic
        around a change stays high over that floor, and a span of one boundary let its noise
        make two change points of one change.
    blur_drop : float or None, default 0.5
        Sharpness drop (log units) that marks a blurred frame; None: no blur gate.
    blur_ref_s : float, default 10.0
        The blur gate compares with the median sharpness within this many seconds ...
    blur_ref_frames : int, default 9
        ... and of at least this many frames.
    max_window_frames : int, default 48
        Dense windows are thinned to this many frames (cost only).
    static_distance : float or None, default 0.02
        A frame within this RMS distance (reference units) of the last frame not a repeat is one;
        None: no repeat rule.
    static_hold_s : float, default 1.0
        What of a run of repeats lasts longer than this (and than the stream's median interval
        between views that are not repeats) is skipped and cut from the clock (a pause). The
        view moving slowly at a high frame rate makes short runs: they are frames.
    gap_s : float or None, default 8.0
        An interval longer than this and than ``gap_ratio`` stream intervals is a gap, cut from
        the clock; None: no gap rule. One window: across a longer dropout the windows would
        hold only the few frames nearest it (the frame floor); cut to one interval, it leaves
        them full.
    gap_ratio : float, default 5.0
        The stream interval is the median of the latest :data:`RECENT_INTERVALS` intervals (so
        that photos every 30 s do not make gaps of each other).
    gap_factor : float, default 1.0
        The bar at a boundary across a gap is ``threshold x gap_factor`` (1: a gap is no evidence
        either way).
    decide_every_s : float, default 0.5
        Decisions are taken at most this often, in seconds of log time (cost only: the change
        points are the same, each declared up to this much later).

    Notes
    -----
    Not from a paper: topolog's own method. How each default was chosen: docs/accuracy.md.
    """

    def __init__(
        self,
        *,
        reference_scale: Sequence[float] | None = None,
        bands: Sequence[str] | None = None,
        window_s: float = 8.0,
        min_window_frames: int = 4,
        threshold: float = 1.15,
        trim_dimensions: int = 2,
        spread_ratio: float = 1.3,
        min_place_s: float = 4.0,
        min_place_frames: int = 3,
        blur_drop: float | None = 0.5,
        blur_ref_s: float = 10.0,
        blur_ref_frames: int = 9,
        max_window_frames: int = 48,
        static_distance: float | None = 0.02,
        static_hold_s: float = 1.0,
        gap_s: float | None = 8.0,
        gap_ratio: float = 5.0,
        gap_factor: float = 1.0,
        decide_every_s: float = 0.5,
    ) -> None:
        checks = [
            (window_s > 0, f"window_s must be > 0, got {window_s}"),
            (min_window_frames >= 1, f"min_window_frames must be >= 1, got {min_window_frames}"),
            (threshold > 0, f"threshold must be > 0, got {threshold}"),
            (isinstance(trim_dimensions, int) and trim_dimensions >= 0,
             f"trim_dimensions must be an integer >= 0, got {trim_dimensions!r}"),
            (spread_ratio >= 0, f"spread_ratio must be >= 0, got {spread_ratio}"),
            (min_place_s >= 0, f"min_place_s must be >= 0, got {min_place_s}"),
            (min_place_frames >= 1, f"min_place_frames must be >= 1, got {min_place_frames}"),
            (blur_drop is None or blur_drop >= 0, f"blur_drop must be >= 0, got {blur_drop}"),
            (blur_ref_s > 0, f"blur_ref_s must be > 0, got {blur_ref_s}"),
            (blur_ref_frames >= 1, f"blur_ref_frames must be >= 1, got {blur_ref_frames}"),
            (max_window_frames >= 2, f"max_window_frames must be >= 2, got {max_window_frames}"),
            (static_distance is None or static_distance >= 0,
             f"static_distance must be >= 0, got {static_distance}"),
            (static_hold_s >= 0, f"static_hold_s must be >= 0, got {static_hold_s}"),
            (gap_s is None or gap_s > 0, f"gap_s must be > 0, got {gap_s}"),
            (gap_ratio >= 1, f"gap_ratio must be >= 1, got {gap_ratio}"),
            (gap_factor > 0, f"gap_factor must be > 0, got {gap_factor}"),
            (decide_every_s >= 0, f"decide_every_s must be >= 0, got {decide_every_s}"),
        ]
        durations = {"window_s": window_s, "min_place_s": min_place_s, "blur_ref_s": blur_ref_s,
                     "gap_s": gap_s, "decide_every_s": decide_every_s,
                     "static_hold_s": static_hold_s}
        checks += [  # times are int64 ns: a longer duration would overflow the rule's arithmetic
            (value is None or value <= MAX_DURATION_S,
             f"{name} must be at most {MAX_DURATION_S:g} s, got {value}")
            for name, value in durations.items()
        ]
        for ok, message in checks:
            if not ok:
                raise DetectorError(message)
        self.reference_scale = None if reference_scale is None else tuple(reference_scale)
        self.bands = None if bands is None else tuple(bands)
        # what can be checked before the first vector (its length is known only then)
        if self.reference_scale is not None and not all(
            isinstance(v, (int, float)) and math.isfinite(v) and v > 0
            for v in self.reference_scale
        ):
            raise DetectorError("every reference_scale value must be a positive number")
        if self.bands is not None and not set(self.bands) <= {"high", "medium", "low"}:
            raise DetectorError(f"bands must each be high, medium or low, got {self.bands}")
        if (
            self.reference_scale is not None
            and self.bands is not None
            and len(self.bands) != len(self.reference_scale)
        ):
            raise DetectorError(
                f"reference_scale has {len(self.reference_scale)} values but bands "
                f"{len(self.bands)}: give one of each per descriptor dimension"
            )
        self.window_s = float(window_s)
        self.min_place_s = float(min_place_s)
        self.blur_ref_s = float(blur_ref_s)
        self.threshold = float(threshold)
        self.decide_every_s = float(decide_every_s)
        self.rule = MeanShiftRule(
            window=_ns(window_s),
            min_window_frames=int(min_window_frames),
            threshold=float(threshold),
            trim_dimensions=int(trim_dimensions),
            spread_ratio=float(spread_ratio),
            min_place=_ns(min_place_s),
            min_place_frames=int(min_place_frames),
            blur_drop=None if blur_drop is None else float(blur_drop),
            blur_ref=_ns(blur_ref_s),
            blur_ref_frames=int(blur_ref_frames),
            max_window_frames=int(max_window_frames),
            static_distance=None if static_distance is None else float(static_distance),
            static_hold=_ns(static_hold_s),
            gap=None if gap_s is None else _ns(gap_s),
            gap_ratio=float(gap_ratio),
            gap_factor=float(gap_factor),
        )
        self._scale: np.ndarray | None = None
        self._sharpness = np.zeros(0)
        self._first_ns: int | None = None
        self._last_index: int | None = None
        self._last_t = 0
        self._last_step: int | None = None
        self._seq = 0  # frames with a usable vector so far
        self._frames: dict[str, GrowableRows] = {}  # not yet gated, and the gate's context (_setup)
        self._frames_base = 0  # seq of the first of them
        self._gated = 0  # frames with seq < _gated have had their gate decided
        # the stream's latest intervals (gap rule): 16 are enough for a median that a few
        # dropped frames do not move, and few enough to follow a change of rate within seconds
        self._recent: collections.deque[int] = collections.deque(maxlen=RECENT_INTERVALS)
        # frames past the gate and the repeat rule (_setup)
        self._kept: dict[str, GrowableRows] = {}
        self._start_held: int | None = None  # time of the first kept frame, pauses not cut
        self._offset = 0  # kept position of the first of them
        self._next_stat = 1  # kept positions before this have their statistic
        self._next_peak = 1  # kept positions before this are decided
        self._anchor: np.ndarray | None = None  # the last frame not a repeat: repeats are of it
        self._prev_t = 0  # time of the previous gated-in frame (repeat and gap rules)
        self._cut = 0  # ns cut from the clock so far
        self._gaps_cut = 0  # of which by the gap rule (the ends' clock cuts only these)
        # intervals between the latest views that were not repeats (the repeat rule's hold)
        self._views: collections.deque[int] = collections.deque(maxlen=RECENT_INTERVALS)
        self._anchor_t = 0  # time of the anchor
        self._repeating = 0  # ns since the anchor spent in repeats of it
        self._decided: list[tuple[int, float, float]] = []
        self._judged = 0
        self._finished = False

    @property
    def latency_s(self) -> float:
        """Log time from a boundary to its decision, seconds (more where the frame floors hold)."""
        return self.blur_ref_s + self.window_s + self.min_place_s

    @property
    def boundaries_judged(self) -> int:
        """Boundaries whose statistic was computed so far (0 on a log shorter than two windows)."""
        return self._judged

    @property
    def buffered_frames(self) -> int:
        """Frames held in memory: bounded by the rule's span, whatever the log's length."""
        return sum(len(rows) for rows in (self._frames.get("t"), self._kept.get("clock")) if rows)

    # -- set-up ------------------------------------------------------------------------------------
    def check_dimension(self, dim: int) -> None:
        """Check that this detector can take ``dim``-dimensional vectors.

        What its first :meth:`update` checks, so that a caller can refuse its parameters before
        any frame (the pipeline does, before a log is opened).

        Raises
        ------
        DetectorError
            The reference scale or the bands do not have ``dim`` values, a scale value is not
            positive, or ``trim_dimensions`` would leave no value in the statistic.
        """
        if self.reference_scale is None or len(self.reference_scale) != dim:
            known = "none" if self.reference_scale is None else len(self.reference_scale)
            raise DetectorError(
                f"descriptor has {dim} values but the reference scale has {known}: pass "
                "reference_scale=... with one value per dimension (GIST: "
                "topolog.descriptors.gist.GIST_REFERENCE_SCALE)"
            )
        scale = np.asarray(self.reference_scale, dtype=np.float64)
        if not np.all(np.isfinite(scale) & (scale > 0)):
            raise DetectorError("every reference_scale value must be a positive number")
        if self.rule.trim_dimensions >= dim:
            raise DetectorError(
                f"trim_dimensions is {self.rule.trim_dimensions} but the descriptor has {dim} "
                "values: leave at least one in the statistic"
            )
        if self.rule.blur_drop is not None:
            if self.bands is None or len(self.bands) != dim:
                known = "none" if self.bands is None else len(self.bands)
                raise DetectorError(
                    f"the blur gate needs the band of each value: descriptor has {dim} values, "
                    f"bands {known}; pass bands=... (GIST: topolog.descriptors."
                    "GIST_DIMENSION_BANDS) or blur_drop=None"
                )

    def _setup(self, dim: int) -> None:
        self.check_dimension(dim)
        if self.rule.blur_drop is not None:
            assert self.bands is not None  # (check_dimension)
            self._sharpness = sharpness_weights(self.bands)
        self._scale = np.asarray(self.reference_scale, dtype=np.float64)

        def column(dtype: type, fill: float = 0) -> GrowableRows:
            return GrowableRows((), dtype, fill)

        def vectors(fill: float = 0) -> GrowableRows:
            return GrowableRows((dim,), np.float64, fill)

        self._frames = {
            "index": column(np.int64), "log_time": column(np.int64), "t": column(np.int64),
            "h": column(np.float64), "z": vectors(),
        }
        self._kept = {
            "index": column(np.int64), "log_time": column(np.int64), "clock": column(np.int64),
            "held": column(np.int64), "held_until": column(np.int64), "gap": column(np.bool_),
            "repeat": column(np.bool_), "z": vectors(),
            "stat": column(np.float64, np.nan),
            "bar": column(np.float64, np.nan), "shift": vectors(np.nan),
        }

    # -- the online interface ----------------------------------------------------------------------
    def update(self, index: int, log_time: int, vector: np.ndarray) -> list[Event]:
        """Feed one frame's descriptor.

        Parameters
        ----------
        index : int
            Frame index (increasing; gaps are allowed).
        log_time : int
            Log time, ns (a time earlier than the previous frame's is taken as equal to it).
        vector : (D,) float
            Positive descriptor values (raw GIST).

        Returns
        -------
        list of Event
            :class:`ChangePoint` events decided now (about :attr:`latency_s` after the change),
            :class:`Ignored` for frames found blurred, or one ``Ignored`` for this frame when its
            vector is not usable.
        """
        if self._finished:
            raise DetectorError("update called after finish")
        if self._last_index is not None and index <= self._last_index:
            raise DetectorError(
                f"frame indices must increase: got {index} after {self._last_index}"
            )
        self._last_index = index
        self._decided = []
        value = np.asarray(vector, dtype=np.float64).ravel()
        if self._scale is None:
            if value.size == 0:
                raise DetectorError("empty descriptor vector")
            self._setup(value.size)
        assert self._scale is not None
        if value.size != self._scale.size:
            raise DetectorError(
                f"descriptor has {value.size} values, earlier ones had {self._scale.size}"
            )
        with np.errstate(divide="ignore", invalid="ignore"):
            logs = np.log(value)
        if not np.all(np.isfinite(logs)):
            logger.debug("frame %d: descriptor not finite and positive, skipped", index)
            return [Ignored(index, REASON_NONFINITE)]
        if self._first_ns is None:
            self._first_ns = int(log_time)
        t = max(int(log_time) - self._first_ns, self._last_t)
        self._last_t = t
        h = float(logs @ self._sharpness) if self.rule.blur_drop is not None else 0.0
        frames = self._frames
        frames["index"].append(index)
        frames["log_time"].append(int(log_time))
        frames["t"].append(t)
        frames["h"].append(h)
        frames["z"].append(logs / self._scale)
        self._seq += 1
        if self._last_step is not None and t - self._last_step < _ns(self.decide_every_s):
            return []
        self._last_step = t
        return self._step(final=False)

    def finish(self) -> list[Event]:
        """End the stream: every boundary still open is decided now."""
        if self._finished:
            return []
        self._finished = True
        self._decided = []
        return self._step(final=True) if self._seq else []

    def trace(self) -> dict[str, object]:
        """Return what the last :meth:`update` (or :meth:`finish`) decided, for plotting.

        Returns
        -------
        dict
            ``index`` (the frame just fed), ``threshold`` (the absolute bar) and ``statistics``:
            ``[frame index, statistic, bar]`` for every boundary whose statistic became known at
            that call (the frame index is the first frame after the boundary; the statistic is
            known ``window_s`` plus the blur gate's delay after it). A boundary whose windows hold
            too few frames or reach beyond an end of the log has none.
        """
        return {
            "index": self._last_index,
            "threshold": self.threshold,
            "statistics": [[i, s, b] for i, s, b in self._decided],
        }

    @property
    def last_statistics(self) -> list[tuple[int, float, float]]:
        """``(frame index, statistic, bar)`` of each boundary the last call computed (``trace``)."""
        return list(self._decided)

    # -- internals ---------------------------------------------------------------------------------
    def _step(self, final: bool) -> list[Event]:
        events: list[Event] = []
        rule = self.rule
        eps = rule.static_distance
        frames, kept = self._frames, self._kept
        for j, sharp in self._gate(final):
            index = int(frames["index"].view[j])
            if not sharp:
                events.append(Ignored(index, REASON_BLURRED))
                continue
            t = int(frames["t"].view[j])
            z = frames["z"].view[j].copy()
            anchor = self._anchor
            dt = t - self._prev_t
            # a gap is cut from both clocks, within a pause too (the camera off while the robot
            # stands is not time of the pause)
            cut = rule.gap_cut(dt, self._recent) if anchor is not None else 0
            self._cut += cut
            self._gaps_cut += cut
            self._prev_t = t
            repeat = anchor is not None and eps is not None and _rms(z - anchor) < eps
            if repeat:
                # a repeat: a frame within the hold, skipped past it (a pause)
                self._repeating += dt - cut
                if dt > 0:
                    self._recent.append(dt)
                # the hold is at least static_hold: its median is needed only past that
                if (self._repeating > rule.static_hold
                        and self._repeating > rule.hold(self._views, self._recent)):
                    # skipped: the last kept frame stands for it on the ends' clock
                    kept["held_until"].view[-1] = t - self._gaps_cut
                    continue
            else:
                # what of a run of repeats lasted longer than the hold leaves the clock
                if self._repeating > rule.static_hold:
                    self._cut += max(0, self._repeating - rule.hold(self._views, self._recent))
                if anchor is not None and t > self._anchor_t:
                    self._views.append(t - self._anchor_t)
                self._anchor_t = t
                self._repeating = 0
                if anchor is not None and dt > 0:
                    self._recent.append(dt)
                self._anchor = z
            row: dict[str, object] = {
                "index": index, "log_time": int(frames["log_time"].view[j]),
                "clock": t - self._cut, "held": t - self._gaps_cut,
                "held_until": t - self._gaps_cut, "gap": cut > 0 and not repeat, "repeat": repeat,
                "z": z,
                "stat": np.nan, "bar": np.nan, "shift": np.nan,
            }
            for name, value in row.items():
                kept[name].append(value)
            if self._start_held is None:
                self._start_held = t - self._gaps_cut
        self._trim_frames()
        return events + self._advance(final)

    def _gate(self, final: bool) -> list[tuple[int, bool]]:
        """Frames whose blur gate can be decided now (positions in the frame buffer), decided."""
        rule = self.rule
        half = rule.blur_ref_frames // 2
        t, h = self._frames["t"].view, self._frames["h"].view
        n = t.size
        out = []
        while self._gated < self._seq:
            j = self._gated - self._frames_base
            if not final and (t[-1] <= t[j] + rule.blur_ref or n - 1 - j < half):
                break
            out.append((j, rule.sharp_enough(h, t, j)))
            self._gated += 1
        return out

    def _trim_frames(self) -> None:
        """Drop the frames an undecided blur gate no longer needs.

        An undecided gate needs the frames within ``blur_ref`` of the oldest undecided frame, and
        half the frame floor before it.
        """
        t = self._frames["t"].view
        if not t.size:
            return
        half = self.rule.blur_ref_frames // 2
        base = self._frames_base
        oldest = int(t[self._gated - base]) if self._gated < self._seq else int(t[-1])
        by_time = int(t.searchsorted(oldest - self.rule.blur_ref, side="left"))
        drop = max(0, min(by_time, self._gated - half - base))
        for rows in self._frames.values():
            rows.drop(drop)
        self._frames_base += drop

    def _advance(self, final: bool) -> list[Event]:
        """Compute the statistics whose windows are complete, then decide the boundaries."""
        kept = self._kept
        n = len(kept["clock"])
        if n < 2:
            return []
        rule = self.rule
        base = self._offset
        t = kept["clock"].view
        z = kept["z"].view
        stat, bar, shift = kept["stat"].view, kept["bar"].view, kept["shift"].view
        gap, index = kept["gap"].view, kept["index"].view
        last2 = 2 * int(t[-1])
        while self._next_stat - base < n:
            c = self._next_stat - base
            m2 = int(t[c - 1]) + int(t[c])
            # the right window's span and frame floor have arrived (then the statistic is the
            # one the whole log gives)
            if not final and (last2 <= m2 + 2 * rule.window or n - c <= rule.min_window_frames):
                break
            assert self._start_held is not None
            # the log's last frame so far, a repeat or kept: a pause at the end counts for it
            ends = (self._start_held, self._prev_t - self._gaps_cut)
            found = rule.statistic(z, t, c, bool(gap[c]), ends, kept["held"].view,
                                   kept["held_until"].view)
            if found is not None:
                stat[c], bar[c], shift[c] = found
                self._decided.append((int(index[c]), found[0], found[1]))
                self._judged += 1
            self._next_stat += 1
        mid2 = np.empty(n, np.int64)
        mid2[0] = 2 * t[0]
        mid2[1:] = t[1:] + t[:-1]
        events: list[Event] = []
        while self._next_peak < self._next_stat:
            c = self._next_peak - base
            lo, hi = rule.peak_span(mid2, c)
            if not final and (hi >= n - 1 or hi + base >= self._next_stat - 1):
                break  # the boundaries beside it are not all known yet
            if rule.is_change(stat, bar, lo, hi, c, kept["repeat"].view):
                events.append(self._change_point(c))
            self._next_peak += 1
        self._trim_kept(t, mid2)
        return events

    def _change_point(self, c: int) -> ChangePoint:
        """Return the change point at kept position ``c`` of the buffer."""
        kept = self._kept
        value = float(kept["stat"].view[c])
        moved = np.flatnonzero(np.abs(kept["shift"].view[c]) >= value)
        return ChangePoint(
            index=int(kept["index"].view[c]),
            log_time=int(kept["log_time"].view[c]),
            score=value,
            declared_at=int(self._last_index if self._last_index is not None else 0),
            dimensions=tuple(int(d) for d in moved),
        )

    def _trim_kept(self, t: np.ndarray, mid2: np.ndarray) -> None:
        """Drop the kept frames no undecided statistic or boundary can use any more.

        A statistic at ``c`` reads the frames from ``window`` before its midpoint (and the frame
        floor); a boundary ``c`` compares the statistics from ``min_place`` before its midpoint
        (and ``min_place_frames``): the oldest undecided ones bound what is kept.
        """
        rule = self.rule
        n = t.size
        base = self._offset
        c = self._next_stat - base  # the first statistic still to compute (n: a future frame)
        m2 = int(t[c - 1]) + int(t[c]) if c < n else 2 * int(t[-1])
        t2 = 2 * t
        by_stat = min(int(t2.searchsorted(m2 - 2 * rule.window, side="left")),
                      c - rule.min_window_frames)
        p = self._next_peak - base  # the first boundary still to decide
        centre = int(mid2[p]) if p < n else 2 * int(t[-1])
        j0 = int(mid2.searchsorted(centre - 2 * rule.min_place, side="right"))
        by_peak = min(j0, p - rule.min_place_frames + 1) - 1
        drop = max(0, min(by_stat, by_peak, n - 2))
        for rows in self._kept.values():
            rows.drop(drop)
        self._offset += drop


def _rms(d: np.ndarray) -> float:
    return math.sqrt(float(d @ d) / d.size)


def _ns(seconds: float) -> int:
    return int(round(float(seconds) * _NS))
