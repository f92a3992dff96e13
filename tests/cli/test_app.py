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


def test_debug_shows_the_traceback_and_keeps_the_exit_code(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a log")
    result = runner.invoke(app, ["--debug", "info", str(bad)])
    assert result.exit_code == 2  # a script gates on it, with --debug or not
    assert "Traceback" in result.output
    assert result.output.splitlines()[-1].startswith(f"topolog: {bad}")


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


ANNOTATED = "{annotated}"


@pytest.fixture(scope="module")
def annotated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import shutil

    from tests.paths import FIXTURES

    log = tmp_path_factory.mktemp("edge") / "office_pano.mcap"
    shutil.copy(FIXTURES / "office_pano.mcap", log)
    result = runner.invoke(app, ["annotate", str(log), "--no-progress", "--method", "gist"])
    assert result.exit_code == 0, result.output
    return log


# (each of these was a traceback, a hang or a value taken without a word: a probe of every
# command's options this round)
@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["annotate", ANNOTATED, "-o", "{tmp}/o.mcap", "-p", "bubble.harmonics=2"],
         "the pipeline writes bubble space's 700 values"),
        (["annotate", ANNOTATED, "-o", "{tmp}/o.mcap", "-p", "kalman.process_std=1e308"],
         "kalman.process_std must be at most 1e+09"),
        (["annotate", ANNOTATED, "-o", "{tmp}/o.mcap", "-p",
          "keyframe_graph.keyframe_interval_s=1e300"], "must be at most 1e+09"),
        (["annotate", ANNOTATED, "-o", "{tmp}/o.mcap", "-p",
          "pipeline.depth_tolerance_ms=1e308"], "must be at most 1e+09"),
        (["sweep", ANNOTATED, "-p", "pipeline.normalization=offline,bogus"],
         "pipeline.normalization must be 'offline' or 'causal', got 'bogus'"),
        (["evaluate", ANNOTATED, "--truth", "{tmp}/huge.csv"], "end_frame must be at most"),
        (["layout", "--camera", ""], "the topic is empty"),
        (["layout", ANNOTATED, "--camera", "/nope"], "has no topolog channels of /nope"),
        (["sim", "{tmp}/s.mcap", "--frames", "5", "--seed", "-1"], "--seed must be >= 0"),
        (["sim", "{tmp}/s.mcap", "--frames", "5", "--size", "0x0"], "must be positive"),
        (["sim", ".", "--frames", "5"], "is not a file name"),
        (["live", "ws://127.0.0.1:1", "--camera", "/c", "--connect-timeout", "nan"],
         "--connect-timeout must be a positive number"),
        (["live", "ws://127.0.0.1:1", "--camera", "/c", "--idle", "-1"],
         "--idle must be a positive number"),
        (["live", "ws://127.0.0.1:1", "--camera", "/c", "--record", "{tmp}/no/r.mcap"],
         "has no such parent directory"),
        (["serve", "{tmp}/nope.mcap"], "no such file"),
        (["import", "{frames}", "{tmp}/i.mcap", "--rate", "1e300"], "at most 1e+06"),
        (["import", "{frames}", "{tmp}/i.mcap", "--rate", "1", "--depth", "*.nothing"],
         "--depth '*.nothing' matches no file"),
    ],
    ids=["harmonics", "process_std", "keyframe_interval", "depth_tolerance", "sweep-value",
         "truth-int64", "layout-empty-camera", "layout-unknown-camera", "sim-seed", "sim-size",
         "sim-dot", "live-timeout", "live-idle", "live-record", "serve-missing", "import-rate",
         "import-depth"],
)
def test_bad_arguments_are_one_line_before_any_work(
    annotated: Path, tmp_path: Path, args: list[str], says: str
) -> None:
    (tmp_path / "huge.csv").write_text("start_frame,end_frame,label,kind\n"
                                       "0,99999999999999999999999,a,place\n")
    from tests.paths import FIXTURES

    frames = FIXTURES / "real" / "rtabmap" / "samples"
    argv = [a.format(annotated=annotated, tmp=tmp_path, frames=frames) for a in args]
    result = runner.invoke(app, argv)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and says in lines[0], result.output  # no "serving on ..." first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["huge.csv"]  # nothing written
