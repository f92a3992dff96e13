"""``python -m topolog.cli``: the command line."""

from topolog.cli.app import app

app()
