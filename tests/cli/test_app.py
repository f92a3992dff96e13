"""The CLI contract: version, every command's help, TopologError as exit 2 with one line."""

from __future__ import annotations

from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

from topolog import __version__
from topolog.cli import app

runner = CliRunner()

COMMANDS = ["annotate", "batch", "diff", "evaluate", "import", "info", "layout", "live", "merge",
            "recover", "report", "serve", "sim", "sweep"]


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


def test_the_commands_are_all_there() -> None:
    assert sorted(typer.main.get_command(app).commands) == COMMANDS  # type: ignore[attr-defined]
    top = runner.invoke(app, ["--help"], terminal_width=200)
    assert top.exit_code == 0, top.output
    for name in COMMANDS:
        assert name in top.output


@pytest.mark.parametrize("name", COMMANDS)
def test_every_command_help_runs_and_lists_its_options(name: str) -> None:
    command = typer.main.get_command(app).commands[name]  # type: ignore[attr-defined]
    result = runner.invoke(app, [name, "--help"], terminal_width=200)
    assert result.exit_code == 0, result.output
    assert "Traceback" not in result.output
    options = [p for p in command.params if p.param_type_name == "option"]
    assert options or name == "recover"  # recover takes the log only
    for option in options:
        for flag in option.opts:
            assert flag in result.output, (name, flag)
        assert option.help, f"{name} {option.opts[0]} has no help text"


def test_every_public_name_resolves_to_topolog_code() -> None:
    import topolog

    assert len(set(topolog.__all__)) == len(topolog.__all__)
    missing = [name for name in topolog.__all__ if not hasattr(topolog, name)]
    assert missing == []
    foreign = [
        name for name in topolog.__all__
        if callable(getattr(topolog, name))
        and not getattr(topolog, name).__module__.startswith("topolog.")
    ]
    assert foreign == []


def test_log_records_after_a_run_go_to_the_stderr_of_the_moment(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A run configures the log handler while the test runner has swapped sys.stderr; a record
    # emitted after the run (a live server's thread, a later caller) must reach the stderr of
    # that moment, not the runner's closed stream.
    import logging

    result = runner.invoke(app, ["info", str(tmp_path / "nope.mcap")])
    assert result.exit_code == 2
    logging.getLogger("topolog.live.server").warning("a client went away")
    captured = capsys.readouterr().err
    assert "a client went away" in captured
    assert "Logging error" not in captured
