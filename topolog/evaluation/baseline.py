"""What random change points of the same count would score: the floor any method must clear.

On a few hundred frames with a handful of true changes, random detections reach a decent F1
surprisingly often (see ``/work/shared/notes/measurements.md``), so a method's F1 means little
without this number.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from topolog.errors import ParameterError
from topolog.evaluation.metrics import (
    DEFAULT_MARGIN_FRAMES,
    admissible_ranges,
    match_change_points,
    precision_recall_f1,
)
from topolog.evaluation.truth import FrameTruth


@dataclass(frozen=True)
class BaselineResult:
    """F1 of random change points over many trials.

    Attributes
    ----------
    mean_f1 : float
        Mean F1 over the trials.
    p80_f1 : float
        80th percentile: one random draw in five scores at least this.
    trials, n_detections : int
    """

    mean_f1: float
    p80_f1: float
    trials: int
    n_detections: int

    def to_dict(self) -> dict[str, float | int]:
        """Return the result as a JSON-ready dict."""
        return {
            "mean_f1": self.mean_f1,
            "p80_f1": self.p80_f1,
            "trials": self.trials,
            "n_detections": self.n_detections,
        }


def random_baseline(
    n_frames: int,
    n_detections: int,
    truth: FrameTruth,
    margin: int | None = DEFAULT_MARGIN_FRAMES,
    trials: int = 1000,
    seed: int = 0,
    *,
    margin_s: float | None = None,
) -> BaselineResult:
    """F1 of ``n_detections`` change points drawn uniformly at random, without replacement.

    Points are drawn from frames ``1..N-1`` (frame 0 cannot start a new place) and scored exactly
    like a method (:func:`~topolog.evaluation.metrics.change_point_scores`).

    Parameters
    ----------
    n_frames : int
        Frames in the sequence; must equal ``truth.n_frames``.
    n_detections : int
        How many change points the method under test reported.
    truth : FrameTruth
    margin : int or None
        Margin in frames (default 5, as for the method).
    trials : int
        Random draws (default 1000).
    seed : int
        Seed of the generator, so the figure is reproducible.
    margin_s : float or None
        Margin in seconds of log time.

    Returns
    -------
    BaselineResult
    """
    if n_frames != truth.n_frames:
        raise ParameterError(
            f"n_frames {n_frames} differs from the truth's {truth.n_frames} frames"
        )
    if not 0 <= n_detections <= max(n_frames - 1, 0):
        raise ParameterError(
            f"n_detections must be in 0..{max(n_frames - 1, 0)}, got {n_detections}"
        )
    if trials < 1:
        raise ParameterError(f"trials must be >= 1, got {trials}")
    ranges = admissible_ranges(truth, margin_frames=margin, margin_s=margin_s)
    n_true = len(ranges)
    rng = np.random.default_rng(seed)
    f1 = np.empty(trials)
    for t in range(trials):
        points = rng.choice(np.arange(1, n_frames), size=n_detections, replace=False)
        tp = len(match_change_points(points, ranges))
        f1[t] = precision_recall_f1(tp, n_detections, n_true)[2]
    return BaselineResult(float(f1.mean()), float(np.percentile(f1, 80)), trials, n_detections)
