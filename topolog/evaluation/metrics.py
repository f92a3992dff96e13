"""Segmentation metrics against ground truth: pure functions on per-frame arrays.

Conventions shared by every function here:

* Frames are 0-based positions ``0..N-1`` in one camera stream; detections are frame indices.
* A change point at frame ``c`` means frame ``c`` is the first frame of the new place (the
  convention of
  :class:`~topolog.detectors.events.ChangePoint`); a transition window ``[s, e]`` is inclusive.
* True change regions come from :meth:`topolog.evaluation.truth.Truth.at` as inclusive frame ranges.
* Margins: ``margin_frames`` (frames) and ``margin_s`` (seconds of log time); either may be ``None``
  (unused) but not both. When both are given a detection must be within *both*. A detection ``c`` is
  within margin of a region ``[s, e]`` when ``s - m <= c <= e + m`` (the distance to the region, 0
  inside it). The default margin of 5 frames is this project's choice (half the Chapoulie
  half-window of 10 frames at 10 Hz), not a published value.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from topolog.errors import ParameterError
from topolog.evaluation.truth import FrameTruth

DEFAULT_MARGIN_FRAMES = 5
# Bubble-space paper: a true region is detected when >= 20% of it is covered by a window.
MIN_COVERAGE = 0.2


@dataclass(frozen=True)
class ChangePointScores:
    """Precision/recall/F1 of change points under a one-to-one matching.

    Attributes
    ----------
    true_positives, false_positives, false_negatives : int
    precision, recall, f1 : float
        In [0, 1]. With no detections precision is 1 (no false alarm); with no true change recall is
        1; F1 is their harmonic mean (0 when both are 0), so no detections on a truth without
        changes is 1.
    matches : tuple of (int, int)
        ``(detection frame, region number)`` pairs, sorted by region number.
    """

    true_positives: int
    false_positives: int
    false_negatives: int
    precision: float
    recall: float
    f1: float
    matches: tuple[tuple[int, int], ...] = ()


def _as_indices(values: npt.ArrayLike | None, name: str) -> npt.NDArray[np.int64]:
    """1-D int64 frame indices (an empty array for None)."""
    if values is None:
        return np.zeros(0, np.int64)
    array = np.asarray(values)
    if array.size == 0:
        return np.zeros(0, np.int64)
    if array.ndim != 1 or not np.issubdtype(array.dtype, np.integer):
        raise ParameterError(
            f"{name} must be a 1-D array of frame indices, got shape {array.shape} "
            f"dtype {array.dtype}"
        )
    return array.astype(np.int64)


def _as_windows(windows: npt.ArrayLike | None, n_frames: int) -> npt.NDArray[np.int64]:
    """(W, 2) int64 inclusive windows, checked against the stream length."""
    if windows is None:
        return np.zeros((0, 2), np.int64)
    array = np.asarray(windows)
    if array.size == 0:
        return np.zeros((0, 2), np.int64)
    if array.ndim != 2 or array.shape[1] != 2 or not np.issubdtype(array.dtype, np.integer):
        raise ParameterError(
            f"windows must be a (W, 2) array of inclusive frame ranges, got shape "
            f"{array.shape} dtype {array.dtype}"
        )
    array = array.astype(np.int64)
    if (
        bool(np.any(array[:, 1] < array[:, 0]))
        or bool(np.any(array < 0))
        or (bool(np.any(array >= n_frames)))
    ):
        raise ParameterError(f"windows must satisfy 0 <= start <= end < {n_frames}")
    return array


def admissible_ranges(
    truth: FrameTruth,
    *,
    margin_frames: int | None = DEFAULT_MARGIN_FRAMES,
    margin_s: float | None = None,
) -> npt.NDArray[np.int64]:
    """Frame ranges in which a detection matches each true change region.

    Parameters
    ----------
    truth : FrameTruth
    margin_frames : int or None
        Margin in frames (default 5, see the module docstring).
    margin_s : float or None
        Margin in seconds of log time.

    Returns
    -------
    (M, 2) int64
        Inclusive ``[lo, hi]`` per region (``lo > hi`` if no frame qualifies).
    """
    if margin_frames is None and margin_s is None:
        raise ParameterError("give a margin in frames, in seconds, or both")
    if (margin_frames is not None and margin_frames < 0) or (margin_s is not None and margin_s < 0):
        raise ParameterError("margins must be >= 0")
    regions = truth.regions
    lo = np.zeros(len(regions), np.int64)
    hi = np.full(len(regions), truth.n_frames - 1, np.int64)
    if margin_frames is not None:
        lo = np.maximum(lo, regions[:, 0] - int(margin_frames))
        hi = np.minimum(hi, regions[:, 1] + int(margin_frames))
    if margin_s is not None and len(regions):
        margin_ns = int(round(margin_s * 1e9))
        rt = truth.region_times
        lo = np.maximum(lo, np.searchsorted(truth.times, rt[:, 0] - margin_ns, side="left"))
        hi = np.minimum(hi, np.searchsorted(truth.times, rt[:, 1] + margin_ns, side="right") - 1)
    return np.stack([lo, hi], axis=1).reshape(-1, 2).astype(np.int64)


def match_change_points(
    detected: npt.ArrayLike, ranges: npt.NDArray[np.int64]
) -> list[tuple[int, int]]:
    """Maximum one-to-one matching of detections to admissible ranges.

    Each true region may take at most one detection and each detection at most one region. Because
    every region admits an *interval* of frames, the classic earliest-deadline greedy is optimal (it
    finds a maximum matching): take the regions by increasing right end, and give each the earliest
    unused detection inside its range.

    Parameters
    ----------
    detected : (K,) int64
        Detected change frames (duplicates are separate detections).
    ranges : (M, 2) int64
        Inclusive admissible ``[lo, hi]`` per region (from :func:`admissible_ranges`).

    Returns
    -------
    list of (int, int)
        ``(detection frame, region number)`` pairs, sorted by region number.
    """
    points = np.sort(_as_indices(detected, "detected"))
    # next_free[i]: smallest unused position >= i (path-compressed), len(points) when none is left.
    next_free = list(range(len(points) + 1))

    def find(i: int) -> int:
        root = i
        while next_free[root] != root:
            root = next_free[root]
        while next_free[i] != root:
            next_free[i], i = root, next_free[i]
        return root

    pairs: list[tuple[int, int]] = []
    for region in sorted(range(len(ranges)), key=lambda r: (ranges[r, 1], ranges[r, 0])):
        lo, hi = int(ranges[region, 0]), int(ranges[region, 1])
        slot = find(int(np.searchsorted(points, lo, side="left")))
        if slot < len(points) and points[slot] <= hi:
            pairs.append((int(points[slot]), region))
            next_free[slot] = slot + 1
    return sorted(pairs, key=lambda p: p[1])


def precision_recall_f1(tp: int, n_detected: int, n_true: int) -> tuple[float, float, float]:
    """Compute precision, recall and F1 from counts (conventions of :class:`ChangePointScores`).

    Parameters
    ----------
    tp : int
        True positives.
    n_detected, n_true : int
        Detections, and true changes.

    Returns
    -------
    precision, recall, f1 : float
        Precision is 1 without detections, recall 1 without true changes, F1 0 when both are 0.
    """
    precision = tp / n_detected if n_detected else 1.0
    recall = tp / n_true if n_true else 1.0
    total = precision + recall
    return precision, recall, (2 * precision * recall / total if total else 0.0)


def change_point_scores(
    detected: npt.ArrayLike,
    truth: FrameTruth,
    *,
    margin_frames: int | None = DEFAULT_MARGIN_FRAMES,
    margin_s: float | None = None,
) -> ChangePointScores:
    """Change-point precision, recall and F1 within a margin, one-to-one.

    A detection is a true positive when it is matched (:func:`match_change_points`, a maximum
    matching) to a true change region it lies within margin of; unmatched detections are false
    positives and unmatched regions false negatives.

    Parameters
    ----------
    detected : (K,) int64
        Detected change frames.
    truth : FrameTruth
    margin_frames : int or None
        Margin in frames (default 5).
    margin_s : float or None
        Margin in seconds of log time.

    Returns
    -------
    ChangePointScores
    """
    points = _as_indices(detected, "detected")
    ranges = admissible_ranges(truth, margin_frames=margin_frames, margin_s=margin_s)
    pairs = match_change_points(points, ranges)
    tp = len(pairs)
    precision, recall, f1 = precision_recall_f1(tp, len(points), len(ranges))
    return ChangePointScores(
        tp, len(points) - tp, len(ranges) - tp, precision, recall, f1, tuple(pairs)
    )


def transition_detection_rate(
    truth: FrameTruth,
    *,
    windows: npt.ArrayLike | None = None,
    change_points: npt.ArrayLike | None = None,
    min_coverage: float = MIN_COVERAGE,
    margin_frames: int | None = DEFAULT_MARGIN_FRAMES,
    margin_s: float | None = None,
) -> float | None:
    """Fraction of true transition regions detected (the bubble-space paper's detection rate).

    A region with frames ``s..e`` is detected by transition windows when at least ``min_coverage``
    of its ``e - s + 1`` frames lie in the union of the windows; by change points when one lies
    inside the region widened by the margin. A zero-width region (a boundary between two places, ``s
    == e``, whose one frame is the first frame of the new place) has no extent to cover, so for it a
    window counts like a point: it must reach within margin of the boundary. This rate is not
    one-to-one (one wide window may detect two regions): its false alarms show in precision.

    Parameters
    ----------
    truth : FrameTruth
    windows : (W, 2) int64, optional
        Detected transition windows, inclusive frame ranges.
    change_points : (K,) int64, optional
        Detected change frames.
    min_coverage : float
        Covered fraction needed, default 0.2 (the bubble-space paper).
    margin_frames, margin_s
        Margins for point detections (see the module docstring).

    Returns
    -------
    float or None
        In [0, 1]; None when the truth has no change region.
    """
    if not 0.0 < min_coverage <= 1.0:
        raise ParameterError(f"min_coverage must be in (0, 1], got {min_coverage}")
    regions = truth.regions
    if len(regions) == 0:
        return None
    n = truth.n_frames
    wins = _as_windows(windows, n)
    points = _as_indices(change_points, "change_points")
    ranges = admissible_ranges(truth, margin_frames=margin_frames, margin_s=margin_s)
    covered = np.zeros(n + 1, np.int64)
    for s, e in wins:
        covered[s] += 1
        covered[e + 1] -= 1
    in_window = np.cumsum(covered[:n]) > 0
    detected = 0
    for (s, e), (lo, hi) in zip(regions, ranges, strict=True):
        hit = bool(np.any((points >= lo) & (points <= hi)))
        if not hit and len(wins):
            if e > s or truth.kinds[s] == "transition":
                hit = in_window[s : e + 1].sum() >= min_coverage * (e - s + 1)
            else:
                hit = bool(np.any((wins[:, 0] <= hi) & (wins[:, 1] >= lo)))
        detected += int(hit)
    return detected / len(regions)


def runs(labels: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Label the maximal runs of equal consecutive values with their run number.

    Parameters
    ----------
    labels : (N,) array
        Any per-frame labels.

    Returns
    -------
    (N,) int64
        Run number per frame, 0-based (``[5, 5, 2, 5] -> [0, 0, 1, 2]``).
    """
    array = np.asarray(labels)
    if array.shape[0] == 0:
        return np.zeros(0, np.int64)
    return np.concatenate([[0], np.cumsum(array[1:] != array[:-1])]).astype(np.int64)


def segment_ids(
    n_frames: int,
    *,
    change_points: npt.ArrayLike | None = None,
    windows: npt.ArrayLike | None = None,
) -> npt.NDArray[np.int64]:
    """Per-frame segment numbers of a detected segmentation.

    A change point ``c`` starts a new segment at frame ``c``; a window ``[s, e]`` is a segment of
    its own and the frame after it starts a new one.

    Parameters
    ----------
    n_frames : int
    change_points : (K,) int64, optional
    windows : (W, 2) int64, optional

    Returns
    -------
    (N,) int64
        Segment number per frame, increasing from 0.
    """
    starts = np.zeros(n_frames, bool)
    points = _as_indices(change_points, "change_points")
    if bool(np.any((points < 0) | (points >= n_frames))):
        raise ParameterError(f"change points must be frame indices in 0..{n_frames - 1}")
    starts[points] = True
    wins = _as_windows(windows, n_frames)
    starts[wins[:, 0]] = True
    ends = wins[:, 1] + 1
    starts[ends[ends < n_frames]] = True
    if n_frames:
        starts[0] = False
    return np.cumsum(starts).astype(np.int64)


def window_mask(n_frames: int, windows: npt.ArrayLike | None) -> npt.NDArray[np.bool_]:
    """Mark the frames inside any detected transition window.

    Parameters
    ----------
    n_frames : int
    windows : (W, 2) int or None
        Inclusive ``[start, end]`` frame ranges.

    Returns
    -------
    (N,) bool

    Raises
    ------
    ParameterError
        ``windows`` is not a ``(W, 2)`` integer array of ranges within the stream.
    """
    wins = _as_windows(windows, n_frames)
    mask = np.zeros(n_frames, bool)
    for s, e in wins:
        mask[s : e + 1] = True
    return mask


def segmentation_covering(truth_segments: npt.ArrayLike, detected_segments: npt.ArrayLike) -> float:
    """Covering of the true segmentation by the detected one.

    The standard definition (Arbeláez, Maire, Fowlkes, Malik, "Contour detection and hierarchical
    image segmentation", IEEE TPAMI 33(5), 2011, eq. 8; used for change points by van den Burg and
    Williams, "An evaluation of change point detection algorithms", 2020): ``C(S', S) = 1/N * sum_{A
    in S} |A| * max_{A' in S'} |A ∩ A'| / |A ∪ A'|``, where ``S`` are the true segments and ``S'``
    the detected ones. Segments are the maximal runs of equal consecutive values, so a label that
    recurs later forms a second segment.

    Parameters
    ----------
    truth_segments : (N,) array
        True segment label per frame (e.g. ``FrameTruth.segment``), frames without truth removed.
    detected_segments : (N,) array
        Detected segment label per frame.

    Returns
    -------
    float
        In [0, 1]; 1 iff the two segmentations are identical. 1.0 for N = 0.
    """
    true_runs, found_runs = runs(truth_segments), runs(detected_segments)
    n = true_runs.shape[0]
    if found_runs.shape[0] != n:
        raise ParameterError(f"segmentations differ in length: {n} vs {found_runs.shape[0]}")
    if n == 0:
        return 1.0
    true_size = np.bincount(true_runs)
    found_size = np.bincount(found_runs)
    # Runs are contiguous, so the intersections are the runs of the pair (true run, detected run).
    pair = runs(true_runs * (found_runs.max() + 1) + found_runs)
    first = np.flatnonzero(np.concatenate([[True], pair[1:] != pair[:-1]]))
    inter = np.bincount(pair)
    a, b = true_runs[first], found_runs[first]
    jaccard = inter / (true_size[a] + found_size[b] - inter)
    best = np.zeros(len(true_size))
    np.maximum.at(best, a, jaccard)
    return float(np.sum(true_size * best) / n)


def _comb2(x: npt.NDArray[np.int64]) -> float:
    return float(np.sum(x.astype(np.float64) * (x - 1) / 2.0))


def adjusted_rand_index(labels_true: npt.ArrayLike, labels_pred: npt.ArrayLike) -> float:
    """Compute the adjusted Rand index of two partitions (Hubert and Arabie, J. Classif. 1985).

    The reference: Hubert and Arabie, "Comparing partitions", J. Classification 2(1), 1985.


    ``ARI = (sum_ij C(n_ij, 2) - E) / (0.5 * (sum_i C(a_i, 2) + sum_j C(b_j, 2)) - E)`` with ``E =
    sum_i C(a_i, 2) * sum_j C(b_j, 2) / C(n, 2)``, from the contingency table ``n_ij``. Invariant to
    renaming the labels. When the denominator vanishes (both partitions are one cluster, or both all
    singletons) the partitions are identical and the result is 1.

    Parameters
    ----------
    labels_true, labels_pred : (N,) array
        Cluster label per item (any hashable values).

    Returns
    -------
    float
        1 for identical partitions, about 0 for independent ones, may be negative. NaN for N = 0.
    """
    a = np.asarray(labels_true)
    b = np.asarray(labels_pred)
    if a.shape != b.shape or a.ndim != 1:
        raise ParameterError(f"label arrays must be 1-D of one length, got {a.shape} and {b.shape}")
    n = a.shape[0]
    if n == 0:
        return float("nan")
    _, ai = np.unique(a, return_inverse=True)
    _, bi = np.unique(b, return_inverse=True)
    ai, bi = ai.ravel(), bi.ravel()
    table = np.zeros((ai.max() + 1, bi.max() + 1), np.int64)
    np.add.at(table, (ai, bi), 1)
    index = _comb2(table)
    sum_a, sum_b = _comb2(table.sum(axis=1)), _comb2(table.sum(axis=0))
    total = n * (n - 1) / 2.0
    expected = sum_a * sum_b / total if total else 0.0
    denominator = 0.5 * (sum_a + sum_b) - expected
    if denominator == 0:
        return 1.0
    return float((index - expected) / denominator)


def _majority(values: npt.NDArray[np.int64]) -> int:
    """Most frequent non-negative value (smallest on ties), -1 if there is none."""
    values = values[values >= 0]
    if values.size == 0:
        return -1
    found, counts = np.unique(values, return_counts=True)
    return int(found[np.argmax(counts)])


def _place_visits(truth: FrameTruth) -> list[npt.NDArray[np.int64]]:
    """Frame indices of each true place visit (a place row's frames), in order."""
    place = truth.kinds == "place"
    rows = np.where(place, truth.segment, -1)
    return [np.flatnonzero(rows == r) for r in np.unique(rows[rows >= 0])]


def revisit_accuracy(truth: FrameTruth, node_ids: npt.ArrayLike) -> float | None:
    """How often a revisited true place maps to the same graph node as its first visit.

    Each true place visit (a place row with frames) is mapped to its majority node (frames with node
    -1, i.e. in no detected place, are left out; a visit with no placed frame maps to no node).
    Every visit after the first of a label is a revisit; it is correct when it maps to the node of
    the first visit (and that visit mapped to a node). A method that puts every frame in one node
    scores 1 here: read it with :func:`adjusted_rand_index`.

    Parameters
    ----------
    truth : FrameTruth
    node_ids : (N,) int64
        Graph node per frame, -1 for frames in no place.

    Returns
    -------
    float or None
        Correct revisits / revisits, None when no true place is visited twice.
    """
    nodes = _node_array(node_ids, truth.n_frames)
    first_node: dict[int, int] = {}
    revisits = correct = 0
    for frames in _place_visits(truth):
        place = int(truth.place_ids[frames[0]])
        node = _majority(nodes[frames])
        if place not in first_node:
            first_node[place] = node
            continue
        revisits += 1
        correct += int(node >= 0 and node == first_node[place])
    return correct / revisits if revisits else None


def node_rand_index(truth: FrameTruth, node_ids: npt.ArrayLike) -> float | None:
    """Compute the adjusted Rand index of graph node vs true place, over frames that have both.

    Parameters
    ----------
    truth : FrameTruth
    node_ids : (N,) int64
        Graph node per frame, -1 for frames in no place.

    Returns
    -------
    float or None
        None when no frame is both in a true place and in a node.
    """
    nodes = _node_array(node_ids, truth.n_frames)
    keep = (truth.place_ids >= 0) & (nodes >= 0)
    if not bool(keep.any()):
        return None
    return adjusted_rand_index(truth.place_ids[keep], nodes[keep])


def segmentation_balance(
    truth: FrameTruth,
    detected_segments: npt.ArrayLike,
    placed: npt.ArrayLike | None = None,
) -> tuple[float | None, float | None]:
    """Over-/under-segmentation: detected places per true place, true places per detected one.

    Both count place *visits* (segments in time), by majority overlap on frames that are in a true
    place and in a detected place:

    * over-segmentation = detected segments / true visits they fall in: each detected segment is
      given to the true visit it overlaps most; the result is the mean number of detected segments
      per true visit that received any (1 is ideal, 2 means places are cut in halves);
    * under-segmentation = true visits / detected segments they fall in: each true visit is given to
      the
      detected segment it overlaps most; the mean number of true visits per detected segment that
      received any (1 is ideal, 2 means pairs of places are merged).

    Parameters
    ----------
    truth : FrameTruth
    detected_segments : (N,) array
        Detected segment label per frame (runs of equal values are segments).
    placed : (N,) bool, optional
        Frames that are in a detected place (False inside detected transition windows); all by
        default.

    Returns
    -------
    (float or None, float or None)
        ``(over, under)``; None when no frame is in both a true and a detected place.
    """
    found = runs(detected_segments)
    n = truth.n_frames
    if found.shape[0] != n:
        raise ParameterError(f"detected segmentation has {found.shape[0]} frames, truth has {n}")
    mask = np.ones(n, bool) if placed is None else np.asarray(placed, bool)
    keep = mask & (truth.kinds == "place")
    if not bool(keep.any()):
        return None, None
    true_rows, found_runs = truth.segment[keep], found[keep]
    _, t = np.unique(true_rows, return_inverse=True)
    _, f = np.unique(found_runs, return_inverse=True)
    table = np.zeros((t.max() + 1, f.max() + 1), np.int64)
    np.add.at(table, (t.ravel(), f.ravel()), 1)
    visit_of_segment = np.argmax(table, axis=0)  # per detected segment
    segment_of_visit = np.argmax(table, axis=1)  # per true visit
    over = table.shape[1] / len(np.unique(visit_of_segment))
    under = table.shape[0] / len(np.unique(segment_of_visit))
    return float(over), float(under)


def frame_percent(flags: npt.ArrayLike | None, n_frames: int) -> float | None:
    """Percentage of flagged frames (e.g. uninformative or incoherent), None if not given.

    Parameters
    ----------
    flags : (N,) bool, or (K,) int64 frame indices, optional
    n_frames : int
    """
    if flags is None or n_frames == 0:
        return None
    array = np.asarray(flags)
    if array.dtype == bool:
        if array.shape != (n_frames,):
            raise ParameterError(f"flags must have shape ({n_frames},), got {array.shape}")
        return 100.0 * float(array.sum()) / n_frames
    return 100.0 * len(np.unique(_as_indices(array, "flags"))) / n_frames


def _node_array(node_ids: npt.ArrayLike | Sequence[int], n_frames: int) -> npt.NDArray[np.int64]:
    nodes = np.asarray(node_ids)
    if nodes.shape != (n_frames,) or (nodes.size and not np.issubdtype(nodes.dtype, np.integer)):
        raise ParameterError(
            f"node_ids must be ({n_frames},) integers, got shape {nodes.shape} dtype {nodes.dtype}"
        )
    return nodes.astype(np.int64)
