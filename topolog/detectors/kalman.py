"""Change points on a descriptor stream (Chapoulie, Rives, Filliat, IROS 2012).

Per-dimension Kalman mean-shift estimates with a Neyman-Pearson peak rule, fused across dimensions.

Per dimension, over a sliding window of ``w`` frames, a discrete Kalman filter (identity transition,
no control) estimates ``x = [mu_0, mu_1]``, the means of the first and second half of the window.
Its measurement is the pair of half-window sample means; each frame carries the paper's measurement
noise ``sigma`` (per frequency band), so a half-window mean of ``w / 2`` frames has variance
``sigma^2 / (w/2)`` (this reading of the paper is ours: the paper does not say what the filter
measures). ``k = mu_0 - mu_1`` is the mean shift. A peak of ``|k|`` above ``nu`` is a per-dimension
change point, placed at the instant of the peak minus the filter's delay (half a window plus the
Kalman lag, measured once on an ideal step response): the Neyman-Pearson argument gives the change
instant itself, not the alarm instant. A true change point needs ``min_dimensions`` dimensions whose
change instants agree within ``agreement`` frames; two fused change points are at least half a
window apart.

Every update is vectorised over the dimensions and costs constant time and memory.

The whole-array form :func:`topolog.detectors.arrays.kalman.kalman_events` returns exactly the
events this detector returns for the same input; both apply the rules of
:mod:`topolog.detectors.kalman_rules` (non-finite vectors, the frames remembered, the fusion of
per-dimension votes), and ``tests/detectors/arrays/test_match_online.py`` checks the equality on
random sequences (hypothesis) and on the fixtures' descriptors.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from topolog.detectors.checks import positive, whole
from topolog.detectors.events import Event
from topolog.detectors.kalman_rules import Vote, VoteFusion, non_finite, remembered
from topolog.errors import DetectorError

logger = logging.getLogger(__name__)

#: The paper's measurement noise standard deviations per GIST frequency band.
PAPER_MEASUREMENT_STD: dict[str, float] = {"low": 2.4, "medium": 3.2, "high": 3.6}
#: The paper's threshold on |k|, on its (unstated) descriptor scale.
PAPER_NU = 0.35
#: Working threshold on the log + median/MAD normalised scale at the paper's 20-frame window: the
#: pipeline's GIST detector's earlier default (it now runs a 10-frame window with nu 0.45:
#: ``PIPELINE_DEFAULTS`` in :mod:`topolog.pipeline.params`). Measured with
#: ``bench/accuracy/segment_real.py --data DIR --sweep`` over nu in 0.3..1.0 on the Pepper drive
#: and the Pepper topological-map keyframes at one set of defaults: offline F1 0.67 / 0.43 and
#: causal 0.38 / 0.57 at 0.6, falling on both sides. (A first look with a different prototype
#: filter had put it near 1.4; with this filter, whose Kalman smoothing lowers the peak of |k| to
#: ~0.75 of the step, 1.4 finds almost nothing on the drive.)
NORMALIZED_NU = 0.6
#: Longest window (and hold), frames: 100 s at 10 Hz, 33 s at 30 Hz, five times anything tuned on
#: real logs (README, "Accuracy"). The filter's set-up simulates a step over 14 windows and keeps
#: 4 windows of frames, so its cost grows with the window, not with the log.
MAX_WINDOW = 1000


def step_peak_delay(
    window: int, process_var: np.ndarray, measurement_var: np.ndarray
) -> np.ndarray:
    """Frames from an ideal step to the peak of the filter's ``|k|``, per dimension.

    Parameters
    ----------
    window : int
        Window length w (even).
    process_var, measurement_var : (D,) float64
        Process noise variance and half-mean measurement noise variance per dimension.

    Returns
    -------
    (D,) int64
        ``argmax_t |k_t| - c`` for a unit step whose first new frame is ``c``, with the filter in
        its steady state before the step.
    """
    half = window // 2
    pre, post = 10 * window, 4 * window
    signal = np.r_[np.zeros(pre), np.ones(post)]
    p = measurement_var.copy()
    x = np.zeros((2, process_var.shape[0]))
    best = np.zeros(process_var.shape[0])
    best_t = np.zeros(process_var.shape[0], dtype=np.int64)
    for t in range(window - 1, signal.shape[0]):
        z = np.array(
            [signal[t - window + 1 : t - half + 1].mean(), signal[t - half + 1 : t + 1].mean()]
        )
        p = p + process_var
        gain = p / (p + measurement_var)
        x = x + gain * (z[:, None] - x)
        p = (1.0 - gain) * p
        a = np.abs(x[0] - x[1])
        better = a > best
        best = np.where(better, a, best)
        best_t = np.where(better, t, best_t)
    return best_t - pre


#: step_peak_delay results by (window, process_var, measurement_var): the delay is a pure function
#: of the filter setting and costs milliseconds, which a parameter sweep would pay on every run.
_DELAY_CACHE: dict[tuple[int, bytes, bytes], np.ndarray] = {}


def _cached_step_peak_delay(
    window: int, process_var: np.ndarray, measurement_var: np.ndarray
) -> np.ndarray:
    """:func:`step_peak_delay`, remembered for the last few filter settings."""
    key = (window, process_var.tobytes(), measurement_var.tobytes())
    delay = _DELAY_CACHE.get(key)
    if delay is None:
        if len(_DELAY_CACHE) >= 64:
            _DELAY_CACHE.clear()
        delay = _DELAY_CACHE[key] = step_peak_delay(window, process_var, measurement_var)
    return delay.copy()


@dataclass(frozen=True)
class FilterSetting:
    """The filter of one detector setting on ``D``-dimensional vectors.

    Attributes
    ----------
    window : int
        Window length w.
    process_var : (D,) float64
        Process noise variance of every mean, ``process_std ** 2``.
    measurement_var : (D,) float64
        Variance of a half-window mean, ``measurement_std ** 2 / (w / 2)`` per dimension.
    delay : (D,) int64
        Frames from an ideal step to the peak of ``|k|`` (:func:`step_peak_delay`).
    """

    window: int
    process_var: np.ndarray
    measurement_var: np.ndarray
    delay: np.ndarray

    @property
    def key(self) -> tuple[int, bytes, bytes]:
        """Identity of the filter: equal keys, the same filter output bit for bit.

        The key is ``(window, process variance bytes, measurement variance bytes)``.
        """
        return (self.window, self.process_var.tobytes(), self.measurement_var.tobytes())

    @property
    def keep(self) -> int:
        """Internal positions whose frame index and log time are remembered (the memory rule).

        The rule is :func:`~topolog.detectors.kalman_rules.remembered`: change instants lie in the
        past, by up to the delay plus the hold.
        """
        return 4 * self.window + int(self.delay.max())


class KalmanChangeDetector:
    """Online change-point detector (Chapoulie, Rives, Filliat, IROS 2012).

    Returns exactly the events that the whole-array form
    :func:`topolog.detectors.arrays.kalman.kalman_events` returns for the same input (tested by
    ``tests/detectors/arrays/test_match_online.py``, with hypothesis); the rules both apply are in
    :mod:`topolog.detectors.kalman_rules`.

    Parameters
    ----------
    window : int, default 20
        Sliding window w, frames (even). Paper: 20.
    process_std : float, default 0.2
        Process noise standard deviation of every mean. Paper: 0.2.
    measurement_std : mapping band -> float, or float, default {"low": 2.4, "medium": 3.2, ...}
        Measurement noise standard deviation of one frame, per band of ``bands`` (or one value for
        every dimension). Paper ({"low": 2.4, "medium": 3.2, "high": 3.6}): 2.4 / 3.2 / 3.6 for the
        low / medium / high frequency GIST dimensions.
    bands : sequence of str, optional
        Band of each dimension, e.g. ``topolog.descriptors.GIST_DIMENSION_BANDS`` for the 18 GIST
        values (what the pipeline passes). The detector takes vectors whatever made them, so it
        does not guess: with ``measurement_std`` given per band (the default) the first
        :meth:`update` raises :class:`~topolog.errors.DetectorError` unless ``bands`` has one band
        per value. Not needed when ``measurement_std`` is one number. In a run's recorded
        parameters ``kalman.bands`` stays ``null`` when the pipeline passed the GIST bands.
    nu : float, default 0.35
        Threshold on ``|k|``. Paper: 0.35 on its unstated descriptor scale; on the log + median/MAD
        normalised scale the working value is :data:`NORMALIZED_NU`.
    min_dimensions : int, default 6
        Dimensions that must agree for a true change point. Paper: 6 (of 18).
    agreement : int, default 10
        Largest spread, in frames, of the agreeing dimensions' change instants (half a window: the
        paper's "close location" is not given; 10 beat 5 on the real drive, see
        :data:`NORMALIZED_NU`).
    hold : int, optional
        A per-dimension peak is final once ``|k|`` has not exceeded it for this many frames (or has
        fallen below ``nu``); default half a window. Bounds the detection delay.
    """

    def __init__(
        self,
        *,
        window: int = 20,
        process_std: float = 0.2,
        measurement_std: Mapping[str, float] | float = PAPER_MEASUREMENT_STD,
        bands: Sequence[str] | None = None,
        nu: float = PAPER_NU,
        min_dimensions: int = 6,
        agreement: int = 10,
        hold: int | None = None,
    ) -> None:
        if (isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 4
                or window % 2 or window > MAX_WINDOW):
            raise DetectorError(
                f"window must be an even number of frames from 4 to {MAX_WINDOW}, got {window!r}"
            )
        positive("process_std", process_std)
        stds = (measurement_std.values() if isinstance(measurement_std, Mapping)
                else [measurement_std])
        for std in stds:
            positive("measurement_std", std)
        positive("nu", nu)
        whole("min_dimensions", min_dimensions, 1)
        if bands is not None and min_dimensions > len(bands):
            raise DetectorError(
                f"min_dimensions ({min_dimensions}) must be at most the {len(bands)} dimensions "
                "of the descriptor: no change point could ever be declared"
            )
        whole("agreement", agreement, 0)
        if hold is not None:
            whole("hold", hold, 1, MAX_WINDOW)
        self.window = window
        self.half = window // 2
        self.process_std = float(process_std)
        self.measurement_std = measurement_std
        self.bands = None if bands is None else tuple(bands)
        self.nu = float(nu)
        self.min_dimensions = min_dimensions
        self.agreement = agreement
        self.hold = self.half if hold is None else int(hold)
        if not 1 <= self.hold <= MAX_WINDOW:
            raise DetectorError(f"hold must be from 1 to {MAX_WINDOW} frames, got {hold}")
        self.separation = self.half
        self._dim: int | None = None
        self._t = 0  # internal position: number of finite vectors fed so far
        self._last_index: int | None = None
        self._finished = False

    # -- set-up once the dimension is known
    # ------------------------------------------------------------

    @property
    def fresh(self) -> bool:
        """True until the first :meth:`update` or :meth:`finish`."""
        return not self._finished and self._dim is None

    def filter_setting(self, dim: int) -> FilterSetting:
        """Return the filter this detector runs on ``dim``-dimensional vectors (the same floats).

        Parameters
        ----------
        dim : int
            Dimensions of the vectors.

        Returns
        -------
        FilterSetting

        Raises
        ------
        DetectorError
            ``measurement_std`` and ``bands`` do not give one noise value per dimension.
        """
        q = np.full(dim, self.process_std**2)
        r = self._measurement_std(dim) ** 2 / self.half
        return FilterSetting(self.window, q, r, _cached_step_peak_delay(self.window, q, r))

    def vote_fusion(self) -> VoteFusion:
        """Return a fresh fusion rule with this detector's settings.

        They are ``window``, ``min_dimensions``, ``agreement`` and ``separation`` (half a window).
        """
        return VoteFusion(
            window=self.window,
            min_dimensions=self.min_dimensions,
            agreement=self.agreement,
            separation=self.separation,
        )

    def _measurement_std(self, dim: int) -> np.ndarray:
        if isinstance(self.measurement_std, (int, float)):
            if self.measurement_std <= 0:
                raise DetectorError(f"measurement_std must be > 0, got {self.measurement_std}")
            return np.full(dim, float(self.measurement_std))
        bands = self.bands
        if bands is None:
            raise DetectorError(
                "measurement_std is given per band but the detector has no bands: pass bands=... "
                "with one band per value (GIST: topolog.descriptors.GIST_DIMENSION_BANDS), or one "
                "measurement_std for all"
            )
        if len(bands) != dim:
            raise DetectorError(
                f"descriptor has {dim} values but {len(bands)} bands are known: "
                "pass bands=... with one band per value, or one measurement_std for all"
            )
        unknown = sorted(set(bands) - set(self.measurement_std))
        if unknown:
            raise DetectorError(f"no measurement_std for band(s) {unknown}")
        std = np.array([float(self.measurement_std[b]) for b in bands])
        if np.any(std <= 0):
            raise DetectorError("every measurement_std must be > 0")
        return std

    def _setup(self, dim: int) -> None:
        setting = self.filter_setting(dim)
        self._dim = dim
        w = self.window
        self._q = setting.process_var
        self._r = setting.measurement_var
        self._delay = setting.delay
        self._median_delay = int(np.median(self._delay))
        self._trace_at = (0, False)
        self._buffer = np.zeros((w, dim))
        self._sum0 = np.zeros(dim)
        self._sum1 = np.zeros(dim)
        # Frame index and log time of the last few positions (change instants lie in the past).
        self._keep = setting.keep
        self._indices = np.zeros(self._keep, dtype=np.int64)
        self._times = np.zeros(self._keep, dtype=np.int64)
        self._x: tuple[np.ndarray, np.ndarray] | None = None
        self._p = self._r.copy()
        self._k = np.zeros(dim)
        self._in_exc = np.zeros(dim, dtype=bool)
        self._spent = np.zeros(dim, dtype=bool)
        self._sign = np.zeros(dim)
        self._peak = np.zeros(dim)
        self._peak_t = np.zeros(dim, dtype=np.int64)
        self._fusion = self.vote_fusion()

    # -- the online interface
    # ---------------------------------------------------------------------------

    def update(self, index: int, log_time: int, vector: np.ndarray) -> list[Event]:
        """Feed one frame's descriptor.

        Parameters
        ----------
        index : int
            Frame index (increasing; gaps are allowed).
        log_time : int
            Log time, ns.
        vector : (D,) float
            Descriptor, normalised (see :mod:`topolog.detectors.normalize`).

        Returns
        -------
        list of Event
            :class:`ChangePoint` events declared at this frame, or one :class:`Ignored` when the
            vector is not finite (it is skipped).
        """
        if self._finished:
            raise DetectorError("update called after finish")
        if self._last_index is not None and index <= self._last_index:
            raise DetectorError(
                f"frame indices must increase: got {index} after {self._last_index}"
            )
        self._last_index = index
        value = np.asarray(vector, dtype=np.float64).ravel()
        if self._dim is None:
            if value.size == 0:
                raise DetectorError("empty descriptor vector")
            self._setup(value.size)
        if value.size != self._dim:
            raise DetectorError(f"descriptor has {value.size} values, earlier ones had {self._dim}")
        if not np.all(np.isfinite(value)):
            logger.debug("frame %d: non-finite descriptor skipped", index)
            return [non_finite(index)]
        return self._step(index, log_time, value)

    def finish(self) -> list[Event]:
        """Flush: peaks still open at the end of the stream are final now."""
        if self._finished or self._dim is None:
            self._finished = True
            return []
        self._finished = True
        open_peaks = self._in_exc & ~self._spent
        votes = self._votes_for(open_peaks, self._t - 1)
        self._in_exc[:] = False
        return self._fuse(votes, self._t - 1, self._last_index or 0)

    def trace(self) -> dict[str, object]:
        """Return internal values for the frame just updated, for a plottable channel.

        Returns
        -------
        dict
            ``index`` (the frame just updated), ``ready`` (False until the window is full: then
            ``k`` is all zeros), ``k`` (D floats: ``mu_0 - mu_1`` for the window ending at
            ``index``), ``abs_k_peak`` (D floats: the open peak of ``|k|`` per dimension, 0 when
            none), ``threshold`` (``nu``), ``instant_index`` (the frame a peak of ``k`` now would be
            dated to: ``index`` minus the median filter delay), ``pending_votes`` (per-dimension
            change points awaiting agreement).
        """
        if self._dim is None:
            return {}
        index, ready = self._trace_at
        return {
            "index": index,
            "ready": ready,
            "k": self._k.tolist(),
            "abs_k_peak": np.where(self._in_exc, self._peak, 0.0).tolist(),
            "threshold": self.nu,
            "instant_index": self._index_at(self._t - 1 - self._median_delay),
            "pending_votes": self._fusion.pending,
        }

    # -- internals
    # --------------------------------------------------------------------------------------

    def _step(self, index: int, log_time: int, value: np.ndarray) -> list[Event]:
        t = self._t
        w, half = self.window, self.half
        slot = t % self._keep
        self._indices[slot] = index
        self._times[slot] = log_time
        # Running half-window sums: the frame leaving the second half enters the first.
        if t >= half:
            mid = self._buffer[(t - half) % w]
            self._sum1 += value - mid
            self._sum0 += mid
        else:
            self._sum1 += value
        if t >= w:
            self._sum0 -= self._buffer[t % w]
        self._buffer[t % w] = value
        if t % 1024 == 1023:  # re-add exactly now and then so float round-off cannot drift
            self._resum(t)
        self._t = t + 1
        events: list[Event] = []
        ready = t >= w - 1
        if ready:
            z0, z1 = self._sum0 / half, self._sum1 / half
            if self._x is None:
                self._x = (z0, z1)
            else:
                self._p = self._p + self._q
                gain = self._p / (self._p + self._r)
                x0, x1 = self._x
                self._x = (x0 + gain * (z0 - x0), x1 + gain * (z1 - x1))
                self._p = (1.0 - gain) * self._p
            self._k = self._x[0] - self._x[1]
            events = self._fuse(self._peaks(t), t, index)
        self._trace_at = (index, ready)
        return events

    def _resum(self, t: int) -> None:
        w, half = self.window, self.half
        positions = np.arange(t - w + 1, t + 1) % w
        self._sum0 = self._buffer[positions[:half]].sum(axis=0)
        self._sum1 = self._buffer[positions[half:]].sum(axis=0)

    def _peaks(self, t: int) -> list[Vote]:
        """Track each dimension's excursion of |k| above nu; return the peaks that became final."""
        a = np.abs(self._k)
        sign = np.sign(self._k)
        above = a > self.nu
        # An excursion ends when |k| falls below nu or k changes sign.
        ending = self._in_exc & (~above | (sign != self._sign))
        votes = self._votes_for(ending & ~self._spent, t)
        self._in_exc &= ~ending
        starting = above & ~self._in_exc
        self._in_exc |= starting
        self._spent &= ~starting
        self._sign = np.where(starting, sign, self._sign)
        rising = self._in_exc & ~self._spent & (starting | (a > self._peak))
        self._peak = np.where(rising, a, self._peak)
        self._peak_t = np.where(rising, t, self._peak_t)
        held = self._in_exc & ~self._spent & (t - self._peak_t >= self.hold)
        votes.extend(self._votes_for(held, t))
        self._spent |= held
        return votes

    def _votes_for(self, mask: np.ndarray, t: int) -> list[Vote]:
        if not mask.any():
            return []
        dims = np.flatnonzero(mask)
        instants = self._peak_t[dims] - self._delay[dims]
        return [
            Vote(int(i), int(d), float(p), t)
            for i, d, p in zip(instants, dims, self._peak[dims], strict=True)
        ]

    def _index_at(self, position: int) -> int:
        """Frame index at an internal position (clamped to the positions still remembered)."""
        return int(self._indices[remembered(position, self._t, self._keep) % self._keep])

    def _frame_at(self, position: int) -> tuple[int, int]:
        """Frame index and log time at an internal position (the memory rule)."""
        slot = remembered(position, self._t, self._keep) % self._keep
        return int(self._indices[slot]), int(self._times[slot])

    def _fuse(self, new_votes: list[Vote], t: int, index: int) -> list[Event]:
        """Add per-dimension votes; declare a change where enough dimensions agree."""
        return self._fusion.add(new_votes, t, index, self._frame_at)
