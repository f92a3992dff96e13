"""The ``topolog`` command line."""

from __future__ import annotations

from topolog.cli.app import app

__all__ = ["app"]
