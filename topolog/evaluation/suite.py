"""Evaluate a set of logs at once: each log against its own truth, per-log rows and pooled rows.

The logs are paths, folders and globs, expanded by the rule ``topolog batch`` follows
(:func:`topolog.batch.inputs.expand_inputs`). Each log is evaluated as ``topolog evaluate LOG``
would (:func:`~topolog.evaluation.logs.evaluate_log`: its annotations read back, or the pipeline
run in memory) against its own truth (:func:`~topolog.evaluation.logs.find_truth`:
``<name>.truth.csv`` beside it, else its ``/ground_truth/place`` channel). A log with neither is
listed as having no truth, and a log that cannot be read is listed with its error; neither stops
the others.

Pooling (:meth:`SuiteEvaluation.aggregate`), per method over every evaluated log and camera:
frames, true changes, detections and true/false positives and false negatives are summed, and
precision, recall and F1 computed from the sums (a log with many changes weighs more, as in one
long sequence); every other metric is the mean over the streams where it applies, weighted by
their frame counts; the random baseline's F1 is the mean over streams.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from topolog.errors import TopologError
from topolog.evaluation.logs import (
    DEFAULT_MARGINS,
    TRUTH_TOPIC,
    LogEvaluation,
    Margins,
    MethodEvaluation,
    evaluate_log,
    find_truth,
    load_truth,
    no_truth_message,
)
from topolog.evaluation.metrics import precision_recall_f1
from topolog.evaluation.scores import Metrics, format_rows
from topolog.pipeline.options import RunSpec

if TYPE_CHECKING:
    from topolog.evaluation.gates import GateReport

log = logging.getLogger(__name__)

#: the counts that pooling sums
SUMMED = (
    "n_frames",
    "n_true_changes",
    "n_detections",
    "true_positives",
    "false_positives",
    "false_negatives",
)
#: what the pooled rows are, in words (printed under them and in the JSON)
POOLING = (
    "det, true and the TP/FP/FN counts summed over streams, P, R and F1 computed from the sums; "
    "every other column the mean over the streams where it applies, weighted by frames"
)


@dataclass(frozen=True)
class Row:
    """One evaluated log x camera x method.

    Attributes
    ----------
    log : Path
    camera, method : str
    evaluation : MethodEvaluation
    """

    log: Path
    camera: str
    method: str
    evaluation: MethodEvaluation

    @property
    def metrics(self) -> Metrics:
        """The row's metrics."""
        return self.evaluation.metrics


@dataclass(frozen=True)
class Unevaluated:
    """A log that was not evaluated, and why.

    Attributes
    ----------
    log : Path
    reason : str
        Where its truth was looked for, or the one-line error that stopped it.
    """

    log: Path
    reason: str


@dataclass(frozen=True)
class Pooled:
    """One method's metrics pooled over every evaluated log and camera (module docstring).

    Attributes
    ----------
    metrics : Metrics
    streams : int
        Camera streams pooled.
    logs : int
        Logs they come from.
    random_f1 : float
        Mean over the streams of the random baseline's mean F1.
    """

    metrics: Metrics
    streams: int
    logs: int
    random_f1: float

    def to_dict(self) -> dict[str, Any]:
        """Return the pooled row as a JSON-ready dict."""
        return {"streams": self.streams, "logs": self.logs, **self.metrics.to_dict(),
                "random_mean_f1": self.random_f1}


def pool(metrics: Sequence[Metrics]) -> Metrics:
    """Pool one method's metrics over several streams (the module docstring says how).

    Parameters
    ----------
    metrics : sequence of Metrics
        At least one; all scored with the same margins.

    Returns
    -------
    Metrics
    """
    if not metrics:
        raise ValueError("nothing to pool")
    sums = {name: sum(getattr(m, name) for m in metrics) for name in SUMMED}
    precision, recall, f1 = precision_recall_f1(
        sums["true_positives"], sums["n_detections"], sums["n_true_changes"]
    )
    values: dict[str, Any] = dict(sums, precision=precision, recall=recall, f1=f1)
    for f in fields(Metrics):
        if f.name in values or f.name in ("margin_frames", "margin_s"):
            continue
        pairs = [
            (float(v), m.n_frames)
            for m in metrics
            if (v := getattr(m, f.name)) is not None and not math.isnan(v)
        ]
        weight = sum(w for _, w in pairs)
        values[f.name] = sum(v * w for v, w in pairs) / weight if weight else None
    first = metrics[0]
    return Metrics(**values, margin_frames=first.margin_frames, margin_s=first.margin_s)


@dataclass(frozen=True)
class SuiteEvaluation:
    """The evaluation of several logs (or one).

    Attributes
    ----------
    logs : tuple of LogEvaluation
        The evaluated logs, in input order.
    no_truth : tuple of Unevaluated
        Logs that have no truth (not evaluated).
    errors : tuple of Unevaluated
        Logs that could not be evaluated, with their one-line error.
    seconds : dict of Path to float
        Wall time per evaluated log.
    """

    logs: tuple[LogEvaluation, ...]
    no_truth: tuple[Unevaluated, ...] = ()
    errors: tuple[Unevaluated, ...] = ()
    seconds: dict[Path, float] = field(default_factory=dict)

    def rows(self) -> list[Row]:
        """Every log x camera x method, in log, camera and method order."""
        return [
            Row(ev.log, camera, method, result)
            for ev in self.logs
            for camera, cam in ev.cameras.items()
            for method, result in cam.methods.items()
        ]

    def aggregate(self) -> dict[str, Pooled]:
        """Return each method's rows pooled over logs and cameras, in first-seen method order."""
        by_method: dict[str, list[Row]] = {}
        for row in self.rows():
            by_method.setdefault(row.method, []).append(row)
        return {
            method: Pooled(
                metrics=pool([r.metrics for r in rows]),
                streams=len(rows),
                logs=len({r.log for r in rows}),
                random_f1=sum(r.evaluation.baseline.mean_f1 for r in rows) / len(rows),
            )
            for method, rows in by_method.items()
        }

    def to_dict(self, gates: GateReport | None = None) -> dict[str, Any]:
        """Return the JSON of ``evaluate`` on several logs.

        Parameters
        ----------
        gates : GateReport, optional
            The gates' verdict; without one, ``gates`` says no gate was given.

        Returns
        -------
        dict
            ``logs`` (each as ``evaluate --json`` prints one log), ``aggregate`` (``pooling``
            and ``methods``), ``no_truth`` and ``errors`` (``log`` and ``reason``/``error``
            each) and ``gates``.
        """
        return {
            "logs": [ev.to_dict() for ev in self.logs],
            "aggregate": {
                "pooling": POOLING,
                "methods": {m: p.to_dict() for m, p in self.aggregate().items()},
            },
            "no_truth": [{"log": str(u.log), "reason": u.reason} for u in self.no_truth],
            "errors": [{"log": str(u.log), "error": u.reason} for u in self.errors],
            "gates": gates.to_dict() if gates is not None else {"passed": True, "checks": []},
        }

    def format(self) -> str:
        """Per-log rows, the pooled rows per method, then the logs not evaluated."""
        computed = sum(ev.source == "computed" for ev in self.logs)
        total = len(self.logs) + len(self.no_truth) + len(self.errors)
        head = f"{total} logs: {len(self.logs)} evaluated"
        if self.logs:
            stored = len(self.logs) - computed
            head += f" ({stored} from their channels, {computed} computed in memory)"
        head += f", {len(self.no_truth)} without truth, {len(self.errors)} unreadable"
        lines = [head]
        rows = self.rows()
        if rows:
            lines += [
                "",
                format_rows(
                    ("log", "camera", "method"),
                    [((str(r.log), r.camera, r.method), r.metrics) for r in rows],
                    extra=[("rand F1", [f"{r.evaluation.baseline.mean_f1:.3f}" for r in rows])],
                ),
            ]
            pooled = self.aggregate()
            lines += [
                "",
                f"pooled over {len(self.logs)} logs: {POOLING}",
                format_rows(
                    ("method", "streams"),
                    [((m, str(p.streams)), p.metrics) for m, p in pooled.items()],
                    extra=[("rand F1", [f"{p.random_f1:.3f}" for p in pooled.values()])],
                ),
            ]
        if self.no_truth:
            lines += ["", "not evaluated, no truth:"]
            lines += [f"  {u.log}: {u.reason}" for u in self.no_truth]
        if self.errors:
            lines += ["", "not evaluated, unreadable:"]
            lines += [f"  {u.reason}" for u in self.errors]
        return "\n".join(lines)


def evaluate_logs(
    inputs: Sequence[str | Path],
    *,
    truth: str | None = None,
    spec: RunSpec | None = None,
    margins: Margins = DEFAULT_MARGINS,
) -> SuiteEvaluation:
    """Evaluate every log that paths, folders and globs name, each against its own truth.

    Parameters
    ----------
    inputs : sequence of str or Path
        As ``topolog batch`` takes them (:func:`topolog.batch.inputs.expand_inputs`).
    truth : {None, "channel"}
        None: each log's own truth (:func:`~topolog.evaluation.logs.find_truth`); ``channel``:
        each log's ``/ground_truth/place`` channel only (a log without it has no truth). A truth
        file describes one recording, so it is not taken here.
    spec : RunSpec, optional
        Cameras, method and, for logs that are not annotated, what to compute.
    margins : Margins

    Returns
    -------
    SuiteEvaluation

    Raises
    ------
    ParameterError
        An input path that does not exist, or nothing matched.
    """
    from topolog.batch.inputs import local_inputs
    from topolog.recording import open_recording, select_cameras

    if truth is not None and truth != "channel":
        raise ValueError("evaluate_logs takes truth=None or 'channel'; a truth file is one log's")
    paths = local_inputs(inputs)
    evaluated: list[LogEvaluation] = []
    no_truth: list[Unevaluated] = []
    errors: list[Unevaluated] = []
    seconds: dict[Path, float] = {}
    for path in paths:
        started = time.perf_counter()
        try:
            if truth == "channel":
                with open_recording(path) as recording:
                    has_channel = TRUTH_TOPIC in recording.topics()
                found = load_truth("channel", path) if has_channel else None
                reason = f"no truth: no {TRUTH_TOPIC} channel (--truth channel)"
            else:
                found = find_truth(path)
                reason = no_truth_message(path)
            if found is None:
                # Without truth the log is not evaluated, but a log that is not a usable recording
                # (unreadable, no image stream) is listed as such, not as a log without truth.
                with open_recording(path) as recording:
                    select_cameras(recording.streams(), spec.cameras if spec else (), path)
                log.warning("%s: %s; not evaluated", path, reason)
                no_truth.append(Unevaluated(path, reason))
                continue
            evaluated.append(evaluate_log(path, found, spec=spec, margins=margins))
            seconds[path] = time.perf_counter() - started
        except TopologError as error:
            errors.append(Unevaluated(path, str(error)))
    return SuiteEvaluation(tuple(evaluated), tuple(no_truth), tuple(errors), seconds)
