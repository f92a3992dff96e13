"""The CLI contract: version, and TopologError mapped to exit 2 with one line, no traceback."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from topolog import __version__
from topolog.cli import app

runner = CliRunner()


def test_version() -> None:
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert __version__ in result.output


def test_missing_file_is_one_line_exit_2(tmp_path: Path) -> None:
    missing = tmp_path / "nope.mcap"
    result = runner.invoke(app, ["info", str(missing)])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1
    assert str(missing) in lines[0]
    assert "Traceback" not in result.output


def test_every_public_name_resolves() -> None:
    import topolog

    for name in topolog.__all__:
        assert getattr(topolog, name) is not None, name
