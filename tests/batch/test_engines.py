"""The batch driver and the local engine, with a stand-in per-log function.

The stand-in is used where the real one cannot do what is tested (a worker process dying, an
unexpected exception, an interruption).

The same checks on the real ``annotate_log`` and real fixtures are in ``test_run.py``.
"""

from __future__ import annotations

import io
import json
import logging
import re
import sys
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from tests.batch import fakes
from topolog.batch import run_batch
from topolog.batch.bar import BatchProgress
from topolog.cli import app
from topolog.errors import MissingExtraError, ParameterError
from topolog.pipeline import Parameters, RunSpec

FAKE = "tests.batch.fakes:annotate_log"


def _logs(root: Path, names: list[str]) -> list[Path]:
    paths = []
    for i, name in enumerate(names):
        p = root / name
        p.write_bytes(b"\x89MCAP0\r\n" + b"x" * (100 * (i + 1)))
        paths.append(p)
    return paths


def _summary(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_rows_errors_and_summary(tmp_path: Path) -> None:
    ok1, ok2, bad, boom = _logs(tmp_path, ["ok1.mcap", "ok2.mcap", "bad.mcap", "boom.mcap"])
    summary = tmp_path / "rows.jsonl"
    result = run_batch([tmp_path], RunSpec(params=Parameters({"kalman": {"nu": 1.2}})), jobs=2,
                       task=FAKE, summary=summary, progress=False)
    assert result.exit_code == 1
    by_path = {Path(r.path): r for r in result.rows}
    assert [Path(r.path) for r in result.rows] == sorted([ok1, ok2, bad, boom])
    for p in (ok1, ok2):
        row = by_path[p]
        assert (row.status, row.error) == ("ok", None)
        assert row.frames == p.stat().st_size  # the fake's count, carried through the row
        assert (row.places, row.change_points) == (2, 1)
        assert row.output == str(p.resolve())
    assert by_path[bad].status == "failed"
    assert by_path[bad].error == f"{bad.resolve()}: is corrupt"
    assert by_path[boom].error == "ValueError: something unexpected"
    rows = _summary(summary)
    assert sorted(r["path"] for r in rows) == sorted(str(p) for p in (ok1, ok2, bad, boom))
    assert {tuple(r) for r in rows} == {
        ("path", "status", "output", "frames", "places", "change_points", "transitions",
         "revisits", "frames_skipped", "seconds", "error")
    }
    totals = result.totals()
    assert (totals["logs"], totals["ok"], totals["failed"], totals["skipped"]) == (4, 2, 2, 0)
    assert totals["frames"] == ok1.stat().st_size + ok2.stat().st_size
    # exactly one attempt each, with what annotate_log needs for a resumable in-place run
    for p in (ok1, ok2, bad, boom):
        (call,) = fakes.calls(p)
        assert call["skip_if_current"] is True and call["progress"] is False
        assert call["output"] is None and call["method"] == "all"
        # the user's parameters, plus single-threaded logs: two workers share the cores
        assert call["params"] == {"kalman": {"nu": 1.2}, "pipeline": {"decode_workers": 0}}


def test_output_dir_and_reannotate_reach_the_per_log_function(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    (a,) = _logs(logs, ["a.mcap"])
    out = tmp_path / "out"
    spec = RunSpec(method="gist", cameras=["/cam"], depth=None)
    result = run_batch([logs], spec, jobs=1, task=FAKE, output_dir=out, reannotate=True,
                       progress=False)
    assert result.exit_code == 0
    (call,) = fakes.calls(a)
    assert call["output"] == str((out / "a.topolog.mcap").resolve())
    assert call["skip_if_current"] is False
    assert (call["method"], call["cameras"], call["depth"]) == ("gist", ["/cam"], None)
    assert out.is_dir()


def test_a_worker_that_dies_is_isolated_and_retried(tmp_path: Path) -> None:
    paths = _logs(tmp_path, ["a.mcap", "b_crash.mcap", "c.mcap", "d.mcap"])
    result = run_batch([tmp_path], jobs=2, task=FAKE, max_retries=1, progress=False)
    by_name = {Path(r.path).name: r for r in result.rows}
    assert by_name["b_crash.mcap"].status == "failed"
    error = by_name["b_crash.mcap"].error or ""
    assert error.startswith(f"{paths[1]}: the worker process died")
    # tried once with a neighbour in flight, then once alone: max_retries=1 means two attempts
    assert len(fakes.calls(paths[1])) == 2
    for name in ("a.mcap", "c.mcap", "d.mcap"):
        assert by_name[name].status == "ok"
    assert result.exit_code == 1


def test_no_retry_means_one_attempt(tmp_path: Path) -> None:
    (crash,) = _logs(tmp_path, ["crash.mcap"])
    result = run_batch([crash], jobs=1, task=FAKE, max_retries=0, progress=False)
    assert result.rows[0].status == "failed"
    assert len(fakes.calls(crash)) == 1


def test_an_interrupted_batch_keeps_its_rows(tmp_path: Path) -> None:
    _logs(tmp_path, ["a.mcap", "b.mcap", "c_interrupt.mcap", "d.mcap"])
    summary = tmp_path / "rows.jsonl"
    with pytest.raises(KeyboardInterrupt):
        run_batch([tmp_path], jobs=1, task=FAKE, summary=summary, progress=False)
    rows = _summary(summary)
    assert [Path(str(r["path"])).name for r in rows] == ["a.mcap", "b.mcap"]
    assert all(r["status"] == "ok" for r in rows)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"jobs": 0}, "--jobs must be at least 1"),
        ({"engine": "spark"}, "--engine must be"),
        ({"address": "ray://x:1"}, "--address is for --engine ray"),
        ({"max_retries": -1}, "--max-retries"),
        ({"max_retries": 3_000_000_000}, "--max-retries must be 0 to 100"),  # (a Ray traceback)
    ],
)
def test_usage_errors(tmp_path: Path, kwargs: dict[str, object], message: str) -> None:
    (a,) = _logs(tmp_path, ["a.mcap"])
    with pytest.raises(ParameterError, match=message):
        run_batch([a], task=FAKE, **kwargs)  # type: ignore[arg-type]
    assert fakes.calls(a) == []


def test_ray_engine_without_ray_names_the_extra(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    (a,) = _logs(tmp_path, ["a.mcap"])
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(MissingExtraError, match=r"topolog\[ray\]"):
        run_batch([a], engine="ray", task=FAKE, progress=False)


def test_cli_usage_errors_exit_2(tmp_path: Path) -> None:
    runner = CliRunner()
    (a,) = _logs(tmp_path, ["a.mcap"])
    for args, message in [
        (["batch", str(tmp_path / "*.bag")], "no logs matched"),
        (["batch", str(tmp_path / "missing.mcap")], "no such file"),
        (["batch", str(a), "--jobs", "0"], "--jobs must be at least 1"),
        (["batch", str(a), "--engine", "spark"], "--engine must be"),
        # (said "no logs matched" of a file that is there, and "File exists")
        (["batch", str(a), "--output-dir", str(tmp_path)], "lie in the output folder"),
        (["batch", str(a), "--output-dir", str(a)], "is a file, not a folder"),
    ]:
        result = runner.invoke(app, args)
        assert result.exit_code == 2, (args, result.output)
        assert message in result.output
    assert fakes.calls(a) == []


def test_the_bar_moves_per_frame_while_logs_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (a, b) = _logs(tmp_path, ["a.mcap", "b.mcap"])
    result = run_batch([a, b], jobs=2, task=FAKE, progress=True)
    assert result.exit_code == 0
    assert all(call["reports_progress"] for p in (a, b) for call in fakes.calls(p))
    drawn = [int(m) for m in re.findall(r"logs \([^)]*\)  (\d+) frames", capsys.readouterr().err)]
    # the fakes report 100, 200, 300 frames each before finishing with their file size
    final = a.stat().st_size + b.stat().st_size
    assert drawn[-1] == final
    assert any(0 < n < final and n % 100 == 0 for n in drawn), drawn
    quiet = run_batch([a], jobs=1, task=FAKE, progress=False)
    assert quiet.exit_code == 0 and not fakes.calls(a)[-1]["reports_progress"]


def test_ray_tasks_report_frames_through_an_actor(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'topolog[ray]')")
    (a,) = _logs(tmp_path, ["a.mcap"])
    result = run_batch([a], engine="ray", jobs=1, task=FAKE, progress=True)
    assert result.exit_code == 0
    drawn = [int(m) for m in re.findall(r"logs \([^)]*\)  (\d+) frames", capsys.readouterr().err)]
    assert drawn[-1] == a.stat().st_size
    assert any(n in (100, 200, 300) for n in drawn), drawn


def test_progress_bar_counts_logs_and_lets_log_lines_through() -> None:
    stream = io.StringIO()
    rows = [{"status": "ok", "frames": 10}, {"status": "skipped", "frames": 0},
            {"status": "failed", "frames": 0}]
    with BatchProgress(3, enabled=True, stream=stream) as bar:
        for row in rows:
            bar.log_done(row)
        logging.getLogger("topolog.batch").warning("x.mcap: is corrupt")
    text = stream.getvalue()
    assert "3/3 logs (1 skipped, 1 failed)" in text and "10 frames" in text
    assert "topolog: WARNING: x.mcap: is corrupt\n" in text
    quiet = io.StringIO()
    with BatchProgress(3, enabled=False, stream=quiet) as bar:
        bar.log_done(rows[0])
    assert quiet.getvalue() == ""
