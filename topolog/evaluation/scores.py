"""One method's metrics as a record, computed from its per-frame output, and a readable table."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

from topolog.errors import ParameterError
from topolog.evaluation.metrics import (
    DEFAULT_MARGIN_FRAMES,
    MIN_COVERAGE,
    change_point_scores,
    frame_percent,
    node_rand_index,
    revisit_accuracy,
    segment_ids,
    segmentation_balance,
    segmentation_covering,
    transition_detection_rate,
    window_mask,
)
from topolog.evaluation.truth import FrameTruth


@dataclass(frozen=True)
class Metrics:
    """Every metric of one method on one sequence; None where it does not apply.

    Attributes
    ----------
    n_frames, n_true_changes, n_detections : int
        Frames, true change regions, detections scored for F1.
    true_positives, false_positives, false_negatives : int
    precision, recall, f1 : float
        Change points within the margin, one-to-one
        (:func:`~topolog.evaluation.metrics.change_point_scores`).
    transition_detection_rate : float or None
        Fraction of true change regions detected (bubble-space rule), None without true changes.
    covering : float or None
        Segmentation covering of the truth by the detected segmentation.
    uninformative_pct, incoherent_pct : float or None
        Percent of frames the method flagged, None if it does not flag them.
    over_segmentation, under_segmentation : float or None
        Detected places per true place visit and true visits per detected place (1 is ideal).
    revisit_accuracy : float or None
        Revisits mapped to the node of the first visit, None without node ids or without revisits.
    adjusted_rand_index : float or None
        ARI of graph node vs true place, None without node ids.
    margin_frames : int or None
    margin_s : float or None
        The margins used.
    """

    n_frames: int
    n_true_changes: int
    n_detections: int
    true_positives: int
    false_positives: int
    false_negatives: int
    precision: float
    recall: float
    f1: float
    transition_detection_rate: float | None
    covering: float | None
    uninformative_pct: float | None
    incoherent_pct: float | None
    over_segmentation: float | None
    under_segmentation: float | None
    revisit_accuracy: float | None
    adjusted_rand_index: float | None
    margin_frames: int | None
    margin_s: float | None

    def to_dict(self) -> dict[str, int | float | None]:
        """Return the metrics as a JSON-ready dict (NaN becomes None)."""
        out: dict[str, int | float | None] = {}
        for key, value in asdict(self).items():
            out[key] = None if isinstance(value, float) and math.isnan(value) else value
        return out


def evaluate_method(
    truth: FrameTruth,
    *,
    change_points: npt.ArrayLike | None = None,
    windows: npt.ArrayLike | None = None,
    node_ids: npt.ArrayLike | None = None,
    uninformative: npt.ArrayLike | None = None,
    incoherent: npt.ArrayLike | None = None,
    margin_frames: int | None = DEFAULT_MARGIN_FRAMES,
    margin_s: float | None = None,
    min_coverage: float = MIN_COVERAGE,
) -> Metrics:
    """Score one method's per-frame output against the truth.

    Point detectors give ``change_points``; window detectors give ``windows`` (for F1 each window
    counts as one detection at its middle frame, unless ``change_points`` are given too). The
    detected segmentation, for covering and over-/under-segmentation, comes from the change points
    and windows (each window a segment of its own, outside every place); if neither is given, from
    the runs of ``node_ids``. Frames without truth are left out of covering.

    Parameters
    ----------
    truth : FrameTruth
        From :meth:`topolog.evaluation.truth.Truth.at` on this stream's log times.
    change_points : (K,) int64, optional
        First frames of new places.
    windows : (W, 2) int64, optional
        Transition windows, inclusive frame ranges.
    node_ids : (N,) int64, optional
        Place-graph node per frame, -1 for frames in no place.
    uninformative, incoherent : (N,) bool or (K,) int64 indices, optional
        Frames the method ignored for these reasons.
    margin_frames : int or None
        Margin in frames (default 5; see :mod:`topolog.evaluation.metrics`).
    margin_s : float or None
        Margin in seconds of log time.
    min_coverage : float
        Covered fraction for the transition detection rate (0.2, bubble-space paper).

    Returns
    -------
    Metrics
    """
    n = truth.n_frames
    wins = None if windows is None else np.asarray(windows).reshape(-1, 2).astype(np.int64)
    if change_points is not None:
        points = np.asarray(change_points).astype(np.int64).reshape(-1)
    elif wins is not None:
        points = (wins[:, 0] + wins[:, 1]) // 2
    elif node_ids is not None:
        nodes = np.asarray(node_ids)
        points = np.flatnonzero(nodes[1:] != nodes[:-1]) + 1
    else:
        raise ParameterError("give the method's change_points, windows or node_ids")
    scores = change_point_scores(points, truth, margin_frames=margin_frames, margin_s=margin_s)
    rate = transition_detection_rate(
        truth,
        windows=wins,
        change_points=change_points,
        min_coverage=min_coverage,
        margin_frames=margin_frames,
        margin_s=margin_s,
    )
    if change_points is not None or wins is not None:
        detected = segment_ids(n, change_points=change_points, windows=wins)
        placed = ~window_mask(n, wins)
    else:
        detected = np.asarray(node_ids).astype(np.int64)
        placed = detected >= 0
    known = truth.has_truth
    covering = segmentation_covering(truth.segment[known], detected[known]) if known.any() else None
    over, under = segmentation_balance(truth, detected, placed)
    return Metrics(
        n_frames=n,
        n_true_changes=len(truth.regions),
        n_detections=len(points),
        true_positives=scores.true_positives,
        false_positives=scores.false_positives,
        false_negatives=scores.false_negatives,
        precision=scores.precision,
        recall=scores.recall,
        f1=scores.f1,
        transition_detection_rate=rate,
        covering=covering,
        uninformative_pct=frame_percent(uninformative, n),
        incoherent_pct=frame_percent(incoherent, n),
        over_segmentation=over,
        under_segmentation=under,
        revisit_accuracy=None if node_ids is None else revisit_accuracy(truth, node_ids),
        adjusted_rand_index=None if node_ids is None else node_rand_index(truth, node_ids),
        margin_frames=margin_frames,
        margin_s=margin_s,
    )


# (header, field, format) of the table's columns, in order.
_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("det", "n_detections", "{:d}"),
    ("true", "n_true_changes", "{:d}"),
    ("P", "precision", "{:.3f}"),
    ("R", "recall", "{:.3f}"),
    ("F1", "f1", "{:.3f}"),
    ("TDR", "transition_detection_rate", "{:.3f}"),
    ("cover", "covering", "{:.3f}"),
    ("uninf%", "uninformative_pct", "{:.1f}"),
    ("incoh%", "incoherent_pct", "{:.1f}"),
    ("over", "over_segmentation", "{:.2f}"),
    ("under", "under_segmentation", "{:.2f}"),
    ("revisit", "revisit_accuracy", "{:.3f}"),
    ("ARI", "adjusted_rand_index", "{:.3f}"),
)


def format_table(rows: dict[str, Metrics]) -> str:
    """Format a plain-text table, one row per method, ``-`` where a metric does not apply.

    Parameters
    ----------
    rows : dict of str to Metrics
        Method name → its metrics, in display order.

    Returns
    -------
    str
        The table, with a legend line giving the margin(s), no trailing newline.
    """
    return format_rows(("method",), [((method,), metrics) for method, metrics in rows.items()])


def format_rows(
    keys: Sequence[str],
    rows: Sequence[tuple[Sequence[str], Metrics]],
    extra: Sequence[tuple[str, Sequence[str]]] = (),
) -> str:
    """Format a plain-text table of metrics whose rows are named by one or more key columns.

    Parameters
    ----------
    keys : sequence of str
        Headers of the key columns (``method``; ``log``, ``camera``, ``method``).
    rows : sequence of (sequence of str, Metrics)
        Each row's key cells and its metrics, in display order.
    extra : sequence of (str, sequence of str)
        More columns after the metrics: a header and one cell per row.

    Returns
    -------
    str
        The table, with a legend line giving the margin(s), no trailing newline.
    """
    header = [*keys] + [c[0] for c in _COLUMNS] + [name for name, _ in extra]
    body: list[list[str]] = []
    for i, (names, metrics) in enumerate(rows):
        cells = list(names)
        for _, field, fmt in _COLUMNS:
            value = getattr(metrics, field)
            nan = isinstance(value, float) and math.isnan(value)
            cells.append("-" if value is None or nan else fmt.format(value))
        cells += [column[i] for _, column in extra]
        body.append(cells)
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
    n_keys = len(keys)

    def line(cells: list[str]) -> str:
        left = [c.ljust(w) for c, w in zip(cells[:n_keys], widths[:n_keys], strict=True)]
        right = [c.rjust(w) for c, w in zip(cells[n_keys:], widths[n_keys:], strict=True)]
        return "  ".join(left + right).rstrip()

    lines = [line(header), "  ".join("-" * w for w in widths)] + [line(r) for r in body]
    margins = {(m.margin_frames, m.margin_s) for _, m in rows}
    if len(margins) == 1:
        frames, seconds = margins.pop()
        lines.append(f"margin: {margin_text(frames, seconds)}; TDR = transition detection rate")
    return "\n".join(lines)


def margin_text(frames: int | None, seconds: float | None) -> str:
    """Say which margins are in force: ``5 frames``, ``0.5 s``, ``5 frames and 0.5 s``."""
    parts = ([f"{frames} frames"] if frames is not None else []) + (
        [f"{seconds:g} s"] if seconds is not None else []
    )
    return " and ".join(parts)
