"""Ground truth: where the true places and transitions are.

Three sources give the same :class:`Truth` record:

* the CSV the simulator writes beside each log, ``start_ns,end_ns,label,kind`` (log times in integer
  nanoseconds, ``end_ns`` exclusive, ``kind`` is ``place`` or ``transition``), read by
  :func:`read_truth_csv`;
* a frame-index CSV for image-folder datasets, ``start_frame,end_frame,label,kind`` (0-based
  positions in
  the camera stream, ``end_frame`` exclusive like Python slices), read by the same function;
* per-frame string labels from a ``/ground_truth/place`` channel (a place name, or
  ``transition:<from>-><to>`` while crossing a door), turned into runs by :func:`truth_from_labels`.

Rows must be sorted and must not overlap; gaps are allowed (frames in a gap have no truth and are
left out of every metric). :meth:`Truth.at` maps the truth onto the frames of one camera stream
(:class:`FrameTruth`), including the true change regions the change-point metrics match against.
"""

from __future__ import annotations

import csv
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt

from topolog.errors import EvaluationError

#: the largest log time (int64 ns)
INT64_MAX = 2**63 - 1

logger = logging.getLogger(__name__)

Unit = Literal["ns", "frame"]
Kind = Literal["place", "transition"]

TIME_HEADER = ("start_ns", "end_ns", "label", "kind")
FRAME_HEADER = ("start_frame", "end_frame", "label", "kind")
TRANSITION_PREFIX = "transition:"
KINDS = ("place", "transition")


@dataclass(frozen=True)
class TruthSegment:
    """One row of ground truth: ``[start, end)`` in the truth's unit.

    Attributes
    ----------
    start, end : int
        Start (inclusive) and end (exclusive): log times in ns, or frame indices.
    label : str
        Place name, or the transition's label (e.g. ``kitchen->corridor``).
    kind : {'place', 'transition'}
    """

    start: int
    end: int
    label: str
    kind: Kind


@dataclass(frozen=True)
class FrameTruth:
    """The truth mapped onto the ``N`` frames of one camera stream (made by :meth:`Truth.at`).

    Attributes
    ----------
    times : (N,) int64
        Log times of the frames, ns (non-decreasing).
    segment : (N,) int64
        Index of the truth row covering each frame, -1 where no row does.
    kinds : (N,) <U10
        ``'place'``, ``'transition'`` or ``'none'`` (no truth).
    labels : tuple of str, length N
        Label of the covering row, ``''`` where there is none.
    place_ids : (N,) int64
        A dense id per distinct place label (in order of first appearance), -1 for transition and
        uncovered frames. Two visits of the same place share the id.
    regions : (M, 2) int64
        True change regions as inclusive frame ranges ``[s, e]``: the frames of each transition row,
        and ``[b, b]`` (zero width) at the first frame ``b`` of a place that directly follows a
        different place.
    """

    times: npt.NDArray[np.int64]
    segment: npt.NDArray[np.int64]
    kinds: npt.NDArray[np.str_]
    labels: tuple[str, ...]
    place_ids: npt.NDArray[np.int64]
    regions: npt.NDArray[np.int64]

    @property
    def n_frames(self) -> int:
        """Number of frames ``N``."""
        return int(self.times.shape[0])

    @property
    def region_times(self) -> npt.NDArray[np.int64]:
        """(M, 2) int64: log times of the first and last frame of each change region, ns."""
        return self.times[self.regions] if len(self.regions) else np.zeros((0, 2), np.int64)

    @property
    def has_truth(self) -> npt.NDArray[np.bool_]:
        """(N,) bool: frames covered by a truth row."""
        return self.segment >= 0


@dataclass(frozen=True)
class Truth:
    """Ground truth for one recording: sorted, non-overlapping place and transition rows.

    Attributes
    ----------
    segments : tuple of TruthSegment
    unit : {'ns', 'frame'}
        Whether ``start``/``end`` are log times (ns) or frame indices.
    source : str
        Where it came from (file path or channel), used in error messages.
    """

    segments: tuple[TruthSegment, ...]
    unit: Unit = "ns"
    source: str = "<truth>"

    def __post_init__(self) -> None:
        _check_segments(self.segments, self.source)

    @property
    def places(self) -> tuple[TruthSegment, ...]:
        """The place rows, in order."""
        return tuple(s for s in self.segments if s.kind == "place")

    @property
    def transitions(self) -> tuple[TruthSegment, ...]:
        """The transition rows, in order."""
        return tuple(s for s in self.segments if s.kind == "transition")

    def at(self, frame_times: npt.ArrayLike) -> FrameTruth:
        """Map the truth onto the frames of one camera stream.

        Parameters
        ----------
        frame_times : (N,) int64
            Log times of the stream's frames, ns, non-decreasing. A time truth is looked up by these
            times; a frame-index truth by the frames' positions ``0..N-1`` (the times are then only
            used for margins in seconds).

        Returns
        -------
        FrameTruth

        Raises
        ------
        EvaluationError
            If the times are not a non-decreasing 1-D integer array, or no frame is covered by the
            truth (the truth is probably for another log, or is in the other unit).
        """
        times = np.asarray(frame_times)
        if times.ndim != 1 or (times.size and not np.issubdtype(times.dtype, np.integer)):
            raise EvaluationError(
                f"frame times must be a 1-D array of integer ns, got shape {times.shape} "
                f"dtype {times.dtype}",
                self.source,
            )
        times = times.astype(np.int64, copy=True)
        if times.size > 1 and bool(np.any(np.diff(times) < 0)):
            raise EvaluationError("frame log times must be non-decreasing", self.source)
        n = times.shape[0]
        pos = times if self.unit == "ns" else np.arange(n, dtype=np.int64)
        starts = np.array([s.start for s in self.segments], np.int64)
        ends = np.array([s.end for s in self.segments], np.int64)
        row = np.searchsorted(starts, pos, side="right") - 1
        covered = (row >= 0) & (pos < ends[np.clip(row, 0, None)])
        segment = np.where(covered, row, -1).astype(np.int64)
        if n and not bool(covered.any()):
            what = "log times" if self.unit == "ns" else "frame indices"
            raise EvaluationError(
                f"none of the {n} frames ({what} {int(pos[0])}..{int(pos[-1])}) falls inside "
                f"the truth ({starts[0]}..{ends[-1]}): is it the truth for this log and camera?",
                self.source,
            )
        # Per-row lookups, then one gather per frame (a loop per frame cost 3.6 ms at N = 5000).
        seen = set(np.unique(segment[covered]).tolist())
        ids: dict[str, int] = {}
        row_ids = np.array(
            [
                ids.setdefault(seg.label, len(ids)) if seg.kind == "place" and r in seen else -1
                for r, seg in enumerate(self.segments)
            ],
            np.int64,
        )
        row_kinds = np.array([seg.kind for seg in self.segments], dtype="<U10")
        row_labels = [seg.label for seg in self.segments]
        safe = np.clip(segment, 0, None)
        kinds = np.where(covered, row_kinds[safe], "none").astype("<U10")
        place_ids = np.where(covered, row_ids[safe], -1).astype(np.int64)
        labels = [row_labels[r] if r >= 0 else "" for r in segment.tolist()]
        regions = self._regions(pos)
        for array in (times, segment, kinds, place_ids, regions):
            array.setflags(write=False)
        return FrameTruth(times, segment, kinds, tuple(labels), place_ids, regions)

    def _regions(self, pos: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """Return the true change regions ``[s, e]`` in frame indices (see :class:`FrameTruth`)."""
        regions: list[tuple[int, int]] = []
        previous: str | None = None  # label of the last place that had frames
        after_transition = False  # a transition region was emitted since that place
        boundary = False  # a change with no frames of its own (short row) happened since
        for seg in self.segments:
            first = int(np.searchsorted(pos, seg.start, side="left"))
            last = int(np.searchsorted(pos, seg.end, side="left")) - 1
            if seg.kind == "transition":
                if last >= first:
                    regions.append((first, last))
                    after_transition = True
                else:
                    boundary = True
                continue
            if last < first:
                boundary = boundary or (previous is not None and seg.label != previous)
                continue
            if (
                previous is not None
                and not after_transition
                and (boundary or seg.label != previous)
            ):
                regions.append((first, first))
            previous, after_transition, boundary = seg.label, False, False
        return np.array(regions, np.int64).reshape(-1, 2)


def _check_segments(segments: Sequence[TruthSegment], source: str) -> None:
    """Refuse empty, unsorted, overlapping or malformed truth (the CSV reader names the line)."""
    if not segments:
        raise EvaluationError("the truth has no rows", source)
    for i, seg in enumerate(segments):
        if seg.kind not in KINDS:
            raise EvaluationError(
                f"row {i}: kind must be place or transition, got {seg.kind!r}", source
            )
        if seg.end <= seg.start:
            raise EvaluationError(
                f"row {i}: end {seg.end} must be greater than start {seg.start}", source
            )
        if i and seg.start < segments[i - 1].end:
            raise EvaluationError(
                f"row {i}: starts at {seg.start}, before the previous row ends at "
                f"{segments[i - 1].end} (rows must be sorted and must not overlap)",
                source,
            )


def read_truth_csv(path: str | Path) -> Truth:
    """Read a truth CSV: ``start_ns,end_ns,label,kind`` or ``start_frame,end_frame,label,kind``.

    The header line is required and chooses the unit. Ends are exclusive. Rows must be sorted by
    start and must not overlap; a boundary between two places is written as two rows that touch
    (``end`` of one == ``start`` of the next). Labels may be quoted CSV fields.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Truth

    Raises
    ------
    EvaluationError
        Naming the file and line: missing or unknown header, a row with the wrong number of fields,
        a non-integer time, ``end <= start``, an empty label, an unknown kind, unsorted or
        overlapping rows.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # utf-8-sig: spreadsheets often add a BOM
    except (OSError, UnicodeDecodeError) as error:
        raise EvaluationError(f"cannot read the truth file: {error}", path) from None
    rows = [(n, r) for n, r in enumerate(csv.reader(text.splitlines()), start=1) if any(r)]
    if not rows:
        raise EvaluationError(
            "empty truth file: expected a header start_ns,end_ns,label,kind", path
        )
    header = tuple(c.strip().lower() for c in rows[0][1])
    if header == TIME_HEADER:
        unit: Unit = "ns"
    elif header == FRAME_HEADER:
        unit = "frame"
    else:
        raise EvaluationError(
            f"line {rows[0][0]}: header must be {','.join(TIME_HEADER)} or "
            f"{','.join(FRAME_HEADER)}, got {','.join(rows[0][1])}",
            path,
        )
    segments: list[TruthSegment] = []
    for line, fields in rows[1:]:
        seg = _parse_row(fields, line, header, path)
        if segments and seg.start < segments[-1].end:
            raise EvaluationError(
                f"line {line}: starts at {seg.start}, before the previous row ends at "
                f"{segments[-1].end} (rows must be sorted and must not overlap)",
                path,
            )
        segments.append(seg)
    if not segments:
        raise EvaluationError("the truth file has a header but no rows", path)
    return Truth(tuple(segments), unit=unit, source=str(path))


def _parse_row(fields: list[str], line: int, header: tuple[str, ...], path: Path) -> TruthSegment:
    """One CSV row → :class:`TruthSegment`, or an :class:`EvaluationError` naming the line."""
    if len(fields) != 4:
        raise EvaluationError(
            f"line {line}: expected 4 fields ({','.join(header)}), got {len(fields)}", path
        )
    values: list[int] = []
    for name, field in zip(header[:2], fields[:2], strict=True):
        try:
            values.append(int(field.strip()))
        except ValueError:
            raise EvaluationError(
                f"line {line}: {name} must be an integer, got {field!r}", path
            ) from None
    start, end = values
    label, kind = fields[2].strip(), fields[3].strip().lower()
    if start < 0:
        raise EvaluationError(f"line {line}: {header[0]} must be >= 0, got {start}", path)
    if end > INT64_MAX:  # log times are int64 ns
        raise EvaluationError(f"line {line}: {header[1]} must be at most {INT64_MAX}, got {end}",
                              path)
    if end <= start:
        raise EvaluationError(
            f"line {line}: {header[1]} {end} must be greater than {header[0]} {start} (ends are "
            "exclusive; for a boundary between two places let the rows touch)",
            path,
        )
    if not label:
        raise EvaluationError(f"line {line}: empty label", path)
    if kind not in KINDS:
        raise EvaluationError(
            f"line {line}: kind must be place or transition, got {fields[3]!r}", path
        )
    return TruthSegment(start, end, label, kind)  # type: ignore[arg-type]


def truth_from_labels(
    log_times: npt.ArrayLike, labels: Sequence[str], *, source: str = "/ground_truth/place"
) -> Truth:
    """Turn per-frame labels (a ``/ground_truth/place`` channel) into a time :class:`Truth`.

    Runs of equal consecutive labels become rows. A label starting with ``transition:`` (the
    simulator writes ``transition:<from>-><to>``) makes a transition row labelled with the rest of
    the string; any other label is a place. A run ends (exclusive) at the log time of the next
    message; the last run ends one median message period after its last message (1 ns if there is a
    single message).

    Parameters
    ----------
    log_times : (N,) int64
        Log times of the label messages, ns, non-decreasing.
    labels : sequence of str, length N
    source : str
        Name used in error messages.

    Returns
    -------
    Truth

    Raises
    ------
    EvaluationError
        Mismatched lengths, no messages, unsorted times, or an empty label.
    """
    times = np.asarray(log_times)
    if times.ndim != 1 or len(labels) != times.shape[0]:
        raise EvaluationError(
            f"got {len(labels)} labels for {times.shape[0] if times.ndim else 0} log times", source
        )
    if times.shape[0] == 0:
        raise EvaluationError("no ground-truth messages", source)
    if not np.issubdtype(times.dtype, np.integer):
        raise EvaluationError(f"log times must be integer ns, got dtype {times.dtype}", source)
    times = times.astype(np.int64)
    if bool(np.any(np.diff(times) < 0)):
        raise EvaluationError("log times must be non-decreasing", source)
    for i, label in enumerate(labels):
        if not label.strip() or label.strip() == TRANSITION_PREFIX:
            raise EvaluationError(f"message {i} (log time {int(times[i])}): empty label", source)
    period = int(np.median(np.diff(times))) if times.shape[0] > 1 else 1
    change = [0] + [i for i in range(1, len(labels)) if labels[i] != labels[i - 1]]
    segments: list[TruthSegment] = []
    for k, first in enumerate(change):
        start = int(times[first])
        end = int(times[change[k + 1]]) if k + 1 < len(change) else int(times[-1]) + max(period, 1)
        if end <= start:
            # Two messages at the same log time with different labels: keep the later one.
            continue
        label = labels[first].strip()
        if label.startswith(TRANSITION_PREFIX):
            segments.append(TruthSegment(start, end, label[len(TRANSITION_PREFIX) :], "transition"))
        else:
            segments.append(TruthSegment(start, end, label, "place"))
    return Truth(tuple(segments), unit="ns", source=source)


def read_truth(path: str | Path) -> Truth:
    """Read ground truth from a file, whatever its format (today: the two CSV formats).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Truth
    """
    path = Path(path)
    csv_formats = f"{','.join(TIME_HEADER)} or {','.join(FRAME_HEADER)}"
    if path.is_dir():
        raise EvaluationError(
            f"is a folder; the truth is a CSV file with the header {csv_formats}, or 'channel' "
            "for the log's own /ground_truth/place",
            path,
        )
    if path.suffix.lower() in (".mcap", ".bag", ".db3"):
        raise EvaluationError(
            f"is a log, not a truth CSV ({csv_formats}); to score a log against its own "
            "/ground_truth/place channel, pass that log and --truth channel (the default)",
            path,
        )
    return read_truth_csv(path)
