"""``python -m topolog``: the command line."""

from topolog.cli.app import app

app()
