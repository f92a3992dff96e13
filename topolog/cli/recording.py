"""``topolog info`` and ``topolog import``: look into a recording, or make one from frames."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import typer

from topolog.cli.app import app


@app.command()
def info(
    log: str = typer.Argument(
        ..., help="An MCAP file, a ROS1 .bag, a rosbag2 folder / .db3, or an MCAP URL (s3://...)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """List the image and depth streams of a recording."""
    from topolog.errors import RecordingError, TopologError
    from topolog.output.journal import unfinished_append
    from topolog.recording import open_recording
    from topolog.recording.remote import describe_transfer, is_url

    hint = ("" if is_url(log) else unfinished_append(log)) or ""
    try:
        with open_recording(log if is_url(log) else Path(log)) as recording:
            streams = recording.streams()
            fmt = recording.format
            transfer = None if recording.remote is None else recording.remote.transfer()
    except TopologError as error:
        if hint:
            raise RecordingError(f"{error.message}; {hint}", error.path) from None
        raise
    if hint:
        logging.getLogger("topolog").warning("%s: %s", log, hint)
    if transfer is not None:
        logging.getLogger("topolog").info("%s", describe_transfer(transfer))
    if as_json:
        rows = [
            {k: v for k, v in vars(s).items() if k != "extra"} | {"extra": s.extra} for s in streams
        ]
        shown = {"path": str(log), "format": fmt, "streams": rows}
        typer.echo(json.dumps(shown | ({"remote": transfer} if transfer else {}), indent=2))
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
        if not s.supported and s.reason:
            typer.echo(f"  unsupported: {s.reason}")
        pairs = []
        if s.depth_topic:
            pairs.append(f"depth {s.depth_topic}")
        if s.camera_info_topic:
            pairs.append(f"camera_info {s.camera_info_topic}")
        if pairs:
            typer.echo(f"  {'; '.join(pairs)}")


@app.command("import")
def import_(
    folder: Path = typer.Argument(
        ..., help="A folder of PNG/JPEG frames (sorted by file number), or a video file (MP4, "
        "MOV, MKV, AVI, WebM: its pictures at their own times)."
    ),
    out: Path = typer.Argument(..., help="The MCAP file to write."),
    rate: float | None = typer.Option(
        None, "--rate", help="Frame rate in Hz (frame i at i/rate s); or give --times."
    ),
    times: str | None = typer.Option(
        None, "--times", help="'names' (file names are times: TUM, EuRoC, or dates as "
        "IMG_20150601_093012.jpg), 'exif' (photos' EXIF DateTimeOriginal) or a text file of "
        "times in seconds ('TIME PATH' lines as TUM's rgb.txt, or one 'TIME' per frame)."
    ),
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
    """Turn a folder of frames or a video into a ROS 2 MCAP (images, depth, CameraInfo)."""
    from topolog.errors import ParameterError
    from topolog.recording.importer import import_folder
    from topolog.recording.video_import import import_video, is_video

    if folder.is_file() and is_video(folder):
        given = [name for name, value in (("--times", times), ("--depth", depth),
                                          ("--images", images)) if value is not None]
        if given:
            raise ParameterError(
                f"{folder}: a video has its own times and no depth; {', '.join(given)} "
                "apply to a folder of frames (--rate overrides the video's times)"
            )
        result = import_video(folder, out, rate_hz=rate, intrinsics=intrinsics, force=force)
        skipped_what = "undecodable packets"
    else:
        skipped_what = "unreadable files"
        result = import_folder(folder, out, rate_hz=rate, times=times, depth_glob=depth,
                               intrinsics=intrinsics, compressed=compressed, image_glob=images,
                               force=force)
    typer.echo(
        f"{out}: {result.frames} frames on {result.image_topic}"
        + (f", {result.depth_frames} depth on {result.depth_topic}" if result.depth_topic else "")
        + (f", camera info on {result.camera_info_topic}" if result.camera_info_topic else "")
        + (f" ({result.skipped} {skipped_what} skipped)" if result.skipped else "")
    )
