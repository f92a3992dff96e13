"""``topolog evaluate``, ``diff``, ``sweep``, ``report``: results against truth, compared, shown."""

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
    "for the log's /ground_truth/place. Default: <name>.truth.csv beside the log, else its channel."
)


_GATE_HELP = "names as evaluate --json prints them; repeatable"


@app.command()
def evaluate(
    logs: list[str] = typer.Argument(
        ..., metavar="LOG",
        help="Logs, folders or quoted globs ('fixtures/*.mcap'): annotated MCAPs, or any log "
        "(annotated in memory).",
    ),
    truth: str | None = typer.Option(
        None, "--truth", "-t",
        help="Truth CSV (start_ns,end_ns,label,kind or start_frame,end_frame,label,kind; one log "
        "only), or 'channel' for /ground_truth/place. Default: <name>.truth.csv beside each log, "
        "else its channel.",
    ),
    camera: CameraOption = None,
    method: MethodOption = "all",
    margin_frames: MarginFramesOption = None,
    margin_s: MarginSOption = None,
    params_file: ParamsFileOption = None,
    param: ParamOption = None,
    fail_under: list[str] | None = typer.Option(
        None, "--fail-under", metavar="METRIC=MIN",
        help=f"Exit 1 when METRIC of any log/camera/method is below MIN, e.g. f1=0.8 "
        f"({_GATE_HELP}).",
    ),
    fail_over: list[str] | None = typer.Option(
        None, "--fail-over", metavar="METRIC=MAX",
        help="Exit 1 when METRIC of any log/camera/method is above MAX, e.g. false_positives=3 "
        f"({_GATE_HELP}).",
    ),
    allow_missing_truth: bool = typer.Option(
        False, "--allow-missing-truth",
        help="With gates, skip logs that have no truth instead of failing on them.",
    ),
    junit: Path | None = typer.Option(
        None, "--junit", metavar="FILE",
        help="Write JUnit XML: one test case per log, camera and method, a failure per gate.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of tables."),
) -> None:
    """Score each method against ground truth, next to random detections; gate a CI build.

    Exit 0, 1 when a gate (--fail-under, --fail-over) fails, 2 for bad input or usage.
    """
    from topolog.errors import EvaluationError, ParameterError, TopologError
    from topolog.evaluation.gates import check_gates, parse_gates
    from topolog.evaluation.junit import write_junit
    from topolog.evaluation.logs import Margins, evaluate_log
    from topolog.evaluation.suite import SuiteEvaluation, Unevaluated, evaluate_logs

    gates = parse_gates(fail_under or (), fail_over or ())  # a bad gate fails before any work
    if junit is not None:
        _check_junit(junit, logs, truth)
    spec = run_spec(camera=camera, method=method, params_file=params_file, param=param)
    margins = Margins.from_options(margin_frames, margin_s)
    single = _one_log(logs)
    if truth is not None and truth != "channel" and single is None:
        raise ParameterError(
            "--truth FILE describes one log; with several logs each one's truth is found beside "
            "it (<name>.truth.csv) or in its /ground_truth/place channel (--truth channel: the "
            "channel only)"
        )
    if single is not None:
        try:
            suite = SuiteEvaluation((evaluate_log(single, truth, spec=spec, margins=margins),))
        except TopologError as error:  # one line on stderr as ever, and the CI server's file
            if junit is not None:
                failed = SuiteEvaluation((), errors=(Unevaluated(single, str(error)),))
                write_junit(junit, failed, None)
            raise
    else:
        suite = evaluate_logs(logs, truth=truth, spec=spec, margins=margins)
    report = (
        check_gates(suite, gates, allow_missing_truth=allow_missing_truth, method=method)
        if gates else None
    )
    if as_json:
        if single is not None:
            out = suite.logs[0].to_dict()
            if report is not None:
                out["gates"] = report.to_dict()
        else:
            out = suite.to_dict(report)
        typer.echo(json.dumps(out, indent=2))
    else:
        text = suite.logs[0].format() if single is not None else suite.format()
        typer.echo(text if report is None else f"{text}\n\n{report.format()}")
    if junit is not None:
        write_junit(junit, suite, report)
    for unreadable in suite.errors:
        typer.echo(f"topolog: {unreadable.reason}", err=True)
    if not suite.logs:
        raise EvaluationError(
            f"nothing evaluated: of {len(suite.no_truth) + len(suite.errors)} logs, "
            f"{len(suite.no_truth)} have no truth and {len(suite.errors)} could not be read"
        )
    if suite.errors:
        raise typer.Exit(2)
    if report is not None and not report.passed:
        if as_json:  # stdout is the JSON: say why the exit code is 1 where a CI log shows it
            for line in report.failure_lines():
                typer.echo(f"topolog: gate failed: {line}", err=True)
        raise typer.Exit(1)


def _one_log(args: list[str]) -> Path | None:
    """Return the log of a command line naming exactly one (a file, a rosbag2 folder), else None.

    One log keeps ``evaluate``'s single-log output (and ``--json`` shape) and errors (a log without
    truth is an error); globs, folders and several arguments give the several-logs output.
    """
    from topolog.batch.inputs import expand_inputs

    if len(args) != 1 or any(c in args[0] for c in "*?["):
        return None
    path = Path(args[0])
    if not path.exists():
        return path  # evaluate_log says "no such file or folder", as before
    found = expand_inputs([path])
    return path if found == [path] else None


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


def _check_junit(junit: Path, logs: list[str], truth: str | None) -> None:
    """Refuse a ``--junit`` file that is a log evaluated or a truth it is scored against."""
    from topolog.batch.inputs import expand_inputs
    from topolog.errors import TopologError
    from topolog.evaluation.logs import truth_files
    from topolog.output.targets import check_text_output

    try:
        found = expand_inputs([log for log in logs if "://" not in log])  # (local: no listing)
    except TopologError:
        found = []  # (the evaluation says what is wrong with the logs)
    truths = [t for log in found if not isinstance(log, str) for t in truth_files(log)]
    check_text_output(junit, inputs=[*logs, *found, *truths,
                                     truth if truth != "channel" else None])


@app.command()
def report(
    log: Path = typer.Argument(..., help="An annotated MCAP, or any log (run in memory)."),
    output: Path | None = typer.Option(
        None, "--output", "-o", help="HTML file to write (default: <LOG name>.report.html here)."
    ),
    truth: str | None = typer.Option(
        None, "--truth", "-t",
        help="Truth CSV or 'channel'; default: <name>.truth.csv beside the log, else its "
        "/ground_truth/place if it has one.",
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
    from topolog.evaluation.logs import truth_files
    from topolog.output.targets import check_text_output, is_stdout

    truths = [*truth_files(log), truth if truth != "channel" else None]
    check_text_output(output, inputs=[log, *truths])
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
        f"{result.seconds:.1f} s)",
        err=is_stdout(output),  # (-o /dev/stdout: the page alone on the standard output)
    )


@app.command()
def diff(
    a: Path = typer.Argument(
        ..., metavar="A", help="An annotated MCAP: the earlier run (the baseline)."
    ),
    b: Path = typer.Argument(
        ..., metavar="B", help="An annotated MCAP of the same recording: the later run."
    ),
    camera: CameraOption = None,
    margin_frames: MarginFramesOption = None,
    margin_s: MarginSOption = None,
    fail_on_change: bool = typer.Option(
        False, "--fail-on-change",
        help="Exit 1 when a detection, place or revisit changed beyond the margin.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of text."),
) -> None:
    """Compare two annotation runs of one recording: detections, places, parameters, version.

    Exit 1 with --fail-on-change when results changed, 2 when A and B are not one recording's.
    """
    from topolog.evaluation.diff import diff_runs
    from topolog.evaluation.logs import Margins

    result = diff_runs(
        a, b, cameras=camera or (), margins=Margins.from_options(margin_frames, margin_s)
    )
    typer.echo(json.dumps(result.to_dict(), indent=2) if as_json else result.format())
    if fail_on_change and result.changed:
        if as_json:
            for line in result.changes():
                typer.echo(f"topolog: changed: {line}", err=True)
        raise typer.Exit(1)
