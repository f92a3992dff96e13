"""``topolog batch``: annotate many logs on this machine or a Ray cluster."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from topolog.cli.app import app
from topolog.cli.options import (
    CameraOption,
    DepthOption,
    MethodOption,
    ParamOption,
    ParamsFileOption,
    ProgressOption,
    run_spec,
)


@app.command()
def batch(
    inputs: list[str] = typer.Argument(
        ..., help="Logs, folders (searched recursively), quoted globs ('fleet/**/*.mcap'), or "
        "URLs of MCAP objects, prefixes or globs (s3://bucket/fleet/)."
    ),
    jobs: int | None = typer.Option(
        None, "--jobs", "-j", help="Workers (local) or CPUs of a local Ray; default: all cores."
    ),
    engine: str = typer.Option("local", "--engine", help="local (process pool) or ray."),
    address: str | None = typer.Option(
        None, "--address", help="Ray cluster address (with --engine ray); default: a local Ray."
    ),
    output_dir: str | None = typer.Option(
        None, "--output-dir", help="Write <name>.topolog.mcap copies (with --sidecar, and for "
        "URLs: sidecars) here, a folder or a URL; inputs are untouched."
    ),
    sidecar: bool = typer.Option(
        False, "--sidecar", help="Leave MCAP logs untouched; write each one's topolog channels "
        "to LOG.topolog.mcap beside it (or into --output-dir)."
    ),
    camera: CameraOption = None,
    depth: DepthOption = "auto",
    method: MethodOption = "all",
    params_file: ParamsFileOption = None,
    param: ParamOption = None,
    reannotate: bool = typer.Option(
        False, "--reannotate", help="Annotate again logs already annotated with these parameters."
    ),
    summary: Path | None = typer.Option(
        None, "--summary", help="Write one JSON line per log here, as logs complete."
    ),
    max_retries: int = typer.Option(
        2, "--max-retries", help="Reruns of a log whose worker process died."
    ),
    progress: ProgressOption = None,
    as_json: bool = typer.Option(False, "--json", help="Print the totals as JSON."),
) -> None:
    """Annotate many logs on this machine or a Ray cluster; resumable. Exit 1 if any log failed."""
    from topolog.batch import format_totals, run_batch

    result = run_batch(
        inputs,
        jobs=jobs,
        engine=engine,
        address=address,
        output_dir=output_dir,
        spec=run_spec(camera=camera, depth=depth, method=method, params_file=params_file,
                      param=param),
        reannotate=reannotate,
        summary=summary,
        progress=progress,
        max_retries=max_retries,
        sidecar=sidecar,
    )
    typer.echo(json.dumps(result.totals()) if as_json else format_totals(result))
    if result.exit_code:
        raise typer.Exit(result.exit_code)
