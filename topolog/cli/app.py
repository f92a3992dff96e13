"""The ``topolog`` command line: thin commands that call the library.

Every command maps :class:`~topolog.errors.TopologError` to exit code 2 and a one-line message on
stderr (``topolog: <file>: <problem>``); ``topolog --debug ...`` shows the traceback instead.
SIGTERM and SIGHUP stop a command as Ctrl-C does (an append in progress is rolled back) and exit
with 128 + the signal number.
Commands keep their work in the library so that batch jobs and tests use the same code.
"""

from __future__ import annotations

import functools
import logging
import sys
from collections.abc import Callable
from typing import Any, TypeVar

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
                from topolog.output.interrupt import Terminated, terminate_as_exit

                try:
                    # SIGTERM and SIGHUP unwind like Ctrl-C: an append in progress puts the
                    # original bytes back before the process exits (128 + the signal number).
                    with terminate_as_exit():
                        return func(*a, **kw)
                except TopologError as error:
                    if _state["debug"]:
                        raise
                    typer.echo(f"topolog: {error}", err=True)
                    raise typer.Exit(error.exit_code) from None
                except Terminated as stop:
                    typer.echo(f"topolog: interrupted by {stop.name}", err=True)
                    raise typer.Exit(128 + stop.signum) from None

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
