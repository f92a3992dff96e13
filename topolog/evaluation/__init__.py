"""Evaluation against ground truth: truths, metrics, scores, the random baseline, sweeps.

``truth`` reads truths, ``metrics`` holds the metric functions, ``scores`` the :class:`Metrics`
record and its table, ``baseline`` the random baseline, ``logs`` evaluates a whole log, ``suite``
a set of logs (per-log and pooled rows), ``gates`` checks floors and ceilings on them, ``junit``
writes them for CI servers, ``diff`` compares two annotation runs of one recording and ``sweep``
a grid of detector parameters. Typical use::

    truth = read_truth("run.truth.csv").at(log_times)          # log_times: (N,) int64 ns
    metrics = evaluate_method(truth, change_points=cps, node_ids=nodes)
    # or, from a detector's events: evaluate_method(truth, **method_output(events, n).as_kwargs())
    print(format_table({"gist": metrics}))
    floor = random_baseline(truth.n_frames, metrics.n_detections, truth)
"""
from __future__ import annotations

from topolog.evaluation.baseline import BaselineResult, random_baseline
from topolog.evaluation.metrics import (
    DEFAULT_MARGIN_FRAMES,
    MIN_COVERAGE,
    ChangePointScores,
    adjusted_rand_index,
    admissible_ranges,
    change_point_scores,
    frame_percent,
    match_change_points,
    node_rand_index,
    precision_recall_f1,
    revisit_accuracy,
    runs,
    segment_ids,
    segmentation_balance,
    segmentation_covering,
    transition_detection_rate,
    window_mask,
)
from topolog.evaluation.outputs import MethodOutput, method_output
from topolog.evaluation.scores import Metrics, evaluate_method, format_table
from topolog.evaluation.truth import (
    FrameTruth,
    Truth,
    TruthSegment,
    read_truth,
    read_truth_csv,
    truth_from_labels,
)

__all__ = [
    "DEFAULT_MARGIN_FRAMES",
    "MIN_COVERAGE",
    "BaselineResult",
    "ChangePointScores",
    "FrameTruth",
    "Metrics",
    "MethodOutput",
    "Truth",
    "TruthSegment",
    "adjusted_rand_index",
    "admissible_ranges",
    "change_point_scores",
    "evaluate_method",
    "format_table",
    "frame_percent",
    "match_change_points",
    "method_output",
    "node_rand_index",
    "precision_recall_f1",
    "random_baseline",
    "read_truth",
    "read_truth_csv",
    "revisit_accuracy",
    "runs",
    "segment_ids",
    "segmentation_balance",
    "segmentation_covering",
    "transition_detection_rate",
    "truth_from_labels",
    "window_mask",
]
