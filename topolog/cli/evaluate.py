"""``topolog evaluate``, ``sweep`` and ``report``: results against ground truth, and shown."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from topolog.cli.app import app
from topolog.cli.options import (
    CameraOption,
    MarginFramesOption,
    MarginSOption,
    MethodOption,
    ParamOption,
    ParamsFileOption,
    run_spec,
)

_TRUTH_HELP = (
    "Truth CSV (start_ns,end_ns,label,kind or start_frame,end_frame,label,kind), or 'channel' "
    "for the log's /ground_truth/place (the default)."
)


@app.command()
def evaluate(
    log: Path = typer.Argument(..., help="An annotated MCAP, or any log (annotated in memory)."),
    truth: str | None = typer.Option(None, "--truth", "-t", help=_TRUTH_HELP),
    camera: CameraOption = None,
    margin_frames: MarginFramesOption = None,
    margin_s: MarginSOption = None,
    params_file: ParamsFileOption = None,
    param: ParamOption = None,
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of tables."),
) -> None:
    """Score each method against ground truth, next to random detections of the same count."""
    from topolog.evaluation.logs import Margins, evaluate_log

    result = evaluate_log(
        log,
        truth,
        spec=run_spec(camera=camera, params_file=params_file, param=param),
        margins=Margins.from_options(margin_frames, margin_s),
    )
    typer.echo(json.dumps(result.to_dict(), indent=2) if as_json else result.format())


@app.command()
def sweep(
    log: Path = typer.Argument(..., help="An annotated MCAP, or any log (descriptors once)."),
    truth: str | None = typer.Option(None, "--truth", "-t", help=_TRUTH_HELP),
    param: list[str] = typer.Option(
        ..., "--param", "-p", help="A parameter and its values, e.g. nu=0.25,0.35,0.6 (repeatable)."
    ),
    camera: CameraOption = None,
    margin_frames: MarginFramesOption = None,
    margin_s: MarginSOption = None,
    params_file: ParamsFileOption = None,
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of tables."),
) -> None:
    """Evaluate every combination of detector parameters on stored descriptors; print the best."""
    from topolog.evaluation.logs import Margins
    from topolog.evaluation.sweep import sweep_log

    results = sweep_log(
        log,
        truth,
        param,
        spec=run_spec(camera=camera, params_file=params_file),
        margins=Margins.from_options(margin_frames, margin_s),
    )
    if as_json:
        typer.echo(json.dumps([r.to_dict() for r in results], indent=2))
    else:
        typer.echo("\n\n".join(r.format() for r in results))


@app.command()
def report(
    log: Path = typer.Argument(..., help="An annotated MCAP, or any log (run in memory)."),
    output: Path | None = typer.Option(
        None, "--output", "-o", help="HTML file to write (default: <LOG name>.report.html here)."
    ),
    truth: str | None = typer.Option(
        None, "--truth", "-t",
        help="Truth CSV or 'channel'; default: the log's /ground_truth/place if it has one.",
    ),
    camera: str | None = typer.Option(None, "--camera", "-c", help="Image topic to report on."),
    method: MethodOption = "all",
    params_file: ParamsFileOption = None,
    param: ParamOption = None,
    margin_frames: MarginFramesOption = None,
    margin_s: MarginSOption = None,
) -> None:
    """Write one self-contained HTML report: signals, detectors, keyframes, graph, metrics."""
    from topolog.evaluation.logs import Margins
    from topolog.report.html import write_report

    if output is None:
        name = log.name[: -len(log.suffix)] if log.suffix else log.name
        output = Path(f"{name}.report.html")
    result = write_report(
        log,
        output,
        truth=truth,
        spec=run_spec(camera=[camera] if camera else None, method=method,
                      params_file=params_file, param=param),
        margins=Margins.from_options(margin_frames, margin_s),
    )
    typer.echo(
        f"{result.path}: report on {result.camera} ({result.n_frames} frames, "
        f"{', '.join(result.methods)}; results {result.source}; {result.images} images, "
        f"{result.seconds:.1f} s)"
    )
