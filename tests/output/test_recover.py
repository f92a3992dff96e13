"""The ``recover`` command: finishes or undoes an interrupted append, refuses a log in use."""

from __future__ import annotations

import os
from pathlib import Path

from typer.testing import CliRunner

from tests.output.mcapgen import make_plain_mcap
from topolog.cli import app
from topolog.output import AnnotationSink
from topolog.output.journal import journal_path, write_journal

runner = CliRunner()


def test_recover_command(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap", n=5)
    original = path.read_bytes()
    result = runner.invoke(app, ["recover", str(path)])
    assert result.exit_code == 0 and "nothing to recover" in result.stdout
    # An interrupted append: journal written, log cut back.
    fd = os.open(path, os.O_RDWR)
    try:
        write_journal(path, fd, original_size=len(original), cut=len(original) - 300)
        os.ftruncate(fd, len(original) - 300)
    finally:
        os.close(fd)
    result = runner.invoke(app, ["recover", str(path)])
    assert result.exit_code == 0 and "restored original from journal" in result.stdout
    assert path.read_bytes() == original and not journal_path(path).exists()
    result = runner.invoke(app, ["recover", str(tmp_path / "missing.mcap")])
    assert result.exit_code == 2 and "does not exist" in result.output


def test_recover_command_refuses_a_log_being_annotated(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap", n=5)
    sink = AnnotationSink.open(path)
    try:
        result = runner.invoke(app, ["recover", str(path)])
        assert result.exit_code == 2 and "being annotated by another process" in result.output
    finally:
        sink.rollback()
