"""Bubble-space place detection with reliability checks: informativeness, coherency, plenitude.

* Informativeness: a frame is ignored if, for a checked feature, its mean deformation ``eta_00`` is
  below ``tau_1`` or its surface variance is below ``tau_2`` (per-feature thresholds; the paper
  checks depth and intensity).
* Coherency: the chi-square distance between the descriptors of consecutive informative frames; the
  later frame of a pair is incoherent if the distance exceeds ``tau_3``.
* Temporal windows and plenitude: :class:`~topolog.detectors.coherency.CoherencyWindows`.

The paper's best ImageCLEF setting is ``tau_3 = 10, tau_n = 5, tau_w = 3, tau_p = 1`` on the paper's
descriptor scale. How ``tau_3`` maps to topolog's bubble descriptor is ``distance_scale``:

* ``"relative"`` (the default): a distance is divided by the median distance of the last
  ``history`` consecutive informative pairs, so ``tau_3 = 10`` reads "ten times the usual
  frame-to-frame change". The scale of chi-square distances on bubble surfaces depends on how much
  of the sphere the camera sees (a 60-degree perspective camera deforms ~2% of it, a panorama all
  of it: ~50x larger distances for the same scene change) and on the frame rate; a fixed scale
  measured on one camera fires on every frame of another. On the real Pepper drive the fixed
  mapping below put tau_3 at ~10x the median, which is what the relative scale does everywhere.
* a number: distances are multiplied by it (:data:`DISTANCE_SCALE` reproduces the fixed mapping
  measured on perspective cameras).

The whole-array form :func:`topolog.detectors.arrays.bubble.bubble_events` returns exactly the
events :class:`BubblePlaceDetector` returns for the same input; it shares the rules through the
detector's public pieces (:meth:`~BubblePlaceDetector.informativeness_limits`,
:meth:`~BubblePlaceDetector.uninformative_reason`, :attr:`~BubblePlaceDetector.windows`,
:func:`chi_square_rows`, :meth:`~BubblePlaceDetector.resume_from`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from topolog.detectors.checks import at_least_zero, positive
from topolog.detectors.coherency import CoherencyWindows
from topolog.detectors.events import Event, Ignored
from topolog.errors import DetectorError

#: Reason prefix of :class:`Ignored` for an uninformative frame (``uninformative:<feature>``).
REASON_UNINFORMATIVE = "uninformative"
#: Reason given in :class:`Ignored` for a vector with NaN or infinite values.
REASON_NON_FINITE = "non-finite descriptor"

#: Factor by which topolog's chi-square distances are multiplied before the comparison with tau_3,
#: so that the paper's tau_3 = 10 stands for a chi-square of 1e-3 on topolog's bubble descriptor
#: (:mod:`topolog.descriptors.bubble`, whose surfaces deform by ~1% on average). Measured with
#: ``bench/accuracy/bubble_scale.py``: consecutive-frame chi-square on the real Pepper drive (10
#: Hz-like, no depth) has median 1e-4, 95th percentile 1.2e-3, 99th 2e-3; on the 7-Scenes kitchen
#: (RGB-D) 2e-4 / 3.2e-3 / 8.7e-3. At 1e-3 the drive's transitions fall at 59-73 and 150-153 (by-eye
#: changes ~70 and ~142) with one false one at 44-48; scale 5000 found none, 2000 none.
DISTANCE_SCALE = 10_000.0

#: ``distance_scale`` value for distances relative to the recent median (see the module docs).
RELATIVE = "relative"
#: Most distances the relative scale keeps (50x the default 200): its median is taken at every
#: frame, so the cost of a frame grows with the history.
MAX_HISTORY = 10_000

Thresholds = Mapping[str, float] | Sequence[float] | float | None

#: Default informativeness thresholds: a frame whose intensity surface is (nearly) undeformed or
#: flat is ignored (a black or uniform image: lens cap, lights off). About a tenth of the medians
#: measured on real frames by ``bench/accuracy/bubble_scale.py`` (intensity eta_00 0.016-0.017,
#: variance 0.0078-0.0083 on the Pepper drive, rtabmap and 7-Scenes). Depth is not checked by
#: default, because a stream without depth has an undeformed depth surface on every frame; pass e.g.
#: ``tau_1={"depth": 0.001, "intensity": 0.001}`` for an RGB-D stream.
DEFAULT_TAU_1: Mapping[str, float] = {"intensity": 0.001}
DEFAULT_TAU_2: Mapping[str, float] = {"intensity": 0.0001}


#: Rows per chunk of :func:`chi_square_rows` (bounds its temporaries to a few MB).
_CHUNK = 512


def _chi_square_terms(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the terms ``(a - b)^2 / (|a| + |b|)`` of the chi-square distance (0 at ``a = b = 0``).

    They lie along the last axis and are elementwise: the same floats whatever the shape.
    """
    diff = a - b
    denom = np.abs(a) + np.abs(b)
    positive = denom > 0
    safe = np.where(positive, denom, 1.0)
    return np.where(positive, diff * diff / safe, 0.0)


def chi_square_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Chi-square distance ``sum((a - b)^2 / (|a| + |b|))`` (terms with ``a = b = 0`` count 0).

    For non-negative vectors (bubble invariants) this is ``sum (a - b)^2 / (a + b)`` over the
    entries where ``a + b > 0``; the absolute values keep it a distance for signed descriptors.

    Parameters
    ----------
    a, b : (D,) float
        Descriptors.

    Returns
    -------
    float
        In ``[0, sum|a| + sum|b|]``; 0 for equal vectors.
    """
    return float(np.sum(_chi_square_terms(a, b)))


def chi_square_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise :func:`chi_square_distance`, the same floats as the pair form row by row.

    The terms are the same elementwise floats, and each row is summed along its contiguous axis as
    ``np.sum`` sums a ``(D,)`` vector (numpy's pairwise summation), so the whole-array detector
    finds exactly the distances of the online one.

    Parameters
    ----------
    a, b : (P, D) float64, C-contiguous
        Later and earlier descriptors of each pair.

    Returns
    -------
    (P,) float64
    """
    out = np.empty(a.shape[0])
    for lo in range(0, a.shape[0], _CHUNK):
        terms = _chi_square_terms(a[lo : lo + _CHUNK], b[lo : lo + _CHUNK])
        out[lo : lo + _CHUNK] = np.sum(terms, axis=1)
    return out


def _thresholds(name: str, value: Thresholds, names: Sequence[str] | None, n: int) -> np.ndarray:
    """Per-feature thresholds as an ``(n,)`` array (``-inf`` where a feature is not checked)."""
    if value is None:
        return np.full(n, -np.inf)
    if isinstance(value, (int, float)):
        return np.full(n, float(value))
    if isinstance(value, Mapping):
        if names is None:
            raise DetectorError(
                f"{name} is given per feature name but the detector has no feature_names: pass "
                "feature_names=... (bubble space: topolog.descriptors.bubble.FEATURE_NAMES)"
            )
        unknown = sorted(set(value) - set(names))
        if unknown:
            raise DetectorError(f"{name} names unknown feature(s) {unknown}; known: {list(names)}")
        return np.array([float(value.get(f, -np.inf)) for f in names])
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (n,):
        raise DetectorError(f"{name} has {array.size} values, the frame has {n} features")
    return array


@dataclass(frozen=True)
class BubbleDetectorState:
    """What a :class:`BubblePlaceDetector` carries from one frame to the next, windows aside.

    The temporal windows are not part of it: they are :attr:`BubblePlaceDetector.windows`.

    Attributes
    ----------
    last_index : int or None
        Index of the last frame fed (None before the first).
    previous : (D,) float64 or None
        Descriptor of the last informative frame: the next distance is to it.
    recent : tuple of float
        The relative scale's last ``history`` raw distances, oldest first (empty on a fixed
        scale).
    """

    last_index: int | None = None
    previous: np.ndarray | None = None
    recent: tuple[float, ...] = ()


class BubblePlaceDetector:
    """Online place detector on bubble descriptors with reliability checks.

    Returns exactly the events that the whole-array form
    :func:`topolog.detectors.arrays.bubble.bubble_events` returns for the same input (tested by
    ``tests/detectors/arrays/test_match_online.py``, with hypothesis).

    Parameters
    ----------
    tau_1 : mapping feature -> float, sequence, float or None, default {"intensity": 0.001}
        Least mean deformation ``eta_00`` of an informative frame, per feature (None: not checked; a
        mapping checks only the features it names). The default: :data:`DEFAULT_TAU_1`.
    tau_2 : mapping feature -> float, sequence, float or None, default {"intensity": 0.0001}
        Least surface variance of an informative frame, per feature (:data:`DEFAULT_TAU_2`).
    tau_3 : float, default 10.0
        A frame whose scaled chi-square distance to the previous informative frame exceeds it is
        incoherent. Paper (best ImageCLEF setting): 10, on the paper's descriptor scale.
    tau_n : int, default 5
        Largest gap between two incoherent frames of one window. Paper: 5.
    tau_w : int, default 3
        Least ``e - s`` of a transition window. Paper: 3.
    tau_p : int, default 1
        Least frames of a place (plenitude). Paper: 1.
    distance_scale : float or "relative", default "relative"
        ``"relative"``: chi-square distances are divided by the median of the last ``history``
        ones before the comparison with ``tau_3`` (a frame is coherent until ``min_history``
        distances are known); a number: they are multiplied by it. See the module docs.
    history : int, default 200
        Consecutive informative pairs whose median distance is the relative scale (not from the
        paper: long enough to span several places at a few frames per second, short enough to
        follow a change of environment).
    min_history : int, default 10
        Distances needed before any frame can be judged incoherent on the relative scale.
    feature_names : sequence of str, optional
        Names of the features of ``eta00`` / ``variance``, e.g.
        ``topolog.descriptors.bubble.FEATURE_NAMES`` (what the pipeline passes). The detector takes
        vectors whatever made them, so it does not guess: thresholds given per feature name (the
        defaults are) raise :class:`~topolog.errors.DetectorError` at the first checked frame
        without names, and :class:`Ignored` reasons name features by position. In a run's
        recorded parameters ``bubble_detector.feature_names`` stays ``null`` when the pipeline
        passed the bubble descriptor's names.
    """

    def __init__(
        self,
        *,
        tau_1: Thresholds = DEFAULT_TAU_1,
        tau_2: Thresholds = DEFAULT_TAU_2,
        tau_3: float = 10.0,
        tau_n: int = 5,
        tau_w: int = 3,
        tau_p: int = 1,
        distance_scale: float | str = RELATIVE,
        history: int = 200,
        min_history: int = 10,
        feature_names: Sequence[str] | None = None,
    ) -> None:
        positive("tau_3", tau_3)
        if isinstance(distance_scale, str):
            if distance_scale != RELATIVE:
                raise DetectorError(
                    f"distance_scale must be a positive number or {RELATIVE!r}, "
                    f"got {distance_scale!r}"
                )
        else:
            positive("distance_scale", distance_scale)
        for name, thresholds in (("tau_1", tau_1), ("tau_2", tau_2)):  # (None: no check)
            values = [] if thresholds is None else (
                thresholds.values() if isinstance(thresholds, Mapping) else
                thresholds if isinstance(thresholds, (list, tuple)) else [thresholds])
            for value in values:
                at_least_zero(name, value)
        if not 1 <= history <= MAX_HISTORY or not 1 <= min_history <= history:
            raise DetectorError(
                f"need 1 <= min_history <= history <= {MAX_HISTORY}, got "
                f"min_history={min_history}, history={history}"
            )
        self.tau_1 = tau_1
        self.tau_2 = tau_2
        self.tau_3 = float(tau_3)
        self.relative = distance_scale == RELATIVE
        self.distance_scale = 1.0 if self.relative else float(distance_scale)
        self.history = int(history)
        self.min_history = int(min_history)
        self._recent: deque[float] = deque(maxlen=self.history)
        self.feature_names = None if feature_names is None else tuple(feature_names)
        self._windows = CoherencyWindows(tau_n=tau_n, tau_w=tau_w, tau_p=tau_p)
        self._previous: np.ndarray | None = None
        self._last_index: int | None = None
        self._finished = False
        self._limits: tuple[np.ndarray, np.ndarray] | None = None
        self._trace: dict[str, object] = {}

    @property
    def windows(self) -> CoherencyWindows:
        """The temporal-window rule this detector feeds its informative frames to."""
        return self._windows

    @property
    def fresh(self) -> bool:
        """True until the first :meth:`update` (or :meth:`resume_from`)."""
        return self._last_index is None and self._previous is None

    def state(self) -> BubbleDetectorState:
        """Return the frame-to-frame state (a copy), without the temporal windows."""
        return BubbleDetectorState(
            last_index=self._last_index,
            previous=None if self._previous is None else self._previous.copy(),
            recent=tuple(self._recent),
        )

    def resume_from(self, state: BubbleDetectorState) -> None:
        """Carry on from ``state`` as if the frames that led to it had been fed.

        The whole-array form hands its final state over this way; the temporal windows were fed
        directly.

        Parameters
        ----------
        state : BubbleDetectorState
            As :meth:`state` returns it; its ``previous`` descriptor is copied.
        """
        self._last_index = state.last_index
        self._previous = None if state.previous is None else np.array(state.previous, np.float64)
        self._recent.clear()
        self._recent.extend(state.recent)

    def informativeness_limits(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Return the per-feature thresholds ``(tau_1, tau_2)`` for frames of ``n`` features.

        Parameters
        ----------
        n : int
            Features per frame (the size of ``eta00`` and ``variance``).

        Returns
        -------
        tau_1, tau_2 : (n,) float64
            ``-inf`` where a feature is not checked. Kept for the next call with the same ``n``:
            do not modify them.

        Raises
        ------
        DetectorError
            A threshold names features and the detector has no ``feature_names``, names unknown
            ones, or has not ``n`` values.
        """
        if self._limits is None or self._limits[0].size != n:
            self._limits = (
                _thresholds("tau_1", self.tau_1, self.feature_names, n),
                _thresholds("tau_2", self.tau_2, self.feature_names, n),
            )
        return self._limits

    def uninformative_reason(self, features: Iterable[int]) -> str:
        """Return the :class:`Ignored` reason for a frame whose ``features`` fail the check.

        Parameters
        ----------
        features : iterable of int
            Indices of the features that fail the informativeness check.

        Returns
        -------
        str
            ``uninformative:<name>,<name>...``, a feature's position standing for its name when
            the detector has no name for it.
        """
        names = self.feature_names
        labels = (names[i] if names and i < len(names) else str(i) for i in features)
        return f"{REASON_UNINFORMATIVE}:{','.join(labels)}"

    def _uninformative(self, eta00: np.ndarray | None, variance: np.ndarray | None) -> list[int]:
        """Return the indices of the features that fail the informativeness check."""
        if eta00 is None and variance is None:
            return []
        n = (eta00 if eta00 is not None else variance).size  # type: ignore[union-attr]
        tau_1, tau_2 = self.informativeness_limits(n)
        bad = np.zeros(n, dtype=bool)
        if eta00 is not None:
            bad |= np.asarray(eta00, dtype=np.float64).ravel() < tau_1
        if variance is not None:
            bad |= np.asarray(variance, dtype=np.float64).ravel() < tau_2
        return [int(i) for i in np.flatnonzero(bad)]

    def update(
        self,
        index: int,
        log_time: int,
        vector: np.ndarray,
        *,
        eta00: np.ndarray | None = None,
        variance: np.ndarray | None = None,
    ) -> list[Event]:
        """Feed one frame.

        Parameters
        ----------
        index : int
            Frame index (increasing; gaps allowed).
        log_time : int
            Log time, ns.
        vector : (D,) float
            Bubble descriptor (rotation invariants).
        eta00, variance : (F,) float, optional
            Mean deformation and surface variance per feature, for the informativeness check.

        Returns
        -------
        list of Event
            :class:`Ignored` (uninformative, incoherent noise, plenitude), :class:`Transition` and
            :class:`~topolog.detectors.events.PlaceStarted` events decided at this frame.
        """
        if self._finished:
            raise DetectorError("update called after finish")
        if self._last_index is not None and index <= self._last_index:
            raise DetectorError(
                f"frame indices must increase: got {index} after {self._last_index}"
            )
        self._last_index = index
        value = np.asarray(vector, dtype=np.float64).ravel()
        if self._previous is not None and value.shape != self._previous.shape:
            raise DetectorError(
                f"descriptor has {value.size} values, earlier ones had {self._previous.size}"
            )
        trace: dict[str, object] = {
            "index": index,
            "distance": 0.0,
            "tau_3": self.tau_3,
            "informative": False,
            "coherent": True,
        }
        if not np.all(np.isfinite(value)):
            self._trace = trace
            return [Ignored(index, REASON_NON_FINITE)]
        bad = self._uninformative(eta00, variance)
        if bad:
            self._trace = trace
            return [Ignored(index, self.uninformative_reason(bad))]
        distance = raw = 0.0
        if self._previous is not None:
            raw = chi_square_distance(value, self._previous)
            distance = self.scaled(raw)
        self._previous = value
        incoherent = distance > self.tau_3
        events = self._windows.update(index, incoherent, log_time)
        trace.update(
            distance=distance,
            raw_distance=raw,
            informative=True,
            coherent=not incoherent,
            window=list(self._windows.window) if self._windows.window else None,
        )
        self._trace = trace
        return events

    def scaled(self, raw: float) -> float:
        """Return the distance compared with ``tau_3`` for a raw chi-square distance.

        On the relative scale this also appends ``raw`` to the history of recent distances; before
        ``min_history`` of them the result is 0.

        Parameters
        ----------
        raw : float
            Chi-square distance of a frame to the previous informative frame.

        Returns
        -------
        float
            ``raw`` times ``distance_scale``, or ``raw`` over the median of the recent distances
            (relative scale; ``inf`` when that median is 0 and ``raw`` is not).
        """
        if not self.relative:
            return self.distance_scale * raw
        recent = self._recent
        if len(recent) < self.min_history:
            distance = 0.0
        else:
            median = float(np.median(np.fromiter(recent, dtype=np.float64, count=len(recent))))
            distance = raw / median if median > 0 else (0.0 if raw == 0 else math.inf)
        recent.append(raw)
        return distance

    def finish(self) -> list[Event]:
        """Close the open window and the last place (a second call returns nothing)."""
        if self._finished:
            return []
        self._finished = True
        return self._windows.finish()

    def trace(self) -> dict[str, object]:
        """Return internal values for the frame just updated, for a plottable channel.

        The keys: ``index``, ``distance`` (scaled chi-square to the previous informative frame, the
        value compared with ``tau_3``; 0 for the first), ``raw_distance`` (unscaled), ``tau_3``,
        ``informative``, ``coherent`` and ``window`` (the open window ``[s, e]`` or None); an
        ignored frame has no ``raw_distance`` or ``window``.
        """
        return dict(self._trace)
