"""The ``topolog`` command line: thin commands that call the library.

Every command maps :class:`~topolog.errors.TopologError` to exit code 2 and a one-line message on
stderr (``topolog: <file>: <problem>``); ``topolog --debug ...`` prints the traceback first.
SIGTERM and SIGHUP stop a command as Ctrl-C does (an append in progress is rolled back); each of
the three prints ``topolog: interrupted by SIG...`` and exits with 128 + the signal number.
Commands keep their work in the library so that batch jobs and tests use the same code.
"""

from __future__ import annotations

import functools
import logging
import signal
import sys
import traceback
from collections.abc import Callable
from typing import Any, TypeVar

import typer
from typer.core import TyperGroup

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
                        # the traceback, and the exit code a script checks stays the same
                        traceback.print_exc()
                    typer.echo(f"topolog: {error}", err=True)
                    raise typer.Exit(error.exit_code) from None
                except Terminated as stop:
                    typer.echo(f"topolog: interrupted by {stop.name}", err=True)
                    raise typer.Exit(128 + stop.signum) from None
                except KeyboardInterrupt:
                    # Ctrl-C: typer would exit 130 without a word (the rollback has run)
                    typer.echo("topolog: interrupted by SIGINT", err=True)
                    raise typer.Exit(128 + signal.SIGINT) from None

            register(wrapper)
            return func

        return decorator


class _Group(TyperGroup):
    """The command group, with usage errors reported like every other error.

    A usage error (unknown option, bad value, missing argument) is one line
    ``topolog: <command>: <problem> (see 'topolog <command> --help')`` and exit code 2, instead of
    click's usage box.
    """

    def main(  # type: ignore[override]
        self, args: Any = None, prog_name: str | None = None, complete_var: str | None = None,
        standalone_mode: bool = True, **extra: Any,
    ) -> Any:
        call = dict(args=args, prog_name=prog_name, complete_var=complete_var, **extra)
        if not standalone_mode:
            return super().main(**call, standalone_mode=False)
        try:
            rv = super().main(**call, standalone_mode=False)
        except _USAGE_ERRORS as error:
            if type(error).__name__ == "NoArgsIsHelpError":
                # `topolog` alone prints the help (and exits 2): let typer draw it as it does
                return super().main(**call)
            typer.echo(f"topolog: {_one_line(error)}", err=True)
            sys.exit(getattr(error, "exit_code", 2))
        except _ABORTS:
            typer.echo("topolog: aborted", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


def _exception_types(*names: tuple[str, str]) -> tuple[type[BaseException], ...]:
    """Return the exception classes among ``(module, name)`` that exist, each once.

    typer >= 0.22 carries its own copy of click (``typer.TyperException`` is its errors' base),
    older ones use click's.
    """
    import importlib

    found: list[type[BaseException]] = []
    for module, name in names:
        try:
            kind = getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError):
            continue
        if isinstance(kind, type) and issubclass(kind, BaseException) and kind not in found:
            found.append(kind)
    return tuple(found)


_USAGE_ERRORS = _exception_types(("typer", "TyperException"), ("click", "ClickException"))
_ABORTS = _exception_types(("typer", "Abort"), ("click.exceptions", "Abort"))


def _one_line(error: BaseException) -> str:
    """Format a click error as one line, naming the command and where its help is."""
    text = error.format_message() if hasattr(error, "format_message") else str(error)
    message = " ".join(text.split())
    ctx = getattr(error, "ctx", None)
    if ctx is None or ctx.parent is None:  # the top-level group itself
        return f"{message} (see 'topolog --help')" if ctx is not None else message
    command = " ".join(ctx.command_path.split()[len(ctx.find_root().command_path.split()):])
    return f"{command}: {message} (see 'topolog {command} --help')"


app = _Typer(
    name="topolog",
    cls=_Group,
    help="Turn robot recordings into topological places, appended to the log for Foxglove.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"topolog {__version__}")
        raise typer.Exit(0)


class _StderrHandler(logging.StreamHandler):
    """A log handler that writes to ``sys.stderr`` as it is when a record is emitted.

    A handler bound to the stream of the moment breaks when a host swaps ``sys.stderr`` for a
    while (a test runner invoking the CLI, a GUI capturing it): later records, from a live
    server's threads say, went to the closed stream ("I/O operation on closed file").
    """

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property
    def stream(self) -> Any:
        return sys.stderr

    @stream.setter
    def stream(self, value: Any) -> None:
        """Ignored: the stream is always the current ``sys.stderr``."""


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
        handlers=[_StderrHandler()],
        force=True,
    )
