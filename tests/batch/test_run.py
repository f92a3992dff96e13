"""``topolog batch`` with the real ``annotate_log`` on copies of the committed fixtures.

A set of four logs: an MCAP appended in place, a ROS1 bag (converted to ``<name>.topolog.mcap``
beside it), a corrupt MCAP, and an MCAP already annotated with these parameters. Each engine must
give rows, exit codes and output files equal to single ``annotate_log`` runs of the same files.

The single runs are ``topolog annotate`` in a fresh process with one math thread, as a batch worker
has (BLAS sums round differently with another thread count), so outputs can be compared to the
byte. They use the GIST method only: bubble-space values also differ in the ninth digit between the
first and a later run in one process, and a worker runs many logs (the engine tests cover passing
``method``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from tests.paths import FIXTURES
from topolog.batch import BatchResult, run_batch
from topolog.batch.engines import THREAD_VARIABLES
from topolog.cli import app
from topolog.pipeline import RunSpec

MCAP = FIXTURES / "office_rgbd.mcap"
BAG = FIXTURES / "office_ros1.bag"
METHOD = "gist"
SPEC = RunSpec(method=METHOD)


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _corrupt(target: Path) -> Path:
    """Write an MCAP cut short, with flipped bytes: the magic is right, nothing usable after it."""
    data = bytearray(MCAP.read_bytes()[:4096])
    for i in range(16, len(data), 7):
        data[i] ^= 0xA5
    target.write_bytes(bytes(data))
    return target


def _annotate(path: Path, *args: str) -> dict[str, Any]:
    """One ``topolog annotate`` in a fresh process with a worker's thread settings; its summary."""
    env = os.environ | {name: "1" for name in THREAD_VARIABLES}
    done = subprocess.run(
        [sys.executable, "-m", "topolog.cli", "annotate", str(path), "--method", METHOD,
         "--no-progress", "--json", *args],
        env=env, capture_output=True, text=True, timeout=120, check=False,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)  # type: ignore[no-any-return]


@pytest.fixture(autouse=True)
def _keep_logging() -> Iterator[None]:
    """Give later tests their logging handlers back.

    The CLI points logging at the runner's stream.
    """
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    yield
    root.handlers, root.level = handlers, level


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, object]]:
    """Single annotate runs on copies with the same names: output bytes and totals."""
    root = tmp_path_factory.mktemp("reference")
    out: dict[str, dict[str, object]] = {}
    for key, source, name in (("mcap", MCAP, "rgbd.mcap"), ("bag", BAG, "office.bag")):
        copy = Path(shutil.copy(source, root / name))
        summary = _annotate(copy)
        output = Path(summary["output"])
        out[key] = {"digest": _digest(output), "totals": summary["totals"],
                    "output_name": output.name, "annotated": output}
    return out


def _fleet(root: Path, reference: dict[str, dict[str, object]]) -> dict[str, Path]:
    """Copy the fixtures into ``root`` (never annotate the committed files in place)."""
    root.mkdir(parents=True)
    annotated = reference["mcap"]["annotated"]
    assert isinstance(annotated, Path)
    return {
        "mcap": Path(shutil.copy(MCAP, root / "rgbd.mcap")),
        "bag": Path(shutil.copy(BAG, root / "office.bag")),
        "corrupt": _corrupt(root / "corrupt.mcap"),
        # annotated by a single run with these parameters: the batch must skip it
        "done": Path(shutil.copy(annotated, root / "done.mcap")),
    }


def _check(result: BatchResult, logs: dict[str, Path],
           reference: dict[str, dict[str, object]]) -> None:
    rows = {Path(r.path).name: r for r in result.rows}
    assert set(rows) == {p.name for p in logs.values()}
    assert rows["done.mcap"].status == "skipped"
    corrupt = rows["corrupt.mcap"]
    assert corrupt.status == "failed" and corrupt.error and "\n" not in corrupt.error
    assert corrupt.frames == 0
    for key in ("mcap", "bag"):
        row, ref = rows[logs[key].name], reference[key]
        totals = ref["totals"]
        assert isinstance(totals, dict)
        assert row.status == "ok", row.error
        assert (row.frames, row.places, row.change_points, row.transitions, row.revisits) == (
            totals["frames"], totals["places"], totals["change_points"], totals["transitions"],
            totals["revisits"])
        assert row.output is not None and Path(row.output).name == ref["output_name"]
        assert _digest(Path(row.output)) == ref["digest"]
    assert result.exit_code == 1


def test_local_engine_equals_single_runs_and_resumes(
    tmp_path: Path, reference: dict[str, dict[str, object]]
) -> None:
    logs = _fleet(tmp_path / "fleet", reference)
    corrupt_before = _digest(logs["corrupt"])
    summary = tmp_path / "rows.jsonl"
    result = run_batch([tmp_path / "fleet"], SPEC, jobs=2, summary=summary, progress=False)
    _check(result, logs, reference)
    lines = [json.loads(line) for line in summary.read_text().splitlines()]
    assert sorted(r["path"] for r in lines) == sorted(str(p) for p in logs.values())
    assert {r["path"]: r["status"] for r in lines} == {r.path: r.status for r in result.rows}
    # nothing is ever written to a file that failed to parse
    assert _digest(logs["corrupt"]) == corrupt_before

    # Rerun over the same folder: the bag's own .topolog.mcap output is not taken as an input,
    # everything annotated is skipped and left byte for byte as it was, the corrupt log fails again.
    outputs = {r.path: _digest(Path(str(r.output))) for r in result.rows if r.status == "ok"}
    again = run_batch([tmp_path / "fleet"], SPEC, jobs=2, progress=False)
    statuses = {Path(r.path).name: r.status for r in again.rows}
    assert statuses == {"rgbd.mcap": "skipped", "office.bag": "skipped", "done.mcap": "skipped",
                        "corrupt.mcap": "failed"}
    counts = ("frames", "places", "change_points", "transitions", "revisits", "frames_skipped")
    first = {r.path: [getattr(r, k) for k in counts] for r in result.rows if r.status == "ok"}
    # a skipped row stands for the run that annotated the log: its counts, not zeros
    assert {r.path: [getattr(r, k) for k in counts] for r in again.rows if r.path in first} == first
    assert all(r.frames > 0 for r in again.rows if r.status == "skipped")
    for path, digest in outputs.items():
        output = next(r.output for r in result.rows if r.path == path)
        assert _digest(Path(str(output))) == digest

    # --reannotate re-annotates; re-annotation replaces the previous data: the same file again
    forced = run_batch([logs["mcap"]], SPEC, jobs=1, reannotate=True, progress=False)
    assert forced.rows[0].status == "ok" and forced.exit_code == 0
    assert _digest(logs["mcap"]) == reference["mcap"]["digest"]


def test_output_dir_leaves_inputs_untouched(
    tmp_path: Path, reference: dict[str, dict[str, object]]
) -> None:
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    mcap = Path(shutil.copy(MCAP, fleet / "rgbd.mcap"))
    before = _digest(mcap)
    out = tmp_path / "out"
    result = run_batch([fleet], SPEC, jobs=1, output_dir=out, progress=False)
    assert result.exit_code == 0 and result.rows[0].status == "ok"
    assert _digest(mcap) == before
    single = _annotate(mcap, "--output", str(tmp_path / "single.topolog.mcap"))
    assert single["totals"]["places"] == result.rows[0].places
    assert _digest(out / "rgbd.topolog.mcap") == _digest(Path(single["output"]))


@pytest.mark.foxglove_reader
def test_outputs_pass_the_foxglove_reader(
    reference: dict[str, dict[str, object]],
    foxglove_reader: Callable[..., subprocess.CompletedProcess[str]],
) -> None:
    # The single runs' outputs: the tests above check that the batch writes these same bytes.
    for key in ("mcap", "bag"):
        output = reference[key]["annotated"]
        assert isinstance(output, Path)
        foxglove_reader(output)


def test_cli_exit_codes_and_totals(
    tmp_path: Path, reference: dict[str, dict[str, object]]
) -> None:
    logs = _fleet(tmp_path / "fleet", reference)
    runner = CliRunner()
    failed = runner.invoke(app, ["batch", str(logs["corrupt"]), str(logs["done"]), "--json",
                                  "--method", METHOD])
    assert failed.exit_code == 1, failed.output
    totals = json.loads(failed.stdout.strip().splitlines()[-1])
    assert (totals["logs"], totals["failed"], totals["skipped"], totals["ok"]) == (2, 1, 1, 0)
    ok = runner.invoke(app, ["batch", str(logs["done"]), "--method", METHOD])
    assert ok.exit_code == 0, ok.output
    assert "1 logs: 0 ok, 1 skipped, 0 failed" in ok.stdout


def test_ray_engine_equals_single_runs(
    tmp_path: Path, reference: dict[str, dict[str, object]], capsys: pytest.CaptureFixture[str]
) -> None:
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'topolog[ray]')")
    logs = _fleet(tmp_path / "fleet", reference)
    summary = tmp_path / "rows.jsonl"
    # with the bar on, the tasks report their frames as they go (through a Ray actor)
    result = run_batch([tmp_path / "fleet"], SPEC, engine="ray", jobs=2, summary=summary,
                       progress=True)
    _check(result, logs, reference)
    bar = capsys.readouterr().err
    drawn = [int(m) for m in re.findall(r"\] \d+/\d+ logs \([^)]*\)  (\d+) frames", bar)]
    assert drawn and drawn[-1] == result.totals()["frames"] and drawn == sorted(drawn)
    assert len(summary.read_text().splitlines()) == 4
    assert not ray.is_initialized()  # the local Ray the batch started is shut down


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs Linux's /dev/full")
def test_a_summary_that_cannot_be_written_midway_does_not_stop_the_batch(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # /dev/full: every write fails with ENOSPC, as a disk filling up midway would
    log = Path(shutil.copy(FIXTURES / "office_pano.mcap", tmp_path / "run.mcap"))
    with caplog.at_level(logging.WARNING, logger="topolog"):
        result = run_batch([log], SPEC, jobs=1, summary=Path("/dev/full"), progress=False)
    assert [r.status for r in result.rows] == ["ok"] and result.exit_code == 0
    assert "cannot write the summary (No space left on device)" in caplog.text


def test_a_batch_whose_engine_does_not_start_leaves_the_earlier_summary_and_makes_no_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from topolog.errors import MissingExtraError

    def no_engine(*args: object, **kwargs: object) -> Iterator[dict[str, Any]]:
        raise MissingExtraError("ray", "ray")  # what a Ray that does not start raises
        yield {}

    monkeypatch.setattr("topolog.batch.run.run_local", no_engine)
    log = Path(shutil.copy(FIXTURES / "office_pano.mcap", tmp_path / "run.mcap"))
    summary = tmp_path / "rows.jsonl"
    summary.write_text('{"path": "an earlier batch"}\n')
    with pytest.raises(MissingExtraError):
        run_batch([log], SPEC, summary=summary, output_dir=tmp_path / "out", progress=False)
    assert summary.read_text() == '{"path": "an earlier batch"}\n'
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("sidecar", [False, True])
def test_the_summary_never_names_an_output_of_the_batch(tmp_path: Path, sidecar: bool) -> None:
    from topolog.errors import OutputError
    from topolog.output.sidecar import sidecar_path

    log = Path(shutil.copy(FIXTURES / "office_pano.mcap", tmp_path / "run.mcap"))
    out = tmp_path / "out"
    summary = sidecar_path(log) if sidecar else out / "run.topolog.mcap"
    with pytest.raises(OutputError, match="is what this command reads"):
        run_batch([log], SPEC, summary=summary, sidecar=sidecar,
                  output_dir=None if sidecar else out, progress=False)
    assert not Path(summary).exists()
