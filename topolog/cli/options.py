"""Options shared by several commands, declared once, and the run specification they make."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

if TYPE_CHECKING:  # imported when a command runs: ``topolog --help`` stays fast
    from topolog.pipeline import Parameters, RunSpec

CameraOption = Annotated[
    Optional[list[str]],  # noqa: UP045 - typer reads the annotation at run time (Python 3.10)
    typer.Option("--camera", "-c", help="Image topic (repeatable); default: every image stream."),
]
DepthOption = Annotated[
    str, typer.Option("--depth", help="Depth topic to pair, 'auto' (the camera's own) or 'none'.")
]
MethodOption = Annotated[str, typer.Option("--method", "-m", help="place, gist, bubble or all.")]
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


def parameters(params_file: Path | None, flags: list[str] | None) -> Parameters:
    """Return the parameters a command line names: a TOML file, then ``--param`` flags over it.

    Parameters
    ----------
    params_file : Path or None
        The ``--params`` TOML file, one table per stage (None: the defaults).
    flags : list of str or None
        The ``--param`` flags, ``stage.name=value`` or ``name=value``, applied in order.

    Returns
    -------
    topolog.pipeline.Parameters
        The file's values with the flags' values over them.

    Raises
    ------
    ParameterError
        The file cannot be read or is not valid TOML, or a flag or value is not a parameter's.
    """
    from topolog.pipeline import Parameters

    params = Parameters.from_file(params_file) if params_file is not None else Parameters()
    return params.with_flags(flags or [])


def run_spec(
    *,
    camera: list[str] | None = None,
    depth: str = "auto",
    method: str = "all",
    params_file: Path | None = None,
    param: list[str] | None = None,
    realtime: bool = False,
    speed: float = 1.0,
) -> RunSpec:
    """Build the :class:`~topolog.pipeline.RunSpec` of a command line's shared options.

    Each keyword is the value of the command's option of that name (``params_file`` is
    ``--params``); ``params_file`` and ``param`` go through :func:`parameters`.
    """
    from topolog.pipeline import RunSpec

    return RunSpec(
        cameras=tuple(camera or ()),
        depth=depth,
        method=method,
        params=parameters(params_file, param),
        realtime=realtime,
        speed=speed,
    )
