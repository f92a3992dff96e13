"""Parameter sweeps: every combination of detector parameters, scored against the truth.

Descriptors are computed once (or read from an annotated log's descriptor channels) and each
setting re-runs only the pipeline's detection stage (:func:`topolog.pipeline.detect`, exactly the
code ``annotate`` runs), so a sweep costs detections, not decodes. A method is re-run only when a
parameter it depends on changes: in a ``nu`` x ``tau_3`` grid the GIST detector runs once per
``nu`` and the bubble detector once per ``tau_3``.

The table follows the bubble-space paper's Table II: per setting, the percentage of incoherent
frames, the correct detection rate (the transition detection rate, in %) and F1, then the best
setting of each method.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from topolog.channels.read import CameraResults
from topolog.errors import ParameterError
from topolog.evaluation.baseline import BaselineResult
from topolog.evaluation.logs import (
    DEFAULT_MARGINS,
    Margins,
    baseline_for,
    load_results,
    load_truth,
    score_method,
)
from topolog.evaluation.scores import Metrics
from topolog.evaluation.truth import FrameTruth, Truth
from topolog.pipeline.options import RunSpec
from topolog.pipeline.params import Parameters, resolve_name

log = logging.getLogger(__name__)

#: parameters each method's detection depends on: whole stages, or ``stage.name``
DEPENDS_ON: dict[str, tuple[str, ...]] = {
    "gist": ("kalman", "normalizer", "graph", "pipeline.normalization"),
    "bubble": ("bubble_detector", "graph"),
    "place": ("place", "keyframe_graph"),
}
#: more settings than this is almost surely a typo (and hours of work)
MAX_SETTINGS = 10_000


@dataclass(frozen=True)
class Axis:
    """One swept parameter: its full name and the values to try, as given.

    Attributes
    ----------
    stage, name : str
    values : tuple of str
    """

    stage: str
    name: str
    values: tuple[str, ...]

    @property
    def key(self) -> str:
        """``stage.name``."""
        return f"{self.stage}.{self.name}"


def parse_axis(spec: str) -> Axis:
    """Parse ``name=v1,v2,...`` (``stage.name`` or a bare name that belongs to one stage).

    Parameters
    ----------
    spec : str

    Returns
    -------
    Axis

    Raises
    ------
    ParameterError
        No ``=``, no value, an unknown or ambiguous name, or a parameter that changes the
        descriptors (a sweep reuses them: annotate once per value instead).
    """
    key, sep, text = spec.partition("=")
    if not sep:
        raise ParameterError(f"--param {spec!r}: expected NAME=V1,V2,...")
    stage, name = resolve_name(key.strip())
    values = tuple(v.strip() for v in text.split(","))
    if not text.strip() or any(not v for v in values):
        raise ParameterError(f"--param {spec!r}: give comma-separated values, e.g. {key}=0.3,0.6")
    full = f"{stage}.{name}"
    if not any(_depends(method, full) for method in DEPENDS_ON):
        raise ParameterError(
            f"--param {full}: a sweep reuses the descriptors, so it can only vary detector and "
            f"graph parameters ({', '.join(sorted({d for v in DEPENDS_ON.values() for d in v}))})"
            "; annotate once per value instead"
        )
    return Axis(stage, name, values)


def settings(axes: Sequence[Axis]) -> list[dict[str, str]]:
    """Return every combination of the axes' values, as ``{stage.name: value}``, first axis slowest.

    Raises
    ------
    ParameterError
        More than :data:`MAX_SETTINGS` combinations, or a parameter given by two axes.
    """
    count = math.prod(len(a.values) for a in axes)
    if count > MAX_SETTINGS:
        raise ParameterError(f"{count} settings is more than {MAX_SETTINGS}; sweep fewer values")
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise ParameterError("a parameter is given twice; put all its values in one --param")
    combos = itertools.product(*(a.values for a in axes))
    return [dict(zip(keys, combo, strict=True)) for combo in combos]


@dataclass(frozen=True)
class SweepRow:
    """One method at one setting.

    Attributes
    ----------
    setting : dict of str to str
        ``{stage.name: value}`` as given on the command line.
    method : str
    metrics : Metrics
    """

    setting: dict[str, str]
    method: str
    metrics: Metrics


@dataclass(frozen=True)
class SweepResult:
    """A sweep on one camera stream.

    Attributes
    ----------
    camera : str
    n_frames : int
    keys : tuple of str
        The swept parameters, ``stage.name``.
    rows : tuple of SweepRow
        Setting-major, methods in pipeline order within a setting.
    detections : int
        How many times a detector actually ran (settings that differ only in parameters a
        method ignores reuse its result).
    seconds : float
        Wall time of the detection and scoring.
    baselines : dict of str to BaselineResult
        Random change points of the count of each method's best setting.
    """

    camera: str
    n_frames: int
    keys: tuple[str, ...]
    rows: tuple[SweepRow, ...]
    detections: int
    seconds: float
    baselines: dict[str, BaselineResult]

    def best(self) -> dict[str, SweepRow]:
        """Return each method's best setting: highest F1, then detection rate, then first."""
        out: dict[str, SweepRow] = {}
        for row in self.rows:
            held = out.get(row.method)
            if held is None or _rank(row.metrics) > _rank(held.metrics):
                out[row.method] = row
        return out

    def to_dict(self) -> dict[str, Any]:
        """Return the sweep as a JSON-ready dict."""
        return {
            "camera": self.camera,
            "frames": self.n_frames,
            "parameters": list(self.keys),
            "detections": self.detections,
            "seconds": round(self.seconds, 3),
            "rows": [
                {"setting": r.setting, "method": r.method, **r.metrics.to_dict()} for r in self.rows
            ],
            "best": {
                m: {
                    "setting": r.setting,
                    "f1": r.metrics.f1,
                    "transition_detection_rate": r.metrics.transition_detection_rate,
                    "random_baseline": self.baselines[m].to_dict() if m in self.baselines else None,
                }
                for m, r in self.best().items()
            },
        }

    def format(self) -> str:
        """Return the sweep as text: the table and the best setting per method.

        The table is like Table II of the bubble-space paper.
        """
        header = [*self.keys, "method", "det", "incoh%", "correct%", "P", "R", "F1"]
        body = []
        for row in self.rows:
            m = row.metrics
            body.append(
                [row.setting[k] for k in self.keys]
                + [
                    row.method,
                    str(m.n_detections),
                    _fmt(m.incoherent_pct, "{:.1f}"),
                    _fmt(
                        None
                        if m.transition_detection_rate is None
                        else 100 * m.transition_detection_rate,
                        "{:.1f}",
                    ),
                    _fmt(m.precision, "{:.3f}"),
                    _fmt(m.recall, "{:.3f}"),
                    _fmt(m.f1, "{:.3f}"),
                ]
            )
        widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
        split = len(self.keys) + 1  # left-aligned text columns, then right-aligned numbers

        def line(cells: list[str]) -> str:
            return "  ".join(
                c.ljust(w) if i < split else c.rjust(w)
                for i, (c, w) in enumerate(zip(cells, widths, strict=True))
            ).rstrip()

        lines = [
            f"{self.camera} ({self.n_frames} frames, {len(self.rows)} rows, "
            f"{self.detections} detector runs, {self.seconds:.2f} s)",
            line(header),
            "  ".join("-" * w for w in widths),
            *(line(r) for r in body),
            "correct% = transition detection rate (a true region counts when >= 20% covered, or a "
            "change point within margin)",
        ]
        for method, row in self.best().items():
            # Only the parameters this method depends on: the others did not change its result.
            setting = (
                " ".join(f"{k}={v}" for k, v in row.setting.items() if _depends(method, k))
                or "(no swept parameter affects it)"
            )
            m = row.metrics
            text = f"best {method}: {setting}  F1 {m.f1:.3f}"
            if m.transition_detection_rate is not None:
                text += f", correct {100 * m.transition_detection_rate:.1f}%"
            b = self.baselines.get(method)
            if b is not None:
                text += f" (random {b.n_detections} change points: mean F1 {b.mean_f1:.3f})"
            lines.append(text)
        return "\n".join(lines)


def _depends(method: str, key: str) -> bool:
    """Whether ``method``'s detection depends on the parameter ``stage.name``."""
    stage = key.partition(".")[0]
    return any(dep in (stage, key) for dep in DEPENDS_ON.get(method, ()))


def _rank(m: Metrics) -> tuple[float, float]:
    rate = m.transition_detection_rate
    return (m.f1, -1.0 if rate is None else rate)


def _fmt(value: float | None, fmt: str) -> str:
    return (
        "-"
        if value is None or (isinstance(value, float) and math.isnan(value))
        else fmt.format(value)
    )


def _relevant(params: Parameters, method: str) -> str:
    """Return the parameter values ``method``'s detection depends on, as a cache key."""
    resolved = params.resolved([d for d in DEPENDS_ON[method] if "." not in d] + ["pipeline"])
    picked: dict[str, Any] = {}
    for dep in DEPENDS_ON[method]:
        stage, _, name = dep.partition(".")
        picked[dep] = resolved[stage][name] if name else resolved[stage]
    return json.dumps(picked, sort_keys=True, default=repr)


def sweep_results(
    results: CameraResults,
    truth: FrameTruth,
    axes: Sequence[Axis],
    *,
    base: Parameters | None = None,
    margins: Margins = DEFAULT_MARGINS,
    methods: Sequence[str] | None = None,
) -> SweepResult:
    """Sweep one camera's stored descriptors over every combination of ``axes``.

    Parameters
    ----------
    results : CameraResults
        Descriptors (and bubble eta00 / variance) of the stream.
    truth : FrameTruth
        The truth on the stream's frames (``Truth.at(results.log_times)``).
    axes : sequence of Axis
    base : Parameters, optional
        Values of every parameter not swept (an annotated log's own parameters).
    margins : Margins
    methods : sequence of str, optional
        Methods to sweep; every method with descriptors by default.

    Returns
    -------
    SweepResult
    """
    from topolog.pipeline import RunSpec
    from topolog.pipeline.detection import detect, graph_vectors

    base = base or Parameters()
    chosen = [m for m in (methods or results.methods) if m in results.descriptors]
    if not chosen:
        raise ParameterError(f"{results.camera}: no descriptors of {', '.join(methods or [])}")
    if truth.n_frames != results.n_frames:
        raise ParameterError(
            f"truth has {truth.n_frames} frames, {results.camera} has {results.n_frames}"
        )
    started = time.perf_counter()
    # The graph's (and the offline Kalman input's) normalisation depends on no parameter; the
    # detectors keep what else does not (filter curves, distances) in one cache per method.
    scaled = {m: graph_vectors(results.descriptors[m]) for m in chosen if m != "place"}
    detector_caches: dict[str, dict[Any, Any]] = {m: {} for m in chosen}
    cache: dict[tuple[str, str], Metrics] = {}
    rows: list[SweepRow] = []
    grid = [(setting, base.with_flags([f"{k}={v}" for k, v in setting.items()]))
            for setting in settings(axes)]
    for _, params in grid:
        RunSpec(params=params)  # every value is checked as annotate checks it, before any run
    for setting, params in grid:
        normalization = str(params.kwargs("pipeline").get("normalization", "offline"))
        for method in chosen:
            key = (method, _relevant(params, method))
            if key not in cache:
                arrays: dict[str, Any] = {method: results.descriptors[method]}
                if method == "bubble":
                    arrays.update(eta00=results.eta00, variance=results.variance)
                outcome = detect(
                    results.log_times,
                    params=params,
                    normalization=normalization,
                    keep_traces=False,
                    graph_inputs={method: scaled[method]} if method in scaled else None,
                    cache=detector_caches[method],
                    **arrays,
                )[method]
                cache[key] = score_method(
                    truth, method, outcome.events, node_ids=outcome.labels, margins=margins
                )
            rows.append(SweepRow(setting, method, cache[key]))
    seconds = time.perf_counter() - started
    result = SweepResult(
        camera=results.camera,
        n_frames=results.n_frames,
        keys=tuple(a.key for a in axes),
        rows=tuple(rows),
        detections=len(cache),
        seconds=seconds,
        baselines={},
    )
    baselines = {m: baseline_for(truth, r.metrics, margins) for m, r in result.best().items()}
    log.debug(
        "%s: %d rows, %d detector runs in %.2f s", results.camera, len(rows), len(cache), seconds
    )
    return dataclasses.replace(result, baselines=baselines)


def sweep_log(
    log_path: str | Path,
    truth: str | Path | None,
    grid: Sequence[str],
    *,
    spec: RunSpec | None = None,
    margins: Margins = DEFAULT_MARGINS,
) -> list[SweepResult]:
    """Sweep every (or the chosen) camera of a log.

    Parameters
    ----------
    log_path : str or Path
        An annotated MCAP (descriptors and parameters read from it) or any log (descriptors
        computed once in memory; the input is not modified).
    truth : str, Path or None
        Truth CSV, ``channel``, or None for the log's own (``<name>.truth.csv`` beside it, else
        its ``/ground_truth/place``: :func:`~topolog.evaluation.logs.find_truth`).
    grid : sequence of str
        ``--param`` values, ``name=v1,v2,...``.
    spec : RunSpec, optional
        The cameras to sweep (all when empty) and, for a log that is not annotated, the base
        parameters its descriptors are computed with.
    margins : Margins

    Returns
    -------
    list of SweepResult
        One per camera.
    """
    if not grid:
        raise ParameterError("give at least one --param NAME=V1,V2,... to sweep")
    axes = [parse_axis(s) for s in grid]
    settings(axes)  # refuse an oversized or repeated grid before any work
    path = Path(log_path)
    the_truth: Truth = load_truth(truth, path)
    loaded = load_results(path, spec)
    return [
        sweep_results(r, the_truth.at(r.log_times), axes, base=loaded.parameters, margins=margins)
        for r in loaded.cameras
    ]
