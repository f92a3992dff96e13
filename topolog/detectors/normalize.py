"""Normalisation of descriptor vectors before a change detector, as its own small stage.

The Chapoulie et al. (IROS 2012) noise values and threshold presume a descriptor scale that the
paper does not give; used on raw GIST values the threshold ``nu = 0.35`` fires every half window or
never, depending on the implementation. Putting every dimension on one robust scale first makes one
set of detector defaults serve every sequence:

* :class:`OfflineNormalizer`: ``log`` then a per-dimension median/MAD z-score fitted on the whole
  sequence (for offline runs, where the whole sequence is known before detection).
* :class:`CausalNormalizer`: the same transform with statistics that only use frames already seen
  (for online / real-time runs): a warm-up, then robust statistics over a bounded, uniformly thinned
  history of everything seen so far, so that the scale converges to the offline one as the run goes
  on.

Both take positive descriptor values (GIST energies) when ``log=True``.
"""

from __future__ import annotations

import numpy as np

from topolog.errors import DetectorError

#: Scale factor that makes the median absolute deviation a consistent estimate of a normal std.
MAD_TO_STD = 1.4826
#: Most frames a causal normaliser keeps (20x the default 512): its statistics are refitted on
#: them at every frame, so the cost of a frame grows with the history.
MAX_HISTORY = 10_000


def _as_matrix(values: np.ndarray) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 2 or array.shape[0] == 0 or array.shape[1] == 0:
        raise DetectorError(
            f"expected a non-empty (N, D) array of descriptors, got shape {array.shape}"
        )
    return array


def _check_floors(eps: float, min_scale: float) -> None:
    """Refuse floors that are not positive (a log of 0, a division by a scale of 0 or less)."""
    for name, value in (("eps", eps), ("min_scale", min_scale)):
        if not value > 0:
            raise DetectorError(f"{name} must be > 0, got {value}")


def _log(values: np.ndarray, eps: float) -> np.ndarray:
    if np.any(values < 0):
        raise DetectorError(
            "descriptor has negative values, so it cannot be log-normalised: pass log=False"
        )
    # Zero energies (a black image) are floored so that their log stays finite.
    return np.log(np.maximum(values, eps))


def robust_center_scale(values: np.ndarray, *, min_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-column median and MAD-based scale.

    Parameters
    ----------
    values : (N, D) float64
        Finite samples.
    min_scale : float
        Floor of the scale (a dimension that never moves would otherwise divide by zero).

    Returns
    -------
    center, scale : (D,) float64
    """
    center = np.median(values, axis=0)
    scale = MAD_TO_STD * np.median(np.abs(values - center), axis=0)
    return center, np.maximum(scale, min_scale)


class OfflineNormalizer:
    """Log then per-dimension median/MAD z-score, fitted on the whole sequence.

    Parameters
    ----------
    log : bool, default True
        Take the natural log first (GIST energies are positive and change multiplicatively).
    eps : float, default 1e-12
        Floor applied before the log.
    min_scale : float, default 1e-9
        Floor of a dimension's scale.
    """

    def __init__(self, *, log: bool = True, eps: float = 1e-12, min_scale: float = 1e-9) -> None:
        _check_floors(eps, min_scale)
        self.log = log
        self.eps = eps
        self.min_scale = min_scale
        self.center: np.ndarray | None = None
        self.scale: np.ndarray | None = None

    def prepare(self, values: np.ndarray) -> np.ndarray:
        """``values : (N, D)`` as float64, logged when ``log`` (what the statistics are of)."""
        array = _as_matrix(values)
        return _log(array, self.eps) if self.log else array

    def fit(self, values: np.ndarray) -> OfflineNormalizer:
        """Fit the statistics on ``values : (N, D)`` (non-finite rows are ignored).

        Parameters
        ----------
        values : (N, D) float
            Non-negative when ``log``.

        Returns
        -------
        OfflineNormalizer
            ``self``, fitted.

        Raises
        ------
        DetectorError
            ``values`` is not a non-empty 2-D array, is negative somewhere with ``log``, or has no
            finite row.
        """
        prepared = self.prepare(values)
        finite = np.all(np.isfinite(prepared), axis=1)
        if not np.any(finite):
            raise DetectorError("no finite descriptor to fit the normaliser on")
        self.center, self.scale = robust_center_scale(prepared[finite], min_scale=self.min_scale)
        return self

    def transform(self, values: np.ndarray) -> np.ndarray:
        """Normalise ``values : (N, D)`` with the fitted statistics; returns ``(N, D) float64``.

        Raises
        ------
        DetectorError
            Called before :meth:`fit`, or ``values`` does not have the fitted ``D`` (or is not a
            valid input of :meth:`fit`).
        """
        if self.center is None or self.scale is None:
            raise DetectorError("OfflineNormalizer.transform called before fit")
        prepared = self.prepare(values)
        if prepared.shape[1] != self.center.shape[0]:
            raise DetectorError(
                f"descriptor has {prepared.shape[1]} values, the normaliser was fitted on "
                f"{self.center.shape[0]}"
            )
        return (prepared - self.center) / self.scale

    def fit_transform(self, values: np.ndarray) -> np.ndarray:
        """Fit on ``values : (N, D)`` and return them normalised, ``(N, D) float64``."""
        return self.fit(values).transform(values)


class CausalNormalizer:
    """Online log + robust z-score whose statistics use only the frames seen so far.

    Parameters
    ----------
    warmup : int, default 40
        Frames collected before the first statistics are fitted (two Chapoulie windows). During
        warm-up :meth:`update` returns None; once it ends, :meth:`drain_warmup` gives the warm-up
        frames normalised with the statistics fitted on them, so that a downstream detector can
        still see them (late: see :class:`~topolog.detectors.stream.NormalizedDetector`).
    history : int, default 512
        Frames kept for the statistics. The history is thinned uniformly over *everything* seen so
        far (when full, every second kept frame is dropped and the keeping stride doubles), so
        memory is constant and the statistics approach the whole-sequence (offline) ones as the run
        goes on.
    log : bool, default True
        Take the natural log first.
    eps : float, default 1e-12
        Floor applied before the log.
    min_scale : float, default 1e-9
        Floor of a dimension's scale.

    Notes
    -----
    The statistics are refitted whenever a frame enters the history, that is every ``stride`` frames
    (each update costs O(history x D) at worst, independent of the sequence length). A naive running
    z-score over a short recent window measures only the spread *within* the current place and
    inflates every change; the thinned whole history measures the spread *between* places, like the
    offline normaliser.
    """

    def __init__(
        self,
        *,
        warmup: int = 40,
        history: int = 512,
        log: bool = True,
        eps: float = 1e-12,
        min_scale: float = 1e-9,
    ) -> None:
        if warmup < 2:
            raise DetectorError(f"warmup must be >= 2 frames, got {warmup}")
        if history < warmup:
            raise DetectorError(f"history ({history}) must be >= warmup ({warmup})")
        if history > MAX_HISTORY:
            raise DetectorError(f"history must be at most {MAX_HISTORY} frames, got {history}")
        _check_floors(eps, min_scale)
        self.warmup = warmup
        self.history = history
        self.log = log
        self.eps = eps
        self.min_scale = min_scale
        self._seen = 0
        self._stride = 1
        self._kept: list[np.ndarray] = []
        self._center: np.ndarray | None = None
        self._scale: np.ndarray | None = None
        self._warm: np.ndarray | None = None

    @property
    def ready(self) -> bool:
        """True once the warm-up is over."""
        return self._center is not None

    @property
    def statistics(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Current ``(center, scale)``, each ``(D,) float64``, or None during warm-up."""
        if self._center is None or self._scale is None:
            return None
        return self._center, self._scale

    def _refit(self) -> None:
        self._center, self._scale = robust_center_scale(
            np.stack(self._kept), min_scale=self.min_scale
        )

    def update(self, vector: np.ndarray) -> np.ndarray | None:
        """Feed one descriptor and return it normalised.

        Parameters
        ----------
        vector : (D,) float
            Raw descriptor (positive values when ``log=True``).

        Returns
        -------
        (D,) float64 or None
            The normalised vector, or None during warm-up. A non-finite vector is not added to the
            statistics and comes back non-finite.
        """
        raw = np.asarray(vector, dtype=np.float64).reshape(1, -1)
        value = (_log(raw, self.eps) if self.log else raw)[0]
        if self._kept and value.shape != self._kept[0].shape:
            raise DetectorError(
                f"descriptor has {value.shape[0]} values, earlier ones had {self._kept[0].shape[0]}"
            )
        finite = bool(np.all(np.isfinite(value)))
        if finite:
            if self._seen % self._stride == 0:
                self._kept.append(value)
                if len(self._kept) > self.history:
                    self._kept = self._kept[::2]
                    self._stride *= 2
                if self.ready:
                    self._refit()
            self._seen += 1
        if not self.ready:
            if finite and self._seen >= self.warmup:
                self._refit()
                self._warm = self._normalize(np.stack(self._kept))
            return None
        return self._normalize(value)

    def _normalize(self, value: np.ndarray) -> np.ndarray:
        assert self._center is not None and self._scale is not None
        return (value - self._center) / self._scale

    def drain_warmup(self, *, force: bool = False) -> np.ndarray | None:
        """Return the warm-up frames normalised with the first statistics, once.

        Parameters
        ----------
        force : bool, default False
            End the warm-up now even if fewer than ``warmup`` frames were seen (a stream shorter
            than the warm-up): the statistics are fitted on the frames seen so far.

        Returns
        -------
        (n, D) float64 or None
            None before the warm-up has ended (unless forced), with no frame seen, and after the
            frames were drained.
        """
        if force and not self.ready and self._kept:
            self._refit()
            self._warm = self._normalize(np.stack(self._kept))
        warm, self._warm = self._warm, None
        return warm
