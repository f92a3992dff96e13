"""Ground-truth place segments and their CSV form (``start_ns,end_ns,label,kind``).

One row per maximal run of frames with the same label; ``kind`` is ``place`` or ``transition``;
times are log times in integer nanoseconds and ``end_ns`` is exclusive (the start of the next row,
or the last frame plus one period). A transition row's label is ``<from>-><to>``: the
``/ground_truth/place`` channel's ``transition:<from>-><to>`` without its prefix, which is how
:func:`topolog.evaluation.truth.truth_from_labels` reads the channel, so CSV and channel agree.
Reading is :func:`topolog.evaluation.truth.read_truth_csv`; users write the same format for their
own logs.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

HEADER = ("start_ns", "end_ns", "label", "kind")
TRANSITION_PREFIX = "transition:"


@dataclass(frozen=True)
class TruthSegment:
    """One row of a truth CSV.

    Attributes
    ----------
    start_ns, end_ns : int
        Log times, end exclusive.
    label : str
    kind : str
        ``place`` or ``transition``.
    """

    start_ns: int
    end_ns: int
    label: str
    kind: str


def segments_from_labels(
    log_times: Sequence[int], labels: Sequence[str], period_ns: int
) -> list[TruthSegment]:
    """Merge per-frame labels into segments.

    Parameters
    ----------
    log_times : sequence of int
        Increasing log times, ns.
    labels : sequence of str
        One label per frame.
    period_ns : int
        Frame period, closes the last segment.

    Returns
    -------
    list of TruthSegment
    """
    out: list[TruthSegment] = []
    start = 0
    n = len(labels)
    for i in range(1, n + 1):
        if i == n or labels[i] != labels[start]:
            end = int(log_times[i]) if i < n else int(log_times[-1]) + period_ns
            label = labels[start]
            if label.startswith(TRANSITION_PREFIX):
                label, kind = label[len(TRANSITION_PREFIX) :], "transition"
            else:
                kind = "place"
            out.append(TruthSegment(int(log_times[start]), end, label, kind))
            start = i
    return out


def format_truth_csv(segments: Sequence[TruthSegment]) -> str:
    r"""Format ``segments`` as CSV text.

    Parameters
    ----------
    segments : sequence of TruthSegment
        The truth, in time order.

    Returns
    -------
    str
        :data:`HEADER` then one row per segment, with ``\n`` line ends.
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(HEADER)
    for s in segments:
        writer.writerow((s.start_ns, s.end_ns, s.label, s.kind))
    return buf.getvalue()


def write_truth_csv(path: str | Path, segments: Sequence[TruthSegment]) -> None:
    """Write ``segments`` to ``path`` (see :func:`format_truth_csv`)."""
    Path(path).write_text(format_truth_csv(segments), encoding="utf-8")
