"""``topolog sim``: a simulated robot's recording with known places."""

from __future__ import annotations

from pathlib import Path

import typer

from topolog.cli.app import app


@app.command()
def sim(
    out: Path = typer.Argument(..., help="Output .mcap / .bag file, or rosbag2 folder."),
    world: str = typer.Option("office", "--world", help="office, campus, or a .json/.toml world."),
    frames: int | None = typer.Option(None, "--frames", help="Frame count (default: one tour)."),
    rate: float = typer.Option(10.0, "--rate", help="Frame rate, Hz."),
    camera_model: str = typer.Option("panoramic", "--camera-model", help="panoramic or rgbd."),
    size: str | None = typer.Option(None, "--size", help="WxH (default 512x256 / 640x480)."),
    compressed: bool = typer.Option(False, "--compressed", help="JPEG CompressedImage."),
    video: str | None = typer.Option(
        None, "--video", help="h264 or h265: the camera as Foxglove CompressedVideo (needs PyAV)."
    ),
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
        if width < 1 or height < 1:  # (0 would fall back to the camera's default size)
            raise ParameterError(f"--size {size!r}: width and height must be positive")
    if seed < 0:
        raise ParameterError(f"--seed must be >= 0, got {seed}")
    config = SimConfig(
        world=world, frames=frames, rate=rate, camera_model=camera_model, width=width,
        height=height, compressed=compressed, video=video, depth=not no_depth, format=fmt,
        storage=storage, seed=seed, nuisances=Nuisances.from_names(nuisances),
    )
    result = simulate(out, config)
    typer.echo(
        f"{result.path}: {result.frames} frames ({result.images_written} images, "
        f"{result.corrupt} corrupt, {result.dropped} dropped); truth {result.truth_csv}"
    )
