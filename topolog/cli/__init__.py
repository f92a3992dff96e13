"""The ``topolog`` command line: one module per group of commands, registered on one app.

Every command maps :class:`~topolog.errors.TopologError` to exit code 2 and one stderr line
(:mod:`topolog.cli.app`); the work itself stays in the library so batch jobs and tests use it.
"""

from __future__ import annotations

from topolog.cli import (  # noqa: F401 - registers commands
    annotate,
    batch,
    evaluate,
    live,
    recording,
    sim,
)
from topolog.cli.app import app

__all__ = ["app"]
