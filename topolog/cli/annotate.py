"""``topolog annotate``, ``recover``, ``merge`` and ``layout``: places into a log, and views."""

from __future__ import annotations

import json
import logging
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
def annotate(
    log: str = typer.Argument(
        ..., help="An MCAP file, a ROS1 .bag, a rosbag2 folder / .db3, or an MCAP URL (s3://...)."
    ),
    camera: CameraOption = None,
    depth: DepthOption = "auto",
    method: MethodOption = "all",
    params_file: ParamsFileOption = None,
    param: ParamOption = None,
    output: str | None = typer.Option(
        None, "--output", "-o", help="Write a copy with the annotations here; input untouched "
        "(with --sidecar: write the sidecar here, a path or a URL)."
    ),
    sidecar: bool = typer.Option(
        False, "--sidecar", help="Leave the log untouched; write only topolog's channels to "
        "LOG.topolog.mcap beside it."
    ),
    realtime: bool = typer.Option(False, "--realtime", help="Release frames at log-time pace."),
    speed: float | None = typer.Option(
        None, "--speed", help="Real-time speed factor (with --realtime; default 1)."
    ),
    progress: ProgressOption = None,
    force: bool = typer.Option(False, "--force", help="Overwrite an existing output file."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    live: bool = typer.Option(
        False, "--live", help="With --realtime: also publish live over a Foxglove WebSocket."
    ),
    host: str | None = typer.Option(
        None, "--host", help="With --live: interface to serve on (default 127.0.0.1)."
    ),
    port: int | None = typer.Option(
        None, "--port", help="With --live: WebSocket port (0: any; default 8765)."
    ),
    drop_when_late: bool = typer.Option(
        False, "--drop-when-late", help="With --live: skip to the newest frame when late."
    ),
) -> None:
    """Detect places in every camera stream and append them to the log for Foxglove."""
    from contextlib import ExitStack

    from topolog.annotate.job import annotate_log
    from topolog.annotate.summary import format_summary, summary_dict
    from topolog.errors import ParameterError

    if live and not realtime:
        raise ParameterError("--live publishes a real-time run: add --realtime")
    # an option of a mode not asked for would be ignored without a word
    if speed is not None and not realtime:
        raise ParameterError("--speed paces a real-time run: add --realtime")
    given = [name for name, value in (("--host", host), ("--port", port),
                                      ("--drop-when-late", drop_when_late or None))
             if value is not None]
    if given and not live:
        raise ParameterError(f"{given[0]} is an option of a live run: add --realtime --live")
    spec = run_spec(camera=camera, depth=depth, method=method, params_file=params_file,
                    param=param, realtime=realtime, speed=1.0 if speed is None else speed)
    with ExitStack() as stack:
        publisher = None
        if live:
            from topolog.cli.live import start_server
            from topolog.live.publish import LiveAnnotations, LiveSink

            name = log.rstrip("/").rsplit("/", 1)[-1]
            server = stack.enter_context(start_server(
                host or "127.0.0.1", 8765 if port is None else port, f"topolog annotate {name}"))
            publisher = LiveAnnotations(LiveSink(server), drop_when_late=drop_when_late)
        result = annotate_log(log, spec, output=output, overwrite=force, progress=progress,
                              sidecar=sidecar, live=publisher)
    if publisher is not None and not as_json:
        for line in publisher.reports:
            typer.echo(line.line())
    if as_json:
        typer.echo(json.dumps(summary_dict(result), indent=2))
    else:
        typer.echo(format_summary(result))


@app.command()
def recover(
    log: Path = typer.Argument(..., help="An MCAP file whose annotate was interrupted."),
) -> None:
    """Restore a log whose annotate was interrupted, from the journal beside it."""
    from topolog.output import recover as recover_log

    typer.echo(f"{log}: {recover_log(log)}")


@app.command()
def merge(
    log: Path = typer.Argument(..., help="An MCAP log that has a sidecar (annotate --sidecar)."),
    output: Path = typer.Option(..., "--output", "-o", help="The annotated copy to write."),
    sidecar: Path | None = typer.Option(
        None, "--sidecar", help="The sidecar (default: LOG.topolog.mcap beside the log)."
    ),
    force: bool = typer.Option(False, "--force", help="Overwrite OUTPUT if it exists."),
) -> None:
    """Join a log and its sidecar into one annotated copy, for viewers that open one file."""
    from topolog.output.merge import merge_sidecar

    written = merge_sidecar(log, output, sidecar=sidecar, overwrite=force)
    typer.echo(f"{log} and its sidecar joined into {written}")


@app.command()
def layout(
    log: Path | None = typer.Argument(None, help="An annotated MCAP: take its cameras from it."),
    output: Path | None = typer.Option(None, "--output", "-o", help="Write here, not stdout."),
    camera: str | None = typer.Option(None, "--camera", help="Camera topic (default: from LOG)."),
) -> None:
    """Write a Foxglove layout showing topolog's channels (import it in Foxglove)."""
    from topolog.channels.layout import (
        annotated_cameras,
        annotated_graph,
        foxglove_layout,
        judges_place,
        write_layout,
    )
    from topolog.errors import ParameterError
    from topolog.evaluation.logs import annotated_mcap
    from topolog.output.journal import unfinished_append
    from topolog.pipeline.options import METHODS

    methods: tuple[str, ...] = METHODS
    log = None if log is None else annotated_mcap(log)  # its sidecar, when it has one
    if log is not None and (note := unfinished_append(log)) is not None:
        logging.getLogger("topolog").warning("%s: %s", log, note)
    if camera is None:
        if log is None:
            raise ParameterError("give --camera TOPIC or an annotated LOG to take it from")
        cameras = annotated_cameras(log)
        if not cameras:
            raise ParameterError(f"{log}: carries no topolog channels; annotate it first")
        camera, methods = next(iter(cameras.items()))
        if len(cameras) > 1:
            logging.getLogger("topolog").warning(
                "%s: %d annotated cameras; laying out %s (use --camera for another)",
                log, len(cameras), camera,
            )
    elif not camera.strip("/"):
        raise ParameterError(f"--camera {camera!r}: the topic is empty")
    elif log is not None:
        cameras = annotated_cameras(log)
        if "/" + camera.strip("/") not in cameras:
            known = ", ".join(cameras) or "none"
            raise ParameterError(f"{log}: has no topolog channels of {camera}; annotated cameras: "
                                 f"{known}")
        methods = cameras["/" + camera.strip("/")] or methods
    graph = annotated_graph(log, camera) if log is not None else {}
    result = foxglove_layout(camera, methods=methods,
                             place_statistic=log is None or judges_place(log), **graph)
    if output is None:
        typer.echo(json.dumps(result, indent=2))
    else:
        from topolog.output.targets import is_stdout

        written = write_layout(output, result)
        typer.echo(f"{written}: Foxglove layout for {camera}", err=is_stdout(output))
