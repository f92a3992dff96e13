"""The ``topolog`` command line: thin commands that call the library.

Every command maps :class:`~topolog.errors.TopologError` to exit code 2 and a one-line message on
stderr (``topolog: <file>: <problem>``); ``topolog --debug ...`` shows the traceback instead.
Commands keep their work in the library so that batch jobs and tests use the same code.
"""

from __future__ import annotations

import functools
import json
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Optional, TypeVar

import typer

from topolog import __version__
from topolog.errors import TopologError

F = TypeVar("F", bound=Callable[..., Any])

_state = {"debug": False}


class _Typer(typer.Typer):
    """A Typer app whose commands turn :class:`TopologError` into exit 2 and one stderr line."""

    def command(self, *args: Any, **kwargs: Any) -> Callable[[F], F]:  # type: ignore[override]
        register = super().command(*args, **kwargs)

        def decorator(func: F) -> F:
            @functools.wraps(func)
            def wrapper(*a: Any, **kw: Any) -> Any:
                try:
                    return func(*a, **kw)
                except TopologError as error:
                    if _state["debug"]:
                        raise
                    typer.echo(f"topolog: {error}", err=True)
                    raise typer.Exit(error.exit_code) from None

            register(wrapper)
            return func

        return decorator


app = _Typer(
    name="topolog",
    help="Turn robot recordings into topological places, appended to the log for Foxglove.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


# ---------------------------------------------------------------------- options shared by commands
CameraOption = Annotated[
    Optional[list[str]],  # noqa: UP045 - typer reads the annotation at run time (Python 3.10)
    typer.Option("--camera", "-c", help="Image topic (repeatable); default: every image stream."),
]
DepthOption = Annotated[
    str, typer.Option("--depth", help="Depth topic to pair, 'auto' (the camera's own) or 'none'.")
]
MethodOption = Annotated[str, typer.Option("--method", "-m", help="gist, bubble or all.")]
ParamsFileOption = Annotated[
    Optional[Path],  # noqa: UP045
    typer.Option("--params", help="TOML parameter file, one table per stage."),
]
ParamOption = Annotated[
    Optional[list[str]],  # noqa: UP045
    typer.Option("--param", "-p", help="Set a parameter, e.g. kalman.nu=0.6 (repeatable)."),
]
ProgressOption = Annotated[
    Optional[bool],  # noqa: UP045
    typer.Option("--progress/--no-progress", help="Progress bar (default: when stderr is a TTY)."),
]
MarginFramesOption = Annotated[
    Optional[int],  # noqa: UP045
    typer.Option("--margin-frames", help="Match margin in frames (default 5 unless --margin-s)."),
]
MarginSOption = Annotated[
    Optional[float],  # noqa: UP045
    typer.Option("--margin-s", help="Match margin in seconds."),
]
JsonOption = Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"topolog {__version__}")
        raise typer.Exit(0)


@app.callback()
def main(
    debug: bool = typer.Option(
        False, "--debug", help="Show tracebacks instead of one-line errors."
    ),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Log more detail."),
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """topolog: places from robot logs."""
    _state["debug"] = debug
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="topolog: %(levelname)s: %(message)s",
        stream=sys.stderr,
        force=True,
    )


# -------------------------------------------------------------------------------------------- info
@app.command()
def info(
    log: Path = typer.Argument(..., help="An MCAP file, a ROS1 .bag, or a rosbag2 folder / .db3."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """List the image and depth streams of a recording."""
    from topolog.recording import open_recording

    with open_recording(log) as recording:
        streams = recording.streams()
        fmt = recording.format
    if as_json:
        rows = [
            {k: v for k, v in vars(s).items() if k != "extra"} | {"extra": s.extra} for s in streams
        ]
        typer.echo(json.dumps({"path": str(log), "format": fmt, "streams": rows}, indent=2))
        return
    if not streams:
        typer.echo(f"{log}: no image or depth streams")
        return
    header = f"{'topic':<44} {'type':<34} {'encoding':<28} {'msgs':>6} {'size':>10} {'Hz':>7}"
    typer.echo(header)
    for s in streams:
        size = f"{s.width}x{s.height}" if s.width else "?"
        enc = s.encoding if s.supported else f"{s.encoding} (unsupported)"
        typer.echo(
            f"{s.topic:<44} {s.message_type:<34} {enc:<28} {s.message_count:>6} {size:>10} "
            f"{s.rate_hz:>7.2f}"
        )
        pairs = []
        if s.depth_topic:
            pairs.append(f"depth {s.depth_topic}")
        if s.camera_info_topic:
            pairs.append(f"camera_info {s.camera_info_topic}")
        if pairs:
            typer.echo(f"  {'; '.join(pairs)}")


# ------------------------------------------------------------------------------------------ import
@app.command("import")
def import_(
    folder: Path = typer.Argument(..., help="A folder of PNG/JPEG frames (sorted by file number)."),
    out: Path = typer.Argument(..., help="The MCAP file to write."),
    rate: float = typer.Option(..., "--rate", help="Frame rate in Hz (frame i at i/rate s)."),
    depth: str | None = typer.Option(None, "--depth", help="Glob of 16-bit depth PNGs (mm)."),
    intrinsics: Path | None = typer.Option(
        None, "--intrinsics", help="3x3 matrix text file, or JSON/YAML with fx, fy, cx, cy."
    ),
    compressed: bool = typer.Option(
        False, "--compressed", help="Store frames as CompressedImage (the files' own bytes)."
    ),
    images: str | None = typer.Option(None, "--images", help="Glob of the colour frames."),
    force: bool = typer.Option(False, "--force", help="Overwrite OUT if it exists."),
) -> None:
    """Turn a folder of frames into a ROS 2 MCAP (Image or CompressedImage, depth, CameraInfo)."""
    from topolog.recording.importer import import_folder

    result = import_folder(folder, out, rate_hz=rate, depth_glob=depth, intrinsics=intrinsics,
                           compressed=compressed, image_glob=images, force=force)
    typer.echo(
        f"{out}: {result.frames} frames on {result.image_topic}"
        + (f", {result.depth_frames} depth on {result.depth_topic}" if result.depth_topic else "")
        + (f", camera info on {result.camera_info_topic}" if result.camera_info_topic else "")
        + (f" ({result.skipped} unreadable files skipped)" if result.skipped else "")
    )


# ---------------------------------------------------------------------------------------- annotate
def _parameters(params_file: Path | None, flags: list[str] | None) -> Any:
    from topolog.pipeline.params import Parameters

    params = Parameters.from_file(params_file) if params_file is not None else Parameters()
    return params.with_flags(flags or [])


@app.command()
def annotate(
    log: Path = typer.Argument(..., help="An MCAP file, a ROS1 .bag, or a rosbag2 folder / .db3."),
    camera: CameraOption = None,
    depth: DepthOption = "auto",
    method: MethodOption = "all",
    params_file: ParamsFileOption = None,
    param: ParamOption = None,
    output: Path | None = typer.Option(
        None, "--output", "-o", help="Write a copy with the annotations here; input untouched."
    ),
    realtime: bool = typer.Option(False, "--realtime", help="Release frames at log-time pace."),
    speed: float = typer.Option(1.0, "--speed", help="Real-time speed factor (with --realtime)."),
    progress: ProgressOption = None,
    force: bool = typer.Option(False, "--force", help="Overwrite an existing output file."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Detect places in every camera stream and append them to the log for Foxglove."""
    from topolog.annotate.job import annotate_log
    from topolog.annotate.summary import format_summary, summary_dict

    result = annotate_log(
        log,
        cameras=camera or (),
        depth=None if depth.lower() == "none" else depth,
        method=method,
        params=_parameters(params_file, param),
        output=output,
        realtime=realtime,
        speed=speed,
        progress=progress,
        force=force,
    )
    if as_json:
        typer.echo(json.dumps(summary_dict(result), indent=2))
    else:
        typer.echo(format_summary(result))


# --------------------------------------------------------------------------------------------- sim
@app.command()
def sim(
    out: Path = typer.Argument(..., help="Output .mcap / .bag file, or rosbag2 folder."),
    world: str = typer.Option("office", "--world", help="office, campus, or a .json/.toml world."),
    frames: int | None = typer.Option(None, "--frames", help="Frame count (default: one tour)."),
    rate: float = typer.Option(10.0, "--rate", help="Frame rate, Hz."),
    camera: str = typer.Option("panoramic", "--camera", help="panoramic or rgbd."),
    size: str | None = typer.Option(None, "--size", help="WxH (default 512x256 / 640x480)."),
    compressed: bool = typer.Option(False, "--compressed", help="JPEG CompressedImage."),
    fmt: str = typer.Option("mcap", "--format", help="mcap, bag (ROS1) or rosbag2."),
    storage: str = typer.Option("sqlite3", "--storage", help="rosbag2 storage: sqlite3 or mcap."),
    no_depth: bool = typer.Option(False, "--no-depth", help="Do not write the depth stream."),
    nuisances: str = typer.Option(
        "mild", "--nuisances", help="none, mild, all, or a list: dark,closeup,blur,corrupt,..."
    ),
    seed: int = typer.Option(0, "--seed", help="Same seed, byte-identical files."),
) -> None:
    """Simulate a robot driving through a world; write the recording and its truth CSV."""
    from topolog.errors import ParameterError
    from topolog.sim import Nuisances, SimConfig, simulate

    width = height = None
    if size is not None:
        try:
            width, height = (int(v) for v in size.lower().split("x"))
        except ValueError:
            raise ParameterError(f"--size {size!r}: expected WxH, e.g. 256x128") from None
    config = SimConfig(
        world=world, frames=frames, rate=rate, camera=camera, width=width, height=height,
        compressed=compressed, depth=not no_depth, format=fmt, storage=storage, seed=seed,
        nuisances=Nuisances.from_names(nuisances),
    )
    result = simulate(out, config)
    typer.echo(
        f"{result.path}: {result.frames} frames ({result.images_written} images, "
        f"{result.corrupt} corrupt, {result.dropped} dropped); truth {result.truth_csv}"
    )


# ----------------------------------------------------------------------------------------- recover
@app.command()
def recover(
    log: Path = typer.Argument(..., help="An MCAP file whose annotate was interrupted."),
) -> None:
    """Restore a log whose annotate was interrupted, from the journal beside it."""
    from topolog.output import recover as recover_log

    typer.echo(f"{log}: {recover_log(log)}")


# ------------------------------------------------------------------------------------------ layout
@app.command()
def layout(
    log: Path | None = typer.Argument(None, help="An annotated MCAP: take its cameras from it."),
    output: Path | None = typer.Option(None, "--output", "-o", help="Write here, not stdout."),
    camera: str | None = typer.Option(None, "--camera", help="Camera topic (default: from LOG)."),
) -> None:
    """Write a Foxglove layout showing topolog's channels (import it in Foxglove)."""
    from topolog.channels.layout import annotated_cameras, foxglove_layout, write_layout
    from topolog.errors import ParameterError

    methods: tuple[str, ...] = ("gist", "bubble")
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
    elif log is not None:
        methods = annotated_cameras(log).get("/" + camera.strip("/"), methods) or methods
    result = foxglove_layout(camera, methods=methods)
    if output is None:
        typer.echo(json.dumps(result, indent=2))
    else:
        typer.echo(f"{write_layout(output, result)}: Foxglove layout for {camera}")


# ------------------------------------------------------------------------------------------- batch
@app.command()
def batch(
    inputs: list[str] = typer.Argument(
        ..., help="Logs, folders (searched recursively) or quoted globs ('fleet/**/*.mcap')."
    ),
    jobs: int | None = typer.Option(
        None, "--jobs", "-j", help="Workers (local) or CPUs of a local Ray; default: all cores."
    ),
    engine: str = typer.Option("local", "--engine", help="local (process pool) or ray."),
    address: str | None = typer.Option(
        None, "--address", help="Ray cluster address (with --engine ray); default: a local Ray."
    ),
    output_dir: Path | None = typer.Option(
        None, "--output-dir", help="Write <name>.topolog.mcap copies here; inputs are untouched."
    ),
    camera: CameraOption = None,
    depth: DepthOption = "auto",
    method: MethodOption = "all",
    params_file: ParamsFileOption = None,
    param: ParamOption = None,
    force: bool = typer.Option(
        False, "--force", help="Re-annotate logs already annotated with these parameters."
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
        cameras=camera or (),
        depth=None if depth.lower() == "none" else depth,
        method=method,
        params=_parameters(params_file, param),
        force=force,
        summary=summary,
        progress=progress,
        max_retries=max_retries,
    )
    typer.echo(json.dumps(result.totals()) if as_json else format_totals(result))
    if result.exit_code:
        raise typer.Exit(result.exit_code)


# --------------------------------------------------------------------------------- evaluate, sweep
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
        cameras=camera or (),
        margins=Margins.from_options(margin_frames, margin_s),
        params=_parameters(params_file, param),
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
        cameras=camera or (),
        margins=Margins.from_options(margin_frames, margin_s),
        params=_parameters(params_file, []),
    )
    if as_json:
        typer.echo(json.dumps([r.to_dict() for r in results], indent=2))
    else:
        typer.echo("\n\n".join(r.format() for r in results))


# ------------------------------------------------------------------------------------------ report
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
        camera=camera,
        method=method,
        params=_parameters(params_file, param),
        margins=Margins.from_options(margin_frames, margin_s),
    )
    typer.echo(
        f"{result.path}: report on {result.camera} ({result.n_frames} frames, "
        f"{', '.join(result.methods)}; results {result.source}; {result.images} images, "
        f"{result.seconds:.1f} s)"
    )


if __name__ == "__main__":  # pragma: no cover
    app()
