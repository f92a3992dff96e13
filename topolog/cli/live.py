"""``topolog serve`` and ``topolog live``: places in Foxglove as a log replays or a robot runs."""

from __future__ import annotations

import logging
import math
import urllib.parse
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from topolog.cli.app import app
from topolog.cli.options import (
    CameraOption,
    DepthOption,
    MethodOption,
    ParamOption,
    ParamsFileOption,
    run_spec,
)

if TYPE_CHECKING:
    from topolog.live.run import LiveResult
    from topolog.live.server import LiveServer

HostOption = Annotated[
    str, typer.Option("--host", help="Interface to serve on (0.0.0.0: every interface).")
]
PortOption = Annotated[int, typer.Option("--port", help="WebSocket port (0: any free port).")]
DropOption = Annotated[
    bool,
    typer.Option("--drop-when-late",
                 help="When the pipeline falls behind, skip to the newest frame (counted)."),
]


def start_server(host: str, port: int, name: str) -> LiveServer:
    """Start the Foxglove WebSocket server of a live command and say where it listens.

    Raises
    ------
    MissingExtraError
        The ``live`` extra is not installed.
    TopologError
        The port cannot be bound.
    """
    from topolog.live.server import LiveServer

    server = LiveServer(host, port, name=name)
    typer.echo(f"serving on {server.url} (Foxglove: Open connection -> Foxglove WebSocket)",
               err=True)
    return server


def report(result: LiveResult) -> None:
    """Print how each stream kept up, and the notes."""
    for line in result.reports:
        typer.echo(line.line())
    for note in result.notes:
        typer.echo(f"note: {note}")


#: The longest ``serve --linger``, seconds (a year).
MAX_LINGER_S = 365 * 86400.0


@app.command()
def serve(
    log: Path = typer.Argument(..., help="An MCAP file, a ROS1 .bag, or a rosbag2 folder / .db3."),
    camera: CameraOption = None,
    depth: DepthOption = "auto",
    method: MethodOption = "all",
    params_file: ParamsFileOption = None,
    param: ParamOption = None,
    speed: float = typer.Option(1.0, "--speed", help="Replay speed factor (2: twice as fast)."),
    host: HostOption = "127.0.0.1",
    port: PortOption = 8765,
    drop_when_late: DropOption = False,
    linger: float = typer.Option(
        1.0, "--linger", help="Seconds to keep serving after the log ends."
    ),
    wait: bool = typer.Option(
        False, "--wait", help="Start the replay when a client subscribes to the places."
    ),
) -> None:
    """Replay a log at its pace and publish its places live over a Foxglove WebSocket."""
    import time

    from topolog.errors import ParameterError
    from topolog.live.run import serve_log

    if not 0 <= linger <= MAX_LINGER_S:  # time.sleep overflows past time_t
        raise ParameterError(f"--linger must be between 0 and {MAX_LINGER_S:g} s, got {linger}")

    spec = run_spec(camera=camera, depth=depth, method=method, params_file=params_file,
                    param=param, realtime=True, speed=speed)
    from topolog.output.journal import unfinished_append
    from topolog.recording import open_recording, select_cameras

    with open_recording(log) as recording:  # a bad log fails before the server starts
        select_cameras(recording.streams(), spec.cameras, log)
    if (note := unfinished_append(log)) is not None:
        logging.getLogger("topolog").warning("%s: %s", log, note)
    with start_server(host, port, f"topolog serve {log.name}") as server:
        result = serve_log(log, spec, server, drop_when_late=drop_when_late, wait=wait)
        time.sleep(max(0.0, linger))  # the server sends from its own queues: let them drain
    report(result)


@app.command()
def live(
    url: str = typer.Argument(..., help="ws://HOST:PORT of a Foxglove WebSocket server."),
    camera: str = typer.Option(..., "--camera", "-c", help="Image topic to annotate."),
    depth: str | None = typer.Option(None, "--depth", help="Depth topic to pair (bubble)."),
    method: MethodOption = "all",
    params_file: ParamsFileOption = None,
    param: ParamOption = None,
    host: HostOption = "127.0.0.1",
    port: PortOption = 8766,
    record: Path | None = typer.Option(
        None, "--record", help="Also write what is received and computed to this MCAP file."
    ),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing --record file."),
    drop_when_late: DropOption = False,
    idle: float | None = typer.Option(
        None, "--idle", help="Stop after this many seconds without a frame (default: Ctrl-C)."
    ),
    connect_timeout: float = typer.Option(
        10.0, "--connect-timeout", help="Seconds to wait for the server and the camera topic."
    ),
) -> None:
    """Annotate a live robot stream (foxglove_bridge) and serve its places on another port."""
    from topolog.errors import ParameterError
    from topolog.live.run import live_run

    if not url.startswith(("ws://", "wss://")):
        raise ParameterError(f"{url!r} is not a ws:// or wss:// URL")
    try:  # a bad port or host is said as such, not as a server that did not answer
        parts = urllib.parse.urlsplit(url)
        parts.port  # noqa: B018 - raises for a port out of 0-65535
    except ValueError as error:
        raise ParameterError(f"{url!r} is not a valid URL ({error})") from None
    if not parts.hostname:
        raise ParameterError(f"{url!r} names no host (ws://HOST:PORT)")
    for name, seconds in (("--connect-timeout", connect_timeout), ("--idle", idle)):
        if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
            raise ParameterError(f"{name} must be a positive number of seconds, got {seconds}")
    if record is not None:  # before the server starts: a wrong path fails alone, at once
        from topolog.live.run import check_record

        check_record(record, force)
    spec = run_spec(camera=[camera], depth=depth or "none", method=method,
                    params_file=params_file, param=param, realtime=True)
    with start_server(host, port, f"topolog live {camera}") as server:
        result = live_run(url, spec, server, depth=depth, record=record, overwrite=force,
                          drop_when_late=drop_when_late, idle_timeout=idle,
                          connect_timeout=connect_timeout)
    report(result)
    if result.recorded is not None:
        typer.echo(f"recorded {result.recorded}")
